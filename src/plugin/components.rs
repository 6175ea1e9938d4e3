//! Components, resources and messages of the plugin.

use std::sync::Arc;

use bevy::asset::Handle;
use bevy::math::Vec3;
use bevy::mesh::Mesh;
use bevy::prelude::*;

use crate::sim::contact::ContactSettings;
use crate::sim::fem::FillOrdering;
use crate::sim::fracture::{CrackCriterion, Fracturing};
use crate::sim::{
    Body, BodySettings, CorotatedSystem, ElasticMaterial, ElementModel, LinearSolver, MassModel, TetMesh,
    Vec3 as SimVec3,
};

/// Global simulation settings (a resource; change it at any time, new bodies and the
/// next step pick it up).
#[derive(Resource, Debug, Clone, PartialEq)]
pub struct FractureSettings {
    /// Implicit Euler steps per schedule run; each covers `Δt / substeps`. Default 1.
    /// More substeps: less numerical damping, proportionally more cost (the system is
    /// refactored once for the new Δt).
    pub substeps: u32,
    /// Element model for new bodies. Default linear.
    pub model: ElementModel,
    /// Mass model for new bodies. Default lumped.
    pub mass: MassModel,
    /// Linear solver for new bodies. Default direct (sparse Cholesky).
    pub solver: LinearSolver,
    /// Gravity, m/s². Default `(0, −9.81, 0)`.
    pub gravity: Vec3,
    /// Fill-reducing ordering of the direct solver for new bodies. Default
    /// [`FillOrdering::Auto`] (the smaller factor of nested dissection and minimum
    /// degree).
    pub ordering: FillOrdering,
    /// How corotational bodies' implicit systems follow their elements' rotations.
    /// Default [`CorotatedSystem::lagged`] (lagged where that is stable, exact
    /// elsewhere).
    pub corotated: CorotatedSystem,
    /// Whether a body falling or flying undeformed takes its steps without a solve
    /// ([`BodySettings::free_flight`]). Default `true`.
    pub free_flight: bool,
    /// A body whose every node moves slower than this, m/s, for [`Self::sleep_time`]
    /// falls asleep: it is no longer stepped (it is at rest, so stepping would not move
    /// it) until a force or an impulse arrives, gravity changes, or [`Sleeping`] is
    /// removed. Default 1e-3 m/s.
    pub sleep_speed: f32,
    /// How long a body must stay below [`Self::sleep_speed`] to sleep, s. Default 0.5;
    /// `f32::INFINITY` keeps every body awake.
    pub sleep_time: f32,
    /// How bodies whose material has a finite fracture stress choose where to crack
    /// (smoothing, strength spread, cracks per step). Default [`CrackCriterion`]'s.
    pub crack: CrackCriterion,
    /// How contacts with the scene's rapier colliders are resolved (margin, the
    /// bodies' friction and restitution, solver sweeps). Default
    /// [`ContactSettings`]'s.
    pub contact: ContactSettings,
    /// When relaxed fragments are handed to rapier as rigid bodies (with the `rapier`
    /// feature and bevy_rapier3d's plugin in the app). Default [`RigidifySettings`]'s.
    pub rigidify: RigidifySettings,
}

/// A fragment whose strain energy has stayed low for a while is handed to rapier as a
/// rigid body (collider: the convex hull of its surface, or the surface itself as a
/// triangle mesh where the hull would reach into a collider or hold part of a body
/// still in FEM; its mass, centre of mass, inertia and velocity kept), which costs a
/// rigid body's step instead of an implicit FEM solve; a sudden change of its velocity (an impact) hands it back to FEM. The
/// piece a broken body keeps on its own entity counts as a fragment; a body with
/// pinned nodes is never handed over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidifySettings {
    /// Whether fragments are handed over at all. Default true.
    pub enabled: bool,
    /// Whether bodies that have not broken are handed over too (their [`SimBody`]
    /// then waits in the [`RigidFragment`] until an impact wakes them). Default false:
    /// a game reading an intact body's [`SimBody`] keeps finding it.
    pub whole_bodies: bool,
    /// Strain energy per mass below which a fragment counts as relaxed, J/kg.
    /// Default 1e-2. A piece goes over with up to this much elastic energy, which the
    /// rigid body does not have: 1e-2 J/kg is the potential energy of a 1 mm fall.
    /// Pieces at rest in a heap, compressed by their neighbours (compression does not
    /// crack them), hold 1e-3–5e-2 J/kg; with 1e-3 they stayed in FEM and cost the
    /// settled blasted heap 1.2–3.5 times more (the README's contact settings).
    pub max_strain_energy: f32,
    /// How long a fragment must stay relaxed to be handed over, s. Default 0.5.
    pub relax_time: f32,
    /// A rigid fragment whose velocity (at its farthest point) changes by more than
    /// this in one step goes back to FEM (so a hard impact can break it further),
    /// m/s. Default 1.
    pub wake_speed_change: f32,
    /// How deep a relaxed piece's own surface (the triangle-mesh collider it goes over
    /// with when its hull would reach into a neighbour) may reach into a rapier
    /// collider and still be handed over, m; the larger of this, the contact margin
    /// and 1 % of the piece's size is used. Default 0.01. Deeper overlaps keep the piece
    /// in FEM (rapier would push the two apart, and a hard enough push wakes the piece
    /// again); a piece resting in a heap overlaps its rigid neighbours by the few
    /// millimetres FEM contact lets it sink, and is held back retrying every
    /// `relax_time`. On a blasted heap the pieces handed over so fell back to FEM no
    /// more often than before (see the README's contact settings for the measured
    /// effect).
    pub overlap_allowance: f32,
}

impl Default for RigidifySettings {
    fn default() -> Self {
        Self {
            enabled: true,
            whole_bodies: false,
            max_strain_energy: 1e-2,
            relax_time: 0.5,
            wake_speed_change: 1.0,
            overlap_allowance: 0.01,
        }
    }
}

/// A fragment handed to rapier as a rigid body; it keeps its FEM state (positions
/// relative to its centre of mass at the hand-over) to come back with.
#[derive(Component)]
pub struct RigidFragment {
    /// The FEM body as it was handed over.
    pub(crate) body: crate::sim::Body,
    /// Its centre of mass at the hand-over, m.
    pub(crate) center: SimVec3,
    /// Its largest distance from the centre of mass, m.
    pub(crate) reach: f32,
    /// The rigid velocity seen last step (linear m/s, angular rad/s).
    pub(crate) last: (Vec3, Vec3),
}

impl RigidFragment {
    /// The mass handed over, kg.
    pub fn mass(&self) -> f64 {
        self.body.total_mass()
    }
}

/// How long a fragment has been relaxed, s (kept by the plugin).
#[derive(Component, Debug, Clone, Copy, PartialEq, Default)]
pub struct RelaxedTime(pub f64);

/// Seconds the fracture systems spent since the resource was last reset (the game or
/// the benchmark resets it), split by stage, and what contact found.
#[derive(Resource, Debug, Clone, Default, PartialEq)]
pub struct FractureTimings {
    /// Contact queries and constrained solves, s.
    pub contact_s: f64,
    /// The rest of the implicit step, s.
    pub solve_s: f64,
    /// Fracture: criterion, topology and fragments, s.
    pub fracture_s: f64,
    /// Vertex contacts found.
    pub contacts: usize,
    /// Deepest penetration found at the start of a step, m.
    pub max_penetration_m: f64,
}

impl Default for FractureSettings {
    fn default() -> Self {
        let b = BodySettings::default();
        Self {
            substeps: 1,
            model: b.model,
            mass: b.mass,
            solver: b.solver,
            gravity: Vec3::new(0.0, -9.81, 0.0),
            ordering: b.ordering,
            corotated: b.corotated,
            free_flight: b.free_flight,
            sleep_speed: 1e-3,
            sleep_time: 0.5,
            crack: CrackCriterion::default(),
            contact: ContactSettings::default(),
            rigidify: RigidifySettings::default(),
        }
    }
}

impl FractureSettings {
    pub(crate) fn body_settings(&self) -> BodySettings {
        BodySettings {
            model: self.model,
            mass: self.mass,
            solver: self.solver,
            gravity: SimVec3::new(self.gravity.x as f64, self.gravity.y as f64, self.gravity.z as f64),
            ordering: self.ordering,
            corotated: self.corotated,
            free_flight: self.free_flight,
        }
    }
}

/// A region of a body's nodes, in the body's own rest (mesh) coordinates, m.
#[derive(Debug, Clone, PartialEq)]
pub enum NodeRegion {
    /// Every node.
    All,
    /// Nodes by index.
    Nodes(Vec<u32>),
    /// Nodes inside the axis-aligned box `[min, max]`.
    Aabb {
        /// Lower corner, m.
        min: Vec3,
        /// Upper corner, m.
        max: Vec3,
    },
    /// Nodes on the side of the plane through `point` that `normal` points away from
    /// (`(x − point) · normal ≤ 0`).
    HalfSpace {
        /// A point of the plane, m.
        point: Vec3,
        /// The plane's normal (need not be unit).
        normal: Vec3,
    },
    /// Nodes within `radius` m of `center`.
    Sphere {
        /// Centre, m.
        center: Vec3,
        /// Radius, m.
        radius: f32,
    },
}

impl NodeRegion {
    /// The nodes of `mesh` in the region.
    pub fn nodes(&self, mesh: &TetMesh) -> Vec<u32> {
        let v = |p: Vec3| SimVec3::new(p.x as f64, p.y as f64, p.z as f64);
        match self {
            NodeRegion::All => (0..mesh.node_count() as u32).collect(),
            NodeRegion::Nodes(n) => n
                .iter()
                .copied()
                .filter(|&i| (i as usize) < mesh.node_count())
                .collect(),
            NodeRegion::Aabb { min, max } => {
                let (lo, hi) = (v(*min), v(*max));
                mesh.nodes_where(|p| (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]))
            }
            NodeRegion::HalfSpace { point, normal } => {
                let (o, n) = (v(*point), v(*normal));
                mesh.nodes_where(|p| (p - o).dot(&n) <= 0.0)
            }
            NodeRegion::Sphere { center, radius } => {
                let (c, r) = (v(*center), *radius as f64);
                mesh.nodes_where(|p| (p - c).norm() <= r)
            }
        }
    }
}

/// Nodes held fixed in place.
pub type PinRegion = NodeRegion;

/// A deformable body: add it to an entity (with a `Transform` placing the mesh in the
/// world) and the plugin simulates it. Removing it removes the simulation.
///
/// The simulation runs in world space. Each step the entity's `Transform` is set to
/// the body's centre of mass (no rotation or scale) and its `Mesh` holds the deformed
/// surface relative to that point; the `Transform` given at spawn places and orients
/// the rest shape (its scale scales the rest shape).
#[derive(Component, Debug, Clone)]
pub struct FracturableBody {
    /// The rest mesh, in the entity's local coordinates, m.
    pub mesh: Arc<TetMesh>,
    /// The material.
    pub material: ElasticMaterial,
    /// Regions pinned in place (in mesh coordinates).
    pub pins: Vec<PinRegion>,
    /// Initial velocity of every node, m/s. Default zero.
    pub initial_velocity: Vec3,
}

impl FracturableBody {
    /// A free body of `mesh` and `material`.
    pub fn new(mesh: impl Into<Arc<TetMesh>>, material: ElasticMaterial) -> Self {
        Self {
            mesh: mesh.into(),
            material,
            pins: Vec::new(),
            initial_velocity: Vec3::ZERO,
        }
    }

    /// Pins the nodes of `region`.
    pub fn with_pin(mut self, region: PinRegion) -> Self {
        self.pins.push(region);
        self
    }

    /// Sets the initial velocity, m/s.
    pub fn with_velocity(mut self, v: Vec3) -> Self {
        self.initial_velocity = v;
        self
    }
}

/// A [`FracturableBody`] whose mesh is still loading: once the asset is there the
/// plugin replaces this component by a `FracturableBody`; if loading fails the entity
/// is [`Frozen`] with the reason.
#[derive(Component, Debug, Clone)]
pub struct FracturableBodyFromAsset {
    /// The mesh asset (`asset_server.load("beam.msh")`).
    pub mesh: Handle<super::loader::TetMeshAsset>,
    /// The material.
    pub material: ElasticMaterial,
    /// Regions pinned in place (in mesh coordinates).
    pub pins: Vec<PinRegion>,
    /// Initial velocity of every node, m/s. Default zero.
    pub initial_velocity: Vec3,
}

impl FracturableBodyFromAsset {
    /// A free body of the mesh asset `mesh` and `material`.
    pub fn new(mesh: Handle<super::loader::TetMeshAsset>, material: ElasticMaterial) -> Self {
        Self {
            mesh,
            material,
            pins: Vec::new(),
            initial_velocity: Vec3::ZERO,
        }
    }

    /// Pins the nodes of `region`.
    pub fn with_pin(mut self, region: PinRegion) -> Self {
        self.pins.push(region);
        self
    }
}

/// The simulated state of a [`FracturableBody`], inserted by the plugin. Read it for
/// positions, energies and stresses; change it only between fixed steps.
#[derive(Component)]
pub struct SimBody(pub Body);

/// The fracture state of a body whose material has a finite fracture stress
/// (`ElasticMaterial::fracture_stress`), inserted by the plugin.
#[derive(Component)]
pub struct BodyFracture(pub Fracturing);

/// Sent (and triggered as an entity event) when a body cracks: elements were cut this
/// step, and perhaps the crack opened and pieces broke off (each then announced by a
/// [`FragmentSplit`]).
#[derive(Message, EntityEvent, Debug, Clone, PartialEq)]
pub struct CrackOpened {
    /// The body's entity.
    pub entity: Entity,
    /// Elements newly cut, as elements of the root mesh (the mesh the body was
    /// spawned with).
    pub elements: Vec<usize>,
    /// Area of crack surface added (rest shape, one side), m².
    pub area: f64,
    /// Whether the crack opened (the mesh was split and the body rebuilt on it).
    pub topology_changed: bool,
    /// How many fragments broke off the body this step.
    pub broken_off: usize,
}

/// Sent (and triggered as an event on the new entity) when a piece of material breaks
/// off a body and becomes a body of its own, on a new entity with a [`Fragment`],
/// [`SimBody`], [`BodyFracture`] and (with meshes) a `Mesh3d` of its surface — add a
/// material to draw it.
#[derive(Message, EntityEvent, Debug, Clone, PartialEq)]
pub struct FragmentSplit {
    /// The new fragment's entity.
    pub entity: Entity,
    /// The body it broke off.
    pub parent: Entity,
    /// Its mass, kg.
    pub mass: f64,
    /// Its volume of material, m³.
    pub volume: f64,
}

/// A body that broke off another. Like a [`FracturableBody`] it is simulated, pushed by
/// [`ApplyForce`], [`ApplyImpulse`] and [`Explode`] (regions in the root body's mesh
/// coordinates) and breaks further; despawn it to remove it.
#[derive(Component, Debug, Clone)]
pub struct Fragment {
    /// The body it broke off (which may be gone by now).
    pub parent: Entity,
    /// The rest mesh of the body it all started as, in that body's local coordinates,
    /// m: regions and pins refer to it.
    pub root_mesh: Arc<TetMesh>,
}

/// A body at rest that is not being stepped (see [`FractureSettings::sleep_speed`]).
/// Remove it to wake the body.
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sleeping;

/// How long a body has been below the sleep speed, s (kept by the plugin).
#[derive(Component, Debug, Clone, Copy, PartialEq, Default)]
pub struct RestTime(pub f64);

/// The `Mesh` asset the plugin writes a body's deformed surface into.
#[derive(Component, Debug, Clone)]
pub struct FractureMesh(pub Handle<Mesh>);

/// A body that failed (a non-finite step, an unsolvable system, an invalid mesh or
/// material) and is no longer stepped; the reason is kept.
#[derive(Component, Debug, Clone, PartialEq)]
pub struct Frozen {
    /// What went wrong.
    pub reason: String,
}

/// Sent when a body is frozen (see [`Frozen`]); also triggered as an entity event.
#[derive(Message, EntityEvent, Debug, Clone, PartialEq)]
pub struct BodyFrozen {
    /// The body's entity.
    pub entity: Entity,
    /// What went wrong.
    pub reason: String,
}

/// Applies a force to a body for the next step, spread over `region` in proportion to
/// node mass (so `region: All` is like a uniform body force).
#[derive(Message, Debug, Clone, PartialEq)]
pub struct ApplyForce {
    /// The body's entity.
    pub body: Entity,
    /// Total force, N (world frame).
    pub force: Vec3,
    /// Where it acts.
    pub region: NodeRegion,
}

/// Applies an impulse to a body at the next step, spread like [`ApplyForce`].
#[derive(Message, Debug, Clone, PartialEq)]
pub struct ApplyImpulse {
    /// The body's entity.
    pub body: Entity,
    /// Total impulse, N·s (world frame).
    pub impulse: Vec3,
    /// Where it acts.
    pub region: NodeRegion,
}

/// How strong an [`Explode`] is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BlastStrength {
    /// Total impulse magnitude handed out, N·s.
    Impulse(f32),
    /// Kinetic energy given to the body (at rest), J.
    Energy(f32),
}

/// An explosion inside or near a body, applied at its next step: nodes within
/// `radius` are pushed away from `center`, harder the closer they are
/// (see `Body::apply_explosion`).
#[derive(Message, Debug, Clone, PartialEq)]
pub struct Explode {
    /// The body's entity.
    pub body: Entity,
    /// Centre of the blast, world frame, m.
    pub center: Vec3,
    /// Reach of the blast, m.
    pub radius: f32,
    /// Its strength.
    pub strength: BlastStrength,
}
