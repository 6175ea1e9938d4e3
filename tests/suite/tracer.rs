//! The CPU reference tracer (which the WGSL tracer matches, see `gpu_render`): its
//! specular estimator with branch choice and Russian roulette is unbiased, and its
//! subsurface scattering returns the dipole's reflectance on a flat lit surface.

use bevy_fracture::render::specular::SpecularSettings;
use bevy_fracture::render::{
    Camera, DirectionalLight, RenderScene, RenderedImage, ScatteringMaterial, SurfaceMaterial, TraceSettings,
    render_cpu,
};

use crate::render_scenes::{add_glass_ball, add_ground};

fn settings(split: u32, roulette: u32, p_s: f64, max_depth: u32, spp: u32, seed: u32) -> TraceSettings {
    TraceSettings {
        samples_per_pixel: spp,
        seed,
        specular: SpecularSettings {
            split_depth: split,
            roulette_depth: roulette,
            termination: p_s,
            max_depth,
        },
        ..Default::default()
    }
}

fn looking_at_the_ball(size: u32) -> Camera {
    Camera {
        eye: [0.0, 0.05, 0.3],
        target: [0.0, 0.05, 0.0],
        up: [0.0, 1.0, 0.0],
        vertical_fov_deg: 22.0,
        width: size,
        height: size,
    }
}

/// Mean of the pixels' first channel and its standard error (pixels as samples).
fn mean_and_error(image: &RenderedImage) -> (f64, f64) {
    let v: Vec<f64> = image.pixels.iter().map(|p| p[0] as f64).collect();
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

fn white_furnace() -> RenderScene {
    let dark = DirectionalLight {
        direction: [0.0, 1.0, 0.0],
        irradiance: [0.0; 3],
    };
    let mut scene = RenderScene::new(dark, [1.0; 3]);
    add_glass_ball(&mut scene, [0.0, 0.05, 0.0], 0.04, 4, 1.5);
    scene
}

#[test]
fn a_lossless_glass_ball_in_a_white_furnace_averages_one_with_branch_choice_and_roulette() {
    // Every path ends in the white environment (radiance 1) or is ended by roulette,
    // whose survivors carry 1/(1 − P_s): each pixel's expectation is 1. One branch is
    // chosen from the first hit, roulette from depth 2. The ball is finely faceted
    // (5,120 faces): facets trap some rays by total internal reflection for many
    // bounces, and roulette at every such bounce gives those paths weights 2^k with
    // probability 2^−k — a heavy tail whose sample mean sits below 1 more often than
    // not (the coarser 320-face ball misses by 4–6 standard errors at 16K samples,
    // though 180K samples bring it back within one). 262K samples here.
    let image = render_cpu(
        &white_furnace(),
        &looking_at_the_ball(64),
        &settings(0, 2, 0.5, 400, 64, 1),
    );
    let (mean, se) = mean_and_error(&image);
    assert!(se > 0.0, "roulette makes noise");
    assert!((mean - 1.0).abs() < 3.0 * se, "mean {mean} ± {se}");
}

#[test]
fn capping_the_depth_without_roulette_is_biased_low_and_the_furnace_sees_it() {
    // Ending every path at depth 3 drops the light of paths reflected inside the ball.
    let image = render_cpu(
        &white_furnace(),
        &looking_at_the_ball(24),
        &settings(3, 64, 0.5, 3, 2, 11),
    );
    let (mean, se) = mean_and_error(&image);
    assert!(mean < 1.0 - 3.0 * se.max(1e-6), "mean {mean} ± {se}");
}

/// Per 3×3-pixel region of a 12×12 image: the mean over `k` frames and its standard
/// error.
fn region_means(scene: &RenderScene, k: u32, s: impl Fn(u32) -> TraceSettings) -> Vec<(f64, f64)> {
    let frames: Vec<RenderedImage> = (0..k)
        .map(|i| render_cpu(scene, &looking_at_the_ball(12), &s(i)))
        .collect();
    let mut out = Vec::new();
    for ry in 0..4 {
        for rx in 0..4 {
            let value = |f: &RenderedImage| {
                let mut sum = 0.0;
                for y in 3 * ry..3 * ry + 3 {
                    for x in 3 * rx..3 * rx + 3 {
                        let p = f.pixels[y * 12 + x];
                        sum += (p[0] + p[1] + p[2]) as f64;
                    }
                }
                sum / 27.0
            };
            let v: Vec<f64> = frames.iter().map(value).collect();
            let mean = v.iter().sum::<f64>() / k as f64;
            let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (k as f64 - 1.0);
            out.push((mean, (var / k as f64).sqrt()));
        }
    }
    out
}

#[test]
fn low_sample_frames_average_to_the_all_branches_reference_in_every_region() {
    // A glass ball on a lit ground: the cheap estimator (one branch from the first hit,
    // roulette from depth 2) against tracing every branch to the same depth limit.
    let mut scene = crate::render_scenes::lit_scene();
    add_ground(&mut scene, 0.3);
    add_glass_ball(&mut scene, [0.0, 0.045, 0.0], 0.045, 4, 1.5);
    let cheap = region_means(&scene, 32, |i| settings(0, 2, 0.5, 8, 4, 100 + i));
    let reference = region_means(&scene, 8, |i| settings(8, 8, 0.5, 8, 4, 900 + i));
    let mut worst: f64 = 0.0;
    for (r, ((m, e), (mr, er))) in cheap.iter().zip(&reference).enumerate() {
        let se = (e * e + er * er).sqrt();
        worst = worst.max((m - mr).abs() / se.max(1e-12));
        assert!(
            (m - mr).abs() <= 3.0 * se + 1e-9,
            "region {r}: {m:.5} ± {e:.5} vs reference {mr:.5} ± {er:.5}"
        );
    }
    eprintln!("largest difference: {worst:.2} standard errors over 16 regions");
}

/// A 1 m wide, 5 cm thick slab of `m` with its top in `n` × `n` quads (the irradiance
/// samples), lit straight down, seen straight down: far from the edges the multiple
/// scattering is F_t R_d,total F_t E / π, plus single scattering and the reflected
/// (black) environment. Returns the worst relative error over channels and pixels.
fn flat_slab_error(m: ScatteringMaterial, n: usize, theta: f64) -> f64 {
    let light = DirectionalLight {
        direction: [0.0, 1.0, 0.0],
        irradiance: [1.0; 3],
    };
    let mut scene = RenderScene::new(light, [0.0; 3]);
    let h = 0.5;
    let (mut v, mut t) = (Vec::new(), Vec::new());
    for j in 0..=n {
        for i in 0..=n {
            v.push([-h + i as f64 / n as f64, 0.0, -h + j as f64 / n as f64]);
        }
    }
    for j in 0..n {
        for i in 0..n {
            let a = (j * (n + 1) + i) as u32;
            let (b, c, d) = (a + 1, a + n as u32 + 2, a + n as u32 + 1);
            t.push([a, c, b]);
            t.push([a, d, c]);
        }
    }
    let corner = |k: usize| [0, n, (n + 1) * (n + 1) - 1, n * (n + 1)][k] as u32;
    let base = v.len() as u32;
    for p in [[-h, -0.05, -h], [h, -0.05, -h], [h, -0.05, h], [-h, -0.05, h]] {
        v.push(p);
    }
    let top = [corner(0), corner(1), corner(2), corner(3)];
    let bottom = [base, base + 1, base + 2, base + 3];
    t.push([bottom[0], bottom[1], bottom[2]]);
    t.push([bottom[0], bottom[2], bottom[3]]);
    for k in 0..4 {
        let (a, b) = (k, (k + 1) % 4);
        t.push([top[a], bottom[a], bottom[b]]);
        t.push([top[a], bottom[b], top[b]]);
    }
    let material = SurfaceMaterial::Scattering(m);
    scene.add_body(&v, &t, &[], material, material);
    let camera = Camera {
        eye: [0.0, 1.0, 0.0],
        target: [0.0, 0.0, 0.0],
        up: [0.0, 0.0, -1.0],
        vertical_fov_deg: 2.0,
        width: 4,
        height: 4,
    };
    let s = TraceSettings {
        gather_accuracy: theta,
        ..settings(2, 8, 0.5, 16, 1, 0)
    };
    let image = render_cpu(&scene, &camera, &s);
    let mut worst: f64 = 0.0;
    for c in 0..3 {
        let d = m.dipole(c);
        let ft = 1.0 - bevy_fracture::render::fresnel_reflectance(1.0, 1.0, m.eta);
        let single = bevy_fracture::render::single_scattering(
            m.sigma_s_prime[c],
            m.sigma_s_prime[c] + m.sigma_a[c],
            m.eta,
            1.0,
            1.0,
            -1.0,
            0.0,
        );
        let expected = ft * d.total_reflectance() * ft / std::f64::consts::PI + single;
        for p in &image.pixels {
            worst = worst.max((p[c] as f64 - expected).abs() / expected);
        }
    }
    worst
}

#[test]
fn a_flat_lit_scattering_surface_returns_the_dipoles_total_reflectance() {
    // Marble at metre scale (mean free path 0.46 mm against 62 mm samples): the near
    // field carries it all.
    let near = flat_slab_error(ScatteringMaterial::marble(), 16, 0.3);
    assert!(near < 2e-3, "marble: {near}");
    // A material whose diffusion length (17 mm) is about the sample spacing (16 mm):
    // much of the light comes from the far field, blended with the near field over
    // r1…2 r1, through the sample tree — exact (θ = 0) and with clusters (θ = 0.3).
    let translucent = ScatteringMaterial {
        mm_per_unit: 50.0,
        ..ScatteringMaterial::measured([2.0; 3], [0.2; 3])
    };
    let exact = flat_slab_error(translucent, 64, 0.0);
    let clustered = flat_slab_error(translucent, 64, 0.3);
    eprintln!("flat slab: marble {near:.1e}, translucent {exact:.1e} (θ = 0), {clustered:.1e} (θ = 0.3)");
    assert!(exact < 2e-3, "translucent, every sample: {exact}");
    assert!(clustered < 1e-2, "translucent, θ = 0.3: {clustered}");
}

#[test]
fn the_hierarchical_subsurface_gather_converges_to_the_direct_sum() {
    // The cracked block lit from above, in marble scaled to be translucent (a mean
    // free path of 2.3 cm in the 10 cm block, as if it were 5 mm across), so light
    // entering far from a point matters: clusters are taken whole when ρ < θ d. The
    // image at θ = 0 sums every sample; coarser θ must stay close and get closer as θ
    // shrinks.
    let mut scene = crate::render_scenes::lit_scene();
    let translucent = ScatteringMaterial {
        mm_per_unit: 20.0,
        ..ScatteringMaterial::marble()
    };
    crate::render_scenes::add_cracked_marble_block_of(&mut scene, SurfaceMaterial::Scattering(translucent));
    let camera = crate::render_scenes::camera(32, 24);
    let at = |theta: f64| TraceSettings {
        gather_accuracy: theta,
        ..settings(1, 4, 0.5, 8, 1, 3)
    };
    let exact = render_cpu(&scene, &camera, &at(0.0));
    let mean = exact.mean();
    let errors: Vec<f64> = [0.6, 0.3, 0.1]
        .iter()
        .map(|&t| render_cpu(&scene, &camera, &at(t)).rmse(&exact) / mean)
        .collect();
    eprintln!("relative RMSE at θ = 0.6, 0.3, 0.1: {errors:?}");
    assert!(errors[1] < 1e-2, "θ = 0.3: {}", errors[1]);
    assert!(errors[2] <= errors[1] && errors[1] <= errors[0], "{errors:?}");
}

#[test]
fn a_refitted_bvh_sees_a_deformed_body_as_a_rebuilt_one_does() {
    // The same bodies moved and stretched, same triangles: packing with the cache
    // refits last frame's BVH shapes instead of building new ones, and the image is the
    // one a fresh build gives. A new body gets a BVH of its own; the ground, added
    // without a key, is built every time.
    use bevy_fracture::render::{BvhCache, render_cpu_cached};
    let s = bevy_fracture::sim::mesh::sphere_surface(0.04, 2);
    let frame = |stretch: f64, shift: f64| {
        let mut scene = crate::render_scenes::lit_scene();
        crate::render_scenes::add_ground(&mut scene, 0.3);
        let v: Vec<[f64; 3]> = s
            .vertices
            .iter()
            .map(|p| [p.x * stretch + shift, p.y / stretch + 0.05, p.z])
            .collect();
        let glass = SurfaceMaterial::Glass { eta: 1.5 };
        let marble = SurfaceMaterial::Scattering(ScatteringMaterial::marble());
        scene.add_keyed_body(1, &v, &s.triangles, &[], glass, glass);
        let w: Vec<[f64; 3]> = v.iter().map(|p| [p[0] + 0.1, p[1], p[2] - 0.05]).collect();
        scene.add_keyed_body(2, &w, &s.triangles, &[], marble, marble);
        scene
    };
    let camera = crate::render_scenes::camera(32, 24);
    let s8 = settings(2, 8, 0.5, 12, 2, 5);
    let mut cache = BvhCache::default();
    let _ = render_cpu_cached(&frame(1.0, 0.0), &mut cache, &camera, &s8);
    assert_eq!((cache.rebuilt, cache.refitted), (3, 0));
    let moved = frame(1.3, 0.02);
    let (refitted, _) = render_cpu_cached(&moved, &mut cache, &camera, &s8);
    assert_eq!((cache.rebuilt, cache.refitted), (1, 2));
    let (fresh, _) = render_cpu_cached(&moved, &mut BvhCache::default(), &camera, &s8);
    assert!(refitted.rmse(&fresh) < 1e-6 * fresh.mean(), "{}", refitted.rmse(&fresh));
    // A fragment appears: it and the ground are built, the two balls refitted.
    let mut cracked = frame(1.3, 0.02);
    let extra = [[0.0, 0.2, 0.0], [0.01, 0.2, 0.0], [0.0, 0.21, 0.0]];
    cracked.add_keyed_body(
        3,
        &extra,
        &[[0, 1, 2]],
        &[],
        SurfaceMaterial::Glass { eta: 1.5 },
        SurfaceMaterial::Glass { eta: 1.5 },
    );
    let _ = render_cpu_cached(&cracked, &mut cache, &camera, &s8);
    assert_eq!((cache.rebuilt, cache.refitted), (2, 2));
}

#[test]
fn branch_choices_and_roulette_follow_their_probabilities_chi_squared() {
    // The tracer's own decisions (the ones the GPU mirrors), binned by the Fresnel
    // reflectance that set each branch's odds: Pearson's χ² over the bins and the
    // roulette is below the 0.1 % critical value of its degrees of freedom.
    let image_and_stats = bevy_fracture::render::render_cpu_with_stats(
        &white_furnace(),
        &looking_at_the_ball(48),
        &settings(0, 2, 0.4, 200, 16, 21),
    );
    let d = image_and_stats.1.decisions;
    let (chi2, dof) = d.chi_squared();
    let choices: f64 = d.branches.iter().map(|b| b[0]).sum();
    eprintln!(
        "χ² = {chi2:.1} over {dof} degrees of freedom, {choices} branch choices, {} roulette decisions",
        d.roulette[0]
    );
    assert!(
        choices > 10_000.0 && d.roulette[0] > 1_000.0,
        "enough decisions to test"
    );
    assert!(dof >= 5, "the decisions span several bins of R: {dof}");
    // χ² critical values at p = 0.001 for 5…11 degrees of freedom.
    let critical = [20.52, 22.46, 24.32, 26.12, 27.88, 29.59, 31.26][dof.min(11) - 5];
    assert!(chi2 < critical, "χ² = {chi2} ≥ {critical} ({dof} dof)");
}

#[test]
fn the_dipole_and_single_scattering_can_be_drawn_alone_and_add_up_to_both() {
    // The cracked marble block lit from above against a black sky: the image with both
    // terms is the sum of the images with each alone.
    use bevy_fracture::render::ScatteringModel;
    let render = |model: ScatteringModel| {
        let mut scene = RenderScene::new(crate::render_scenes::lit_scene().light, [0.0; 3]);
        let m = SurfaceMaterial::Scattering(ScatteringMaterial {
            model,
            mm_per_unit: 50.0,
            ..ScatteringMaterial::marble()
        });
        crate::render_scenes::add_cracked_marble_block_of(&mut scene, m);
        render_cpu(
            &scene,
            &crate::render_scenes::camera(24, 16),
            &settings(1, 4, 0.5, 8, 1, 2),
        )
    };
    let (both, dipole, single) = (
        render(ScatteringModel::Both),
        render(ScatteringModel::DipoleOnly),
        render(ScatteringModel::SingleOnly),
    );
    let mut lit = 0;
    for ((b, d), s) in both.pixels.iter().zip(&dipole.pixels).zip(&single.pixels) {
        for c in 0..3 {
            assert!(
                (b[c] - d[c] - s[c]).abs() <= 1e-6 * b[c].max(1e-3),
                "{b:?} vs {d:?} + {s:?}"
            );
        }
        lit += (d[0] > 0.0 && s[0] > 0.0) as usize;
    }
    assert!(lit > 20, "both terms light the block: {lit} pixels");
}
