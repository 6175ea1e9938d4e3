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
use bevy_rapier3d::prelude::{ExternalImpulse, QueryFilter, ReadRapierContext};
use bevy_rapier3d::rapier::geometry::ColliderHandle;
use bevy_rapier3d::rapier::parry::query::Ray;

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
        app.init_resource::<PendingRigidImpulses>().add_systems(
            self.schedule,
            apply_rigid_impulses
                .after(super::systems::step_bodies)
                .in_set(FractureSystems::Solve),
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
        body: &mut crate::sim::Body,
        dt: Real,
        settings: &crate::sim::contact::ContactSettings,
    ) -> Result<crate::sim::contact::ContactReport, crate::sim::StepError> {
        let active = self.bridge.as_ref().is_some_and(|b| b.active);
        let Some(context) = active.then(|| self.context.single().ok()).flatten() else {
            return body.step(dt).map(|_| Default::default());
        };
        let mut query = RapierQuery {
            context: &context,
            candidates: Vec::new(),
        };
        let (_, report) = body.step_with_contacts(dt, &mut query, settings)?;
        for j in &report.impulses {
            let collider = Entity::from_bits(j.other);
            let Some(parent) = context.colliders.collider_parent(context.rigidbody_set, collider) else {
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
        Ok(report)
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
        let (p0, p1) = (glam(from), glam(to));
        let path = p1 - p0;
        let reach = path.length() as Real + margin;
        for &handle in &self.candidates {
            let Some(collider) = colliders.get(handle) else {
                continue;
            };
            let (shape, pose) = (collider.shape(), collider.position());
            let proj = shape.project_point(pose, p0, false);
            let d = p0 - proj.point;
            let dist = d.length();
            let (mut gap, mut normal) = if dist > 1e-7 {
                let n = if proj.is_inside { -d / dist } else { d / dist };
                (if proj.is_inside { -dist } else { dist } as Real, n)
            } else {
                // On the surface: the normal of the face the vertex sits on.
                let dir = if path.length() > 1e-9 {
                    path.normalize()
                } else {
                    Vec3::NEG_Y
                };
                let ray = Ray::new(p0 - dir * 1e-3, dir);
                match shape.cast_ray_and_get_normal(pose, &ray, 2e-3, false) {
                    Some(hit) => (0.0, hit.normal),
                    None => continue,
                }
            };
            if gap > reach {
                continue;
            }
            if gap > margin {
                // Swept: the face the vertex crosses this step, which for a thin
                // plate is not the nearest face at the end.
                let ray = Ray::new(p0, path);
                match shape.cast_ray_and_get_normal(pose, &ray, 1.0, true) {
                    Some(hit) if hit.time_of_impact > 0.0 => {
                        normal = hit.normal;
                        gap = -(path.dot(hit.normal) * hit.time_of_impact) as Real;
                    }
                    _ => {
                        let end = shape.project_point(pose, p1, false);
                        if !end.is_inside && (p1 - end.point).length() as Real > margin {
                            continue;
                        }
                    }
                }
            }
            let parent = collider.parent().and_then(|h| bodies.get(h));
            let at = proj.point;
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
