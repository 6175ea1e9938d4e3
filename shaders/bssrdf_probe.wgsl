// Evaluates every function of bssrdf.wgsl over a grid of inputs, for the device test
// that compares them with the Rust ones. Per sample, two vec4 in:
//   (sigma_s_prime, sigma_a, eta, r), (cos_i, cos_o, cos_phase, g)
// and four vec4 out:
//   (F(cos_i; 1 -> eta), F(cos_i; eta -> 1), F_dr(eta), albedo),
//   (sigma_tr, z_r, z_v, A),
//   (R_d(r), total reflectance, S_d(r, cos_i, cos_o), single scattering),
//   (phase function, refracted cosine of cos_i, reflectance within r, 1 = written).
#import bevy_fracture::bssrdf::{
    Dipole, dipole_disk_reflectance, dipole_new, dipole_rd, dipole_sd, dipole_total_reflectance,
    diffuse_fresnel_reflectance, fresnel_reflectance, henyey_greenstein, refracted_cosine,
    single_scattering,
}

@group(0) @binding(0) var<storage, read> inputs: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> outputs: array<vec4<f32>>;

@compute @workgroup_size(64)
fn probe(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if 2u * i + 1u >= arrayLength(&inputs) {
        return;
    }
    let a = inputs[2u * i];
    let b = inputs[2u * i + 1u];
    let d = dipole_new(a.x, a.y, a.z);
    outputs[4u * i] = vec4(
        fresnel_reflectance(b.x, 1.0, a.z),
        fresnel_reflectance(b.x, a.z, 1.0),
        diffuse_fresnel_reflectance(a.z),
        d.albedo,
    );
    outputs[4u * i + 1u] = vec4(d.sigma_tr, d.z_r, d.z_v, d.a);
    outputs[4u * i + 2u] = vec4(
        dipole_rd(d, a.w),
        dipole_total_reflectance(d),
        dipole_sd(d, a.w, b.x, b.y),
        single_scattering(a.x, a.x + a.y, a.z, b.x, b.y, b.z, b.w),
    );
    outputs[4u * i + 3u] = vec4(henyey_greenstein(b.z, b.w), refracted_cosine(b.x, a.z), dipole_disk_reflectance(d, a.w), 1.0);
}
