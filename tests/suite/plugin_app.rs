//! The plugin in a headless Bevy app (`MinimalPlugins`, manual time): bodies are
//! created by observers, stepped in `FixedUpdate`, written back to their `Mesh`,
//! frozen with a message when they fail, and removed with their component; a blast
//! breaking a body into fragments plays out the same to the bit in two runs.

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_fracture::prelude::*;
use bevy_fracture::sim::Vec3 as SimVec3;
use bevy_fracture::sim::mesh::box_lattice;

fn app() -> App {
    app_with(AssetPlugin::default())
}

/// A headless app stepping at 60 Hz with manual time, on the given asset plugin.
fn app_with(assets: AssetPlugin) -> App {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        assets,
        bevy::mesh::MeshPlugin,
        FracturePlugins::default(),
    ))
    .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_secs_f64(1.0 / 60.0)))
    .insert_resource(Time::<Fixed>::from_hz(60.0));
    app.finish();
    app.cleanup();
    app
}

fn beam() -> FracturableBody {
    let mesh = box_lattice(SimVec3::zeros(), SimVec3::new(1.0, 0.1, 0.1), [10, 1, 1]).unwrap();
    FracturableBody::new(mesh, ElasticMaterial::new(1e6, 0.3, 1000.0)).with_pin(PinRegion::HalfSpace {
        point: Vec3::new(0.001, 0.0, 0.0),
        normal: Vec3::X,
    })
}

#[test]
fn headless_app_steps_a_pinned_beam_in_fixed_update_and_updates_its_mesh() {
    let mut app = app();
    let e = app.world_mut().spawn((beam(), Transform::from_xyz(0.0, 2.0, 0.0))).id();
    assert!(
        app.world().get::<SimBody>(e).is_some(),
        "the observer created the simulation on spawn"
    );
    let handle = app
        .world()
        .get::<FractureMesh>(e)
        .expect("a mesh asset is made")
        .0
        .clone();
    let first: Vec<[f32; 3]> = mesh_positions(&app, &handle);
    for _ in 0..30 {
        app.update();
    }
    let body = &app.world().get::<SimBody>(e).unwrap().0;
    assert!(body.time() > 0.3, "FixedUpdate stepped the body ({} s)", body.time());
    // The free end sags under gravity; the pinned end does not move.
    let tip = body.mesh().nodes_where(|p| p.x > 0.999);
    let sag: f64 = tip
        .iter()
        .map(|&i| 2.0 + body.mesh().nodes()[i as usize].y - body.position(i as usize).y)
        .sum::<f64>()
        / tip.len() as f64;
    assert!(sag > 1e-3, "the tip sags ({sag} m)");
    let root = body.mesh().nodes_where(|p| p.x < 1e-9);
    assert!(root.iter().all(|&i| body.velocity(i as usize).norm() == 0.0));
    let com = body.center_of_mass();
    let t = app.world().get::<Transform>(e).unwrap().translation;
    assert!(
        (t - Vec3::new(com.x as f32, com.y as f32, com.z as f32)).length() < 1e-5,
        "Transform follows the centre of mass"
    );
    let after = mesh_positions(&app, &handle);
    let moved = first
        .iter()
        .zip(&after)
        .map(|(a, b)| (Vec3::from(*a) - Vec3::from(*b)).length())
        .fold(0.0, f32::max);
    assert!(
        moved > 1e-4,
        "the Mesh asset holds the deformed surface (moved {moved} m)"
    );
}

fn mesh_positions(app: &App, handle: &Handle<Mesh>) -> Vec<[f32; 3]> {
    let meshes = app.world().resource::<Assets<Mesh>>();
    let mesh = meshes.get(handle).expect("mesh asset exists");
    mesh.attribute(Mesh::ATTRIBUTE_POSITION)
        .and_then(|a| a.as_float3())
        .expect("positions")
        .to_vec()
}

/// An app with `settings` and a free 0.2 m cube (2 × 2 × 2 cells) in it.
fn free_cube(settings: FractureSettings) -> (App, Entity) {
    let mut app = app();
    app.insert_resource(settings);
    let mesh = box_lattice(SimVec3::zeros(), SimVec3::new(0.2, 0.2, 0.2), [2, 2, 2]).unwrap();
    let e = app
        .world_mut()
        .spawn(FracturableBody::new(mesh, ElasticMaterial::new(1e6, 0.3, 1000.0)))
        .id();
    (app, e)
}

#[test]
fn impulse_messages_push_a_free_body() {
    let (mut app, e) = free_cube(FractureSettings {
        gravity: Vec3::ZERO,
        ..default()
    });
    let mass = app.world().get::<SimBody>(e).unwrap().0.total_mass();
    app.world_mut().write_message(ApplyImpulse {
        body: e,
        impulse: Vec3::new(mass as f32 * 2.0, 0.0, 0.0),
        region: NodeRegion::All,
    });
    for _ in 0..10 {
        app.update();
    }
    let body = &app.world().get::<SimBody>(e).unwrap().0;
    let p: SimVec3 = (0..body.node_count())
        .map(|i| body.velocity(i) * body.node_mass(i))
        .sum();
    assert!(
        (p.x - 2.0 * mass).abs() < 1e-9 * mass,
        "momentum equals the impulse: {p}"
    );
}

#[test]
fn a_failing_body_is_frozen_and_reported_and_the_world_goes_on() {
    let mut app = app();
    let bad = FracturableBody::new(
        box_lattice(SimVec3::zeros(), SimVec3::repeat(1.0), [1, 1, 1]).unwrap(),
        ElasticMaterial::new(-1.0, 0.3, 1000.0),
    );
    let e_bad = app.world_mut().spawn(bad).id();
    assert!(
        app.world().get::<Frozen>(e_bad).is_some(),
        "an impossible material freezes the body at creation"
    );
    let e = app.world_mut().spawn(beam()).id();
    app.init_resource::<Observed>();
    app.add_observer(|frozen: On<BodyFrozen>, mut seen: ResMut<Observed>| seen.0.push(frozen.entity));
    app.update();
    app.world_mut()
        .get_mut::<SimBody>(e)
        .unwrap()
        .0
        .apply_force(5, SimVec3::new(f64::NAN, 0.0, 0.0));
    app.update();
    let frozen = app
        .world()
        .get::<Frozen>(e)
        .expect("a non-finite step freezes the body");
    assert!(frozen.reason.contains("non-finite"), "{}", frozen.reason);
    let messages = app.world().resource::<Messages<BodyFrozen>>();
    let sent: Vec<Entity> = messages.get_cursor().read(messages).map(|m| m.entity).collect();
    assert!(sent.contains(&e), "a BodyFrozen message names the body: {sent:?}");
    assert_eq!(
        app.world().resource::<Observed>().0,
        vec![e],
        "observers see the event once"
    );
    let time = app.world().get::<SimBody>(e).unwrap().0.time();
    for _ in 0..5 {
        app.update();
    }
    let body = &app.world().get::<SimBody>(e).unwrap().0;
    assert_eq!(body.time(), time, "a frozen body is no longer stepped");
    assert!(
        body.positions_flat().iter().all(|x| x.is_finite()),
        "the frozen state is the last good one"
    );
}

#[derive(Resource, Default)]
struct Observed(Vec<Entity>);

#[test]
fn removing_the_component_removes_the_simulation() {
    let mut app = app();
    let e = app.world_mut().spawn(beam()).id();
    app.update();
    app.world_mut().entity_mut(e).remove::<FracturableBody>();
    app.update();
    assert!(app.world().get::<SimBody>(e).is_none());
    assert!(app.world().get::<FractureMesh>(e).is_none());
}

/// An app whose asset server reads this crate's `assets/` folder.
fn app_with_assets() -> App {
    app_with(AssetPlugin {
        file_path: concat!(env!("CARGO_MANIFEST_DIR"), "/assets").into(),
        ..default()
    })
}

/// Updates until `done` or about five seconds of wall time.
fn update_until(app: &mut App, done: impl Fn(&World) -> bool) {
    for _ in 0..500 {
        app.update();
        if done(app.world()) {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn mesh_files_load_as_assets_and_become_bodies() {
    let mut app = app_with_assets();
    let server = app.world().resource::<AssetServer>().clone();
    let material = ElasticMaterial::new(1e6, 0.3, 1000.0);
    let msh = app
        .world_mut()
        .spawn(FracturableBodyFromAsset::new(server.load("cube.msh"), material))
        .id();
    let node = app
        .world_mut()
        .spawn(FracturableBodyFromAsset::new(server.load("cube.node"), material))
        .id();
    let obj = app
        .world_mut()
        .spawn(FracturableBodyFromAsset::new(server.load("trefoil.obj"), material))
        .id();
    let missing = app
        .world_mut()
        .spawn(FracturableBodyFromAsset::new(server.load("no_such_mesh.msh"), material))
        .id();
    update_until(&mut app, |w| {
        [msh, node, obj].iter().all(|&e| w.get::<SimBody>(e).is_some()) && w.get::<Frozen>(missing).is_some()
    });
    let tets = |e: Entity| app.world().get::<SimBody>(e).map(|b| b.0.mesh().tet_count());
    assert_eq!(tets(msh), Some(24), "Gmsh 4.1 cube");
    assert_eq!(tets(node), Some(6), "TetGen cube (.node with its .ele)");
    let n = tets(obj).expect("the OBJ surface was tetrahedralised");
    assert!(
        (n as f64 / 20_000.0 - 1.0).abs() < 0.1,
        "OBJ at the default 20K target: {n}"
    );
    let frozen = app
        .world()
        .get::<Frozen>(missing)
        .expect("a missing file freezes the body");
    assert!(frozen.reason.contains("failed to load"), "{}", frozen.reason);
}

#[test]
fn reinserting_the_component_starts_a_new_simulation() {
    let mut app = app();
    let e = app.world_mut().spawn(beam()).id();
    for _ in 0..5 {
        app.update();
    }
    assert!(app.world().get::<SimBody>(e).unwrap().0.time() > 0.0);
    let cube = box_lattice(SimVec3::zeros(), SimVec3::repeat(0.3), [1, 1, 1]).unwrap();
    app.world_mut()
        .entity_mut(e)
        .insert(FracturableBody::new(cube, ElasticMaterial::new(1e6, 0.3, 1000.0)));
    let body = &app.world().get::<SimBody>(e).unwrap().0;
    assert_eq!(
        (body.mesh().tet_count(), body.time()),
        (6, 0.0),
        "the new mesh, from rest"
    );
}

#[test]
fn a_settled_body_falls_asleep_stops_stepping_and_an_impulse_wakes_it() {
    use bevy_fracture::sim::Damping;
    let mut app = app();
    app.insert_resource(FractureSettings {
        sleep_speed: 1e-3,
        sleep_time: 0.2,
        ..default()
    });
    let mesh = box_lattice(SimVec3::zeros(), SimVec3::new(0.5, 0.1, 0.1), [5, 1, 1]).unwrap();
    // Heavily damped and stiff: it settles under gravity within a fraction of a second.
    let material = ElasticMaterial::new(1e8, 0.3, 1000.0).with_damping(Damping::Rayleigh { alpha: 20.0, beta: 0.0 });
    let body = FracturableBody::new(mesh, material).with_pin(PinRegion::HalfSpace {
        point: Vec3::new(1e-3, 0.0, 0.0),
        normal: Vec3::X,
    });
    let e = app.world_mut().spawn(body).id();
    update_until(&mut app, |w| w.get::<Sleeping>(e).is_some());
    assert!(app.world().get::<Sleeping>(e).is_some(), "the settled beam sleeps");
    let asleep_at = app.world().get::<SimBody>(e).unwrap().0.time();
    for _ in 0..10 {
        app.update();
    }
    assert_eq!(
        app.world().get::<SimBody>(e).unwrap().0.time(),
        asleep_at,
        "a sleeping body is not stepped"
    );
    app.world_mut().write_message(ApplyImpulse {
        body: e,
        impulse: Vec3::new(0.0, 5.0, 0.0),
        region: NodeRegion::All,
    });
    for _ in 0..3 {
        app.update();
    }
    let body = &app.world().get::<SimBody>(e).unwrap().0;
    assert!(app.world().get::<Sleeping>(e).is_none(), "the impulse woke it");
    assert!(body.time() > asleep_at, "and it steps again");
}

#[test]
fn a_breakable_body_cracks_in_the_app_and_the_piece_that_breaks_off_is_an_entity_of_its_own() {
    // The notched bar of the fracturing tests, pulled through ApplyForce messages at
    // 1 kHz: it cracks at the notch and comes apart; the game hears of each crack and
    // of the fragment, which is a body of its own with its own mesh.
    let mut app = app();
    app.insert_resource(Time::<Fixed>::from_hz(1000.0))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(1)))
        .insert_resource(FractureSettings {
            gravity: Vec3::ZERO,
            ..default()
        });
    app.init_resource::<Observed>();
    app.add_observer(|crack: On<CrackOpened>, mut seen: ResMut<Observed>| seen.0.push(crack.entity));
    app.add_observer(|split: On<FragmentSplit>, mut seen: ResMut<Observed>| seen.0.push(split.entity));
    let keep = |i: usize, j: usize, _k: usize| !((i == 19 || i == 20) && j == 3);
    let mesh =
        bevy_fracture::sim::mesh::box_lattice_where(SimVec3::zeros(), SimVec3::new(1.0, 0.1, 0.1), [40, 4, 4], keep)
            .unwrap();
    let material = ElasticMaterial::new(1e8, 0.0, 1000.0).with_fracture_stress(1.5e6);
    let bar = FracturableBody::new(mesh, material).with_pin(PinRegion::HalfSpace {
        point: Vec3::new(1e-3, 0.0, 0.0),
        normal: Vec3::X,
    });
    let e = app.world_mut().spawn(bar).id();
    assert!(
        app.world().get::<BodyFracture>(e).is_some(),
        "a finite fracture stress makes the body breakable"
    );
    let mass = app.world().get::<SimBody>(e).unwrap().0.total_mass();
    let end = NodeRegion::Aabb {
        min: Vec3::new(0.999, -1.0, -1.0),
        max: Vec3::new(2.0, 1.0, 1.0),
    };
    let mut splits = app.world().resource::<Messages<FragmentSplit>>().get_cursor();
    let mut born: Vec<FragmentSplit> = Vec::new();
    for step in 0..200 {
        let ramp = (step as f32 / 30.0).min(1.0);
        // Pull the end, whichever body holds it now.
        let mut bodies = app.world_mut().query_filtered::<Entity, With<SimBody>>();
        let all: Vec<Entity> = bodies.iter(app.world()).collect();
        for body in all {
            app.world_mut().write_message(ApplyForce {
                body,
                force: Vec3::new(1e4 * ramp, 0.0, 0.0),
                region: end.clone(),
            });
        }
        app.update();
        born.extend(splits.read(app.world().resource::<Messages<FragmentSplit>>()).cloned());
        if !born.is_empty() {
            break;
        }
    }
    assert!(app.world().get::<Frozen>(e).is_none());
    let split = born.first().expect("a piece broke off the bar").clone();
    assert_eq!(split.parent, e);
    let seen = &app.world().resource::<Observed>().0;
    assert!(
        seen.contains(&e) && seen.contains(&split.entity),
        "CrackOpened and FragmentSplit reached observers"
    );
    for _ in 0..20 {
        app.update();
    }
    let fragment = app
        .world()
        .get::<Fragment>(split.entity)
        .expect("the fragment is an entity");
    assert_eq!(fragment.parent, e);
    let mut all = app.world_mut().query::<&SimBody>();
    let total: f64 = all.iter(app.world()).map(|s| s.0.total_mass()).sum();
    assert!((total - mass).abs() < 1e-12 * mass, "the bodies hold the bar's mass");
    let world = app.world();
    let (a, b) = (
        &world.get::<SimBody>(e).unwrap().0,
        &world.get::<SimBody>(split.entity).unwrap().0,
    );
    assert!((b.total_mass() - split.mass).abs() < 1e-12 * mass);
    // The fragment's own mesh is drawn at its own centre of mass, and is closed.
    let handle = &world.get::<FractureMesh>(split.entity).unwrap().0;
    let drawn = world.resource::<Assets<Mesh>>().get(handle).unwrap();
    assert_eq!(drawn.count_vertices(), b.mesh().surface().vertex_count());
    let com = b.center_of_mass();
    let t = world.get::<Transform>(split.entity).unwrap().translation;
    assert!((t - Vec3::new(com.x as f32, com.y as f32, com.z as f32)).length() < 1e-4);
    assert!(b.enclosed_volume().is_ok());
    // And it moved apart from the clamped piece: its centre keeps going along the pull.
    let (xa, xb) = (a.center_of_mass().x, com.x);
    assert!(
        (xa < 0.5) != (xb < 0.5),
        "one piece each side of the notch ({xa:.3}, {xb:.3})"
    );
}

#[test]
fn an_explode_message_blasts_a_body_with_the_asked_energy() {
    // A small step: a centred blast is almost all deformation, which implicit Euler
    // at 1/60 s would damp out within the step (ωΔt ≈ 4 for this soft cube).
    let mut app = app();
    app.insert_resource(FractureSettings {
        gravity: Vec3::ZERO,
        ..default()
    })
    .insert_resource(Time::<Fixed>::from_hz(10_000.0))
    .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_micros(100)));
    let mesh = box_lattice(SimVec3::zeros(), SimVec3::repeat(0.4), [4, 4, 4]).unwrap();
    let e = app
        .world_mut()
        .spawn(FracturableBody::new(mesh, ElasticMaterial::new(1e6, 0.3, 1000.0)))
        .id();
    app.update();
    let blast = Explode {
        body: e,
        center: Vec3::splat(0.2),
        radius: 0.5,
        strength: BlastStrength::Energy(100.0),
    };
    app.world_mut().write_message(blast);
    app.update();
    let body = &app.world().get::<SimBody>(e).unwrap().0;
    assert!(body.time() > 0.0);
    let ke = body.kinetic_energy();
    assert!(
        (ke - 100.0).abs() < 5.0,
        "kinetic energy {ke} J one 0.1 ms step after a 100 J blast"
    );
}

#[test]
fn a_body_made_from_a_surface_keeps_its_material_fractions_when_placed() {
    // A sphere meshed from its surface: elements the surface cuts hold part of their
    // volume. Placed by a Transform, the body's mass is still ρ × material volume, not
    // ρ × the lattice's volume (which is heavier).
    let mesh = bevy_fracture::sim::mesh::sphere(0.3, bevy_fracture::sim::mesh::Resolution::TargetTets(1_500)).unwrap();
    let (material_volume, lattice_volume) = (mesh.material_volume(), mesh.volume());
    assert!(lattice_volume > 1.05 * material_volume);
    let mut app = app();
    let e = app
        .world_mut()
        .spawn((
            FracturableBody::new(mesh, ElasticMaterial::new(1e6, 0.3, 1000.0)),
            Transform::from_xyz(1.0, 2.0, 3.0).with_rotation(Quat::from_rotation_y(0.7)),
        ))
        .id();
    let body = &app.world().get::<SimBody>(e).unwrap().0;
    let mass = body.total_mass();
    // To the f32 Transform's rotation (not exactly orthonormal: ~1e-7).
    assert!(
        (mass - 1000.0 * material_volume).abs() < 1e-6 * mass,
        "mass {mass} kg vs ρ × material volume {} kg",
        1000.0 * material_volume
    );
    let c = body.center_of_mass();
    assert!(
        (c - SimVec3::new(1.0, 2.0, 3.0)).norm() < 0.01,
        "placed at the Transform: {c:?}"
    );
}

/// `FractureSettings::substeps` splits each fixed step into that many implicit Euler
/// steps: a body falling from rest for K steps of h falls `g h² K (K + 1) / 2`, so over
/// the same time four substeps (h = Δt / 4) fall `g Δt² N (N + 1/4) / 2` after N fixed
/// steps, against `g Δt² N (N + 1) / 2` with one (1 cm apart after N = 10).
#[test]
fn substeps_split_each_fixed_step_into_that_many_implicit_euler_steps() {
    // The settings' gravity is an f32.
    let g = 9.81f32 as f64;
    for substeps in [1u32, 4] {
        let (mut app, e) = free_cube(FractureSettings { substeps, ..default() });
        let start = app.world().get::<SimBody>(e).unwrap().0.center_of_mass();
        for _ in 0..12 {
            app.update();
        }
        let body = &app.world().get::<SimBody>(e).unwrap().0;
        // The fixed step as Bevy keeps it (whole nanoseconds).
        let dt = Duration::from_secs_f64(1.0 / 60.0).as_secs_f64();
        let h = dt / substeps as f64;
        // The fixed steps that ran (the first updates may run none), in substeps.
        let k = (body.time() / h).round();
        assert!(k >= 10.0 * substeps as f64, "only {k} substeps ran");
        assert_eq!(
            k % substeps as f64,
            0.0,
            "{k} substeps is not whole fixed steps of {substeps}"
        );
        let fell = start.y - body.center_of_mass().y;
        let expected = g * h * h * k * (k + 1.0) / 2.0;
        assert!(
            (fell - expected).abs() < 1e-9,
            "{substeps} substeps: fell {fell} m in {k} steps of {h} s, implicit Euler {expected}"
        );
    }
}

/// A box blown apart in the app at 1 kHz under gravity (its fragments stepped,
/// touching one another and cracked on rayon's threads): the number of bodies and a
/// hash of every body's every position and velocity bit, in entity order.
fn blast_in_the_app() -> (usize, u64) {
    use std::hash::{Hash, Hasher};
    let mut app = app();
    app.insert_resource(Time::<Fixed>::from_hz(1000.0))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(1)));
    let mesh = box_lattice(SimVec3::zeros(), SimVec3::repeat(0.4), [6, 6, 6]).unwrap();
    let material = ElasticMaterial::new(1e8, 0.25, 2000.0).with_fracture_stress(1e5);
    let e = app.world_mut().spawn(FracturableBody::new(mesh, material)).id();
    app.update();
    let mass = app.world().get::<SimBody>(e).unwrap().0.total_mass();
    app.world_mut().write_message(Explode {
        body: e,
        center: Vec3::splat(0.2),
        radius: 0.3,
        strength: BlastStrength::Impulse(20.0 * mass as f32),
    });
    for _ in 0..25 {
        app.update();
    }
    let mut bodies = app.world_mut().query::<(Entity, &SimBody)>();
    let mut all: Vec<(Entity, &SimBody)> = bodies.iter(app.world()).collect();
    all.sort_by_key(|(e, _)| e.to_bits());
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for (e, sim) in &all {
        e.to_bits().hash(&mut h);
        crate::hash_state(&sim.0, &mut h);
    }
    (all.len(), h.finish())
}

#[test]
fn two_runs_of_a_blast_in_the_app_give_bit_identical_fragments() {
    let (a, b) = (blast_in_the_app(), blast_in_the_app());
    assert!(a.0 >= 4, "the blast breaks the box into fragments ({} bodies)", a.0);
    assert_eq!(a, b, "the same bodies in the same state, to the bit");
}
