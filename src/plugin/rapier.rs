//! The rapier bridge: bodies and fragments collide with the game's rapier colliders.
//!
//! Nothing here adds rapier to the app. When the game has added bevy_rapier3d's
//! `RapierPhysicsPlugin`, every awake [`SimBody`] is stepped with contact
//! ([`crate::sim::Body::step_with_contacts`]): its surface's motion is swept against
//! the colliders that rapier's broad phase finds in the body's swept box, and the
//! impulses the contacts apply come back to dynamic rigid bodies as rapier
//! `ExternalImpulse`s (two-way coupling; fixed and kinematic colliders are walls).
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
    Collider, ColliderMassProperties, ExternalImpulse, MassProperties, QueryFilter, ReadRapierContext, RigidBody,
    Velocity,
};
use bevy_rapier3d::rapier::geometry::ColliderHandle;
use bevy_rapier3d::rapier::parry::math::Pose;
use bevy_rapier3d::rapier::parry::query::{PointQuery, Ray};
use bevy_rapier3d::rapier::parry::shape::{FeatureId, Shape, TriMesh, TriMeshFlags};

use super::FractureSystems;
use crate::sim::contact::{ContactPoint, ContactQuery, RigidResponse};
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
    /// Steps `body` by `dt` with contact against the scene's colliders when the bridge
    /// is active (else without contact); impulses owed to dynamic rigid bodies are
    /// queued for [`apply_rigid_impulses`].
    pub(crate) fn step(
        &mut self,
        entity: Entity,
        body: &mut crate::sim::Body,
        dt: Real,
        settings: &crate::sim::contact::ContactSettings,
    ) -> Result<crate::sim::contact::ContactReport, crate::sim::StepError> {
        // Impulses other bodies' contacts owe this one.
        if let Some(owed) = self.bodies.owed.remove(&entity) {
            body.apply_impulses_at(&owed);
        }
        let active = self.bridge.as_ref().is_some_and(|b| b.active);
        let context = active.then(|| self.context.single().ok()).flatten();
        let mut query = SceneQuery {
            rapier: context.as_ref().map(|context| RapierQuery {
                context,
                candidates: Vec::new(),
            }),
            bodies: BodyQuery {
                contacts: &mut self.bodies,
                this: entity,
                candidates: Vec::new(),
                friction: settings.friction,
                restitution: settings.restitution,
            },
        };
        let (_, report) = body.step_with_contacts(dt, &mut query, settings)?;
        let mut supported = false;
        for j in &report.impulses {
            let other = Entity::from_bits(j.other);
            if self.bodies.index.contains_key(&other) {
                // The other body takes the opposite impulse in its step (this frame if
                // it has not stepped yet, else the next).
                self.bodies.owed.entry(other).or_default().push((j.point, -j.impulse));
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
            } else {
                supported = true;
            }
        }
        if supported {
            self.bodies.supported.insert(entity);
        } else {
            self.bodies.supported.remove(&entity);
        }
        // Others stepping after this body see where it went.
        if let Some(&i) = self.bodies.index.get(&entity) {
            self.bodies.snapshots[i] = Snapshot::of(body, supported);
        }
        Ok(report)
    }

    /// Bodies whose contacts this step owe an impulse and that are not being stepped
    /// (asleep): the caller wakes them.
    pub(crate) fn owed_sleepers(&self) -> impl Iterator<Item = Entity> + '_ {
        self.bodies.owed.keys().copied()
    }
}

/// Hands the impulses of this step's contacts to rapier (as `ExternalImpulse`s, which
/// rapier applies at the start of its next step).
pub(crate) fn apply_rigid_impulses(
    mut pending: ResMut<PendingRigidImpulses>,
    context: ReadRapierContext,
    mut impulses: Query<&mut ExternalImpulse>,
    mut commands: Commands,
) {
    if pending.0.is_empty() {
        return;
    }
    let Ok(context) = context.single() else {
        pending.0.clear();
        return;
    };
    let mut total: Vec<(Entity, ExternalImpulse)> = Vec::new();
    for (entity, impulse, point) in pending.0.drain(..) {
        let Some(rb) = context
            .rigidbody_set
            .entity2body()
            .get(&entity)
            .and_then(|h| context.rigidbody_set.bodies.get(*h))
        else {
            continue;
        };
        let add = ExternalImpulse::at_point(glam(&impulse), glam(&point), rb.center_of_mass());
        match total.iter_mut().find(|(e, _)| *e == entity) {
            Some((_, sum)) => *sum += add,
            None => total.push((entity, add)),
        }
    }
    for (entity, add) in total {
        match impulses.get_mut(entity) {
            Ok(mut existing) => *existing += add,
            Err(_) => {
                commands.entity(entity).insert(add);
            }
        }
    }
}

/// A [`ContactQuery`] answered by rapier: candidates from the broad phase's tree, then
/// point projections and ray casts on each candidate's shape.
struct RapierQuery<'a, 'c> {
    context: &'a bevy_rapier3d::plugin::RapierContext<'c>,
    candidates: Vec<ColliderHandle>,
}

/// What a vertex moving from `p0` to `p1` touches on `shape` at `pose`: the gap at
/// `p0` (negative inside), the outward normal and the nearest point, or `None` when
/// it stays farther than `margin`.
fn touch(
    shape: &dyn Shape,
    pose: &Pose,
    p0: Vec3,
    p1: Vec3,
    margin: Real,
    solid_inside: bool,
) -> Option<(Real, Vec3, Vec3)> {
    let path = p1 - p0;
    let reach = path.length() as Real + margin;
    let proj = shape.project_point(pose, p0, false);
    // A triangle mesh's projection does not say inside; its pseudo-normals do.
    let contains = |p: Vec3, projected: bool| match shape.as_trimesh() {
        Some(mesh) => solid_inside && mesh.pseudo_normals_if_oriented().is_some() && mesh.contains_point(pose, p),
        None => projected && solid_inside,
    };
    let inside = contains(p0, proj.is_inside);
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
                let end = shape.project_point(pose, p1, false);
                if !contains(p1, end.is_inside) && (p1 - end.point).length() as Real > margin {
                    return None;
                }
            }
        }
    }
    Some((gap, normal, proj.point))
}

impl ContactQuery for RapierQuery<'_, '_> {
    fn begin(&mut self, min: &SimVec3, max: &SimVec3) -> bool {
        let aabb = Aabb3d {
            min: glam(min).into(),
            max: glam(max).into(),
        };
        let entities: Vec<Entity> = self
            .context
            .with_query_pipeline(QueryFilter::default().exclude_sensors(), |qp| {
                qp.intersect_aabb_conservative(aabb).collect()
            });
        let map = self.context.colliders.entity2collider();
        self.candidates = entities.iter().filter_map(|e| map.get(e).copied()).collect();
        !self.candidates.is_empty()
    }

    fn query(&mut self, from: &SimVec3, to: &SimVec3, margin: Real, out: &mut Vec<ContactPoint>) {
        let colliders = &self.context.colliders.colliders;
        let bodies = &self.context.rigidbody_set.bodies;
        for &handle in &self.candidates {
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
            ) else {
                continue;
            };
            let parent = collider.parent().and_then(|h| bodies.get(h));
            let velocity = parent.map_or(Vec3::ZERO, |rb| rb.velocity_at_point(at));
            let rigid = parent.filter(|rb| rb.is_dynamic() && rb.mass() > 0.0).map(|rb| {
                let props = rb.mass_properties();
                let i = props.effective_world_inv_inertia;
                RigidResponse {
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
                }
            });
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
        let rapier = self.rapier.as_mut().is_some_and(|r| r.begin(min, max));
        let bodies = self.bodies.begin(min, max);
        rapier || bodies
    }

    fn query(&mut self, from: &SimVec3, to: &SimVec3, margin: Real, out: &mut Vec<ContactPoint>) {
        if let Some(r) = self.rapier.as_mut().filter(|r| !r.candidates.is_empty()) {
            let first = out.len();
            r.query(from, to, margin, out);
            // A rigid fragment is a rapier collider; with a relative whose crack has not
            // opened it does not collide, as between two FEM pieces.
            let (opening, this) = (&self.bodies.contacts.opening, self.bodies.this);
            if !opening.is_empty() {
                let mut k = first;
                while k < out.len() {
                    if opening.contains(&pair(this, Entity::from_bits(out[k].other))) {
                        out.swap_remove(k);
                    } else {
                        k += 1;
                    }
                }
            }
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
    /// Surface vertices, m, and their velocities, m/s.
    positions: Vec<SimVec3>,
    velocities: Vec<SimVec3>,
    triangles: Vec<[u32; 3]>,
    /// The surface as a parry triangle mesh with pseudo-normals (inside tests), built
    /// when another body first comes near; `None` inside when it cannot be built.
    mesh: Option<Option<TriMesh>>,
    /// How it answers as a rigid body (heavier when supported).
    rigid: RigidResponse,
}

impl Snapshot {
    /// `supported`: the body rests on something fixed (or sleeps), so a body landing
    /// on it meets a nearly immovable one ([`SUPPORTED_MASS_RATIO`] times its mass),
    /// not a free body to share its velocity with (which let the upper of a stack sink
    /// a little every step). Never a wall: a piece squeezed between the ground and a
    /// wall moving down has no solution, and the impulses grew without bound. Its
    /// reaction still reaches it.
    fn of(body: &crate::sim::Body, supported: bool) -> Self {
        let positions = body.surface_positions();
        let velocities = body.surface_velocities();
        let (mut min, mut max) = (SimVec3::repeat(Real::INFINITY), SimVec3::repeat(Real::NEG_INFINITY));
        for p in &positions {
            min = min.inf(p);
            max = max.sup(p);
        }
        Self {
            min,
            max,
            positions,
            velocities,
            triangles: body.mesh().surface().triangles.clone(),
            mesh: None,
            rigid: {
                let mut r = body.rigid_response();
                if supported {
                    r.inv_mass /= SUPPORTED_MASS_RATIO;
                    r.inv_inertia /= SUPPORTED_MASS_RATIO;
                }
                r
            },
        }
    }

    fn mesh(&mut self) -> Option<&TriMesh> {
        if self.mesh.is_none() {
            let vertices: Vec<Vec3> = self.positions.iter().map(glam).collect();
            let built = (!self.triangles.is_empty()).then(|| {
                TriMesh::with_flags(vertices.clone(), self.triangles.clone(), TriMeshFlags::ORIENTED)
                    .or_else(|_| TriMesh::new(vertices, self.triangles.clone()))
                    .ok()
            });
            self.mesh = Some(built.flatten());
        }
        self.mesh.as_ref().and_then(|m| m.as_ref())
    }
}

/// How much heavier a body that rests on something fixed answers another body's
/// contact than its own mass.
const SUPPORTED_MASS_RATIO: Real = 1e3;

/// Every body's surface for contact between bodies (refreshed as each body steps)
/// and the impulses owed to bodies by contacts other bodies resolved.
#[derive(Resource, Default)]
pub(crate) struct BodyContacts {
    snapshots: Vec<Snapshot>,
    entities: Vec<Entity>,
    index: rustc_hash::FxHashMap<Entity, usize>,
    owed: rustc_hash::FxHashMap<Entity, Vec<(SimVec3, SimVec3)>>,
    /// Bodies that pressed on a fixed or kinematic collider in their last step.
    supported: rustc_hash::FxHashSet<Entity>,
    /// Pairs split by a crack that has not opened yet: their crack faces coincide
    /// (and the fine surfaces of neighbouring pieces can overlap a little), so they
    /// do not collide until their bounding boxes are apart.
    opening: rustc_hash::FxHashSet<(Entity, Entity)>,
}

fn pair(a: Entity, b: Entity) -> (Entity, Entity) {
    if a < b { (a, b) } else { (b, a) }
}

/// Takes every body's surface before the solve (asleep ones too: they are obstacles
/// for the awake).
pub(crate) fn snapshot_bodies(
    bodies: Query<(Entity, &super::SimBody, Has<super::Sleeping>), Without<super::Frozen>>,
    born: Query<(Entity, &super::Fragment), Added<super::Fragment>>,
    rigid: Query<(Entity, &Transform, &super::RigidFragment)>,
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
    contacts.snapshots.clear();
    contacts.entities.clear();
    contacts.index.clear();
    // A lone body with no rigid relatives touches nothing of ours.
    if bodies.iter().len() < 2 && rigid_boxes.is_empty() {
        return;
    }
    for (entity, body, asleep) in &bodies {
        contacts.index.insert(entity, contacts.snapshots.len());
        contacts.entities.push(entity);
        let supported = asleep || contacts.supported.contains(&entity);
        contacts.snapshots.push(Snapshot::of(&body.0, supported));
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
    // What is owed to, or known of, bodies that are gone is dropped.
    let index = &contacts.index;
    contacts.owed.retain(|e, _| index.contains_key(e));
    contacts.supported.retain(|e| index.contains_key(e));
}

/// A [`ContactQuery`] answered by the other bodies' surfaces.
struct BodyQuery<'b> {
    contacts: &'b mut BodyContacts,
    this: Entity,
    candidates: Vec<usize>,
    friction: Real,
    restitution: Real,
}

impl ContactQuery for BodyQuery<'_> {
    fn begin(&mut self, min: &SimVec3, max: &SimVec3) -> bool {
        let this = self.contacts.index.get(&self.this).copied();
        self.candidates = (0..self.contacts.snapshots.len())
            .filter(|&i| Some(i) != this)
            .filter(|&i| {
                let s = &self.contacts.snapshots[i];
                (0..3).all(|d| s.min[d] <= max[d] && s.max[d] >= min[d])
            })
            .collect();
        !self.candidates.is_empty()
    }

    fn query(&mut self, from: &SimVec3, to: &SimVec3, margin: Real, out: &mut Vec<ContactPoint>) {
        let reach = (to - from).norm() + margin;
        for &i in &self.candidates {
            let entity = self.contacts.entities[i];
            let snapshot = &mut self.contacts.snapshots[i];
            if (0..3).any(|d| from[d] < snapshot.min[d] - reach || from[d] > snapshot.max[d] + reach) {
                continue;
            }
            let rigid = snapshot.rigid;
            let opening = self.contacts.opening.contains(&pair(self.this, entity));
            let snapshot = &mut self.contacts.snapshots[i];
            let thinnest = (0..3)
                .map(|d| snapshot.max[d] - snapshot.min[d])
                .fold(Real::INFINITY, Real::min);
            let Some(mesh) = snapshot.mesh() else { continue };
            let oriented = mesh.pseudo_normals_if_oriented().is_some();
            let Some((gap, normal, at)) = touch(mesh, &Pose::IDENTITY, glam(from), glam(to), margin, oriented) else {
                continue;
            };
            // Deep inside a piece (a tenth of its thinnest extent), the nearest face is
            // no guide to the way out and pushing along it launched pieces; such
            // overlaps are left to part by themselves.
            if opening || -gap > 0.1 * thinnest {
                continue;
            }

            // The other surface's velocity where it is touched: its nearest triangle's,
            // by barycentric weights.
            let (_, feature) = mesh.project_local_point_and_get_feature(at);
            let velocity = match feature {
                FeatureId::Face(t) if (t as usize) < snapshot.triangles.len() => {
                    let tri = snapshot.triangles[t as usize].map(|k| k as usize);
                    let [a, b, c] = tri.map(|k| snapshot.positions[k]);
                    let w = barycentric(&sim(at), &a, &b, &c);
                    tri.iter().zip(w).map(|(&k, w)| snapshot.velocities[k] * w).sum()
                }
                FeatureId::Vertex(v) if (v as usize) < snapshot.velocities.len() => snapshot.velocities[v as usize],
                _ => {
                    let nearest = (0..snapshot.positions.len())
                        .min_by(|&a, &b| {
                            (snapshot.positions[a] - sim(at))
                                .norm_squared()
                                .total_cmp(&(snapshot.positions[b] - sim(at)).norm_squared())
                        })
                        .unwrap_or(0);
                    snapshot.velocities.get(nearest).copied().unwrap_or_default()
                }
            };
            out.push(ContactPoint {
                normal: sim(normal).normalize(),
                gap,
                velocity,
                // Both sides are fracture bodies with the same settings.
                friction: self.friction,
                restitution: self.restitution,
                other: entity.to_bits(),
                rigid: Some(rigid),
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

/// A fragment's simulation and how long it has been relaxed.
type Relaxing<'a> = (Entity, &'a super::SimBody, &'a mut super::RelaxedTime);

/// Hands fragments whose strain energy per mass stayed below
/// [`super::RigidifySettings::max_strain_energy`] for
/// [`super::RigidifySettings::relax_time`] to rapier: a dynamic rigid body at the
/// fragment's centre of mass, the convex hull of its surface as collider, its exact
/// mass and inertia (principal axes) and its linear and angular momentum.
pub(crate) fn rigidify_relaxed_fragments(
    time: Res<Time>,
    settings: Res<super::FractureSettings>,
    bridge: Option<Res<RapierBridge>>,
    mut fragments: Query<Relaxing, (With<super::Fragment>, Without<super::Frozen>)>,
    mut commands: Commands,
) {
    let rules = settings.rigidify;
    if !rules.enabled || !bridge.is_some_and(|b| b.active) {
        return;
    }
    let dt = time.delta_secs_f64();
    for (entity, sim, mut relaxed) in &mut fragments {
        let body = &sim.0;
        let mass = body.total_mass();
        if mass <= 0.0 || body.elastic_energy() > rules.max_strain_energy as Real * mass {
            relaxed.0 = 0.0;
            continue;
        }
        relaxed.0 += dt;
        if relaxed.0 < rules.relax_time as Real {
            continue;
        }
        let Some(rigid) = rigid_state(body) else { continue };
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
                let placed: Vec<SimVec3> = body.positions().iter().map(|p| r * (p - center) + t).collect();
                body.set_positions(|i, _| placed[i]);
                body.set_velocities(|i, _| v + w.cross(&(placed[i] - t)));
                entity.insert((super::SimBody(body), super::RestTime(0.0)));
            });
    }
}
