//! Axial vibration of a fixed–free bar: f₁ = c / (4L), c = √(E/ρ).

use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, MassModel, Vec3};

use crate::boxed;

#[test]
fn fixed_free_bar_vibrates_axially_at_c_over_4l() {
    let l = 1.0;
    let material = ElasticMaterial::new(1e7, 0.0, 1000.0); // c = 100 m/s, f₁ = 25 Hz
    let f1 = material.bar_wave_speed() / (4.0 * l);
    let settings = BodySettings {
        mass: MassModel::Consistent,
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let mut body = Body::new(boxed([l, 0.05, 0.05], [40, 1, 1]), material, settings).unwrap();
    body.pin_where(|p| p.x < 1e-9);
    // Start in the shape of the first mode's velocity: v = sin(πx / 2L) along x.
    body.set_velocities(|_, x| Vec3::new((std::f64::consts::FRAC_PI_2 * x.x / l).sin(), 0.0, 0.0));
    let tip = body.mesh().nodes_where(|p| (p.x - l).abs() < 1e-9);
    let dt = 1.0 / (f1 * 400.0);
    let mut crossings = Vec::new();
    let mut prev = 0.0;
    let mut t = 0.0;
    while crossings.len() < 5 && t < 0.5 {
        body.step(dt).unwrap();
        t += dt;
        let v = tip.iter().map(|&i| body.velocity(i as usize).x).sum::<f64>();
        if prev > 0.0 && v <= 0.0 || prev < 0.0 && v >= 0.0 {
            crossings.push(t - dt * v / (v - prev));
        }
        prev = v;
    }
    assert!(crossings.len() >= 5, "the bar keeps oscillating");
    let period = 2.0 * (crossings[4] - crossings[0]) / 4.0;
    let measured = 1.0 / period;
    let err = (measured - f1).abs() / f1;
    assert!(
        err < 0.05,
        "measured {measured:.3} Hz vs c/4L = {f1:.3} Hz ({:.2} %)",
        err * 100.0
    );
}
