//! The GPU ray tracer (`shaders/trace.wgsl`), run on the render device, against the CPU
//! reference on the same scene, sampling and math.

use bevy_fracture::render::gpu::render_on_device;
use bevy_fracture::render::specular::SpecularSettings;
use bevy_fracture::render::{RenderScene, TraceSettings, render_cpu};

use crate::render_scenes::{camera, lit_scene, marble_and_glass};

#[test]
fn a_fractured_marble_block_and_a_glass_ball_render_on_the_device_as_on_the_cpu() {
    let scene = marble_and_glass();
    let cam = camera(48, 32);
    let settings = TraceSettings {
        samples_per_pixel: 2,
        seed: 7,
        specular: SpecularSettings {
            split_depth: 1,
            roulette_depth: 4,
            termination: 0.5,
            max_depth: 16,
        },
        ..Default::default()
    };
    let cpu = render_cpu(&scene, &cam, &settings);
    let (gpu, _) = render_on_device(&scene, &cam, &settings).expect("a render device (install mesa-vulkan-drivers)");
    let (rmse, mean) = (gpu.rmse(&cpu), cpu.mean());
    eprintln!(
        "device vs CPU: RMSE {rmse:.3e}, mean radiance {mean:.4}, relative {:.2e}",
        rmse / mean
    );
    assert!(mean > 0.05, "the scene is lit: mean {mean}");
    assert!(
        gpu.pixels
            .iter()
            .all(|p| p[3] == 1.0 && p.iter().all(|c| c.is_finite()))
    );
    assert!(rmse < 1e-3 * mean, "RMSE {rmse:.3e} against a mean of {mean:.4}");
}

#[test]
fn an_empty_scene_renders_the_environment_on_the_device() {
    let scene = RenderScene::new(lit_scene().light, [0.25, 0.5, 1.0]);
    let (gpu, _) = render_on_device(&scene, &camera(8, 8), &TraceSettings::default()).expect("a render device");
    for p in &gpu.pixels {
        assert_eq!(p, &[0.25, 0.5, 1.0, 1.0]);
    }
}
