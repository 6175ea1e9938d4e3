//! Triangle scenes for the CPU reference tracer: fracture surfaces (original and crack
//! faces) under an SAH bounding volume hierarchy (the `bvh` crate).

use bvh::bvh::Bvh;
use bvh::ray::Ray;
use nalgebra::{Point3, Vector3};

use super::specular::{SpecularHit, SpecularScene};
use super::tracer::{Tri, ray_triangle};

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

/// The hit of `tri` beyond `t_min`: distance along `dir` and the unit face normal.
fn hit_triangle(tri: &Tri, origin: &V3, dir: &V3, t_min: f64) -> Option<(f64, V3)> {
    ray_triangle(&tri.v, origin, dir).filter(|&(t, _)| t > t_min)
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
