//! The ray tracer of paper §2, on the CPU: the reference the GPU pass
//! (`shaders/trace.wgsl`) is checked against, and a ground truth for users.
//!
//! One scene format serves both: every number the GPU reads is packed here
//! ([`RenderScene::packed`]) and the CPU tracer reads the same f32 values (computing in
//! f64), walks the same flattened BVH in the same order and draws the same random
//! numbers, so the two images differ only by f32 round-off (and, rarely, a branch
//! choice that round-off flips).
//!
//! What it computes, per pixel and sample (a jittered pinhole ray):
//! - **Glass** ([`SurfaceMaterial::Glass`]): specular reflection and refraction with
//!   Fresnel weights. Both branches are traced up to depth `d_t`; deeper, one is chosen
//!   with probability ∝ its weight and divided by it; past `d_max`, Russian roulette
//!   ends a path with probability `P_s` and weights survivors by 1/(1 − P_s) (§2.2).
//! - **Subsurface scattering** ([`SurfaceMaterial::Scattering`]): the dipole's `S_d`
//!   integrated over the body's surface, crack faces included. The far field is a sum
//!   over irradiance samples (one per triangle, at its centroid, weighted by its area,
//!   lit by the light through a shadow ray and by the environment); the light entering
//!   within r1 (four times the samples' median radius) of the shaded point is the
//!   irradiance there times the dipole's closed-form reflectance of that disk
//!   ([`Dipole::disk_reflectance`]), and the two blend over r1…2 r1 by a smoothstep
//!   ([`Dipole::ring_reflectance`], [`far_weight`]) — so a material whose mean free
//!   path is far below the sample spacing (marble at metre scale: 0.46 mm) is not drawn
//!   as spots, and a flat lit surface returns `R_d,total · E` (0.1 % when the diffusion
//!   length spans a sample, see the tests). Plus single scattering of the
//!   light at the shaded point and the Fresnel-reflected environment. The far-field sum
//!   is direct (every sample of the body for every shaded point, O(samples)); the
//!   hierarchical gather of Jensen & Buhler 2002 is not done yet.
//! - **Diffuse** ([`SurfaceMaterial::Diffuse`]): Lambertian, lit the same way.
//!
//! Limits: rays leave a surface offset by 1e-4 scene units (and ignore hits closer
//! than that), which suits bodies from a centimetre to tens of metres; shadow rays
//! treat glass as opaque; the environment lights diffuse and
//! scattering surfaces unoccluded; the dipole assumes a flat semi-infinite medium, so
//! it overestimates the light returned by fragments thinner than a few mean free paths
//! (`1/σ_t′`, 0.4 mm for marble) — light that would leave through the far side is
//! re-emitted at the near one.

use bvh::aabb::{Aabb, Bounded};
use bvh::bounding_hierarchy::BHShape;
use bvh::bvh::Bvh;
use nalgebra::{Point3, Vector3};

use super::ScatteringMaterial;
use super::bssrdf::{Dipole, far_weight, fresnel_reflectance, single_scattering};
use super::specular::SpecularSettings;
use super::specular::{reflect, refract};

type V3 = Vector3<f64>;

/// How a surface is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SurfaceMaterial {
    /// Lambertian with reflectance `albedo` per channel (linear RGB, in [0, 1]).
    Diffuse {
        /// Reflectance per channel.
        albedo: [f64; 3],
    },
    /// A clear dielectric (glass, ice): specular reflection and refraction only.
    Glass {
        /// Index of refraction (inside / outside). Glass 1.5, ice 1.31.
        eta: f64,
    },
    /// A translucent material drawn with the dipole BSSRDF and single scattering.
    Scattering(ScatteringMaterial),
}

/// A distant light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionalLight {
    /// Unit direction toward the light.
    pub direction: [f64; 3],
    /// Irradiance on a surface facing the light, per channel (W/m², or any unit the
    /// image is read in).
    pub irradiance: [f64; 3],
}

/// A pinhole camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Eye position.
    pub eye: [f64; 3],
    /// Point looked at.
    pub target: [f64; 3],
    /// Up direction (need not be orthogonal to the view).
    pub up: [f64; 3],
    /// Vertical field of view, degrees. Default 40.
    pub vertical_fov_deg: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

/// The sampling knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceSettings {
    /// Samples (jittered primary rays) per pixel. Default 4.
    pub samples_per_pixel: u32,
    /// Seed of the random numbers; frames with different seeds are independent.
    pub seed: u32,
    /// Branch splitting depth `d_t`, roulette depth `d_max`, termination `P_s`, and the
    /// hard depth limit (see [`SpecularSettings`]); `d_t` is capped at 14 (the GPU's
    /// ray stack holds 16).
    pub specular: SpecularSettings,
    /// Opening angle of the hierarchical subsurface gather: a cluster of irradiance
    /// samples of radius ρ at distance d is taken as one when ρ < θ d. 0 sums every
    /// sample (exact, O(samples) per shaded point); default 0.3. `bench render`
    /// measures its cost and error.
    pub gather_accuracy: f64,
}

impl Default for TraceSettings {
    fn default() -> Self {
        Self {
            samples_per_pixel: 4,
            seed: 0,
            specular: SpecularSettings::default(),
            gather_accuracy: 0.3,
        }
    }
}

/// An RGBA image, row-major from the top-left, linear radiance.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Per pixel: mean radiance per channel, and 1 in alpha where the pixel was
    /// written.
    pub pixels: Vec<[f32; 4]>,
}

impl RenderedImage {
    /// Root-mean-square difference of the RGB channels against `other`.
    pub fn rmse(&self, other: &RenderedImage) -> f64 {
        let n = self.pixels.len().max(1) * 3;
        let sum: f64 = self
            .pixels
            .iter()
            .zip(&other.pixels)
            .flat_map(|(a, b)| (0..3).map(move |c| (a[c] as f64 - b[c] as f64).powi(2)))
            .sum();
        (sum / n as f64).sqrt()
    }

    /// 8-bit sRGB pixels (RGB): radiance times `exposure`, clamped to [0, 1], sRGB
    /// transfer curve.
    pub fn to_srgb8(&self, exposure: f64) -> Vec<u8> {
        let encode = |x: f64| {
            let x = (x * exposure).clamp(0.0, 1.0);
            let s = if x <= 0.003_130_8 {
                12.92 * x
            } else {
                1.055 * x.powf(1.0 / 2.4) - 0.055
            };
            (s * 255.0 + 0.5) as u8
        };
        self.pixels
            .iter()
            .flat_map(|p| [encode(p[0] as f64), encode(p[1] as f64), encode(p[2] as f64)])
            .collect()
    }

    /// Writes the image as an 8-bit sRGB PNG (see [`RenderedImage::to_srgb8`]).
    pub fn write_png(&self, path: impl AsRef<std::path::Path>, exposure: f64) -> std::io::Result<()> {
        let file = std::io::BufWriter::new(std::fs::File::create(path)?);
        let mut encoder = png::Encoder::new(file, self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(&self.to_srgb8(exposure))
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)
    }

    /// Mean of the RGB channels over all pixels.
    pub fn mean(&self) -> f64 {
        let n = self.pixels.len().max(1) * 3;
        self.pixels
            .iter()
            .map(|p| p[0] as f64 + p[1] as f64 + p[2] as f64)
            .sum::<f64>()
            / n as f64
    }
}

/// Material kinds as the shader numbers them.
const KIND_DIFFUSE: u32 = 0;
const KIND_GLASS: u32 = 1;
const KIND_SCATTERING: u32 = 2;
/// Marks a BVH node as a leaf (the `bvh` crate's convention).
const LEAF: u32 = u32::MAX;
/// Depth cap of `d_t` (the GPU's ray stack holds 16 entries).
pub const MAX_SPLIT_DEPTH: u32 = 14;

/// One triangle with the node index the `bvh` crate keeps on it while building.
#[derive(Debug, Clone)]
pub(super) struct Tri {
    pub(super) v: [V3; 3],
    pub(super) node: usize,
}

impl Bounded<f64, 3> for Tri {
    fn aabb(&self) -> Aabb<f64, 3> {
        let lo = self.v[0].inf(&self.v[1]).inf(&self.v[2]);
        let hi = self.v[0].sup(&self.v[1]).sup(&self.v[2]);
        Aabb::with_bounds(Point3::from(lo), Point3::from(hi))
    }
}

impl BHShape<f64, 3> for Tri {
    fn set_bh_node_index(&mut self, index: usize) {
        self.node = index;
    }
    fn bh_node_index(&self) -> usize {
        self.node
    }
}

/// The scene's data as the GPU reads it: arrays of 16-byte vectors (f32, or u32 bits
/// where noted in `shaders/trace.wgsl`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PackedScene {
    /// BVH nodes, two vectors each: (min, entry), (max, exit); a leaf holds its
    /// triangle (bottom level) or body (top level) in the first vector's x. The top
    /// level's nodes come first, then each body's.
    pub nodes: Vec<[u32; 4]>,
    /// Number of top-level nodes (at the start of `nodes`).
    pub top_nodes: u32,
    /// Per body, its bottom-level nodes `[first, end)` in `nodes`.
    pub blas_ranges: Vec<[u32; 2]>,
    /// Triangles, three vectors each: (a, material), (b, body), (c, 0).
    pub triangles: Vec<[u32; 4]>,
    /// Materials, four vectors each: (kind, η, environment transmission, BSSRDF terms:
    /// bit 0 the dipole, bit 1 single scattering),
    /// (albedo or σ_s′ per channel, 1/scene unit), (σ_a per channel, 1/scene unit),
    /// (specular environment reflectance at normal incidence, unused...).
    pub materials: Vec<[u32; 4]>,
    /// Bodies, two vectors each: (first irradiance sample, sample count, near-field
    /// radius, first node of its sample tree in `sss_nodes`), (its BVH's first node
    /// and end in `nodes`, its sample tree's end, 0).
    pub bodies: Vec<[u32; 4]>,
    /// Irradiance samples, two vectors each: (position, area), (normal, material).
    pub samples: Vec<[u32; 4]>,
    /// Per body, a BVH over its irradiance samples for the hierarchical gather
    /// (Jensen & Buhler 2002), flattened, two vectors a node: (area-weighted centre of
    /// its samples, entry or `LEAF`), (radius about that centre, exit, sample, 0);
    /// entry and exit are indices into this array's nodes.
    pub sss_nodes: Vec<[u32; 4]>,
    /// Seconds spent building (or refitting) the BVHs.
    pub bvh_seconds: f64,
}

/// The shapes of bodies' BVHs, kept between frames (see [`RenderScene::packed_with`]).
#[derive(Debug, Clone, Default)]
pub struct BvhCache {
    shapes: rustc_hash::FxHashMap<u64, ((u64, u64), BlasShape)>,
    /// Bodies whose BVH was built anew in the last packing.
    pub rebuilt: usize,
    /// Bodies whose BVH was reused and refitted in the last packing.
    pub refitted: usize,
}

/// A flattened BVH's shape: per node (entry or [`LEAF`], exit, triangle of a leaf),
/// depth-first, indices relative to its first node and first triangle.
type BlasShape = Vec<(u32, u32, u32)>;

/// A body's BVH nodes at the current positions (relative indices; a leaf's triangle
/// made absolute by `first_triangle`), and its bounding box. In the `bvh` crate's flat
/// layout a node holds the box of what follows it up to its exit: a leaf, or two nodes
/// (the second at the first's exit), whose boxes it joins.
fn refit(shape: &BlasShape, first_triangle: u32, triangle: impl Fn(u32) -> [V3; 3]) -> (Vec<[u32; 4]>, Aabb<f64, 3>) {
    let mut boxes = vec![Aabb::<f64, 3>::empty(); shape.len()];
    for i in (0..shape.len()).rev() {
        let (entry, exit, tri) = shape[i];
        boxes[i] = if entry == LEAF {
            let [a, b, c] = triangle(first_triangle + tri);
            Aabb::with_bounds(Point3::from(a.inf(&b).inf(&c)), Point3::from(a.sup(&b).sup(&c)))
        } else {
            let first = entry as usize;
            let second = shape[first].1 as usize;
            let mut aabb = boxes[first];
            if second < exit as usize {
                aabb = aabb.join(&boxes[second]);
            }
            aabb
        };
    }
    let mut nodes = Vec::with_capacity(2 * shape.len());
    for (i, &(entry, exit, tri)) in shape.iter().enumerate() {
        if entry == LEAF {
            nodes.push([first_triangle + tri, 0, 0, LEAF]);
            nodes.push([0, 0, 0, exit]);
        } else {
            let (lo, hi) = widened(&boxes[i]);
            nodes.push([lo[0], lo[1], lo[2], entry]);
            nodes.push([hi[0], hi[1], hi[2], exit]);
        }
    }
    // The whole body: the flattened list starts with the root's children, one after
    // the other (each node's exit is the next sibling).
    let mut whole = Aabb::empty();
    let mut i = 0;
    while i < shape.len() {
        whole = whole.join(&boxes[i]);
        i = shape[i].1 as usize;
    }
    (nodes, whole)
}

/// A box's corners as f32 bits, widened by an f32 ulp or two so the f32 box test never
/// misses a triangle the box holds.
fn widened(aabb: &Aabb<f64, 3>) -> ([u32; 3], [u32; 3]) {
    let grow = |x: f64, s: f64| (x as f32 + (s * (x.abs() * 1e-6 + 1e-7)) as f32).to_bits();
    let (lo, hi) = (aabb.min, aabb.max);
    (
        [grow(lo.x, -1.0), grow(lo.y, -1.0), grow(lo.z, -1.0)],
        [grow(hi.x, 1.0), grow(hi.y, 1.0), grow(hi.z, 1.0)],
    )
}

/// A body's bounding box, for the top level.
#[derive(Debug, Clone)]
struct BodyBox {
    aabb: Aabb<f64, 3>,
    body: u32,
    node: usize,
}

impl Bounded<f64, 3> for BodyBox {
    fn aabb(&self) -> Aabb<f64, 3> {
        self.aabb
    }
}

impl BHShape<f64, 3> for BodyBox {
    fn set_bh_node_index(&mut self, index: usize) {
        self.node = index;
    }
    fn bh_node_index(&self) -> usize {
        self.node
    }
}

/// Fracture surfaces to draw: triangles with materials, grouped in bodies, lit by one
/// distant light and a uniform environment. Packed under a two-level BVH: one per body
/// (its shape built with the `bvh` crate's SAH builder and, through a [`BvhCache`],
/// kept while the body's triangles stay the same and refitted to their positions each
/// frame), under a top level over the bodies rebuilt each time.
#[derive(Debug, Clone)]
pub struct RenderScene {
    vertices: Vec<[f32; 3]>,
    triangles: Vec<([u32; 3], u32, u32)>,
    materials: Vec<SurfaceMaterial>,
    bodies: u32,
    /// Per body: its first triangle, and the key its BVH shape is cached under.
    body_starts: Vec<(u32, Option<u64>)>,
    /// The light.
    pub light: DirectionalLight,
    /// Radiance of the environment in every direction, per channel.
    pub environment: [f64; 3],
}

impl RenderScene {
    /// An empty scene.
    pub fn new(light: DirectionalLight, environment: [f64; 3]) -> Self {
        Self {
            vertices: Vec::new(),
            triangles: Vec::new(),
            materials: Vec::new(),
            bodies: 0,
            body_starts: Vec::new(),
            light,
            environment,
        }
    }

    /// Adds a simulated body's deformed surface (crack faces marked), keyed for a
    /// [`BvhCache`] when `key` is given; returns its index, or `None` for a body with
    /// no surface to draw.
    pub fn add_simulated_body(
        &mut self,
        key: Option<u64>,
        body: &crate::sim::Body,
        surface: SurfaceMaterial,
        interior: SurfaceMaterial,
    ) -> Option<u32> {
        let s = body.mesh().surface();
        if s.triangles.is_empty() {
            return None;
        }
        let v: Vec<[f64; 3]> = body.surface_positions().iter().map(|p| [p.x, p.y, p.z]).collect();
        Some(match key {
            Some(k) => self.add_keyed_body(k, &v, &s.triangles, &s.crack, surface, interior),
            None => self.add_body(&v, &s.triangles, &s.crack, surface, interior),
        })
    }

    /// As [`RenderScene::add_body`], with a key (say, the body's entity) under which a
    /// [`BvhCache`] keeps its BVH's shape between frames.
    pub fn add_keyed_body(
        &mut self,
        key: u64,
        vertices: &[[f64; 3]],
        triangles: &[[u32; 3]],
        crack: &[bool],
        surface: SurfaceMaterial,
        interior: SurfaceMaterial,
    ) -> u32 {
        let body = self.add_body(vertices, triangles, crack, surface, interior);
        self.body_starts[body as usize].1 = Some(key);
        body
    }

    /// Adds a closed surface (counter-clockwise seen from outside) as one body: the
    /// triangles flagged in `crack` (crack faces; may be empty) get `interior`, the rest
    /// `surface`. Returns the body's index.
    pub fn add_body(
        &mut self,
        vertices: &[[f64; 3]],
        triangles: &[[u32; 3]],
        crack: &[bool],
        surface: SurfaceMaterial,
        interior: SurfaceMaterial,
    ) -> u32 {
        let base = self.vertices.len() as u32;
        self.vertices
            .extend(vertices.iter().map(|v| [v[0] as f32, v[1] as f32, v[2] as f32]));
        let outer = self.material(surface);
        let inner = self.material(interior);
        let body = self.bodies;
        self.bodies += 1;
        self.body_starts.push((self.triangles.len() as u32, None));
        for (k, t) in triangles.iter().enumerate() {
            let m = if crack.get(k).copied().unwrap_or(false) {
                inner
            } else {
                outer
            };
            self.triangles.push((t.map(|i| i + base), m, body));
        }
        body
    }

    fn material(&mut self, m: SurfaceMaterial) -> u32 {
        match self.materials.iter().position(|x| *x == m) {
            Some(i) => i as u32,
            None => {
                self.materials.push(m);
                (self.materials.len() - 1) as u32
            }
        }
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Builds the BVHs and the irradiance samples and packs everything for the GPU.
    pub fn packed(&self) -> PackedScene {
        self.packed_with(&mut BvhCache::default())
    }

    /// As [`RenderScene::packed`], reusing the BVH shapes of keyed bodies whose
    /// triangles are unchanged since `cache` last saw them (refitting them to the
    /// current positions) and remembering the rest.
    pub fn packed_with(&self, cache: &mut BvhCache) -> PackedScene {
        let f = |x: f32| x.to_bits();
        let pos = |i: u32| {
            let v = self.vertices[i as usize];
            V3::new(v[0] as f64, v[1] as f64, v[2] as f64)
        };
        let mut out = PackedScene::default();
        let t = std::time::Instant::now();
        cache.rebuilt = 0;
        cache.refitted = 0;
        let mut seen = rustc_hash::FxHashSet::default();
        // Bottom levels: one per body, after the top level's nodes.
        let ends: Vec<u32> = self
            .body_starts
            .iter()
            .skip(1)
            .map(|s| s.0)
            .chain([self.triangles.len() as u32])
            .collect();
        let mut blas: Vec<(Vec<[u32; 4]>, Aabb<f64, 3>)> = Vec::with_capacity(self.body_starts.len());
        for (b, &(start, key)) in self.body_starts.iter().enumerate() {
            let range = start..ends[b];
            if range.is_empty() {
                blas.push((Vec::new(), Aabb::empty()));
                continue;
            }
            let signature = {
                use std::hash::{Hash, Hasher};
                let mut h = rustc_hash::FxHasher::default();
                let v0 = self.triangles[start as usize].0.iter().min().copied().unwrap_or(0);
                for k in range.clone() {
                    let (t, _, _) = self.triangles[k as usize];
                    t.map(|i| i.wrapping_sub(v0)).hash(&mut h);
                }
                (range.len() as u64, h.finish())
            };
            let triangle = |k: u32| self.triangles[k as usize].0.map(pos);
            if let Some(k) = key {
                seen.insert(k);
            }
            match key
                .and_then(|k| cache.shapes.get(&k))
                .filter(|(sig, _)| *sig == signature)
            {
                Some((_, shape)) => {
                    cache.refitted += 1;
                    blas.push(refit(shape, start, triangle));
                }
                None => {
                    cache.rebuilt += 1;
                    let mut tris: Vec<Tri> = range
                        .map(|k| Tri {
                            v: triangle(k),
                            node: 0,
                        })
                        .collect();
                    let shape: BlasShape = Bvh::build(&mut tris)
                        .flatten()
                        .iter()
                        .map(|n| (n.entry_index, n.exit_index, n.shape_index))
                        .collect();
                    blas.push(refit(&shape, start, triangle));
                    if let Some(k) = key {
                        cache.shapes.insert(k, (signature, shape));
                    }
                }
            }
        }
        cache.shapes.retain(|k, _| seen.contains(k));
        // The top level over the bodies with triangles.
        let mut boxes: Vec<BodyBox> = blas
            .iter()
            .enumerate()
            .filter(|(_, (nodes, _))| !nodes.is_empty())
            .map(|(b, (_, aabb))| BodyBox {
                aabb: *aabb,
                body: b as u32,
                node: 0,
            })
            .collect();
        if !boxes.is_empty() {
            let flat = Bvh::build(&mut boxes).flatten();
            for n in &flat {
                if n.entry_index == LEAF {
                    out.nodes.push([boxes[n.shape_index as usize].body, 0, 0, LEAF]);
                    out.nodes.push([0, 0, 0, n.exit_index]);
                } else {
                    let (lo, hi) = widened(&n.aabb);
                    out.nodes.push([lo[0], lo[1], lo[2], n.entry_index]);
                    out.nodes.push([hi[0], hi[1], hi[2], n.exit_index]);
                }
            }
        }
        out.top_nodes = (out.nodes.len() / 2) as u32;
        for (nodes, _) in &blas {
            let base = (out.nodes.len() / 2) as u32;
            out.blas_ranges.push([base, base + (nodes.len() / 2) as u32]);
            for (k, w) in nodes.iter().enumerate() {
                let mut w = *w;
                // Entry and exit are relative to the body's first node.
                let internal = k % 2 == 0 && w[3] != LEAF;
                if internal || k % 2 == 1 {
                    w[3] += base;
                }
                out.nodes.push(w);
            }
        }
        out.bvh_seconds = t.elapsed().as_secs_f64();
        for &(t, m, b) in &self.triangles {
            for (k, &i) in t.iter().enumerate() {
                let v = self.vertices[i as usize];
                let w = [m, b, 0][k];
                out.triangles.push([f(v[0]), f(v[1]), f(v[2]), w]);
            }
        }
        for m in &self.materials {
            // Which BSSRDF terms: bit 0 the dipole, bit 1 single scattering.
            let terms = match m {
                SurfaceMaterial::Scattering(s) => match s.model {
                    super::ScatteringModel::Both => 3,
                    super::ScatteringModel::DipoleOnly => 1,
                    super::ScatteringModel::SingleOnly => 2,
                },
                _ => 0,
            };
            let (kind, eta, a, b) = match *m {
                SurfaceMaterial::Diffuse { albedo } => (KIND_DIFFUSE, 1.0, albedo, [0.0; 3]),
                SurfaceMaterial::Glass { eta } => (KIND_GLASS, eta, [0.0; 3], [0.0; 3]),
                SurfaceMaterial::Scattering(s) => (
                    KIND_SCATTERING,
                    s.eta,
                    s.sigma_s_prime.map(|x| x * s.mm_per_unit),
                    s.sigma_a.map(|x| x * s.mm_per_unit),
                ),
            };
            let ft = 1.0 - hemispherical_fresnel(eta);
            out.materials.push([kind, f(eta as f32), f(ft as f32), terms]);
            out.materials.push([f(a[0] as f32), f(a[1] as f32), f(a[2] as f32), 0]);
            out.materials.push([f(b[0] as f32), f(b[1] as f32), f(b[2] as f32), 0]);
            out.materials.push([0, 0, 0, 0]);
        }
        // Irradiance samples: one per triangle of a scattering material, grouped by body.
        for body in 0..self.bodies {
            let first = (out.samples.len() / 2) as u32;
            for &(t, m, b) in &self.triangles {
                if b != body || !matches!(self.materials[m as usize], SurfaceMaterial::Scattering(_)) {
                    continue;
                }
                let [p0, p1, p2] = t.map(pos);
                let cross = (p1 - p0).cross(&(p2 - p0));
                let area = 0.5 * cross.norm();
                if area <= 0.0 {
                    continue;
                }
                let c = (p0 + p1 + p2) / 3.0;
                let n = cross / (2.0 * area);
                let g = |x: f64| f(x as f32);
                out.samples.push([g(c.x), g(c.y), g(c.z), g(area)]);
                out.samples.push([g(n.x), g(n.y), g(n.z), m]);
            }
            let count = (out.samples.len() / 2) as u32 - first;
            // Light entering within r1 = four times the samples' median radius of a
            // shaded point is taken from the dipole's closed form with the irradiance
            // there (the near field), the samples beyond 2 r1 from the samples (the far
            // field), blended between by a smoothstep.
            let mut areas: Vec<f64> = (first..first + count)
                .map(|j| f32::from_bits(out.samples[2 * j as usize][3]) as f64)
                .collect();
            areas.sort_by(f64::total_cmp);
            let near = match areas.get(areas.len() / 2) {
                Some(&median) => 4.0 * (median / std::f64::consts::PI).sqrt(),
                None => 0.0,
            };
            let root = (out.sss_nodes.len() / 2) as u32;
            sample_tree(&mut out, first, count);
            let end = (out.sss_nodes.len() / 2) as u32;
            out.bodies.push([first, count, f(near as f32), root]);
            let [a, b] = out.blas_ranges[body as usize];
            out.bodies.push([a, b, end, 0]);
        }
        out
    }
}

#[derive(Debug, Clone)]
struct SamplePoint {
    p: V3,
    node: usize,
}

impl Bounded<f64, 3> for SamplePoint {
    fn aabb(&self) -> Aabb<f64, 3> {
        Aabb::with_bounds(Point3::from(self.p), Point3::from(self.p))
    }
}

impl BHShape<f64, 3> for SamplePoint {
    fn set_bh_node_index(&mut self, index: usize) {
        self.node = index;
    }
    fn bh_node_index(&self) -> usize {
        self.node
    }
}

/// Appends the flattened BVH over samples `first..first + count` to `out.sss_nodes`,
/// each internal node with its samples' area-weighted centre and radius about it.
fn sample_tree(out: &mut PackedScene, first: u32, count: u32) {
    if count == 0 {
        return;
    }
    let base = (out.sss_nodes.len() / 2) as u32;
    let sample = |j: u32| {
        let w = &out.samples[2 * j as usize];
        (vec3(w), fl(w[3]))
    };
    let mut points: Vec<SamplePoint> = (first..first + count)
        .map(|j| SamplePoint {
            p: sample(j).0,
            node: 0,
        })
        .collect();
    let flat = Bvh::build(&mut points).flatten();
    // Leaves below node i are the leaf nodes in [i, exit) (depth-first order).
    let leaf_sample: Vec<Option<u32>> = flat
        .iter()
        .map(|n| (n.entry_index == LEAF).then_some(first + n.shape_index))
        .collect();
    let f = |x: f64| (x as f32).to_bits();
    let mut nodes = Vec::with_capacity(2 * flat.len());
    for (i, n) in flat.iter().enumerate() {
        let exit = base + n.exit_index;
        match leaf_sample[i] {
            Some(j) => {
                let (p, _) = sample(j);
                nodes.push([f(p.x), f(p.y), f(p.z), LEAF]);
                nodes.push([0, exit, j, 0]);
            }
            None => {
                let below = || (i..n.exit_index as usize).filter_map(|k| leaf_sample[k]).map(sample);
                let area: f64 = below().map(|(_, a)| a).sum();
                let c = below().fold(V3::zeros(), |acc, (p, a)| acc + p * a) / area.max(f64::MIN_POSITIVE);
                let radius = below().map(|(p, _)| (p - c).norm()).fold(0.0, f64::max);
                nodes.push([f(c.x), f(c.y), f(c.z), base + n.entry_index]);
                nodes.push([f(radius), exit, 0, 0]);
            }
        }
    }
    out.sss_nodes.extend(nodes);
}

/// Hemispherical average of the Fresnel reflectance entering a medium of relative
/// index `eta` from outside, `2 ∫₀¹ F_r(μ) μ dμ` (the environment's loss at the
/// surface), by 256-point midpoint quadrature.
fn hemispherical_fresnel(eta: f64) -> f64 {
    let n = 256;
    (0..n)
        .map(|k| {
            let mu = (k as f64 + 0.5) / n as f64;
            2.0 * fresnel_reflectance(mu, 1.0, eta) * mu / n as f64
        })
        .sum()
}

/// The packed camera, light and settings the shader reads first.
pub(crate) fn packed_params(
    scene: &RenderScene,
    camera: &Camera,
    settings: &TraceSettings,
    packed: &PackedScene,
) -> Vec<[u32; 4]> {
    let samples = (packed.samples.len() / 2) as u32;
    let nodes = (packed.sss_nodes.len() / 2) as u32;
    let f = |x: f64| (x as f32).to_bits();
    let frame = CameraFrame::new(camera);
    let s = &settings.specular;
    let v = |a: [f64; 3], w: f64| [f(a[0]), f(a[1]), f(a[2]), f(w)];
    vec![
        [
            camera.width,
            camera.height,
            settings.samples_per_pixel.max(1),
            settings.seed,
        ],
        [
            s.split_depth.min(MAX_SPLIT_DEPTH),
            s.roulette_depth,
            s.max_depth,
            samples,
        ],
        [f(s.termination), 2 * samples, f(settings.gather_accuracy), nodes],
        v(to3(&frame.eye), frame.tan_half),
        v(to3(&frame.forward), 0.0),
        v(to3(&frame.right), 0.0),
        v(to3(&frame.up), 0.0),
        v(scene.light.direction, 0.0),
        v(scene.light.irradiance, 0.0),
        v(scene.environment, 0.0),
        // No depth output (the pass asks for it, see `render::pass`); top-level nodes.
        [0, packed.top_nodes, 0, 0],
        [0; 4],
        [0; 4],
        [0; 4],
        [0; 4],
    ]
}

fn to3(v: &V3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

struct CameraFrame {
    eye: V3,
    forward: V3,
    right: V3,
    up: V3,
    tan_half: f64,
}

impl CameraFrame {
    fn new(c: &Camera) -> Self {
        let eye = V3::from(c.eye);
        let forward = (V3::from(c.target) - eye).normalize();
        let right = forward.cross(&V3::from(c.up)).normalize();
        let up = right.cross(&forward);
        Self {
            eye,
            forward,
            right,
            up,
            tan_half: (c.vertical_fov_deg.to_radians() * 0.5).tan(),
        }
    }
}

/// PCG-RXS-M-XS 32 (O'Neill 2014): the output permutation of the LCG state.
fn permute(state: u32) -> u32 {
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// One step of PCG's 32-bit LCG.
fn advance(state: u32) -> u32 {
    state.wrapping_mul(747_796_405).wrapping_add(2_891_336_453)
}

/// The PCG hash (Jarzynski & Olano 2020), for seeding a stream per pixel and sample.
fn pcg(v: u32) -> u32 {
    permute(advance(v))
}

/// The GPU's random numbers, bit for bit: a PCG32 stream per pixel and sample.
struct Rng(u32);

impl Rng {
    fn new(pixel: u32, sample: u32, seed: u32) -> Self {
        Self(pcg(pixel ^ pcg(sample.wrapping_add(pcg(seed)))))
    }
    /// Uniform in [0, 1) with 24 bits: exact in f32 and f64 alike.
    fn next(&mut self) -> f64 {
        self.0 = advance(self.0);
        (permute(self.0) >> 8) as f64 / 16_777_216.0
    }
}

/// The CPU tracer's view of a packed scene (f32 data, f64 arithmetic).
struct Unpacked<'a> {
    p: &'a PackedScene,
    params: &'a [[u32; 4]],
    irradiance: Vec<[f64; 3]>,
    /// Per sample-tree node, Σ area × irradiance of its samples.
    clusters: Vec<V3>,
    rays: std::cell::Cell<u64>,
    decisions: std::cell::RefCell<Decisions>,
}

fn fl(x: u32) -> f64 {
    f32::from_bits(x) as f64
}

fn vec3(w: &[u32; 4]) -> V3 {
    V3::new(fl(w[0]), fl(w[1]), fl(w[2]))
}

struct Hit {
    t: f64,
    tri: usize,
    normal: V3,
}

impl Unpacked<'_> {
    fn eps(&self) -> f64 {
        1e-4
    }

    /// Nearest hit with t in (t_min, t_max), walking the flattened BVH in order.
    /// Nearest hit with t in (EPS, t_max): the top level over the bodies, each hit
    /// body's own BVH, both walked depth-first with skip pointers.
    fn intersect(&self, o: &V3, d: &V3, t_max: f64) -> Option<Hit> {
        self.rays.set(self.rays.get() + 1);
        let nodes = &self.p.nodes;
        let inv = V3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let mut best: Option<Hit> = None;
        let mut index = 0u32;
        while index < self.p.top_nodes {
            let (a, b) = (&nodes[2 * index as usize], &nodes[2 * index as usize + 1]);
            if a[3] == LEAF {
                let range = &self.p.bodies[2 * a[0] as usize + 1];
                self.intersect_body(range[0], range[1], o, d, &inv, t_max, &mut best);
                index = b[3];
            } else {
                let limit = best.as_ref().map_or(t_max, |h| h.t);
                index = if slab(&vec3(a), &vec3(b), o, &inv, limit) {
                    a[3]
                } else {
                    b[3]
                };
            }
        }
        best
    }

    #[allow(clippy::too_many_arguments)]
    fn intersect_body(&self, first: u32, end: u32, o: &V3, d: &V3, inv: &V3, t_max: f64, best: &mut Option<Hit>) {
        let nodes = &self.p.nodes;
        let mut index = first;
        while index < end {
            let (a, b) = (&nodes[2 * index as usize], &nodes[2 * index as usize + 1]);
            let limit = best.as_ref().map_or(t_max, |h| h.t);
            if a[3] == LEAF {
                let tri = a[0] as usize;
                if let Some((t, n)) = self.hit_triangle(tri, o, d, limit) {
                    *best = Some(Hit { t, tri, normal: n });
                }
                index = b[3];
            } else {
                index = if slab(&vec3(a), &vec3(b), o, inv, limit) {
                    a[3]
                } else {
                    b[3]
                };
            }
        }
    }

    fn hit_triangle(&self, tri: usize, o: &V3, d: &V3, t_max: f64) -> Option<(f64, V3)> {
        let t = &self.p.triangles[3 * tri..3 * tri + 3];
        let v = [vec3(&t[0]), vec3(&t[1]), vec3(&t[2])];
        ray_triangle(&v, o, d).filter(|&(dist, _)| dist > self.eps() && dist < t_max)
    }

    fn visible(&self, p: &V3, l: &V3) -> bool {
        self.intersect(p, l, f64::INFINITY).is_none()
    }

    fn material(&self, m: usize) -> (u32, f64, f64, V3, V3) {
        let w = &self.p.materials[4 * m..4 * m + 4];
        (w[0][0], fl(w[0][1]), fl(w[0][2]), vec3(&w[1]), vec3(&w[2]))
    }

    /// Which BSSRDF terms material `m` draws: (dipole, single scattering).
    fn terms(&self, m: usize) -> (bool, bool) {
        let t = self.p.materials[4 * m][3];
        (t & 1 != 0, t & 2 != 0)
    }

    fn light(&self) -> (V3, V3, V3) {
        (vec3(&self.params[7]), vec3(&self.params[8]), vec3(&self.params[9]))
    }

    /// Irradiance entering at each sample: the light through a shadow ray and the
    /// environment, each times its Fresnel transmission.
    fn compute_irradiance(&mut self) {
        let (l, e_light, env) = self.light();
        let n_samples = self.p.samples.len() / 2;
        self.irradiance = (0..n_samples)
            .map(|j| {
                let (pw, nw) = (&self.p.samples[2 * j], &self.p.samples[2 * j + 1]);
                let (p, n) = (vec3(pw), vec3(nw));
                let (_, eta, ft_env, _, _) = self.material(nw[3] as usize);
                let cos = n.dot(&l);
                let mut e = env * (std::f64::consts::PI * ft_env);
                if cos > 0.0 && self.visible(&(p + n * self.eps()), &l) {
                    e += e_light * (cos * (1.0 - fresnel_reflectance(cos, 1.0, eta)));
                }
                [e.x, e.y, e.z]
            })
            .collect();
        // Each node's Σ A E over the leaves below it, as the GPU's `clusters` pass.
        let nodes = &self.p.sss_nodes;
        self.clusters = (0..nodes.len() / 2)
            .map(|i| {
                let mut sum = V3::zeros();
                for k in i..nodes[2 * i + 1][1] as usize {
                    if nodes[2 * k][3] == LEAF {
                        let j = nodes[2 * k + 1][2] as usize;
                        let e = self.irradiance[j];
                        sum += V3::new(e[0], e[1], e[2]) * fl(self.p.samples[2 * j][3]);
                    }
                }
                sum
            })
            .collect();
    }

    /// Radiance leaving a diffuse or scattering surface at `p` toward `-d`.
    fn shade(&self, hit: &Hit, p: &V3, d: &V3) -> V3 {
        let tw = &self.p.triangles[3 * hit.tri..3 * hit.tri + 3];
        let (m, body) = (tw[0][3] as usize, tw[1][3] as usize);
        let (kind, eta, ft_env, a, sa) = self.material(m);
        let (l, e_light, env) = self.light();
        let n = if hit.normal.dot(d) > 0.0 {
            -hit.normal
        } else {
            hit.normal
        };
        let cos_l = n.dot(&l);
        let lit = cos_l > 0.0 && self.visible(&(p + n * self.eps()), &l);
        if kind == KIND_DIFFUSE {
            let e = env * std::f64::consts::PI + if lit { e_light * cos_l } else { V3::zeros() };
            return a.component_mul(&e) / std::f64::consts::PI;
        }
        // Scattering: dipole over the body's irradiance samples, single scattering of
        // the light, and the reflected environment.
        let cos_o = (-d.dot(&n)).clamp(0.0, 1.0);
        let ft_o = 1.0 - fresnel_reflectance(cos_o, 1.0, eta);
        let bw = &self.p.bodies[2 * body];
        let near = fl(bw[2]);
        // The irradiance entering here, for the near field.
        let mut e_here = env * (std::f64::consts::PI * ft_env);
        if lit {
            e_here += e_light * (cos_l * (1.0 - fresnel_reflectance(cos_l, 1.0, eta)));
        }
        let (dipole_term, single_term) = self.terms(m);
        let dipoles = [0, 1, 2].map(|c| Dipole::new(a[c], sa[c], eta));
        let rd = |r: f64| V3::new(dipoles[0].rd(r), dipoles[1].rd(r), dipoles[2].rd(r));
        // The far field: walk the body's sample tree, taking a cluster whole when it is
        // small as seen from here and clear of the near field.
        let theta = fl(self.params[2][2]);
        let nodes = &self.p.sss_nodes;
        let mut far = V3::zeros();
        if bw[1] > 0 && dipole_term {
            // The tree's nodes: its root's children and their subtrees, one after the
            // other.
            let mut index = bw[3] as usize;
            let end = self.p.bodies[2 * body + 1][2] as usize;
            while index < end {
                let (n0, n1) = (&nodes[2 * index], &nodes[2 * index + 1]);
                if n0[3] == LEAF {
                    let j = n1[2] as usize;
                    let r = (vec3(n0) - p).norm();
                    if r > near {
                        let e = self.irradiance[j];
                        let weight = far_weight(r, near, 2.0 * near) * fl(self.p.samples[2 * j][3]);
                        far += rd(r).component_mul(&V3::new(e[0], e[1], e[2])) * weight;
                    }
                    index = n1[1] as usize;
                    continue;
                }
                let d = (vec3(n0) - p).norm();
                let radius = fl(n1[0]);
                if radius < theta * d && d - radius >= 2.0 * near {
                    far += rd(d).component_mul(&self.clusters[index]);
                    index = n1[1] as usize;
                } else {
                    index = n0[3] as usize;
                }
            }
        }
        let mut out = V3::zeros();
        for c in 0..3 {
            let dipole = dipoles[c];
            let near_field = dipole.disk_reflectance(near) + dipole.ring_reflectance(near, 2.0 * near);
            let sum = e_here[c] * near_field + far[c];
            if dipole_term {
                out[c] = ft_o * sum / std::f64::consts::PI;
            }
            if lit && single_term {
                let ti = refract(&(-l), &n, 1.0 / eta).unwrap_or(-n);
                let tv = refract(d, &n, 1.0 / eta).unwrap_or(-n);
                let cos_phase = ti.dot(&(-tv));
                out[c] += e_light[c] * single_scattering(a[c], a[c] + sa[c], eta, cos_l, cos_o, cos_phase, 0.0);
            }
        }
        out + env * fresnel_reflectance(cos_o, 1.0, eta)
    }

    /// Radiance along one primary ray: the ray stack of §2.2.
    fn radiance(&self, origin: V3, dir: V3, rng: &mut Rng) -> V3 {
        let d_t = self.params[1][0];
        let d_max = self.params[1][1];
        let max_depth = self.params[1][2];
        let p_s = fl(self.params[2][0]);
        let env = self.light().2;
        let mut stack: Vec<(V3, V3, V3, u32)> = vec![(origin, dir, V3::repeat(1.0), 0)];
        let mut total = V3::zeros();
        while let Some((o, d, mut w, depth)) = stack.pop() {
            let Some(hit) = self.intersect(&o, &d, f64::INFINITY) else {
                total += w.component_mul(&env);
                continue;
            };
            let p = o + d * hit.t;
            let m = self.p.triangles[3 * hit.tri][3] as usize;
            let (kind, eta, ..) = self.material(m);
            if kind != KIND_GLASS {
                total += w.component_mul(&self.shade(&hit, &p, &d));
                continue;
            }
            if depth >= max_depth {
                continue;
            }
            if depth >= d_max {
                let ended = rng.next() < p_s;
                self.decisions.borrow_mut().roulette(p_s, ended);
                if ended {
                    continue;
                }
                w /= 1.0 - p_s;
            }
            let entering = d.dot(&hit.normal) < 0.0;
            let (n, from, to) = if entering {
                (hit.normal, 1.0, eta)
            } else {
                (-hit.normal, eta, 1.0)
            };
            let r = fresnel_reflectance(-d.dot(&n), from, to);
            let reflected = (p + n * self.eps(), reflect(&d, &n));
            match refract(&d, &n, from / to) {
                None => stack.push((reflected.0, reflected.1, w, depth + 1)),
                Some(t_dir) => {
                    let refracted = (p - n * self.eps(), t_dir);
                    if depth < d_t {
                        stack.push((refracted.0, refracted.1, w * (1.0 - r), depth + 1));
                        stack.push((reflected.0, reflected.1, w * r, depth + 1));
                    } else {
                        // Probability R for reflection, 1 − R for refraction: the
                        // weights R/R and T/T are 1 (a lossless interface).
                        let reflect = rng.next() < r;
                        self.decisions.borrow_mut().branch(r, reflect);
                        let next = if reflect { reflected } else { refracted };
                        stack.push((next.0, next.1, w, depth + 1));
                    }
                }
            }
        }
        total
    }
}

/// Möller–Trumbore: where the line `o + t d` crosses triangle `v` (its t, any sign)
/// and the triangle's unit normal (counter-clockwise side), if it does.
pub(super) fn ray_triangle(v: &[V3; 3], o: &V3, d: &V3) -> Option<(f64, V3)> {
    let [a, b, c] = v;
    let (e1, e2) = (b - a, c - a);
    let pv = d.cross(&e2);
    let det = e1.dot(&pv);
    if det.abs() < 1e-20 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(&pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let w = d.dot(&q) * inv;
    if w < 0.0 || u + w > 1.0 {
        return None;
    }
    Some((e2.dot(&q) * inv, e1.cross(&e2).normalize()))
}

fn slab(lo: &V3, hi: &V3, o: &V3, inv: &V3, t_max: f64) -> bool {
    let mut t0: f64 = 0.0;
    let mut t1 = t_max;
    for k in 0..3 {
        let a = (lo[k] - o[k]) * inv[k];
        let b = (hi[k] - o[k]) * inv[k];
        let (near, far) = if a < b { (a, b) } else { (b, a) };
        // NaN (0 · ∞ on a slab face) leaves the interval as it was, as WGSL's min/max.
        if near > t0 {
            t0 = near;
        }
        if far < t1 {
            t1 = far;
        }
    }
    t0 <= t1
}

/// The primary ray through pixel (x, y) at jitter (u, v) ∈ [0, 1)².
fn primary(frame: &CameraFrame, w: u32, h: u32, x: u32, y: u32, u: f64, v: f64) -> V3 {
    let aspect = w as f64 / h as f64;
    let sx = (2.0 * (x as f64 + u) / w as f64 - 1.0) * frame.tan_half * aspect;
    let sy = (1.0 - 2.0 * (y as f64 + v) / h as f64) * frame.tan_half;
    (frame.forward + frame.right * sx + frame.up * sy).normalize()
}

/// What a CPU render counted.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TraceStats {
    /// Rays cast (camera, specular, shadow and irradiance-sample rays): the GPU casts
    /// the same ones, since it samples the same way.
    pub rays: u64,
    /// Seconds spent building the BVH.
    pub bvh_seconds: f64,
    /// The random decisions the specular estimator made.
    pub decisions: Decisions,
}

/// The random decisions of the specular estimator, for checking them against their
/// probabilities: branch choices binned by their reflection probability R (ten bins
/// of width 0.1), and roulette.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Decisions {
    /// Per bin of R: (choices, reflections chosen, Σ R, Σ R (1 − R)).
    pub branches: [[f64; 4]; 10],
    /// Roulette: (decisions, paths ended, Σ P_s, Σ P_s (1 − P_s)).
    pub roulette: [f64; 4],
}

impl Decisions {
    fn branch(&mut self, r: f64, reflected: bool) {
        let b = &mut self.branches[((r * 10.0) as usize).min(9)];
        *b = [
            b[0] + 1.0,
            b[1] + reflected as u8 as f64,
            b[2] + r,
            b[3] + r * (1.0 - r),
        ];
    }

    fn roulette(&mut self, p: f64, ended: bool) {
        let t = &mut self.roulette;
        *t = [t[0] + 1.0, t[1] + ended as u8 as f64, t[2] + p, t[3] + p * (1.0 - p)];
    }

    /// Pearson's χ² of the counts against their expectations — per bin
    /// (observed − Σ p)² / Σ p (1 − p), summed over the bins and roulette that saw
    /// decisions — and its degrees of freedom.
    pub fn chi_squared(&self) -> (f64, usize) {
        self.branches
            .iter()
            .chain([&self.roulette])
            .filter(|b| b[3] > 0.0)
            .fold((0.0, 0), |(x, k), b| (x + (b[1] - b[2]).powi(2) / b[3], k + 1))
    }
}

/// Renders `scene` through `camera` on the CPU: the reference for the GPU pass.
pub fn render_cpu(scene: &RenderScene, camera: &Camera, settings: &TraceSettings) -> RenderedImage {
    render_cpu_with_stats(scene, camera, settings).0
}

/// As [`render_cpu`], with the rays cast and the BVH build time.
pub fn render_cpu_with_stats(
    scene: &RenderScene,
    camera: &Camera,
    settings: &TraceSettings,
) -> (RenderedImage, TraceStats) {
    render_cpu_cached(scene, &mut BvhCache::default(), camera, settings)
}

/// As [`render_cpu_with_stats`], keeping keyed bodies' BVH shapes in `cache` between
/// frames (see [`RenderScene::packed_with`]).
pub fn render_cpu_cached(
    scene: &RenderScene,
    cache: &mut BvhCache,
    camera: &Camera,
    settings: &TraceSettings,
) -> (RenderedImage, TraceStats) {
    let packed = scene.packed_with(cache);
    let params = packed_params(scene, camera, settings, &packed);
    let (image, rays, decisions) = render_packed_cpu(&packed, &params);
    let stats = TraceStats {
        rays,
        bvh_seconds: packed.bvh_seconds,
        decisions,
    };
    (image, stats)
}

/// Renders already packed data (what the GPU is given) on the CPU; returns the image,
/// the rays cast and the random decisions taken.
fn render_packed_cpu(packed: &PackedScene, params: &[[u32; 4]]) -> (RenderedImage, u64, Decisions) {
    let mut u = Unpacked {
        p: packed,
        params,
        irradiance: Vec::new(),
        clusters: Vec::new(),
        rays: std::cell::Cell::new(0),
        decisions: Default::default(),
    };
    u.compute_irradiance();
    let [w, h, spp, seed] = params[0];
    let frame = CameraFrame {
        eye: vec3(&params[3]),
        forward: vec3(&params[4]),
        right: vec3(&params[5]),
        up: vec3(&params[6]),
        tan_half: fl(params[3][3]),
    };
    let mut pixels = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let pixel = y * w + x;
            let mut sum = V3::zeros();
            for s in 0..spp {
                let mut rng = Rng::new(pixel, s, seed);
                let (ju, jv) = (rng.next(), rng.next());
                let d = primary(&frame, w, h, x, y, ju, jv);
                sum += u.radiance(frame.eye, d, &mut rng);
            }
            let m = sum / spp as f64;
            pixels.push([m.x as f32, m.y as f32, m.z as f32, 1.0]);
        }
    }
    let image = RenderedImage {
        width: w,
        height: h,
        pixels,
    };
    let decisions = *u.decisions.borrow();
    (image, u.rays.get(), decisions)
}
