//! The paper's Fig. 1 scene: a torus dropped on rapier ground (shared by the
//! `torus_shatter` example and the benchmark's `torus_drop`).

use bevy::prelude::*;
use bevy_fracture::prelude::*;
use bevy_fracture::sim::mesh::{self, Resolution};
use bevy_rapier3d::prelude::*;

/// Torus radii, m.
pub const MAJOR: f64 = 0.5;
pub const MINOR: f64 = 0.2;

/// A material by name: `glass` (breaks), `ceramic`, `weak` (glass at 8 MPa), `tough`
/// (glass stiffness, 50× the strength: bounces intact), `unbreakable` (glass that never
/// cracks), `soft` (rubbery: deforms and recovers).
pub fn material(name: &str) -> ElasticMaterial {
    use bevy_fracture::sim::Damping;
    match name {
        "ceramic" => ElasticMaterial::ceramic(),
        "weak" => ElasticMaterial::glass().with_fracture_stress(8e6),
        "unbreakable" => ElasticMaterial::new(70e9, 0.22, 2500.0),
        "tough" => ElasticMaterial::new(70e9, 0.22, 2500.0).with_fracture_stress(2e9),
        "soft" => ElasticMaterial::new(2e5, 0.4, 1100.0).with_damping(Damping::Rayleigh { alpha: 0.0, beta: 0.01 }),
        _ => ElasticMaterial::glass(),
    }
}

/// A headless app at `hz` with rapier in `FixedUpdate`, a fixed ground (top at y = 0)
/// and the torus, tilted 30°, its lowest point `height` m above the ground.
pub fn app(tets: usize, height: f64, material: ElasticMaterial, hz: f64) -> (App, Entity) {
    let mut app = rapier_app(hz);
    let e = app.world_mut().spawn(body(tets, height, material)).id();
    (app, e)
}

/// A headless app at `hz` with rapier in `FixedUpdate` and a fixed ground (top at
/// y = 0), corotational elements (bodies turn as they fall, and a linear element
/// swells and stresses when it turns).
pub fn rapier_app(hz: f64) -> App {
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
    app
}

/// `count` cubes of side `size` (`cells`³ cells) in a loose column over a 1 m × 1 m box
/// (four fixed walls on the ground), each tilted, the lowest 0.3 m up.
pub fn pile(count: usize, size: f64, cells: usize, material: ElasticMaterial, hz: f64) -> App {
    let mut app = rapier_app(hz);
    for (x, z) in [(0.55, 0.0), (-0.55, 0.0), (0.0, 0.55), (0.0, -0.55)] {
        let (hx, hz) = if x != 0.0 { (0.05, 0.6) } else { (0.6, 0.05) };
        app.world_mut().spawn((
            RigidBody::Fixed,
            Collider::cuboid(hx, 0.5, hz),
            Transform::from_xyz(x, 0.5, z),
        ));
    }
    let h = size / 2.0;
    let cube = mesh::box_lattice(
        bevy_fracture::sim::Vec3::repeat(-h),
        bevy_fracture::sim::Vec3::repeat(h),
        [cells; 3],
    )
    .expect("a cube mesh");
    for i in 0..count {
        // Four per layer, offset so they tumble onto each other.
        let (layer, k) = (i / 4, i % 4);
        let x = if k % 2 == 0 { -0.2 } else { 0.2 } + 0.03 * layer as f32;
        let z = if k < 2 { -0.2 } else { 0.2 };
        // Layers two sides apart: a tilted cube reaches √3/2 of its side from its centre.
        let y = 0.3 + 2.0 * size as f32 * layer as f32 + size as f32;
        let tilt = Quat::from_euler(EulerRot::XYZ, 0.3 + 0.2 * k as f32, 0.1 * i as f32, 0.4);
        app.world_mut().spawn((
            FracturableBody::new(cube.clone(), material),
            Transform::from_xyz(x, y, z).with_rotation(tilt),
        ));
    }
    app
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

/// The lowest surface point of the bodies simulated as FEM, m (infinite with none:
/// pieces handed to rapier are rapier's to keep above the ground).
pub fn lowest_fem_point(world: &mut World) -> f64 {
    world
        .query::<&SimBody>()
        .iter(world)
        .flat_map(|b| b.0.surface_positions())
        .map(|p| p.y)
        .fold(f64::INFINITY, f64::min)
}
