//! Rendering (paper §2): the dipole BSSRDF with single scattering ([`bssrdf`]), the
//! measured scattering materials ([`scattering`]), and the ray tracer ([`tracer`]):
//! glass by specular transport with the paper's branch choice and Russian roulette,
//! translucent materials by subsurface scattering gathered hierarchically over the
//! fractured surface. The tracer runs on the CPU as the reference and, with the
//! `render` feature, on the GPU ([`gpu`]: the WGSL port in `shaders/`, reading the
//! same packed scene) inside Bevy's renderer ([`pass`]). [`specular`] and [`scene`]
//! hold the recursive form of the specular estimator, with an analytic glass ball, that
//! its unbiasedness tests use.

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
    BvhCache, Camera, Decisions, DirectionalLight, RenderScene, RenderedImage, SurfaceMaterial, TraceSettings,
    TraceStats, render_cpu, render_cpu_cached, render_cpu_with_stats,
};
