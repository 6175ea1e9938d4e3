//! The specular estimator of §2.2 is unbiased: a lossless glass ball in a white
//! furnace averages exactly 1 with branch choice and roulette on (and a hard depth cap
//! without roulette falls short, so the test can tell); low-sample frames average to
//! the all-branches reference per region; branch choices follow their probabilities.

use bevy_fracture::render::fresnel_reflectance;
use bevy_fracture::render::specular::{
    BranchCounts, GlassSphere, SpecularHit, SpecularScene, SpecularSettings, Uniform, refract, trace,
};
use nalgebra::Vector3;

use crate::Rng;

type V3 = Vector3<f64>;

impl Uniform for Rng {
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

struct Furnace<F: Fn(&V3) -> f64> {
    ball: GlassSphere,
    sky: F,
}

impl<F: Fn(&V3) -> f64> SpecularScene for Furnace<F> {
    fn intersect(&self, origin: &V3, dir: &V3) -> Option<SpecularHit> {
        self.ball.hit(origin, dir)
    }
    fn environment(&self, dir: &V3) -> f64 {
        (self.sky)(dir)
    }
}

fn ball() -> GlassSphere {
    GlassSphere {
        center: V3::zeros(),
        radius: 1.0,
        eta: 1.5,
    }
}

/// A ray from z = 3 toward the ball, aimed at (x, y, 0) on its disc.
fn camera_ray(x: f64, y: f64) -> (V3, V3) {
    let origin = V3::new(0.0, 0.0, 3.0);
    (origin, (V3::new(x, y, 0.0) - origin).normalize())
}

/// Mean and standard error of `samples` radiance estimates through random points of
/// the unit ball's disc, in `scene`; returns the branch counts too.
fn disc_mean(
    scene: &impl SpecularScene,
    settings: SpecularSettings,
    samples: usize,
    seed: u64,
) -> (f64, f64, BranchCounts) {
    let mut rng = Rng(seed);
    let mut counts = BranchCounts::default();
    let (mut sum, mut sum2) = (0.0, 0.0);
    for _ in 0..samples {
        let (r, phi) = (0.95 * rng.next_f64().sqrt(), std::f64::consts::TAU * rng.next_f64());
        let (o, d) = camera_ray(r * phi.cos(), r * phi.sin());
        let l = trace(scene, &o, &d, &settings, &mut rng, &mut counts);
        sum += l;
        sum2 += l * l;
    }
    let n = samples as f64;
    let mean = sum / n;
    (mean, ((sum2 / n - mean * mean) / (n - 1.0)).max(0.0).sqrt(), counts)
}

/// [`disc_mean`] for the analytic glass ball in a white furnace.
fn furnace_mean(settings: SpecularSettings, samples: usize, seed: u64) -> (f64, f64) {
    let scene = Furnace {
        ball: ball(),
        sky: |_: &V3| 1.0,
    };
    let (mean, se, _) = disc_mean(&scene, settings, samples, seed);
    (mean, se)
}

#[test]
fn a_lossless_glass_ball_in_a_white_furnace_averages_one_with_branch_choice_and_roulette() {
    for (split, roulette, ps) in [(0, 0, 0.5), (1, 3, 0.3), (2, 4, 0.7), (0, 2, 0.9)] {
        let s = SpecularSettings {
            split_depth: split,
            roulette_depth: roulette,
            termination: ps,
            max_depth: 200,
        };
        let (mean, se) = furnace_mean(s, 40_000, 11 + split as u64);
        assert!(
            (mean - 1.0).abs() <= 3.0 * se.max(1e-12),
            "d_t={split} d_max={roulette} P_s={ps}: {mean} ± {se}"
        );
        assert!(se > 0.0, "the estimate is random: {se}");
    }
    // Every branch to depth 40 (no randomness): 1 up to the light still inside.
    let all = SpecularSettings {
        split_depth: 40,
        roulette_depth: 1000,
        termination: 0.0,
        max_depth: 40,
    };
    let (mean, se) = furnace_mean(all, 200, 3);
    assert!(
        (mean - 1.0).abs() < 1e-6 && se < 1e-6,
        "deterministic full splitting: {mean} ± {se}"
    );
}

#[test]
fn capping_the_depth_without_roulette_is_biased_low_and_the_furnace_sees_it() {
    let capped = SpecularSettings {
        split_depth: 0,
        roulette_depth: 1000,
        termination: 0.0,
        max_depth: 2,
    };
    let (mean, se) = furnace_mean(capped, 40_000, 5);
    assert!(
        mean < 1.0 - 3.0 * se,
        "a hard cap loses the light still inside: {mean} ± {se}"
    );
}

#[test]
fn low_sample_frames_average_to_the_all_branches_reference_in_every_region() {
    // An environment with structure, so reflection and refraction see different light.
    let sky = |d: &V3| 0.2 + 0.8 * d.y.max(0.0) + 0.5 * (d.x > 0.3) as u8 as f64;
    let scene = Furnace { ball: ball(), sky };
    // Inside a convex ball only one branch of each split hits the ball again, so
    // splitting everywhere costs linear, not exponential, work.
    let reference = SpecularSettings {
        split_depth: 200,
        roulette_depth: 1000,
        termination: 0.0,
        max_depth: 200,
    };
    let cheap = SpecularSettings {
        split_depth: 0,
        roulette_depth: 2,
        termination: 0.5,
        max_depth: 200,
    };
    let mut rng = Rng(99);
    let mut counts = BranchCounts::default();
    let grid = 4; // 4 × 4 regions over the disc's bounding square
    let (frames, per_region) = (64, 8);
    let mut worst: f64 = 0.0;
    for gy in 0..grid {
        for gx in 0..grid {
            // Fixed sample points per region, traced once exhaustively and many times cheaply.
            let points: Vec<(f64, f64)> = (0..per_region)
                .map(|k| {
                    let u = (gx as f64 + (k as f64 + 0.5) / per_region as f64) / grid as f64;
                    let v = (gy as f64 + ((k * 5 % per_region) as f64 + 0.5) / per_region as f64) / grid as f64;
                    (1.8 * u - 0.9, 1.8 * v - 0.9)
                })
                .collect();
            let exact: f64 = points
                .iter()
                .map(|&(x, y)| {
                    let (o, d) = camera_ray(x, y);
                    trace(&scene, &o, &d, &reference, &mut rng, &mut counts)
                })
                .sum::<f64>()
                / per_region as f64;
            let frame_means: Vec<f64> = (0..frames)
                .map(|_| {
                    points
                        .iter()
                        .map(|&(x, y)| {
                            let (o, d) = camera_ray(x, y);
                            trace(&scene, &o, &d, &cheap, &mut rng, &mut counts)
                        })
                        .sum::<f64>()
                        / per_region as f64
                })
                .collect();
            let mean = frame_means.iter().sum::<f64>() / frames as f64;
            let var = frame_means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (frames as f64 - 1.0);
            let se = (var / frames as f64).sqrt();
            // Šidák-corrected z for 16 regions at 1 % overall: 3.4 standard errors.
            let z = if se > 0.0 {
                (mean - exact).abs() / se
            } else if (mean - exact).abs() < 1e-12 {
                0.0
            } else {
                f64::INFINITY
            };
            worst = worst.max(z);
            assert!(z < 3.4, "region ({gx}, {gy}): {mean} ± {se} vs reference {exact}");
        }
    }
    assert!(counts.reflected > 0 && counts.refracted > 0 && counts.terminated > 0);
    eprintln!("worst region: {worst:.2} standard errors");
}

#[test]
fn branch_choices_follow_their_fresnel_probabilities_chi_squared() {
    // One interface at a fixed angle: the first decision of a d_t = 0 trace picks
    // reflection with probability R(θ). Scene: a single huge ball, so the first hit
    // is the decision point and every later event is counted separately.
    let scene = Furnace {
        ball: GlassSphere {
            center: V3::new(0.0, -1e4, 0.0),
            radius: 1e4,
            eta: 1.5,
        },
        sky: |_: &V3| 1.0,
    };
    let s = SpecularSettings {
        split_depth: 0,
        roulette_depth: 1,
        termination: 1.0 - 1e-12,
        max_depth: 200,
    };
    for angle_deg in [10.0f64, 60.0, 80.0] {
        let theta = angle_deg.to_radians();
        let dir = V3::new(theta.sin(), -theta.cos(), 0.0);
        let origin = V3::new(0.0, 1.0, 0.0) - dir * 2.0;
        let r = fresnel_reflectance(theta.cos(), 1.0, 1.5);
        assert!(refract(&dir, &V3::y(), 1.0 / 1.5).is_some());
        let mut rng = Rng(angle_deg as u64);
        let n = 200_000u64;
        let mut counts = BranchCounts::default();
        for _ in 0..n {
            // Roulette ends every path after the first decision (P_s ≈ 1 from depth 1).
            trace(&scene, &origin, &dir, &s, &mut rng, &mut counts);
        }
        let (obs_r, obs_t) = (counts.reflected as f64, counts.refracted as f64);
        let (exp_r, exp_t) = (n as f64 * r, n as f64 * (1.0 - r));
        let chi2 = (obs_r - exp_r).powi(2) / exp_r + (obs_t - exp_t).powi(2) / exp_t;
        // One degree of freedom; 10.83 is the 0.1 % critical value.
        assert!(
            chi2 < 10.83,
            "θ = {angle_deg}°: χ² = {chi2:.2} (R = {r:.4}, saw {obs_r} of {n})"
        );
        assert_eq!(counts.reflected + counts.refracted, n, "one decision per path");
    }
}

#[test]
fn bvh_traversal_finds_the_same_nearest_hit_as_testing_every_triangle() {
    use bevy_fracture::render::scene::TriangleScene;
    let surface = bevy_fracture::sim::mesh::read_obj_surface(&std::fs::read("assets/trefoil.obj").unwrap()).unwrap();
    let scene = TriangleScene::new(&surface.vertices, &surface.triangles, 1.5, 1.0);
    let mut rng = Rng(2024);
    let mut hits = 0;
    for _ in 0..2_000 {
        // From random points toward random points of the knot, jittered, so most rays
        // hit it and some graze or miss.
        let origin = V3::new(rng.signed(), rng.signed(), rng.signed()) * 1.2;
        let target = surface.vertices[(rng.next_u64() % surface.vertices.len() as u64) as usize];
        let jitter = V3::new(rng.signed(), rng.signed(), rng.signed()) * 0.1;
        let dir = (target + jitter - origin).normalize();
        let (a, b) = (
            scene.intersect(&origin, &dir),
            scene.intersect_brute_force(&origin, &dir),
        );
        assert_eq!(a.map(|h| h.t), b.map(|h| h.t), "ray from {origin} along {dir}");
        hits += a.is_some() as usize;
    }
    assert!(
        hits > 1000 && hits < 2000,
        "most rays hit the knot, some miss ({hits} of 2000)"
    );
}

#[test]
fn a_faceted_glass_ball_of_triangles_in_a_white_furnace_averages_one() {
    use bevy_fracture::render::scene::TriangleScene;
    // Any closed lossless dielectric returns all the light: facets included.
    let s = bevy_fracture::sim::mesh::sphere_surface(1.0, 2);
    let scene = TriangleScene::new(&s.vertices, &s.triangles, 1.5, 1.0);
    let settings = SpecularSettings {
        split_depth: 1,
        roulette_depth: 3,
        termination: 0.5,
        max_depth: 200,
    };
    let (mean, se, counts) = disc_mean(&scene, settings, 20_000, 7);
    assert!((mean - 1.0).abs() <= 3.0 * se, "{mean} ± {se}");
    assert!(counts.terminated > 0 && counts.reflected > 0 && counts.refracted > 0);
}
