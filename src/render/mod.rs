//! Rendering (paper §2). So far, what the GPU pass and the CPU reference tracer will
//! share: the dipole BSSRDF with its closed-form checks, the measured scattering
//! materials, and the specular estimator with branch choice and Russian roulette. Pure Rust, no Bevy: the WGSL port mirrors these
//! functions one for one.

pub mod bssrdf;
pub mod scattering;
pub mod scene;
pub mod specular;
pub mod tracer;

pub use bssrdf::{
    Dipole, diffuse_fresnel_reflectance, fresnel_reflectance, henyey_greenstein, refracted_cosine, single_scattering,
};
pub use scattering::{ScatteringMaterial, ScatteringModel};
#[cfg(feature = "render")]
pub mod gpu;
#[cfg(feature = "render")]
pub mod pass;
pub use tracer::{
    Camera, DirectionalLight, RenderScene, RenderedImage, SurfaceMaterial, TraceSettings, TraceStats, render_cpu,
    render_cpu_with_stats,
};
