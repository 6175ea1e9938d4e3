//! Contact inside the implicit step (`Body::step_with_contacts`) against analytic
//! obstacles: no penetration, rest, Coulomb friction on a slope, no tunnelling.

use bevy_fracture::sim::contact::{ContactSettings, Obstacle, StaticScene};
use bevy_fracture::sim::mesh::box_lattice;
use bevy_fracture::sim::{Body, BodySettings, Damping, ElasticMaterial, Mat3, Vec3};

const DT: f64 = 1.0 / 60.0;

fn ground(friction: f64) -> StaticScene {
    StaticScene::default().with(
        Obstacle::HalfSpace {
            point: Vec3::zeros(),
            normal: Vec3::y(),
        },
        friction,
        0.0,
    )
}

/// A cube of side `size` with its base at height `base`.
fn cube(size: f64, base: f64, cells: usize, material: ElasticMaterial, gravity: Vec3) -> Body {
    let mesh = box_lattice(
        Vec3::new(-size / 2.0, base, -size / 2.0),
        Vec3::new(size / 2.0, base + size, size / 2.0),
        [cells; 3],
    )
    .unwrap();
    let settings = BodySettings {
        gravity,
        ..Default::default()
    };
    Body::new(mesh, material, settings).unwrap()
}

fn lowest(body: &Body) -> f64 {
    body.surface_positions()
        .iter()
        .map(|p| p.y)
        .fold(f64::INFINITY, f64::min)
}

fn com_velocity(body: &Body) -> Vec3 {
    let m = body.total_mass();
    (0..body.node_count())
        .map(|i| body.velocity(i) * body.node_mass(i))
        .sum::<Vec3>()
        / m
}

#[test]
fn a_dropped_block_comes_to_rest_on_the_ground_without_penetrating() {
    let size = 0.2;
    let material = ElasticMaterial::new(5e6, 0.3, 1000.0).with_damping(Damping::Rayleigh { alpha: 0.0, beta: 0.01 });
    let mut body = cube(size, 0.3, 4, material, Vec3::new(0.0, -9.81, 0.0));
    let (mut scene, settings) = (ground(0.5), ContactSettings::default());
    let mut deepest: f64 = 0.0;
    let mut rest_at = None;
    for step in 0..240 {
        body.step_with_contacts(DT, &mut scene, &settings).unwrap();
        deepest = deepest.max(-lowest(&body));
        let ke = body.kinetic_energy();
        if ke < 1e-6 * body.total_mass() && rest_at.is_none() && step > 20 {
            rest_at = Some(step as f64 * DT);
        }
    }
    // Falling 0.3 m takes 0.25 s; it must be at rest (KE per kg < 1e-6 J) by 1.5 s.
    let rest_at = rest_at.expect("the block never came to rest");
    assert!(rest_at < 1.5, "came to rest only at {rest_at} s");
    assert!(
        deepest < 0.01 * size,
        "penetrated {deepest} m, more than 1 % of its size"
    );
    assert!(body.kinetic_energy() < 1e-6 * body.total_mass());
    // And it stands on the ground, not above it.
    assert!(lowest(&body).abs() < 0.01 * size, "lowest point at {} m", lowest(&body));
}

/// A block resting on the ground: the contact solve started from last step's impulses
/// (`warm_start`) converges in a sweep or so per step where the cold start runs to its
/// cap of sweeps every step (its 25 contacts on one flat face are redundant, so the
/// impulses among them settle slowly from zero), and the block rests in the same place.
#[test]
fn a_warm_started_contact_solve_converges_at_rest_and_rests_where_a_cold_one_does() {
    let size = 0.2;
    let material = ElasticMaterial::new(5e6, 0.3, 1000.0).with_damping(Damping::Rayleigh { alpha: 0.0, beta: 0.01 });
    let run = |warm_start: bool| {
        let mut body = cube(size, 0.0, 4, material, Vec3::new(0.0, -9.81, 0.0));
        let mut scene = ground(0.5);
        let settings = ContactSettings {
            warm_start,
            ..Default::default()
        };
        // Settle first, then count the sweeps of a second at rest.
        for _ in 0..120 {
            body.step_with_contacts(DT, &mut scene, &settings).unwrap();
        }
        let mut sweeps = 0;
        let mut unconverged = 0;
        for _ in 0..60 {
            let (_, report) = body.step_with_contacts(DT, &mut scene, &settings).unwrap();
            sweeps += report.passes;
            unconverged += report.unconverged as usize;
        }
        (body.positions(), sweeps, unconverged)
    };
    let (cold, cold_sweeps, cold_unconverged) = run(false);
    let (warm, warm_sweeps, warm_unconverged) = run(true);
    assert_eq!(
        warm_unconverged, 0,
        "warm started, {warm_unconverged} of 60 solves stopped at the cap"
    );
    assert!(
        4 * warm_sweeps <= cold_sweeps,
        "warm start took {warm_sweeps} sweeps at rest against {cold_sweeps} cold ({cold_unconverged} capped)"
    );
    // A symmetric block on level ground stays where it was put and on the ground; the
    // cold solves' leftovers let it drift.
    let drift = |p: &[Vec3]| (p.iter().sum::<Vec3>() / p.len() as f64).xz().norm();
    let low = |p: &[Vec3]| p.iter().map(|q| q.y).fold(f64::INFINITY, f64::min);
    assert!(
        drift(&warm) < 1e-6,
        "warm started, drifted {} m (cold {} m)",
        drift(&warm),
        drift(&cold)
    );
    assert!(
        low(&warm).abs() < 1e-6,
        "warm started, lowest point at {} m",
        low(&warm)
    );
}

/// Block on a slope: gravity tilted by θ against a level ground is the same problem.
/// Friction `mu`, starting at rest.
fn slide(mu: f64, theta: f64) -> (f64, f64) {
    slide_kinetic(mu, 1.0, theta, 0.0)
}

#[test]
fn static_friction_holds_a_block_on_a_slope_less_steep_than_its_friction_angle() {
    let theta = 20f64.to_radians();
    let (moved, _) = slide(0.6, theta);
    assert!(moved.abs() < 1e-3, "slid {moved} m in 1 s with mu = 0.6 > tan 20°");
}

#[test]
fn a_block_slides_down_a_steeper_slope_with_the_analytic_acceleration() {
    let theta = 20f64.to_radians();
    let mu = 0.2;
    let (moved, accel) = slide(mu, theta);
    let expected = 9.81 * (theta.sin() - mu * theta.cos());
    assert!(moved > 0.3, "slid only {moved} m");
    assert!(
        (accel - expected).abs() < 0.1 * expected,
        "acceleration {accel} m/s², analytic g (sin θ − μ cos θ) = {expected}"
    );
    // Frictionless: g sin θ.
    let (_, free) = slide(0.0, theta);
    let expected = 9.81 * theta.sin();
    assert!(
        (free - expected).abs() < 0.1 * expected,
        "frictionless {free} vs {expected}"
    );
}

/// A stiff block falling at `v` onto ground of restitution `e` (the block's own too,
/// so the combined one is `e`): its highest upward speed after touching, m/s.
fn rebound(e: f64, v: f64) -> f64 {
    let material = ElasticMaterial::new(1e7, 0.3, 1000.0);
    let mut body = cube(0.1, 0.01, 2, material, Vec3::zeros());
    body.set_velocities(|_, _| Vec3::new(0.0, -v, 0.0));
    let mut scene = StaticScene::default().with(
        Obstacle::HalfSpace {
            point: Vec3::zeros(),
            normal: Vec3::y(),
        },
        0.5,
        e,
    );
    let settings = ContactSettings {
        restitution: e,
        ..Default::default()
    };
    let mut up: f64 = 0.0;
    for _ in 0..30 {
        body.step_with_contacts(DT, &mut scene, &settings).unwrap();
        up = up.max(com_velocity(&body).y);
    }
    up
}

#[test]
fn restitution_returns_its_share_of_the_approach_speed_and_slow_contacts_do_not_bounce() {
    // Newton's law of restitution for a body stiff enough to move as one: it leaves
    // at e times the speed it came in with (its own elastic rebound is negligible,
    // the wave crossing it in 1 ms of the 17 ms step).
    let v = 2.0;
    for e in [0.0, 0.5, 0.9] {
        let up = rebound(e, v);
        assert!(
            (up - e * v).abs() < 0.05 * v,
            "restitution {e}: left at {up} m/s after coming in at {v} (expected {})",
            e * v
        );
    }
    // Slower than `bounce_threshold` (0.5 m/s), a contact only stops: no jitter at rest.
    let slow = 0.3;
    let up = rebound(0.9, slow);
    assert!(
        up < 0.01 * slow,
        "came in at {slow} m/s, left at {up} with restitution 0.9"
    );
}

/// Block on a slope (gravity tilted by θ against a level ground) with static
/// friction `mu` and kinetic `ratio · mu`, started sliding down it at `v0`: how far it
/// moves in 1 s and its acceleration over the last half.
fn slide_kinetic(mu: f64, ratio: f64, theta: f64, v0: f64) -> (f64, f64) {
    let g = 9.81;
    let gravity = Vec3::new(g * theta.sin(), -g * theta.cos(), 0.0);
    let material = ElasticMaterial::new(1e7, 0.3, 1000.0);
    let mut body = cube(0.1, 0.0, 2, material, gravity);
    body.set_velocities(|_, _| Vec3::new(v0, 0.0, 0.0));
    let mut scene = ground(mu);
    let settings = ContactSettings {
        friction: mu,
        kinetic_ratio: ratio,
        ..Default::default()
    };
    let x0 = body.center_of_mass().x;
    let mut v_half = 0.0;
    for step in 1..=60 {
        body.step_with_contacts(DT, &mut scene, &settings).unwrap();
        if step == 30 {
            v_half = com_velocity(&body).x;
        }
    }
    let accel = (com_velocity(&body).x - v_half) / 0.5;
    (body.center_of_mass().x - x0, accel)
}

#[test]
fn static_friction_holds_a_block_at_rest_that_kinetic_friction_alone_would_let_slide() {
    // tan 20° = 0.36 lies between the kinetic 0.2 and the static 0.6: at rest the
    // block stays, the kinetic coefficient only rubs a block already sliding.
    let theta = 20f64.to_radians();
    let (moved, _) = slide_kinetic(0.6, 1.0 / 3.0, theta, 0.0);
    assert!(
        moved.abs() < 1e-3,
        "slid {moved} m in 1 s from rest with static mu 0.6 > tan 20°"
    );
}

#[test]
fn a_sliding_block_is_rubbed_by_the_kinetic_coefficient() {
    // Started sliding at 1 m/s on the same slope: with kinetic 0.2 < tan 20° it keeps
    // speeding up at g (sin θ − μ_k cos θ), though the static 0.6 would have held it.
    let theta = 20f64.to_radians();
    let (mu, ratio) = (0.6, 1.0 / 3.0);
    let (moved, accel) = slide_kinetic(mu, ratio, theta, 1.0);
    let expected = 9.81 * (theta.sin() - mu * ratio * theta.cos());
    assert!(moved > 1.0, "slid only {moved} m in 1 s from 1 m/s");
    assert!(
        (accel - expected).abs() < 0.1 * expected,
        "acceleration {accel} m/s², analytic g (sin θ − μ_k cos θ) = {expected}"
    );
}

#[test]
fn a_body_at_50_m_per_s_does_not_pass_through_a_thin_plate() {
    let half = 0.005;
    let mut scene = StaticScene::default().with(
        Obstacle::Cuboid {
            center: Vec3::zeros(),
            half_extents: Vec3::new(2.0, half, 2.0),
            axes: Mat3::identity(),
        },
        0.5,
        0.0,
    );
    let size = 0.1;
    let mut body = cube(
        size,
        0.4,
        2,
        ElasticMaterial::new(1e8, 0.3, 2000.0),
        Vec3::new(0.0, -9.81, 0.0),
    );
    body.set_velocities(|_, _| Vec3::new(0.0, -50.0, 0.0));
    let settings = ContactSettings::default();
    let mut lowest_seen = f64::INFINITY;
    for _ in 0..60 {
        body.step_with_contacts(DT, &mut scene, &settings).unwrap();
        lowest_seen = lowest_seen.min(lowest(&body));
    }
    // 50 m/s × 1/60 s = 0.83 m per step, 80 times the plate's thickness.
    assert!(
        lowest_seen > half - 0.01 * size,
        "lowest point reached {lowest_seen} m; the plate's top is at {half} m"
    );
    assert!(body.center_of_mass().y > 0.0);
}

#[test]
fn contact_adds_no_energy_to_small_stiff_shards_landing_on_corners_and_edges() {
    // The shape of a small fracture fragment: a 2 cm glass cube of 2³ cells (its rest
    // shape tilted, so a corner or an edge lands first), sliding and falling. Its
    // contact nodes are held at different bounds; a stiff body cannot follow those
    // exactly, and an active-set solve of the full system forced it to (elastic
    // energies of 10⁴ J and speeds of 10⁴ m/s on a 20 g shard, with or without
    // friction). The complementarity solution only pushes, so energy can only fall.
    let mut worst = (0.0, String::new());
    for mu in [0.0, 0.5] {
        for a in 0..6 {
            for b in 0..4 {
                for velocity in [Vec3::new(0.5, -0.3, 0.0), Vec3::new(2.0, -1.0, 0.0)] {
                    let rotation =
                        nalgebra::Rotation3::from_euler_angles(0.3 + 0.5 * a as f64, 0.2 + 0.6 * b as f64, 0.7);
                    let cube = box_lattice(Vec3::repeat(-0.01), Vec3::repeat(0.01), [2; 3]).unwrap();
                    let lift = 0.003
                        - cube
                            .nodes()
                            .iter()
                            .map(|p| (rotation * p).y)
                            .fold(f64::INFINITY, f64::min);
                    let nodes = cube
                        .nodes()
                        .iter()
                        .map(|p| rotation * p + Vec3::new(0.0, lift, 0.0))
                        .collect();
                    let mesh = cube.with_nodes(nodes).unwrap();
                    let mut body = Body::new(mesh, ElasticMaterial::glass(), BodySettings::default()).unwrap();
                    body.set_velocities(|_, _| velocity);
                    let settings = ContactSettings {
                        friction: mu,
                        ..Default::default()
                    };
                    let mut scene = ground(mu);
                    let start = body.total_energy();
                    for _ in 0..90 {
                        body.step_with_contacts(DT, &mut scene, &settings).unwrap();
                        let gain = body.total_energy() - start;
                        if gain > worst.0 {
                            worst = (gain, format!("μ {mu}, tilt ({a}, {b}), v {velocity:?}"));
                        }
                    }
                    assert!(lowest(&body) > -2e-4, "sank to {} m ({})", lowest(&body), worst.1);
                }
            }
        }
    }
    // Allowed: round-off and the margin's worth of potential energy (2e-4 J for 20 g).
    let allowed = 1e-3 * 0.02 * 9.81;
    assert!(worst.0 <= allowed, "energy grew by {} J ({})", worst.0, worst.1);
}

/// A glass cube of side `size` started 30 % of it (6 cm for 0.2 m) inside the ground.
fn sunk_block(size: f64) -> Body {
    cube(
        size,
        -0.3 * size,
        2,
        ElasticMaterial::glass(),
        Vec3::new(0.0, -9.81, 0.0),
    )
}

#[test]
fn a_stiff_block_started_inside_the_ground_is_pushed_out_and_stays_on_it() {
    // A fragment can be born overlapping the ground; it must come out on top.
    let size = 0.2;
    let mut body = sunk_block(size);
    let (mut scene, settings) = (ground(0.5), ContactSettings::default());
    let mut lowest_seen = f64::INFINITY;
    for step in 0..120 {
        body.step_with_contacts(DT, &mut scene, &settings).unwrap();
        if step >= 30 {
            lowest_seen = lowest_seen.min(lowest(&body));
        }
    }
    // 6 cm at the push-out speed (2 m/s) takes 2 steps; after half a second it sits
    // on the ground within 1 % of its size, at rest.
    assert!(lowest_seen > -0.01 * size, "lowest point {lowest_seen} m after 0.5 s");
    assert!(lowest(&body) < 0.01 * size, "floats at {} m", lowest(&body));
    assert!(body.kinetic_energy() < 1e-6 * body.total_mass(), "still moving");
}

#[test]
fn a_block_found_inside_the_ground_comes_out_no_faster_than_the_push_out_speed() {
    // The same block 6 cm deep, with the push-out limited to 0.5 m/s: it rises at
    // that speed (0.12 s, 7 steps, to come out), not in one violent kick.
    let size = 0.2;
    let mut body = sunk_block(size);
    let mut scene = ground(0.5);
    let settings = ContactSettings {
        max_push_speed: 0.5,
        ..Default::default()
    };
    let mut fastest: f64 = 0.0;
    for _ in 0..30 {
        body.step_with_contacts(DT, &mut scene, &settings).unwrap();
        fastest = fastest.max(com_velocity(&body).y);
    }
    assert!(
        fastest <= 0.5 * 1.02 && fastest > 0.4,
        "rose at up to {fastest} m/s with the push-out limited to 0.5"
    );
    assert!(
        lowest(&body) > -0.01 * size,
        "lowest point {} m after 0.5 s",
        lowest(&body)
    );
}

#[test]
fn a_shard_without_surface_triangles_lands_on_its_nodes_instead_of_falling_through() {
    // Fracture can leave a sliver of material that no surface triangle reaches; with
    // nothing to collide, it fell forever. It touches by its nodes instead.
    let lattice = box_lattice(Vec3::new(-0.01, 0.05, -0.01), Vec3::new(0.01, 0.07, 0.01), [1; 3]).unwrap();
    let mesh = bevy_fracture::sim::TetMesh::with_surface(
        lattice.nodes().to_vec(),
        lattice.tets().to_vec(),
        Default::default(),
    )
    .unwrap();
    let mut body = Body::new(mesh, ElasticMaterial::glass(), BodySettings::default()).unwrap();
    let (mut scene, settings) = (ground(0.5), ContactSettings::default());
    for _ in 0..90 {
        body.step_with_contacts(DT, &mut scene, &settings).unwrap();
    }
    let low = body.positions().iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    assert!(low.abs() < 2e-4, "lowest node at {low} m after 1.5 s");
    assert!(body.kinetic_energy() < 1e-6 * body.total_mass());
}

/// A glass bar striking a rigid wall end-on (1 m, E = 70 GPa, ν = 0, 2 m/s, at
/// Δt = 1/60 s), `cells` elements along it: the peak compressive stress after the
/// impact step, and the stress an elastic impact gives, ρ c Δv (1D wave theory, Δv the
/// speed the contact took away).
fn bar_impact(cells: usize, impact: bevy_fracture::sim::contact::ImpactStress) -> (f64, f64) {
    let mesh = box_lattice(Vec3::zeros(), Vec3::new(1.0, 0.1, 0.1), [cells, 2, 2]).unwrap();
    let glass = ElasticMaterial::new(70e9, 0.0, 2500.0);
    let settings = BodySettings {
        model: bevy_fracture::sim::ElementModel::Corotational,
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let mut bar = Body::new(mesh, glass, settings).unwrap();
    bar.set_positions(|_, p| p + Vec3::new(0.002, 0.0, 0.0));
    bar.set_velocities(|_, _| Vec3::new(-2.0, 0.0, 0.0));
    let mut wall = StaticScene::default().with(
        Obstacle::HalfSpace {
            point: Vec3::zeros(),
            normal: Vec3::x(),
        },
        0.0,
        0.0,
    );
    let cs = ContactSettings {
        impact,
        ..Default::default()
    };
    let (_, report) = bar.step_with_contacts(1.0 / 60.0, &mut wall, &cs).unwrap();
    let dv = report.impulses.iter().map(|j| j.impulse.x).sum::<f64>() / bar.total_mass();
    let peak = (0..bar.mesh().tet_count())
        .map(|e| -bar.element_stress(e)[(0, 0)])
        .fold(0.0, f64::max);
    (peak, 2500.0 * (70e9f64 / 2500.0).sqrt() * dv)
}

/// At a game's time step the implicit step spreads an impact over 1/60 s, and a
/// stiff body never feels the real impact's stress (a glass torus dropped 1 m did not
/// crack). Analysed over the impact's own duration, 2L/c, the contact impulse gives
/// the bar the 1D impact stress ρ c Δv at its struck end, converging under
/// refinement (measured 0.69 at 20 elements, 0.94 at 80); the step alone gives
/// 1.5 % of it.
#[test]
fn an_impact_analysed_at_its_own_time_scale_gives_the_elastic_impact_stress() {
    use bevy_fracture::sim::contact::ImpactStress;
    let (coarse, reference) = bar_impact(20, ImpactStress::ElasticWave);
    let (fine, _) = bar_impact(80, ImpactStress::ElasticWave);
    let (off, _) = bar_impact(20, ImpactStress::Off);
    eprintln!("ρcΔv {reference:.3e} Pa: 20 cells {coarse:.3e}, 80 cells {fine:.3e}, off {off:.3e}");
    assert!(
        (fine / reference - 1.0).abs() < 0.1,
        "80 cells: {fine:e} vs {reference:e} Pa"
    );
    assert!(
        (coarse / reference - 1.0).abs() < 0.35,
        "20 cells: {coarse:e} vs {reference:e} Pa"
    );
    assert!(
        (fine - reference).abs() < (coarse - reference).abs(),
        "converges under refinement"
    );
    assert!(off < 0.05 * reference, "the step alone: {off:e} Pa");
}
