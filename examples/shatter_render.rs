//! A marble ball and a glass ball shattered by blasts, ray traced headless to PNG
//! (paper §2): the marble glows through its crack faces by subsurface scattering (the
//! dipole plus single scattering), the glass shards reflect and refract with the
//! branch choice and Russian roulette of §2.2.
//!
//! `cargo run --release --example shatter_render [-- --frames 4 --width 320 --height 200
//! --spp 4 --device cpu|gpu --tets 3000]` simulates the two bodies breaking (1 ms
//! steps, 8 steps a frame) and writes `demo-output/shatter_NN.png` per frame; `--device
//! gpu` renders with the WGSL tracer on the render device (Mesa's lavapipe where there
//! is no GPU), the default is the CPU reference tracer. Each frame prints its
//! fragments, triangles and render time.

use bevy_fracture::render::gpu::render_on_device;
use bevy_fracture::render::specular::SpecularSettings;
use bevy_fracture::render::{
    Camera, DirectionalLight, RenderScene, ScatteringMaterial, SurfaceMaterial, TraceSettings, render_cpu,
};
use bevy_fracture::sim::fracture::{CrackCriterion, FractureSet, StrengthSpread};
use bevy_fracture::sim::mesh::{Resolution, sphere_surface, tetrahedralize_surface};
use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, Vec3};

fn arg<T: std::str::FromStr>(key: &str, default: T) -> T {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A ball of radius 5 cm at `center`, made from an icosphere surface, about to burst.
fn ball(center: Vec3, tets: usize, material: ElasticMaterial) -> FractureSet {
    let mut surface = sphere_surface(0.05, 3);
    for v in &mut surface.vertices {
        *v += center;
    }
    let mesh = tetrahedralize_surface(&surface, Resolution::TargetTets(tets)).expect("an icosphere meshes");
    let mut body = Body::new(mesh, material, BodySettings::default()).expect("a valid body");
    let impulse = 4.0 * body.total_mass();
    body.apply_explosion(center, impulse, 0.08);
    let criterion = CrackCriterion {
        spread: StrengthSpread::Weibull { modulus: 6.0, seed: 3 },
        max_cracks_per_step: 256,
        ..Default::default()
    };
    FractureSet::new(body, criterion)
}

fn add(scene: &mut RenderScene, set: &FractureSet, surface: SurfaceMaterial) -> usize {
    let mut bodies = 0;
    for body in set.drawn_bodies() {
        let s = body.mesh().surface();
        let v: Vec<[f64; 3]> = body.surface_positions().iter().map(|p| [p.x, p.y, p.z]).collect();
        scene.add_body(&v, &s.triangles, &s.crack, surface, surface);
        bodies += 1;
    }
    bodies
}

fn main() {
    let frames: usize = arg("--frames", 4);
    let (width, height, spp): (u32, u32, u32) = (arg("--width", 320), arg("--height", 200), arg("--spp", 4));
    let device: String = arg("--device", "cpu".to_string());
    let tets: usize = arg("--tets", 3000);
    // Brittle enough to break under the blast: marble and glass strengths scaled down
    // so a 4 m/s blast shatters 5 cm balls within a few milliseconds.
    let marble = ElasticMaterial::new(5e7, 0.25, 2700.0).with_fracture_stress(5e4);
    let glass = ElasticMaterial::new(7e7, 0.22, 2500.0).with_fracture_stress(5e4);
    let mut sets = [
        ball(Vec3::new(-0.065, 0.08, 0.0), tets, marble),
        ball(Vec3::new(0.065, 0.08, 0.0), tets, glass),
    ];
    let l = Vec3::new(-0.5, 1.0, 0.6).normalize();
    let camera = Camera {
        eye: [0.0, 0.14, 0.36],
        target: [0.0, 0.07, 0.0],
        up: [0.0, 1.0, 0.0],
        vertical_fov_deg: 40.0,
        width,
        height,
    };
    let settings = TraceSettings {
        samples_per_pixel: spp,
        seed: 1,
        specular: SpecularSettings::default(),
    };
    std::fs::create_dir_all("demo-output").expect("demo-output is writable");
    for frame in 0..frames {
        if frame > 0 {
            for _ in 0..8 {
                for set in &mut sets {
                    set.step(1e-3).expect("the bodies step");
                }
            }
        }
        let mut scene = RenderScene::new(
            DirectionalLight {
                direction: [l.x, l.y, l.z],
                irradiance: [3.0, 2.9, 2.7],
            },
            [0.12, 0.14, 0.18],
        );
        let ground = SurfaceMaterial::Diffuse {
            albedo: [0.45, 0.45, 0.42],
        };
        let g = [[-1.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]];
        scene.add_body(&g, &[[0, 2, 1], [0, 3, 2]], &[], ground, ground);
        let pieces = add(
            &mut scene,
            &sets[0],
            SurfaceMaterial::Scattering(ScatteringMaterial::marble()),
        ) + add(&mut scene, &sets[1], SurfaceMaterial::Glass { eta: 1.5 });
        let t = std::time::Instant::now();
        let image = if device == "gpu" {
            match render_on_device(&scene, &camera, &settings) {
                Ok((image, _)) => image,
                Err(e) => {
                    eprintln!("{e}; rendering on the CPU instead");
                    render_cpu(&scene, &camera, &settings)
                }
            }
        } else {
            render_cpu(&scene, &camera, &settings)
        };
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let path = format!("demo-output/shatter_{frame:02}.png");
        image.write_png(&path, 1.0).expect("the PNG is written");
        println!(
            "frame {frame}: t = {:.0} ms, {pieces} pieces, {} triangles, {device} render {ms:.0} ms -> {path}",
            8.0 * frame as f64,
            scene.triangle_count()
        );
    }
}
