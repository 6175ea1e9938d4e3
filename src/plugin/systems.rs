//! Body creation and removal (observers), requests and the solve.

use bevy::prelude::*;

use super::components::*;
use crate::sim::fracture::Fracturing;
use crate::sim::{Body, Vec3 as SimVec3};

fn to_sim(v: Vec3) -> SimVec3 {
    SimVec3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// Creates the simulation of a [`FracturableBody`] when it is inserted (again on
/// re-insertion: a replaced body starts over), placed by its `Transform`.
pub(crate) fn create_body(
    insert: On<Insert, FracturableBody>,
    bodies: Query<(&FracturableBody, Option<&Transform>)>,
    settings: Res<FractureSettings>,
    meshes: Option<ResMut<Assets<Mesh>>>,
    mut frozen: MessageWriter<BodyFrozen>,
    mut commands: Commands,
) {
    let entity = insert.entity;
    let Ok((spec, transform)) = bodies.get(entity) else {
        return;
    };
    let transform = transform.copied().unwrap_or_default();
    let matrix = transform.to_matrix().as_dmat4();
    let mut mesh = (*spec.mesh).clone();
    let result = {
        let nodes: Vec<SimVec3> = mesh
            .nodes()
            .iter()
            .map(|p| {
                let w = matrix.transform_point3(bevy::math::DVec3::new(p.x, p.y, p.z));
                SimVec3::new(w.x, w.y, w.z)
            })
            .collect();
        // A mirroring transform would invert every element: keep the rest shape then.
        if matrix.determinant() > 0.0 {
            match mesh.with_nodes(nodes) {
                Ok(m) => mesh = m,
                Err(e) => warn!(
                    "bevy_fracture: body {entity} could not be placed by its Transform ({e}); using its rest coordinates"
                ),
            }
        }
        Body::new(mesh, spec.material, settings.body_settings())
    };
    match result {
        Ok(mut body) => {
            for region in &spec.pins {
                body.pin_nodes(region.nodes(&spec.mesh));
            }
            let v = to_sim(spec.initial_velocity);
            body.set_velocities(|_, _| v);
            let fracture = spec
                .material
                .fracture_stress
                .is_finite()
                .then(|| BodyFracture(Fracturing::new(&body, settings.crack)));
            let mut e = commands.entity(entity);
            match fracture {
                Some(f) => e.insert(f),
                None => e.try_remove::<BodyFracture>(),
            };
            if let Some(mut meshes) = meshes {
                let handle = meshes.add(super::writeback::surface_mesh(&body));
                e.insert((FractureMesh(handle.clone()), Mesh3d(handle)));
            }
            e.insert((SimBody(body), RestTime(0.0), RelaxedTime(0.0)))
                .remove::<(Frozen, Sleeping)>();
        }
        Err(err) => {
            // A replaced body that fails leaves nothing of the old one behind.
            commands.entity(entity).try_remove::<(SimBody, FractureMesh)>();
            freeze(
                entity,
                format!("could not create the body: {err}"),
                &mut frozen,
                &mut commands,
            );
        }
    }
}

/// Removes the simulation when its [`FracturableBody`] goes (despawn included).
pub(crate) fn remove_body(remove: On<Remove, FracturableBody>, mut commands: Commands) {
    if let Ok(mut e) = commands.get_entity(remove.entity) {
        e.try_remove::<(SimBody, FractureMesh, Frozen, Sleeping, RestTime)>();
    }
}

/// Turns loaded [`FracturableBodyFromAsset`]s into [`FracturableBody`]s; freezes those
/// whose mesh failed to load.
pub(crate) fn spawn_loaded_bodies(
    pending: Query<(Entity, &FracturableBodyFromAsset)>,
    assets: Option<Res<Assets<super::loader::TetMeshAsset>>>,
    server: Option<Res<AssetServer>>,
    mut frozen: MessageWriter<BodyFrozen>,
    mut commands: Commands,
) {
    let (Some(assets), Some(server)) = (assets, server) else {
        return;
    };
    for (entity, p) in &pending {
        if let Some(mesh) = assets.get(&p.mesh) {
            let body = FracturableBody {
                mesh: mesh.0.clone(),
                material: p.material,
                pins: p.pins.clone(),
                initial_velocity: p.initial_velocity,
            };
            commands
                .entity(entity)
                .remove::<FracturableBodyFromAsset>()
                .insert(body);
        } else if let bevy::asset::LoadState::Failed(err) = server.load_state(&p.mesh) {
            commands.entity(entity).remove::<FracturableBodyFromAsset>();
            freeze(
                entity,
                format!("its mesh failed to load: {err}"),
                &mut frozen,
                &mut commands,
            );
        }
    }
}

/// The body parts a request reaches: the root rest mesh its regions refer to, its
/// simulation, its rest time, its fracture.
type Pushable<'a> = (
    Option<&'a FracturableBody>,
    Option<&'a Fragment>,
    &'a mut SimBody,
    &'a mut RestTime,
    Option<&'a BodyFracture>,
);

/// Applies the forces and impulses the game asked for (waking the bodies they push).
pub(crate) fn apply_requests(
    mut forces: MessageReader<ApplyForce>,
    mut impulses: MessageReader<ApplyImpulse>,
    mut blasts: MessageReader<Explode>,
    mut bodies: Query<Pushable>,
    mut commands: Commands,
) {
    let mut push = |body: Entity, region: &NodeRegion, amount: Vec3, impulse: bool| {
        let Ok((spec, fragment, mut sim, mut rest, fracture)) = bodies.get_mut(body) else {
            return;
        };
        let Some(root) = spec.map(|s| &s.mesh).or(fragment.map(|f| &f.root_mesh)) else {
            return;
        };
        let mut nodes = region.nodes(root);
        // After a split, a region's nodes are all the copies of its root nodes.
        if let Some(f) = fracture.filter(|f| f.0.split().is_some() || fragment.is_some()) {
            let mut wanted = vec![false; root.node_count()];
            nodes.iter().for_each(|&n| wanted[n as usize] = true);
            let roots = f.0.root_nodes();
            nodes = (0..roots.len() as u32)
                .filter(|&i| wanted[roots[i as usize] as usize])
                .collect();
        }
        let n = if impulse {
            sim.0.apply_impulse_to(&nodes, to_sim(amount))
        } else {
            sim.0.apply_force_to(&nodes, to_sim(amount))
        };
        if n > 0 {
            rest.0 = 0.0;
            commands.entity(body).remove::<Sleeping>();
        }
    };
    for f in forces.read() {
        push(f.body, &f.region, f.force, false);
    }
    for j in impulses.read() {
        push(j.body, &j.region, j.impulse, true);
    }
    for b in blasts.read() {
        if let Ok((_, _, mut sim, mut rest, _)) = bodies.get_mut(b.body) {
            let (c, r) = (to_sim(b.center), b.radius as f64);
            let impulse = match b.strength {
                BlastStrength::Impulse(i) => i as f64,
                BlastStrength::Energy(e) => sim.0.explosion_for_energy(c, e as f64, r),
            };
            if sim.0.apply_explosion(c, impulse, r) > 0.0 {
                rest.0 = 0.0;
                commands.entity(b.body).remove::<Sleeping>();
            }
        }
    }
}

/// Wakes every body when the settings (gravity, say) change.
pub(crate) fn wake_on_settings_change(
    settings: Res<FractureSettings>,
    sleeping: Query<Entity, With<Sleeping>>,
    mut commands: Commands,
) {
    if settings.is_changed() && !settings.is_added() {
        for e in &sleeping {
            commands.entity(e).remove::<Sleeping>();
        }
    }
}

/// With the `rapier` feature, what a body's contact step needs from the rapier world.
#[cfg(feature = "rapier")]
type Scene<'w, 's> = super::rapier::SceneContact<'w, 's>;
/// Without it, nothing.
#[cfg(not(feature = "rapier"))]
type Scene<'w, 's> = NoScene<'w, 's>;

/// Contact with nothing (built without the `rapier` feature).
#[cfg(not(feature = "rapier"))]
#[derive(bevy::ecs::system::SystemParam)]
pub(crate) struct NoScene<'w, 's> {
    _marker: std::marker::PhantomData<(&'w (), &'s ())>,
}

#[cfg(not(feature = "rapier"))]
impl NoScene<'_, '_> {
    fn step_all(
        &mut self,
        bodies: &mut [(Entity, &mut Body)],
        dt: f64,
        _: &crate::sim::contact::ContactSettings,
    ) -> Vec<Result<crate::sim::contact::ContactReport, crate::sim::StepError>> {
        bodies
            .iter_mut()
            .map(|(_, body)| body.step(dt).map(|_| Default::default()))
            .collect()
    }

    fn woken(&mut self) -> std::iter::Empty<Entity> {
        std::iter::empty()
    }

    fn refresh(&mut self, _: &[(Entity, &mut Body)]) {}
}

/// One implicit Euler step (or `substeps` of them) per body, with contact against the
/// scene's rapier colliders when the game has rapier; a body whose step fails is
/// frozen and reported, never left to poison the world.
pub(crate) fn step_bodies(
    time: Res<Time>,
    settings: Res<FractureSettings>,
    mut bodies: Query<(Entity, &mut SimBody, &mut RestTime), AwakeBodies>,
    mut scene: Scene,
    mut timings: ResMut<FractureTimings>,
    mut frozen: MessageWriter<BodyFrozen>,
    mut commands: Commands,
) {
    let dt = time.delta_secs_f64();
    if dt <= 0.0 {
        return;
    }
    let substeps = settings.substeps.max(1);
    let h = dt / substeps as f64;
    let gravity = to_sim(settings.gravity);
    let started = std::time::Instant::now();
    let mut contact_seconds = 0.0;
    let mut awake: Vec<(Entity, Mut<SimBody>, Mut<RestTime>)> = bodies.iter_mut().collect();
    for (_, sim, _) in &mut awake {
        sim.0.set_gravity(gravity);
    }
    let mut failed = vec![false; awake.len()];
    for substep in 0..substeps {
        // Every awake body in one contact solve (bodies touching each other are
        // solved together); one that failed is out of the later substeps.
        let stepping: Vec<usize> = (0..awake.len()).filter(|&i| !failed[i]).collect();
        let mut batch: Vec<(Entity, &mut Body)> = awake
            .iter_mut()
            .enumerate()
            .filter(|(i, _)| !failed[*i])
            .map(|(_, (entity, sim, _))| (*entity, &mut sim.0))
            .collect();
        let results = scene.step_all(&mut batch, h, &settings.contact);
        if substep + 1 < substeps {
            // The next substep's contacts see where this one left the bodies.
            scene.refresh(&batch);
        }
        for (i, result) in stepping.into_iter().zip(results) {
            match result {
                Ok(report) => {
                    contact_seconds += report.seconds;
                    timings.contacts += report.contacts;
                    timings.max_penetration_m = timings.max_penetration_m.max(report.max_penetration);
                }
                Err(err) => {
                    freeze(awake[i].0, format!("step failed: {err}"), &mut frozen, &mut commands);
                    failed[i] = true;
                }
            }
        }
    }
    for (i, (entity, sim, rest)) in awake.iter_mut().enumerate() {
        if failed[i] {
            continue;
        }
        let v2 = sim
            .0
            .velocities_flat()
            .chunks_exact(3)
            .map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            .fold(0.0, f64::max);
        rest.0 = if v2.sqrt() < settings.sleep_speed as f64 {
            rest.0 + dt
        } else {
            0.0
        };
        if rest.0 >= settings.sleep_time as f64 {
            commands.entity(*entity).insert(Sleeping);
        }
    }
    // Bodies asleep that a contact pushed hard wake.
    for e in scene.woken() {
        commands.entity(e).try_remove::<Sleeping>();
    }
    let total = started.elapsed().as_secs_f64();
    timings.contact_s += contact_seconds;
    timings.solve_s += total - contact_seconds;
}

/// A breakable body: its entity, simulation, fracture and root (spawned or broken off).
type Breakable<'a> = (
    Entity,
    &'a mut SimBody,
    &'a mut BodyFracture,
    Option<&'a FracturableBody>,
    Option<&'a Fragment>,
);

/// Cracks bodies whose stress exceeds their strength (see [`Fracturing::step`]) and
/// spawns the fragments that broke off as bodies of their own.
pub(crate) fn fracture_bodies(
    mut bodies: Query<Breakable, AwakeBodies>,
    mut meshes: Option<ResMut<Assets<Mesh>>>,
    mut cracked: MessageWriter<CrackOpened>,
    mut split: MessageWriter<FragmentSplit>,
    mut frozen: MessageWriter<BodyFrozen>,
    mut timings: ResMut<FractureTimings>,
    mut commands: Commands,
) {
    let started = std::time::Instant::now();
    fracture_each(
        &mut bodies,
        &mut meshes,
        &mut cracked,
        &mut split,
        &mut frozen,
        &mut commands,
    );
    timings.fracture_s += started.elapsed().as_secs_f64();
}

fn fracture_each(
    bodies: &mut Query<Breakable, AwakeBodies>,
    meshes: &mut Option<ResMut<Assets<Mesh>>>,
    cracked: &mut MessageWriter<CrackOpened>,
    split: &mut MessageWriter<FragmentSplit>,
    frozen: &mut MessageWriter<BodyFrozen>,
    commands: &mut Commands,
) {
    use rayon::prelude::*;
    // Each body cracks on its own, on rayon's threads (a large remnant's re-split
    // beside the many small fragments' criteria); what each did is reported, and its
    // fragments spawned, in the query's order.
    let mut all: Vec<_> = bodies.iter_mut().collect();
    let results: Vec<_> = all
        .par_iter_mut()
        .map(|(_, sim, fracture, _, _)| fracture.0.step(&mut sim.0))
        .collect();
    for ((entity, _, mut fracture, spec, fragment), result) in all.into_iter().zip(results) {
        let events = match result {
            Ok(events) => events,
            Err(err) => {
                freeze(entity, format!("fracture failed: {err}"), frozen, commands);
                continue;
            }
        };
        if events.cracked_elements.is_empty() {
            continue;
        }
        let event = CrackOpened {
            entity,
            elements: events.cracked_elements,
            area: events.crack_area,
            topology_changed: events.topology_changed,
            broken_off: events.broken_off,
        };
        cracked.write(event.clone());
        commands.trigger(event);
        let Some(root_mesh) = spec.map(|s| s.mesh.clone()).or(fragment.map(|f| f.root_mesh.clone())) else {
            continue;
        };
        for piece in fracture.0.take_fragments() {
            let (mass, volume) = (piece.body.total_mass(), piece.body.mesh().material_volume());
            let com = piece.body.center_of_mass();
            let mut e = commands.spawn((
                Fragment {
                    parent: entity,
                    root_mesh: root_mesh.clone(),
                },
                Transform::from_xyz(com.x as f32, com.y as f32, com.z as f32),
                RestTime(0.0),
                RelaxedTime(0.0),
            ));
            if let Some(meshes) = meshes.as_mut() {
                let handle = meshes.add(super::writeback::surface_mesh(&piece.body));
                e.insert((FractureMesh(handle.clone()), Mesh3d(handle)));
            }
            e.insert((SimBody(piece.body), BodyFracture(piece.fracture)));
            let event = FragmentSplit {
                entity: e.id(),
                parent: entity,
                mass,
                volume,
            };
            split.write(event.clone());
            commands.trigger(event);
        }
    }
}

/// Bodies the solve steps: neither frozen nor asleep.
type AwakeBodies = (Without<Frozen>, Without<Sleeping>);

/// Marks a body [`Frozen`], logs why, and reports it as a message and an event.
fn freeze(entity: Entity, reason: String, frozen: &mut MessageWriter<BodyFrozen>, commands: &mut Commands) {
    warn!("bevy_fracture: body {entity} frozen: {reason}");
    frozen.write(BodyFrozen {
        entity,
        reason: reason.clone(),
    });
    commands.trigger(BodyFrozen {
        entity,
        reason: reason.clone(),
    });
    commands.entity(entity).insert(Frozen { reason });
}
