//! The WGSL port of the BSSRDF, run on the render device (a GPU, or Mesa's software
//! Vulkan on machines without one), matches the Rust functions.

use bevy_fracture::render::ScatteringMaterial;
use bevy_fracture::render::gpu::{BssrdfSample, BssrdfValues, evaluate_bssrdf_on_device};

/// A grid over every measured material and channel, distances from 0 to ten mean free
/// paths, light and view cosines from grazing to normal, and phase angles over the
/// sphere with isotropic and forward-scattering phase functions.
fn grid() -> Vec<BssrdfSample> {
    let mut out = Vec::new();
    for (_, m) in ScatteringMaterial::presets() {
        for c in 0..3 {
            let (s, a) = (m.sigma_s_prime[c] as f32, m.sigma_a[c] as f32);
            let mfp = 1.0 / (s + a);
            for (k, r) in [0.0f32, 0.1, 0.5, 1.0, 3.0, 10.0].into_iter().enumerate() {
                for (j, (cos_i, cos_o)) in [(1.0f32, 1.0f32), (0.7, 0.2), (0.15, 0.9), (0.05, 0.5)]
                    .into_iter()
                    .enumerate()
                {
                    out.push(BssrdfSample {
                        sigma_s_prime: s,
                        sigma_a: a,
                        eta: [1.3f32, 1.0, 1.5, 1.33][(k + j) % 4],
                        r: r * mfp,
                        cos_i,
                        cos_o,
                        cos_phase: [-1.0f32, -0.3, 0.4, 0.95][(k + 2 * j) % 4],
                        g: [0.0f32, 0.0, 0.5, -0.3][(k + j + c) % 4],
                    });
                }
            }
        }
    }
    out
}

#[test]
fn wgsl_bssrdf_matches_the_rust_functions_on_the_device() {
    let samples = grid();
    let device = evaluate_bssrdf_on_device(&samples).expect("a render device (install mesa-vulkan-drivers)");
    assert_eq!(device.len(), samples.len());
    let mut worst = (0.0f64, "", 0usize);
    for (i, (s, gpu)) in samples.iter().zip(&device).enumerate() {
        let cpu = BssrdfValues::reference(s);
        for ((name, g), c) in BssrdfValues::NAMES.iter().zip(gpu.to_array()).zip(cpu.to_array()) {
            assert!(c.is_finite(), "{name} at {s:?}: reference {c}");
            // Fractions of unity (reflectances, albedo, cosines) that vanish, as the
            // Fresnel terms do at η = 1, are compared to unity: their f32 round-off
            // there (~1e-12) is no error.
            let unit = !matches!(
                *name,
                "rd" | "sd" | "single_scattering" | "phase" | "sigma_tr" | "z_r" | "z_v" | "a"
            );
            let scale = if unit { c.abs().max(1e-6) } else { c.abs() };
            let rel = if scale == 0.0 { g.abs() } else { (g - c).abs() / scale };
            if rel > worst.0 {
                worst = (rel, name, i);
            }
        }
    }
    let (rel, name, i) = worst;
    eprintln!("worst relative error {rel:.2e} ({name}) over {} samples", samples.len());
    assert!(
        rel < 1e-4,
        "{name}: relative error {rel:.2e} at {:?}: device {:?}, Rust {:?}",
        samples[i],
        device[i],
        BssrdfValues::reference(&samples[i])
    );
}
