//! Cantilever against Euler–Bernoulli: converges under refinement, ≤ 10 % at res 8.
//!
//! Linear tetrahedra lock in bending. Measured errors (`cargo run --release --example
//! bench -- cantilever --res N`): N = 1: 75 %, 2: 45 %, 4: 17 %, 8: 4.6 % too stiff.

use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, Vec3};

use crate::boxed;

/// Tip deflection of the L = 1 m, h = 0.1 m, ν = 0 cantilever under a 1 N tip load.
fn tip_deflection(res: usize) -> f64 {
    let (l, h) = (1.0, 0.1);
    let material = ElasticMaterial::new(1e9, 0.0, 1000.0);
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let mut body = Body::new(boxed([l, h, h], [10 * res, res, res]), material, settings).unwrap();
    body.pin_where(|p| p.x < 1e-9);
    let tip = body.mesh().nodes_where(|p| (p.x - l).abs() < 1e-9);
    // A uniform traction of 1 N on the tip face.
    body.apply_surface_force(Vec3::new(0.0, -1.0, 0.0), |p| (p.x - l).abs() < 1e-9);
    let nodes = body.mesh().nodes().to_vec();
    body.settle(1.0, 1e-16, 100).unwrap();
    tip.iter()
        .map(|&i| nodes[i as usize].y - body.position(i as usize).y)
        .sum::<f64>()
        / tip.len() as f64
}

#[test]
fn cantilever_error_falls_under_refinement_and_is_within_10_percent_at_res_8() {
    let analytic = 1.0 / (3.0 * 1e9 * (0.1f64.powi(4) / 12.0));
    let errors: Vec<f64> = [1, 2, 4, 8]
        .iter()
        .map(|&r| (tip_deflection(r) - analytic).abs() / analytic)
        .collect();
    for w in errors.windows(2) {
        assert!(w[1] < w[0], "error falls with refinement: {errors:?}");
    }
    assert!(errors[3] <= 0.10, "res 8 within 10 % of PL³/3EI: {errors:?}");
    // Locking makes linear tetrahedra too stiff, never too soft, at these resolutions.
    assert!(
        errors[0] > 0.5,
        "res 1 is strongly locked (documents the stiffness): {errors:?}"
    );
}
