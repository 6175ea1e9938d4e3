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

pub use body::{Body, BodyError, BodySettings, StepError, StepStats};
pub use fem::{ElementModel, LinearSolver, MassModel};
pub use material::{Damping, ElasticMaterial, MaterialError};
pub use mesh::{EmbeddedSurface, MeshError, TetMesh};

/// The solver's scalar. One alias so the precision is stated once.
pub type Real = f64;
/// A 3-vector of [`Real`].
pub type Vec3 = nalgebra::Vector3<Real>;
/// A 3×3 matrix of [`Real`].
pub type Mat3 = nalgebra::Matrix3<Real>;
