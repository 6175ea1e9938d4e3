//! Specular transport through glass-like bodies with the paper's discrete branch
//! choice and Russian roulette (§2.2), on the CPU — the reference the GPU pass is
//! checked against.
//!
//! At every dielectric interface a path splits into reflection (weight R, Fresnel) and
//! refraction (weight T = 1 − R). Up to depth `d_t` both branches are traced. Deeper,
//! one branch is chosen with probability proportional to its weight and its
//! contribution divided by that probability (Horvitz–Thompson), which for a lossless
//! dielectric (R + T = 1) leaves the weight unchanged. Past `d_max` a path is
//! terminated with probability `P_s` and otherwise weighted by 1/(1 − P_s). Every
//! choice keeps the estimator unbiased; `tests/suite/specular.rs` checks that.

use nalgebra::Vector3;

use super::fresnel_reflectance;

type V3 = Vector3<f64>;

/// The knobs of §2.2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpecularSettings {
    /// Depth up to which both branches are traced (`d_t`). Default 2. Each extra level
    /// roughly doubles the rays and lowers the noise.
    pub split_depth: u32,
    /// Depth past which Russian roulette may end a path (`d_max`). Default 8.
    pub roulette_depth: u32,
    /// Termination probability past `d_max` (`P_s`), in [0, 1). Default 0.5.
    pub termination: f64,
    /// Hard depth limit, a safety net against paths trapped by total internal
    /// reflection; with roulette its expected effect is below 1/(1 − P_s)^-(limit −
    /// d_max). Default 64.
    pub max_depth: u32,
}

impl Default for SpecularSettings {
    fn default() -> Self {
        Self {
            split_depth: 2,
            roulette_depth: 8,
            termination: 0.5,
            max_depth: 64,
        }
    }
}

/// A ray hit on a dielectric surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpecularHit {
    /// Distance along the ray.
    pub t: f64,
    /// Unit normal pointing out of the body.
    pub normal: V3,
    /// Index of refraction inside / outside.
    pub eta: f64,
}

/// What the specular tracer needs of a scene.
pub trait SpecularScene {
    /// The nearest hit of the ray `origin + t dir`, `t > 0`.
    fn intersect(&self, origin: &V3, dir: &V3) -> Option<SpecularHit>;
    /// Radiance arriving from the environment along `-dir` (a ray escaping in `dir`).
    fn environment(&self, dir: &V3) -> f64;
}

/// A source of uniform numbers in [0, 1).
pub trait Uniform {
    /// The next number.
    fn next_f64(&mut self) -> f64;
}

/// Counts of the random branch decisions a trace made (for the χ² test of §2.2).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BranchCounts {
    /// Reflection chosen.
    pub reflected: u64,
    /// Refraction chosen.
    pub refracted: u64,
    /// Paths ended by roulette.
    pub terminated: u64,
}

/// Mirror `d` about the plane of normal `n`.
pub fn reflect(d: &V3, n: &V3) -> V3 {
    d - n * (2.0 * d.dot(n))
}

/// Refract `d` (unit) through the interface of normal `n` (unit, against `d`) from
/// index ratio `eta = n_from / n_to`; `None` on total internal reflection.
pub fn refract(d: &V3, n: &V3, eta: f64) -> Option<V3> {
    let cos_i = -d.dot(n);
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i).max(0.0);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some(d * eta + n * (eta * cos_i - cos_t))
}

/// Radiance along the ray `origin + t dir` (`dir` unit), starting at path depth 0.
pub fn trace(
    scene: &impl SpecularScene,
    origin: &V3,
    dir: &V3,
    settings: &SpecularSettings,
    rng: &mut impl Uniform,
    counts: &mut BranchCounts,
) -> f64 {
    trace_at(scene, origin, dir, settings, rng, counts, 0)
}

fn trace_at(
    scene: &impl SpecularScene,
    origin: &V3,
    dir: &V3,
    s: &SpecularSettings,
    rng: &mut impl Uniform,
    counts: &mut BranchCounts,
    depth: u32,
) -> f64 {
    let Some(hit) = scene.intersect(origin, dir) else {
        return scene.environment(dir);
    };
    if depth >= s.max_depth {
        return 0.0;
    }
    let mut weight = 1.0;
    if depth >= s.roulette_depth {
        if rng.next_f64() < s.termination {
            counts.terminated += 1;
            return 0.0;
        }
        weight = 1.0 / (1.0 - s.termination);
    }
    let p = origin + dir * hit.t;
    let entering = dir.dot(&hit.normal) < 0.0;
    let (n, eta_from, eta_to) = if entering {
        (hit.normal, 1.0, hit.eta)
    } else {
        (-hit.normal, hit.eta, 1.0)
    };
    let cos_i = -dir.dot(&n);
    let r = fresnel_reflectance(cos_i, eta_from, eta_to);
    let refracted = refract(dir, &n, eta_from / eta_to);
    let t = if refracted.is_some() { 1.0 - r } else { 0.0 };
    let r = if refracted.is_some() { r } else { 1.0 };
    // Offset the new origins off the surface, to the side each ray travels.
    let eps = 1e-9 * (1.0 + p.norm());
    let reflected_dir = reflect(dir, &n);
    let follow_reflection =
        |rng: &mut _, counts: &mut _| trace_at(scene, &(p + n * eps), &reflected_dir, s, rng, counts, depth + 1);
    let follow_refraction =
        |d: &V3, rng: &mut _, counts: &mut _| trace_at(scene, &(p - n * eps), d, s, rng, counts, depth + 1);
    let radiance = match refracted {
        None => follow_reflection(rng, counts),
        Some(d) if depth < s.split_depth => r * follow_reflection(rng, counts) + t * follow_refraction(&d, rng, counts),
        Some(d) => {
            // Choose with probability ∝ weight; divide by it: (R + T)/R · R = R + T.
            if rng.next_f64() < r / (r + t) {
                counts.reflected += 1;
                (r + t) * follow_reflection(rng, counts)
            } else {
                counts.refracted += 1;
                (r + t) * follow_refraction(&d, rng, counts)
            }
        }
    };
    weight * radiance
}

/// A glass ball: the analytic scene of the furnace test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlassSphere {
    /// Centre.
    pub center: V3,
    /// Radius.
    pub radius: f64,
    /// Index of refraction.
    pub eta: f64,
}

impl GlassSphere {
    /// The nearest hit with `t > 0` (from inside or outside).
    pub fn hit(&self, origin: &V3, dir: &V3) -> Option<SpecularHit> {
        let oc = origin - self.center;
        let b = oc.dot(dir);
        let c = oc.norm_squared() - self.radius * self.radius;
        let disc = b * b - c;
        if disc < 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        let t = [-b - sq, -b + sq]
            .into_iter()
            .find(|&t| t > 1e-9 * (1.0 + self.radius))?;
        let normal = (origin + dir * t - self.center) / self.radius;
        Some(SpecularHit {
            t,
            normal,
            eta: self.eta,
        })
    }
}
