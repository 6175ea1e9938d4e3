// The ray tracer of paper §2 on the GPU: a port of src/render/tracer.rs, which
// documents the method and the data layout. Two entry points, dispatched in order:
// `irradiance` (one invocation per irradiance sample) and `render` (one per pixel).
#import bevy_fracture::bssrdf::{
    Dipole, dipole_disk_reflectance, dipole_new, dipole_rd, dipole_ring_reflectance, far_weight,
    fresnel_reflectance, single_scattering,
}

const PI: f32 = 3.14159265358979323846;
const LEAF: u32 = 0xffffffffu;
const EPS: f32 = 1e-4;
const INF: f32 = 3.4e38;
const KIND_DIFFUSE: u32 = 0u;
const KIND_GLASS: u32 = 1u;
const STACK: u32 = 16u;

struct Params {
    image: vec4<u32>,       // width, height, samples per pixel, seed
    depth: vec4<u32>,       // d_t, d_max, hard limit, irradiance samples
    roulette: vec4<u32>,    // P_s (f32 bits), first tree node in `samples`, gather θ (f32 bits), tree nodes
    eye: vec4<f32>,         // position, tan(fov / 2)
    forward: vec4<f32>,
    right: vec4<f32>,
    up: vec4<f32>,
    light_dir: vec4<f32>,   // toward the light
    light: vec4<f32>,       // irradiance
    environment: vec4<f32>, // radiance
    depth_out: vec4<u32>,   // x = 1: write 1 + NDC depth of the first hit into alpha; y: top-level BVH nodes
    clip_from_world: mat4x4<f32>,
}

@group(0) @binding(0) var<storage, read> params: Params;
@group(0) @binding(1) var<storage, read> nodes: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read> triangles: array<vec4<u32>>;
@group(0) @binding(3) var<storage, read> materials: array<vec4<u32>>;
@group(0) @binding(4) var<storage, read> bodies: array<vec4<u32>>;
// Irradiance samples (two vectors each), then their trees (two vectors a node).
@group(0) @binding(5) var<storage, read> samples: array<vec4<u32>>;
// Irradiance per sample, then per tree node the sum of area x irradiance below it.
@group(0) @binding(6) var<storage, read_write> irradiance: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> image: array<vec4<f32>>;

fn v3(w: vec4<u32>) -> vec3<f32> {
    return bitcast<vec3<f32>>(w.xyz);
}

// PCG-RXS-M-XS 32: the output permutation of the LCG state.
fn permute(state: u32) -> u32 {
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn advance(state: u32) -> u32 {
    return state * 747796405u + 2891336453u;
}

// The PCG hash, for seeding a stream per pixel and sample.
fn pcg(v: u32) -> u32 {
    return permute(advance(v));
}

var<private> rng_state: u32;
// Distance to the surface the last primary ray hit (INF if none).
var<private> primary_t: f32;

fn rng_next() -> f32 {
    rng_state = advance(rng_state);
    return f32(permute(rng_state) >> 8u) / 16777216.0;
}

struct Hit {
    t: f32,
    tri: u32,
    normal: vec3<f32>,
}

fn hit_triangle(tri: u32, o: vec3<f32>, d: vec3<f32>, t_max: f32, best: ptr<function, Hit>) -> bool {
    let a = v3(triangles[3u * tri]);
    let b = v3(triangles[3u * tri + 1u]);
    let c = v3(triangles[3u * tri + 2u]);
    let e1 = b - a;
    let e2 = c - a;
    let pv = cross(d, e2);
    let det = dot(e1, pv);
    if abs(det) < 1e-20 {
        return false;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = dot(s, pv) * inv;
    if u < 0.0 || u > 1.0 {
        return false;
    }
    let q = cross(s, e1);
    let v = dot(d, q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let dist = dot(e2, q) * inv;
    if dist > EPS && dist < t_max {
        *best = Hit(dist, tri, normalize(cross(e1, e2)));
        return true;
    }
    return false;
}

fn slab(lo: vec3<f32>, hi: vec3<f32>, o: vec3<f32>, inv: vec3<f32>, t_max: f32) -> bool {
    var t0 = 0.0;
    var t1 = t_max;
    for (var k = 0u; k < 3u; k++) {
        let a = (lo[k] - o[k]) * inv[k];
        let b = (hi[k] - o[k]) * inv[k];
        let near = select(b, a, a < b);
        let far = select(a, b, a < b);
        if near > t0 {
            t0 = near;
        }
        if far < t1 {
            t1 = far;
        }
    }
    return t0 <= t1;
}

// Nearest hit closer than t_max (tri = LEAF if none): the top level over the bodies,
// then each hit body's own BVH, both depth-first with skip pointers.
fn intersect(o: vec3<f32>, d: vec3<f32>, t_max: f32) -> Hit {
    var best = Hit(t_max, LEAF, vec3(0.0));
    let inv = 1.0 / d;
    var top = 0u;
    while top < params.depth_out.y {
        let ta = nodes[2u * top];
        let tb = nodes[2u * top + 1u];
        if ta.w == LEAF {
            let range = bodies[2u * ta.x + 1u];
            var index = range.x;
            while index < range.y {
                let a = nodes[2u * index];
                let b = nodes[2u * index + 1u];
                if a.w == LEAF {
                    hit_triangle(a.x, o, d, best.t, &best);
                    index = b.w;
                } else if slab(v3(a), v3(b), o, inv, best.t) {
                    index = a.w;
                } else {
                    index = b.w;
                }
            }
            top = tb.w;
        } else if slab(v3(ta), v3(tb), o, inv, best.t) {
            top = ta.w;
        } else {
            top = tb.w;
        }
    }
    return best;
}

fn visible(p: vec3<f32>, l: vec3<f32>) -> bool {
    return intersect(p, l, INF).tri == LEAF;
}

fn reflect_dir(d: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    return d - n * (2.0 * dot(d, n));
}

// Refraction from index ratio eta = n_from / n_to; w = 0 on total internal reflection.
fn refract_dir(d: vec3<f32>, n: vec3<f32>, eta: f32) -> vec4<f32> {
    let cos_i = -dot(d, n);
    let sin2_t = eta * eta * max(1.0 - cos_i * cos_i, 0.0);
    if sin2_t >= 1.0 {
        return vec4(0.0);
    }
    let cos_t = sqrt(1.0 - sin2_t);
    return vec4(d * eta + n * (eta * cos_i - cos_t), 1.0);
}

@compute @workgroup_size(64)
fn irradiance_samples(@builtin(global_invocation_id) id: vec3<u32>) {
    let j = id.x;
    if j >= params.depth.w {
        return;
    }
    let p = v3(samples[2u * j]);
    let nw = samples[2u * j + 1u];
    let n = v3(nw);
    let m = materials[4u * nw.w];
    let eta = bitcast<f32>(m.y);
    let ft_env = bitcast<f32>(m.z);
    let l = params.light_dir.xyz;
    let cos = dot(n, l);
    var e = params.environment.xyz * (PI * ft_env);
    if cos > 0.0 && visible(p + n * EPS, l) {
        e += params.light.xyz * (cos * (1.0 - fresnel_reflectance(cos, 1.0, eta)));
    }
    irradiance[j] = vec4(e, 1.0);
}

fn tree_node(i: u32) -> vec4<u32> {
    return samples[params.roulette.y + 2u * i];
}

fn tree_node_b(i: u32) -> vec4<u32> {
    return samples[params.roulette.y + 2u * i + 1u];
}

// Per tree node, the sum of area x irradiance of the samples below it (the leaves in
// [i, exit), depth-first).
@compute @workgroup_size(64)
fn clusters(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.roulette.w {
        return;
    }
    var sum = vec3(0.0);
    let exit = tree_node_b(i).y;
    for (var k = i; k < exit; k++) {
        if tree_node(k).w == LEAF {
            let j = tree_node_b(k).z;
            sum += irradiance[j].xyz * bitcast<f32>(samples[2u * j].w);
        }
    }
    irradiance[params.depth.w + i] = vec4(sum, 1.0);
}

fn rd3(d0: Dipole, d1: Dipole, d2: Dipole, r: f32) -> vec3<f32> {
    return vec3(dipole_rd(d0, r), dipole_rd(d1, r), dipole_rd(d2, r));
}

fn shade(hit: Hit, p: vec3<f32>, d: vec3<f32>) -> vec3<f32> {
    let m = triangles[3u * hit.tri].w;
    let body = triangles[3u * hit.tri + 1u].w;
    let mw = materials[4u * m];
    let kind = mw.x;
    let eta = bitcast<f32>(mw.y);
    let a = v3(materials[4u * m + 1u]);
    let sa = v3(materials[4u * m + 2u]);
    let l = params.light_dir.xyz;
    let e_light = params.light.xyz;
    let env = params.environment.xyz;
    let n = select(hit.normal, -hit.normal, dot(hit.normal, d) > 0.0);
    let cos_l = dot(n, l);
    let lit = cos_l > 0.0 && visible(p + n * EPS, l);
    if kind == KIND_DIFFUSE {
        var e = env * PI;
        if lit {
            e += e_light * cos_l;
        }
        return a * e / PI;
    }
    let cos_o = clamp(-dot(d, n), 0.0, 1.0);
    let ft_o = 1.0 - fresnel_reflectance(cos_o, 1.0, eta);
    let bw = bodies[2u * body];
    var out = vec3(0.0);
    let ti = refract_dir(-l, n, 1.0 / eta);
    let tv = refract_dir(d, n, 1.0 / eta);
    let ti_dir = select(-n, ti.xyz, ti.w > 0.0);
    let tv_dir = select(-n, tv.xyz, tv.w > 0.0);
    let cos_phase = dot(ti_dir, -tv_dir);
    let near = bitcast<f32>(bw.z);
    var e_here = env * (PI * bitcast<f32>(mw.z));
    if lit {
        e_here += e_light * (cos_l * (1.0 - fresnel_reflectance(cos_l, 1.0, eta)));
    }
    let d0 = dipole_new(a.x, sa.x, eta);
    let d1 = dipole_new(a.y, sa.y, eta);
    let d2 = dipole_new(a.z, sa.z, eta);
    // The far field: walk the body's sample tree, taking a cluster whole when it is
    // small as seen from here and clear of the near field.
    let theta = bitcast<f32>(params.roulette.z);
    let dipole_term = (mw.w & 1u) != 0u;
    let single_term = (mw.w & 2u) != 0u;
    var far = vec3(0.0);
    if bw.y > 0u && dipole_term {
        var index = bw.w;
        let end = bodies[2u * body + 1u].z;
        while index < end {
            let n0 = tree_node(index);
            let n1 = tree_node_b(index);
            if n0.w == LEAF {
                let j = n1.z;
                let r = length(v3(n0) - p);
                if r > near {
                    let weight = far_weight(r, near, 2.0 * near) * bitcast<f32>(samples[2u * j].w);
                    far += rd3(d0, d1, d2, r) * irradiance[j].xyz * weight;
                }
                index = n1.y;
                continue;
            }
            let dist = length(v3(n0) - p);
            let radius = bitcast<f32>(n1.x);
            if radius < theta * dist && dist - radius >= 2.0 * near {
                far += rd3(d0, d1, d2, dist) * irradiance[params.depth.w + index].xyz;
                index = n1.y;
            } else {
                index = n0.w;
            }
        }
    }
    var dipoles = array<Dipole, 3>(d0, d1, d2);
    for (var c = 0u; c < 3u; c++) {
        let near_field = dipole_disk_reflectance(dipoles[c], near)
            + dipole_ring_reflectance(dipoles[c], near, 2.0 * near);
        let sum = e_here[c] * near_field + far[c];
        if dipole_term {
            out[c] = ft_o * sum / PI;
        }
        if lit && single_term {
            out[c] += e_light[c] * single_scattering(a[c], a[c] + sa[c], eta, cos_l, cos_o, cos_phase, 0.0);
        }
    }
    return out + env * fresnel_reflectance(cos_o, 1.0, eta);
}

struct Ray {
    o: vec3<f32>,
    depth: u32,
    d: vec3<f32>,
    w: vec3<f32>,
}

fn radiance(origin: vec3<f32>, dir: vec3<f32>) -> vec3<f32> {
    let d_t = params.depth.x;
    let d_max = params.depth.y;
    let max_depth = params.depth.z;
    let p_s = bitcast<f32>(params.roulette.x);
    let env = params.environment.xyz;
    var stack: array<Ray, STACK>;
    var top = 1u;
    stack[0] = Ray(origin, 0u, dir, vec3(1.0));
    var total = vec3(0.0);
    while top > 0u {
        top -= 1u;
        let ray = stack[top];
        let o = ray.o;
        let d = ray.d;
        var w = ray.w;
        let depth = ray.depth;
        let hit = intersect(o, d, INF);
        if depth == 0u {
            primary_t = select(hit.t, INF, hit.tri == LEAF);
        }
        if hit.tri == LEAF {
            total += w * env;
            continue;
        }
        let p = o + d * hit.t;
        let m = triangles[3u * hit.tri].w;
        let mw = materials[4u * m];
        if mw.x != KIND_GLASS {
            total += w * shade(hit, p, d);
            continue;
        }
        let eta = bitcast<f32>(mw.y);
        if depth >= max_depth {
            continue;
        }
        if depth >= d_max {
            if rng_next() < p_s {
                continue;
            }
            w /= 1.0 - p_s;
        }
        let entering = dot(d, hit.normal) < 0.0;
        let n = select(-hit.normal, hit.normal, entering);
        let n_from = select(eta, 1.0, entering);
        let n_to = select(1.0, eta, entering);
        let r = fresnel_reflectance(-dot(d, n), n_from, n_to);
        let reflected = Ray(p + n * EPS, depth + 1u, reflect_dir(d, n), w);
        let t = refract_dir(d, n, n_from / n_to);
        if t.w == 0.0 {
            stack[top] = reflected;
            top += 1u;
        } else {
            let refracted = Ray(p - n * EPS, depth + 1u, t.xyz, w);
            if depth < d_t {
                stack[top] = Ray(refracted.o, refracted.depth, refracted.d, w * (1.0 - r));
                stack[top + 1u] = Ray(reflected.o, reflected.depth, reflected.d, w * r);
                top += 2u;
            } else if rng_next() < r {
                stack[top] = reflected;
                top += 1u;
            } else {
                stack[top] = refracted;
                top += 1u;
            }
        }
    }
    return total;
}

@compute @workgroup_size(8, 8)
fn render(@builtin(global_invocation_id) id: vec3<u32>) {
    let width = params.image.x;
    let height = params.image.y;
    if id.x >= width || id.y >= height {
        return;
    }
    let pixel = id.y * width + id.x;
    let spp = params.image.z;
    let aspect = f32(width) / f32(height);
    let tan_half = params.eye.w;
    var sum = vec3(0.0);
    // The nearest surface any sample's primary ray hit, for the depth the pass
    // composites by.
    var nearest = INF;
    var nearest_dir = params.forward.xyz;
    for (var s = 0u; s < spp; s++) {
        rng_state = pcg(pixel ^ pcg(s + pcg(params.image.w)));
        let u = rng_next();
        let v = rng_next();
        let sx = (2.0 * (f32(id.x) + u) / f32(width) - 1.0) * tan_half * aspect;
        let sy = (1.0 - 2.0 * (f32(id.y) + v) / f32(height)) * tan_half;
        let d = normalize(params.forward.xyz + params.right.xyz * sx + params.up.xyz * sy);
        sum += radiance(params.eye.xyz, d);
        if primary_t < nearest {
            nearest = primary_t;
            nearest_dir = d;
        }
    }
    // Alpha: 1, or (when asked) 1 + the NDC depth (reverse Z) of that surface.
    var alpha = 1.0;
    if params.depth_out.x == 1u && nearest < INF {
        let clip = params.clip_from_world * vec4(params.eye.xyz + nearest_dir * nearest, 1.0);
        alpha = 1.0 + clamp(clip.z / clip.w, 0.0, 1.0);
    }
    image[pixel] = vec4(sum / f32(spp), alpha);
}
