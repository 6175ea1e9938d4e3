//! Triangle scenes for the CPU reference tracer: fracture surfaces (original and crack
//! faces) under an SAH bounding volume hierarchy (the `bvh` crate).

use bvh::bvh::Bvh;
use bvh::ray::Ray;
use nalgebra::{Point3, Vector3};

use super::specular::{SpecularHit, SpecularScene};
use super::tracer::Tri;

type V3 = Vector3<f64>;

/// Closed, outward-oriented dielectric triangle surfaces in a uniform environment.
pub struct TriangleScene {
    tris: Vec<Tri>,
    bvh: Bvh<f64, 3>,
    /// Index of refraction of the bodies (inside / outside).
    pub eta: f64,
    /// Radiance of the uniform environment.
    pub environment: f64,
}

impl TriangleScene {
    /// A scene of the triangles `triangles` over `vertices`, counter-clockwise seen from
    /// outside.
    pub fn new(vertices: &[V3], triangles: &[[u32; 3]], eta: f64, environment: f64) -> Self {
        let mut tris: Vec<Tri> = triangles
            .iter()
            .map(|t| Tri {
                v: t.map(|i| vertices[i as usize]),
                node: 0,
            })
            .collect();
        let bvh = Bvh::build(&mut tris);
        Self {
            tris,
            bvh,
            eta,
            environment,
        }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// Whether the scene has no triangles.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// The nearest hit by testing every triangle (what the BVH must agree with).
    pub fn intersect_brute_force(&self, origin: &V3, dir: &V3) -> Option<SpecularHit> {
        nearest(self.tris.iter(), origin, dir, self.eta)
    }
}

/// Möller–Trumbore: distance along `dir` and the unit face normal, for `t > t_min`.
fn hit_triangle(tri: &Tri, origin: &V3, dir: &V3, t_min: f64) -> Option<(f64, V3)> {
    let [a, b, c] = &tri.v;
    let (e1, e2) = (b - a, c - a);
    let p = dir.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - a;
    let u = s.dot(&p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = dir.dot(&q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(&q) * inv;
    (t > t_min).then(|| (t, e1.cross(&e2).normalize()))
}

fn nearest<'a>(tris: impl Iterator<Item = &'a Tri>, origin: &V3, dir: &V3, eta: f64) -> Option<SpecularHit> {
    let t_min = 1e-9 * (1.0 + origin.norm());
    tris.filter_map(|tri| hit_triangle(tri, origin, dir, t_min))
        .min_by(|x, y| x.0.total_cmp(&y.0))
        .map(|(t, normal)| SpecularHit { t, normal, eta })
}

impl SpecularScene for TriangleScene {
    fn intersect(&self, origin: &V3, dir: &V3) -> Option<SpecularHit> {
        let ray = Ray::new(Point3::from(*origin), *dir);
        nearest(self.bvh.traverse(&ray, &self.tris).into_iter(), origin, dir, self.eta)
    }

    fn environment(&self, _dir: &V3) -> f64 {
        self.environment
    }
}
