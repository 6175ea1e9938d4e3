//! A marble ball and a glass ball shattered by blasts, ray traced headless to PNG
//! (paper §2): the marble is drawn with subsurface scattering (the dipole plus single
//! scattering, crack faces included), the glass shards reflect and refract with the
//! branch choice and Russian roulette of §2.2.
//!
//! `cargo run --release --features viewer --example shatter_render` opens a window
//! where the two balls burst in slow motion (a tenth of real time), drawn by the
//! ray-tracing pass in Bevy's renderer (`FractureRayTracingPlugin`, one sample per
//! pixel; `--spp N`).
//!
//! Headless (no display, or without `viewer`): `cargo run --release --example
//! shatter_render [-- --frames 4 --width 320 --height 200 --spp 4 --device cpu|gpu
//! --tets 3000]` simulates the two bodies breaking (1 ms steps, 8 steps a frame) and
//! writes `demo-output/shatter_NN.png` per frame; `--device gpu` renders with the WGSL
//! tracer on the render device (Mesa's lavapipe where there is no GPU), the default is
//! the CPU reference tracer. Each frame prints its fragments, triangles and render
//! time.

use bevy_fracture::render::gpu::render_on_device;
use bevy_fracture::render::{TraceSettings, render_cpu};

mod common;

use common::bursting::{bursting_balls, camera, scene_of};

fn arg<T: std::str::FromStr>(key: &str, default: T) -> T {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    #[cfg(feature = "viewer")]
    common::run(windowed::run, headless);
    #[cfg(not(feature = "viewer"))]
    headless();
}

fn headless() {
    let frames: usize = arg("--frames", 4);
    let (width, height, spp): (u32, u32, u32) = (arg("--width", 320), arg("--height", 200), arg("--spp", 4));
    let device: String = arg("--device", "cpu".to_string());
    let mut sets = bursting_balls(arg("--tets", 3000));
    let camera = camera(width, height);
    let settings = TraceSettings {
        samples_per_pixel: spp,
        seed: 1,
        ..Default::default()
    };
    let out = common::output_dir();
    for frame in 0..frames {
        if frame > 0 {
            for _ in 0..8 {
                for set in &mut sets {
                    set.step(1e-3).expect("the bodies step");
                }
            }
        }
        let (scene, pieces) = scene_of(&sets);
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
        let path = out.join(format!("shatter_{frame:02}.png"));
        image.write_png(&path, 1.0).expect("the PNG is written");
        println!(
            "frame {frame}: t = {:.0} ms, {pieces} pieces, {} triangles, {device} render {ms:.0} ms -> {}",
            8.0 * frame as f64,
            scene.triangle_count(),
            path.display()
        );
    }
}

#[cfg(feature = "viewer")]
mod windowed {
    use bevy::prelude::*;
    use bevy_fracture::prelude::*;
    use bevy_fracture::render::pass::{FractureAppearance, FractureRayTracing, FractureRayTracingPlugin};
    use bevy_fracture::render::{ScatteringMaterial, SurfaceMaterial, TraceSettings};
    use bevy_fracture::sim::Vec3 as SimVec3;

    use super::arg;
    use super::common::bursting::{BLAST_RADIUS, BLAST_SPEED, CENTERS, ball_mesh, criterion, materials};

    pub fn run() {
        App::new()
            .add_plugins((DefaultPlugins, FracturePlugins::default(), FractureRayTracingPlugin))
            .insert_resource(FractureSettings {
                gravity: Vec3::ZERO,
                crack: criterion(),
                ..Default::default()
            })
            .insert_resource(Time::<Fixed>::from_hz(1000.0))
            .add_systems(Startup, setup)
            .add_systems(FixedUpdate, detonate.before(FractureSystems::Sync))
            .run();
    }

    fn setup(mut commands: Commands, mut time: ResMut<Time<Virtual>>) {
        time.set_relative_speed(0.1);
        commands.spawn((
            Camera3d::default(),
            // The traced radiance is shown as is (the viewer feature has no tonemapping
            // lookup tables).
            bevy::core_pipeline::tonemapping::Tonemapping::None,
            Transform::from_xyz(0.0, 0.14, 0.36).looking_at(Vec3::new(0.0, 0.07, 0.0), Vec3::Y),
            FractureRayTracing {
                settings: TraceSettings {
                    samples_per_pixel: arg("--spp", 1),
                    ..Default::default()
                },
                ..Default::default()
            },
        ));
        let tets = arg("--tets", 3000);
        let looks = [
            SurfaceMaterial::Scattering(ScatteringMaterial::marble()),
            SurfaceMaterial::Glass { eta: 1.5 },
        ];
        for ((center, material), look) in CENTERS.into_iter().zip(materials()).zip(looks) {
            commands.spawn((
                FracturableBody::new(ball_mesh(SimVec3::from(center), tets), material),
                FractureAppearance::uniform(look),
                Transform::default(),
            ));
        }
    }

    /// Sets the blasts off after 20 ms of simulated time.
    fn detonate(
        time: Res<Time<Fixed>>,
        bodies: Query<(Entity, &SimBody), With<FracturableBody>>,
        mut blasts: MessageWriter<Explode>,
        mut done: Local<bool>,
    ) {
        if *done || time.elapsed_secs() < 0.02 {
            return;
        }
        for (body, sim) in &bodies {
            let c = sim.0.center_of_mass();
            blasts.write(Explode {
                body,
                center: Vec3::new(c.x as f32, c.y as f32, c.z as f32),
                radius: BLAST_RADIUS as f32,
                strength: BlastStrength::Impulse((BLAST_SPEED * sim.0.total_mass()) as f32),
            });
        }
        *done = true;
    }
}
