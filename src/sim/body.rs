//! One simulated body: state, assembled matrices and the cached factorisation, stepped
//! by implicit Euler (paper eq. 19):
//!
//! `(M + Δt C + Δt² K) v' = M v + J − Δt (K (p − x) − f_ext)`,  `p' = p + Δt v'`
//!
//! with `J` the impulses applied since the last step. (The paper prints `K p`; the
//! elastic force is `K (p − x)`.)
//!
//! With corotational elements and no pinned node, `p' = p + Δt v'` is taken for the
//! deformation only: the body's rigid part (its mean velocity and angular velocity
//! `ω = I⁻¹ L`) moves the nodes by the exact rotation `exp(Δt ω)`. The linear update
//! stretches a spinning body by `(ω Δt)²/2` per step, which in a stiff material is a
//! real stress (a glass cube pivoting on a corner at 1/60 s reached 5·10⁸ Pa) and
//! cracked bodies that only turned. Above half a radian per step the turn is not
//! resolved by the step (a kick bending the body reads as a fast spin) and the
//! linear update is kept.
//!
//! # Degrees of freedom
//! The state is three components per node, node-major (`[p0x, p0y, p0z, p1x, …]`), and
//! every matrix is a node-block [`SymMatrix`] on one pattern. The system is assembled
//! and solved in that space by [`Body::step`] alone, so a reduced basis (the paper's
//! multiresolution `u = W c`, `K_c = Wᵀ K W`) or the extra nodes of the virtual node
//! algorithm change only the assembly, not the solver.

use std::sync::Arc;

use nalgebra::UnitQuaternion;

use crate::sim::contact::{
    self, ContactQuery, ContactReport, ContactSettings, Gathered, NodeConstraint, solve_with_contacts,
};
use crate::sim::fem::{
    BlockPattern, ElementModel, ElementShape, FillOrdering, LinearSolver, MassModel, SolveError, SymMatrix,
    SymbolicFactor, SystemSolver, analyse, block_fill, extract_rotation, minimum_degree, nested_dissection, pcg,
    principal_stress,
};
use crate::sim::{Damping, ElasticMaterial, EmbeddedSurface, Mat3, MaterialError, MeshError, Real, TetMesh, Vec3};

/// How a body is simulated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodySettings {
    /// Element model. Default [`ElementModel::Linear`].
    pub model: ElementModel,
    /// Mass model. Default [`MassModel::Lumped`].
    pub mass: MassModel,
    /// Linear solver. Default [`LinearSolver::Direct`].
    pub solver: LinearSolver,
    /// Gravitational acceleration, m/s². Default `(0, −9.81, 0)` (Bevy's y-up).
    pub gravity: Vec3,
    /// Fill-reducing ordering of the direct solver. Default [`FillOrdering::Auto`].
    pub ordering: FillOrdering,
    /// How a corotational body's system follows its elements' rotations (the direct
    /// solver). Default [`CorotatedSystem::lagged`] (lagged where that is stable,
    /// exact elsewhere).
    pub corotated: CorotatedSystem,
    /// Whether a step of a body moving as a rigid whole under gravity alone (falling
    /// or flying undeformed) takes `v + Δt g` without a solve, once that is checked to
    /// solve the step within 1e-7 of the body's speed (one product with the matrix
    /// instead of a solve: the 10K tough torus drop's median step 2.1–2.4× cheaper,
    /// see the README). Bodies on meshes fracture made (fragments) always solve.
    /// Default `true`.
    pub free_flight: bool,
}

/// How the implicit system of a corotational body with the direct solver follows its
/// elements' rotations. Either way the elastic force is the current rotations' (the
/// corotated `Σ_e R K_e (Rᵀ p − x)`); what differs is the matrix the step inverts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CorotatedSystem {
    /// Every step assembles the matrix of its own rotations and solves it to a
    /// relative residual of 1e-8 (CG preconditioned by the kept factor, refactored
    /// when that stops converging): the linearised implicit step exactly.
    Exact,
    /// The kept factor's matrix, turned with the body, is the step's system while
    /// every element stays near the rotation it had (turned with the body) when the
    /// factor was made: one solve per step, no assembly (a lagged Jacobian, as in a
    /// modified Newton step). Past it the step is [`CorotatedSystem::Exact`]'s. The
    /// implicit stiffness of an element turned by `θ` is off by about `2θ` of itself,
    /// which changes the step's numerical damping, not its forces or its rest state.
    /// "Near" is `max_drift` (the accuracy) or, where less, what keeps the step
    /// stable: misplaced stiffness must stay a fraction of what the nodes' masses hold
    /// at this Δt, a drift that falls with the squared Courant number `(c Δt / h)²`
    /// (glass at 1/60 s: about 10⁻⁹ rad, below the rotation search's own tolerance,
    /// so a stiff body keeps a lagged matrix while its elements keep the factor's
    /// rotations — falling, thrown, resting undisturbed — and takes exact steps while
    /// it deforms or spins).
    Lagged {
        /// Largest rotation of any element away from the factor's, rad (less where
        /// stability needs it). Default [`CorotatedSystem::DEFAULT_DRIFT`].
        max_drift: Real,
    },
}

impl CorotatedSystem {
    /// [`CorotatedSystem::Lagged`]'s default drift, rad (about 0.3°): the accuracy
    /// cap. Measured before the stability bound of [`CorotatedSystem::Lagged`] (a
    /// cantilever 1 m × 0.1 m × 0.1 m, 20 × 2 × 2 cells, released under gravity, 300
    /// steps at 1/60 s), the largest deviation from the exact trajectory was 2·10⁻⁶,
    /// 1.7·10⁻⁴, 1.0·10⁻³ and 2.4·10⁻⁴ of the largest displacement for E = 10⁶, 10⁷,
    /// 10⁸ and 10⁹ Pa (at 0.02 rad: 5·10⁻⁴, 10⁻², 2·10⁻², 2.4·10⁻⁴), the same energy at
    /// the end to four digits; with the bound such bending bodies take exact steps.
    pub const DEFAULT_DRIFT: Real = 0.005;

    /// [`CorotatedSystem::Lagged`] with the default drift.
    pub fn lagged() -> Self {
        Self::Lagged {
            max_drift: Self::DEFAULT_DRIFT,
        }
    }
}

impl Default for BodySettings {
    fn default() -> Self {
        Self {
            model: ElementModel::Linear,
            mass: MassModel::Lumped,
            solver: LinearSolver::Direct,
            gravity: Vec3::new(0.0, -9.81, 0.0),
            ordering: FillOrdering::Auto,
            corotated: CorotatedSystem::lagged(),
            free_flight: true,
        }
    }
}

/// Why a body could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BodyError {
    /// The material is impossible.
    #[error(transparent)]
    ElasticMaterial(#[from] MaterialError),
    /// The mesh is invalid.
    #[error(transparent)]
    Mesh(#[from] MeshError),
}

/// Why a step failed. The body's state is left as it was before the step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// Δt must be positive and finite.
    #[error("time step must be positive and finite, got {0} s")]
    InvalidTimeStep(Real),
    /// The linear system could not be solved.
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// The new state would hold NaN or infinity (e.g. a non-finite force was applied).
    #[error("the step produced a non-finite state")]
    NonFinite,
}

/// What a step did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepStats {
    /// Whether the system matrix was rebuilt (and refactored, for the direct solver).
    pub refactored: bool,
    /// Conjugate-gradient iterations (0 for the direct solver).
    pub iterations: usize,
    /// Whether the step solved a lagged system ([`CorotatedSystem::Lagged`]): the
    /// kept factor's matrix, one solve.
    pub lagged: bool,
    /// Whether the body was moving as a rigid whole under gravity alone (falling or
    /// flying undeformed), so that `v + Δt g` solved the step's system to the reused
    /// factor's tolerance and no solve was needed (one product with the matrix).
    pub free_flight: bool,
}

/// Corotational elements with the direct solver: CG iterations allowed with a stale
/// factor as preconditioner before the matrix is refactored.
const REUSE_ITERATIONS: usize = 8;
/// ... and the relative residual ‖b − Av‖/‖b‖ they must reach: far below the
/// linearly implicit step's own truncation error (measured: 4 iterations median on a
/// swinging 10K-element torus, 3× faster than refactoring every step).
const REUSE_TOLERANCE: Real = 1e-8;

/// Largest error of a free-flight step ([`Body::free_flight`]) as a fraction of the
/// body's speed (mass-weighted): a body thrown 16 m strays by at most 1.6 µm, about
/// the lagged factor's own 0.44 µm there. What keeps `v + Δt g` from solving a free
/// flight's step exactly is round-off in the elastic forces of a translated mesh
/// (1e-8–1e-7 of the step's momentum for a falling 70 GPa torus), which the bound
/// counts as if only the masses resisted it.
const FREE_FLIGHT_TOLERANCE: Real = 1e-7;

/// The fraction of a node's mass a lagged matrix may misplace of an element's
/// implicit stiffness (see [`Body::lag_limits`]).
const LAG_STABILITY: Real = 0.25;

/// Most nodes a contact sample is a combination of (an edge midpoint: two vertices,
/// each inside an element of four).
const SAMPLE_NODES: usize = 8;

/// Most rotation per step, rad, that [`Body::commit`] moves a corotational body by
/// exactly (see the module docs).
const MAX_TURN: Real = 0.5;

/// A body cut from another takes its elimination order while it has at most this
/// many times the nodes of the mesh the order was found on ([`Body::inherit_ordering`]):
/// the 100K explode's large remnants re-split for 1–5 newly cut elements at a time
/// add a few dozen copies to ~17K nodes each time.
const INHERITED_GROWTH: Real = 1.05;

/// A step's motion before contact ([`Body::predict`]) and what [`Body::commit`]
/// keeps of it.
pub(crate) struct Predicted {
    /// Velocities of the implicit step without contact, m/s (flat); contact adjusts
    /// them before the commit.
    pub(crate) v: Vec<Real>,
    rotations: Option<Vec<UnitQuaternion<Real>>>,
    pub(crate) stats: StepStats,
    /// Nodes that slid under contact this step, with the direction of their kinetic
    /// impulse.
    pub(crate) sliding: Vec<(usize, Vec3)>,
}

struct System {
    dt: Real,
    a: SymMatrix,
    solver: SystemSolver,
    /// How far the body has turned since the factor's matrix was assembled (the
    /// product of [`Body::commit`]'s exact rotations), `R`: a corotated body that
    /// turned by `R` as a whole has the matrix `G A Gᵀ` (`G` = `R` on every node; the
    /// lumped or consistent mass is unchanged by it), so the factor is applied as
    /// `G A⁻¹ Gᵀ`, the turned body's inverse, by the step and by its contacts.
    turned: UnitQuaternion<Real>,
    /// A corotational body's element rotations the factor's matrix was assembled
    /// with (before `turned`), for [`CorotatedSystem::Lagged`]; empty otherwise.
    rotations: Vec<UnitQuaternion<Real>>,
    /// Per element, the largest sine of half the angle between its rotation and the
    /// factor's a lagged step accepts. (Sines, not cosines: the limits of stiff
    /// bodies, ~10⁻⁹ rad for glass, are below what a cosine resolves — cos(θ/2) is 1
    /// to double precision for θ under ~3·10⁻⁸ — so a test by `|q · q_f|` against
    /// them passed or failed by round-off.)
    most_half_sine: Vec<Real>,
}

impl System {
    /// `G A⁻¹ Gᵀ` applied to `columns` column-major right-hand sides in `x`, with
    /// `A⁻¹` this system's solver and `G` the body's turn since on every node (see
    /// [`System::turned`]).
    fn inverse_turned(&self, x: &mut [Real], columns: usize) {
        if self.turned == UnitQuaternion::identity() {
            self.solver.inverse_columns(&self.a, x, columns);
            return;
        }
        let r = self.turned.to_rotation_matrix().into_inner();
        turn_nodes(x, &r.transpose());
        self.solver.inverse_columns(&self.a, x, columns);
        turn_nodes(x, &r);
    }

    /// `y = G A Gᵀ x`: the matrix [`System::inverse_turned`] inverts.
    fn apply_turned(&self, x: &[Real], y: &mut [Real]) {
        if self.turned == UnitQuaternion::identity() {
            self.a.mul_vec(x, y);
            return;
        }
        let r = self.turned.to_rotation_matrix().into_inner();
        let mut back = x.to_vec();
        turn_nodes(&mut back, &r.transpose());
        self.a.mul_vec(&back, y);
        turn_nodes(y, &r);
    }
}

/// Multiplies every node's 3-vector in `x` (flat) by `r`.
fn turn_nodes(x: &mut [Real], r: &Mat3) {
    for v in x.chunks_exact_mut(3) {
        let t = r * Vec3::new(v[0], v[1], v[2]);
        v.copy_from_slice(t.as_slice());
    }
}

/// Where contact tests a body's surface: each point a combination of nodes.
struct Samples {
    points: Vec<([u32; SAMPLE_NODES], [Real; SAMPLE_NODES])>,
    /// The nodes the points combine, each once.
    nodes: Vec<u32>,
    /// Whether every point is a convex combination (no negative weight), so that it
    /// lies in the box of its nodes.
    convex: bool,
}

/// The corotated elements' rotations and stresses (Pa) at one configuration.
struct Corotated {
    rotations: Vec<UnitQuaternion<Real>>,
    stresses: Vec<Mat3>,
}

/// A deformable body: a [`TetMesh`], a [`ElasticMaterial`] and the simulation state.
pub struct Body {
    mesh: TetMesh,
    material: ElasticMaterial,
    settings: BodySettings,
    shapes: Vec<ElementShape>,
    slots: Vec<[u32; 16]>,
    pattern: Arc<BlockPattern>,
    rest: Vec<Real>,
    positions: Vec<Real>,
    velocities: Vec<Real>,
    pinned: Vec<bool>,
    forces: Vec<Real>,
    impulses: Vec<Real>,
    /// The consistent mass matrix; `None` for the lumped one, which is `node_mass` on
    /// the diagonal (stored as a matrix it would be a full pattern of zeros, written
    /// and paged in by every body fracture makes).
    mass: Option<SymMatrix>,
    node_mass: Vec<Real>,
    stiffness: SymMatrix,
    rotations: Vec<UnitQuaternion<Real>>,
    /// Whether `stiffness` is older than the last step's rotations (a lagged step
    /// assembles nothing).
    stiffness_stale: bool,
    /// The corotated elements' rotations and stresses where the body is now (see
    /// [`Body::corotated`]): the fracture criterion after a step and the next step's
    /// elastic force share them.
    current: std::sync::OnceLock<Corotated>,
    system: Option<System>,
    symbolic: Option<SymbolicFactor>,
    /// Whether [`FillOrdering::Auto`] found minimum degree filling the factor less
    /// than nested dissection, on this body's mesh or the one it was cut from (see
    /// [`Body::inherit_ordering`]): then it is taken without comparing.
    minimum_degree_wins: bool,
    /// The nodes in the elimination order of the factor's analysis, once made, or the
    /// order inherited from the body this one was cut from, to be analysed (see
    /// [`Body::inherit_ordering`]).
    node_order: Option<Vec<u32>>,
    /// The node count of the body whose mesh `node_order` was found on (this one's,
    /// or an ancestor's it was inherited from).
    order_nodes: usize,
    time: Real,
    /// Nodes that slid on a contact in the last step, with their kinetic impulse's
    /// direction (friction's warm start).
    sliding: rustc_hash::FxHashMap<usize, Vec3>,
    /// The last contact solve's impulses, N·s, by (node, other object's key): the
    /// next solve of [`Body::step_with_contacts`] starts from them (warm start).
    contact_warm: rustc_hash::FxHashMap<(usize, u64), Vec3>,
    /// Stress of the last step's impact (see [`Body::analyse_impact`]), Pa per
    /// element, part of [`Body::element_stress`] until the next step.
    impact: Option<Vec<Mat3>>,
    /// The embedded surface's edges (vertex pairs as first met, each once), found when contact
    /// first samples their midpoints (the surface never changes in a body).
    surface_edges: std::sync::OnceLock<Vec<(u32, u32)>>,
    /// Contact's samples of the surface, without and with edge midpoints, made on
    /// first use (see [`Body::contact_samples`]).
    samples: [std::sync::OnceLock<Samples>; 2],
    /// Counts the system's factorisations: the factor behind `A⁻¹` changes with it.
    factor_generation: u64,
    /// `A⁻¹` among the nodes of the last contact solve, kept while the factor is the
    /// same (see `contact::solve`).
    delassus: std::sync::Mutex<crate::sim::contact::DelassusCache>,
}

fn to_flat(v: &[Vec3]) -> Vec<Real> {
    v.iter().flat_map(|p| [p.x, p.y, p.z]).collect()
}

fn vec3(flat: &[Real], i: usize) -> Vec3 {
    Vec3::new(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2])
}

impl Body {
    /// A body at rest in its rest shape.
    pub fn new(mesh: TetMesh, material: ElasticMaterial, settings: BodySettings) -> Result<Self, BodyError> {
        material.validate()?;
        let nodes = mesh.node_count();
        let (pattern, slots) = BlockPattern::with_element_slots(nodes, mesh.tets());
        let pattern = Arc::new(pattern);
        // Each element's volume is weighted by its material fraction, so mass,
        // stiffness, forces and energies all see only the material it holds.
        let shapes: Vec<ElementShape> = mesh
            .tets()
            .iter()
            .enumerate()
            .map(|(e, t)| {
                let mut shape = ElementShape::new(&t.map(|i| mesh.nodes()[i as usize]));
                shape.volume *= mesh.material_fraction(e);
                shape
            })
            .collect();
        let rest = to_flat(mesh.nodes());
        let mut body = Self {
            positions: rest.clone(),
            velocities: vec![0.0; 3 * nodes],
            pinned: vec![false; 3 * nodes],
            forces: vec![0.0; 3 * nodes],
            impulses: vec![0.0; 3 * nodes],
            mass: None,
            node_mass: vec![0.0; nodes],
            stiffness: SymMatrix::zeros(pattern.clone()),
            rotations: vec![UnitQuaternion::identity(); mesh.tet_count()],
            stiffness_stale: false,
            current: std::sync::OnceLock::new(),
            rest,
            shapes,
            slots,
            pattern,
            mesh,
            material,
            settings,
            system: None,
            symbolic: None,
            minimum_degree_wins: false,
            node_order: None,
            order_nodes: 0,
            time: 0.0,
            sliding: Default::default(),
            contact_warm: Default::default(),
            impact: None,
            surface_edges: std::sync::OnceLock::new(),
            samples: Default::default(),
            factor_generation: 0,
            delassus: Default::default(),
        };
        body.assemble_material();
        Ok(body)
    }

    fn assemble_material(&mut self) {
        let rho = self.material.density;
        let mut node_mass = vec![0.0; self.mesh.node_count()];
        for (e, t) in self.mesh.tets().iter().enumerate() {
            let m = rho * self.shapes[e].volume;
            for a in 0..4 {
                node_mass[t[a] as usize] += m / 4.0;
            }
        }
        self.mass = (self.settings.mass == MassModel::Consistent).then(|| {
            let mut mass = SymMatrix::zeros(self.pattern.clone());
            for (e, t) in self.mesh.tets().iter().enumerate() {
                let m = rho * self.shapes[e].volume;
                for b in 0..4 {
                    for a in 0..4 {
                        let w = m * if a == b { 2.0 } else { 1.0 } / 20.0;
                        mass.add_block(t[b], self.slots[e][4 * b + a], &(Mat3::identity() * w));
                    }
                }
            }
            mass
        });
        self.node_mass = node_mass;
        self.stiffness = self.assemble_stiffness(|e, g| *g = self.shapes[e].grads);
        self.current.take();
        self.stiffness_stale = self.settings.model == ElementModel::Corotational
            && self.rotations.iter().any(|q| *q != UnitQuaternion::identity());
        self.system = None;
    }

    /// Assembles `K` from per-element shape gradients (rest ones for the linear model,
    /// rotated ones for the corotational: `R K_ab Rᵀ` is the closed form with `R g`).
    fn assemble_stiffness(&self, grads: impl Fn(usize, &mut [Vec3; 4])) -> SymMatrix {
        let (lambda, mu) = (self.material.lambda(), self.material.mu());
        let mut k = SymMatrix::zeros(self.pattern.clone());
        let mut g = [Vec3::zeros(); 4];
        for (e, t) in self.mesh.tets().iter().enumerate() {
            grads(e, &mut g);
            let v = self.shapes[e].volume;
            // Block (b, a) is block (a, b) transposed, to the bit (each entry is the
            // same products, taken the other way round), so only a ≥ b are made; they
            // are added column by column, each node's three columns at once.
            let mut blocks = [Mat3::zeros(); 16];
            for b in 0..4 {
                for a in b..4 {
                    let (ga, gb) = (&g[a], &g[b]);
                    let block = (ga * gb.transpose() * lambda + gb * ga.transpose() * mu) * v
                        + Mat3::identity() * (mu * v * ga.dot(gb));
                    blocks[4 * a + b] = block.transpose();
                    blocks[4 * b + a] = block;
                }
            }
            for (slot, (block, &at)) in blocks.iter().zip(&self.slots[e]).enumerate() {
                k.add_block(t[slot / 4], at, block);
            }
        }
        k
    }

    /// The corotated `K` of element rotations `rotations`.
    fn corotated_stiffness(&self, rotations: &[UnitQuaternion<Real>]) -> SymMatrix {
        self.assemble_stiffness(|e, g| {
            let r = rotations[e].to_rotation_matrix().into_inner();
            for a in 0..4 {
                g[a] = r * self.shapes[e].grads[a];
            }
        })
    }

    /// The mesh.
    pub fn mesh(&self) -> &TetMesh {
        &self.mesh
    }

    /// The material.
    pub fn material(&self) -> &ElasticMaterial {
        &self.material
    }

    /// The settings.
    pub fn settings(&self) -> &BodySettings {
        &self.settings
    }

    /// Replaces the material (matrices are reassembled and refactored on the next step).
    pub fn set_material(&mut self, material: ElasticMaterial) -> Result<(), MaterialError> {
        material.validate()?;
        self.material = material;
        self.assemble_material();
        Ok(())
    }

    /// Sets the gravitational acceleration, m/s².
    pub fn set_gravity(&mut self, gravity: Vec3) {
        self.settings.gravity = gravity;
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.mesh.node_count()
    }

    /// Degrees of freedom (three per node).
    pub fn dof_count(&self) -> usize {
        3 * self.mesh.node_count()
    }

    /// Simulated time, s.
    pub fn time(&self) -> Real {
        self.time
    }

    /// Carries the simulated time over to a rebuilt body.
    pub(crate) fn set_time(&mut self, time: Real) {
        self.time = time;
    }

    /// Current position of node `i`, m.
    pub fn position(&self, i: usize) -> Vec3 {
        vec3(&self.positions, i)
    }

    /// Current velocity of node `i`, m/s.
    pub fn velocity(&self, i: usize) -> Vec3 {
        vec3(&self.velocities, i)
    }

    /// All current node positions, m.
    pub fn positions(&self) -> Vec<Vec3> {
        (0..self.node_count()).map(|i| self.position(i)).collect()
    }

    /// Node positions as a flat, node-major slice.
    pub fn positions_flat(&self) -> &[Real] {
        &self.positions
    }

    /// Node velocities as a flat, node-major slice.
    pub fn velocities_flat(&self) -> &[Real] {
        &self.velocities
    }

    /// Lumped mass of node `i` (a quarter of each adjacent element's mass), kg.
    pub fn node_mass(&self, i: usize) -> Real {
        self.node_mass[i]
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> Real {
        self.node_mass.iter().sum()
    }

    /// Centre of mass of the current configuration, m.
    pub fn center_of_mass(&self) -> Vec3 {
        let m = self.total_mass();
        (0..self.node_count())
            .map(|i| self.position(i) * self.node_mass[i])
            .sum::<Vec3>()
            / m
    }

    /// Moves every node (rest shape unchanged) by `f(rest position)`; velocities kept.
    pub fn set_positions(&mut self, f: impl Fn(usize, &Vec3) -> Vec3) {
        for i in 0..self.node_count() {
            let p = f(i, &self.mesh.nodes()[i]);
            self.positions[3 * i..3 * i + 3].copy_from_slice(p.as_slice());
        }
        self.current.take();
    }

    /// Moves the body rigidly: every node from `p` to `rotation (p − from) + to`, m
    /// (velocities kept). Unlike [`Self::set_positions`], its corotated elements'
    /// rotations and its factor's frame turn with it, so the next step starts its
    /// rotation search from the turned rotations and keeps its factor (moved by
    /// `set_positions`, a turned body is refactored).
    pub fn place_rigidly(&mut self, rotation: &UnitQuaternion<Real>, from: Vec3, to: Vec3) {
        for i in 0..self.node_count() {
            let p = rotation * (vec3(&self.positions, i) - from) + to;
            self.positions[3 * i..3 * i + 3].copy_from_slice(p.as_slice());
        }
        self.current.take();
        if self.settings.model == ElementModel::Corotational {
            self.turn_frames(rotation);
        }
    }

    /// Turns the corotated elements' rotations by `rotation`, and the direct
    /// solver's factor frame with them (CG rebuilds its system every step).
    fn turn_frames(&mut self, rotation: &UnitQuaternion<Real>) {
        self.current.take();
        self.rotations.iter_mut().for_each(|q| *q = rotation * *q);
        if let Some(system) = self
            .system
            .as_mut()
            .filter(|_| self.settings.solver == LinearSolver::Direct)
        {
            // Renormalised: a body may keep one factor for thousands of steps.
            system.turned = rotation * system.turned;
            system.turned.renormalize();
        }
    }

    /// Sets every free node's velocity to `f(node, rest position)`, m/s.
    pub fn set_velocities(&mut self, f: impl Fn(usize, &Vec3) -> Vec3) {
        for i in 0..self.node_count() {
            let v = f(i, &self.mesh.nodes()[i]);
            for c in 0..3 {
                self.velocities[3 * i + c] = if self.pinned[3 * i + c] { 0.0 } else { v[c] };
            }
        }
    }

    /// Pins nodes in place (zero velocity from now on).
    pub fn pin_nodes(&mut self, nodes: impl IntoIterator<Item = u32>) {
        for i in nodes {
            let i = i as usize;
            if i < self.node_count() {
                for c in 0..3 {
                    self.pinned[3 * i + c] = true;
                    self.velocities[3 * i + c] = 0.0;
                }
            }
        }
        self.system = None;
    }

    /// Pins the nodes whose rest position satisfies `inside`; returns how many.
    pub fn pin_where(&mut self, inside: impl Fn(&Vec3) -> bool) -> usize {
        let nodes = self.mesh.nodes_where(inside);
        let n = nodes.len();
        self.pin_nodes(nodes);
        n
    }

    /// Frees every pinned node.
    pub fn unpin_all(&mut self) {
        self.pinned.iter_mut().for_each(|p| *p = false);
        self.system = None;
    }

    /// Whether any node is pinned.
    pub fn has_pinned_nodes(&self) -> bool {
        self.pinned.iter().any(|&p| p)
    }

    /// Whether node `i` is pinned.
    pub fn is_pinned(&self, i: usize) -> bool {
        self.pinned[3 * i]
    }

    /// Adds a force on node `i` for the next step only, N.
    pub fn apply_force(&mut self, i: usize, force: Vec3) {
        for c in 0..3 {
            self.forces[3 * i + c] += force[c];
        }
    }

    /// Adds an impulse on node `i`, applied at the next step, N·s.
    pub fn apply_impulse(&mut self, i: usize, impulse: Vec3) {
        for c in 0..3 {
            self.impulses[3 * i + c] += impulse[c];
        }
    }

    /// Spreads a total force over the nodes whose rest position satisfies `inside`,
    /// in proportion to their mass (so it acts like a body force there); returns the
    /// number of nodes. For the next step only, N.
    pub fn apply_force_where(&mut self, force: Vec3, inside: impl Fn(&Vec3) -> bool) -> usize {
        let nodes = self.mesh.nodes_where(inside);
        self.spread(&nodes, force, false)
    }

    /// Spreads a total impulse like [`Body::apply_force_where`], N·s.
    pub fn apply_impulse_where(&mut self, impulse: Vec3, inside: impl Fn(&Vec3) -> bool) -> usize {
        let nodes = self.mesh.nodes_where(inside);
        self.spread(&nodes, impulse, true)
    }

    /// An explosion at `center` (m): every node within `radius` (m) receives an impulse
    /// pointing away from the centre, its size falling linearly to zero at the radius
    /// and proportional to the node's mass (a uniform blast acceleration), scaled so
    /// the impulses' magnitudes add up to `impulse` (N·s). Applied at the next step;
    /// returns the kinetic energy it adds to a body at rest, J (½ Σ |J_i|²/m_i), or 0
    /// when no node is in reach. Use [`Body::explosion_for_energy`] to give an energy.
    ///
    /// Accuracy: implicit Euler damps a mode of frequency ω by 1/(1 + (ωΔt)²) in energy
    /// per step, so at game time steps most of a blast's *deformation* energy is gone
    /// within a step (a 100 J centred blast in a soft 0.4 m cube keeps 0.13 J after one
    /// 1/60 s step, 100 J after one 0.1 ms step); its net momentum survives. Use
    /// substeps where the blast's vibration should be seen (fracture happens within
    /// the step either way).
    pub fn apply_explosion(&mut self, center: Vec3, impulse: Real, radius: Real) -> Real {
        let weights = self.blast_weights(&center, radius);
        let total: Real = weights.iter().map(|(i, w)| w * self.node_mass[*i]).sum();
        if total <= 0.0 || !impulse.is_finite() {
            return 0.0;
        }
        let mut energy = 0.0;
        for (i, w) in weights {
            let j = impulse * w * self.node_mass[i] / total;
            let dir = (self.position(i) - center).try_normalize(1e-12).unwrap_or_else(Vec3::y);
            self.apply_impulse(i, dir * j);
            energy += 0.5 * j * j / self.node_mass[i];
        }
        energy
    }

    /// The total impulse (N·s) that [`Body::apply_explosion`] needs to add kinetic
    /// energy `energy` (J) to this body at rest.
    pub fn explosion_for_energy(&self, center: Vec3, energy: Real, radius: Real) -> Real {
        let weights = self.blast_weights(&center, radius);
        let total: Real = weights.iter().map(|(i, w)| w * self.node_mass[*i]).sum();
        // E = ½ Σ (I w_i m_i / T)² / m_i = I² Σ w_i² m_i / (2 T²).
        let s: Real = weights.iter().map(|(i, w)| w * w * self.node_mass[*i]).sum();
        if total <= 0.0 || s <= 0.0 {
            return 0.0;
        }
        (2.0 * energy.max(0.0) / s).sqrt() * total
    }

    /// Nodes within `radius` of `center` (current positions) and their linear falloff.
    fn blast_weights(&self, center: &Vec3, radius: Real) -> Vec<(usize, Real)> {
        (0..self.node_count())
            .filter_map(|i| {
                let d = (self.position(i) - center).norm();
                (d < radius && !self.is_pinned(i)).then(|| (i, 1.0 - d / radius))
            })
            .collect()
    }

    /// Spreads a total force (N) over the boundary triangles whose three rest vertices
    /// satisfy `on` in proportion to their area — a uniform traction, the consistent
    /// load of a pressure or a pull on a face — for the next step. Returns the number
    /// of triangles loaded (0 leaves the body untouched).
    pub fn apply_surface_force(&mut self, force: Vec3, on: impl Fn(&Vec3) -> bool) -> usize {
        let x = self.mesh.nodes();
        let faces: Vec<[u32; 3]> = self
            .mesh
            .boundary_faces()
            .into_iter()
            .filter(|f| f.iter().all(|&i| on(&x[i as usize])))
            .collect();
        let area = |f: &[u32; 3]| {
            let [a, b, c] = f.map(|i| x[i as usize]);
            (b - a).cross(&(c - a)).norm() / 2.0
        };
        let areas: Vec<Real> = faces.iter().map(area).collect();
        let total: Real = areas.iter().sum();
        if total <= 0.0 || !force.iter().all(|c| c.is_finite()) {
            return 0;
        }
        for (f, a) in faces.iter().zip(&areas) {
            for &i in f {
                self.apply_force(i as usize, force * (a / total / 3.0));
            }
        }
        faces.len()
    }

    /// Spreads a total force (N) over `nodes` in proportion to their mass, for the next
    /// step; a non-finite force is ignored. Returns how many nodes received a share.
    pub fn apply_force_to(&mut self, nodes: &[u32], force: Vec3) -> usize {
        self.spread(nodes, force, false)
    }

    /// Spreads a total impulse (N·s) over `nodes` like [`Body::apply_force_to`].
    pub fn apply_impulse_to(&mut self, nodes: &[u32], impulse: Vec3) -> usize {
        self.spread(nodes, impulse, true)
    }

    fn spread(&mut self, nodes: &[u32], total: Vec3, impulse: bool) -> usize {
        let nodes: Vec<usize> = nodes
            .iter()
            .map(|&i| i as usize)
            .filter(|&i| i < self.node_count())
            .collect();
        let m: Real = nodes.iter().map(|&i| self.node_mass[i]).sum();
        if m <= 0.0 || !total.iter().all(|c| c.is_finite()) {
            return 0;
        }
        for &i in &nodes {
            let share = total * (self.node_mass[i] / m);
            if impulse {
                self.apply_impulse(i, share);
            } else {
                self.apply_force(i, share);
            }
        }
        nodes.len()
    }

    /// `p − x` less its best-fit infinitesimal rigid motion `t + ω × (x − c)`: K
    /// annihilates those, so this gives the same `K u` in exact arithmetic, and in
    /// floating point keeps a stiff body that flies and spins from feeding round-off of
    /// `|K| |p − x|` into its forces (measured: a free body at E = 1e12 Pa, ν = 0.499
    /// gained 1.5e-5 of its energy in 20 steps without the translation removed, a
    /// spinning fragment 2e-5 without the rotation).
    fn displacements_less_rigid(&self) -> Vec<Real> {
        let n = self.node_count();
        let at = |v: &[Real], i: usize| Vec3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
        let inv = 1.0 / n.max(1) as Real;
        let (mut c, mut t) = (Vec3::zeros(), Vec3::zeros());
        for i in 0..n {
            c += at(&self.rest, i) * inv;
            t += (at(&self.positions, i) - at(&self.rest, i)) * inv;
        }
        // J ω = Σ r × d with J = Σ (|r|² I − r rᵀ).
        let (mut j, mut rhs) = (Mat3::zeros(), Vec3::zeros());
        for i in 0..n {
            let r = at(&self.rest, i) - c;
            let d = at(&self.positions, i) - at(&self.rest, i) - t;
            j += Mat3::identity() * r.norm_squared() - r * r.transpose();
            rhs += r.cross(&d);
        }
        let omega = j.try_inverse().map_or(Vec3::zeros(), |ji| ji * rhs);
        let mut u = vec![0.0; 3 * n];
        for i in 0..n {
            let r = at(&self.rest, i) - c;
            let d = at(&self.positions, i) - at(&self.rest, i) - t - omega.cross(&r);
            u[3 * i..3 * i + 3].copy_from_slice(d.as_slice());
        }
        u
    }

    /// The elastic force term `g` of the step: `K (p − x)` for linear elements,
    /// `Σ_e R K_e (Rᵀ p − x)` for corotational ones, N (the force on the nodes is `−g`).
    /// `corotated` holds the corotational elements' rotations and stresses (it is
    /// found here when `None`).
    fn elastic_term(&self, corotated: Option<&Corotated>, out: &mut [Real]) {
        match self.settings.model {
            ElementModel::Linear => {
                let u = self.displacements_less_rigid();
                self.stiffness.mul_vec(&u, out);
            }
            ElementModel::Corotational => {
                let c = corotated.unwrap_or_else(|| self.corotated());
                out.iter_mut().for_each(|v| *v = 0.0);
                for (e, t) in self.mesh.tets().iter().enumerate() {
                    let r = c.rotations[e].to_rotation_matrix().into_inner();
                    let sigma = c.stresses[e];
                    for a in 0..4 {
                        let f = sigma * (r * self.shapes[e].grads[a]) * self.shapes[e].volume;
                        let i = 3 * t[a] as usize;
                        out[i] += f.x;
                        out[i + 1] += f.y;
                        out[i + 2] += f.z;
                    }
                }
            }
        }
    }

    /// World-frame stress of a corotated element: the linear stress of `p − R x`
    /// measured with rotated gradients.
    fn corotated_stress(&self, e: usize, t: &[u32; 4], r: &Mat3, lambda: Real, mu: Real) -> Mat3 {
        let mut grad_u = Mat3::zeros();
        for a in 0..4 {
            let i = t[a] as usize;
            let d = vec3(&self.positions, i) - r * vec3(&self.rest, i);
            grad_u += d * (r * self.shapes[e].grads[a]).transpose();
        }
        let eps = (grad_u + grad_u.transpose()) * 0.5;
        Mat3::identity() * (lambda * eps.trace()) + eps * (2.0 * mu)
    }

    fn deformation_gradient(&self, e: usize) -> Mat3 {
        let t = self.mesh.tets()[e];
        let mut f = Mat3::zeros();
        for a in 0..4 {
            f += vec3(&self.positions, t[a] as usize) * self.shapes[e].grads[a].transpose();
        }
        f
    }

    /// The corotated elements' rotations for the current positions (the search
    /// warm-started from the kept ones) and their stresses.
    fn corotated_now(&self) -> Corotated {
        let (lambda, mu) = (self.material.lambda(), self.material.mu());
        let (mut rotations, mut stresses) = (Vec::with_capacity(self.rotations.len()), Vec::new());
        stresses.reserve_exact(self.rotations.len());
        for (e, t) in self.mesh.tets().iter().enumerate() {
            let mut q = self.rotations[e];
            extract_rotation(&self.deformation_gradient(e), &mut q, 20);
            rotations.push(q);
            stresses.push(self.corotated_stress(e, t, &q.to_rotation_matrix().into_inner(), lambda, mu));
        }
        Corotated { rotations, stresses }
    }

    /// [`Self::corotated_now`], found once per configuration: kept until the
    /// positions, the kept rotations or the material change.
    fn corotated(&self) -> &Corotated {
        self.current.get_or_init(|| self.corotated_now())
    }

    /// Builds `A = (1 + Δt α) M + (Δt β + Δt²) K + Δt μ I` with pinned rows and
    /// columns replaced by the identity (their velocity is prescribed to zero).
    fn system_matrix(&self, dt: Real) -> SymMatrix {
        let (cm, ck, ci) = match self.material.damping {
            Damping::None => (1.0, dt * dt, 0.0),
            Damping::Uniform(mu) => (1.0, dt * dt, dt * mu),
            Damping::Rayleigh { alpha, beta } => (1.0 + dt * alpha, dt * beta + dt * dt, 0.0),
        };
        let p = &self.pattern;
        // Entry by entry, `c_K K` and then the diagonal's terms: the pattern's position
        // of each diagonal entry is found per column (its three rows are one block).
        let mut values: Vec<Real> = match &self.mass {
            Some(mass) => mass
                .values
                .iter()
                .zip(&self.stiffness.values)
                .map(|(m, k)| cm * m + ck * k)
                .collect(),
            None => self.stiffness.values.iter().map(|k| ck * k).collect(),
        };
        let any_pinned = self.has_pinned_nodes();
        for col in 0..p.dim() {
            let range = p.col_ptr[col]..p.col_ptr[col + 1];
            // Every node of a mesh is in an element, so every column has its diagonal.
            let Some(diagonal) = p.diagonal_entry(col) else {
                continue;
            };
            if any_pinned && self.pinned[col] {
                values[range].iter_mut().for_each(|v| *v = 0.0);
                values[diagonal] = 1.0;
                continue;
            }
            if any_pinned {
                for (k, row) in range.zip(p.rows(col)) {
                    if self.pinned[row] {
                        values[k] = 0.0;
                    }
                }
            }
            // In the order the terms were always summed: `c_M m + c_K k`, then `c_I`.
            let d = &mut values[diagonal];
            if self.mass.is_none() {
                *d += cm * self.node_mass[col / 3];
            }
            *d += ci;
        }
        SymMatrix {
            pattern: p.clone(),
            values,
        }
    }

    /// Builds the system matrix for `dt` and factors it (or prepares CG).
    fn build_system(&mut self, dt: Real, a: SymMatrix) -> Result<(), SolveError> {
        self.ensure_symbolic()?;
        let solver = SystemSolver::new(&a, self.settings.solver, self.symbolic.as_ref())?;
        self.system = Some(System {
            dt,
            a,
            solver,
            turned: UnitQuaternion::identity(),
            rotations: Vec::new(),
            most_half_sine: Vec::new(),
        });
        self.factor_generation += 1;
        Ok(())
    }

    /// The direct solver's ordering and symbolic analysis, made once per body (the
    /// pattern never changes).
    fn ensure_symbolic(&mut self) -> Result<(), SolveError> {
        if self.settings.solver == LinearSolver::Direct && self.symbolic.is_none() {
            // Orders are found and compared on the node graph (a ninth of the scalar
            // matrix's entries); only the one kept is analysed on the scalar matrix.
            let nd = || nested_dissection(self.mesh.nodes(), &self.pattern);
            // An order inherited from the body this one was cut from (only under
            // `Auto`: see `inherit_ordering`), or one found afresh.
            let order = match self.node_order.take() {
                Some(inherited) => inherited,
                None => {
                    self.order_nodes = self.mesh.node_count();
                    match self.settings.ordering {
                        FillOrdering::NestedDissection => nd(),
                        FillOrdering::MinimumDegree => minimum_degree(&self.pattern)?,
                        FillOrdering::Auto if self.minimum_degree_wins => minimum_degree(&self.pattern)?,
                        FillOrdering::Auto => {
                            // Nested dissection is counted only up to minimum degree's fill.
                            let amd = minimum_degree(&self.pattern)?;
                            let nd = nd();
                            let amd_fill = block_fill(&self.pattern, &amd, None);
                            match block_fill(&self.pattern, &nd, amd_fill) {
                                Some(_) => nd,
                                None => {
                                    self.minimum_degree_wins = true;
                                    amd
                                }
                            }
                        }
                    }
                }
            };
            self.symbolic = Some(analyse(&self.pattern, &order)?);
            self.node_order = Some(order);
        }
        Ok(())
    }

    /// Takes `parent`'s elimination order for a body on a mesh cut from `parent`'s by
    /// a few cracks, whose node `i` holds the material of `parent`'s node `old(i)`:
    /// each node in its old node's place, the copies of one node one after another
    /// ([`FillOrdering::Auto`] only). Cracks only take connections away (each copy
    /// keeps a subset of its node's neighbours), so that order fills the factor no
    /// more than it filled `parent`'s, and a large body re-split for a few newly cut
    /// elements is not ordered afresh. Only while the copies added since the order
    /// was found are few (`INHERITED_GROWTH`): cracks open the graph up, and a fresh
    /// order of a shattered remnant fills far less than its uncracked parent's (with
    /// no bound, the 100K explode's remnants took 126–455 ms to analyse in their
    /// first steps against 23–58 ordered afresh). Also takes
    /// `parent`'s finding that minimum degree fills less than nested dissection, for
    /// when it is ordered afresh: a cracked mesh favours it still (that explode's four
    /// largest remnants after 30 steps fill 1/3–1/8 as much under minimum degree).
    pub(crate) fn inherit_ordering(&mut self, parent: &Body, old: impl Fn(usize) -> usize) {
        self.minimum_degree_wins |= parent.minimum_degree_wins;
        let n = self.node_count();
        if self.settings.ordering != FillOrdering::Auto
            || self.symbolic.is_some()
            || n < parent.node_count()
            || n as Real > parent.order_nodes as Real * INHERITED_GROWTH
        {
            return;
        }
        if let Some(rank) = parent
            .node_order
            .as_deref()
            .and_then(|order| crate::sim::fem::places(order, parent.node_count()))
        {
            let mut mine: Vec<u32> = (0..n as u32).collect();
            mine.sort_unstable_by_key(|&i| (rank[old(i as usize)], i));
            self.node_order = Some(mine);
            self.order_nodes = parent.order_nodes;
        }
    }

    /// Prepares the solver now rather than in the first step (fracture does it for a
    /// large rebuilt body while the split's surface is drawn): the direct solver's
    /// ordering and symbolic analysis, and for the linear model, whose matrix depends
    /// only on Δt, the factor for a step of `dt` seconds (the body it was cut from
    /// last stepped by it). A failure leaves them unmade, for the step to make and
    /// report.
    pub(crate) fn prepare_solver(&mut self, dt: Option<Real>) {
        // Both are kept only when made, so an error here leaves nothing behind.
        if self.ensure_symbolic().is_err() {
            return;
        }
        if let Some(dt) = dt.filter(|dt| dt.is_finite() && *dt > 0.0)
            && self.settings.model == ElementModel::Linear
            && self.system.is_none()
        {
            let a = self.system_matrix(dt);
            let _unmade_until_the_step = self.build_system(dt, a);
        }
    }

    /// The Δt of the body's current system matrix (its last step's), s.
    pub(crate) fn system_dt(&self) -> Option<Real> {
        self.system.as_ref().map(|s| s.dt)
    }

    /// Replaces the mesh's drawn surface (fracture builds a large body before its
    /// split's surface is drawn); what contact found on the old one is dropped.
    pub(crate) fn replace_surface(&mut self, surface: EmbeddedSurface) -> Result<(), MeshError> {
        self.mesh.set_surface(surface)?;
        self.surface_edges = std::sync::OnceLock::new();
        self.samples = Default::default();
        Ok(())
    }

    /// Advances the body by `dt` seconds with one implicit Euler step. On error the
    /// state (positions, velocities, pending forces and impulses) is unchanged.
    pub fn step(&mut self, dt: Real) -> Result<StepStats, StepError> {
        self.step_inner(dt)
    }

    /// Like [`Body::step`], with contact: the surface's unconstrained motion is swept
    /// through `query`, and the step is solved again with every contact it found as a
    /// velocity constraint inside the implicit system (see [`crate::sim::contact`]).
    /// Returns the impulses the contacts applied (the other objects receive their
    /// opposites).
    pub fn step_with_contacts(
        &mut self,
        dt: Real,
        query: &mut dyn ContactQuery,
        settings: &ContactSettings,
    ) -> Result<(StepStats, ContactReport), StepError> {
        let mut predicted = self.predict(dt)?;
        let started = std::time::Instant::now();
        let mut gathered = Gathered::default();
        let mut report = self.gather_contacts(0, dt, &predicted.v, query, settings, &mut gathered);
        let mut impulses = Vec::new();
        // Alone in the solve: a partner body is not here to take part.
        for c in &mut gathered.constraints {
            c.partner = None;
        }
        let previous = std::mem::take(&mut self.contact_warm);
        if !gathered.constraints.is_empty() {
            let key = |c: &NodeConstraint| (c.node, gathered.keys[c.other]);
            // Cold (no starting impulses) unless warm starts are on.
            let warm: Vec<Vec3> = match settings.warm_start {
                true => gathered
                    .constraints
                    .iter()
                    .map(|c| previous.get(&key(c)).copied().unwrap_or_else(Vec3::zeros))
                    .collect(),
                false => Vec::new(),
            };
            let bodies = [&*self];
            let solved = solve_with_contacts(
                &contact::Problem {
                    bodies: &bodies,
                    constraints: &gathered.constraints,
                    others: &gathered.others,
                    warm: &warm,
                },
                &mut [&mut predicted.v[..]],
                settings,
            );
            let kept = gathered
                .constraints
                .iter()
                .zip(&solved.impulses)
                .filter(|(c, j)| settings.warm_start && solved.warm_from(c) && j.norm_squared() > 0.0)
                .map(|(c, j)| (key(c), *j))
                .collect();
            self.contact_warm = kept;
            report.add_solved(&solved, 0);
            impulses = gathered.node_impulses(&solved.impulses, 0);
            predicted.sliding = solved.sliding.into_iter().next().unwrap_or_default();
            report.impulses = gathered.impulses(
                &solved.impulses,
                |_| true,
                |c| vec3(&self.positions, c.node) + vec3(&predicted.v, c.node) * dt,
            );
        }
        report.seconds = started.elapsed().as_secs_f64();
        let stats = self.commit(dt, predicted)?;
        if let Some(duration) = settings.impact.duration() {
            self.impact_after_contact(&impulses, settings.bounce_threshold, duration)?;
        }
        Ok((stats, report))
    }

    /// The first half of a step: the implicit Euler solution without contact (the
    /// system refactored when it changed). Nothing of the body's state changes until
    /// [`Self::commit`].
    pub(crate) fn predict(&mut self, dt: Real) -> Result<Predicted, StepError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(StepError::InvalidTimeStep(dt));
        }
        let mut stats = StepStats::default();
        self.impact = None;
        // The elements' rotations and stresses where the body is (often found already,
        // by the fracture criterion after the last step).
        let corotated = match self.settings.model {
            ElementModel::Linear => None,
            ElementModel::Corotational => Some(self.current.take().unwrap_or_else(|| self.corotated_now())),
        };
        let same_dt = self.system.as_ref().is_some_and(|s| s.dt.to_bits() == dt.to_bits());
        if let (Some(c), CorotatedSystem::Lagged { .. }) = (&corotated, self.settings.corotated)
            && same_dt
            && self.settings.solver == LinearSolver::Direct
            && self.within_drift(&c.rotations)
        {
            // The kept factor is the step's system: one solve, nothing assembled.
            let (mut v, elastic) = self.step_rhs(dt, corotated.as_ref());
            let system = self.system.as_ref().expect("same_dt implies a system");
            match self.free_flight(dt, &v, elastic, |x, y| system.apply_turned(x, y)) {
                Some(free) => {
                    v = free;
                    stats.free_flight = true;
                }
                None => system.inverse_turned(&mut v, 1),
            }
            self.stiffness_stale = true;
            stats.lagged = true;
            return Ok(Predicted {
                v,
                rotations: corotated.map(|c| c.rotations),
                stats,
                sliding: Vec::new(),
            });
        }
        if let Some(Corotated { rotations: rot, .. }) = &corotated {
            self.stiffness = self.corotated_stiffness(rot);
            self.stiffness_stale = false;
        }
        // The corotated matrix changes every step. With the direct solver, the factor
        // of an earlier step's matrix, applied in the frame the body has turned to
        // since, preconditions CG on the new one (one iteration for a body turning as
        // a whole, a few while it deforms slowly); it is refactored when that stops
        // converging quickly. CG needs only the new matrix.
        let mut reuse_factor = false;
        if self.settings.model == ElementModel::Corotational {
            let a = self.system_matrix(dt);
            if same_dt && self.settings.solver == LinearSolver::Direct {
                self.system.as_mut().expect("same_dt implies a system").a = a;
                reuse_factor = true;
            } else {
                self.build_system(dt, a)?;
                stats.refactored = true;
            }
        } else if !same_dt {
            let a = self.system_matrix(dt);
            self.build_system(dt, a)?;
            stats.refactored = true;
        }
        let (rhs, elastic) = self.step_rhs(dt, corotated.as_ref());
        let mut v = self.velocities.clone();
        let system = self.system.as_ref().expect("built above");
        let flight = self.free_flight(dt, &rhs, elastic, |x, y| system.a.mul_vec(x, y));
        let nearby = if let Some(free) = flight {
            v = free;
            stats.free_flight = true;
            Some(0)
        } else if reuse_factor {
            let precondition = |r: &[Real], z: &mut [Real]| {
                z.copy_from_slice(r);
                system.inverse_turned(z, 1);
            };
            pcg(&system.a, precondition, &rhs, &mut v, REUSE_TOLERANCE, REUSE_ITERATIONS).ok()
        } else {
            None
        };
        match nearby {
            Some(iterations) => stats.iterations = iterations,
            None => {
                if reuse_factor {
                    let a = self.system.take().expect("built above").a;
                    self.build_system(dt, a)?;
                    stats.refactored = true;
                    v.copy_from_slice(&self.velocities);
                }
                let system = self.system.as_ref().expect("built above");
                stats.iterations = system.solver.solve(&system.a, &rhs, &mut v)?;
            }
        }
        if stats.refactored
            && let (Some(c), CorotatedSystem::Lagged { max_drift }) = (&corotated, self.settings.corotated)
        {
            // A lagged step compares its rotations with the new factor's.
            let most_half_sine = self.lag_limits(dt, max_drift);
            let system = self.system.as_mut().expect("built above");
            system.rotations.clone_from(&c.rotations);
            system.most_half_sine = most_half_sine;
        }
        Ok(Predicted {
            v,
            rotations: corotated.map(|c| c.rotations),
            stats,
            sliding: Vec::new(),
        })
    }

    /// The implicit step's right-hand side `M v + J − Δt (g − f_ext)` with the elastic
    /// term `g` (of `corotated`, for corotational elements), zero on pinned components,
    /// and the norm of its elastic part `Δt g` on the free ones, N·s.
    fn step_rhs(&self, dt: Real, corotated: Option<&Corotated>) -> (Vec<Real>, Real) {
        let n = self.dof_count();
        let mut elastic = vec![0.0; n];
        self.elastic_term(corotated, &mut elastic);
        let mut rhs = vec![0.0; n];
        self.mass_times(&self.velocities, &mut rhs);
        let g = self.settings.gravity;
        let mut elastic_sq = 0.0;
        for i in 0..n {
            let f_ext = self.forces[i] + self.node_mass[i / 3] * g[i % 3];
            rhs[i] += self.impulses[i] - dt * (elastic[i] - f_ext);
            if self.pinned[i] {
                rhs[i] = 0.0;
            } else {
                elastic_sq += elastic[i] * elastic[i];
            }
        }
        (rhs, dt * elastic_sq.sqrt())
    }

    /// The step's solution when the body moves as a rigid whole under gravity alone
    /// (falling or flying undeformed): `v + Δt g` on every free degree of freedom,
    /// taken when its error is at most [`FREE_FLIGHT_TOLERANCE`] of its speed. With
    /// `r = b − A v` its residual (`apply(x, y)` sets `y = A x`), the error `A⁻¹ r`
    /// has `‖A⁻¹ r‖_M ≤ ‖r‖_{M⁻¹}` since `A ≥ M` (the mass matrix; lumped masses
    /// bound a consistent one's inverse within a factor 5), which is what is held to
    /// the tolerance of `‖v‖_M`. Tried only while the elastic forces (`elastic`,
    /// `Δt` times their norm) are within the tolerance of the right-hand side: a
    /// deforming body pays nothing for it.
    ///
    /// Never on a mesh fracture made ([`TetMesh::is_fractured`]): the bound
    /// is mass-weighted, and a virtual node copy holding a sliver of material has
    /// next to no mass, so its velocity could stray far from the solve's (a node of
    /// the mesher's scaffolding, whose elements keep 1/70 of their volume's material
    /// at least, sees about √70 ≈ 8 times the mass-weighted error). Taken on the
    /// blasted heap's shards (`bench scatter`), the shortcut left more pieces strained
    /// and awake in FEM on five seeds out of five.
    fn free_flight(
        &self,
        dt: Real,
        rhs: &[Real],
        elastic: Real,
        apply: impl Fn(&[Real], &mut [Real]),
    ) -> Option<Vec<Real>> {
        if !self.settings.free_flight || self.mesh.is_fractured() {
            return None;
        }
        let b_norm = rhs.iter().map(|b| b * b).sum::<Real>().sqrt();
        if b_norm.is_nan() || b_norm <= 0.0 || elastic > FREE_FLIGHT_TOLERANCE * b_norm {
            return None;
        }
        let g = self.settings.gravity;
        let guess: Vec<Real> = (0..rhs.len())
            .map(|i| {
                if self.pinned[i] {
                    0.0
                } else {
                    self.velocities[i] + dt * g[i % 3]
                }
            })
            .collect();
        let mut r = vec![0.0; rhs.len()];
        apply(&guess, &mut r);
        let (mut error, mut speed) = (0.0, 0.0);
        for i in 0..rhs.len() {
            let m = self.node_mass[i / 3];
            if m > 0.0 {
                error += (rhs[i] - r[i]).powi(2) / m;
                speed += m * guess[i] * guess[i];
            }
        }
        let bound = match self.settings.mass {
            MassModel::Lumped => 1.0,
            MassModel::Consistent => 5.0,
        };
        (error * bound <= FREE_FLIGHT_TOLERANCE.powi(2) * speed).then_some(guess)
    }

    /// Per element, the sine of half the largest rotation away from the factor's a
    /// lagged step at `dt` takes: `max_drift`, or less where the element is stiff
    /// against its mass at this step. A lagged matrix misplaces about `2 θ` of each
    /// element's implicit stiffness `c_K k_e` (`c_K = Δt² + Δt β`, `k_e` its largest
    /// stiffness per node, about `(λ + 2μ) V Σ|∇N_a|²`) into directions the factor
    /// holds only by the node's mass share `m_e = ρ V / 4`; the step stays a
    /// contraction while that is a fraction `LAG_STABILITY` of it, so
    /// `θ ≤ LAG_STABILITY m_e / (2 c_K k_e)`: the squared Courant number `(c Δt / h)²`
    /// sets how far a stiff body may turn from its factor (glass at 1/60 s: about
    /// 10⁻⁹ rad, so only a body moving as a whole keeps a lagged matrix).
    fn lag_limits(&self, dt: Real, max_drift: Real) -> Vec<Real> {
        let ck = match self.material.damping {
            Damping::Rayleigh { beta, .. } => dt * dt + dt * beta,
            _ => dt * dt,
        };
        let modulus = self.material.lambda() + 2.0 * self.material.mu();
        let rho = self.material.density;
        self.shapes
            .iter()
            .map(|shape| {
                let gradients: Real = shape.grads.iter().map(|g| g.norm_squared()).sum();
                let stable = LAG_STABILITY * rho / (4.0 * 2.0 * ck * modulus * gradients).max(Real::MIN_POSITIVE);
                // The rotation between two is a turn by θ about an axis: its
                // quaternion's vector part has length sin(θ/2).
                (0.5 * max_drift.min(stable).clamp(0.0, std::f64::consts::PI)).sin()
            })
            .collect()
    }

    /// Whether every element's rotation in `rotations` is as near the one the kept
    /// factor was assembled with, turned with the body since, as a lagged step takes
    /// ([`CorotatedSystem::Lagged`], [`Self::lag_limits`]).
    fn within_drift(&self, rotations: &[UnitQuaternion<Real>]) -> bool {
        let Some(system) = self.system.as_ref().filter(|s| s.rotations.len() == rotations.len()) else {
            return false;
        };
        system
            .rotations
            .iter()
            .zip(rotations)
            .zip(&system.most_half_sine)
            .all(|((f, r), most)| (system.turned * f).rotation_to(r).imag().norm() <= *most)
    }

    /// The second half of a step: takes `predicted`'s velocities (adjusted by
    /// contact) and moves the nodes by them. Fails, changing nothing, when they are
    /// not finite.
    pub(crate) fn commit(&mut self, dt: Real, predicted: Predicted) -> Result<StepStats, StepError> {
        let Predicted {
            v,
            rotations,
            stats,
            sliding,
        } = predicted;
        let (p, v, turn) = match self.settings.model {
            ElementModel::Corotational if !self.has_pinned_nodes() => self.rotated_update(dt, v),
            _ => (
                self.positions.iter().zip(&v).map(|(p, v)| p + dt * v).collect(),
                v,
                UnitQuaternion::identity(),
            ),
        };
        if !v.iter().chain(&p).all(|x| x.is_finite()) {
            return Err(StepError::NonFinite);
        }
        self.velocities = v;
        self.positions = p;
        self.current.take();
        if let Some(rot) = rotations {
            // The elements turned with the body (and away from the factor): the next
            // step's rotation extraction starts from there.
            self.rotations = rot;
            self.turn_frames(&turn);
        }
        self.forces.iter_mut().for_each(|f| *f = 0.0);
        self.impulses.iter_mut().for_each(|f| *f = 0.0);
        self.time += dt;
        self.sliding = sliding.into_iter().collect();
        Ok(stats)
    }

    /// Positions after a step with velocities `v`: the linear step taken in the frame
    /// that turns with the body's angular velocity, then turned by its exact rotation
    /// (see the module docs); velocities relative to the centre of mass turn with it.
    /// Linear momentum and kinetic energy are kept.
    fn rotated_update(&self, dt: Real, mut v: Vec<Real>) -> (Vec<Real>, Vec<Real>, UnitQuaternion<Real>) {
        let n = self.node_count();
        let mass = self.total_mass();
        let linear = |p: &[Real], v: &[Real]| p.iter().zip(v).map(|(p, v)| p + dt * v).collect();
        if mass <= 0.0 {
            return (linear(&self.positions, &v), v, UnitQuaternion::identity());
        }
        let center = self.center_of_mass();
        let (mut momentum, mut angular) = (Vec3::zeros(), Vec3::zeros());
        for i in 0..n {
            let m = self.node_mass[i];
            let vi = vec3(&v, i);
            momentum += vi * m;
            angular += (vec3(&self.positions, i) - center).cross(&vi) * m;
        }
        let velocity = momentum / mass;
        let Some(inverse) = self.inertia().try_inverse() else {
            return (linear(&self.positions, &v), v, UnitQuaternion::identity());
        };
        let omega = inverse * angular;
        // Beyond this the step does not resolve the turn (a kick that bends the body
        // reads as a fast spin): the linear update, which damps it, is the safer.
        if omega.norm() * dt > MAX_TURN {
            return (linear(&self.positions, &v), v, UnitQuaternion::identity());
        }
        let turn = UnitQuaternion::new(omega * dt);
        let moved = center + velocity * dt;
        let mut p = vec![0.0; 3 * n];
        for i in 0..n {
            let r = vec3(&self.positions, i) - center;
            // The linear step in the frame turning with the body, then turned.
            let relative = vec3(&v, i) - velocity;
            let deformation = relative - omega.cross(&r);
            let at = moved + turn * (r + deformation * dt);
            let vel = velocity + turn * relative;
            p[3 * i..3 * i + 3].copy_from_slice(at.as_slice());
            v[3 * i..3 * i + 3].copy_from_slice(vel.as_slice());
        }
        (p, v, turn)
    }

    fn step_inner(&mut self, dt: Real) -> Result<StepStats, StepError> {
        let predicted = self.predict(dt)?;
        self.commit(dt, predicted)
    }

    /// Which factor [`Self::inverse_columns`] applies, while it stays the same: `None`
    /// when its result depends on more than the factor (the CG solver works on the
    /// step's matrix).
    pub(crate) fn factor_key(&self) -> Option<u64> {
        (self.settings.solver == LinearSolver::Direct && self.system.is_some()).then_some(self.factor_generation)
    }

    /// The kept part of the contacts' Delassus operator (see `contact::solve`).
    pub(crate) fn delassus_cache(&self) -> &std::sync::Mutex<crate::sim::contact::DelassusCache> {
        &self.delassus
    }

    /// The inverse of the step's system applied to `columns` column-major
    /// right-hand sides in `x` (the factor applied in the frame the body has turned
    /// to since it was made).
    pub(crate) fn inverse_columns(&self, x: &mut [Real], columns: usize) {
        let system = self.system.as_ref().expect("the step built its system");
        system.inverse_turned(x, columns);
    }

    /// The factor's own inverse, unturned, applied like [`Self::inverse_columns`]:
    /// what stays the same while [`Self::factor_key`] does (the contacts' kept
    /// Delassus blocks are kept in this frame and turned by [`Self::factor_turn`]).
    pub(crate) fn factor_inverse_columns(&self, x: &mut [Real], columns: usize) {
        let system = self.system.as_ref().expect("the step built its system");
        system.solver.inverse_columns(&system.a, x, columns);
    }

    /// How far the body has turned since its factor was made (`None`: not at all),
    /// so that [`Self::inverse_columns`] is `G A⁻¹ Gᵀ` with `G` this on every node.
    pub(crate) fn factor_turn(&self) -> Option<Mat3> {
        self.system
            .as_ref()
            .filter(|s| s.turned != UnitQuaternion::identity())
            .map(|s| s.turned.to_rotation_matrix().into_inner())
    }

    /// Where a node is, m.
    pub(crate) fn node_position(&self, node: usize) -> Vec3 {
        vec3(&self.positions, node)
    }

    /// The stress an impact causes at its own time scale. At a game's time step the
    /// implicit step spreads a collision over the whole step, and a stiff body never
    /// feels the stress of the real impact, which lasts about the time an elastic wave
    /// takes to cross the body and back (2L/c for a bar striking a wall). This
    /// delivers the step's contact `impulses` (node, N·s) in one implicit step of that
    /// `duration` (s) from rest, `(M + τ C + τ² K) w = J`, and takes the stress of its
    /// displacement `τ w`; until the next step [`Self::element_stress`] (and so the
    /// fracture criterion) includes it. One extra factorisation of the system at `τ`.
    pub fn analyse_impact(&mut self, impulses: &[(usize, Vec3)], duration: Real) -> Result<(), StepError> {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(StepError::InvalidTimeStep(duration));
        }
        if self.stiffness_stale {
            // Lagged steps assembled nothing: the impact sees the current rotations.
            self.stiffness = self.corotated_stiffness(&self.rotations);
            self.stiffness_stale = false;
        }
        let a = self.system_matrix(duration);
        self.ensure_symbolic()?;
        let solver = SystemSolver::new(&a, self.settings.solver, self.symbolic.as_ref())?;
        let mut rhs = vec![0.0; self.dof_count()];
        for (node, j) in impulses {
            for d in 0..3 {
                if !self.pinned[3 * node + d] {
                    rhs[3 * node + d] += j[d];
                }
            }
        }
        let mut w = vec![0.0; rhs.len()];
        solver.solve(&a, &rhs, &mut w)?;
        let (lambda, mu) = (self.material.lambda(), self.material.mu());
        let stress = (0..self.mesh.tet_count())
            .map(|e| {
                let t = self.mesh.tets()[e];
                let r = match self.settings.model {
                    ElementModel::Linear => Mat3::identity(),
                    ElementModel::Corotational => self.rotations[e].to_rotation_matrix().into_inner(),
                };
                let mut grad_u = Mat3::zeros();
                for k in 0..4 {
                    grad_u += vec3(&w, t[k] as usize) * duration * (r * self.shapes[e].grads[k]).transpose();
                }
                let eps = (grad_u + grad_u.transpose()) * 0.5;
                Mat3::identity() * (lambda * eps.trace()) + eps * (2.0 * mu)
            })
            .collect();
        self.impact = Some(stress);
        Ok(())
    }

    /// How long an impact along `direction` lasts in this body, s: the time a bar
    /// wave (c = √(E/ρ)) takes to cross the body's extent along it and back, 2L/c.
    pub fn impact_duration(&self, direction: &Vec3) -> Real {
        let n = direction.try_normalize(1e-300).unwrap_or_else(Vec3::y);
        let (lo, hi) = (0..self.node_count())
            .map(|i| self.position(i).dot(&n))
            .fold((Real::INFINITY, Real::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
        let c = (self.material.youngs_modulus / self.material.density).sqrt();
        2.0 * (hi - lo).max(0.0) / c
    }

    /// After a step: when its contact `impulses` (node, N·s) would change the body's
    /// speed by more than `threshold` m/s (an impact, not a resting contact), the
    /// impact's stress ([`Self::analyse_impact`]) at `duration` or, if `None`, at
    /// [`Self::impact_duration`] along the impulses. Returns whether it analysed.
    pub(crate) fn impact_after_contact(
        &mut self,
        impulses: &[(usize, Vec3)],
        threshold: Real,
        duration: Option<Real>,
    ) -> Result<bool, StepError> {
        let net: Vec3 = impulses.iter().map(|(_, j)| j).sum();
        let size: Real = impulses.iter().map(|(_, j)| j.norm()).sum();
        if size <= threshold * self.total_mass() {
            return Ok(false);
        }
        let duration = duration.unwrap_or_else(|| self.impact_duration(&net));
        self.analyse_impact(impulses, duration)?;
        Ok(true)
    }

    /// A node's sliding direction in the previous step, if it slid.
    pub(crate) fn sliding_direction(&self, node: usize) -> Option<Vec3> {
        self.sliding.get(&node).copied()
    }

    /// Finds the contacts of the surface's motion under `v` (the unconstrained
    /// solution) and adds them to `out` as constraints of body `index` of a solve
    /// (see [`crate::sim::contact`]); returns the report's counts.
    pub(crate) fn gather_contacts(
        &self,
        index: usize,
        dt: Real,
        v: &[Real],
        query: &mut dyn ContactQuery,
        cs: &ContactSettings,
        out: &mut Gathered,
    ) -> ContactReport {
        let mut report = ContactReport::default();
        let samples = self.contact_samples(cs.edge_points);
        let margin = Vec3::repeat(cs.margin);
        // Every sample of a convex set lies in the box of its nodes' motion: asked
        // about that box, the query need not be asked again about the samples' own
        // (its candidates near the larger box include those near the smaller), and
        // with nothing near it no sample is placed.
        let node_box = samples.convex && !samples.points.is_empty();
        if node_box {
            let (mut lo, mut hi) = (Vec3::repeat(Real::INFINITY), Vec3::repeat(Real::NEG_INFINITY));
            for &n in &samples.nodes {
                let f = vec3(&self.positions, n as usize);
                let t = f + vec3(v, n as usize) * dt;
                lo = lo.inf(&f).inf(&t);
                hi = hi.sup(&f).sup(&t);
            }
            if !query.begin(&(lo - margin), &(hi + margin)) {
                return report;
            }
        }
        let points = &samples.points;
        let at = |flat: &[Real], point: usize| -> Vec3 {
            let (t, w) = &points[point];
            (0..SAMPLE_NODES).map(|k| vec3(flat, t[k] as usize) * w[k]).sum()
        };
        let count = points.len();
        let (mut from, mut to) = (Vec::with_capacity(count), Vec::with_capacity(count));
        let (mut lo, mut hi) = (Vec3::repeat(Real::INFINITY), Vec3::repeat(Real::NEG_INFINITY));
        for point in 0..count {
            let f = at(&self.positions, point);
            let t = f + at(v, point) * dt;
            lo = lo.inf(&f).inf(&t);
            hi = hi.sup(&f).sup(&t);
            from.push(f);
            to.push(t);
        }
        if count == 0 || (!node_box && !query.begin(&(lo - margin), &(hi + margin))) {
            return report;
        }
        let mut slot = rustc_hash::FxHashMap::<(usize, usize), usize>::default();
        let mut found = Vec::new();
        for vtx in 0..count {
            found.clear();
            query.query(&from[vtx], &to[vtx], cs.margin, &mut found);
            if found.is_empty() {
                continue;
            }
            let v0 = at(&self.velocities, vtx);
            let (t, w) = points[vtx];
            for cp in &found {
                report.contacts += 1;
                report.max_penetration = report.max_penetration.max(-cp.gap);
                let o = out.other(cp);
                let mu = 0.5 * (cs.friction + cp.friction);
                let e = 0.5 * (cs.restitution + cp.restitution);
                let approach = cp.normal.dot(&(v0 - cp.velocity));
                let closing = contact::closing_target(cp.gap, dt, cs.max_push_speed);
                let bounce = if e > 0.0 && approach < -cs.bounce_threshold && cp.gap + dt * approach <= cs.margin {
                    -e * approach
                } else {
                    Real::NEG_INFINITY
                };
                let target = closing.max(bounce);
                let partner = cp.partner.map(|p| contact::Partner {
                    body: p.body,
                    nodes: p.nodes,
                    weights: p.weights,
                    len: p.len,
                });
                // The point is a convex combination of nodes: holding each of them
                // to the bound holds the point to it.
                for k in 0..SAMPLE_NODES {
                    let node = t[k] as usize;
                    if w[k] <= 1e-9 || self.pinned[3 * node] {
                        continue;
                    }
                    let c = NodeConstraint {
                        body: index,
                        node,
                        normal: cp.normal,
                        target,
                        velocity: cp.velocity,
                        at: None,
                        other: o,
                        partner,
                        mu_static: mu,
                        mu_kinetic: mu * cs.kinetic_ratio,
                    };
                    contact::keep_tightest(&mut slot, &mut out.constraints, (node, o), c);
                }
            }
        }
        report
    }

    /// Steps with `dt` until the fastest node moves less than `tolerance` m in a step
    /// (static equilibrium under the current loads, which are then kept applied) or
    /// `max_steps` pass; returns the steps taken. Forces set with `apply_force*` are
    /// held constant throughout.
    pub fn settle(&mut self, dt: Real, tolerance: Real, max_steps: usize) -> Result<usize, StepError> {
        let held = self.forces.clone();
        for s in 1..=max_steps {
            self.forces.copy_from_slice(&held);
            self.step(dt)?;
            let vmax = self.velocities.iter().fold(0.0, |m: Real, v| m.max(v.abs()));
            if vmax * dt < tolerance {
                return Ok(s);
            }
        }
        Ok(max_steps)
    }

    /// `y = M x`; the lumped mass is diagonal, so skip the sparse product.
    fn mass_times(&self, x: &[Real], y: &mut [Real]) {
        match &self.mass {
            None => {
                for (i, (y, x)) in y.iter_mut().zip(x).enumerate() {
                    *y = self.node_mass[i / 3] * x;
                }
            }
            Some(mass) => mass.mul_vec(x, y),
        }
    }

    /// Kinetic energy ½ vᵀ M v, J.
    pub fn kinetic_energy(&self) -> Real {
        let mut mv = vec![0.0; self.dof_count()];
        self.mass_times(&self.velocities, &mut mv);
        0.5 * mv.iter().zip(&self.velocities).map(|(a, b)| a * b).sum::<Real>()
    }

    /// Elastic (strain) energy of the current configuration, J: `½ uᵀ K u` for linear
    /// elements, the sum of corotated element energies for corotational ones.
    pub fn elastic_energy(&self) -> Real {
        match self.settings.model {
            ElementModel::Linear => {
                let u = self.displacements_less_rigid();
                self.stiffness.half_quadratic_form(&u)
            }
            ElementModel::Corotational => {
                let (lambda, mu) = (self.material.lambda(), self.material.mu());
                let mut energy = 0.0;
                for (e, sigma) in self.corotated().stresses.iter().enumerate() {
                    let sigma = *sigma;
                    // ½ V σ : ε with ε = (σ − λ tr ε I)/(2μ): use ε from σ directly.
                    let tr = sigma.trace() / (3.0 * lambda + 2.0 * mu);
                    let eps = (sigma - Mat3::identity() * (lambda * tr)) / (2.0 * mu);
                    energy += 0.5 * self.shapes[e].volume * sigma.component_mul(&eps).sum();
                }
                energy
            }
        }
    }

    /// Gravitational potential energy `−Σ m_i g · p_i`, J (zero at the origin).
    pub fn gravitational_energy(&self) -> Real {
        (0..self.node_count())
            .map(|i| -self.node_mass[i] * self.settings.gravity.dot(&self.position(i)))
            .sum()
    }

    /// Kinetic + elastic + gravitational energy, J.
    pub fn total_energy(&self) -> Real {
        self.kinetic_energy() + self.elastic_energy() + self.gravitational_energy()
    }

    /// Elastic forces on every node at the current configuration, N (`−g`).
    pub fn elastic_forces(&self) -> Vec<Vec3> {
        let mut g = vec![0.0; self.dof_count()];
        self.elastic_term(None, &mut g);
        (0..self.node_count()).map(|i| -vec3(&g, i)).collect()
    }

    /// Cauchy stress of element `e`, Pa (world frame; corotated for corotational
    /// elements). Constant over a linear element (eq. 15).
    pub fn element_stress(&self, e: usize) -> Mat3 {
        let impact = self.impact.as_ref().map_or(Mat3::zeros(), |s| s[e]);
        let own = match self.settings.model {
            ElementModel::Linear => self.linear_stress(e, self.material.lambda(), self.material.mu()),
            ElementModel::Corotational => self.corotated().stresses[e],
        };
        own + impact
    }

    /// Every element's [`Body::element_stress`], Pa, in element order, handed to
    /// `f`: the same values, with the Lamé parameters found once rather than per
    /// element (the fracture criterion asks this of every element every step).
    pub(crate) fn for_each_element_stress(&self, mut f: impl FnMut(Mat3)) {
        let n = self.mesh.tet_count();
        let impact = |e: usize| self.impact.as_ref().map_or(Mat3::zeros(), |s| s[e]);
        match self.settings.model {
            ElementModel::Linear => {
                let (lambda, mu) = (self.material.lambda(), self.material.mu());
                (0..n).for_each(|e| f(self.linear_stress(e, lambda, mu) + impact(e)));
            }
            ElementModel::Corotational => {
                let stresses = &self.corotated().stresses;
                (0..n).for_each(|e| f(stresses[e] + impact(e)));
            }
        }
    }

    /// The linear element `e`'s stress: `corotated_stress` with R = I, without the
    /// products by it.
    #[inline]
    fn linear_stress(&self, e: usize, lambda: Real, mu: Real) -> Mat3 {
        let mut grad_u = Mat3::zeros();
        for (a, &i) in self.mesh.tets()[e].iter().enumerate() {
            let i = i as usize;
            grad_u += (vec3(&self.positions, i) - vec3(&self.rest, i)) * self.shapes[e].grads[a].transpose();
        }
        let eps = (grad_u + grad_u.transpose()) * 0.5;
        Mat3::identity() * (lambda * eps.trace()) + eps * (2.0 * mu)
    }

    /// Largest principal stress τ_max of element `e`, Pa, and its direction n_max
    /// (paper §1.4): the quantities fracture compares with `d_max`.
    pub fn principal_stress(&self, e: usize) -> (Real, Vec3) {
        principal_stress(&self.element_stress(e))
    }

    /// Current positions of the embedded surface's vertices, m.
    pub fn surface_positions(&self) -> Vec<Vec3> {
        self.at_surface(&self.positions)
    }

    /// The velocities of the embedded surface's vertices, m/s (in the order of
    /// [`Self::surface_positions`]).
    pub fn surface_velocities(&self) -> Vec<Vec3> {
        self.at_surface(&self.velocities)
    }

    /// A nodal field (flat, 3 per node) interpolated at the surface's vertices.
    fn at_surface(&self, flat: &[Real]) -> Vec<Vec3> {
        let s = self.mesh.surface();
        s.vertex_tet
            .iter()
            .zip(&s.vertex_bary)
            .map(|(&e, w)| {
                let t = self.mesh.tets()[e as usize];
                (0..4).map(|k| vec3(flat, t[k] as usize) * w[k]).sum()
            })
            .collect()
    }

    /// The inertia tensor about the centre of mass from the nodes' masses where they
    /// are now, kg·m².
    pub fn inertia(&self) -> Mat3 {
        let center = self.center_of_mass();
        (0..self.node_count())
            .map(|i| {
                let r = self.position(i) - center;
                (Mat3::identity() * r.norm_squared() - r * r.transpose()) * self.node_mass[i]
            })
            .sum()
    }

    /// Per surface vertex, the nodes it is a convex combination of and their
    /// weights (in the order of [`Self::surface_positions`]).
    pub fn surface_elements(&self) -> Vec<([u32; 4], [Real; 4])> {
        (0..self.mesh.surface().vertex_count())
            .map(|i| self.contact_element(i))
            .collect()
    }

    /// Where the body touches things: the embedded surface's vertices or, for a body
    /// without surface triangles (a shard of material no surface reaches, so it cannot
    /// fall through the world), its nodes, m.
    pub fn contact_points(&self) -> Vec<Vec3> {
        if self.mesh.surface().vertex_count() == 0 {
            self.positions()
        } else {
            self.surface_positions()
        }
    }

    /// Where contact is tested, as convex combinations of nodes: the contact points
    /// ([`Self::contact_points`]) and, with `edges`, the midpoint of every surface
    /// edge (an edge cutting into another body's face between its vertices is seen).
    /// Made once per body (its surface never changes).
    fn contact_samples(&self, edges: bool) -> &Samples {
        self.samples[edges as usize].get_or_init(|| {
            let points = self.sample_points(edges);
            let mut nodes: Vec<u32> = points
                .iter()
                .flat_map(|(t, w)| t.iter().zip(w).filter(|(_, w)| **w != 0.0).map(|(n, _)| *n))
                .collect();
            nodes.sort_unstable();
            nodes.dedup();
            let convex = points.iter().all(|(_, w)| w.iter().all(|w| *w >= 0.0));
            Samples { points, nodes, convex }
        })
    }

    fn sample_points(&self, edges: bool) -> Vec<([u32; SAMPLE_NODES], [Real; SAMPLE_NODES])> {
        let pad = |(t, w): ([u32; 4], [Real; 4])| {
            let (mut nodes, mut weights) = ([t[0]; SAMPLE_NODES], [0.0; SAMPLE_NODES]);
            nodes[..4].copy_from_slice(&t);
            weights[..4].copy_from_slice(&w);
            (nodes, weights)
        };
        let mut out: Vec<_> = (0..self.contact_point_count())
            .map(|i| pad(self.contact_element(i)))
            .collect();
        let surface = self.mesh.surface();
        if edges && surface.vertex_count() > 0 {
            let all = self.surface_edges.get_or_init(|| {
                let mut seen = rustc_hash::FxHashSet::<(u32, u32)>::default();
                surface
                    .triangles
                    .iter()
                    .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
                    .filter(|&(a, b)| seen.insert((a.min(b), a.max(b))))
                    .collect()
            });
            for &(a, b) in all {
                let ((ta, wa), (tb, wb)) = (self.contact_element(a as usize), self.contact_element(b as usize));
                let (mut nodes, mut weights) = ([0; SAMPLE_NODES], [0.0; SAMPLE_NODES]);
                for k in 0..4 {
                    (nodes[k], weights[k]) = (ta[k], 0.5 * wa[k]);
                    (nodes[4 + k], weights[4 + k]) = (tb[k], 0.5 * wb[k]);
                }
                out.push((nodes, weights));
            }
        }
        out
    }

    fn contact_point_count(&self) -> usize {
        match self.mesh.surface().vertex_count() {
            0 => self.node_count(),
            n => n,
        }
    }

    /// The nodes a contact point (see [`Self::contact_points`]) is a convex
    /// combination of, and its weights.
    fn contact_element(&self, i: usize) -> ([u32; 4], [Real; 4]) {
        let surface = self.mesh.surface();
        if surface.vertex_count() == 0 {
            ([i as u32; 4], [1.0, 0.0, 0.0, 0.0])
        } else {
            (self.mesh.tets()[surface.vertex_tet[i] as usize], surface.vertex_bary[i])
        }
    }

    /// Applies each `(point, impulse)` (m, N·s) for the next step: to the nodes of
    /// the element holding the surface vertex nearest to the point, by that vertex's
    /// barycentric weights times the nodes' masses (to the nearest node for a body
    /// without surface triangles); pinned nodes take none. Returns how many found a node to take them.
    pub fn apply_impulses_at(&mut self, impulses: &[(Vec3, Vec3)]) -> usize {
        let points = self.contact_points();
        let mut taken = 0;
        for (point, impulse) in impulses {
            let Some(v) = (0..points.len()).min_by(|&a, &b| {
                (points[a] - point)
                    .norm_squared()
                    .total_cmp(&(points[b] - point).norm_squared())
            }) else {
                return 0;
            };
            let (tet, w) = self.contact_element(v);
            // Shares by barycentric weight times node mass: every node of the element
            // changes speed alike (a nearly void node of a cut element, light and
            // barely held, would otherwise be launched by its share).
            let share = |k: usize| {
                let node = tet[k] as usize;
                if self.pinned[3 * node] {
                    0.0
                } else {
                    w[k].max(0.0) * self.node_mass[node]
                }
            };
            let total: Real = (0..4).map(share).sum();
            if total <= 0.0 {
                continue;
            }
            for k in 0..4 {
                let node = tet[k] as usize;
                let part = share(k) / total;
                for d in 0..3 {
                    self.impulses[3 * node + d] += impulse[d] * part;
                }
            }
            taken += 1;
        }
        taken
    }

    /// The volume the deformed surface encloses, m³, if it is closed and consistently
    /// oriented (see [`crate::sim::EmbeddedSurface::enclosed_volume`]).
    pub fn enclosed_volume(&self) -> Result<Real, crate::sim::mesh::OpenEdge> {
        self.mesh.surface().enclosed_volume(&self.surface_positions())
    }

    /// The assembled stiffness matrix (for corotational elements the corotated one of
    /// the last step that assembled it: a [`CorotatedSystem::Lagged`] step does not).
    pub fn stiffness(&self) -> &SymMatrix {
        &self.stiffness
    }

    /// The nodes in the elimination order of the direct solver's factor (`None` before
    /// its analysis, in the first step or before, or with CG).
    pub fn elimination_order(&self) -> Option<&[u32]> {
        self.symbolic.as_ref().and(self.node_order.as_deref())
    }

    /// Stored entries of the current Cholesky factor (0 before the first step or with
    /// CG); 8 bytes each.
    pub fn factor_nnz(&self) -> usize {
        self.system.as_ref().map_or(0, |s| s.solver.factor_nnz())
    }

    /// The assembled mass matrix (the lumped one is made on the pattern when asked
    /// for: the body keeps only its diagonal, [`Body::node_mass`]).
    pub fn mass_matrix(&self) -> std::borrow::Cow<'_, SymMatrix> {
        match &self.mass {
            Some(mass) => std::borrow::Cow::Borrowed(mass),
            None => {
                let mut mass = SymMatrix::zeros(self.pattern.clone());
                for (j, &m) in self.node_mass.iter().enumerate() {
                    let slot = self
                        .pattern
                        .block_slot(j as u32, j as u32)
                        .expect("a node is its own neighbour");
                    mass.add_block(j as u32, slot, &(Mat3::identity() * m));
                }
                std::borrow::Cow::Owned(mass)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A free 0.4 m × 0.2 m × 0.1 m glass block (corotational, no gravity; the exact
    /// system, which assembles the step's matrix that these tests factor afresh).
    fn glass_block() -> Body {
        let settings = BodySettings {
            model: ElementModel::Corotational,
            gravity: Vec3::zeros(),
            corotated: CorotatedSystem::Exact,
            ..Default::default()
        };
        let mesh =
            crate::sim::mesh::box_lattice(Vec3::new(-0.2, -0.1, -0.05), Vec3::new(0.2, 0.1, 0.05), [4, 2, 1]).unwrap();
        Body::new(mesh, ElasticMaterial::new(70e9, 0.22, 2500.0), settings).unwrap()
    }

    /// The kept factor, applied in the frame the body has turned to, is the turned
    /// body's inverse: after a stiff block spins through 3 rad on one factor, its
    /// `inverse_columns` matches a fresh factorisation of the step's matrix, where
    /// the factor applied unturned is off by the order of the response itself.
    #[test]
    fn a_kept_factor_applied_in_the_turned_frame_inverts_the_turned_body() {
        let mut body = glass_block();
        let omega = Vec3::new(0.3, 1.0, 0.2).normalize() * 3.0;
        body.set_velocities(|_, x| omega.cross(x));
        let mut refactors = 0;
        for _ in 0..60 {
            refactors += body.step(1.0 / 60.0).unwrap().refactored as usize;
        }
        let predicted = body.predict(1.0 / 60.0).unwrap();
        assert!(
            !predicted.stats.refactored && refactors == 1,
            "one factor for the whole spin"
        );
        let system = body.system.as_ref().unwrap();
        let fresh = SystemSolver::new(&system.a, LinearSolver::Direct, body.symbolic.as_ref()).unwrap();
        let n = body.dof_count();
        // A unit impulse along x at one corner node.
        let mut unit = vec![0.0; n];
        unit[0] = 1.0;
        let mut exact = unit.clone();
        fresh.inverse_columns(&system.a, &mut exact, 1);
        let (mut turned, mut unturned) = (unit.clone(), unit);
        body.inverse_columns(&mut turned, 1);
        body.factor_inverse_columns(&mut unturned, 1);
        let error = |x: &[Real]| {
            let d: Real = x.iter().zip(&exact).map(|(a, b)| (a - b).powi(2)).sum();
            (d / exact.iter().map(|b| b * b).sum::<Real>()).sqrt()
        };
        let (e_turned, e_unturned) = (error(&turned), error(&unturned));
        eprintln!("relative error against a fresh factor: turned {e_turned:.2e}, unturned {e_unturned:.2e}");
        assert!(e_turned < 1e-3, "turned factor: relative error {e_turned:e}");
        assert!(e_unturned > 0.1, "unturned factor: relative error {e_unturned:e}");
    }

    /// A body moved rigidly (a rigid fragment woken back into FEM where rapier put
    /// it) keeps its factor and steps unstrained: placed by `place_rigidly` half a
    /// turn away, its next step finds no elastic energy and does not refactor (moved
    /// by `set_positions`, it is refactored; its rotation search still finds the
    /// turn from half a turn away: ~1e-17 J).
    #[test]
    fn a_body_placed_rigidly_keeps_its_factor_and_steps_unstrained() {
        let make = || {
            let mut b = glass_block();
            b.step(1.0 / 60.0).unwrap();
            b
        };
        let turn = UnitQuaternion::from_axis_angle(&Vec3::x_axis(), std::f64::consts::PI - 1e-3);
        let (from, to) = (Vec3::zeros(), Vec3::new(1.0, 2.0, 3.0));
        let mut placed = make();
        placed.place_rigidly(&turn, from, to);
        let stats = placed.step(1.0 / 60.0).unwrap();
        let mut moved = make();
        let at: Vec<Vec3> = moved.positions().iter().map(|p| turn * (p - from) + to).collect();
        moved.set_positions(|i, _| at[i]);
        let old_stats = moved.step(1.0 / 60.0).unwrap();
        let (e, e_old) = (placed.elastic_energy(), moved.elastic_energy());
        eprintln!(
            "after a half-turn placement: elastic energy {e:.2e} J (set_positions alone: {e_old:.2e} J), refactored {} ({}), {} iterations ({})",
            stats.refactored, old_stats.refactored, stats.iterations, old_stats.iterations
        );
        assert!(e < 1e-9, "placed rigidly: {e:e} J");
        assert!(!stats.refactored, "the factor turns with the body");
    }
}
