//! Scaffolding shared by the examples: choosing a window or headless, the headless
//! app, and writing a body's surface as OBJ.

#![allow(dead_code)] // each example uses part of it

pub mod bursting;
#[cfg(feature = "rapier")]
pub mod torus_drop;

use std::fmt::Write as _;
use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_fracture::prelude::*;

/// Runs `windowed` when the `viewer` feature is on and there is a display, else
/// `headless` (saying why when a display was there).
pub fn run(windowed: fn(), headless: fn()) {
    let display = std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some();
    if display && cfg!(feature = "viewer") {
        return windowed();
    }
    if display {
        eprintln!("(built without the `viewer` feature: running headless)");
    }
    headless();
}

/// A headless app with the plugin, stepping `hz` times per second of manual time, one
/// fixed step per update.
pub fn headless_app(settings: FractureSettings, hz: f64) -> App {
    headless_app_with(settings, hz, |_| {})
}

/// [`headless_app`] with more plugins added by `more` before the app is finished.
pub fn headless_app_with(settings: FractureSettings, hz: f64, more: impl FnOnce(&mut App)) -> App {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin::default(),
        bevy::mesh::MeshPlugin,
        FracturePlugins::default(),
    ));
    more(&mut app);
    app.insert_resource(settings)
        .insert_resource(Time::<Fixed>::from_hz(hz))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / hz)));
    app.finish();
    app.cleanup();
    app
}

/// The folder headless runs write into (created).
pub fn output_dir() -> std::path::PathBuf {
    let out = std::path::PathBuf::from("demo-output");
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("cannot create {}: {e}", out.display());
        std::process::exit(1);
    }
    out
}

/// A mesh as Wavefront OBJ, moved by `offset` into world coordinates.
pub fn to_obj(mesh: &Mesh, offset: Vec3) -> String {
    let mut s = String::from("# bevy_fracture example output\n");
    if let Some(p) = mesh.attribute(Mesh::ATTRIBUTE_POSITION).and_then(|a| a.as_float3()) {
        for v in p {
            let _ = writeln!(s, "v {} {} {}", v[0] + offset.x, v[1] + offset.y, v[2] + offset.z);
        }
    }
    if let Some(indices) = mesh.indices() {
        let idx: Vec<usize> = indices.iter().collect();
        for t in idx.chunks_exact(3) {
            let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
        }
    }
    s
}

/// A camera at `eye` looking at `target` (no tonemapping, so no LUT assets are
/// needed) and a sun.
#[cfg(feature = "viewer")]
pub fn spawn_camera_and_light(commands: &mut Commands, eye: Vec3, target: Vec3) {
    commands.spawn((
        Camera3d::default(),
        bevy::core_pipeline::tonemapping::Tonemapping::None,
        Transform::from_translation(eye).looking_at(target, Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight {
            illuminance: 8_000.0,
            ..default()
        },
        Transform::from_xyz(2.0, 4.0, 3.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
}
