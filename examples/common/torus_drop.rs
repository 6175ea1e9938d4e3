//! The paper's Fig. 1 scene: a torus dropped on rapier ground (shared by the
//! `torus_shatter` example and the benchmark's `torus_drop`).

use bevy::prelude::*;
use bevy_fracture::prelude::*;
use bevy_fracture::sim::mesh::{self, Resolution};
use bevy_rapier3d::prelude::*;

/// Torus radii, m.
pub const MAJOR: f64 = 0.5;
pub const MINOR: f64 = 0.2;

/// A material by name: `glass` (breaks), `ceramic`, `tough` (glass stiffness, 50× the
/// strength: bounces intact), `soft` (rubbery: deforms and recovers).
pub fn material(name: &str) -> ElasticMaterial {
    use bevy_fracture::sim::Damping;
    match name {
        "ceramic" => ElasticMaterial::ceramic(),
        "weak" => ElasticMaterial::glass().with_fracture_stress(8e6),
        "tough" => ElasticMaterial::new(70e9, 0.22, 2500.0).with_fracture_stress(2e9),
        "soft" => ElasticMaterial::new(2e5, 0.4, 1100.0).with_damping(Damping::Rayleigh { alpha: 0.0, beta: 0.01 }),
        _ => ElasticMaterial::glass(),
    }
}

/// A headless app at `hz` with rapier in `FixedUpdate`, a fixed ground (top at y = 0)
/// and the torus, tilted 30°, its lowest point `height` m above the ground.
pub fn app(tets: usize, height: f64, material: ElasticMaterial, hz: f64) -> (App, Entity) {
    // Corotational elements: the torus turns as it falls flat, and a linear element
    // swells (and stresses) when it turns.
    let settings = FractureSettings {
        model: bevy_fracture::sim::ElementModel::Corotational,
        ..Default::default()
    };
    let mut app = super::headless_app_with(settings, hz, |app| {
        app.add_plugins((
            TransformPlugin,
            RapierPhysicsPlugin::<NoUserData>::default().in_fixed_schedule(),
        ));
    });
    app.update();
    app.world_mut().spawn((
        RigidBody::Fixed,
        Collider::cuboid(20.0, 0.5, 20.0),
        Transform::from_xyz(0.0, -0.5, 0.0),
    ));
    let e = app.world_mut().spawn(body(tets, height, material)).id();
    (app, e)
}

/// The torus as a body with its transform.
pub fn body(tets: usize, height: f64, material: ElasticMaterial) -> (FracturableBody, Transform) {
    let torus = mesh::torus(MAJOR, MINOR, Resolution::TargetTets(tets)).expect("a torus mesh");
    let tilt = Quat::from_rotation_x(30f32.to_radians());
    // Lowest node of the tilted torus below its centre.
    let lowest = -torus
        .nodes()
        .iter()
        .map(|p| (tilt * Vec3::new(p.x as f32, p.y as f32, p.z as f32)).y)
        .fold(f32::INFINITY, f32::min);
    (
        FracturableBody::new(torus, material),
        Transform::from_xyz(0.0, lowest + height as f32, 0.0).with_rotation(tilt),
    )
}
