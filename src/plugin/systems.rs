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
            match crate::sim::TetMesh::with_surface(nodes, mesh.tets().to_vec(), mesh.surface().clone()) {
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
            e.insert((SimBody(body), RestTime(0.0))).remove::<(Frozen, Sleeping)>();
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

/// Applies the forces and impulses the game asked for (waking the bodies they push).
pub(crate) fn apply_requests(
    mut forces: MessageReader<ApplyForce>,
    mut impulses: MessageReader<ApplyImpulse>,
    mut blasts: MessageReader<Explode>,
    mut bodies: Query<(&FracturableBody, &mut SimBody, &mut RestTime, Option<&BodyFracture>)>,
    mut commands: Commands,
) {
    let mut push = |body: Entity, region: &NodeRegion, amount: Vec3, impulse: bool| {
        if let Ok((spec, mut sim, mut rest, fracture)) = bodies.get_mut(body) {
            let mut nodes = region.nodes(&spec.mesh);
            // After a split, a region's nodes are all the copies of its original nodes.
            if let Some(split) = fracture.and_then(|f| f.0.split()) {
                let mut wanted = vec![false; spec.mesh.node_count()];
                nodes.iter().for_each(|&n| wanted[n as usize] = true);
                nodes = (0..split.node_origin.len() as u32)
                    .filter(|&i| wanted[split.node_origin[i as usize] as usize])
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
        }
    };
    for f in forces.read() {
        push(f.body, &f.region, f.force, false);
    }
    for j in impulses.read() {
        push(j.body, &j.region, j.impulse, true);
    }
    for b in blasts.read() {
        if let Ok((_, mut sim, mut rest, _)) = bodies.get_mut(b.body) {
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

/// One implicit Euler step (or `substeps` of them) per body; a body whose step fails
/// is frozen and reported, never left to poison the world.
pub(crate) fn step_bodies(
    time: Res<Time>,
    settings: Res<FractureSettings>,
    mut bodies: Query<(Entity, &mut SimBody, &mut RestTime), AwakeBodies>,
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
    for (entity, mut sim, mut rest) in &mut bodies {
        sim.0.set_gravity(gravity);
        let mut failed = false;
        for _ in 0..substeps {
            if let Err(err) = sim.0.step(h) {
                freeze(entity, format!("step failed: {err}"), &mut frozen, &mut commands);
                failed = true;
                break;
            }
        }
        if failed {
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
            commands.entity(entity).insert(Sleeping);
        }
    }
}

/// Cracks bodies whose stress exceeds their strength (see [`Fracturing::step`]).
pub(crate) fn fracture_bodies(
    mut bodies: Query<(Entity, &mut SimBody, &mut BodyFracture), AwakeBodies>,
    mut cracked: MessageWriter<CrackOpened>,
    mut frozen: MessageWriter<BodyFrozen>,
    mut commands: Commands,
) {
    for (entity, mut sim, mut fracture) in &mut bodies {
        match fracture.0.step(&mut sim.0) {
            Ok(events) if !events.cracked_elements.is_empty() => {
                let event = CrackOpened {
                    entity,
                    cracked_elements: events.cracked_elements.len(),
                    topology_changed: events.topology_changed,
                    fragments: events.fragments,
                };
                cracked.write(event.clone());
                commands.trigger(event);
            }
            Ok(_) => {}
            Err(err) => freeze(entity, format!("fracture failed: {err}"), &mut frozen, &mut commands),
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
