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

/// How deep the surface vertices of `a` are inside the closed surface of `b`, m (the
/// deepest; 0 when none is inside).
fn penetration(a: &bevy_fracture::sim::Body, b: &bevy_fracture::sim::Body) -> f64 {
    use bevy_rapier3d::rapier::parry::math::Pose;
    use bevy_rapier3d::rapier::parry::query::PointQuery;
    use bevy_rapier3d::rapier::parry::shape::{TriMesh, TriMeshFlags};
    let glam = |p: &SimVec3| Vec3::new(p.x as f32, p.y as f32, p.z as f32);
    let vertices = b.surface_positions().iter().map(glam).collect();
    let mesh = TriMesh::with_flags(vertices, b.mesh().surface().triangles.clone(), TriMeshFlags::ORIENTED).unwrap();
    a.surface_positions()
        .iter()
        .map(|p| {
            let p = glam(p);
            if mesh.contains_point(&Pose::IDENTITY, p) {
                mesh.distance_to_point(&Pose::IDENTITY, p, false) as f64
            } else {
                0.0
            }
        })
        .fold(0.0, f64::max)
}

#[test]
fn two_bodies_collide_without_passing_through_each_other_and_keep_their_momentum() {
    // Head-on, no gravity: a 0.2 m cube at +2 m/s meets a 0.3 m cube at −1 m/s.
    // Corotational elements: the impact turns them a little, and a linear element
    // swells when it turns, which would read as overlap.
    let mut app = app(Vec3::ZERO, true);
    app.world_mut().resource_mut::<FractureSettings>().model = bevy_fracture::sim::ElementModel::Corotational;
    let material = ElasticMaterial::new(1e7, 0.3, 1000.0);
    let left = app
        .world_mut()
        .spawn((
            cube(0.2, 3, material).with_velocity(Vec3::new(2.0, 0.0, 0.0)),
            Transform::from_xyz(-0.3, 0.0, 0.0),
        ))
        .id();
    let right = app
        .world_mut()
        .spawn((
            cube(0.3, 3, material).with_velocity(Vec3::new(-1.0, 0.0, 0.0)),
            Transform::from_xyz(0.3, 0.0, 0.0),
        ))
        .id();
    app.update();
    let total = |app: &App| momentum(body(app, left)) + momentum(body(app, right));
    let energy = |app: &App| body(app, left).kinetic_energy() + body(app, right).kinetic_energy();
    let (p0, e0) = (total(&app), energy(&app));
    let mut overlap: f64 = 0.0;
    for _ in 0..60 {
        app.update();
        let (a, b) = (body(&app, left), body(&app, right));
        overlap = overlap.max(penetration(a, b)).max(penetration(b, a));
    }
    // They met (0.35 m apart at 3 m/s closing: within 0.12 s) and stayed apart.
    assert!(
        overlap < 0.01 * 0.2,
        "a vertex went {overlap} m deep into the other body"
    );
    let v = |e: Entity| momentum(body(&app, e)).x / body(&app, e).total_mass();
    assert!(
        v(left) < 2.0 - 0.5 && v(right) > -1.0 + 0.5,
        "they did not push each other: {} {}",
        v(left),
        v(right)
    );
    assert!(
        v(left) <= v(right) + 1e-3,
        "still approaching: {} {}",
        v(left),
        v(right)
    );
    let p1 = total(&app);
    let scale = 2.0 * body(&app, left).total_mass();
    assert!((p1 - p0).norm() < 0.02 * scale, "momentum {p0:?} before, {p1:?} after");
    assert!(
        energy(&app) <= e0 * 1.001,
        "kinetic energy grew: {e0} → {}",
        energy(&app)
    );
}

#[test]
fn a_sleeping_body_found_deep_inside_an_awake_one_is_woken() {
    // No gravity, nothing moving: a cube 3 cm into a sleeping one (as a crack that just
    // opened can leave two pieces). The sleeper's corners are that deep inside the
    // awake cube, past what contact holds: it is woken, so both sides part it.
    let mut app = app(Vec3::ZERO, true);
    let material = ElasticMaterial::new(1e7, 0.3, 1000.0);
    let sleeper = app
        .world_mut()
        .spawn((cube(0.2, 3, material), Transform::default()))
        .id();
    app.world_mut()
        .spawn((cube(0.2, 3, material), Transform::from_xyz(0.17, 0.0, 0.0)));
    app.update();
    app.world_mut()
        .entity_mut(sleeper)
        .insert(bevy_fracture::prelude::Sleeping);
    app.update();
    assert!(
        app.world().get::<bevy_fracture::prelude::Sleeping>(sleeper).is_none(),
        "a sleeper 3 cm inside an awake body stayed asleep"
    );
}

#[test]
fn a_body_meeting_a_sleeping_bodys_corner_with_its_face_does_not_sink_into_it() {
    // No gravity: a sleeping cube (a fixed obstacle) turned to point a corner at a
    // cube drifting onto it face first, the corner striking between the face's
    // contact samples. Only the sleeper's corner sees the contact; it holds the face
    // (and its push wakes the sleeper) instead of sinking in until the overlap does.
    let mut app = app(Vec3::ZERO, true);
    let material = ElasticMaterial::new(1e7, 0.3, 1000.0);
    let turn = Quat::from_rotation_arc(Vec3::ONE.normalize(), Vec3::X);
    let sleeper = app
        .world_mut()
        .spawn((cube(0.2, 3, material), Transform::from_rotation(turn)))
        .id();
    let mover = app
        .world_mut()
        .spawn((
            cube(0.2, 3, material).with_velocity(Vec3::new(-0.5, 0.0, 0.0)),
            Transform::from_xyz(0.3, 0.011, 0.017),
        ))
        .id();
    app.update();
    app.world_mut()
        .entity_mut(sleeper)
        .insert(bevy_fracture::prelude::Sleeping);
    let mut deepest: f64 = 0.0;
    let mut woke = false;
    for _ in 0..30 {
        app.update();
        deepest = deepest.max(penetration(body(&app, sleeper), body(&app, mover)));
        woke |= app.world().get::<bevy_fracture::prelude::Sleeping>(sleeper).is_none();
    }
    // The corner (0.173 m out) meets the face (0.2 m out) after 0.05 s.
    let v = momentum(body(&app, mover)).x / body(&app, mover).total_mass();
    assert!(v > -0.4, "the face never met the corner: {v} m/s");
    assert!(woke, "the push did not wake the sleeper");
    let margin = bevy_fracture::sim::contact::ContactSettings::default().margin;
    assert!(deepest < margin, "the corner went {deepest} m into the face");
}

/// How deep `point` is inside the closed surface of `b`, m (0 when outside).
fn depth_inside(point: Vec3, b: &bevy_fracture::sim::Body) -> f64 {
    use bevy_rapier3d::rapier::parry::math::Pose;
    use bevy_rapier3d::rapier::parry::query::PointQuery;
    use bevy_rapier3d::rapier::parry::shape::{TriMesh, TriMeshFlags};
    let glam = |p: &SimVec3| Vec3::new(p.x as f32, p.y as f32, p.z as f32);
    let vertices = b.surface_positions().iter().map(glam).collect();
    let mesh = TriMesh::with_flags(vertices, b.mesh().surface().triangles.clone(), TriMeshFlags::ORIENTED).unwrap();
    if mesh.contains_point(&Pose::IDENTITY, point) {
        mesh.distance_to_point(&Pose::IDENTITY, point, false) as f64
    } else {
        0.0
    }
}

#[test]
fn a_rapier_boxs_corner_meeting_a_bodys_face_does_not_sink_into_it_and_pushes_the_box() {
    // No gravity: a rapier box (8 kg when dynamic) turned to point a corner at an 8 kg
    // cube drifting onto it face first, the corner striking between the face's
    // contact samples (vertices and edge midpoints), where no vertex of the cube
    // meets the box. The corner holds the face instead of sinking in until the box's
    // faces meet the cube's edges; a dynamic box is pushed away, momentum kept.
    // Returns the deepest the corner went into the cube, m, the box's final velocity
    // and the total momentum before and after, kg·m/s.
    let run = |dynamic: bool| {
        let mut app = app(Vec3::ZERO, true);
        let turn = Quat::from_rotation_arc(Vec3::ONE.normalize(), Vec3::X);
        let rigid = app
            .world_mut()
            .spawn((
                if dynamic { RigidBody::Dynamic } else { RigidBody::Fixed },
                Collider::cuboid(0.1, 0.1, 0.1),
                ColliderMassProperties::Mass(8.0),
                Friction::coefficient(0.0),
                Velocity::zero(),
                Transform::from_rotation(turn),
            ))
            .id();
        let material = ElasticMaterial::new(1e7, 0.3, 1000.0);
        let mover = app
            .world_mut()
            .spawn((
                cube(0.2, 2, material).with_velocity(Vec3::new(-0.5, 0.0, 0.0)),
                Transform::from_xyz(0.3, 0.011, 0.017),
            ))
            .id();
        app.update();
        let p0 = momentum(body(&app, mover)).x;
        let mut deepest: f64 = 0.0;
        for _ in 0..30 {
            app.update();
            // The corner pointing at the cube: (0.1, 0.1, 0.1) turned onto +x.
            let corner = app
                .world()
                .get::<Transform>(rigid)
                .unwrap()
                .transform_point(Vec3::splat(0.1));
            deepest = deepest.max(depth_inside(corner, body(&app, mover)));
        }
        let v = app.world().get::<Velocity>(rigid).unwrap().linear;
        let p = momentum(body(&app, mover)).x + if dynamic { 8.0 * v.x as f64 } else { 0.0 };
        (deepest, v, p0, p)
    };
    let margin = bevy_fracture::sim::contact::ContactSettings::default().margin;
    // The corner (0.173 m out) meets the face (0.2 m out) after 0.05 s.
    let (deepest, _, p0, p) = run(false);
    assert!(p > 0.5 * p0, "the face never met the fixed corner: {p} kg·m/s");
    assert!(deepest < margin, "the corner went {deepest} m into the face");
    let (deepest, v, p0, p) = run(true);
    assert!(v.x < -0.1, "the box was not pushed: {v}");
    assert!(
        (p - p0).abs() < 0.02 * p0.abs(),
        "momentum {p0} kg·m/s before, {p} after"
    );
    // Rapier moves the box before the fracture step and takes the step's impulses in
    // its next one, so a pushed box lags the face by a step of its motion.
    let lag = v.length() as f64 / 60.0;
    assert!(
        deepest < margin + lag,
        "the corner went {deepest} m into the face ({lag} m of lag)"
    );
}

/// Under gravity: a stiff 0.2 m cube on rapier ground (its top at 0.2 m), asleep
/// when `asleep`, and a 1 kg rapier box of 0.1 m whose bottom is `gap` m above the
/// cube's top. Returns the app, the cube and the box.
fn box_over_cube(asleep: bool, gap: f32) -> (App, Entity, Entity) {
    let mut app = app(Vec3::new(0.0, -9.81, 0.0), true);
    app.world_mut().spawn((
        RigidBody::Fixed,
        Collider::cuboid(5.0, 0.1, 5.0),
        Transform::from_xyz(0.0, -0.1, 0.0),
    ));
    let material = ElasticMaterial::new(1e8, 0.3, 1000.0);
    let cube_e = app
        .world_mut()
        .spawn((cube(0.2, 2, material), Transform::from_xyz(0.0, 0.1, 0.0)))
        .id();
    if asleep {
        app.update();
        app.world_mut()
            .entity_mut(cube_e)
            .insert(bevy_fracture::prelude::Sleeping);
    }
    let rigid = app
        .world_mut()
        .spawn((
            RigidBody::Dynamic,
            Collider::cuboid(0.05, 0.05, 0.05),
            ColliderMassProperties::Mass(1.0),
            Velocity::zero(),
            Transform::from_xyz(0.02, 0.2 + 0.05 + gap, 0.01),
        ))
        .id();
    (app, cube_e, rigid)
}

/// How far the box of [`box_over_cube`] is below the cube's top, m (negative above).
fn box_sunk(app: &App, cube_e: Entity, rigid: Entity) -> f64 {
    let top = body(app, cube_e)
        .surface_positions()
        .iter()
        .map(|p| p.y)
        .fold(f64::NEG_INFINITY, f64::max);
    top - (app.world().get::<Transform>(rigid).unwrap().translation.y as f64 - 0.05)
}

#[test]
fn a_rapier_box_dropped_on_a_sleeping_body_wakes_it_and_rests_on_it() {
    // The cube asleep (a fixed obstacle, and rapier does not see it), the box dropped
    // 3 cm onto its top face: the box's corners nearing the sleeper wake it, and its
    // corner contacts then hold the box up instead of letting it fall through to the
    // ground.
    let (mut app, sleeper, rigid) = box_over_cube(true, 0.03);
    let mut woke = false;
    for _ in 0..90 {
        app.update();
        woke |= app.world().get::<bevy_fracture::prelude::Sleeping>(sleeper).is_none();
    }
    assert!(woke, "the box sank into the sleeper without waking it");
    let sunk = box_sunk(&app, sleeper, rigid);
    assert!(sunk < 0.005, "the box rests {sunk} m into the body");
}

#[test]
fn a_rapier_box_resting_on_a_body_falls_asleep_with_it() {
    // The box set on the awake cube: the cube's contacts hold it up with an impulse
    // every step. Held so, the box comes to rest and rapier puts it to sleep, as on a
    // collider, and the cube under it sleeps too; neither is kept awake by the other.
    let (mut app, cube_e, rigid) = box_over_cube(false, 0.001);
    for _ in 0..360 {
        app.update();
    }
    let asleep = app
        .world_mut()
        .run_system_cached_with(
            |In(e): In<Entity>, c: ReadRapierContext| {
                let c = c.single().unwrap();
                let handle = c.rigidbody_set.entity2body()[&e];
                c.rigidbody_set.bodies[handle].is_sleeping()
            },
            rigid,
        )
        .unwrap();
    assert!(asleep, "rapier never put the box resting on the cube to sleep");
    assert!(
        app.world().get::<bevy_fracture::prelude::Sleeping>(cube_e).is_some(),
        "the cube under the box is awake after 6 s"
    );
    let sunk = box_sunk(&app, cube_e, rigid);
    assert!(sunk < 0.005, "the box rests {sunk} m into the cube");
}

#[test]
fn a_body_stacked_on_another_rests_on_it() {
    let mut app = app(Vec3::new(0.0, -9.81, 0.0), true);
    app.world_mut().spawn((
        RigidBody::Fixed,
        Collider::cuboid(5.0, 0.1, 5.0),
        Transform::from_xyz(0.0, -0.1, 0.0),
    ));
    let material = ElasticMaterial::new(1e7, 0.3, 1000.0)
        .with_damping(bevy_fracture::sim::Damping::Rayleigh { alpha: 0.0, beta: 0.01 });
    let lower = app
        .world_mut()
        .spawn((cube(0.3, 3, material), Transform::from_xyz(0.0, 0.16, 0.0)))
        .id();
    let upper = app
        .world_mut()
        .spawn((cube(0.2, 3, material), Transform::from_xyz(0.03, 0.5, 0.0)))
        .id();
    let low = |b: &bevy_fracture::sim::Body| b.surface_positions().iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    let high = |b: &bevy_fracture::sim::Body| {
        b.surface_positions()
            .iter()
            .map(|p| p.y)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let mut sink: f64 = 0.0;
    for _ in 0..120 {
        app.update();
        sink = sink.max(penetration(body(&app, upper), body(&app, lower)));
    }
    assert!(
        sink < 0.01 * 0.2,
        "a vertex of the upper body went {sink} m into the lower"
    );
    let gap = low(body(&app, upper)) - high(body(&app, lower));
    assert!(gap < 0.01 * 0.2, "the upper body floats {gap} m above the lower");
    let ke = body(&app, upper).kinetic_energy();
    assert!(
        ke < 1e-6 * body(&app, upper).total_mass()
            || app.world().get::<bevy_fracture::prelude::Sleeping>(upper).is_some(),
        "the upper body still moves: {ke} J"
    );
}

/// A free fragment (as fracture leaves one) of a stiff 0.2 m cube, 8 kg.
fn fragment(velocity: Vec3, at: Vec3) -> impl Bundle {
    fragment_of(ElasticMaterial::new(1e8, 0.3, 1000.0), velocity, at)
}

/// A free fragment of a 0.2 m cube of `material`.
fn fragment_of(material: ElasticMaterial, velocity: Vec3, at: Vec3) -> impl Bundle {
    let body = cube(0.2, 2, material).with_velocity(velocity);
    let root = body.mesh.clone();
    (
        body,
        Fragment {
            parent: Entity::PLACEHOLDER,
            root_mesh: root,
        },
        Transform::from_translation(at),
    )
}

#[test]
fn a_relaxed_fragment_becomes_a_rapier_rigid_body_with_its_mass_and_momentum() {
    let mut app = app(Vec3::ZERO, true);
    let e = app
        .world_mut()
        .spawn(fragment(Vec3::new(1.0, 0.5, 0.0), Vec3::ZERO))
        .id();
    app.update();
    let (mass, p0) = (body(&app, e).total_mass(), momentum(body(&app, e)));
    for _ in 0..60 {
        app.update();
    }
    let rigid = app
        .world()
        .get::<RigidFragment>(e)
        .expect("handed to rapier after 0.5 s relaxed");
    assert!((rigid.mass() - mass).abs() < 1e-12 * mass);
    assert!(app.world().get::<SimBody>(e).is_none(), "no longer stepped as FEM");
    let context = app.world_mut().run_system_cached(|c: ReadRapierContext| {
        let c = c.single().unwrap();
        c.rigidbody_set
            .bodies
            .iter()
            .map(|(_, rb)| (rb.mass(), rb.linvel()))
            .next()
            .unwrap()
    });
    let (rapier_mass, v) = context.unwrap();
    assert!(
        ((rapier_mass as f64) - mass).abs() < 1e-5 * mass,
        "rapier mass {rapier_mass} kg, FEM {mass} kg"
    );
    let p = SimVec3::new(v.x as f64, v.y as f64, v.z as f64) * mass;
    assert!((p - p0).norm() < 1e-5 * p0.norm(), "momentum {p0:?} became {p:?}");
}

#[test]
fn intact_bodies_go_to_rapier_only_when_asked_and_pinned_bodies_never() {
    // The same relaxed 0.2 m cube drifting at 1 m/s for 1 s: as a fragment it is
    // handed over; intact, only with `whole_bodies`; pinned (and so at rest), never:
    // rapier would let it go.
    let handed = |fragment_of: bool, whole: bool, pinned: bool| {
        let mut app = app(Vec3::ZERO, true);
        app.world_mut().resource_mut::<FractureSettings>().rigidify.whole_bodies = whole;
        let v = if pinned { Vec3::ZERO } else { Vec3::new(1.0, 0.0, 0.0) };
        let mut spec = cube(0.2, 2, ElasticMaterial::new(1e8, 0.3, 1000.0)).with_velocity(v);
        if pinned {
            spec = spec.with_pin(PinRegion::Nodes(vec![0]));
        }
        let root = spec.mesh.clone();
        let mut e = app.world_mut().spawn((spec, Transform::default()));
        if fragment_of {
            e.insert(Fragment {
                parent: Entity::PLACEHOLDER,
                root_mesh: root,
            });
        }
        let e = e.id();
        for _ in 0..60 {
            app.update();
        }
        let rigid = app.world().get::<RigidFragment>(e).is_some();
        assert_ne!(rigid, app.world().get::<SimBody>(e).is_some(), "one of FEM and rigid");
        rigid
    };
    assert!(handed(true, false, false), "a relaxed fragment stayed FEM");
    assert!(
        !handed(false, false, false),
        "an intact body was handed over by default"
    );
    assert!(
        handed(false, true, false),
        "whole_bodies did not hand the intact body over"
    );
    assert!(!handed(true, true, true), "a pinned fragment was handed over");
}

/// The U of the hull tests: 0.3 × 0.2 × 0.1 m, a 0.1 m notch in the middle of its top.
fn u_shape() -> FracturableBody {
    let keep = |i: usize, j: usize, _k: usize| !(i == 1 && j == 1);
    let mesh =
        bevy_fracture::sim::mesh::box_lattice_where(SimVec3::zeros(), SimVec3::new(0.3, 0.2, 0.1), [3, 2, 1], keep)
            .unwrap();
    FracturableBody::new(mesh, ElasticMaterial::new(1e8, 0.3, 1000.0))
}

/// Whether `e` was handed to rapier, and whether its collider is a triangle mesh (its
/// own surface) rather than a convex hull.
fn handed_with_mesh(app: &App, e: Entity) -> (bool, bool) {
    let rigid = app.world().get::<RigidFragment>(e).is_some();
    assert_ne!(rigid, app.world().get::<SimBody>(e).is_some(), "one of FEM and rigid");
    let mesh = app
        .world()
        .get::<Collider>(e)
        .is_some_and(|c| c.raw.as_trimesh().is_some());
    (rigid, mesh)
}

#[test]
fn a_concave_body_whose_hull_would_reach_into_a_collider_goes_over_with_its_own_surface() {
    // The U at rest, with a fixed post standing in its notch 2 cm clear of every face:
    // the FEM body never touches it, but its convex hull would hold the post 8 cm deep,
    // and rapier would push the two apart. It is handed over with its own surface as
    // a triangle mesh, which holds nothing; without the post, with its hull.
    let handed = |post: bool| {
        let mut app = app(Vec3::ZERO, true);
        app.world_mut().resource_mut::<FractureSettings>().rigidify.whole_bodies = true;
        let e = app.world_mut().spawn((u_shape(), Transform::default())).id();
        if post {
            app.world_mut().spawn((
                RigidBody::Fixed,
                Collider::cuboid(0.03, 0.05, 0.08),
                Transform::from_xyz(0.15, 0.17, 0.05),
            ));
        }
        for _ in 0..60 {
            app.update();
        }
        handed_with_mesh(&app, e)
    };
    assert_eq!(handed(false), (true, false), "the relaxed U went over with its hull");
    assert_eq!(
        handed(true),
        (true, true),
        "the U went over with its surface around the post"
    );
}

#[test]
fn a_concave_body_is_not_handed_over_with_a_hull_around_a_body_still_in_fem() {
    // The U at rest with a small FEM cube (6 cm, tough, not handed over: it is pinned
    // to stay in FEM) floating in its notch 2 cm clear of every face. Rapier does not
    // see the cube, so only the hand-over can know the U's hull would hold it, 4 cm
    // deep: the cube, inside a rigid neighbour, would be pushed out of it. The U goes
    // over with its own surface, and the cube stays where it was.
    let mut app = app(Vec3::ZERO, true);
    {
        let mut settings = app.world_mut().resource_mut::<FractureSettings>();
        settings.rigidify.whole_bodies = true;
        // Awake, as a piece in a heap that something keeps moving is.
        settings.sleep_speed = 0.0;
    }
    let u = app.world_mut().spawn((u_shape(), Transform::default())).id();
    let small = app
        .world_mut()
        .spawn((
            cube(0.06, 2, ElasticMaterial::new(1e9, 0.3, 1000.0)),
            Transform::from_xyz(0.15, 0.15, 0.05),
        ))
        .id();
    app.update();
    let start = body(&app, small).center_of_mass();
    app.world_mut()
        .get_mut::<SimBody>(small)
        .expect("the cube is simulated")
        .0
        .pin_nodes([0]);
    for _ in 0..90 {
        app.update();
    }
    assert_eq!(
        handed_with_mesh(&app, u),
        (true, true),
        "the U went over with its hull around the cube"
    );
    let b = body(&app, small);
    let moved = (b.center_of_mass() - start).norm();
    let speed = (0..b.node_count()).map(|i| b.velocity(i).norm()).fold(0.0, f64::max);
    assert!(
        moved < 1e-4 && speed < 1e-3,
        "the cube was pushed: moved {moved} m, speed {speed} m/s"
    );
}

/// Drops the fragment 0.3 m onto rapier ground sliding at 1 m/s, with or without the
/// hand-over (relaxed after 0.05 s, and never woken); returns where its centre of mass
/// is after 2 s, m.
fn land(rigidify: bool) -> Vec3 {
    land_with(rigidify, f32::INFINITY).0
}

/// [`land`] with a wake threshold; also counts the fragment's returns to FEM.
fn land_with(rigidify: bool, wake: f32) -> (Vec3, usize) {
    let mut app = app(Vec3::new(0.0, -9.81, 0.0), true);
    app.world_mut().resource_mut::<FractureSettings>().rigidify = RigidifySettings {
        enabled: rigidify,
        relax_time: 0.05,
        wake_speed_change: wake,
        ..Default::default()
    };
    app.world_mut().spawn((
        RigidBody::Fixed,
        Collider::cuboid(5.0, 0.1, 5.0),
        Transform::from_xyz(0.0, -0.1, 0.0),
    ));
    let e = app
        .world_mut()
        .spawn(fragment(Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.4, 0.0)))
        .id();
    let (mut ever, mut before, mut woken) = (false, false, 0);
    for _ in 0..120 {
        app.update();
        let rigid = app.world().get::<RigidFragment>(e).is_some();
        if before && !rigid {
            woken += 1;
        }
        before = rigid;
        ever |= rigid;
    }
    assert_eq!(ever, rigidify);
    let at = match app.world().get::<SimBody>(e) {
        Some(b) => {
            let c = b.0.center_of_mass();
            Vec3::new(c.x as f32, c.y as f32, c.z as f32)
        }
        None => app.world().get::<Transform>(e).unwrap().translation,
    };
    (at, woken)
}

#[test]
fn a_rigidified_fragment_lands_where_the_fem_fragment_would() {
    let (fem, rigid) = (land(false), land(true));
    // Both fall 0.3 m (0.25 s, so 0.25 m on at 1 m/s) and stop within centimetres on
    // landing with μ = 0.5 (FEM: the mean of the body's 0.5 and the collider's 0.5;
    // rapier: the colliders' average). Measured: 1.9 cm apart, x = 0.237 and 0.256 m.
    assert!(fem.x > 0.15, "the FEM fragment stopped at {fem}");
    assert!((fem - rigid).length() < 0.02, "FEM at {fem}, rigid at {rigid}");
}

#[test]
fn a_hard_landing_wakes_a_rigid_fragment_back_into_fem_where_it_was() {
    // Rigid while it falls; landing at 2.4 m/s changes its velocity by more than the
    // default 1 m/s, so it goes back to FEM (and, relaxed again, to rapier), coming to
    // rest where the never-rigid one does.
    let (at, woken) = land_with(true, RigidifySettings::default().wake_speed_change);
    assert!(woken >= 1, "the landing did not wake it");
    let fem = land(false);
    assert!((at - fem).length() < 0.02, "woken one at {at}, FEM at {fem}");
}

/// Eight stiff cubes (glass stiffness, 50× its strength) dropped in two tilted layers
/// into a walled 1 m box pile up, tumble onto each other and come to rest: none is
/// launched (a body's speed never exceeds its fall speed), none cracks (the impacts
/// are far below 2 GPa), nothing ends inside the ground or inside another cube by
/// more than 1 % of its size. All bodies are in one contact solve, so each takes
/// exactly the reaction it gives; solved one by one against neighbours standing in as
/// rigid bodies, such a pile flung cubes at 10–20 m/s.
#[test]
fn a_pile_of_stiff_cubes_settles_without_launching_cracking_or_overlapping() {
    let mut app = app(Vec3::new(0.0, -9.81, 0.0), true);
    app.world_mut().resource_mut::<FractureSettings>().model = bevy_fracture::sim::ElementModel::Corotational;
    app.world_mut().spawn((
        RigidBody::Fixed,
        Collider::cuboid(5.0, 0.1, 5.0),
        Transform::from_xyz(0.0, -0.1, 0.0),
    ));
    for (x, z) in [(0.55, 0.0), (-0.55, 0.0), (0.0, 0.55), (0.0, -0.55)] {
        let (hx, hz) = if x != 0.0 { (0.05, 0.6) } else { (0.6, 0.05) };
        app.world_mut().spawn((
            RigidBody::Fixed,
            Collider::cuboid(hx, 0.5, hz),
            Transform::from_xyz(x, 0.5, z),
        ));
    }
    let (size, tough) = (0.2, ElasticMaterial::new(70e9, 0.22, 2500.0).with_fracture_stress(2e9));
    let mut cubes = Vec::new();
    for i in 0..8 {
        let (layer, k) = (i / 4, i % 4);
        let x = if k % 2 == 0 { -0.2 } else { 0.2 } + 0.03 * layer as f32;
        let z = if k < 2 { -0.2 } else { 0.2 };
        let y = 0.5 + 0.4 * layer as f32;
        let tilt = Quat::from_euler(EulerRot::XYZ, 0.3 + 0.2 * k as f32, 0.1 * i as f32, 0.4);
        let e = app
            .world_mut()
            .spawn((cube(size, 2, tough), Transform::from_xyz(x, y, z).with_rotation(tilt)))
            .id();
        cubes.push(e);
    }
    // The top layer falls at most 0.9 m: 4.2 m/s.
    let fall = (2.0f64 * 9.81 * 0.9).sqrt();
    let mut fastest: f64 = 0.0;
    for _ in 0..240 {
        app.update();
        for &e in &cubes {
            let b = body(&app, e);
            fastest = fastest.max(momentum(b).norm() / b.total_mass());
        }
    }
    let world = app.world_mut();
    let bodies = world.query::<&SimBody>().iter(world).count() + world.query::<&RigidFragment>().iter(world).count();
    assert_eq!(bodies, 8, "a cube cracked");
    assert!(
        fastest < fall + 0.5,
        "a cube was launched at {fastest} m/s (falls at {fall})"
    );
    let low = cubes
        .iter()
        .flat_map(|&e| body(&app, e).surface_positions())
        .map(|p| p.y)
        .fold(f64::INFINITY, f64::min);
    assert!(low > -0.01 * size, "a cube is {} m inside the ground", -low);
    let mut overlap: f64 = 0.0;
    for &a in &cubes {
        for &b in &cubes {
            if a != b {
                overlap = overlap.max(penetration(body(&app, a), body(&app, b)));
            }
        }
    }
    assert!(overlap < 0.01 * size, "a cube is {overlap} m inside another");
    let (ke, mass): (f64, f64) = cubes
        .iter()
        .map(|&e| (body(&app, e).kinetic_energy(), body(&app, e).total_mass()))
        .fold((0.0, 0.0), |(k, m), (a, b)| (k + a, m + b));
    assert!(ke < 1e-4 * mass, "still moving after 4 s: {ke} J");
}

#[test]
fn a_relaxed_piece_a_few_millimetres_into_a_collider_goes_over_within_the_overlap_allowance() {
    // The edge of a fixed 4 mm plate, wider than the piece (so its corners are
    // outside), pokes 5 mm into the side of a resting fragment between its vertices
    // and edge midpoints, as a heap's rigid neighbour holds a piece that sank into
    // it: FEM contact does not push the piece away, and its surface reaches 5 mm into
    // the plate. Within a 1 cm allowance it goes over; with none (past 1 %
    // of its size) it stays in FEM, retrying.
    let went_over = |allowance: f32| {
        let mut app = app(Vec3::ZERO, true);
        app.world_mut()
            .resource_mut::<FractureSettings>()
            .rigidify
            .overlap_allowance = allowance;
        let e = app.world_mut().spawn(fragment(Vec3::ZERO, Vec3::ZERO)).id();
        app.world_mut().spawn((
            RigidBody::Fixed,
            Collider::cuboid(0.1, 0.002, 0.2),
            Transform::from_xyz(0.195, 0.025, 0.025),
        ));
        (0..60).any(|_| {
            app.update();
            app.world().get::<RigidFragment>(e).is_some()
        })
    };
    assert!(went_over(0.01), "within the allowance the piece goes to rapier");
    assert!(!went_over(0.0), "past it the piece stays in FEM");
}

/// How deep a narrow fixed rapier beam (along x, 2 cm wide, top at y = 0) gets into a
/// one-cell 0.2 m cube dropped on it turned 45° about z, its lowest edge across the
/// beam with both ends 9 cm beyond it, with `ContactSettings::edge_points` as given.
fn edge_across_beam(edge_points: bool) -> f64 {
    let mut app = app(Vec3::new(0.0, -9.81, 0.0), true);
    app.world_mut().resource_mut::<FractureSettings>().contact.edge_points = edge_points;
    app.world_mut().spawn((
        RigidBody::Fixed,
        Collider::cuboid(1.0, 0.05, 0.01),
        Transform::from_xyz(0.0, -0.05, 0.0),
    ));
    let material = ElasticMaterial::new(1e7, 0.3, 1000.0);
    let e = app
        .world_mut()
        .spawn((
            cube(0.2, 1, material),
            Transform::from_xyz(0.0, 0.2, 0.0).with_rotation(Quat::from_rotation_z(std::f32::consts::FRAC_PI_4)),
        ))
        .id();
    let mut deepest: f64 = 0.0;
    for _ in 0..60 {
        app.update();
        deepest = deepest.max(depth_inside(Vec3::ZERO, body(&app, e)));
    }
    deepest
}

#[test]
fn an_edge_across_a_narrow_collider_is_held_by_its_midpoint() {
    // A coarse body's edge whose ends miss a collider meets it between them: with the
    // edges' midpoints sampled the edge rests on the beam (within the 1 mm contact
    // margin); with its vertices alone nothing holds it and the beam cuts through.
    let held = edge_across_beam(true);
    assert!(
        held < 2e-3,
        "the beam reached {held} m into the cube with edge points on"
    );
    let unheld = edge_across_beam(false);
    assert!(
        unheld > 0.02,
        "the beam reached only {unheld} m into the cube with edge points off"
    );
}

#[test]
fn a_fragment_goes_to_rapier_only_once_its_strain_energy_stays_below_the_threshold() {
    // A soft fragment (E = 100 kPa, 0.2 m) floating still, stretched 10 % along x:
    // implicit Euler rings its strain energy down, and the hand-over waits until the
    // energy per mass has stayed below `max_strain_energy` for `relax_time` (0.5 s,
    // 30 steps), so a lower threshold hands it over later.
    let handed = |threshold: f32| {
        let mut app = app(Vec3::ZERO, true);
        app.world_mut()
            .resource_mut::<FractureSettings>()
            .rigidify
            .max_strain_energy = threshold;
        let soft = ElasticMaterial::new(1e5, 0.3, 1000.0);
        let e = app.world_mut().spawn(fragment_of(soft, Vec3::ZERO, Vec3::ZERO)).id();
        app.update();
        {
            let mut sim = app.world_mut().get_mut::<SimBody>(e).unwrap();
            let c = sim.0.center_of_mass();
            sim.0
                .set_positions(|_, p| c + (p - c).component_mul(&SimVec3::new(1.1, 1.0, 1.0)));
        }
        // Strain energy per mass after each update, while the body is in FEM.
        let mut strain = vec![body(&app, e).elastic_energy() / body(&app, e).total_mass()];
        for _ in 0..300 {
            app.update();
            match app.world().get::<SimBody>(e) {
                Some(b) => strain.push(b.0.elastic_energy() / b.0.total_mass()),
                None => {
                    assert!(app.world().get::<RigidFragment>(e).is_some(), "handed to rapier");
                    return strain;
                }
            }
        }
        panic!("never handed over");
    };
    let mut went = Vec::new();
    for threshold in [1e-2f32, 1e-5] {
        let strain = handed(threshold);
        let t = threshold as f64;
        eprintln!(
            "threshold {threshold:e} J/kg: handed over after {} steps, strain {:.1e} J/kg at first",
            strain.len(),
            strain[0]
        );
        assert!(strain[0] > t, "the stretch strains it past the threshold");
        // The 29 steps before the hand-over's own were all relaxed.
        let relaxed = &strain[strain.len() - 29..];
        assert!(
            relaxed.iter().all(|&s| s <= t),
            "handed over while strained: {relaxed:?}"
        );
        went.push(strain.len());
    }
    assert!(went[1] > went[0], "a lower threshold hands it over later: {went:?}");
}
