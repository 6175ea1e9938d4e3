//! Corotational elements: a rigid 90° rotation costs no elastic force; linear elements
//! feel a spurious one.

use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, ElementModel, Vec3};
use nalgebra::Rotation3;

use crate::boxed;

/// A free 1 m × 0.4 m × 0.2 m block (E = 1 MPa, ν = 0.3) without gravity.
fn block(model: ElementModel) -> Body {
    let settings = BodySettings {
        model,
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    Body::new(
        boxed([1.0, 0.4, 0.2], [5, 2, 1]),
        ElasticMaterial::new(1e6, 0.3, 1000.0),
        settings,
    )
    .unwrap()
}

fn max_force_after_rigid_rotation(model: ElementModel, angle: f64) -> f64 {
    let mut body = block(model);
    let r = Rotation3::from_axis_angle(&Vec3::z_axis(), angle) * Rotation3::from_axis_angle(&Vec3::x_axis(), 0.3);
    body.set_positions(|_, x| r * x + Vec3::new(0.5, -1.0, 2.0));
    body.elastic_forces().iter().map(|f| f.norm()).fold(0.0, f64::max)
}

#[test]
fn rigid_rotation_by_90_degrees_gives_zero_corotated_force_and_a_spurious_linear_one() {
    let angle = std::f64::consts::FRAC_PI_2;
    let linear = max_force_after_rigid_rotation(ElementModel::Linear, angle);
    let corot = max_force_after_rigid_rotation(ElementModel::Corotational, angle);
    // Scale: the force of a 1 % stretch of the same body.
    let mut body = block(ElementModel::Linear);
    body.set_positions(|_, x| Vec3::new(1.01 * x.x, x.y, x.z));
    let stretch = body.elastic_forces().iter().map(|f| f.norm()).fold(0.0, f64::max);
    eprintln!("90° rotation: linear max |f| = {linear:.3e} N, corotational {corot:.3e} N, 1 % stretch {stretch:.3e} N");
    assert!(
        corot < 1e-9 * stretch,
        "corotational force under rigid rotation: {corot:e} N"
    );
    assert!(
        linear > 10.0 * stretch,
        "linear elements feel a spurious force of order 100 % strain: {linear:e} N"
    );
}

#[test]
fn corotational_matches_linear_for_small_deformations() {
    let stretch = |model| {
        let mut body = block(model);
        body.set_positions(|_, x| Vec3::new(x.x * (1.0 + 1e-6) + 1e-7 * x.y, x.y, x.z));
        body.elastic_forces()
    };
    let (l, c) = (stretch(ElementModel::Linear), stretch(ElementModel::Corotational));
    let scale = l.iter().map(|f| f.norm()).fold(0.0, f64::max);
    let diff = l.iter().zip(&c).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    assert!(
        diff < 1e-4 * scale,
        "small strains: the two models agree ({diff:e} vs {scale:e})"
    );
}

#[test]
fn a_spinning_corotational_body_keeps_spinning_and_its_shape_a_linear_one_does_not() {
    // A free body spinning at 2 rad/s for half a turn. Corotational elements keep it
    // spinning near its rest shape; linear elements treat the rotation as strain and
    // fight it. What the corotational body does store is physical: centrifugal strain
    // ρω²L²/E ≈ 1e-3, plus the stretch of implicit Euler's straight-line update
    // p' = p + Δt v (≈ (ωΔt)²/2 per step, which is why the step here is small).
    let run = |model| {
        let mut body = block(model);
        let c = Vec3::new(0.5, 0.2, 0.1);
        body.set_velocities(|_, x| Vec3::z().cross(&(x - c)) * 2.0);
        let k0 = body.kinetic_energy();
        for _ in 0..377 {
            body.step(1.0 / 240.0).unwrap();
        }
        // The long axis, from the two end centroids: it should have turned by π.
        let end = |x0: f64| {
            let nodes = body.mesh().nodes_where(|p| (p.x - x0).abs() < 1e-9);
            nodes.iter().map(|&i| body.position(i as usize)).sum::<Vec3>() / nodes.len() as f64
        };
        let axis = end(1.0) - end(0.0);
        (
            body.kinetic_energy() / k0,
            body.elastic_energy() / k0,
            axis.y.atan2(axis.x),
            axis.norm(),
        )
    };
    let (lin, cor) = (run(ElementModel::Linear), run(ElementModel::Corotational));
    eprintln!(
        "after half a turn (kinetic kept, elastic/kinetic₀, axis angle, axis length): linear {lin:.3?}, corotational {cor:.3?}"
    );
    assert!(cor.0 > 0.9, "corotational keeps spinning: {cor:?}");
    assert!(
        cor.1 < 1e-3,
        "corotational: little strain energy while spinning: {cor:?}"
    );
    assert!((cor.3 - 1.0).abs() < 0.01, "corotational keeps its length: {cor:?}");
    assert!(
        cor.2.cos() < -0.999,
        "corotational has turned by π (2 rad/s × 1.57 s): {cor:?}"
    );
    // An infinitesimal rotation is in K's null space, so linear nodes fly off along
    // their tangents unresisted: the body balloons (length √(1 + (ωt)²) ≈ 3.3).
    assert!(lin.3 > 3.0, "linear elements balloon under rotation: {lin:?}");
}

#[test]
fn corotational_steps_reusing_an_old_factor_match_a_fresh_solve() {
    use bevy_fracture::sim::LinearSolver;
    // A pinned beam swinging down under gravity: rotations change every step.
    let run = |youngs, solver| {
        let settings = BodySettings {
            model: ElementModel::Corotational,
            solver,
            // The exact system: the stale factor preconditions CG on the step's matrix.
            corotated: bevy_fracture::sim::CorotatedSystem::Exact,
            ..Default::default()
        };
        let material = ElasticMaterial::new(youngs, 0.3, 1000.0);
        let mut body = Body::new(boxed([1.0, 0.1, 0.1], [10, 1, 1]), material, settings).unwrap();
        body.pin_where(|p| p.x < 1e-9);
        let refactors = (0..40).filter(|_| body.step(1.0 / 60.0).unwrap().refactored).count();
        (body.positions_flat().to_vec(), refactors)
    };
    let converged = LinearSolver::ConjugateGradient {
        tolerance: 1e-13,
        max_iterations: 20_000,
    };
    for youngs in [3e6, 1e8] {
        let (direct, refactors) = run(youngs, LinearSolver::Direct);
        let (cg, _) = run(youngs, converged);
        let rest = boxed([1.0, 0.1, 0.1], [10, 1, 1]);
        let sag = direct
            .chunks(3)
            .zip(rest.nodes())
            .map(|(p, x)| x.y - p[1])
            .fold(0.0, f64::max);
        let diff = direct.iter().zip(&cg).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        eprintln!("E = {youngs:e}: {refactors} of 40 steps refactored, sag {sag:.2e} m, |direct − CG| = {diff:.2e} m");
        assert!(
            diff < 1e-6 * sag,
            "E = {youngs:e}: reused-factor steps agree with converged CG: {diff:e} m"
        );
        if youngs > 1e7 {
            // Small rotations: the first factor serves every later step.
            assert_eq!(refactors, 1, "E = {youngs:e}");
        }
    }
}

/// A stiff free body spinning at a game time step (glass, 0.2 m cube, ω = 12 rad/s,
/// Δt = 1/60 s: 0.2 rad per step, as a cube tipping over its corner turns) keeps its
/// shape: the step turns it by its exact rotation, so the stress stays at the
/// centrifugal level ρω²L² ≈ 1e4 Pa. Moved along straight lines instead
/// (p' = p + Δt v), it is stretched by (ωΔt)²/2 = 2 % every step: 10⁹ Pa in glass,
/// which cracked cubes that only tumbled.
#[test]
fn a_stiff_body_spinning_at_a_game_time_step_keeps_its_shape_and_its_spin() {
    let settings = BodySettings {
        model: ElementModel::Corotational,
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let mesh = bevy_fracture::sim::mesh::box_lattice(Vec3::repeat(-0.1), Vec3::repeat(0.1), [3; 3]).unwrap();
    let glass = ElasticMaterial::new(70e9, 0.22, 2500.0);
    let mut body = Body::new(mesh, glass, settings).unwrap();
    let omega = Vec3::new(0.3, 1.0, 0.2).normalize() * 12.0;
    body.set_velocities(|_, x| omega.cross(x));
    let (k0, dt) = (body.kinetic_energy(), 1.0 / 60.0);
    let corner = body.position(0);
    let mut peak: f64 = 0.0;
    for _ in 0..60 {
        body.step(dt).unwrap();
        let stress = (0..body.mesh().tet_count())
            .map(|e| body.principal_stress(e).0.abs())
            .fold(0.0, f64::max);
        peak = peak.max(stress);
    }
    let centrifugal = 2500.0 * 144.0 * 0.17 * 0.17;
    assert!(
        peak < 10.0 * centrifugal,
        "peak stress {peak:e} Pa vs centrifugal {centrifugal:e} Pa"
    );
    let k1 = body.kinetic_energy();
    assert!((k1 / k0 - 1.0).abs() < 0.01, "kinetic energy {k0} → {k1} J");
    // It turned by ω t about its centre: the corner is where the rotation puts it.
    let expected = Rotation3::new(omega * 1.0) * corner;
    let at = body.position(0) - body.center_of_mass();
    assert!(
        (at - expected).norm() < 0.01 * 0.2,
        "corner at {at:?}, rotation puts it at {expected:?}"
    );
}

/// A body that turns as a whole has the corotated system `G A Gᵀ` of the unturned
/// one (`G`: the rotation on every node; the mass is unchanged by it), so a factor
/// made before it turned, applied in the turned frame, is its inverse. A stiff cube
/// spinning at 3 rad/s keeps its first factor for 120 steps at one preconditioned
/// iteration a step and ends where converged CG puts it. (Applied unturned, the
/// stale factor took 671 iterations here, and a spinning 10K-tet torus was
/// refactored in 11 of 120 steps.)
#[test]
fn a_body_turning_as_a_whole_keeps_its_factor_and_matches_a_converged_solve() {
    use bevy_fracture::sim::LinearSolver;
    let run = |solver| {
        let settings = BodySettings {
            model: ElementModel::Corotational,
            solver,
            // The exact system: the turned factor preconditions CG on the step's matrix.
            corotated: bevy_fracture::sim::CorotatedSystem::Exact,
            ..Default::default()
        };
        let mesh = bevy_fracture::sim::mesh::box_lattice(Vec3::repeat(-0.1), Vec3::repeat(0.1), [3; 3]).unwrap();
        let mut body = Body::new(mesh, ElasticMaterial::new(70e9, 0.22, 2500.0), settings).unwrap();
        let omega = Vec3::new(0.3, 1.0, 0.2).normalize() * 3.0;
        body.set_velocities(|_, x| omega.cross(x));
        let (mut refactors, mut iterations) = (0, 0);
        for _ in 0..120 {
            let stats = body.step(1.0 / 60.0).unwrap();
            refactors += stats.refactored as usize;
            iterations += stats.iterations;
        }
        (body.positions_flat().to_vec(), refactors, iterations)
    };
    let (direct, refactors, iterations) = run(LinearSolver::Direct);
    let (cg, _, _) = run(LinearSolver::ConjugateGradient {
        tolerance: 1e-13,
        max_iterations: 20_000,
    });
    let diff = direct.iter().zip(&cg).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!(
        "spinning cube: {refactors} of 120 steps refactored, {iterations} iterations, |direct − CG| = {diff:.2e} m"
    );
    assert_eq!(refactors, 1, "only the first step factors");
    assert!(
        iterations <= 2 * 119,
        "{iterations} preconditioned iterations in 119 steps"
    );
    // Each reused-factor solve stops at a relative residual of 1e-8; the corner
    // travels 1 m (3 rad/s × 2 s × 0.17 m): agreement to 1e-7 of that.
    assert!(diff < 1e-7, "turned-frame steps agree with converged CG: {diff:e} m");
}

/// Steps `body` `steps` times by `dt`; returns how many steps refactored and how many
/// solved a lagged system.
fn count_steps(body: &mut Body, steps: usize, dt: f64) -> (usize, usize) {
    let (mut refactors, mut lagged) = (0, 0);
    for _ in 0..steps {
        let stats = body.step(dt).unwrap();
        refactors += stats.refactored as usize;
        lagged += stats.lagged as usize;
    }
    (refactors, lagged)
}

/// With [`CorotatedSystem::Lagged`] the kept factor is the step's matrix: a stiff
/// cube thrown tilted (its elements keep the factor's rotations while it flies) takes
/// one solve a step, no assembly, no CG, and lands where converged CG puts it — the
/// factor is the exact matrix of a body moving as a whole. (Glass at 1/60 s lags
/// only within ~10⁻⁹ rad of the factor, below the rotation search's 10⁻⁷: a spinning
/// cube's elements, found afresh as the centrifugal strain builds, take exact steps
/// about four times in five.)
#[test]
fn a_lagged_system_moves_a_thrown_body_as_converged_solves_do_with_one_solve_a_step() {
    use bevy_fracture::sim::{CorotatedSystem, LinearSolver};
    // A 0.2 m glass cube, tilted, thrown up and sideways.
    let thrown = |settings: BodySettings| {
        let mesh = bevy_fracture::sim::mesh::box_lattice(Vec3::repeat(-0.1), Vec3::repeat(0.1), [3; 3]).unwrap();
        let mut body = Body::new(mesh, ElasticMaterial::new(70e9, 0.22, 2500.0), settings).unwrap();
        let tilt = nalgebra::UnitQuaternion::from_axis_angle(&Vec3::x_axis(), 0.7);
        body.place_rigidly(&tilt, Vec3::zeros(), Vec3::new(0.0, 1.0, 0.0));
        body.set_velocities(|_, _| Vec3::new(1.0, 2.0, 0.5));
        body
    };
    let run = |solver, corotated, free_flight| {
        let mut body = thrown(BodySettings {
            model: ElementModel::Corotational,
            solver,
            corotated,
            free_flight,
            ..Default::default()
        });
        let start = body.position(0);
        let counts = count_steps(&mut body, 120, 1.0 / 60.0);
        let travel = (body.position(0) - start).norm();
        (body.positions_flat().to_vec(), counts, travel)
    };
    // The solvers themselves, without the free-flight shortcut (which takes every
    // step of this throw: below).
    let (lagged, (refactors, single), travel) = run(LinearSolver::Direct, CorotatedSystem::lagged(), false);
    let (cg, _, _) = run(
        LinearSolver::ConjugateGradient {
            tolerance: 1e-13,
            max_iterations: 20_000,
        },
        CorotatedSystem::Exact,
        false,
    );
    let diff = lagged.iter().zip(&cg).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!(
        "thrown cube, lagged: {refactors} refactored, {single} of 120 lagged, corner travelled {travel:.2} m, |lagged − CG| = {diff:.2e} m"
    );
    assert_eq!(
        (refactors, single),
        (1, 119),
        "one factorisation, then one solve a step"
    );
    // Converged CG solves the same linearised step: agreement to 1e-7 of the distance
    // travelled (the solvers' tolerances).
    assert!(
        diff < 1e-7 * travel,
        "lagged steps agree with converged CG: {diff:e} m in {travel} m"
    );
    // The throw is a free flight (the cube moves as a rigid whole under gravity):
    // every step after the first (which factors) takes `v + Δt g` without a solve,
    // and lands where converged CG does within the shortcut's 1e-7 of the path.
    let mut flights = 0;
    let free = {
        let mut body = thrown(BodySettings {
            model: ElementModel::Corotational,
            ..Default::default()
        });
        for _ in 0..120 {
            flights += body.step(1.0 / 60.0).unwrap().free_flight as usize;
        }
        body.positions_flat().to_vec()
    };
    let diff = free.iter().zip(&cg).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!("thrown cube, free flight: {flights} of 120 steps, |free − CG| = {diff:.2e} m");
    assert!(flights >= 119, "{flights} of 120 steps in free flight");
    assert!(
        diff < 1e-7 * travel,
        "free-flight steps agree with converged CG: {diff:e} m in {travel} m"
    );
}

/// Where a lag would not hold the step stable it is not taken: a stiff cantilever
/// (E = 10⁸ Pa, Δt = 1/60 s: Courant number ~10) bending under gravity turns its
/// elements by ~10⁻² rad, far past what its mass holds of a misplaced stiffness, so
/// every step is exact — bit for bit the exact system's.
#[test]
fn a_lagged_system_takes_exact_steps_where_a_lag_would_not_be_stable() {
    use bevy_fracture::sim::CorotatedSystem;
    let run = |corotated| {
        let settings = BodySettings {
            model: ElementModel::Corotational,
            corotated,
            ..Default::default()
        };
        let material = ElasticMaterial::new(1e8, 0.3, 1000.0);
        let mut body = Body::new(boxed([1.0, 0.1, 0.1], [10, 1, 1]), material, settings).unwrap();
        body.pin_where(|p| p.x < 1e-9);
        let counts = count_steps(&mut body, 120, 1.0 / 60.0);
        (body.positions_flat().to_vec(), counts)
    };
    let (exact, _) = run(CorotatedSystem::Exact);
    let (lagged, (_, single)) = run(CorotatedSystem::lagged());
    assert_eq!(single, 0, "no lagged step");
    assert_eq!(lagged, exact, "the exact steps, bit for bit");
}

/// A corotated body's element rotations and stresses are found once per
/// configuration and shared by the fracture criterion and the next step; they must
/// follow every change of the configuration: a stretch, a rigid turn (which must not
/// change the principal stress), a stiffer material (twice the stress of the same
/// strain), a step. Each is compared with a body made afresh in that state.
#[test]
fn element_stresses_follow_every_change_of_positions_and_material() {
    let stretch = |x: &Vec3| Vec3::new(1.01 * x.x, x.y, x.z);
    let fresh = |youngs: f64, f: &dyn Fn(&Vec3) -> Vec3| {
        let settings = BodySettings {
            model: ElementModel::Corotational,
            gravity: Vec3::zeros(),
            ..Default::default()
        };
        let mut b = Body::new(
            boxed([1.0, 0.4, 0.2], [5, 2, 1]),
            ElasticMaterial::new(youngs, 0.3, 1000.0),
            settings,
        )
        .unwrap();
        b.set_positions(|_, x| f(x));
        b
    };
    let tau = |b: &Body| {
        (0..b.mesh().tet_count())
            .map(|e| b.principal_stress(e).0)
            .fold(0.0, f64::max)
    };
    let mut body = block(ElementModel::Corotational);
    assert_eq!(tau(&body), 0.0, "at rest");
    body.set_positions(|_, x| stretch(x));
    let stretched = tau(&body);
    assert_eq!(stretched, tau(&fresh(1e6, &stretch)));
    assert!(stretched > 1e3, "a 1 % stretch of 1 MPa material: {stretched} Pa");
    let turn = nalgebra::UnitQuaternion::from_axis_angle(&Vec3::z_axis(), 0.7);
    body.place_rigidly(&turn, Vec3::zeros(), Vec3::new(0.0, 1.0, 0.0));
    let turned = tau(&body);
    assert!(
        (turned - stretched).abs() < 1e-9 * stretched,
        "{turned} Pa after turning, {stretched} before"
    );
    body.set_material(ElasticMaterial::new(2e6, 0.3, 1000.0)).unwrap();
    let stiffer = tau(&body);
    assert!(
        (stiffer - 2.0 * turned).abs() < 1e-9 * stiffer,
        "{stiffer} Pa, twice {turned}"
    );
    body.step(1e-3).unwrap();
    let positions = body.positions();
    let mut again = fresh(2e6, &|x: &Vec3| *x);
    again.set_positions(|i, _| positions[i]);
    let (stepped, expected) = (tau(&body), tau(&again));
    assert!(
        stepped < stiffer,
        "the stretched block springs back: {stepped} Pa after, {stiffer} before"
    );
    assert!(
        (stepped - expected).abs() < 1e-9 * expected,
        "{stepped} Pa, afresh {expected}"
    );
}
