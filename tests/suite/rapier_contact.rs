//! The rapier bridge in a headless app with bevy_rapier3d's real plugin: bodies rest
//! on rapier ground, push dynamic rapier bodies (momentum conserved), and without the
//! plugin the bridge says it is off.

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_fracture::plugin::rapier::RapierBridge;
use bevy_fracture::prelude::*;
use bevy_fracture::sim::Vec3 as SimVec3;
use bevy_fracture::sim::mesh::box_lattice;
use bevy_rapier3d::prelude::*;

fn app(gravity: Vec3, rapier: bool) -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, TransformPlugin, FracturePlugins::default()));
    if rapier {
        app.add_plugins(RapierPhysicsPlugin::<NoUserData>::default().in_fixed_schedule());
    }
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)))
        .insert_resource(Time::<Fixed>::from_hz(60.0))
        .insert_resource(FractureSettings {
            gravity,
            ..Default::default()
        });
    app.finish();
    app.cleanup();
    // Startup systems (rapier's context) run on the first update.
    app.update();
    if rapier {
        let mut q = app.world_mut().query::<&mut RapierConfiguration>();
        for mut c in q.iter_mut(app.world_mut()) {
            c.gravity = gravity;
        }
    }
    app
}

fn cube(size: f64, cells: usize, material: ElasticMaterial) -> FracturableBody {
    let h = size / 2.0;
    let mesh = box_lattice(SimVec3::repeat(-h), SimVec3::repeat(h), [cells; 3]).unwrap();
    FracturableBody::new(mesh, material)
}

fn body(app: &App, e: Entity) -> &bevy_fracture::sim::Body {
    &app.world().get::<SimBody>(e).expect("a simulated body").0
}

fn momentum(b: &bevy_fracture::sim::Body) -> SimVec3 {
    (0..b.node_count()).map(|i| b.velocity(i) * b.node_mass(i)).sum()
}

#[test]
fn a_body_dropped_on_rapier_ground_comes_to_rest_on_it_without_penetrating() {
    let mut app = app(Vec3::new(0.0, -9.81, 0.0), true);
    app.world_mut().spawn((
        RigidBody::Fixed,
        Collider::cuboid(5.0, 0.1, 5.0),
        Transform::from_xyz(0.0, -0.1, 0.0),
    ));
    let size = 0.2;
    let material = ElasticMaterial::new(1e7, 0.3, 1000.0)
        .with_damping(bevy_fracture::sim::Damping::Rayleigh { alpha: 0.0, beta: 0.01 });
    let e = app
        .world_mut()
        .spawn((cube(size, 3, material), Transform::from_xyz(0.0, 0.5, 0.0)))
        .id();
    let mut deepest: f64 = 0.0;
    for _ in 0..120 {
        app.update();
        let low = body(&app, e)
            .surface_positions()
            .iter()
            .map(|p| p.y)
            .fold(f64::INFINITY, f64::min);
        deepest = deepest.max(-low);
    }
    assert!(app.world().resource::<RapierBridge>().active);
    let b = body(&app, e);
    assert!(deepest < 0.01 * size, "penetrated {deepest} m (> 1 % of {size} m)");
    let low = b.surface_positions().iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    assert!(low.abs() < 0.01 * size, "rests at {low} m, not on the ground");
    // Falling 0.4 m takes 0.29 s; 2 s later it is at rest (or asleep).
    assert!(
        b.kinetic_energy() < 1e-6 * b.total_mass() || app.world().get::<bevy_fracture::prelude::Sleeping>(e).is_some(),
        "kinetic energy {} J after 2 s",
        b.kinetic_energy()
    );
    let timings = app.world().resource::<FractureTimings>();
    assert!(timings.contacts > 0 && timings.contact_s > 0.0);
}

#[test]
fn a_body_pushes_a_dynamic_rapier_box_and_momentum_is_conserved() {
    let mut app = app(Vec3::ZERO, true);
    // A 0.2 m box of 8 kg at rest, 0.5 m to the right.
    let rigid = app
        .world_mut()
        .spawn((
            RigidBody::Dynamic,
            Collider::cuboid(0.1, 0.1, 0.1),
            ColliderMassProperties::Mass(8.0),
            Friction::coefficient(0.0),
            Velocity::zero(),
            Transform::from_xyz(0.5, 0.0, 0.0),
        ))
        .id();
    // A stiff 0.2 m cube of 8 kg moving right at 2 m/s.
    let material = ElasticMaterial::new(1e8, 0.3, 1000.0);
    let e = app
        .world_mut()
        .spawn((
            cube(0.2, 2, material).with_velocity(Vec3::new(2.0, 0.0, 0.0)),
            Transform::from_xyz(0.0, 0.0, 0.0),
        ))
        .id();
    app.update();
    let p0 = momentum(body(&app, e)).x;
    for _ in 0..40 {
        app.update();
    }
    let v_rigid = app.world().get::<Velocity>(rigid).unwrap().linear;
    let p_body = momentum(body(&app, e)).x;
    let p_rigid = 8.0 * v_rigid.x as f64;
    assert!(v_rigid.x > 0.5, "the rigid box was not pushed: {v_rigid}");
    assert!(
        ((p_body + p_rigid) - p0).abs() < 0.02 * p0,
        "momentum before {p0} kg·m/s, after {} (body {p_body}, box {p_rigid})",
        p_body + p_rigid
    );
    // Equal masses, inelastic at worst: the box ends no faster than the body started.
    assert!(v_rigid.x < 2.0 * 1.02, "the box gained energy: {v_rigid}");
}

#[test]
fn without_rapier_the_bridge_is_off_and_bodies_fall_freely() {
    let mut app = app(Vec3::new(0.0, -9.81, 0.0), false);
    let e = app
        .world_mut()
        .spawn((
            cube(0.2, 2, ElasticMaterial::new(1e7, 0.3, 1000.0)),
            Transform::from_xyz(0.0, 0.5, 0.0),
        ))
        .id();
    for _ in 0..60 {
        app.update();
    }
    assert!(!app.world().resource::<RapierBridge>().active);
    // 1 s of free fall: 4.9 m.
    assert!(body(&app, e).center_of_mass().y < -4.0);
}
