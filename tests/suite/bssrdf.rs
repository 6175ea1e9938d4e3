//! The dipole BSSRDF: its total diffuse reflectance, integrated numerically from
//! R_d(r), matches the closed form for every measured material; spectralon gives 1.

use bevy_fracture::render::{Dipole, ScatteringMaterial};

/// ∫₀^∞ R_d(r) 2πr dr by Gauss–Legendre on r = L s / (1 − s), s ∈ [0, 1): the map
/// turns the 1/r tail of a non-absorbing medium into a bounded integrand.
fn integrate_rd(d: &Dipole) -> f64 {
    const X: [f64; 5] = [
        0.0,
        0.538_469_310_105_683_1,
        -0.538_469_310_105_683_1,
        0.906_179_845_938_664,
        -0.906_179_845_938_664,
    ];
    const W: [f64; 5] = [
        0.568_888_888_888_888_9,
        0.478_628_670_499_366_5,
        0.478_628_670_499_366_5,
        0.236_926_885_056_189_1,
        0.236_926_885_056_189_1,
    ];
    let l = d.z_r;
    let panels = 4000;
    let mut sum = 0.0;
    for p in 0..panels {
        let (a, b) = (p as f64 / panels as f64, (p + 1) as f64 / panels as f64);
        for k in 0..5 {
            let s = 0.5 * (a + b) + 0.5 * (b - a) * X[k];
            let r = l * s / (1.0 - s);
            let dr = l / ((1.0 - s) * (1.0 - s));
            sum += 0.5 * (b - a) * W[k] * d.rd(r) * 2.0 * std::f64::consts::PI * r * dr;
        }
    }
    sum
}

#[test]
fn total_diffuse_reflectance_matches_its_closed_form_for_every_preset() {
    for (name, m) in ScatteringMaterial::presets() {
        for c in 0..3 {
            let d = m.dipole(c);
            let (numeric, closed) = (integrate_rd(&d), d.total_reflectance());
            assert!(
                (numeric - closed).abs() < 1e-4,
                "{name}[{c}]: ∫R_d = {numeric:.6}, closed form {closed:.6}"
            );
        }
    }
}

#[test]
fn spectralon_reflects_everything_and_the_table_values_are_reproduced() {
    let s = ScatteringMaterial::spectralon();
    for c in 0..3 {
        assert!((s.dipole(c).total_reflectance() - 1.0).abs() < 1e-12);
        assert!((integrate_rd(&s.dipole(c)) - 1.0).abs() < 1e-4);
    }
    // REFERENCES.md's R_d column (three decimals).
    let table = [
        ("marble", [0.867, 0.834, 0.801]),
        ("ketchup", [0.164, 0.006, 0.002]),
        ("skin1", [0.436, 0.227, 0.131]),
        ("wholemilk", [0.908, 0.881, 0.759]),
        ("apple", [0.846, 0.841, 0.528]),
    ];
    for (name, expected) in table {
        let m = ScatteringMaterial::presets()
            .into_iter()
            .find(|p| p.0 == name)
            .unwrap()
            .1;
        for c in 0..3 {
            let rd = m.dipole(c).total_reflectance();
            assert!(
                (rd - expected[c]).abs() < 6e-4,
                "{name}[{c}]: {rd:.4} vs {}",
                expected[c]
            );
        }
    }
}
