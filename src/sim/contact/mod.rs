//! Engine-agnostic contact: points, normals and gaps in, impulses out.
//!
//! A body's step with contact ([`crate::sim::Body::step_with_contacts`]) first solves
//! the implicit Euler system without contact, moves every surface vertex along that
//! unconstrained velocity and asks a [`ContactQuery`] what the vertex would touch on the
//! way (a swept query, so a fast body cannot step through a thin plate). Each contact
//! becomes a velocity constraint `n · (v − v_other) ≥ target` on the nodes of the
//! vertex's element. The body's own inverse (its factorisation) gives how each
//! contact node's velocity answers an impulse at every other (the Delassus operator),
//! and a projected Gauss–Seidel over it finds impulses that never pull, hold the
//! bound, and obey Coulomb's cone: a node sticks while its tangential impulse stays
//! inside `μ λ_n` and rubs at the rim otherwise.
//! Contact forces are part of the solve, so they deform and stress the body like any
//! other load: an impact is what cracks it.
//!
//! The query is the only tie to a collision engine: the plugin answers it from rapier's
//! colliders; [`StaticScene`] answers it from analytic half-spaces and boxes (tests,
//! tools, headless use).

mod solve;
pub(crate) use solve::DelassusCache;

pub(crate) use solve::{NodeConstraint, Other, Partner, Problem, Solved, solve_with_contacts};

/// Most nodes a point of another body's surface is a weighted sum of (a triangle's
/// three vertices, each inside an element of four nodes).
pub const PARTNER_NODES: usize = 12;

use crate::sim::{Mat3, Real, Vec3};

/// What a surface vertex touches: one contact with one other object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactPoint {
    /// Unit normal of the other surface at the contact, pointing out of it (towards
    /// the body).
    pub normal: Vec3,
    /// Signed distance from the vertex (at the start of the step) to the other surface
    /// along `normal`, m; negative when the vertex is inside it.
    pub gap: Real,
    /// Velocity of the other surface at the contact, m/s.
    pub velocity: Vec3,
    /// The other side's friction coefficient (combined with the body's by their mean,
    /// rapier's default rule).
    pub friction: Real,
    /// The other side's restitution coefficient (combined by the mean).
    pub restitution: Real,
    /// The caller's key for the other object (e.g. a collider's entity bits); impulses
    /// are reported per key.
    pub other: u64,
    /// When the other object is a free rigid body, how it responds to an impulse: the
    /// solve then finds the velocity both sides share after the impulse (two-way
    /// coupling that conserves momentum and does not pump energy into light bodies).
    /// `None` for fixed and kinematic objects (infinite mass).
    pub rigid: Option<RigidResponse>,
    /// When the other object is another deformable body solved together with this
    /// one (the plugin's body–body contact): the point of its surface touched, as a
    /// weighted sum of its nodes. A query for a single body leaves it `None`.
    pub partner: Option<BodyPoint>,
}

/// A point of another body's surface as a weighted sum of its nodes (see
/// [`ContactPoint::partner`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPoint {
    /// The other body's index among the bodies solved together.
    pub body: usize,
    /// Its nodes (the first `len`).
    pub nodes: [u32; PARTNER_NODES],
    /// Their weights (summing to 1).
    pub weights: [Real; PARTNER_NODES],
    /// How many of `nodes` are used.
    pub len: usize,
}

/// The constraints of one contact solve as bodies' queries find them, with the
/// other objects they touch.
#[derive(Default)]
pub(crate) struct Gathered {
    pub constraints: Vec<NodeConstraint>,
    pub others: Vec<Other>,
    /// Each other object's caller key ([`ContactPoint::other`]).
    pub keys: Vec<u64>,
    index: rustc_hash::FxHashMap<u64, usize>,
}

/// The lowest relative normal speed a contact `gap` m away at the step's start allows,
/// m/s: closing the gap in the step, or pushing a vertex found inside (negative gap)
/// back out no faster than `max_push_speed`.
pub(crate) fn closing_target(gap: Real, dt: Real, max_push_speed: Real) -> Real {
    if gap >= 0.0 {
        -gap / dt
    } else {
        (-gap / dt).min(max_push_speed)
    }
}

/// Adds `c` to `constraints` as the one constraint of its `key` (a node and the other
/// object it touches), or, where that key has one, keeps the tighter of the two (the
/// higher target): a node touched by several points of one object holds to the
/// strictest bound.
pub(crate) fn keep_tightest<K: std::hash::Hash + Eq>(
    slot: &mut rustc_hash::FxHashMap<K, usize>,
    constraints: &mut Vec<NodeConstraint>,
    key: K,
    c: NodeConstraint,
) {
    match slot.entry(key) {
        std::collections::hash_map::Entry::Occupied(s) => {
            let old = &mut constraints[*s.get()];
            if c.target > old.target {
                *old = c;
            }
        }
        std::collections::hash_map::Entry::Vacant(s) => {
            s.insert(constraints.len());
            constraints.push(c);
        }
    }
}

impl Gathered {
    /// The index of the other object `cp` touches (added when new).
    pub fn other(&mut self, cp: &ContactPoint) -> usize {
        self.other_keyed(cp.other, cp.rigid)
    }

    /// The index of the other object of key `key` ([`ContactPoint::other`]), which
    /// answers as `rigid` (added when new).
    pub(crate) fn other_keyed(&mut self, key: u64, rigid: Option<RigidResponse>) -> usize {
        *self.index.entry(key).or_insert_with(|| {
            self.others.push(Other { rigid });
            self.keys.push(key);
            self.keys.len() - 1
        })
    }

    /// Appends the constraints `other` gathered (one body's, say), its other
    /// objects taking this list's numbers: the same as gathering them here after
    /// what is here already.
    pub(crate) fn append(&mut self, other: Gathered) {
        let number: Vec<usize> = other
            .keys
            .iter()
            .zip(&other.others)
            .map(|(&key, o)| self.other_keyed(key, o.rigid))
            .collect();
        self.constraints.extend(other.constraints.into_iter().map(|mut c| {
            c.other = number[c.other];
            c
        }));
    }

    /// The solved impulses on body `body`'s nodes, N·s: its own constraints' and, as
    /// a partner, the reactions of other bodies' constraints on it.
    pub fn node_impulses(&self, solved: &[Vec3], body: usize) -> Vec<(usize, Vec3)> {
        let mut out = Vec::new();
        for (c, j) in self.constraints.iter().zip(solved) {
            if j.norm_squared() == 0.0 {
                continue;
            }
            if c.body == body {
                out.push((c.node, *j));
            }
            if let Some(p) = c.partner.filter(|p| p.body == body) {
                out.extend((0..p.len).map(|i| (p.nodes[i] as usize, -j * p.weights[i])));
            }
        }
        out
    }

    /// The solved impulses as the report's list, for the constraints `keep` selects,
    /// each placed at `point(constraint)`.
    pub fn impulses(
        &self,
        solved: &[Vec3],
        keep: impl Fn(&NodeConstraint) -> bool,
        point: impl Fn(&NodeConstraint) -> Vec3,
    ) -> Vec<ContactImpulse> {
        self.constraints
            .iter()
            .zip(solved)
            .filter(|(c, j)| j.norm_squared() > 0.0 && keep(c))
            .map(|(c, j)| ContactImpulse {
                other: self.keys[c.other],
                point: point(c),
                impulse: *j,
            })
            .collect()
    }
}

/// How a free rigid body responds to an impulse `J` at a point `p`:
/// `Δv = inv_mass J`, `Δω = inv_inertia ((p − center) × J)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidResponse {
    /// 1 / mass, 1/kg.
    pub inv_mass: Real,
    /// Inverse world-frame inertia tensor about the centre of mass, 1/(kg·m²).
    pub inv_inertia: Mat3,
    /// Centre of mass, m.
    pub center: Vec3,
}

impl RigidResponse {
    /// Effective mass along `n` for an impulse at `p`, kg.
    pub fn effective_mass(&self, p: &Vec3, n: &Vec3) -> Real {
        let rn = (p - self.center).cross(n);
        let k = self.inv_mass + rn.dot(&(self.inv_inertia * rn));
        if k > 0.0 { 1.0 / k } else { Real::INFINITY }
    }
}

/// What a body may touch, asked once per vertex per step.
pub trait ContactQuery {
    /// Called once per step with the axis-aligned box (min, max, m) swept by the
    /// body's surface over the step, grown by the contact margin; return `false` when
    /// nothing can be in it, which skips every vertex query.
    fn begin(&mut self, _min: &Vec3, _max: &Vec3) -> bool {
        true
    }
    /// Appends to `out` the contacts of a surface vertex that moves from `from` to
    /// `to` in this step without contact (at most one per other object), each with
    /// the gap measured at `from`. Contacts farther than `|to − from| + margin` may be
    /// left out.
    fn query(&mut self, from: &Vec3, to: &Vec3, margin: Real, out: &mut Vec<ContactPoint>);
}

/// How contacts are resolved. Defaults suit game time steps (1/60 s) and stiff
/// materials.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSettings {
    /// A vertex closer than this to a surface is in contact, m. Default 1e-3.
    pub margin: Real,
    /// The body's friction coefficient (static; combined with the other side's by
    /// the mean). Default 0.5.
    pub friction: Real,
    /// Kinetic over static friction, in (0, 1]. Default 1 (rapier's single
    /// coefficient).
    pub kinetic_ratio: Real,
    /// The body's restitution (combined with the other side's by the mean). Default
    /// 0: an elastic body bounces by its own elasticity, and this adds a rigid-body
    /// style bounce on top.
    pub restitution: Real,
    /// Approach speeds below this do not bounce, m/s. Default 0.5 (no jitter at rest).
    pub bounce_threshold: Real,
    /// Also test the midpoint of every surface edge, not only the vertices: a
    /// coarse body's edge can cut into another body's face between that face's
    /// vertices and sink unseen. Default `true`; costs about four times the queries
    /// of vertices alone (see the README's contact rows for the measured effect).
    pub edge_points: bool,
    /// How the stress of an impact (contact impulses changing the body's speed by more
    /// than `bounce_threshold`) is found. Default [`ImpactStress::ElasticWave`].
    pub impact: ImpactStress,
    /// Fastest speed at which a vertex found inside a surface is pushed back out, m/s.
    /// Default 2. (Penetration is removed over a few steps rather than in one violent
    /// kick.)
    pub max_push_speed: Real,
    /// The contact solve stops when a Gauss–Seidel sweep changes no contact's
    /// velocity by more than this times the largest bound or free approach speed (at
    /// least 1 mm/s).
    /// Default 1e-6.
    pub tolerance: Real,
    /// Most Gauss–Seidel sweeps over the contacts per round of the solve. Default
    /// 200. A step solves up to three rounds (the contacts the unconstrained motion
    /// violates, then those each solution violates), so up to three times this.
    pub max_iterations: usize,
    /// Start each step's sweeps from the impulses the same contacts (node and other
    /// object) applied in the last step, except those scaled down for want of a
    /// solution, and each round of added constraints from the last round's. Default
    /// `false`. A resting contact's impulse barely changes, so the sweeps only correct
    /// it: a block resting on the ground converges in one sweep per step where from
    /// zero every step runs to the cap and the block drifts. In a heap of wedged
    /// pieces it costs more (see the README's contact settings).
    pub warm_start: bool,
}

impl Default for ContactSettings {
    fn default() -> Self {
        Self {
            margin: 1e-3,
            friction: 0.5,
            kinetic_ratio: 1.0,
            restitution: 0.0,
            bounce_threshold: 0.5,
            edge_points: true,
            impact: ImpactStress::ElasticWave,
            max_push_speed: 2.0,
            tolerance: 1e-6,
            max_iterations: 200,
            warm_start: false,
        }
    }
}

/// How a step finds the stress of an impact (see
/// [`crate::sim::Body::analyse_impact`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImpactStress {
    /// Only the stress the step itself builds: at a game's time step the implicit
    /// step spreads a collision over the whole step, far below a real impact's stress.
    Off,
    /// The contact impulses delivered over the impact's own duration, the time an
    /// elastic bar wave takes to cross the body along the impulse and back (2L/c).
    ElasticWave,
    /// The contact impulses delivered over this many seconds.
    Duration(Real),
}

impl ImpactStress {
    /// The duration to analyse at (`None`: the body's own 2L/c), or `None` inside
    /// when off.
    pub(crate) fn duration(&self) -> Option<Option<Real>> {
        match *self {
            ImpactStress::Off => None,
            ImpactStress::ElasticWave => Some(None),
            ImpactStress::Duration(t) => Some(Some(t)),
        }
    }
}

/// An impulse a contact applied to the body during a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactImpulse {
    /// The other object's key ([`ContactPoint::other`]).
    pub other: u64,
    /// Where it acted (the node's position at the end of the step), m.
    pub point: Vec3,
    /// The impulse on the body, N·s (the other object receives its opposite).
    pub impulse: Vec3,
}

/// What the contact stage of a step did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ContactReport {
    /// Impulses on the body, per node and other object.
    pub impulses: Vec<ContactImpulse>,
    /// Vertex contacts found by the query.
    pub contacts: usize,
    /// Nodes constrained in the final solve.
    pub active_nodes: usize,
    /// Nodes sliding (kinetic friction) in the final solve.
    pub sliding_nodes: usize,
    /// Gauss–Seidel sweeps run.
    pub passes: usize,
    /// Right-hand sides solved with the body's inverse (one per contact node degree
    /// of freedom for the Delassus operator, and the final correction).
    pub iterations: usize,
    /// Deepest penetration found at the start of the step, m (0 when none).
    pub max_penetration: Real,
    /// Whether the sweeps stopped at `max_iterations` short of the tolerance.
    pub unconverged: bool,
    /// Seconds spent on queries and the constrained solve.
    pub seconds: f64,
}

impl ContactReport {
    /// Takes what the solve did for body `body`.
    pub(crate) fn add_solved(&mut self, solved: &Solved, body: usize) {
        self.passes = solved.passes;
        self.iterations = solved.iterations;
        self.active_nodes = solved.active_nodes[body];
        self.sliding_nodes = solved.sliding[body].len();
        self.unconverged = solved.unconverged;
    }
}

/// An analytic obstacle of a [`StaticScene`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Obstacle {
    /// Everything below the plane through `point` with outward unit `normal`.
    HalfSpace {
        /// A point on the plane, m.
        point: Vec3,
        /// Outward unit normal.
        normal: Vec3,
    },
    /// An oriented box.
    Cuboid {
        /// Centre, m.
        center: Vec3,
        /// Half extents along the box's axes, m.
        half_extents: Vec3,
        /// Columns are the box's axes in the world.
        axes: Mat3,
    },
}

/// Fixed analytic obstacles with their friction and restitution: a [`ContactQuery`]
/// without a collision engine.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StaticScene {
    /// The obstacles with (friction, restitution); an obstacle's key is its index.
    pub obstacles: Vec<(Obstacle, Real, Real)>,
}

impl StaticScene {
    /// Adds an obstacle with friction coefficient `friction` and restitution
    /// `restitution`.
    pub fn with(mut self, obstacle: Obstacle, friction: Real, restitution: Real) -> Self {
        self.obstacles.push((obstacle, friction, restitution));
        self
    }
}

impl Obstacle {
    /// Signed distance and outward normal at `p` (distance negative inside).
    pub fn distance(&self, p: &Vec3) -> (Real, Vec3) {
        match *self {
            Obstacle::HalfSpace { point, normal } => ((p - point).dot(&normal), normal),
            Obstacle::Cuboid {
                center,
                half_extents,
                axes,
            } => {
                let local = axes.transpose() * (p - center);
                let q = local.abs() - half_extents;
                if q.max() > 0.0 {
                    // Outside: distance to the closest point of the box.
                    let outside = q.map(|c| c.max(0.0));
                    let d = outside.norm();
                    let dir = Vec3::from_fn(|i, _| outside[i] * local[i].signum());
                    (d, axes * (dir / d))
                } else {
                    // Inside: the nearest face.
                    let i = q.imax();
                    let mut n = Vec3::zeros();
                    n[i] = if local[i] >= 0.0 { 1.0 } else { -1.0 };
                    (q[i], axes * n)
                }
            }
        }
    }

    /// First crossing of the surface by the segment `from → to` that enters the
    /// obstacle, as a parameter in [0, 1] and the normal there.
    fn sweep(&self, from: &Vec3, to: &Vec3) -> Option<(Real, Vec3)> {
        match *self {
            Obstacle::HalfSpace { point, normal } => {
                let (a, b) = ((from - point).dot(&normal), (to - point).dot(&normal));
                (a >= 0.0 && b < 0.0).then(|| (a / (a - b), normal))
            }
            Obstacle::Cuboid {
                center,
                half_extents,
                axes,
            } => {
                // Slab test in the box's frame.
                let (o, d) = (axes.transpose() * (from - center), axes.transpose() * (to - from));
                let (mut t0, mut t1, mut axis) = (0.0, 1.0, None);
                for i in 0..3 {
                    if d[i].abs() < 1e-300 {
                        if o[i].abs() > half_extents[i] {
                            return None;
                        }
                        continue;
                    }
                    let (mut a, mut b) = ((-half_extents[i] - o[i]) / d[i], (half_extents[i] - o[i]) / d[i]);
                    if a > b {
                        std::mem::swap(&mut a, &mut b);
                    }
                    if a > t0 {
                        t0 = a;
                        axis = Some(i);
                    }
                    t1 = Real::min(t1, b);
                    if t0 > t1 {
                        return None;
                    }
                }
                let i = axis?;
                let mut n = Vec3::zeros();
                n[i] = -d[i].signum();
                Some((t0, axes * n))
            }
        }
    }
}

impl ContactQuery for StaticScene {
    fn query(&mut self, from: &Vec3, to: &Vec3, margin: Real, out: &mut Vec<ContactPoint>) {
        let reach = (to - from).norm() + margin;
        for (k, (obstacle, friction, restitution)) in self.obstacles.iter().enumerate() {
            let (gap, mut normal) = obstacle.distance(from);
            if gap > reach {
                continue;
            }
            // A vertex that crosses a thin obstacle sees the face it crosses, not the
            // nearest one (which could be on the far side).
            let mut gap = gap;
            if gap > margin
                && let Some((t, n)) = obstacle.sweep(from, to)
            {
                normal = n;
                gap = -(to - from).dot(&n) * t;
            } else if gap > margin && obstacle.distance(to).0 > margin {
                // Passes by without touching.
                continue;
            }
            out.push(ContactPoint {
                normal,
                gap,
                velocity: Vec3::zeros(),
                friction: *friction,
                restitution: *restitution,
                other: k as u64,
                rigid: None,
                partner: None,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A constraint of node `node` of body `body` against other object `other`.
    fn held(body: usize, node: usize, other: usize) -> NodeConstraint {
        NodeConstraint {
            body,
            node,
            normal: Vec3::y(),
            target: 0.0,
            velocity: Vec3::zeros(),
            at: None,
            other,
            partner: None,
            mu_static: 0.5,
            mu_kinetic: 0.4,
        }
    }

    /// Body `body` touching the objects of `keys` (caller keys), one node each, into `out`.
    fn touch(out: &mut Gathered, body: usize, keys: &[u64]) {
        for (node, &key) in keys.iter().enumerate() {
            let o = out.other_keyed(key, None);
            out.constraints.push(held(body, node, o));
        }
    }

    /// The bodies' contacts are gathered on threads, each body into its own list, and
    /// joined in body order: that must number the objects touched and order the
    /// constraints as one pass over the bodies in that order does.
    #[test]
    fn bodies_gathered_apart_and_appended_in_order_are_gathered_as_in_one_pass() {
        let touched: [&[u64]; 3] = [&[7, 3], &[3, 11, 7], &[2, 11]];
        let mut one_pass = Gathered::default();
        let mut joined = Gathered::default();
        for (body, keys) in touched.iter().enumerate() {
            touch(&mut one_pass, body, keys);
            let mut own = Gathered::default();
            touch(&mut own, body, keys);
            joined.append(own);
        }
        let seen = |g: &Gathered| -> Vec<(usize, usize, u64)> {
            g.constraints
                .iter()
                .map(|c| (c.body, c.node, g.keys[c.other]))
                .collect()
        };
        assert_eq!(joined.keys, one_pass.keys, "the objects in first-touched order");
        assert_eq!(joined.keys, [7, 3, 11, 2]);
        assert_eq!(joined.others.len(), joined.keys.len());
        assert_eq!(
            seen(&joined),
            seen(&one_pass),
            "each constraint against the object it touched"
        );
        let numbers: Vec<usize> = joined.constraints.iter().map(|c| c.other).collect();
        assert_eq!(numbers, [0, 1, 1, 2, 0, 3, 2]);
    }
}
