//! The rapier bridge: bodies and fragments collide with the game's rapier colliders.
//!
//! Nothing here adds rapier to the app. When the game has added bevy_rapier3d's
//! `RapierPhysicsPlugin`, the awake [`SimBody`](super::SimBody)s are stepped together with contact
//! (`SceneContact::step_all`): each surface's motion is swept against the colliders
//! that rapier's broad phase finds in the body's swept box and against the other
//! bodies' surfaces, one contact solve takes every body at once (a pile is solved as
//! one), and the impulses the contacts apply come back to dynamic rigid bodies'
//! velocities before rapier's next step (two-way coupling; fixed and kinematic
//! colliders are walls).
//!
//! Ordering: in the schedule the fracture step runs in, [`FractureSystems::Sync`]
//! runs after rapier's `PhysicsSet::Writeback`, so a fixed step sees the rigid bodies
//! where rapier just put them and rapier's next step receives the impulses. When rapier
//! runs in another schedule (its default is `PostUpdate`), Bevy's main schedule
//! orders the two.

use bevy::ecs::system::SystemParam;
use bevy::math::bounding::Aabb3d;
use bevy::prelude::*;
use bevy_rapier3d::plugin::{PhysicsSet, RapierContextInitialization};
use bevy_rapier3d::prelude::{
    Collider, ColliderMassProperties, MassProperties, QueryFilter, ReadRapierContext, RigidBody, Velocity,
    WriteRapierContext,
};
use bevy_rapier3d::rapier::geometry::ColliderHandle;
use bevy_rapier3d::rapier::parry::math::Pose;
use bevy_rapier3d::rapier::parry::query::{PointProjection, PointQuery, PointQueryWithLocation, Ray};
use bevy_rapier3d::rapier::parry::shape::{FeatureId, Shape, TriMesh, TriMeshFlags};

use super::FractureSystems;
use crate::sim::contact::{BodyPoint, ContactPoint, ContactQuery, PARTNER_NODES, RigidResponse};
use crate::sim::{Mat3, Real, Vec3 as SimVec3};

/// Connects fracture bodies to rapier when the game has added `RapierPhysicsPlugin`
/// (checked once every plugin is built; the order of `add_plugins` does not matter).
pub struct FractureRapierPlugin {
    /// The schedule the simulation runs in.
    pub schedule: bevy::ecs::intern::Interned<dyn bevy::ecs::schedule::ScheduleLabel>,
}

/// Whether contact with rapier colliders is on (the game added `RapierPhysicsPlugin`).
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq)]
pub struct RapierBridge {
    /// `true` when bodies collide with the scene's rapier colliders.
    pub active: bool,
}

impl Plugin for FractureRapierPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<PendingRigidImpulses>()
            .init_resource::<BodyContacts>()
            .add_systems(
                self.schedule,
                (
                    wake_rigid_fragments.in_set(FractureSystems::Sync),
                    snapshot_bodies.in_set(FractureSystems::Contact),
                    apply_rigid_impulses
                        .after(super::systems::step_bodies)
                        .in_set(FractureSystems::Solve),
                    rigidify_relaxed_fragments
                        .after(super::systems::fracture_bodies)
                        .in_set(FractureSystems::Fracture),
                ),
            );
    }

    fn finish(&self, app: &mut App) {
        let active = app.world().contains_resource::<RapierContextInitialization>();
        if active {
            app.configure_sets(self.schedule, FractureSystems::Sync.after(PhysicsSet::Writeback));
        } else {
            warn!(
                "bevy_fracture: bevy_rapier3d's RapierPhysicsPlugin is not in the app, so fracture bodies \
                 collide with nothing; add `RapierPhysicsPlugin::<NoUserData>::default()` for contact with \
                 the scene's colliders"
            );
        }
        app.insert_resource(RapierBridge { active });
    }
}

/// Impulses owed to rapier bodies by this step's contacts, N·s at points, m.
#[derive(Resource, Default)]
pub(crate) struct PendingRigidImpulses(Vec<(Entity, SimVec3, SimVec3)>);

/// What a body's contact step needs from the rapier world.
#[derive(SystemParam)]
pub(crate) struct SceneContact<'w, 's> {
    bridge: Option<Res<'w, RapierBridge>>,
    context: ReadRapierContext<'w, 's>,
    pending: ResMut<'w, PendingRigidImpulses>,
    bodies: ResMut<'w, BodyContacts>,
}

fn glam(v: &SimVec3) -> Vec3 {
    Vec3::new(v.x as f32, v.y as f32, v.z as f32)
}

fn sim(v: Vec3) -> SimVec3 {
    SimVec3::new(v.x as Real, v.y as Real, v.z as Real)
}

impl SceneContact<'_, '_> {
    /// Steps every body of `bodies` by `dt` together, with contact against the
    /// scene's colliders (when the bridge is active) and against each other: one
    /// contact solve over all of them (see [`crate::sim::contact`]), so a pile is
    /// solved as one. Bodies not being stepped (asleep) are fixed obstacles; those a
    /// contact pushes hard enough are woken ([`Self::woken`]). Impulses owed to
    /// dynamic rigid bodies are queued for [`apply_rigid_impulses`]. Returns each
    /// body's contact report, or why its step failed (its state then unchanged).
    pub(crate) fn step_all(
        &mut self,
        bodies: &mut [(Entity, &mut crate::sim::Body)],
        dt: Real,
        settings: &crate::sim::contact::ContactSettings,
    ) -> Vec<Result<crate::sim::contact::ContactReport, crate::sim::StepError>> {
        use crate::sim::contact::{ContactReport, Gathered};
        use rayon::prelude::*;
        // Each body's own solve is independent of the others': on rayon's threads, in
        // body order.
        let mut predicted: Vec<Result<crate::sim::body::Predicted, crate::sim::StepError>> =
            bodies.par_iter_mut().map(|(_, body)| body.predict(dt)).collect();
        // The bodies in the solve, and each one's index in it.
        let solving: Vec<usize> = (0..bodies.len()).filter(|&i| predicted[i].is_ok()).collect();
        let mut slot = vec![None; bodies.len()];
        for (k, &i) in solving.iter().enumerate() {
            slot[i] = Some(k);
        }
        self.bodies.solving.clear();
        for (k, &i) in solving.iter().enumerate() {
            let entity = bodies[i].0;
            self.bodies.solving.insert(entity, k);
            // Others sweep against where this one is heading.
            if let (Some(&s), Ok(p)) = (self.bodies.index.get(&entity), &predicted[i]) {
                self.bodies.snapshots[s].shift = mean_velocity(bodies[i].1, &p.v) * dt;
            }
        }
        let started = std::time::Instant::now();
        self.bodies.wake_overlapped(2.0 * settings.margin);
        let active = self.bridge.as_ref().is_some_and(|b| b.active);
        let context = active.then(|| self.context.single().ok()).flatten();
        if let Some(context) = context.as_ref() {
            self.bodies.wake_approached(context, dt, settings.margin);
        }
        let mut gathered = Gathered::default();
        let mut reports = vec![ContactReport::default(); bodies.len()];
        let mut node_impulses: Vec<Vec<(usize, SimVec3)>> = vec![Vec::new(); solving.len()];
        // Each body's contacts are its own to find, against the others' surfaces as
        // they were at the step's start (their meshes built by whichever body first
        // comes near): on rayon's threads, then joined in body order, which numbers
        // the objects touched as one pass in that order would.
        let (shared, context_ref) = (&*self.bodies, context.as_ref());
        let found: Vec<(usize, ContactReport, Gathered, Vec<Entity>)> = solving
            .par_iter()
            .enumerate()
            .filter_map(|(k, &i)| {
                let p = predicted[i].as_ref().ok()?;
                let mut query = SceneQuery {
                    rapier: context_ref.map(|context| RapierQuery {
                        context,
                        candidates: Vec::new(),
                        this: bodies[i].0,
                    }),
                    bodies: BodyQuery {
                        contacts: shared,
                        woken: Vec::new(),
                        this: bodies[i].0,
                        candidates: Vec::new(),
                        friction: settings.friction,
                        restitution: settings.restitution,
                    },
                };
                let mut own = Gathered::default();
                let report = bodies[i].1.gather_contacts(k, dt, &p.v, &mut query, settings, &mut own);
                Some((i, report, own, query.bodies.woken))
            })
            .collect();
        for (i, report, own, woken) in found {
            reports[i] = report;
            gathered.append(own);
            self.bodies.woken.extend(woken);
        }
        let mut held = HeldOff::default();
        self.bodies.sleeper_contacts(dt, settings, &mut gathered, &mut held);
        if let Some(context) = context.as_ref() {
            self.bodies
                .collider_corner_contacts(context, dt, settings, &mut gathered, &mut held);
        }
        for c in held.constraints {
            if !bodies[solving[c.body]].1.is_pinned(c.node) {
                gathered.constraints.push(c);
            }
        }
        let previous = std::mem::take(&mut self.bodies.warm);
        if !gathered.constraints.is_empty() {
            let refs: Vec<&crate::sim::Body> = solving.iter().map(|&i| &*bodies[i].1).collect();
            let warm_key = |c: &crate::sim::contact::NodeConstraint| {
                let body = &*bodies[solving[c.body]].1;
                (
                    bodies[solving[c.body]].0,
                    body.node_count() as u32,
                    c.node as u32,
                    gathered.keys[c.other],
                )
            };
            // Cold (no starting impulses) unless warm starts are on.
            let warm: Vec<SimVec3> = match settings.warm_start {
                true => gathered
                    .constraints
                    .iter()
                    .map(|c| previous.get(&warm_key(c)).copied().unwrap_or_else(SimVec3::zeros))
                    .collect(),
                false => Vec::new(),
            };
            let mut vs: Vec<&mut [Real]> = predicted
                .iter_mut()
                .filter_map(|p| p.as_mut().ok().map(|p| &mut p.v[..]))
                .collect();
            let solved = crate::sim::contact::solve_with_contacts(
                &crate::sim::contact::Problem {
                    bodies: &refs,
                    constraints: &gathered.constraints,
                    others: &gathered.others,
                    warm: &warm,
                },
                &mut vs,
                settings,
            );
            for (c, j) in gathered.constraints.iter().zip(&solved.impulses) {
                if settings.warm_start && solved.warm_from(c) && j.norm_squared() > 0.0 {
                    self.bodies.warm.insert(warm_key(c), *j);
                }
            }
            node_impulses = (0..solving.len())
                .map(|k| gathered.node_impulses(&solved.impulses, k))
                .collect();
            let mut sliding = solved.sliding.clone();
            for (k, &i) in solving.iter().enumerate() {
                reports[i].add_solved(&solved, k);
                let p = predicted[i].as_mut().expect("in the solve");
                p.sliding = std::mem::take(&mut sliding[k]);
                let body = &*bodies[i].1;
                reports[i].impulses = gathered.impulses(
                    &solved.impulses,
                    |c| c.body == k,
                    |c| {
                        c.at.unwrap_or_else(|| {
                            body.node_position(c.node)
                                + SimVec3::from_column_slice(&p.v[3 * c.node..3 * c.node + 3]) * dt
                        })
                    },
                );
            }
            // Dynamic rigid bodies take the reactions; sleeping bodies pushed harder
            // than holding up what rests on them wake.
            let mut pushed: rustc_hash::FxHashMap<Entity, SimVec3> = Default::default();
            for report in &reports {
                for j in &report.impulses {
                    let other = Entity::from_bits(j.other);
                    if self.bodies.index.contains_key(&other) {
                        if !self.bodies.solving.contains_key(&other) {
                            *pushed.entry(other).or_default() -= j.impulse;
                        }
                        continue;
                    }
                    let Some(context) = context.as_ref() else { continue };
                    let Some(parent) = context.colliders.collider_parent(context.rigidbody_set, other) else {
                        continue;
                    };
                    let handle = context.rigidbody_set.entity2body().get(&parent).copied();
                    if handle
                        .and_then(|h| context.rigidbody_set.bodies.get(h))
                        .is_some_and(|rb| rb.is_dynamic())
                    {
                        self.pending.0.push((parent, -j.impulse, j.point));
                    }
                }
            }
            let gravity = solving
                .iter()
                .map(|&i| bodies[i].1.settings().gravity.norm())
                .fold(0.0, Real::max);
            for (entity, impulse) in pushed {
                let mass = self.bodies.snapshots[self.bodies.index[&entity]].mass;
                if impulse.norm() > WAKE_SUPPORT * mass * gravity * dt {
                    self.bodies.woken.insert(entity);
                }
            }
        }
        let seconds = started.elapsed().as_secs_f64() / solving.len().max(1) as f64;
        // Committing each body's contact-corrected step is its own again.
        bodies
            .par_iter_mut()
            .zip(predicted)
            .zip(reports)
            .zip(slot)
            .map(|((((_, body), p), mut report), slot)| {
                report.seconds = seconds;
                let committed = p.and_then(|p| body.commit(dt, p));
                // The stress of an impact at its own time scale, for the fracture step.
                let analysed = match (committed, settings.impact.duration(), slot) {
                    (Ok(_), Some(duration), Some(k)) => body
                        .impact_after_contact(&node_impulses[k], settings.bounce_threshold, duration)
                        .map(|_| ()),
                    (result, _, _) => result.map(|_| ()),
                };
                analysed.map(|_| report)
            })
            .collect()
    }

    /// Retakes the surfaces of `bodies` (between substeps: the next one's contacts
    /// see where this one left them).
    pub(crate) fn refresh(&mut self, bodies: &[(Entity, &mut crate::sim::Body)]) {
        for (entity, body) in bodies {
            if let Some(&s) = self.bodies.index.get(entity) {
                let cache = self.bodies.snapshots[s].take_cache();
                self.bodies.snapshots[s] = Snapshot::of(body, cache);
            }
        }
    }

    /// Sleeping bodies this step's contacts pushed hard enough to wake: the caller
    /// wakes them.
    pub(crate) fn woken(&mut self) -> impl Iterator<Item = Entity> + '_ {
        self.bodies.woken.drain()
    }
}

/// A sleeping body wakes when a contact's impulse on it in one step exceeds this
/// many times its own weight over the step (what holding a body of its mass up
/// takes): a body resting on it does not wake it, one landing on it does.
const WAKE_SUPPORT: Real = 2.0;

/// Mass-weighted mean of a body's flat nodal velocities `v`, m/s.
fn mean_velocity(body: &crate::sim::Body, v: &[Real]) -> SimVec3 {
    let mass = body.total_mass();
    if mass <= 0.0 {
        return SimVec3::zeros();
    }
    (0..body.node_count())
        .map(|i| SimVec3::from_column_slice(&v[3 * i..3 * i + 3]) * body.node_mass(i))
        .sum::<SimVec3>()
        / mass
}

/// Hands the impulses of this step's contacts to rapier's bodies, on their velocities
/// before rapier's next step. Rapier's sleep is kept: a body rapier has put to sleep
/// that this step's contacts push no harder than holding it up takes
/// ([`WAKE_SUPPORT`] times its weight over the step) is left asleep and untouched
/// (it rests on our body, and rapier does not move a sleeping body); one pushed
/// harder is woken; an awake body's sleep timer runs on, so a rigid piece resting on
/// one of our bodies falls asleep as one resting on a collider does. (bevy_rapier's
/// `ExternalImpulse` wakes the body it is applied to, so such a piece never slept and
/// kept the body under it awake through [`BodyContacts::wake_approached`].) The
/// body's `Velocity` is set to what rapier now has, so bevy_rapier's sync of changed
/// velocities writes back the same value instead of undoing the impulse. The contact
/// solve still counts on a sleeping rigid body answering its push, so a push at or
/// below its support meets a fixed body for that step (treating it as fixed in the
/// solve instead kept the resting box of `tests/suite/rapier_contact.rs` from ever
/// sleeping: the body's spring-back under it woke it).
pub(crate) fn apply_rigid_impulses(
    time: Res<Time>,
    settings: Res<super::FractureSettings>,
    mut pending: ResMut<PendingRigidImpulses>,
    mut context: WriteRapierContext,
    mut velocities: Query<&mut Velocity>,
) {
    if pending.0.is_empty() {
        return;
    }
    let Ok(mut context) = context.single_mut() else {
        pending.0.clear();
        return;
    };
    let set = &mut *context.rigidbody_set;
    // Per body: each impulse (N·s) with its point, m.
    let mut per_body: Vec<(Entity, Vec<(SimVec3, SimVec3)>)> = Vec::new();
    for (entity, impulse, point) in pending.0.drain(..) {
        match per_body.iter_mut().find(|(e, _)| *e == entity) {
            Some((_, parts)) => parts.push((impulse, point)),
            None => per_body.push((entity, vec![(impulse, point)])),
        }
    }
    let weight_step = settings.gravity.length() as Real * time.delta_secs_f64();
    for (entity, parts) in per_body {
        let Some(rb) = set
            .entity2body()
            .get(&entity)
            .copied()
            .and_then(|h| set.bodies.get_mut(h))
        else {
            continue;
        };
        let asleep = rb.is_sleeping();
        let sum: SimVec3 = parts.iter().map(|(j, _)| j).sum();
        if asleep && sum.norm() <= WAKE_SUPPORT * rb.mass() as Real * weight_step {
            continue;
        }
        for (impulse, point) in parts {
            rb.apply_impulse_at_point(glam(&impulse), glam(&point), asleep);
        }
        if let Ok(mut velocity) = velocities.get_mut(entity) {
            velocity.linear = rb.linvel();
            velocity.angular = rb.angvel();
        }
    }
}

/// A [`ContactQuery`] answered by rapier: candidates from the broad phase's tree, then
/// point projections and ray casts on each candidate's shape.
struct RapierQuery<'a, 'c> {
    context: &'a bevy_rapier3d::plugin::RapierContext<'c>,
    /// The colliders in the body's swept box, with their world boxes (min, max) and
    /// how deep inside a vertex still touches them (`touch`'s `deepest`, m).
    candidates: Vec<(ColliderHandle, Vec3, Vec3, Real)>,
    /// The body asking: a rigid fragment just woken back into FEM is still in
    /// rapier's sets until rapier's next step, and must not touch itself.
    this: Entity,
}

/// The nearest point of an oriented triangle mesh at `pose` to `p`, and whether `p`
/// is inside it: one projection with its location, inside from the pseudo-normal of
/// the feature it lands on — the point `project_point` and the answer
/// `contains_point` give, bit for bit, with one traversal instead of two (200K points
/// about a torus: 0.53–0.56 s against 1.05–1.19 s).
fn project_oriented(mesh: &TriMesh, pose: &Pose, p: Vec3) -> (PointProjection, bool) {
    let (local, _) = mesh.project_local_point_and_get_location(pose.inverse_transform_point(p), false);
    (local.transform_by(pose), local.is_inside)
}

/// [`project_oriented`] for a point that matters only within `within` of the surface:
/// `None` when no triangle is that near. The traversal stops at `within`, so a vertex
/// inside a neighbour's box but away from its surface (most of them, in a heap of
/// rigid fragments) visits a few nodes instead of searching the whole mesh for its
/// nearest triangle.
fn project_oriented_within(mesh: &TriMesh, pose: &Pose, p: Vec3, within: Real) -> Option<(PointProjection, bool)> {
    // Slightly wider than asked: the caller's own comparisons decide at `within`.
    let bound = (within as f32) * (1.0 + 1e-4) + 1e-7;
    let (local, _) =
        mesh.project_local_point_and_get_location_with_max_dist(pose.inverse_transform_point(p), false, bound)?;
    Some((local.transform_by(pose), local.is_inside))
}

/// What a vertex moving from `p0` to `p1` touches on `shape` at `pose`: the gap at
/// `p0` (negative inside), the outward normal and the nearest point, or `None` when
/// it stays farther than `margin`. On an oriented triangle mesh (a fragment's surface)
/// a vertex deeper inside than `deepest` touches nothing, and the mesh's projection
/// stops there ([`project_oriented_within`]): an FEM piece passes a tenth of its
/// thinnest extent (deeper, the nearest face is no guide to the way out, and pushing
/// along it launched pieces), a rigid fragment half its box's thinnest extent (no
/// point inside lies deeper).
fn touch(
    shape: &dyn Shape,
    pose: &Pose,
    p0: Vec3,
    p1: Vec3,
    margin: Real,
    solid_inside: bool,
    deepest: Real,
) -> Option<(Real, Vec3, Vec3)> {
    let path = p1 - p0;
    let reach = path.length() as Real + margin;
    let oriented = shape.as_trimesh().filter(|m| m.pseudo_normals_if_oriented().is_some());
    // A triangle mesh's plain projection does not say inside; an oriented one's does.
    // On an oriented mesh only points within `within`, or inside by up to `deepest`,
    // matter (`None` for the others).
    let project = |p: Vec3, within: Real| match oriented {
        Some(mesh) => project_oriented_within(mesh, pose, p, within.max(deepest)).filter(|(proj, inside)| {
            (p - proj.point).length() as Real <= if *inside && solid_inside { deepest } else { within }
        }),
        None => {
            let proj = shape.project_point(pose, p, false);
            Some((proj, proj.is_inside && shape.as_trimesh().is_none()))
        }
    };
    let (proj, inside) = project(p0, reach)?;
    let inside = inside && solid_inside;
    let d = p0 - proj.point;
    let dist = d.length();
    let (mut gap, mut normal) = if dist > 1e-7 {
        let n = if inside { -d / dist } else { d / dist };
        (if inside { -dist } else { dist } as Real, n)
    } else if let Some(mesh) = shape.as_trimesh() {
        // On a triangle mesh (another body; a crack's two faces coincide when it
        // opens): the outward normal of the triangle it sits on.
        let local = pose.inverse_transform_point(p0);
        let (_, feature) = mesh.project_local_point_and_get_feature(local);
        let FeatureId::Face(t) = feature else { return None };
        let n = mesh.triangle(t % mesh.num_triangles() as u32).normal()?;
        (0.0, pose.rotation * n)
    } else {
        // On the surface: the normal of the face the vertex sits on.
        let dir = if path.length() > 1e-9 {
            path.normalize()
        } else {
            Vec3::NEG_Y
        };
        let ray = Ray::new(p0 - dir * 1e-3, dir);
        let hit = shape.cast_ray_and_get_normal(pose, &ray, 2e-3, false)?;
        (0.0, hit.normal)
    };
    if gap > reach {
        return None;
    }
    if gap > margin {
        // Swept: the face the vertex crosses this step, which for a thin plate is not
        // the nearest face at the end.
        let ray = Ray::new(p0, path);
        match shape.cast_ray_and_get_normal(pose, &ray, 1.0, true) {
            Some(hit) if hit.time_of_impact > 0.0 => {
                normal = hit.normal;
                gap = -(path.dot(hit.normal) * hit.time_of_impact) as Real;
            }
            _ => {
                // Rare (a path that misses the face it ends behind): projected in full.
                let (end, end_inside) = match oriented {
                    Some(mesh) => project_oriented(mesh, pose, p1),
                    None => project(p1, margin)?,
                };
                if !(end_inside && solid_inside) && (p1 - end.point).length() as Real > margin {
                    return None;
                }
            }
        }
    }
    Some((gap, normal, proj.point))
}

/// How a dynamic rapier body answers an impulse (`None` for fixed, kinematic and
/// massless ones).
fn rigid_response(rb: &bevy_rapier3d::rapier::dynamics::RigidBody) -> Option<RigidResponse> {
    if !rb.is_dynamic() || rb.mass() <= 0.0 {
        return None;
    }
    let i = rb.mass_properties().effective_world_inv_inertia;
    Some(RigidResponse {
        inv_mass: 1.0 / rb.mass() as Real,
        inv_inertia: Mat3::new(
            i.m11 as Real,
            i.m12 as Real,
            i.m13 as Real,
            i.m12 as Real,
            i.m22 as Real,
            i.m23 as Real,
            i.m13 as Real,
            i.m23 as Real,
            i.m33 as Real,
        ),
        center: sim(rb.center_of_mass()),
    })
}

impl ContactQuery for RapierQuery<'_, '_> {
    fn begin(&mut self, min: &SimVec3, max: &SimVec3) -> bool {
        let entities = colliders_in(self.context, min, max);
        let map = self.context.colliders.entity2collider();
        let colliders = &self.context.colliders.colliders;
        self.candidates = entities
            .iter()
            .filter(|&&e| e != self.this)
            .filter_map(|e| map.get(e).copied())
            .filter_map(|h| {
                let collider = colliders.get(h)?;
                let aabb = collider.compute_aabb();
                // A rigid fragment's closed surface: no point inside it is farther from
                // it than half its box's thinnest extent (a line along that axis leaves
                // the box, so crosses the surface, within that), so every inside point
                // is found by a projection bounded there.
                let deepest = collider.shape().as_trimesh().map_or(Real::INFINITY, |mesh| {
                    let extent = mesh.local_aabb().extents();
                    0.501 * extent.x.min(extent.y).min(extent.z) as Real
                });
                Some((h, aabb.mins, aabb.maxs, deepest))
            })
            .collect();
        !self.candidates.is_empty()
    }

    fn query(&mut self, from: &SimVec3, to: &SimVec3, margin: Real, out: &mut Vec<ContactPoint>) {
        let colliders = &self.context.colliders.colliders;
        let bodies = &self.context.rigidbody_set.bodies;
        let p = glam(from);
        // A vertex farther from a collider's box than it moves plus the margin cannot
        // touch the collider: skipped before the (GJK) projection, which in a heap of
        // rigid fragments was most of contact's time. (It also drops contacts parry's
        // convex projection reported as deep inside a rigid fragment's hull for
        // vertices outside the hull's box: seen 5 mm outside, reported 11 mm deep.)
        let reach = ((to - from).norm() + margin) as f32;
        for &(handle, min, max, deepest) in &self.candidates {
            if (min - p).max(p - max).max(Vec3::ZERO).length() > reach * 1.001 + 1e-6 {
                continue;
            }
            let Some(collider) = colliders.get(handle) else {
                continue;
            };
            let Some((gap, normal, at)) = touch(
                collider.shape(),
                collider.position(),
                glam(from),
                glam(to),
                margin,
                true,
                deepest,
            ) else {
                continue;
            };
            let parent = collider.parent().and_then(|h| bodies.get(h));
            let velocity = parent.map_or(Vec3::ZERO, |rb| rb.velocity_at_point(at));
            let rigid = parent.and_then(rigid_response);
            let entity = self.context.colliders.collider_entity(handle);
            let Some(entity) = entity else { continue };
            out.push(ContactPoint {
                normal: sim(normal).normalize(),
                gap,
                velocity: sim(velocity),
                friction: collider.friction() as Real,
                restitution: collider.restitution() as Real,
                other: entity.to_bits(),
                rigid,
                partner: None,
            });
        }
    }
}

/// Rapier's colliders (when the bridge is active) and the other bodies.
struct SceneQuery<'a, 'c, 'b> {
    rapier: Option<RapierQuery<'a, 'c>>,
    bodies: BodyQuery<'b>,
}

impl ContactQuery for SceneQuery<'_, '_, '_> {
    fn begin(&mut self, min: &SimVec3, max: &SimVec3) -> bool {
        // A rigid fragment is a rapier collider; with a relative whose crack has not
        // opened it does not collide, as between two FEM pieces: not a candidate.
        let (opening, this) = (&self.bodies.contacts.opening, self.bodies.this);
        let rapier = self.rapier.as_mut().is_some_and(|r| {
            r.begin(min, max) && {
                if !opening.is_empty() {
                    let colliders = &r.context.colliders;
                    r.candidates.retain(|&(handle, ..)| {
                        colliders
                            .collider_entity(handle)
                            .is_none_or(|e| !opening.contains(&pair(this, e)))
                    });
                }
                !r.candidates.is_empty()
            }
        });
        let bodies = self.bodies.begin(min, max);
        rapier || bodies
    }

    fn query(&mut self, from: &SimVec3, to: &SimVec3, margin: Real, out: &mut Vec<ContactPoint>) {
        if let Some(r) = self.rapier.as_mut().filter(|r| !r.candidates.is_empty()) {
            r.query(from, to, margin, out);
        }
        if !self.bodies.candidates.is_empty() {
            self.bodies.query(from, to, margin, out);
        }
    }
}

/// A body's surface as the other bodies see it.
pub(crate) struct Snapshot {
    /// Bounds of the surface (or the nodes), m.
    min: SimVec3,
    max: SimVec3,
    /// Surface vertices, m, and the nodes (with weights) each is a sum of.
    positions: Vec<SimVec3>,
    elements: Vec<([u32; 4], [Real; 4])>,
    triangles: Vec<[u32; 3]>,
    /// The surface as a parry triangle mesh with pseudo-normals (inside tests), built
    /// when another body first comes near and kept from frame to frame while the
    /// surface only moves rigidly: last frame's.
    cache: Option<SurfaceMesh>,
    /// This frame's mesh, resolved when first asked, from whichever thread gathers
    /// the contacts of a body that comes near (the mesh is the same whichever asks).
    now: std::sync::OnceLock<NowMesh>,
    /// How far it moves in the step being solved (its mean), m: others sweep
    /// against that.
    shift: SimVec3,
    /// kg.
    mass: Real,
}

/// A snapshot's mesh for this frame.
enum NowMesh {
    /// Last frame's, moved rigidly by this pose.
    Moved(Pose),
    /// Built anew from this frame's surface.
    Built(Box<SurfaceMesh>),
    /// None can be built (no triangles, or parry refused them).
    Missing,
}

/// A body's surface as a parry mesh, in the placement it was built in.
struct SurfaceMesh {
    mesh: TriMesh,
    triangles: Vec<[u32; 3]>,
    /// The surface vertices it was built from, m, and their mean.
    reference: Vec<SimVec3>,
    center: SimVec3,
}

/// Farthest a surface vertex may be from where the rigid motion that best fits the
/// whole surface puts it for the cached mesh to stand for the surface, m (a tenth of
/// the default contact margin).
const MESH_REUSE_TOLERANCE: Real = 1e-4;

impl SurfaceMesh {
    /// The rigid motion taking `reference` onto `positions` (Kabsch), if every vertex
    /// lands within [`MESH_REUSE_TOLERANCE`] of where it is.
    fn fit(&self, positions: &[SimVec3]) -> Option<Pose> {
        if positions.len() != self.reference.len() || positions.is_empty() {
            return None;
        }
        let center = positions.iter().sum::<SimVec3>() / positions.len() as Real;
        let h: Mat3 = self
            .reference
            .iter()
            .zip(positions)
            .map(|(a, b)| (a - self.center) * (b - center).transpose())
            .sum();
        let svd = h.svd(true, true);
        let (u, v_t) = (svd.u?, svd.v_t?);
        let mut v = v_t.transpose();
        if (v * u.transpose()).determinant() < 0.0 {
            let flipped = -v.column(2);
            v.set_column(2, &flipped);
        }
        let r = v * u.transpose();
        let fits = self
            .reference
            .iter()
            .zip(positions)
            .all(|(a, b)| (r * (a - self.center) + center - b).norm() <= MESH_REUSE_TOLERANCE);
        if !fits {
            return None;
        }
        let q = nalgebra::UnitQuaternion::from_matrix(&r);
        let rotation = Quat::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize();
        let translation = center - r * self.center;
        Some(Pose::from_parts(glam(&translation), rotation))
    }
}

impl Snapshot {
    fn of(body: &crate::sim::Body, cache: Option<SurfaceMesh>) -> Self {
        let positions = body.surface_positions();
        let (mut min, mut max) = (SimVec3::repeat(Real::INFINITY), SimVec3::repeat(Real::NEG_INFINITY));
        for p in &positions {
            min = min.inf(p);
            max = max.sup(p);
        }
        Self {
            min,
            max,
            positions,
            elements: body.surface_elements(),
            triangles: body.mesh().surface().triangles.clone(),
            cache,
            now: std::sync::OnceLock::new(),
            shift: SimVec3::zeros(),
            mass: body.total_mass(),
        }
    }

    /// The surface as a parry mesh and where it is: last frame's mesh moved rigidly
    /// when the surface only moved rigidly since, else built anew.
    fn mesh(&self) -> Option<(&TriMesh, Pose)> {
        let now = self.now.get_or_init(|| {
            let kept = self
                .cache
                .as_ref()
                .filter(|c| c.triangles == self.triangles)
                .and_then(|c| c.fit(&self.positions));
            if let Some(pose) = kept {
                return NowMesh::Moved(pose);
            }
            if self.triangles.is_empty() {
                return NowMesh::Missing;
            }
            let vertices: Vec<Vec3> = self.positions.iter().map(glam).collect();
            let built = TriMesh::with_flags(vertices.clone(), self.triangles.clone(), TriMeshFlags::ORIENTED)
                .or_else(|_| TriMesh::new(vertices, self.triangles.clone()));
            match built {
                Ok(mesh) => NowMesh::Built(Box::new(SurfaceMesh {
                    mesh,
                    triangles: self.triangles.clone(),
                    reference: self.positions.clone(),
                    center: self.positions.iter().sum::<SimVec3>() / self.positions.len().max(1) as Real,
                })),
                Err(_) => NowMesh::Missing,
            }
        });
        match now {
            NowMesh::Moved(pose) => self.cache.as_ref().map(|c| (&c.mesh, *pose)),
            NowMesh::Built(built) => Some((&built.mesh, Pose::IDENTITY)),
            NowMesh::Missing => None,
        }
    }

    /// The mesh the next frame may move rather than build: this frame's, or last
    /// frame's if this frame asked for none.
    fn take_cache(&mut self) -> Option<SurfaceMesh> {
        match self.now.take() {
            None | Some(NowMesh::Moved(_)) => self.cache.take(),
            Some(NowMesh::Built(built)) => Some(*built),
            Some(NowMesh::Missing) => None,
        }
    }

    /// The point of surface vertices `vertices` with weights `w` as a weighted sum of
    /// the body's nodes.
    fn point(&self, body: usize, vertices: &[(usize, Real)]) -> BodyPoint {
        let mut p = BodyPoint {
            body,
            nodes: [0; PARTNER_NODES],
            weights: [0.0; PARTNER_NODES],
            len: 0,
        };
        for &(vertex, wv) in vertices {
            let (tet, wt) = self.elements[vertex];
            for k in 0..4 {
                let w = wv * wt[k];
                if w <= 0.0 {
                    continue;
                }
                match p.nodes[..p.len].iter().position(|&n| n == tet[k]) {
                    Some(i) => p.weights[i] += w,
                    None if p.len < PARTNER_NODES => {
                        p.nodes[p.len] = tet[k];
                        p.weights[p.len] = w;
                        p.len += 1;
                    }
                    None => {}
                }
            }
        }
        let total: Real = p.weights[..p.len].iter().sum();
        if total > 0.0 {
            p.weights[..p.len].iter_mut().for_each(|w| *w /= total);
        }
        p
    }
}

/// Every body's surface for contact between bodies (taken before the step, retaken
/// between substeps).
#[derive(Resource, Default)]
pub(crate) struct BodyContacts {
    snapshots: Vec<Snapshot>,
    entities: Vec<Entity>,
    index: rustc_hash::FxHashMap<Entity, usize>,
    /// The bodies of this step's solve and their indices in it.
    solving: rustc_hash::FxHashMap<Entity, usize>,
    /// Sleeping bodies this step's contacts woke.
    woken: rustc_hash::FxHashSet<Entity>,
    /// Pairs split by a crack that has not opened yet: their crack faces coincide
    /// (and the fine surfaces of neighbouring pieces can overlap a little), so they
    /// do not collide until their bounding boxes are apart.
    opening: rustc_hash::FxHashSet<(Entity, Entity)>,
    /// Last step's contact impulses, N·s, by (body, its node count, node, other
    /// object): the next solve starts from them ([`crate::sim::contact`]'s warm
    /// start). The node count stands for the body's topology: a body rebuilt by a
    /// crack renumbers its nodes and starts cold.
    warm: rustc_hash::FxHashMap<(Entity, u32, u32, u64), SimVec3>,
}

/// Constraints holding the surface points of solved bodies off vertices of other
/// objects (sleepers' and colliders' corners): one per node and other object, the
/// tightest, as a body's own samples are.
#[derive(Default)]
struct HeldOff {
    constraints: Vec<crate::sim::contact::NodeConstraint>,
    slot: rustc_hash::FxHashMap<(usize, usize, usize), usize>,
}

impl HeldOff {
    /// Holds the surface points `found` of body `k` (its `snapshot`) off the vertices
    /// of other object `o` touching them (each with its position and velocity), with
    /// friction coefficient `mu`; a `rigid` other takes its impulses at its vertices.
    #[allow(clippy::too_many_arguments)]
    fn hold(
        &mut self,
        snapshot: &Snapshot,
        k: usize,
        found: &[(Touching, SimVec3, SimVec3)],
        o: usize,
        rigid: bool,
        mu: Real,
        dt: Real,
        settings: &crate::sim::contact::ContactSettings,
    ) {
        for &((gap, normal, vertices), vertex, velocity) in found {
            let at = rigid.then_some(vertex);
            let point = snapshot.point(k, &vertices);
            let target = crate::sim::contact::closing_target(gap, dt, settings.max_push_speed);
            for n in 0..point.len {
                if point.weights[n] <= 1e-9 {
                    continue;
                }
                let c = crate::sim::contact::NodeConstraint {
                    body: k,
                    node: point.nodes[n] as usize,
                    // The surface keeps from moving into the vertex.
                    normal: -normal,
                    target,
                    velocity,
                    at,
                    other: o,
                    partner: None,
                    mu_static: mu,
                    mu_kinetic: mu * settings.kinetic_ratio,
                };
                crate::sim::contact::keep_tightest(&mut self.slot, &mut self.constraints, (k, c.node, o), c);
            }
        }
    }
}

/// The entities of the (non-sensor) rapier colliders whose boxes may meet the box
/// `min`–`max`, m (rapier's broad phase, conservative).
fn colliders_in(context: &bevy_rapier3d::plugin::RapierContext<'_>, min: &SimVec3, max: &SimVec3) -> Vec<Entity> {
    let aabb = Aabb3d {
        min: glam(min).into(),
        max: glam(max).into(),
    };
    context.with_query_pipeline(QueryFilter::default().exclude_sensors(), |qp| {
        qp.intersect_aabb_conservative(aabb).collect()
    })
}

/// The corners of `shape` at `pose` (a box's eight, a hull's or a triangle mesh's
/// vertices, a compound's parts'), m; none for round shapes and half-spaces.
fn shape_corners(shape: &dyn Shape, pose: &Pose, out: &mut Vec<Vec3>) {
    if let Some(b) = shape.as_cuboid() {
        let h = b.half_extents;
        for k in 0..8 {
            let sign = |bit: usize| if k & bit != 0 { 1.0 } else { -1.0 };
            out.push(*pose * Vec3::new(sign(1) * h.x, sign(2) * h.y, sign(4) * h.z));
        }
    } else if let Some(h) = shape.as_convex_polyhedron() {
        out.extend(h.points().iter().map(|p| *pose * *p));
    } else if let Some(m) = shape.as_trimesh() {
        out.extend(m.vertices().iter().map(|p| *pose * *p));
    } else if let Some(c) = shape.as_compound() {
        for (local, part) in c.shapes() {
            shape_corners(part.as_ref(), &(*pose * *local), out);
        }
    }
}

/// A vertex touching a surface: its gap, m, the normal out of the surface, and the
/// triangle's vertices with the barycentric weights of the touched point.
type Touching = (Real, SimVec3, [(usize, Real); 3]);

impl BodyContacts {
    /// Contacts of sleeping bodies' surface vertices with the surfaces of the bodies
    /// being solved. A sleeping body is a fixed obstacle and its vertices are not
    /// queried as an awake body's are, so a body resting on a sleeper's edge or corner
    /// (the sleeper's vertices against its face) would sink into it unseen: each such
    /// vertex holds the nodes of the awake surface point it touches (a convex
    /// combination, as for the awake body's own samples) to the bound, with the
    /// sleeper as the fixed other side (so a hard enough push wakes it).
    fn sleeper_contacts(
        &mut self,
        dt: Real,
        settings: &crate::sim::contact::ContactSettings,
        gathered: &mut crate::sim::contact::Gathered,
        out: &mut HeldOff,
    ) {
        for i in 0..self.snapshots.len() {
            let sleeper = self.entities[i];
            if self.solving.contains_key(&sleeper) {
                continue;
            }
            for j in 0..self.snapshots.len() {
                let awake = self.entities[j];
                let Some(&k) = self.solving.get(&awake) else { continue };
                if self.opening.contains(&pair(sleeper, awake)) {
                    continue;
                }
                let (lo, hi) = self.reach_box(j, settings.margin);
                let near: Vec<(SimVec3, SimVec3)> = self.snapshots[i]
                    .positions
                    .iter()
                    .filter(|p| (0..3).all(|d| p[d] >= lo[d] && p[d] <= hi[d]))
                    .map(|p| (*p, SimVec3::zeros()))
                    .collect();
                let found = self.touching(j, &near, dt, settings.margin);
                if found.is_empty() {
                    continue;
                }
                let o = gathered.other_keyed(sleeper.to_bits(), None);
                out.hold(&self.snapshots[j], k, &found, o, false, settings.friction, dt, settings);
            }
        }
    }

    /// Contacts of rapier colliders' corners (a box's, a hull's, a rigid fragment's
    /// surface vertices) with the surfaces of the bodies being solved. A body's own
    /// samples keep it out of a collider, but a collider's corner pressing into the
    /// body's face between them sinks in unseen, as a sleeper's would: in a blasted
    /// heap, the rigid fragments whose surfaces reached 1–5 cm into a relaxed FEM
    /// piece (holding it in FEM) had every corner of that piece outside them, and
    /// most had their own corners up to 5.7 cm inside it. Each corner holds the nodes
    /// of the surface point it touches to the bound against the collider, pushing a
    /// dynamic rigid body back as the body's own contacts with it do. Corners are
    /// found within the box the body's surface sweeps this step; one arriving faster
    /// is found the next.
    fn collider_corner_contacts(
        &mut self,
        context: &bevy_rapier3d::plugin::RapierContext<'_>,
        dt: Real,
        settings: &crate::sim::contact::ContactSettings,
        gathered: &mut crate::sim::contact::Gathered,
        out: &mut HeldOff,
    ) {
        let rigid_bodies = &context.rigidbody_set.bodies;
        let mut corners: Vec<Vec3> = Vec::new();
        for j in 0..self.snapshots.len() {
            let awake = self.entities[j];
            let Some(&k) = self.solving.get(&awake) else { continue };
            let (lo, hi) = self.reach_box(j, settings.margin);
            for (entity, collider) in self.colliders_near(context, awake, &lo, &hi) {
                corners.clear();
                shape_corners(collider.shape(), collider.position(), &mut corners);
                let parent = collider.parent().and_then(|h| rigid_bodies.get(h));
                let near: Vec<(SimVec3, SimVec3)> = corners
                    .iter()
                    .map(|&c| sim(c))
                    .filter(|p| (0..3).all(|d| p[d] >= lo[d] && p[d] <= hi[d]))
                    .map(|p| {
                        (
                            p,
                            parent.map_or(SimVec3::zeros(), |rb| sim(rb.velocity_at_point(glam(&p)))),
                        )
                    })
                    .collect();
                if near.is_empty() {
                    continue;
                }
                let found = self.touching(j, &near, dt, settings.margin);
                if found.is_empty() {
                    continue;
                }
                let o = gathered.other_keyed(entity.to_bits(), parent.and_then(rigid_response));
                let mu = 0.5 * (settings.friction + collider.friction() as Real);
                let rigid = parent.is_some_and(|rb| rb.is_dynamic());
                out.hold(&self.snapshots[j], k, &found, o, rigid, mu, dt, settings);
            }
        }
    }

    /// Marks for waking every sleeping body that a moving dynamic rapier body's corner
    /// is inside or would reach within two steps of `dt` (plus `margin`, m). Rapier
    /// does not see our bodies and a sleeper is not solved, so a rigid fragment
    /// landing on a sleeping piece would sink into it unheld; woken a step ahead, the
    /// piece's corner contacts catch it ([`Self::collider_corner_contacts`]; woken
    /// only once inside, a box falling at 0.8 m/s was past their reach by then and
    /// fell through). Rigid bodies rapier has put to sleep do not move and are
    /// skipped.
    fn wake_approached(&mut self, context: &bevy_rapier3d::plugin::RapierContext<'_>, dt: Real, margin: Real) {
        let asleep = |e: &Entity| !self.solving.contains_key(e) && !self.woken.contains(e);
        if !self.entities.iter().take(self.snapshots.len()).any(asleep) {
            return;
        }
        let rigid_bodies = &context.rigidbody_set.bodies;
        // Corners with how far each may come, m.
        let mut corners: Vec<(Vec3, Real)> = Vec::new();
        let mut shape: Vec<Vec3> = Vec::new();
        // The broad phase is asked for colliders within reach of the fastest moving
        // body's translation (a spinning body's corners may come faster, and are then
        // found a step later).
        let fastest = rigid_bodies
            .iter()
            .filter(|(_, rb)| rb.is_dynamic() && !rb.is_sleeping())
            .map(|(_, rb)| rb.linvel().length() as Real)
            .fold(0.0, Real::max);
        let ahead = SimVec3::repeat(margin + 2.0 * dt * fastest);
        for i in 0..self.snapshots.len() {
            let sleeper = self.entities[i];
            if self.solving.contains_key(&sleeper) || self.woken.contains(&sleeper) {
                continue;
            }
            let (lo, hi) = (self.snapshots[i].min, self.snapshots[i].max);
            corners.clear();
            for (_, collider) in self.colliders_near(context, sleeper, &(lo - ahead), &(hi + ahead)) {
                let Some(rb) = collider
                    .parent()
                    .and_then(|h| rigid_bodies.get(h))
                    .filter(|rb| rb.is_dynamic() && !rb.is_sleeping())
                else {
                    continue;
                };
                shape.clear();
                shape_corners(collider.shape(), collider.position(), &mut shape);
                corners.extend(shape.iter().map(|&p| {
                    let reach = margin + 2.0 * dt * rb.velocity_at_point(p).length() as Real;
                    (p, reach)
                }));
            }
            corners.retain(|(p, reach)| (0..3).all(|d| p[d] as Real >= lo[d] - reach && p[d] as Real <= hi[d] + reach));
            if corners.is_empty() {
                continue;
            }
            let Some((mesh, pose)) = self.snapshots[i].mesh() else {
                continue;
            };
            if mesh.pseudo_normals_if_oriented().is_none() {
                continue;
            }
            let near = corners.iter().any(|&(p, reach)| {
                project_oriented_within(mesh, &pose, p, reach)
                    .is_some_and(|(proj, inside)| inside || (p - proj.point).length() as Real <= reach)
            });
            if near {
                self.woken.insert(sleeper);
            }
        }
    }

    /// The rapier colliders whose boxes may meet `min`–`max` (m) that can touch body
    /// `me`: not `me` itself (a rigid fragment just woken is in rapier's sets until its
    /// next step), nor a relative whose crack has not opened.
    fn colliders_near<'c>(
        &self,
        context: &'c bevy_rapier3d::plugin::RapierContext<'_>,
        me: Entity,
        min: &SimVec3,
        max: &SimVec3,
    ) -> Vec<(Entity, &'c bevy_rapier3d::rapier::geometry::Collider)> {
        let map = context.colliders.entity2collider();
        let colliders = &context.colliders.colliders;
        colliders_in(context, min, max)
            .into_iter()
            .filter(|&entity| entity != me && !self.opening.contains(&pair(me, entity)))
            .filter_map(|entity| Some((entity, map.get(&entity).and_then(|&h| colliders.get(h))?)))
            .collect()
    }

    /// The box body `j`'s surface sweeps this step, widened by `margin`, m.
    fn reach_box(&self, j: usize, margin: Real) -> (SimVec3, SimVec3) {
        let s = &self.snapshots[j];
        let reach = SimVec3::repeat(s.shift.norm() + margin);
        (s.min - reach, s.max + reach)
    }

    /// Where `points` (world positions, m, each moving at its velocity, m/s) touch
    /// the surface of body `j` this step, swept against where that surface is heading:
    /// with the velocity of each point.
    fn touching(
        &mut self,
        j: usize,
        points: &[(SimVec3, SimVec3)],
        dt: Real,
        margin: Real,
    ) -> Vec<(Touching, SimVec3, SimVec3)> {
        if points.is_empty() {
            return Vec::new();
        }
        let snapshot = &mut self.snapshots[j];
        let shift = snapshot.shift;
        let thinnest = (0..3)
            .map(|d| snapshot.max[d] - snapshot.min[d])
            .fold(Real::INFINITY, Real::min);
        let Some((mesh, pose)) = snapshot.mesh() else {
            return Vec::new();
        };
        let oriented = mesh.pseudo_normals_if_oriented().is_some();
        let mut found = Vec::new();
        for &(p, v) in points {
            let (from, to) = (glam(&p), glam(&(p + v * dt - shift)));
            let Some((gap, normal, at)) = touch(mesh, &pose, from, to, margin, oriented, 0.1 * thinnest) else {
                continue;
            };
            if -gap > 0.1 * thinnest {
                continue;
            }
            let (_, feature) = mesh.project_local_point_and_get_feature(pose.inverse_transform_point(at));
            if let FeatureId::Face(t) = feature {
                found.push((gap, sim(normal).normalize(), sim(at), t as usize, p, v));
            }
        }
        found
            .into_iter()
            .filter_map(|(gap, normal, at, t, p, v)| {
                let tri = snapshot.triangles.get(t)?.map(|v| v as usize);
                let [a, b, c] = tri.map(|v| snapshot.positions[v]);
                let w = barycentric(&at, &a, &b, &c);
                Some(((gap, normal, [(tri[0], w[0]), (tri[1], w[1]), (tri[2], w[2])]), p, v))
            })
            .collect()
    }

    /// Marks for waking every sleeping body with a surface vertex deeper than `depth`
    /// inside a body of this step's solve: a sleeping body is a fixed obstacle, and a
    /// vertex of it that got this deep (past what [`Self::sleeper_contacts`] holds,
    /// or left by a crack that just opened) is better resolved with both sides moving.
    fn wake_overlapped(&mut self, depth: Real) {
        let overlaps = |a: &Snapshot, b: &Snapshot| (0..3).all(|d| a.min[d] <= b.max[d] && b.min[d] <= a.max[d]);
        for i in 0..self.snapshots.len() {
            let sleeper = self.entities[i];
            if self.solving.contains_key(&sleeper) {
                continue;
            }
            for j in 0..self.snapshots.len() {
                let other = self.entities[j];
                if !self.solving.contains_key(&other)
                    || self.opening.contains(&pair(sleeper, other))
                    || !overlaps(&self.snapshots[i], &self.snapshots[j])
                {
                    continue;
                }
                let (lo, hi) = (self.snapshots[j].min, self.snapshots[j].max);
                let inside: Vec<Vec3> = self.snapshots[i]
                    .positions
                    .iter()
                    .filter(|p| (0..3).all(|d| p[d] >= lo[d] && p[d] <= hi[d]))
                    .map(glam)
                    .collect();
                let Some((mesh, pose)) = self.snapshots[j].mesh() else {
                    continue;
                };
                if mesh.pseudo_normals_if_oriented().is_none() {
                    continue;
                }
                let deep = inside.iter().any(|&p| {
                    let (proj, inside) = project_oriented(mesh, &pose, p);
                    inside && (p - proj.point).length() as Real > depth
                });
                if deep {
                    self.woken.insert(sleeper);
                    break;
                }
            }
        }
    }
}

fn pair(a: Entity, b: Entity) -> (Entity, Entity) {
    if a < b { (a, b) } else { (b, a) }
}

/// Takes every body's surface before the solve (asleep ones too: they are obstacles
/// for the awake).
pub(crate) fn snapshot_bodies(
    bodies: Query<(Entity, &super::SimBody), Without<super::Frozen>>,
    born: Query<(Entity, &super::Fragment), Added<super::Fragment>>,
    rigid: Query<(Entity, &Transform, &super::RigidFragment)>,
    bridge: Option<Res<RapierBridge>>,
    mut contacts: ResMut<BodyContacts>,
) {
    let contacts = &mut *contacts;
    // Rigid fragments keep their relatives' pairs: a convex hull around a piece still
    // lying in its crack overlaps the pieces beside it.
    let rigid_boxes: rustc_hash::FxHashMap<Entity, (SimVec3, SimVec3)> = rigid
        .iter()
        .map(|(e, t, f)| {
            let (c, r) = (sim(t.translation), SimVec3::repeat(f.reach as Real));
            (e, (c - r, c + r))
        })
        .collect();
    // Cracks that opened last frame release their pairs; new fragments start
    // touching their parent and whatever their parent was still touching.
    // Pieces born of one parent in one frame share crack faces with each other too.
    let born: Vec<(Entity, Entity)> = born.iter().map(|(e, f)| (e, f.parent)).collect();
    for &(fragment, parent) in &born {
        let inherited: Vec<Entity> = contacts
            .opening
            .iter()
            .filter_map(|&(a, b)| (a == parent).then_some(b).or((b == parent).then_some(a)))
            .collect();
        contacts.opening.insert(pair(fragment, parent));
        for other in inherited {
            contacts.opening.insert(pair(fragment, other));
        }
        for &(sibling, _) in born.iter().filter(|&&(s, p)| p == parent && s != fragment) {
            contacts.opening.insert(pair(fragment, sibling));
        }
    }
    // Last frame's meshes, for bodies whose surface only moved rigidly since.
    let mut meshes: rustc_hash::FxHashMap<Entity, SurfaceMesh> = contacts
        .entities
        .drain(..)
        .zip(contacts.snapshots.drain(..))
        .filter_map(|(e, mut s)| s.take_cache().map(|c| (e, c)))
        .collect();
    contacts.index.clear();
    // A lone body touches nothing of ours, and without rapier no collider's corner.
    let rapier = bridge.is_some_and(|b| b.active);
    if bodies.iter().len() < 2 && rigid_boxes.is_empty() && !rapier {
        return;
    }
    for (entity, body) in &bodies {
        contacts.index.insert(entity, contacts.snapshots.len());
        contacts.entities.push(entity);
        contacts.snapshots.push(Snapshot::of(&body.0, meshes.remove(&entity)));
    }
    // A crack has opened once its two sides' boxes are apart.
    let (snapshots, index) = (&contacts.snapshots, &contacts.index);
    let bounds = |e: &Entity| {
        index
            .get(e)
            .map(|&i| (snapshots[i].min, snapshots[i].max))
            .or_else(|| rigid_boxes.get(e).copied())
    };
    contacts.opening.retain(|(a, b)| match (bounds(a), bounds(b)) {
        (Some(a), Some(b)) => (0..3).all(|d| a.0[d] <= b.1[d] && b.0[d] <= a.1[d]),
        _ => false,
    });
}

/// A [`ContactQuery`] answered by the other bodies' surfaces.
struct BodyQuery<'b> {
    contacts: &'b BodyContacts,
    /// Sleeping bodies this body's contacts woke (see [`BodyContacts::woken`]).
    woken: Vec<Entity>,
    this: Entity,
    /// The bodies whose bounds this body's step may reach (but not those it is
    /// parting from), with their place in the solve if they are in it.
    candidates: Vec<(usize, Option<usize>)>,
    friction: Real,
    restitution: Real,
}

impl ContactQuery for BodyQuery<'_> {
    fn begin(&mut self, min: &SimVec3, max: &SimVec3) -> bool {
        let this = self.contacts.index.get(&self.this).copied();
        let contacts = self.contacts;
        // Looked up once per body here, not once per queried point.
        self.candidates = (0..contacts.snapshots.len())
            .filter(|&i| Some(i) != this)
            .filter(|&i| {
                let s = &contacts.snapshots[i];
                (0..3).all(|d| s.min[d] <= max[d] && s.max[d] >= min[d])
            })
            .filter(|&i| !contacts.opening.contains(&pair(self.this, contacts.entities[i])))
            .map(|i| (i, contacts.solving.get(&contacts.entities[i]).copied()))
            .collect();
        !self.candidates.is_empty()
    }

    fn query(&mut self, from: &SimVec3, to: &SimVec3, margin: Real, out: &mut Vec<ContactPoint>) {
        for &(i, partner) in &self.candidates {
            let entity = self.contacts.entities[i];
            // Swept relative to the other body's own motion this step.
            let snapshot = &self.contacts.snapshots[i];
            let to = to - snapshot.shift;
            let reach = (to - from).norm() + margin;
            if (0..3).any(|d| from[d] < snapshot.min[d] - reach || from[d] > snapshot.max[d] + reach) {
                continue;
            }
            let thinnest = (0..3)
                .map(|d| snapshot.max[d] - snapshot.min[d])
                .fold(Real::INFINITY, Real::min);
            let Some((mesh, pose)) = snapshot.mesh() else { continue };
            let oriented = mesh.pseudo_normals_if_oriented().is_some();
            // Deep inside a piece (a tenth of its thinnest extent), nothing is touched
            // (see `touch`); nor is a face that deep along a vertex's path.
            let Some((gap, normal, at)) = touch(mesh, &pose, glam(from), glam(&to), margin, oriented, 0.1 * thinnest)
            else {
                continue;
            };
            if -gap > 0.1 * thinnest {
                continue;
            }
            // A sleeping body is a fixed obstacle and only this side's vertices see
            // the overlap (an edge cutting into its face between vertices is not
            // seen): one found inside it wakes it, so both sides are tested.
            if partner.is_none() && -gap > 2.0 * margin {
                self.woken.push(entity);
            }
            // Where the other surface is touched, as its nodes: the nearest triangle's
            // vertices by barycentric weights. A body in the solve moves with the
            // solution; a sleeping one is a fixed obstacle.
            let (_, feature) = mesh.project_local_point_and_get_feature(pose.inverse_transform_point(at));
            let partner = partner.map(|body| match feature {
                FeatureId::Face(t) if (t as usize) < snapshot.triangles.len() => {
                    let tri = snapshot.triangles[t as usize].map(|k| k as usize);
                    let [a, b, c] = tri.map(|k| snapshot.positions[k]);
                    let w = barycentric(&sim(at), &a, &b, &c);
                    snapshot.point(body, &[(tri[0], w[0]), (tri[1], w[1]), (tri[2], w[2])])
                }
                FeatureId::Vertex(v) if (v as usize) < snapshot.positions.len() => {
                    snapshot.point(body, &[(v as usize, 1.0)])
                }
                _ => {
                    let nearest = (0..snapshot.positions.len())
                        .min_by(|&a, &b| {
                            (snapshot.positions[a] - sim(at))
                                .norm_squared()
                                .total_cmp(&(snapshot.positions[b] - sim(at)).norm_squared())
                        })
                        .unwrap_or(0);
                    snapshot.point(body, &[(nearest, 1.0)])
                }
            });
            out.push(ContactPoint {
                normal: sim(normal).normalize(),
                gap,
                velocity: SimVec3::zeros(),
                // Both sides are fracture bodies with the same settings.
                friction: self.friction,
                restitution: self.restitution,
                other: entity.to_bits(),
                rigid: None,
                partner,
            });
        }
    }
}

/// Barycentric coordinates of `p` projected on triangle `abc` (clamped to it).
fn barycentric(p: &SimVec3, a: &SimVec3, b: &SimVec3, c: &SimVec3) -> [Real; 3] {
    let (v0, v1, v2) = (b - a, c - a, p - a);
    let (d00, d01, d11, d20, d21) = (v0.dot(&v0), v0.dot(&v1), v1.dot(&v1), v2.dot(&v0), v2.dot(&v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-300 {
        return [1.0, 0.0, 0.0];
    }
    let v = ((d11 * d20 - d01 * d21) / den).clamp(0.0, 1.0);
    let w = ((d00 * d21 - d01 * d20) / den).clamp(0.0, 1.0 - v);
    [1.0 - v - w, v, w]
}

/// A body's simulation, how long it has been relaxed, and whether it is a fragment
/// or a body that broke.
type Relaxing<'a> = (
    Entity,
    &'a super::SimBody,
    &'a mut super::RelaxedTime,
    Has<super::Fragment>,
    Option<&'a super::BodyFracture>,
);

/// Hands fragments whose strain energy per mass stayed below
/// [`super::RigidifySettings::max_strain_energy`] for
/// [`super::RigidifySettings::relax_time`] to rapier: a dynamic rigid body at the
/// fragment's centre of mass, the convex hull of its surface as collider (or, for a
/// concave piece whose hull would reach into a collider or an FEM body, its surface
/// as a triangle mesh), its exact mass and inertia (principal axes) and its linear
/// and angular momentum. The piece a broken body keeps counts as a fragment; intact bodies are handed over with
/// [`super::RigidifySettings::whole_bodies`]; pinned bodies never.
pub(crate) fn rigidify_relaxed_fragments(
    time: Res<Time>,
    settings: Res<super::FractureSettings>,
    bridge: Option<Res<RapierBridge>>,
    context: ReadRapierContext,
    mut bodies: Query<Relaxing, Without<super::Frozen>>,
    mut commands: Commands,
) {
    let rules = settings.rigidify;
    if !rules.enabled || !bridge.is_some_and(|b| b.active) {
        return;
    }
    let context = context.single().ok();
    let dt = time.delta_secs_f64();
    // Those relaxed long enough.
    let mut ready = Vec::new();
    for (entity, sim, mut relaxed, fragment, fracture) in &mut bodies {
        let body = &sim.0;
        let broken = fracture.is_some_and(|f| f.0.split().is_some());
        if !(fragment || broken || rules.whole_bodies) || body.has_pinned_nodes() {
            continue;
        }
        let mass = body.total_mass();
        if mass <= 0.0 || body.elastic_energy() > rules.max_strain_energy as Real * mass {
            relaxed.0 = 0.0;
            continue;
        }
        relaxed.0 += dt;
        if relaxed.0 >= rules.relax_time as Real {
            ready.push(entity);
        }
    }
    if ready.is_empty() {
        return;
    }
    // Where the bodies staying in FEM touch things: rapier does not see them, so a
    // collider must be checked against them here.
    let fem: Vec<FemPoints> = bodies
        .iter()
        .map(|(entity, sim, ..)| {
            let points: Vec<Vec3> = sim.0.contact_points().iter().map(glam).collect();
            let (min, max) = points.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            });
            FemPoints {
                entity,
                min,
                max,
                points,
            }
        })
        .collect();
    for entity in ready {
        let Ok((_, sim, mut relaxed, ..)) = bodies.get_mut(entity) else {
            continue;
        };
        let body = &sim.0;
        let Some(mut rigid) = rigid_state(body) else { continue };
        // The hull of a concave piece is larger than the piece. Where it would reach
        // into a rapier collider the piece rests against (a neighbour in a heap),
        // rapier would push the two apart, the jump would wake the piece back into
        // FEM, and it would relax and come back, over and over; where it would hold
        // part of a body still in FEM (which rapier does not see), that body would
        // find itself inside a rigid neighbour and be pushed out of it (a small awake
        // cube caught so in a notch flew off at 4 m/s: `tests/suite/rapier_contact.rs`;
        // in the blasted heap of `bench scatter` most jagged pieces' hulls hold a
        // neighbour so, and keeping them in FEM instead doubled its settled cost).
        // Such a piece goes over with its own closed surface as a triangle mesh
        // (crack faces through elements make jagged pieces, their hulls 1.3–5× their
        // volume), and stays in FEM while even that reaches into a collider deeper than
        // the overlap allowance.
        let reach = settings.contact.margin.max(0.01 * rigid.reach as Real);
        let into_collider = |rigid: &RigidState| {
            context
                .as_ref()
                .is_some_and(|c| collider_overlaps(c, entity, rigid, reach))
        };
        // Built only when needed: to tell a neighbour's overlap from a swallowed one,
        // or as the collider.
        let (own, center) = (std::cell::OnceCell::new(), rigid.center);
        let own_mesh = || own.get_or_init(|| surface_collider(body, &center)).as_ref();
        let swallows = || {
            engulfs_fem_points(
                &rigid,
                || own_mesh().and_then(|c| c.raw.as_trimesh()),
                entity,
                &fem,
                reach,
            )
        };
        if into_collider(&rigid) || swallows() {
            let Some(mesh) = own_mesh().cloned() else {
                relaxed.0 = 0.0;
                continue;
            };
            rigid.collider = mesh;
            let allowed = reach.max(rules.overlap_allowance as Real);
            if context
                .as_ref()
                .is_some_and(|c| collider_overlaps(c, entity, &rigid, allowed))
            {
                relaxed.0 = 0.0;
                continue;
            }
        }
        let mut e = commands.entity(entity);
        e.insert((
            RigidBody::Dynamic,
            rigid.collider,
            ColliderMassProperties::MassProperties(rigid.mass),
            Velocity {
                linear: rigid.linvel,
                angular: rigid.angvel,
            },
            Transform::from_translation(glam(&rigid.center)),
        ))
        .remove::<super::Sleeping>();
        relaxed.0 = 0.0;
        // The body itself moves into the component (taken by a command so the query
        // keeps its borrow).
        let center = rigid.center;
        let (linvel, angvel, reach) = (rigid.linvel, rigid.angvel, rigid.reach);
        e.queue(move |mut entity: EntityWorldMut| {
            if let Some(sim) = entity.take::<super::SimBody>() {
                entity.insert(super::RigidFragment {
                    body: sim.0,
                    center,
                    reach,
                    last: (linvel, angvel),
                });
            }
        });
    }
}

/// A body staying in FEM: its contact points and their box, m.
struct FemPoints {
    entity: Entity,
    min: Vec3,
    max: Vec3,
    points: Vec<Vec3>,
}

/// Whether `rigid`'s collider (its convex hull: a convex projection says inside),
/// placed at its centre, holds a contact point of an FEM body other than `entity`
/// deeper than `depth` m that `own` (the piece's own surface
/// as a triangle mesh, placed alike) does not hold: a neighbour the collider would
/// engulf. Points inside the piece's own surface are where the two already overlap in
/// FEM (pieces of one body do not collide until their crack opens), which the
/// hand-over neither adds nor removes.
fn engulfs_fem_points<'a>(
    rigid: &RigidState,
    own: impl Fn() -> Option<&'a TriMesh>,
    entity: Entity,
    fem: &[FemPoints],
    depth: Real,
) -> bool {
    let pose = Pose::from_translation(glam(&rigid.center));
    let shape = rigid.collider.raw.as_ref();
    let aabb = shape.compute_aabb(&pose);
    let (lo, hi) = (aabb.mins, aabb.maxs);
    fem.iter()
        .filter(|f| f.entity != entity && f.min.cmple(hi).all() && f.max.cmpge(lo).all())
        .flat_map(|f| &f.points)
        .filter(|p| p.cmpge(lo).all() && p.cmple(hi).all())
        .any(|&p| {
            let projected = shape.project_point(&pose, p, false);
            projected.is_inside
                && (p - projected.point).length() as Real > depth
                && !own().is_some_and(|mesh| project_oriented(mesh, &pose, p).1)
        })
}

/// The closed, outward surface of `body` as a triangle-mesh collider about `center`,
/// oriented (so what is inside it is known), if parry takes it as one.
fn surface_collider(body: &crate::sim::Body, center: &SimVec3) -> Option<Collider> {
    let triangles = body.mesh().surface().triangles.clone();
    if triangles.is_empty() {
        return None;
    }
    let vertices: Vec<Vec3> = body.surface_positions().iter().map(|p| glam(&(p - center))).collect();
    Collider::trimesh_with_flags(vertices, triangles, TriMeshFlags::ORIENTED).ok()
}

/// Whether `rigid`'s collider, placed at its centre, reaches more than `depth` m into
/// a rapier collider other than `entity`'s own.
fn collider_overlaps(
    context: &bevy_rapier3d::plugin::RapierContext<'_>,
    entity: Entity,
    rigid: &RigidState,
    depth: Real,
) -> bool {
    let pose = Pose::from_translation(glam(&rigid.center));
    let shape = rigid.collider.raw.as_ref();
    let map = context.colliders.entity2collider();
    let colliders = &context.colliders.colliders;
    context.with_query_pipeline(QueryFilter::default().exclude_sensors(), |qp| {
        qp.intersect_shape(pose.translation, pose.rotation, shape)
            .filter(|&e| e != entity)
            .filter_map(|e| colliders.get(*map.get(&e)?))
            .any(|collider| {
                bevy_rapier3d::rapier::parry::query::contact(&pose, shape, collider.position(), collider.shape(), 0.0)
                    .ok()
                    .flatten()
                    .is_some_and(|c| -(c.dist as Real) > depth)
            })
    })
}

/// A body as a rigid body: collider, mass properties and velocity.
struct RigidState {
    collider: Collider,
    mass: MassProperties,
    center: SimVec3,
    linvel: Vec3,
    angvel: Vec3,
    reach: f32,
}

fn rigid_state(body: &crate::sim::Body) -> Option<RigidState> {
    let center = body.center_of_mass();
    let mass = body.total_mass();
    let inertia = body.inertia();
    let (mut momentum, mut angular) = (SimVec3::zeros(), SimVec3::zeros());
    for i in 0..body.node_count() {
        let (m, r, v) = (body.node_mass(i), body.position(i) - center, body.velocity(i));
        momentum += v * m;
        angular += r.cross(&v) * m;
    }
    let omega = inertia.try_inverse().map_or(SimVec3::zeros(), |i| i * angular);
    let local: Vec<Vec3> = body.contact_points().iter().map(|p| glam(&(p - center))).collect();
    let reach = local.iter().map(|p| p.length()).fold(0.0, f32::max);
    let collider = Collider::convex_hull(&local)?;
    // Principal axes (a right-handed frame) and moments.
    let eig = nalgebra::SymmetricEigen::new(inertia);
    let mut axes = eig.eigenvectors;
    if axes.determinant() < 0.0 {
        axes.column_mut(2).neg_mut();
    }
    let frame = nalgebra::UnitQuaternion::from_matrix(&axes);
    let q = frame.quaternion();
    Some(RigidState {
        collider,
        mass: MassProperties {
            local_center_of_mass: Vec3::ZERO,
            mass: mass as f32,
            principal_inertia_local_frame: Quat::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
            principal_inertia: glam(&eig.eigenvalues.map(|x| x.max(0.0))),
        },
        center,
        linvel: glam(&(momentum / mass)),
        angvel: glam(&omega),
        reach,
    })
}

/// Hands a rigid fragment back to FEM when its velocity at its farthest point jumped
/// by more than [`super::RigidifySettings::wake_speed_change`] in a step (an impact),
/// its nodes placed by the rigid motion since the hand-over.
pub(crate) fn wake_rigid_fragments(
    settings: Res<super::FractureSettings>,
    mut rigid: Query<(Entity, &mut super::RigidFragment, &Velocity, &Transform)>,
    mut commands: Commands,
) {
    let limit = settings.rigidify.wake_speed_change;
    for (entity, mut fragment, velocity, transform) in &mut rigid {
        let (v0, w0) = fragment.last;
        let jump = (velocity.linear - v0).length() + (velocity.angular - w0).length() * fragment.reach;
        fragment.last = (velocity.linear, velocity.angular);
        if jump <= limit {
            continue;
        }
        let (rotation, t) = (transform.rotation, sim(transform.translation));
        let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            rotation.w as Real,
            rotation.x as Real,
            rotation.y as Real,
            rotation.z as Real,
        ));
        let (v, w) = (sim(velocity.linear), sim(velocity.angular));
        let center = fragment.center;
        commands
            .entity(entity)
            .remove::<(RigidBody, Collider, ColliderMassProperties, Velocity)>()
            .queue(move |mut entity: EntityWorldMut| {
                let Some(fragment) = entity.take::<super::RigidFragment>() else {
                    return;
                };
                let mut body = fragment.body;
                body.place_rigidly(&r, center, t);
                let placed = body.positions();
                body.set_velocities(|i, _| v + w.cross(&(placed[i] - t)));
                entity.insert((super::SimBody(body), super::RestTime(0.0)));
            });
    }
}
