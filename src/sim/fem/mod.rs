//! Linear finite elements on tetrahedra (paper §1.3): element stiffness, global sparse
//! assembly, mass, corotation, and the linear solvers implicit Euler needs.

mod corotation;
mod element;
mod ordering;
mod solver;
mod sparse;

pub use corotation::extract_rotation;
pub use element::{
    ElementShape, elasticity_matrix, element_stiffness, element_stiffness_block, principal_stress, strain_displacement,
    stress_from_strain,
};
pub(crate) use ordering::places;
pub use ordering::{block_fill, dof_permutation, minimum_degree, nested_dissection};
pub(crate) use solver::pcg;
pub use solver::{Analysis, FillOrdering, LinearSolver, SolveError, SymbolicFactor, SystemSolver, analyse};
pub use sparse::{BlockPattern, SymMatrix};

/// How element forces are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ElementModel {
    /// Linear elasticity, `f = K (p − x)` (paper eq. 19). One factorisation for the
    /// whole run; exact for small deformations, but a rotated element feels a spurious
    /// force (it grows with the rotation angle; 90° is a strain of order 1).
    #[default]
    Linear,
    /// Corotational (stiffness warping, Müller et al. 2002): each element's rotation R
    /// is extracted from its deformation and `f_e = R K_e (Rᵀ p − x)`; rigid rotations
    /// cost no energy. The system matrix changes every step: with the direct solver,
    /// an earlier step's factor preconditions CG on it (relative residual 1e-8) and is
    /// refactored when that takes more than eight iterations.
    Corotational,
}

/// How mass is distributed to the nodes (paper eq. 9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MassModel {
    /// Each node gets a quarter of every adjacent element's mass: diagonal, cheap,
    /// slightly lowers frequencies.
    #[default]
    Lumped,
    /// The consistent mass `M_ab = ρ V (1 + δ_ab) / 20 · I`: same sparsity as K, more
    /// accurate frequencies (slightly high).
    Consistent,
}
