//! The maximum principal stress criterion (§1.4): nothing cracks below the fracture
//! stress or without stress; a notched bar in tension cracks at the notch, normal to
//! the load; Weibull strengths have the stated mean and spread; the per-step bound
//! holds; the candidates are those of the stated blend, shortcuts and all; temporal
//! smoothing is the moving average it says, with a time constant independent of the
//! step.

use bevy_fracture::sim::fem::principal_stress;
use bevy_fracture::sim::fracture::{CrackCriterion, StrengthSpread, StressField, element_neighbours};
use bevy_fracture::sim::mesh::box_lattice_where;
use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, Mat3, Vec3};

use crate::boxed;

/// A 1 m bar of 0.1 m square section along x, clamped at x = 0 and pulled at x = 1 by
/// `force` N along x, settled to equilibrium; `notch` cuts the top quarter of its
/// section over 0.05 m at mid-length.
fn bar_in_tension(force: f64, notch: bool, fracture_stress: f64) -> Body {
    let keep = |i: usize, j: usize, _k: usize| !(notch && (i == 19 || i == 20) && j == 3);
    let mesh = box_lattice_where(Vec3::zeros(), Vec3::new(1.0, 0.1, 0.1), [40, 4, 4], keep).unwrap();
    let material = ElasticMaterial::new(1e9, 0.0, 1000.0).with_fracture_stress(fracture_stress);
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let mut body = Body::new(mesh, material, settings).unwrap();
    body.pin_where(|p| p.x < 1e-9);
    // A uniform traction on the end face.
    assert!(body.apply_surface_force(Vec3::new(force, 0.0, 0.0), |p| (p.x - 1.0).abs() < 1e-9) > 0);
    body.settle(1.0, 1e-15, 50).unwrap();
    body
}

#[test]
fn a_stress_free_body_never_cracks_even_when_weak() {
    let mesh = boxed([1.0, 0.5, 0.5], [4, 2, 2]);
    let material = ElasticMaterial::new(1e6, 0.3, 1000.0).with_fracture_stress(1e-3);
    let body = Body::new(mesh, material, BodySettings::default()).unwrap();
    for spread in [StrengthSpread::None, StrengthSpread::Weibull { modulus: 3.0, seed: 9 }] {
        let mut field = StressField::new(
            &body,
            CrackCriterion {
                spread,
                ..Default::default()
            },
        );
        assert!(field.update(&body).is_empty());
    }
}

#[test]
fn below_the_fracture_stress_nothing_cracks_above_it_the_bar_does() {
    // Nominal stress F/A = 1 MPa in the unnotched bar.
    let strong = bar_in_tension(1e4, false, 1.2e6);
    assert!(
        StressField::new(&strong, CrackCriterion::default())
            .update(&strong)
            .is_empty()
    );
    let weak = bar_in_tension(1e4, false, 0.8e6);
    let cracks = StressField::new(
        &weak,
        CrackCriterion {
            max_cracks_per_step: usize::MAX,
            ..Default::default()
        },
    )
    .update(&weak);
    assert!(
        cracks.len() > weak.mesh().tet_count() / 2,
        "a uniformly overstressed bar cracks throughout ({})",
        cracks.len()
    );
    for c in &cracks {
        assert!(
            (c.tau_max - 1e6).abs() < 0.1e6,
            "τ_max ≈ F/A away from the clamp: {}",
            c.tau_max
        );
    }
}

#[test]
fn a_notched_bar_in_tension_cracks_at_the_notch_normal_to_the_load() {
    // The notch concentrates stress at its root; 1.3 × the nominal 1 MPa is exceeded
    // only there.
    let body = bar_in_tension(1e4, true, 1.3e6);
    let unbounded = CrackCriterion {
        max_cracks_per_step: usize::MAX,
        ..Default::default()
    };
    let mut field = StressField::new(&body, unbounded);
    let cracks = field.update(&body);
    let worst = cracks
        .iter()
        .map(|c| c.normal.x.abs().acos().to_degrees())
        .fold(0.0, f64::max);
    eprintln!(
        "{} elements crack, each normal within {worst:.1}° of the load axis",
        cracks.len()
    );
    assert!(
        cracks.len() >= 4,
        "the notch root is overstressed ({} elements)",
        cracks.len()
    );
    let mut mean_normal = Vec3::zeros();
    for c in &cracks {
        let t = body.mesh().tets()[c.element];
        let centroid: Vec3 = t.iter().map(|&n| body.mesh().nodes()[n as usize]).sum::<Vec3>() / 4.0;
        assert!(
            (centroid.x - 0.5).abs() < 0.06,
            "crack at x = {} (notch at 0.475–0.525)",
            centroid.x
        );
        mean_normal += c.normal * c.normal.x.signum();
    }
    // Right at the notch root the principal direction turns (the field is singular
    // there, up to 18° here); the crack plane as a whole is normal to the load.
    let angle = (mean_normal.x / mean_normal.norm()).acos().to_degrees();
    assert!(
        angle < 15.0,
        "the crack plane's normal is {angle:.1}° off the load axis"
    );
}

#[test]
fn weibull_strengths_have_mean_d_max_and_the_stated_spread() {
    let mesh = boxed([1.0, 1.0, 1.0], [12, 12, 12]);
    let material = ElasticMaterial::new(1e6, 0.3, 1000.0).with_fracture_stress(5e6);
    let body = Body::new(mesh, material, BodySettings::default()).unwrap();
    let m = 8.0;
    let field = StressField::new(
        &body,
        CrackCriterion {
            spread: StrengthSpread::Weibull { modulus: m, seed: 1 },
            ..Default::default()
        },
    );
    let n = body.mesh().tet_count();
    let s: Vec<f64> = (0..n).map(|e| field.strength(e)).collect();
    let mean = s.iter().sum::<f64>() / n as f64;
    let cov = (s.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sqrt() / mean;
    // Weibull: CoV = √(Γ(1 + 2/m) / Γ(1 + 1/m)² − 1) ≈ 0.149 at m = 8.
    assert!((mean / 5e6 - 1.0).abs() < 0.01, "mean strength {mean}");
    assert!((cov - 0.149).abs() < 0.01, "coefficient of variation {cov}");
    let again = StressField::new(
        &body,
        CrackCriterion {
            spread: StrengthSpread::Weibull { modulus: m, seed: 1 },
            ..Default::default()
        },
    );
    assert!(
        (0..n).all(|e| again.strength(e) == field.strength(e)),
        "strengths are reproducible from the seed"
    );
}

#[test]
fn at_most_max_cracks_per_step_crack_and_the_most_overstressed_go_first() {
    let body = bar_in_tension(1e4, true, 0.5e6);
    let mut all = StressField::new(
        &body,
        CrackCriterion {
            max_cracks_per_step: usize::MAX,
            ..Default::default()
        },
    );
    let everything = all.update(&body);
    let mut few = StressField::new(
        &body,
        CrackCriterion {
            max_cracks_per_step: 5,
            ..Default::default()
        },
    );
    let first = few.update(&body);
    assert!(everything.len() > 5);
    assert_eq!(first.len(), 5);
    assert_eq!(first, everything[..5].to_vec(), "the bound keeps the most overstressed");
    for w in everything.windows(2) {
        assert!(w[0].tau_max / w[0].strength >= w[1].tau_max / w[1].strength);
    }
}

/// The elements whose blend of own stress and face neighbours' volume-weighted mean
/// has τ_max above their strength, most overstressed first, found the long way.
fn blending_every_element(body: &Body, field: &StressField, w: f64) -> Vec<usize> {
    let mesh = body.mesh();
    let neighbours = element_neighbours(mesh);
    let volume = |e: usize| mesh.tet_volume(e) * mesh.material_fraction(e);
    let raw: Vec<Mat3> = (0..mesh.tet_count()).map(|e| body.element_stress(e)).collect();
    let mut every: Vec<(usize, f64)> = (0..mesh.tet_count())
        .filter_map(|e| {
            let nb = &neighbours[e];
            let v: f64 = nb.iter().map(|&n| volume(n as usize)).sum();
            let mean = nb.iter().map(|&n| raw[n as usize] * volume(n as usize)).sum::<Mat3>() / v;
            let s = raw[e] * (1.0 - w) + mean * w;
            let (tau, _) = principal_stress(&s);
            (tau > field.strength(e)).then_some((e, tau / field.strength(e)))
        })
        .collect();
    every.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    every.into_iter().map(|c| c.0).collect()
}

#[test]
fn the_candidates_are_those_of_blending_every_element_with_its_neighbours() {
    // The criterion blends only elements whose norm bound could pass their strength
    // and skips the eigen-decomposition where a norm bound or Sylvester's criterion
    // shows every eigenvalue below it: it must find exactly what blending every
    // element and comparing τ_max finds. A notched bar with spread strengths puts
    // many elements near their strength, on either side; pushed instead of pulled,
    // its stress norms are as large but nothing is in tension.
    let criterion = CrackCriterion {
        spread: StrengthSpread::Weibull { modulus: 4.0, seed: 3 },
        max_cracks_per_step: usize::MAX,
        ..Default::default()
    };
    let pulled = bar_in_tension(1e4, true, 1.5e6);
    let mut field = StressField::new(&pulled, criterion);
    let found: Vec<usize> = field.update(&pulled).iter().map(|c| c.element).collect();
    let every = blending_every_element(&pulled, &field, criterion.spatial_smoothing);
    let n = pulled.mesh().tet_count();
    assert!(
        every.len() > 20 && every.len() < n / 2,
        "a band of elements is near their strength: {} of {n}",
        every.len()
    );
    assert_eq!(found, every);
    let pushed = bar_in_tension(-1e4, true, 1.5e6);
    let mut field = StressField::new(&pushed, criterion);
    let over = (0..n)
        .filter(|&e| pushed.element_stress(e).norm() > field.strength(e))
        .count();
    assert!(over > 20, "{over} elements' stress norms pass their strength");
    let found: Vec<usize> = field.update(&pushed).iter().map(|c| c.element).collect();
    assert_eq!(
        found,
        blending_every_element(&pushed, &field, criterion.spatial_smoothing)
    );
}

/// Temporal smoothing is an exponential moving average with a time constant τ: a
/// stress `σ` applied at time 0 to a body at rest reads `σ (1 − exp(−t/τ))` at time
/// `t`, whatever the step, so an element held at 1.5 × its strength cracks at the
/// first update past `t = τ ln 3` (≈ 1.10 τ: the 11th at Δt = τ/10, the 4th at τ/3),
/// at 1.2 × past `τ ln 6` (≈ 1.79 τ: the 18th, the 6th), where without smoothing it
/// cracks at the first. A weight per update (what this setting was) would crack at
/// the same update at either step, so 3.3 times sooner in time at the smaller one.
/// Updates without the time advancing leave the average as it was.
#[test]
fn temporal_smoothing_delays_a_crack_by_its_time_constant_whatever_the_step() {
    let d_max = 1e5;
    let material = ElasticMaterial::new(1e6, 0.0, 1000.0).with_fracture_stress(d_max);
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let tau = 0.01;
    for (over, tau, dt, first) in [
        (1.5, 0.0, tau / 10.0, 1),
        (1.5, tau, tau / 10.0, 11),
        (1.5, tau, tau / 3.0, 4),
        (1.2, tau, tau / 10.0, 18),
        (1.2, tau, tau / 3.0, 6),
    ] {
        let mut body = Body::new(boxed([1.0, 0.5, 0.5], [4, 2, 2]), material, settings).unwrap();
        let criterion = CrackCriterion {
            stress_time_constant: tau,
            max_cracks_per_step: usize::MAX,
            ..Default::default()
        };
        let mut field = StressField::new(&body, criterion);
        assert!(field.update(&body).is_empty(), "unstressed, nothing cracks");
        // A uniaxial stretch ε along x: σ_xx = E ε with ν = 0, the only stress, held
        // by pinning every node where it is while the time advances.
        let strain = over * d_max / 1e6;
        body.set_positions(|_, x| Vec3::new(x.x * (1.0 + strain), x.y, x.z));
        body.pin_where(|_| true);
        let mut n = 0;
        let cracks = loop {
            n += 1;
            body.step(dt).unwrap();
            let cracks = field.update(&body);
            if tau > 0.0 && cracks.is_empty() {
                let before = field.smoothed_stress(0).unwrap();
                assert!(field.update(&body).is_empty(), "no time passed: no crack");
                assert_eq!(
                    field.smoothed_stress(0).unwrap(),
                    before,
                    "no time passed: the same average"
                );
            }
            if !cracks.is_empty() || n > 30 {
                break cracks;
            }
        };
        assert_eq!(
            n, first,
            "{over} × the strength with τ = {tau} s at Δt = {dt} s: cracks at update {n}"
        );
        let t = body.time();
        assert!((t - n as f64 * dt).abs() < 1e-12, "the body's time is {t} s");
        let expected = if tau > 0.0 {
            over * d_max * (1.0 - (-t / tau).exp())
        } else {
            over * d_max
        };
        assert_eq!(
            cracks.len(),
            body.mesh().tet_count(),
            "a uniform stress cracks everywhere"
        );
        for c in &cracks {
            assert!(
                (c.tau_max - expected).abs() < 1e-9 * expected,
                "smoothed τ_max {} against σ (1 − exp(−t/τ)) = {expected}",
                c.tau_max
            );
        }
    }
}
