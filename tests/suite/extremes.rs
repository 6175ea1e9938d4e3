//! Stability at the extremes: E × ν × Δt, pinned body under gravity and a large
//! impulse. No NaN, no panic, energy bounded. For linear elements total energy (with
//! gravity's potential) never rises: implicit Euler is dissipative. Corotational
//! elements are stepped linearly implicitly (R from the start of the step, no Newton
//! iteration), which is not strictly dissipative: an impulse far beyond the wave speed
//! (50 m/s into E = 1e4 Pa, c = 3 m/s) that inverts elements can transiently raise
//! the energy (measured up to 3.3× at ν = 0.49, Δt = 1/60 s) before it decays.

use bevy_fracture::sim::{Body, BodySettings, CorotatedSystem, ElasticMaterial, ElementModel, Vec3};

use crate::boxed;

/// Kicks the nodes `at` with 50 m/s worth of momentum (and 20 sideways), steps
/// `steps` times by `dt` checking that nothing goes non-finite, and checks the energy
/// bound: linear elements never gain energy beyond round-off of the kick (1e-9),
/// corotational ones at most 4 kicks. Returns the energy after the kick and the peak.
fn kick_and_step(
    body: &mut Body,
    at: impl Fn(&Vec3) -> bool,
    dt: f64,
    steps: usize,
    model: ElementModel,
    label: &str,
) -> (f64, f64) {
    let mass = body.total_mass();
    body.apply_impulse_where(Vec3::new(0.0, 50.0 * mass, 20.0 * mass), at);
    let e0 = body.total_energy();
    body.step(dt).unwrap();
    let e1 = body.total_energy(); // after the impulse: the reference
    let mut peak = e1;
    for _ in 0..steps {
        body.step(dt).unwrap_or_else(|err| panic!("{label}: {err}"));
        assert!(
            body.positions_flat()
                .iter()
                .chain(body.velocities_flat())
                .all(|x| x.is_finite()),
            "{label}: finite"
        );
        peak = peak.max(body.total_energy());
    }
    let kick = (e1 - e0).abs().max(1.0);
    let bound = match model {
        ElementModel::Linear => e1 + 1e-9 * kick,
        ElementModel::Corotational => e1 + 4.0 * kick,
    };
    assert!(peak <= bound, "{label}: energy rose from {e1:e} to {peak:e} J");
    (e1, peak)
}

/// The element models and, for corotational ones, both ways their system follows the
/// rotations (a lagged matrix kept where it would not hold the step stable blew a
/// kicked E = 10¹² Pa fragment at Δt = 1/20 s up 500-fold).
fn models() -> [(ElementModel, CorotatedSystem); 3] {
    [
        (ElementModel::Linear, CorotatedSystem::Exact),
        (ElementModel::Corotational, CorotatedSystem::Exact),
        (ElementModel::Corotational, CorotatedSystem::lagged()),
    ]
}

#[test]
fn extreme_stiffness_incompressibility_and_time_steps_stay_finite_and_bounded() {
    let mut report = Vec::new();
    for (model, corotated) in models() {
        for e in [1e4, 1e7, 1e10, 1e12] {
            for nu in [0.0, 0.3, 0.49, 0.499] {
                for dt in [1e-4, 1.0 / 60.0, 1.0 / 20.0] {
                    let settings = BodySettings {
                        model,
                        corotated,
                        ..Default::default()
                    };
                    let mut body = Body::new(
                        boxed([1.0, 0.2, 0.2], [5, 1, 1]),
                        ElasticMaterial::new(e, nu, 1000.0),
                        settings,
                    )
                    .unwrap();
                    body.pin_where(|p| p.x < 1e-9);
                    let label = format!("{model:?} {corotated:?} E={e} ν={nu} Δt={dt}");
                    let (e1, peak) = kick_and_step(&mut body, |p| p.x > 0.8, dt, 30, model, &label);
                    report.push(peak - e1);
                }
            }
        }
    }
    assert_eq!(report.len(), 144);
}

/// After fracture the bodies keep stepping stably under the same matrix: a bar with a
/// crack right through it (two fragments, each its own body) and a second crack that
/// stops inside the material (replicated elements, node copies), each body stepped
/// with its clamp, gravity and the 50 m/s kick. Linear elements still never gain
/// energy; corotational ones stay within the foundation's bound.
#[test]
fn fractured_bodies_stay_finite_and_bounded_at_the_extremes() {
    use bevy_fracture::sim::fracture::{EdgeCuts, TET_EDGES, split};
    let mesh = boxed([1.0, 0.2, 0.2], [10, 2, 2]);
    let x = mesh.nodes();
    let mut cuts = EdgeCuts::default();
    let through = |p: &Vec3| p.x - 0.53 - 0.1 * p.y;
    let partial = |p: &Vec3| p.x - 0.27 + 0.05 * p.z;
    for t in mesh.tets() {
        for &(i, j) in &TET_EDGES {
            let (a, b) = (&x[t[i] as usize], &x[t[j] as usize]);
            for (f, keep) in [
                (&through as &dyn Fn(&Vec3) -> f64, true),
                (&partial, a.y < 0.15 && b.y < 0.15),
            ] {
                let (da, db) = (f(a), f(b));
                if da * db < 0.0 && keep {
                    cuts.cut_edge(t[i], t[j], da / (da - db));
                }
            }
        }
    }
    let s = split(&mesh, &cuts).unwrap();
    assert_eq!(s.fragments.len(), 2, "one crack through, one stopping inside");
    let mut cases = 0;
    for (model, corotated) in models() {
        for e in [1e4, 1e7, 1e10, 1e12] {
            for nu in [0.0, 0.3, 0.49, 0.499] {
                for dt in [1e-4, 1.0 / 60.0, 1.0 / 20.0] {
                    for f in 0..s.fragments.len() {
                        let settings = BodySettings {
                            model,
                            corotated,
                            ..Default::default()
                        };
                        let (fragment, _) = s.fragment_mesh(f).unwrap();
                        let mut body = Body::new(fragment, ElasticMaterial::new(e, nu, 1000.0), settings).unwrap();
                        body.pin_where(|p| p.x < 1e-9);
                        let label = format!("fragment {f}, {model:?} {corotated:?} E={e} ν={nu} Δt={dt}");
                        kick_and_step(&mut body, |p| p.x > 0.8 || p.x < 0.3, dt, 20, model, &label);
                        cases += 1;
                    }
                }
            }
        }
    }
    assert_eq!(cases, 288);
}

/// Bodies that are breaking — a blast cracking a block, at most stiffnesses into 2–36
/// fragments within 10 steps — keep stepping at every stiffness and Poisson ratio of
/// the matrix at a game time step: no error, nothing non-finite, mass conserved.
#[test]
fn bodies_stay_finite_while_they_shatter_at_the_extremes() {
    use bevy_fracture::sim::fracture::{CrackCriterion, FractureSet, StrengthSpread};
    for e in [1e4, 1e7, 1e10, 1e12] {
        for nu in [0.0, 0.3, 0.49, 0.499] {
            // A blast of 20 m/s. At Δt = 1/60 s implicit Euler lets a stiff body take
            // up only a stress of about ρ v L / Δt ≈ 0.2 MPa whatever E, so the
            // fracture stress is that of a strain of 1e-3 or 20 kPa, the lower.
            let material = ElasticMaterial::new(e, nu, 1000.0).with_fracture_stress((1e-3 * e).min(2e4));
            let body = Body::new(boxed([0.4, 0.4, 0.4], [4, 4, 4]), material, BodySettings::default()).unwrap();
            let criterion = CrackCriterion {
                spread: StrengthSpread::Weibull { modulus: 6.0, seed: 3 },
                ..Default::default()
            };
            let mut set = FractureSet::new(body, criterion);
            let (body, _) = &mut set.bodies[0];
            let mass = body.total_mass();
            body.apply_explosion(Vec3::repeat(0.2), 20.0 * mass, 0.5);
            let (mut broke, mut cracked) = (0, 0);
            for _ in 0..10 {
                let step = set.step(1.0 / 60.0).unwrap_or_else(|err| panic!("E={e} ν={nu}: {err}"));
                broke += step.broken_off;
                cracked += step.cracked_elements.len();
                for (b, _) in &set.bodies {
                    assert!(
                        b.positions_flat()
                            .iter()
                            .chain(b.velocities_flat())
                            .all(|x| x.is_finite()),
                        "E={e} ν={nu}: finite"
                    );
                }
            }
            assert!(
                (set.total_mass() - mass).abs() < 1e-12 * mass,
                "E={e} ν={nu}: mass conserved through {broke} fragments"
            );
            assert!(cracked > 0, "E={e} ν={nu}: the blast cracks the block");
        }
    }
}
