//! Rendering (paper §2). So far: the scattering math that the GPU pass and the CPU
//! reference tracer will share — the dipole BSSRDF with its closed-form checks, and
//! the measured scattering materials. Pure Rust, no Bevy: the WGSL port mirrors these
//! functions one for one.

pub mod bssrdf;
pub mod scattering;

pub use bssrdf::{Dipole, diffuse_fresnel_reflectance, fresnel_reflectance};
pub use scattering::{ScatteringMaterial, ScatteringModel};
