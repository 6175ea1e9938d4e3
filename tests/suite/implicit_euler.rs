//! Implicit Euler: dissipative (never gains energy) and damps a mode of frequency ω by
//! exactly 1/√(1 + (ωΔt)²) per step.

use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, ElementModel, TetMesh, Vec3};
use nalgebra::{Matrix3, SymmetricEigen};

use crate::{Rng, boxed};

/// A 1 × 0.3 × 0.3 m bar (E = `young`, ν = 0.3, 1000 kg/m³) under `gravity`, every
/// node given a random velocity (components in [−1, 1] m/s) from `seed`.
fn shaken_bar(gravity: Vec3, young: f64, seed: u64) -> Body {
    let settings = BodySettings {
        gravity,
        ..Default::default()
    };
    let mut body = Body::new(
        boxed([1.0, 0.3, 0.3], [6, 2, 2]),
        ElasticMaterial::new(young, 0.3, 1000.0),
        settings,
    )
    .unwrap();
    let mut rng = Rng(seed);
    let v: Vec<Vec3> = (0..body.node_count())
        .map(|_| Vec3::new(rng.signed(), rng.signed(), rng.signed()))
        .collect();
    body.set_velocities(|i, _| v[i]);
    body
}

#[test]
fn implicit_euler_never_gains_energy_without_external_work() {
    let mut body = shaken_bar(Vec3::zeros(), 1e6, 42);
    let mut e = body.total_energy();
    for dt in [1e-4, 1e-3, 1.0 / 60.0] {
        for _ in 0..50 {
            body.step(dt).unwrap();
            let e2 = body.total_energy();
            // Rigid motion dissipates nothing, so round-off of the solve (≈ 1e-12 of
            // the energy here) is what remains to allow for.
            assert!(e2 <= e * (1.0 + 1e-10), "energy rose from {e} to {e2} at Δt = {dt}");
            e = e2;
        }
    }
}

#[test]
fn a_body_falling_undeformed_takes_the_exact_free_fall_without_a_solve() {
    // Implicit Euler of an unstrained body under gravity alone is rigid free fall,
    // v_{n+1} = v_n + Δt g, x_{n+1} = x_n + Δt v_{n+1} (elastic forces vanish for a
    // translation): each step takes it without a solve, for both models, soft or as
    // stiff as glass (whose translated mesh's elastic forces are round-off of 1e-8 of
    // the momentum), and lands where that recurrence does, to the free flight's
    // tolerance: 1e-7 of the speed, so 1e-7 of the path.
    let (g, v0, dt, steps) = (Vec3::new(0.0, -9.81, 0.0), Vec3::new(1.0, 2.0, 0.0), 1.0 / 60.0, 30);
    for (model, young) in [
        (ElementModel::Linear, 1e7),
        (ElementModel::Corotational, 1e7),
        (ElementModel::Corotational, 7e10),
    ] {
        let settings = BodySettings {
            gravity: g,
            model,
            ..Default::default()
        };
        let mut body = Body::new(
            boxed([1.0, 0.3, 0.3], [6, 2, 2]),
            ElasticMaterial::new(young, 0.22, 2500.0),
            settings,
        )
        .unwrap();
        body.set_velocities(|_, _| v0);
        let x0 = body.center_of_mass();
        let mut flights = 0;
        for _ in 0..steps {
            flights += body.step(dt).unwrap().free_flight as usize;
        }
        assert_eq!(
            flights, steps,
            "{model:?}, E = {young}: {flights} of {steps} steps in free flight"
        );
        let n = steps as f64;
        let expected = x0 + v0 * (n * dt) + g * (dt * dt * n * (n + 1.0) / 2.0);
        let (off, path) = ((body.center_of_mass() - expected).norm(), (expected - x0).norm());
        assert!(
            off <= 1e-7 * path,
            "{model:?}, E = {young}: {off} m from implicit Euler's free fall after {path} m"
        );
        let v = v0 + g * (n * dt);
        for i in 0..body.node_count() {
            let dv = (body.velocity(i) - v).norm();
            assert!(
                dv <= 1e-7 * v.norm(),
                "{model:?}, E = {young}: node {i} moves {dv} m/s off the fall"
            );
        }
    }
    // A body set vibrating deforms, and is solved while it does: implicit Euler damps
    // its vibration away within a quarter second, and only then may it fly.
    let mut body = shaken_bar(g, 1e7, 7);
    body.step(dt).unwrap();
    let start = body.elastic_energy();
    for step in 1..steps {
        let strain = body.elastic_energy();
        let flew = body.step(dt).unwrap().free_flight;
        assert!(
            !flew || strain < 1e-11 * start,
            "step {step} skipped its solve with {strain} J of strain (from {start} J)"
        );
    }
}

#[test]
fn single_mode_decays_by_one_over_sqrt_one_plus_omega_dt_squared() {
    // One free node on three pinned ones: a 3-DOF oscillator whose modes are the
    // eigenvectors of its 3×3 stiffness block (lumped mass is isotropic per node).
    let nodes = vec![Vec3::zeros(), Vec3::x(), Vec3::y(), Vec3::new(0.2, 0.3, 1.0)];
    let mesh = TetMesh::new(nodes, vec![[0, 1, 2, 3]]).unwrap();
    let material = ElasticMaterial::new(1e5, 0.25, 1000.0);
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let k = {
        let body = Body::new(mesh.clone(), material, settings).unwrap();
        let d = body.stiffness().to_dense();
        Matrix3::from_fn(|r, c| d[(9 + r, 9 + c)])
    };
    let m = Body::new(mesh.clone(), material, settings).unwrap().node_mass(3);
    let eig = SymmetricEigen::new(k);
    for mode in 0..3 {
        let omega = (eig.eigenvalues[mode] / m).sqrt();
        let shape = eig.eigenvectors.column(mode).into_owned();
        for omega_dt in [0.1, 1.0, 10.0] {
            let dt = omega_dt / omega;
            let mut body = Body::new(mesh.clone(), material, settings).unwrap();
            body.pin_nodes([0, 1, 2]);
            body.set_velocities(|i, _| if i == 3 { shape } else { Vec3::zeros() });
            let e0 = body.total_energy();
            // Stop while the amplitude is well above round-off of p − x.
            let expected = 1.0 / (1.0 + omega_dt * omega_dt).sqrt();
            let steps = ((10.0 / -expected.log10()) as usize).clamp(1, 20);
            for _ in 0..steps {
                body.step(dt).unwrap();
            }
            // Amplitude ∝ √E; compare the per-step factor over many steps.
            let factor = (body.total_energy() / e0).sqrt().powf(1.0 / steps as f64);
            assert!(
                (factor - expected).abs() < 0.1 * expected,
                "mode {mode}, ωΔt = {omega_dt}: per-step factor {factor:.5} vs {expected:.5}"
            );
        }
    }
}

#[test]
fn rayleigh_alpha_damps_rigid_motion_by_one_over_one_plus_alpha_dt() {
    use bevy_fracture::sim::Damping;
    let (alpha, dt) = (3.0, 0.01);
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let material = ElasticMaterial::new(1e6, 0.3, 1000.0).with_damping(Damping::Rayleigh { alpha, beta: 0.0 });
    let mut body = Body::new(boxed([1.0, 0.5, 0.5], [2, 1, 1]), material, settings).unwrap();
    body.set_velocities(|_, _| Vec3::new(1.0, -2.0, 0.5));
    for _ in 0..10 {
        body.step(dt).unwrap();
    }
    // (M + Δt α M) v' = M v for a uniform velocity (K annihilates translations).
    let expected = (1.0 + alpha * dt).powi(-10);
    for i in 0..body.node_count() {
        let v = body.velocity(i);
        assert!(
            (v - Vec3::new(1.0, -2.0, 0.5) * expected).norm() < 1e-12,
            "node {i}: {v}"
        );
    }
}

#[test]
fn uniform_damping_c_equals_mu_i_drags_each_node_by_mu() {
    use bevy_fracture::sim::Damping;
    // One node free on a pinned base, moving along a stiffness eigenvector: the
    // paper's C = μI adds μ to the node's "mass" term and nothing else.
    let nodes = vec![Vec3::zeros(), Vec3::x(), Vec3::y(), Vec3::new(0.2, 0.3, 1.0)];
    let mesh = TetMesh::new(nodes, vec![[0, 1, 2, 3]]).unwrap();
    let (mu, dt) = (50.0, 1e-3);
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let material = ElasticMaterial::new(1e3, 0.25, 1000.0).with_damping(Damping::Uniform(mu));
    let mut body = Body::new(mesh, material, settings).unwrap();
    body.pin_nodes([0, 1, 2]);
    let m = body.node_mass(3);
    let d = body.stiffness().to_dense();
    let k = Matrix3::from_fn(|r, c| d[(9 + r, 9 + c)]);
    body.set_velocities(|i, _| {
        if i == 3 {
            Vec3::new(0.0, 0.0, 1.0)
        } else {
            Vec3::zeros()
        }
    });
    body.step(dt).unwrap();
    // (m + Δt μ + Δt² K) v' = m v, solved by hand.
    let a = Matrix3::identity() * (m + dt * mu) + k * (dt * dt);
    let expected = a.try_inverse().unwrap() * Vec3::new(0.0, 0.0, m);
    assert!(
        (body.velocity(3) - expected).norm() < 1e-12 * expected.norm(),
        "{} vs {expected}",
        body.velocity(3)
    );
}

#[test]
fn conjugate_gradient_matches_the_direct_solve_to_its_tolerance() {
    use bevy_fracture::sim::LinearSolver;
    let run = |solver| {
        let settings = BodySettings {
            solver,
            ..Default::default()
        };
        let mut body = Body::new(
            boxed([1.0, 0.2, 0.2], [10, 2, 2]),
            ElasticMaterial::new(1e7, 0.3, 1000.0),
            settings,
        )
        .unwrap();
        body.pin_where(|p| p.x < 1e-9);
        for _ in 0..10 {
            body.step(1.0 / 60.0).unwrap();
        }
        body.positions_flat().to_vec()
    };
    let direct = run(LinearSolver::Direct);
    let cg = run(LinearSolver::ConjugateGradient {
        tolerance: 1e-12,
        max_iterations: 5000,
    });
    let rest = boxed([1.0, 0.2, 0.2], [10, 2, 2]);
    let u_max = direct
        .chunks(3)
        .zip(rest.nodes())
        .map(|(p, x)| (Vec3::new(p[0], p[1], p[2]) - x).norm())
        .fold(0.0, f64::max);
    let diff = direct.iter().zip(&cg).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(u_max > 1e-4, "the beam moved ({u_max} m)");
    assert!(diff < 1e-8 * u_max, "CG and Cholesky agree: {diff:e} m of {u_max:e} m");
}

#[test]
fn an_explosion_adds_the_asked_energy_radially_with_no_net_momentum_at_its_centre() {
    use bevy_fracture::sim::mesh::{Resolution, sphere};
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let mesh = sphere(0.5, Resolution::TargetTets(4_000)).unwrap();
    let mut body = Body::new(mesh, ElasticMaterial::new(1e6, 0.3, 1000.0), settings).unwrap();
    let (center, radius, energy) = (Vec3::zeros(), 0.8, 500.0);
    let impulse = body.explosion_for_energy(center, energy, radius);
    let added = body.apply_explosion(center, impulse, radius);
    assert!(
        (added - energy).abs() < 1e-9 * energy,
        "the energy asked for: {added} J"
    );
    body.step(1e-5).unwrap();
    // A tiny step: the kinetic energy is the blast's (implicit Euler keeps nearly all
    // of it over 10 µs), the momentum of a centred blast in a ball nearly zero, and
    // every node moves away from the centre.
    let ke = body.kinetic_energy();
    assert!(
        (ke - energy).abs() < 0.02 * energy,
        "kinetic energy {ke} J after the blast"
    );
    let p: Vec3 = (0..body.node_count())
        .map(|i| body.velocity(i) * body.node_mass(i))
        .sum();
    assert!(p.norm() < 0.05 * impulse, "net momentum {} of {impulse} N·s", p.norm());
    let outward = (0..body.node_count())
        .filter(|&i| body.velocity(i).dot(&body.position(i)) > 0.0)
        .count();
    assert!(
        outward as f64 > 0.95 * body.node_count() as f64,
        "{outward} of {} nodes move outward",
        body.node_count()
    );
}
