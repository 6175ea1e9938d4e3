//! The paper's Fig. 1 scene in a headless app with bevy_rapier3d's real plugin: a
//! torus (major radius 0.5 m, minor 0.2 m, about 2,000 tetrahedra, tilted 30°) dropped
//! 1 m onto rapier ground at the game's 60 Hz. Tough, it bounces intact; soft, it
//! deforms and recovers. Nothing ends below the ground by more than 1 % of its size,
//! and it comes to rest. Glass breaks: the impact's stress, analysed at the
//! impact's own time scale, exceeds its strength (at the game's step alone it does
//! not).

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_fracture::prelude::*;
use bevy_fracture::sim::mesh::{self, Resolution};
use bevy_rapier3d::prelude::*;

const MAJOR: f64 = 0.5;
const MINOR: f64 = 0.2;
const SIZE: f64 = 2.0 * (MAJOR + MINOR);

fn drop(material: ElasticMaterial, hz: f64, restitution: f32) -> (App, Entity) {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        TransformPlugin,
        FracturePlugins::default(),
        RapierPhysicsPlugin::<NoUserData>::default().in_fixed_schedule(),
    ));
    // Corotational elements: the torus turns 30° as it falls flat, and a linear
    // element swells (and stresses) when it turns.
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / hz)))
        .insert_resource(Time::<Fixed>::from_hz(hz))
        .insert_resource(FractureSettings {
            model: bevy_fracture::sim::ElementModel::Corotational,
            ..default()
        });
    app.finish();
    app.cleanup();
    app.update();
    app.world_mut().spawn((
        RigidBody::Fixed,
        Collider::cuboid(20.0, 0.5, 20.0),
        Restitution {
            coefficient: restitution,
            combine_rule: CoefficientCombineRule::Max,
        },
        Transform::from_xyz(0.0, -0.5, 0.0),
    ));
    let torus = mesh::torus(MAJOR, MINOR, Resolution::TargetTets(2000)).unwrap();
    let tilt = Quat::from_rotation_x(30f32.to_radians());
    // The tilted torus's lowest node below its centre.
    let lowest = -torus
        .nodes()
        .iter()
        .map(|p| (tilt * Vec3::new(p.x as f32, p.y as f32, p.z as f32)).y)
        .fold(f32::INFINITY, f32::min);
    let e = app
        .world_mut()
        .spawn((
            FracturableBody::new(torus, material),
            Transform::from_xyz(0.0, lowest + 1.0, 0.0).with_rotation(tilt),
        ))
        .id();
    (app, e)
}

/// Per body: (entity, mass kg, lowest point m, kinetic energy J).
fn bodies(app: &mut App) -> Vec<(Entity, f64, f64, f64)> {
    let world = app.world_mut();
    let mut q = world.query::<(Entity, &SimBody)>();
    q.iter(world)
        .map(|(e, b)| (e, b.0.total_mass(), lowest(&b.0), b.0.kinetic_energy()))
        .collect()
}

fn lowest(b: &bevy_fracture::sim::Body) -> f64 {
    b.contact_points().iter().map(|p| p.y).fold(f64::INFINITY, f64::min)
}

/// Runs `seconds`; returns the deepest any body went below the ground, m.
fn run(app: &mut App, hz: f64, seconds: f64, mut each: impl FnMut(&mut App)) -> f64 {
    let mut deepest: f64 = 0.0;
    for _ in 0..(seconds * hz) as usize {
        app.update();
        for (_, _, low, _) in bodies(app) {
            deepest = deepest.max(-low);
        }
        each(app);
    }
    deepest
}

fn at_rest(app: &mut App) -> bool {
    bodies(app)
        .iter()
        .all(|&(e, mass, _, ke)| ke < 1e-4 * mass || app.world().get::<bevy_fracture::prelude::Sleeping>(e).is_some())
}

#[test]
fn a_tough_torus_bounces_intact() {
    // Glass's stiffness with 2 GPa strength, on ground of restitution 1 (combined
    // with the body's 0 by the mean: 0.5).
    let material = ElasticMaterial::new(70e9, 0.22, 2500.0).with_fracture_stress(2e9);
    let hz = 60.0;
    let (mut app, e) = drop(material, hz, 1.0);
    let (mut fastest_down, mut fastest_up) = (0.0f64, 0.0f64);
    let deepest = run(&mut app, hz, 3.0, |app| {
        let b = &app.world().get::<SimBody>(e).unwrap().0;
        let m = b.total_mass();
        let vy: f64 = (0..b.node_count())
            .map(|i| b.velocity(i).y * b.node_mass(i))
            .sum::<f64>()
            / m;
        fastest_down = fastest_down.max(-vy);
        fastest_up = fastest_up.max(vy);
    });
    assert_eq!(bodies(&mut app).len(), 1, "it broke");
    // Falling 1 m: 4.4 m/s; it leaves the ground at a good part of that.
    assert!(fastest_down > 4.0, "fell at only {fastest_down} m/s");
    assert!(fastest_up > 0.4 * fastest_down, "bounced up at only {fastest_up} m/s");
    assert!(deepest < 0.01 * SIZE, "went {deepest} m below the ground");
    assert!(at_rest(&mut app), "not at rest 3 s after the drop");
}

#[test]
fn a_soft_torus_deforms_on_impact_and_recovers_its_shape() {
    // A soft rubber: E = 1 MPa (it sags 0.5 % under its own weight lying flat).
    let material = ElasticMaterial::new(1e6, 0.4, 1100.0)
        .with_damping(bevy_fracture::sim::Damping::Rayleigh { alpha: 0.0, beta: 0.01 });
    let hz = 60.0;
    let (mut app, e) = drop(material, hz, 0.0);
    let shape = |app: &App| {
        // Distances of the nodes from their centre of mass: a rigid motion keeps them.
        let b = &app.world().get::<SimBody>(e).unwrap().0;
        let c = b.center_of_mass();
        b.positions().iter().map(|p| (p - c).norm()).collect::<Vec<f64>>()
    };
    let rest = shape(&app);
    let change = |now: &[f64]| now.iter().zip(&rest).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / (MAJOR + MINOR);
    let mut most: f64 = 0.0;
    let deepest = run(&mut app, hz, 4.0, |app| most = most.max(change(&shape(app))));
    let end = change(&shape(&app));
    // It squashes visibly on impact, then springs back to within 1 % of its size
    // (the rest is its sag under its own weight on the ground).
    assert!(most > 0.05, "deformed only {:.1} % of its size", 100.0 * most);
    assert!(
        end < 0.01,
        "kept {:.2} % of its deformation (at most {:.2} %)",
        100.0 * end,
        100.0 * most
    );
    assert!(deepest < 0.01 * SIZE, "went {deepest} m below the ground");
    assert!(at_rest(&mut app), "not at rest 4 s after the drop");
}

/// Total mass of the scene's bodies, FEM and rigid, kg.
fn total_mass(app: &mut App) -> f64 {
    let world = app.world_mut();
    let fem: f64 = world.query::<&SimBody>().iter(world).map(|b| b.0.total_mass()).sum();
    let rigid: f64 = world.query::<&RigidFragment>().iter(world).map(|f| f.mass()).sum();
    fem + rigid
}

fn count(app: &mut App) -> usize {
    let world = app.world_mut();
    world.query::<&SimBody>().iter(world).count() + world.query::<&RigidFragment>().iter(world).count()
}

#[test]
fn a_glass_torus_dropped_1_m_breaks_and_its_pieces_come_to_rest_on_the_ground() {
    let hz = 60.0;
    // At the game's step alone the implicit step spreads the impact over 1/60 s and
    // the glass never reaches its strength.
    let (mut app, _) = drop(ElasticMaterial::glass(), hz, 0.0);
    app.world_mut().resource_mut::<FractureSettings>().contact.impact = bevy_fracture::sim::contact::ImpactStress::Off;
    run(&mut app, hz, 1.0, |_| {});
    assert_eq!(count(&mut app), 1, "broke without the impact analysis");
    // Analysed over the impact's own duration (2L/c), the landing cracks it.
    let (mut app, _) = drop(ElasticMaterial::glass(), hz, 0.0);
    let mass = total_mass(&mut app);
    let mut deepest: f64 = 0.0;
    let mut undrawn = 0;
    run(&mut app, hz, 2.5, |app| {
        let world = app.world_mut();
        for b in world.query::<&SimBody>().iter(world) {
            // Every piece is material of the torus, with its surface to draw (none is
            // a piece of the lattice scaffolding outside the surface alone).
            if b.0.mesh().surface().triangles.is_empty() {
                undrawn += 1;
                continue;
            }
            let low =
                b.0.surface_positions()
                    .iter()
                    .map(|p| p.y)
                    .fold(f64::INFINITY, f64::min);
            deepest = deepest.max(-low);
        }
    });
    let pieces = count(&mut app);
    assert!(pieces >= 2, "did not break ({pieces} body)");
    assert_eq!(undrawn, 0, "bodies with no surface");
    let after = total_mass(&mut app);
    assert!((after - mass).abs() < 1e-9 * mass, "mass {mass} → {after} kg");
    assert!(deepest < 0.01 * SIZE, "a piece went {deepest} m below the ground");
    let world = app.world_mut();
    let moving: Vec<f64> = world
        .query::<(&SimBody, Has<bevy_fracture::prelude::Sleeping>)>()
        .iter(world)
        .filter(|(_, asleep)| !asleep)
        .map(|(b, _)| b.0.kinetic_energy() / b.0.total_mass())
        .filter(|&ke| ke >= 1e-4)
        .collect();
    assert!(
        moving.is_empty(),
        "pieces still moving 2.5 s after the drop: {moving:?} J/kg"
    );
}
