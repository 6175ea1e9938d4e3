//! The ray-tracing pass inside Bevy's renderer (a headless app on the render device,
//! drawing into an `Image`): a traced camera shows the simulated bodies as the CPU
//! reference draws them, and the pass survives scenes without bodies and resizes.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use bevy::asset::RenderAssetUsages;
use bevy::camera::RenderTarget;
use bevy::core_pipeline::tonemapping::Tonemapping;
use bevy::prelude::*;
use bevy::render::gpu_readback::{Readback, ReadbackComplete};
use bevy::render::render_resource::{TextureFormat, TextureUsages};
use bevy::time::TimeUpdateStrategy;
use bevy_fracture::prelude::*;
use bevy_fracture::render::gpu::headless_render_app;
use bevy_fracture::render::pass::{
    FractureAppearance, FractureRayTracing, FractureRayTracingPlugin, scene_from_bodies,
};
use bevy_fracture::render::{ScatteringMaterial, SurfaceMaterial, render_cpu};
use bevy_fracture::sim::mesh::{Resolution, sphere_surface, tetrahedralize_surface};

const W: u32 = 64;
const H: u32 = 48;
/// Environment radiance, and the clear colour the rasterised scene shows where no
/// body is: the same, so every pixel can be compared with the CPU reference.
const ENV: [f32; 3] = [0.12, 0.14, 0.18];

type Pixels = Arc<Mutex<Option<Vec<u8>>>>;

/// A headless app with the plugin (no gravity: the body stays put) and the pass, and a
/// traced camera drawing into an sRGB image that is read back every frame.
fn traced_app() -> (App, Handle<Image>, Pixels) {
    let mut app = headless_render_app(|app| {
        app.add_plugins((FracturePlugins::default(), FractureRayTracingPlugin))
            .insert_resource(FractureSettings {
                gravity: Vec3::ZERO,
                ..Default::default()
            })
            .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)));
    })
    .expect("a render device (install mesa-vulkan-drivers)");
    let mut image = Image::new_target_texture(W, H, TextureFormat::Rgba8UnormSrgb, None);
    image.texture_descriptor.usage |= TextureUsages::COPY_SRC;
    image.asset_usage = RenderAssetUsages::RENDER_WORLD | RenderAssetUsages::MAIN_WORLD;
    let handle = app.world_mut().resource_mut::<Assets<Image>>().add(image);
    let pixels: Pixels = Arc::default();
    let sink = pixels.clone();
    app.world_mut().spawn((
        Camera3d::default(),
        Camera {
            clear_color: ClearColorConfig::Custom(Color::linear_rgb(ENV[0], ENV[1], ENV[2])),
            ..Default::default()
        },
        RenderTarget::Image(handle.clone().into()),
        Tonemapping::None,
        Projection::Perspective(PerspectiveProjection {
            fov: 40f32.to_radians(),
            ..Default::default()
        }),
        Transform::from_xyz(0.0, 0.05, 0.3).looking_at(Vec3::ZERO, Vec3::Y),
        FractureRayTracing {
            environment: ENV.map(|x| x as f64),
            ..Default::default()
        },
    ));
    app.world_mut()
        .spawn(Readback::texture(handle.clone()))
        .observe(move |event: On<ReadbackComplete>| {
            *sink.lock().unwrap() = Some(event.data.clone());
        });
    (app, handle, pixels)
}

/// Updates until a readback arrives that differs from `stale` (or 400 frames).
fn frame(app: &mut App, pixels: &Pixels, wait: usize) -> Vec<u8> {
    *pixels.lock().unwrap() = None;
    let mut last = None;
    for _ in 0..wait {
        app.update();
        if let Some(p) = pixels.lock().unwrap().take() {
            last = Some(p);
        }
    }
    last.expect("the image was read back")
}

/// The clear colour as the 8-bit sRGB target stores it (the tracer's own encoding).
fn clear_srgb8() -> [i32; 3] {
    let env = bevy_fracture::render::RenderedImage {
        width: 1,
        height: 1,
        pixels: vec![[ENV[0], ENV[1], ENV[2], 1.0]],
    };
    let v = env.to_srgb8(1.0);
    [v[0] as i32, v[1] as i32, v[2] as i32]
}

/// Whether an RGBA8 pixel shows the clear colour (to one level).
fn is_clear(p: &[u8]) -> bool {
    let clear = clear_srgb8();
    (0..3).all(|k| (p[k] as i32 - clear[k]).abs() <= 1)
}

/// The traced camera of [`traced_app`].
fn traced_camera(app: &mut App) -> Entity {
    app.world_mut()
        .query_filtered::<Entity, With<FractureRayTracing>>()
        .single(app.world())
        .unwrap()
}

fn marble_ball() -> (FracturableBody, FractureAppearance) {
    let surface = sphere_surface(0.05, 2);
    let mesh = tetrahedralize_surface(&surface, Resolution::TargetTets(800)).expect("a sphere meshes");
    let body = FracturableBody::new(mesh, ElasticMaterial::marble());
    let marble = SurfaceMaterial::Scattering(ScatteringMaterial::marble());
    (body, FractureAppearance::uniform(marble))
}

#[test]
fn a_traced_camera_draws_the_bodies_as_the_cpu_reference_does() {
    let (mut app, _, pixels) = traced_app();
    let (body, look) = marble_ball();
    app.world_mut().spawn((body, look, Transform::default()));
    // Pipelines compile over the first frames; later frames carry the traced image.
    let gpu = frame(&mut app, &pixels, 60);
    // The same scene and camera on the CPU.
    let world = app.world_mut();
    let mut bodies = world.query::<(&SimBody, &FractureAppearance)>();
    let settings = world.query::<&FractureRayTracing>().single(world).unwrap().clone();
    let scene = scene_from_bodies(
        bodies.iter(world).map(|(b, l)| (&b.0, *l)),
        settings.light,
        settings.environment,
    );
    let camera = bevy_fracture::render::Camera {
        eye: [0.0, 0.05, 0.3],
        target: [0.0, 0.0, 0.0],
        up: [0.0, 1.0, 0.0],
        vertical_fov_deg: 40.0,
        width: W,
        height: H,
    };
    let cpu = render_cpu(&scene, &camera, &settings.settings).to_srgb8(1.0);
    assert_eq!(gpu.len(), (4 * W * H) as usize);
    let mut differ = 0;
    let mut body_pixels = 0;
    let background = clear_srgb8();
    for i in 0..(W * H) as usize {
        let g = [0, 1, 2].map(|c| gpu[4 * i + c] as i32);
        let c = [0, 1, 2].map(|k| cpu[3 * i + k] as i32);
        if (0..3).any(|k| (c[k] - background[k]).abs() > 3) {
            body_pixels += 1;
        }
        if (0..3).any(|k| (g[k] - c[k]).abs() > 2) {
            differ += 1;
        }
    }
    eprintln!(
        "{body_pixels} of {} pixels show the body; {differ} differ from the CPU by more than 2/255",
        W * H
    );
    assert!(
        body_pixels > 200,
        "the ball fills part of the view: {body_pixels} pixels"
    );
    assert!(
        differ * 100 <= body_pixels,
        "{differ} pixels differ (of {body_pixels} on the body)"
    );
}

#[test]
fn without_light_or_sky_the_traced_bodies_are_black() {
    let (mut app, _, pixels) = traced_app();
    {
        let world = app.world_mut();
        let mut tracing = world.query::<&mut FractureRayTracing>();
        let mut t = tracing.single_mut(world).unwrap();
        t.light.irradiance = [0.0; 3];
        t.environment = [0.0; 3];
    }
    let (body, look) = marble_ball();
    app.world_mut().spawn((body, look, Transform::default()));
    let image = frame(&mut app, &pixels, 60);
    let black = image.chunks_exact(4).filter(|p| p[..3] == [0, 0, 0]).count();
    let background = image.chunks_exact(4).filter(|p| is_clear(p)).count();
    assert!(black > 200, "the ball is drawn black: {black} pixels");
    assert_eq!(
        black + background,
        (W * H) as usize,
        "and the rest is the rasterised clear colour"
    );
}

#[test]
fn the_pass_survives_a_scene_without_bodies_and_a_resize() {
    let (mut app, handle, pixels) = traced_app();
    let empty = frame(&mut app, &pixels, 20);
    for p in empty.chunks_exact(4) {
        assert!(is_clear(p), "{p:?} vs {:?}", clear_srgb8());
    }
    // A body appears, then the target is resized: frames keep coming.
    let (body, look) = marble_ball();
    app.world_mut().spawn((body, look, Transform::default()));
    let _ = frame(&mut app, &pixels, 10);
    let mut images = app.world_mut().resource_mut::<Assets<Image>>();
    images
        .get_mut(&handle)
        .unwrap()
        .resize(bevy::render::render_resource::Extent3d {
            width: 32,
            height: 32,
            depth_or_array_layers: 1,
        });
    let resized = frame(&mut app, &pixels, 20);
    // 32 rows of 32 pixels, each row padded to wgpu's 256-byte copy alignment.
    assert_eq!(resized.len(), 32 * 256);
}

#[test]
fn a_camera_that_does_not_opt_in_is_left_alone() {
    let (mut app, _, pixels) = traced_app();
    let camera = traced_camera(&mut app);
    app.world_mut().entity_mut(camera).remove::<FractureRayTracing>();
    let (body, look) = marble_ball();
    app.world_mut().spawn((body, look, Transform::default()));
    let image = frame(&mut app, &pixels, 30);
    assert!(
        image.chunks_exact(4).all(is_clear),
        "nothing is traced over the clear colour"
    );
}

#[test]
fn an_hdr_camera_gets_the_traced_bodies_too() {
    // An HDR camera renders into a 16-bit float texture, then tonemaps (here: none)
    // into the target: the composite runs in that format and the image matches the
    // 8-bit camera's.
    let (mut app, _, pixels) = traced_app();
    let (body, look) = marble_ball();
    app.world_mut().spawn((body, look, Transform::default()));
    let plain = frame(&mut app, &pixels, 60);
    let camera = traced_camera(&mut app);
    app.world_mut().entity_mut(camera).insert(bevy::camera::Hdr);
    let hdr = frame(&mut app, &pixels, 60);
    let differ = plain
        .chunks_exact(4)
        .zip(hdr.chunks_exact(4))
        .filter(|(a, b)| (0..3).any(|k| (a[k] as i32 - b[k] as i32).abs() > 2))
        .count();
    assert!(
        differ * 100 <= (W * H) as usize,
        "{differ} pixels differ between the HDR and 8-bit cameras"
    );
}

#[test]
fn a_traced_camera_forced_back_to_msaa_is_skipped_without_a_crash() {
    // The pass composites against single-sample depth; a camera the game sets back to
    // 4× MSAA gets a warning and the rasterised scene alone.
    let (mut app, _, pixels) = traced_app();
    let camera = traced_camera(&mut app);
    app.world_mut().entity_mut(camera).insert(Msaa::Sample4);
    let (body, look) = marble_ball();
    app.world_mut().spawn((body, look, Transform::default()));
    let image = frame(&mut app, &pixels, 30);
    assert!(image.chunks_exact(4).all(is_clear), "nothing is traced");
}
