//! A marble ball and a glass ball shattered by blasts, ray traced headless to PNG
//! (paper §2): the marble is drawn with subsurface scattering (the dipole plus single
//! scattering, crack faces included), the glass shards reflect and refract with the
//! branch choice and Russian roulette of §2.2.
//!
//! `cargo run --release --example shatter_render [-- --frames 4 --width 320 --height 200
//! --spp 4 --device cpu|gpu --tets 3000]` simulates the two bodies breaking (1 ms
//! steps, 8 steps a frame) and writes `demo-output/shatter_NN.png` per frame; `--device
//! gpu` renders with the WGSL tracer on the render device (Mesa's lavapipe where there
//! is no GPU), the default is the CPU reference tracer. Each frame prints its
//! fragments, triangles and render time.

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
