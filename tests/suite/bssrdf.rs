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

/// Gauss–Legendre (5 points) over `panels` equal panels of [a, b].
fn gauss(a: f64, b: f64, panels: usize, f: impl Fn(f64) -> f64) -> f64 {
    const X: [f64; 3] = [0.0, 0.538_469_310_105_683_1, 0.906_179_845_938_664];
    const W: [f64; 3] = [
        0.568_888_888_888_888_9,
        0.478_628_670_499_366_5,
        0.236_926_885_056_189_1,
    ];
    let h = (b - a) / panels as f64;
    let mut sum = 0.0;
    for p in 0..panels {
        let mid = a + (p as f64 + 0.5) * h;
        sum += W[0] * f(mid);
        for k in 1..3 {
            sum += W[k] * (f(mid + 0.5 * h * X[k]) + f(mid - 0.5 * h * X[k]));
        }
    }
    0.5 * h * sum
}

#[test]
fn single_scattering_of_a_matched_half_space_reflects_the_classic_albedo_fraction() {
    // Without an interface (η = 1) and with isotropic scattering, light arriving along
    // the normal is singly scattered back with reflectance (ω/2)(1 − ln 2) — the
    // first-order term of Chandrasekhar's half-space solution.
    for (sigma_s, sigma_a) in [(1.0, 0.0), (2.0, 0.5), (0.3, 3.0)] {
        let sigma_t = sigma_s + sigma_a;
        let reflectance = gauss(0.0, 1.0, 64, |mu| {
            let radiance = bevy_fracture::render::single_scattering(sigma_s, sigma_t, 1.0, 1.0, mu, -mu, 0.0);
            2.0 * std::f64::consts::PI * mu * radiance
        });
        let expected = 0.5 * sigma_s / sigma_t * (1.0 - 2f64.ln());
        assert!(
            (reflectance - expected).abs() < 1e-10,
            "σs {sigma_s}, σa {sigma_a}: {reflectance} vs {expected}"
        );
    }
}

#[test]
fn single_scattering_without_an_interface_is_reciprocal() {
    // η = 1: the BRDF L_o / (E cos θ_i) = σ_s p / (σ_t (cos θ_i + cos θ_o)) is
    // symmetric in the two directions.
    let brdf = |ci: f64, co: f64| bevy_fracture::render::single_scattering(1.5, 2.0, 1.0, ci, co, 0.3, 0.4) / ci;
    for (ci, co) in [(0.9, 0.2), (0.5, 0.7), (0.1, 1.0)] {
        let (a, b) = (brdf(ci, co), brdf(co, ci));
        assert!((a - b).abs() < 1e-14 * a, "{a} vs {b}");
    }
}

#[test]
fn henyey_greenstein_is_normalised_and_has_its_mean_cosine() {
    for g in [0.0, 0.3, -0.5, 0.8] {
        let p = |c: f64| bevy_fracture::render::henyey_greenstein(c, g);
        let total = gauss(-1.0, 1.0, 400, |c| 2.0 * std::f64::consts::PI * p(c));
        let mean = gauss(-1.0, 1.0, 400, |c| 2.0 * std::f64::consts::PI * c * p(c));
        assert!((total - 1.0).abs() < 1e-9, "g {g}: ∫p = {total}");
        assert!((mean - g).abs() < 1e-9, "g {g}: ⟨cos⟩ = {mean}");
    }
}

#[test]
fn the_dipoles_disk_reflectance_is_the_integral_of_rd_and_tends_to_the_total() {
    for (name, m) in ScatteringMaterial::presets() {
        for c in 0..3 {
            let d = m.dipole(c);
            for rho in [0.5 * d.z_r, 3.0 * d.z_r, 20.0 * d.z_r] {
                let numeric = gauss(0.0, rho, 400, |r| d.rd(r) * 2.0 * std::f64::consts::PI * r);
                let closed = d.disk_reflectance(rho);
                assert!(
                    (numeric - closed).abs() < 1e-9 * (1.0 + closed),
                    "{name}[{c}] ρ = {rho}: ∫ = {numeric}, closed {closed}"
                );
            }
            let far = d.disk_reflectance(1e9 * d.z_r);
            assert!(
                (far - d.total_reflectance()).abs() < 1e-6,
                "{name}[{c}]: {far} vs {}",
                d.total_reflectance()
            );
        }
    }
}
