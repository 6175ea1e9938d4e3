//! # bevy_fracture
//!
//! Real-time finite-element fracture for Bevy. Bodies are tetrahedral linear-elastic
//! solids (optionally corotational) stepped by implicit Euler with a cached sparse
//! Cholesky factorisation; see `shared/paper.md` for the method.
//!
//! - [`sim`]: the simulation core, free of Bevy: meshes, materials, FEM, bodies.
//! - [`plugin`]: the ECS glue — [`FracturePlugins`], [`FracturableBody`], system sets.
//! - [`render`]: the ray tracer of the paper's §2 (subsurface scattering, glass), on
//!   the CPU and, with the `render` feature (default), on the GPU as a pass in Bevy's
//!   renderer (`render::pass::FractureRayTracingPlugin`).

// Numerical kernels index several parallel per-node arrays in one loop; iterator
// chains there would hide the formulas.
#![allow(clippy::needless_range_loop)]

pub mod plugin;
pub mod render;
pub mod sim;

pub use plugin::{FracturableBody, FracturePlugins, FractureSettings, FractureSystems};

/// The usual imports.
pub mod prelude {
    pub use crate::plugin::{
        ApplyForce, ApplyImpulse, BlastStrength, BodyFracture, BodyFrozen, CrackOpened, Explode, FracturableBody,
        FracturableBodyFromAsset, FractureMesh, FracturePlugins, FractureSettings, FractureSystems, FractureTimings,
        Fragment, FragmentSplit, Frozen, NodeRegion, PinRegion, RigidFragment, RigidifySettings, SimBody, Sleeping,
        TetMeshAsset,
    };
    pub use crate::sim::{Body, BodySettings, ElasticMaterial, ElementModel, LinearSolver, MassModel, TetMesh};
}
