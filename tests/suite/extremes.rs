//! Stability at the extremes: E × ν × Δt, pinned body under gravity and a large
//! impulse. No NaN, no panic, energy bounded. For linear elements total energy (with
//! gravity's potential) never rises: implicit Euler is dissipative. Corotational
//! elements are stepped linearly implicitly (R from the start of the step, no Newton
//! iteration), which is not strictly dissipative: an impulse far beyond the wave speed
//! (50 m/s into E = 1e4 Pa, c = 3 m/s) that inverts elements can transiently raise
//! the energy (measured up to 3.3× at ν = 0.49, Δt = 1/60 s) before it decays.

use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, ElementModel, Vec3};

use crate::boxed;

#[test]
fn extreme_stiffness_incompressibility_and_time_steps_stay_finite_and_bounded() {
    let mut report = Vec::new();
    for model in [ElementModel::Linear, ElementModel::Corotational] {
        for e in [1e4, 1e7, 1e10, 1e12] {
            for nu in [0.0, 0.3, 0.49, 0.499] {
                for dt in [1e-4, 1.0 / 60.0, 1.0 / 20.0] {
                    let settings = BodySettings {
                        model,
                        ..Default::default()
                    };
                    let mut body = Body::new(
                        boxed([1.0, 0.2, 0.2], [5, 1, 1]),
                        ElasticMaterial::new(e, nu, 1000.0),
                        settings,
                    )
                    .unwrap();
                    body.pin_where(|p| p.x < 1e-9);
                    let mass = body.total_mass();
                    // A large impulse: 50 m/s worth of momentum at the free end.
                    body.apply_impulse_where(Vec3::new(0.0, 50.0 * mass, 20.0 * mass), |p| p.x > 0.8);
                    let e0 = body.total_energy();
                    body.step(dt).unwrap();
                    let e1 = body.total_energy(); // after the impulse: the reference
                    let mut peak = e1;
                    for _ in 0..30 {
                        body.step(dt)
                            .unwrap_or_else(|err| panic!("{model:?} E={e} ν={nu} Δt={dt}: {err}"));
                        assert!(
                            body.positions_flat()
                                .iter()
                                .chain(body.velocities_flat())
                                .all(|x| x.is_finite())
                        );
                        peak = peak.max(body.total_energy());
                    }
                    let kick = (e1 - e0).abs().max(1.0);
                    let bound = match model {
                        ElementModel::Linear => e1 + 1e-9 * kick,
                        ElementModel::Corotational => e1 + 4.0 * kick,
                    };
                    assert!(
                        peak <= bound,
                        "{model:?} E={e} ν={nu} Δt={dt}: energy rose from {e1:e} to {peak:e} J"
                    );
                    report.push(peak - e1);
                }
            }
        }
    }
    assert_eq!(report.len(), 96);
}
