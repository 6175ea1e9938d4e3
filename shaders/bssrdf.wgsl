// The BSSRDF of paper §2.1: the dipole of Jensen et al. 2001 and its single-scattering
// term. A function-for-function port of src/render/bssrdf.rs (f32 here, f64 there);
// the device test `wgsl_bssrdf_matches_the_rust_functions_on_the_device` keeps the two
// within 1e-4 relative.
#define_import_path bevy_fracture::bssrdf

const PI: f32 = 3.14159265358979323846;

// Unpolarised Fresnel reflectance for light arriving with cos_i > 0 from the side of
// index eta_i into index eta_t.
fn fresnel_reflectance(cos_i_in: f32, eta_i: f32, eta_t: f32) -> f32 {
    let cos_i = clamp(cos_i_in, 0.0, 1.0);
    let sin_t = eta_i / eta_t * sqrt(max(1.0 - cos_i * cos_i, 0.0));
    if sin_t >= 1.0 {
        return 1.0;
    }
    let cos_t = sqrt(1.0 - sin_t * sin_t);
    let rs = (eta_i * cos_i - eta_t * cos_t) / (eta_i * cos_i + eta_t * cos_t);
    let rp = (eta_t * cos_i - eta_i * cos_t) / (eta_t * cos_i + eta_i * cos_t);
    return 0.5 * (rs * rs + rp * rp);
}

// F_dr(eta) = -1.440/eta^2 + 0.710/eta + 0.668 + 0.0636 eta.
fn diffuse_fresnel_reflectance(eta: f32) -> f32 {
    return -1.440 / (eta * eta) + 0.710 / eta + 0.668 + 0.0636 * eta;
}

struct Dipole {
    albedo: f32,
    sigma_tr: f32,
    z_r: f32,
    z_v: f32,
    a: f32,
    eta: f32,
}

fn dipole_new(sigma_s_prime: f32, sigma_a: f32, eta: f32) -> Dipole {
    let sigma_t = sigma_s_prime + sigma_a;
    let fdr = diffuse_fresnel_reflectance(eta);
    let a = (1.0 + fdr) / (1.0 - fdr);
    let z_r = 1.0 / sigma_t;
    return Dipole(
        sigma_s_prime / sigma_t,
        sqrt(3.0 * sigma_a * sigma_t),
        z_r,
        z_r * (1.0 + 4.0 * a / 3.0),
        a,
        eta,
    );
}

fn dipole_term(d: Dipole, r: f32, z: f32) -> f32 {
    let dist = sqrt(r * r + z * z);
    return z * (d.sigma_tr * dist + 1.0) * exp(-d.sigma_tr * dist) / (dist * dist * dist);
}

// R_d(r), 1/length^2.
fn dipole_rd(d: Dipole, r: f32) -> f32 {
    return d.albedo / (4.0 * PI) * (dipole_term(d, r, d.z_r) + dipole_term(d, r, d.z_v));
}

// The closed-form total diffuse reflectance.
fn dipole_total_reflectance(d: Dipole) -> f32 {
    let s = d.sigma_tr * d.z_r;
    return 0.5 * d.albedo * (1.0 + exp(-(4.0 / 3.0) * d.a * s)) * exp(-s);
}

// Diffuse reflectance within rho of the point of entry, in closed form.
fn dipole_disk_term(d: Dipole, rho: f32, z: f32) -> f32 {
    let dist = sqrt(rho * rho + z * z);
    return z * (exp(-d.sigma_tr * z) / z - exp(-d.sigma_tr * dist) / dist);
}

fn dipole_disk_reflectance(d: Dipole, rho: f32) -> f32 {
    return 0.5 * d.albedo * (dipole_disk_term(d, rho, d.z_r) + dipole_disk_term(d, rho, d.z_v));
}

// Weight of an irradiance sample at distance r in the far field: a smoothstep from 0
// at r1 to 1 at r2.
fn far_weight(r: f32, r1: f32, r2: f32) -> f32 {
    let t = clamp((r - r1) / (r2 - r1), 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

const GAUSS_X: array<f32, 8> = array<f32, 8>(
    -0.9602898564975363, -0.7966664774136267, -0.5255324099163290, -0.1834346424956498,
    0.1834346424956498, 0.5255324099163290, 0.7966664774136267, 0.9602898564975363,
);
const GAUSS_W: array<f32, 8> = array<f32, 8>(
    0.10122853629037626, 0.22238103445337447, 0.3137066458778873, 0.362683783378362,
    0.362683783378362, 0.3137066458778873, 0.22238103445337447, 0.10122853629037626,
);

// Reflectance of the ring r1 < r < r2 weighted by 1 - far_weight (8-point Gauss).
fn dipole_ring_reflectance(d: Dipole, r1: f32, r2: f32) -> f32 {
    let mid = 0.5 * (r1 + r2);
    let half = 0.5 * (r2 - r1);
    var sum = 0.0;
    for (var k = 0u; k < 8u; k++) {
        let r = mid + half * GAUSS_X[k];
        sum += GAUSS_W[k] * dipole_rd(d, r) * (1.0 - far_weight(r, r1, r2)) * 2.0 * PI * r;
    }
    return sum * half;
}

// S_d = F_t(cos_i) R_d(r) F_t(cos_o) / pi, 1/(length^2 sr).
fn dipole_sd(d: Dipole, r: f32, cos_i: f32, cos_o: f32) -> f32 {
    let ft_i = 1.0 - fresnel_reflectance(cos_i, 1.0, d.eta);
    let ft_o = 1.0 - fresnel_reflectance(cos_o, 1.0, d.eta);
    return ft_i * dipole_rd(d, r) * ft_o / PI;
}

// Henyey-Greenstein phase function, 1/sr.
fn henyey_greenstein(cos_theta: f32, g: f32) -> f32 {
    let denom = 1.0 + g * g - 2.0 * g * cos_theta;
    return (1.0 - g * g) / (4.0 * PI * denom * sqrt(denom));
}

fn refracted_cosine(cos_outside: f32, eta: f32) -> f32 {
    let c = clamp(cos_outside, 0.0, 1.0);
    return sqrt(max(1.0 - (1.0 - c * c) / (eta * eta), 0.0));
}

// Single scattering below a flat surface lit by a distant source: radiance per unit
// irradiance normal to the beam, 1/sr.
fn single_scattering(
    sigma_s: f32,
    sigma_t: f32,
    eta: f32,
    cos_i: f32,
    cos_o: f32,
    cos_phase: f32,
    g: f32,
) -> f32 {
    let ft_i = 1.0 - fresnel_reflectance(cos_i, 1.0, eta);
    let ft_o = 1.0 - fresnel_reflectance(cos_o, 1.0, eta);
    let geometry = refracted_cosine(cos_o, eta) / refracted_cosine(cos_i, eta);
    let sigma_tc = sigma_t * (1.0 + geometry);
    return sigma_s * ft_i * ft_o * henyey_greenstein(cos_phase, g) / sigma_tc;
}
