//! The dipole diffusion BSSRDF of Jensen et al. 2001 (paper §2.1).
//!
//! `R_d(r) = α′/(4π) [ z_r (σ_tr d_r + 1) e^{−σ_tr d_r} / d_r³ + z_v (σ_tr d_v + 1) e^{−σ_tr d_v} / d_v³ ]`
//! with `σ_t′ = σ_s′ + σ_a`, `α′ = σ_s′/σ_t′`, `σ_tr = √(3 σ_a σ_t′)`, `z_r = 1/σ_t′`,
//! `z_v = z_r (1 + 4A/3)`, `A = (1 + F_dr)/(1 − F_dr)`, `d_{r,v} = √(r² + z_{r,v}²)`.
//! The paper prints `σ′_i` for `σ_t′` and `z_v = l_u(1 + 4/3A)`; this is the standard
//! form (REFERENCES.md), which the closed-form total reflectance checks.
//!
//! Accuracy: the dipole assumes a semi-infinite, flat, homogeneous medium. It is exact
//! for none of a fractured body's pieces; it overestimates the light a fragment thinner
//! than a few mean free paths (`1/σ_t′`) returns, since light that would leave through
//! the far side is counted as re-emitted.

/// Unpolarised Fresnel reflectance of a dielectric interface, for light arriving with
/// `cos_i = cos θ_i > 0` from the side of index `eta_i` into index `eta_t`.
pub fn fresnel_reflectance(cos_i: f64, eta_i: f64, eta_t: f64) -> f64 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let sin_t = eta_i / eta_t * (1.0 - cos_i * cos_i).max(0.0).sqrt();
    if sin_t >= 1.0 {
        return 1.0; // total internal reflection
    }
    let cos_t = (1.0 - sin_t * sin_t).sqrt();
    let rs = (eta_i * cos_i - eta_t * cos_t) / (eta_i * cos_i + eta_t * cos_t);
    let rp = (eta_t * cos_i - eta_i * cos_t) / (eta_t * cos_i + eta_i * cos_t);
    0.5 * (rs * rs + rp * rp)
}

/// The diffuse Fresnel reflectance `F_dr(η) = −1.440/η² + 0.710/η + 0.668 + 0.0636 η`
/// (Egan & Hilgeman's fit, as in Jensen et al. 2001), η = n_inside / n_outside.
pub fn diffuse_fresnel_reflectance(eta: f64) -> f64 {
    -1.440 / (eta * eta) + 0.710 / eta + 0.668 + 0.0636 * eta
}

/// The dipole of one colour channel: everything `R_d` needs, precomputed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dipole {
    /// Reduced albedo α′ = σ_s′ / σ_t′.
    pub albedo: f64,
    /// Effective transport coefficient σ_tr = √(3 σ_a σ_t′), 1/length.
    pub sigma_tr: f64,
    /// Depth of the real source z_r = 1/σ_t′ (one mean free path), length.
    pub z_r: f64,
    /// Height of the virtual source above the surface z_v = z_r (1 + 4A/3), length.
    pub z_v: f64,
    /// Boundary mismatch A = (1 + F_dr)/(1 − F_dr).
    pub a: f64,
    /// Relative index of refraction η.
    pub eta: f64,
}

impl Dipole {
    /// The dipole of a medium with reduced scattering `sigma_s_prime` and absorption
    /// `sigma_a` (both 1/length, same unit) and relative index `eta`.
    pub fn new(sigma_s_prime: f64, sigma_a: f64, eta: f64) -> Self {
        let sigma_t = sigma_s_prime + sigma_a;
        let fdr = diffuse_fresnel_reflectance(eta);
        let a = (1.0 + fdr) / (1.0 - fdr);
        let z_r = 1.0 / sigma_t;
        Self {
            albedo: sigma_s_prime / sigma_t,
            sigma_tr: (3.0 * sigma_a * sigma_t).sqrt(),
            z_r,
            z_v: z_r * (1.0 + 4.0 * a / 3.0),
            a,
            eta,
        }
    }

    /// Diffuse reflectance `R_d(r)`: exitance at distance `r` from a unit incident
    /// flux, 1/length².
    pub fn rd(&self, r: f64) -> f64 {
        let term = |z: f64| {
            let d = (r * r + z * z).sqrt();
            z * (self.sigma_tr * d + 1.0) * (-self.sigma_tr * d).exp() / (d * d * d)
        };
        self.albedo / (4.0 * std::f64::consts::PI) * (term(self.z_r) + term(self.z_v))
    }

    /// Total diffuse reflectance `∫₀^∞ R_d(r) 2πr dr` in closed form:
    /// `(α′/2)(1 + e^{−(4/3) A √(3(1−α′))}) e^{−√(3(1−α′))}` (1 without absorption).
    pub fn total_reflectance(&self) -> f64 {
        // √(3(1 − α′)) = σ_tr / σ_t′, without the cancellation of 1 − α′ near α′ = 1.
        let s = self.sigma_tr * self.z_r;
        0.5 * self.albedo * (1.0 + (-(4.0 / 3.0) * self.a * s).exp()) * (-s).exp()
    }

    /// Diffuse reflectance within distance `rho` of the point of entry,
    /// `∫₀^ρ R_d(r) 2πr dr` in closed form:
    /// `(α′/2) Σ_{z ∈ {z_r, z_v}} z (e^{−σ_tr z}/z − e^{−σ_tr d}/d)`, `d = √(ρ² + z²)`
    /// (each term of `R_d · 2πr` is the derivative of `−α′ z e^{−σ_tr d} / (2d)` in r).
    /// Tends to [`Dipole::total_reflectance`] as ρ → ∞. The renderer takes the light
    /// that enters within ρ of a shaded point from this, so irradiance samples sparser
    /// than the mean free path do not show as spots.
    pub fn disk_reflectance(&self, rho: f64) -> f64 {
        let term = |z: f64| {
            let d = (rho * rho + z * z).sqrt();
            z * ((-self.sigma_tr * z).exp() / z - (-self.sigma_tr * d).exp() / d)
        };
        0.5 * self.albedo * (term(self.z_r) + term(self.z_v))
    }

    /// Diffuse reflectance of the ring `r1 < r < r2` about the point of entry weighted
    /// by the falling smoothstep `1 − w(r)`, `w = t²(3 − 2t)`, `t = (r − r1)/(r2 − r1)`:
    /// the part of the ring the renderer's near field covers (its irradiance samples
    /// cover the rest, weighted by `w`, so the two blend without a seam). Eight-point
    /// Gauss–Legendre.
    pub fn ring_reflectance(&self, r1: f64, r2: f64) -> f64 {
        let (mid, half) = (0.5 * (r1 + r2), 0.5 * (r2 - r1));
        GAUSS_8
            .iter()
            .map(|&(x, w)| {
                let r = mid + half * x;
                w * self.rd(r) * (1.0 - far_weight(r, r1, r2)) * 2.0 * std::f64::consts::PI * r
            })
            .sum::<f64>()
            * half
    }

    /// The diffusion term `S_d = (1/π) F_t(η, ω_i) R_d(r) F_t(η, ω_o)` for light
    /// entering at `cos_i` and leaving at `cos_o` (cosines to the normal, outside),
    /// distance `r` apart, 1/(length² sr).
    pub fn sd(&self, r: f64, cos_i: f64, cos_o: f64) -> f64 {
        let ft = |c: f64| 1.0 - fresnel_reflectance(c, 1.0, self.eta);
        ft(cos_i) * self.rd(r) * ft(cos_o) / std::f64::consts::PI
    }
}

/// Eight-point Gauss–Legendre nodes and weights on [−1, 1].
const GAUSS_8: [(f64, f64); 8] = [
    (-0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
    (-0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (-0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
];

/// Weight of an irradiance sample at distance `r` in the far field: 0 inside `r1`, 1
/// past `r2`, a smoothstep between.
pub fn far_weight(r: f64, r1: f64, r2: f64) -> f64 {
    let t = ((r - r1) / (r2 - r1)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The Henyey–Greenstein phase function `p(cos θ) = (1 − g²) / (4π (1 + g² − 2g cos θ)^{3/2})`,
/// 1/sr, for the cosine of the scattering angle between the propagation directions
/// before and after scattering; `g` is the mean cosine (0: isotropic).
pub fn henyey_greenstein(cos_theta: f64, g: f64) -> f64 {
    let denom = 1.0 + g * g - 2.0 * g * cos_theta;
    (1.0 - g * g) / (4.0 * std::f64::consts::PI * denom * denom.sqrt())
}

/// Cosine to the normal of a ray refracted into a medium of relative index `eta` from
/// one arriving with `cos_outside` (Snell's law).
pub fn refracted_cosine(cos_outside: f64, eta: f64) -> f64 {
    let c = cos_outside.clamp(0.0, 1.0);
    (1.0 - (1.0 - c * c) / (eta * eta)).max(0.0).sqrt()
}

/// Single scattering below a flat surface lit by a distant source (Jensen et al. 2001,
/// eq. 4, the term the dipole leaves out): the radiance leaving toward the viewer per
/// unit irradiance normal to the beam, 1/sr,
/// `L_o⁽¹⁾ / E = σ_s F_t(η, ω_i) F_t(η, ω_o) p(ω_i′·ω_o′) / σ_tc`, `σ_tc = σ_t (1 + G)`,
/// `G = |n·ω_o′| / |n·ω_i′|` — the integral `∫₀^∞ e^{−σ_tc s} ds` along the refracted
/// view ray in closed form. `sigma_s`, `sigma_t` in 1/length (any unit: the result
/// does not depend on it), `cos_i`, `cos_o` the cosines of the light and view
/// directions to the outward normal (outside, in (0, 1]), `cos_phase` the cosine of
/// the scattering angle between the refracted light's and the refracted view ray's
/// propagation directions, `g` the phase function's mean cosine.
pub fn single_scattering(sigma_s: f64, sigma_t: f64, eta: f64, cos_i: f64, cos_o: f64, cos_phase: f64, g: f64) -> f64 {
    let ft = |c: f64| 1.0 - fresnel_reflectance(c, 1.0, eta);
    let geometry = refracted_cosine(cos_o, eta) / refracted_cosine(cos_i, eta);
    let sigma_tc = sigma_t * (1.0 + geometry);
    sigma_s * ft(cos_i) * ft(cos_o) * henyey_greenstein(cos_phase, g) / sigma_tc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diffuse_fresnel_at_1_3_matches_the_tabulated_value() {
        // REFERENCES.md: η = 1.3 gives F_dr ≈ 0.4448 and A ≈ 2.602.
        let fdr = diffuse_fresnel_reflectance(1.3);
        assert!((fdr - 0.4448).abs() < 1e-4, "{fdr}");
        assert!((Dipole::new(1.0, 0.01, 1.3).a - 2.602).abs() < 1e-3);
    }

    #[test]
    fn fresnel_is_four_percent_at_normal_incidence_on_glass_and_total_past_critical() {
        assert!((fresnel_reflectance(1.0, 1.0, 1.5) - 0.04).abs() < 1e-12);
        assert_eq!(fresnel_reflectance(0.5, 1.5, 1.0), 1.0); // θ = 60° > 41.8°
        assert!((fresnel_reflectance(0.0, 1.0, 1.5) - 1.0).abs() < 1e-12);
    }
}
