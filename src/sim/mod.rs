//! The simulation core: meshes, materials, the finite-element solver and bodies.
//!
//! Nothing below this module imports Bevy: it can be stepped, tested and benchmarked
//! on its own. All quantities are SI (metres, kilograms, seconds, pascals) in `f64`.

pub mod body;
pub mod contact;
pub mod fem;
pub mod fracture;
pub mod material;
pub mod mesh;

pub use body::{Body, BodyError, BodySettings, CorotatedSystem, StepError, StepStats};
pub use fem::{ElementModel, LinearSolver, MassModel};
pub use material::{Damping, ElasticMaterial, MaterialError};
pub use mesh::{EmbeddedSurface, MeshError, TetMesh};

/// The solver's scalar. One alias so the precision is stated once.
pub type Real = f64;
/// A 3-vector of [`Real`].
pub type Vec3 = nalgebra::Vector3<Real>;
/// A 3×3 matrix of [`Real`].
pub type Mat3 = nalgebra::Matrix3<Real>;

/// Groups `items` by `key` (each below `keys`) with a counting sort, keeping their
/// order within a key: the items key by key, and where each key's run starts
/// (`keys + 1` offsets). Each run can then be sorted on its own — a vertex's edges,
/// a node's neighbours — which gives the order one sort of all of them would, in
/// time linear in the items but for those small sorts.
pub(crate) fn bucket_by<T: Copy + Default, I: Iterator<Item = T>>(
    keys: usize,
    items: impl Fn() -> I,
    key: impl Fn(&T) -> usize,
) -> (Vec<T>, Vec<usize>) {
    let mut start = vec![0usize; keys + 1];
    for item in items() {
        start[key(&item) + 1] += 1;
    }
    for k in 0..keys {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut out = vec![T::default(); start[keys]];
    for item in items() {
        let slot = &mut fill[key(&item)];
        out[*slot] = item;
        *slot += 1;
    }
    (out, start)
}
