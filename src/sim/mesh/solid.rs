//! Point-in-solid tests against a closed triangle surface: the winding number of a
//! ray along +x, with the surface's triangles binned by the (y, z) column their
//! projection overlaps, so a test reads only the triangles of its column.

use crate::sim::{Real, Vec3};

/// A closed triangle surface binned for point-in-solid tests.
#[derive(Debug, Clone)]
pub(crate) struct Solid {
    vertices: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    /// The columns' corner (its x unused), m.
    origin: Vec3,
    /// The columns' width in y and z, m.
    h: Real,
    ny: usize,
    nz: usize,
    /// Triangle indices by column (`j + ny k`), from `first[c]` to `first[c + 1]`.
    binned: Vec<u32>,
    first: Vec<usize>,
}

/// How near an edge of a triangle's projection, as a barycentric coordinate, a ray
/// passes that [`Solid::decides`] leaves undecided: there the crossing is counted by
/// round-off (twice, or not at all, from the two triangles along the edge).
const GRAZE: Real = 1e-9;

impl Solid {
    /// Bins `triangles` (of `vertices`, outward) in columns of width `h` from
    /// `origin`, `ny` by `nz` of them (at least one each); points outside the columns
    /// are outside.
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>, origin: Vec3, h: Real, ny: usize, nz: usize) -> Self {
        let (ny, nz) = (ny.max(1), nz.max(1));
        let col = |x: Real, o: Real, n: usize| (((x - o) / h).floor().max(0.0) as usize).min(n - 1);
        let columns = |t: &[u32; 3]| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            let j = (
                col(a.y.min(b.y).min(c.y), origin.y, ny),
                col(a.y.max(b.y).max(c.y), origin.y, ny),
            );
            let k = (
                col(a.z.min(b.z).min(c.z), origin.z, nz),
                col(a.z.max(b.z).max(c.z), origin.z, nz),
            );
            (j.0..=j.1).flat_map(move |j| (k.0..=k.1).map(move |k| j + ny * k))
        };
        let (pairs, first) = crate::sim::bucket_by(
            ny * nz,
            || {
                triangles
                    .iter()
                    .enumerate()
                    .flat_map(|(ti, t)| columns(t).map(move |c| (c as u32, ti as u32)))
            },
            |&(c, _)| c as usize,
        );
        Self {
            binned: pairs.into_iter().map(|(_, ti)| ti).collect(),
            first,
            vertices,
            triangles,
            origin,
            h,
            ny,
            nz,
        }
    }

    /// [`Solid::new`] with square columns over the surface's bounds, about as many as
    /// it has triangles.
    pub fn around(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Self {
        let lo = vertices.iter().fold(Vec3::repeat(Real::INFINITY), |m, v| m.inf(v));
        let hi = vertices.iter().fold(Vec3::repeat(Real::NEG_INFINITY), |m, v| m.sup(v));
        let extent = (hi - lo).sup(&Vec3::zeros());
        let side = (triangles.len() as Real).sqrt().ceil().clamp(1.0, 1024.0);
        let width = extent.y.max(extent.z);
        let h = if width > 0.0 && width.is_finite() {
            width / side
        } else {
            1.0
        };
        // Columns a little past the bounds, so none of the surface is at their edge.
        let origin = if lo.iter().all(|c| c.is_finite()) {
            lo - Vec3::repeat(h)
        } else {
            Vec3::zeros()
        };
        let count = |e: Real| ((e / h).ceil() as usize).saturating_add(2).min(1 << 12);
        Self::new(vertices, triangles, origin, h, count(extent.y), count(extent.z))
    }

    /// Whether `p` is inside the surface (non-zero winding number).
    pub fn contains(&self, p: &Vec3) -> bool {
        self.winding(p, None).is_some_and(|w| w != 0)
    }

    /// Whether `p` is inside the surface, if that is clear: `None` where the ray from
    /// `p` passes within round-off of a triangle's edge or `p` is within `tol` (m,
    /// along x) of the surface.
    pub fn decides(&self, p: &Vec3, tol: Real) -> Option<bool> {
        self.winding(p, Some(tol)).map(|w| w != 0)
    }

    /// The winding number of the surface about `p`; with `tol`, `None` where that
    /// count is not clear (see [`Solid::decides`]).
    fn winding(&self, p: &Vec3, tol: Option<Real>) -> Option<i32> {
        let j = ((p.y - self.origin.y) / self.h).floor();
        let k = ((p.z - self.origin.z) / self.h).floor();
        if !(j >= 0.0 && k >= 0.0 && (j as usize) < self.ny && (k as usize) < self.nz) {
            return Some(0);
        }
        let column = j as usize + self.ny * k as usize;
        let mut winding = 0;
        for &ti in &self.binned[self.first[column]..self.first[column + 1]] {
            let [a, b, c] = self.triangles[ti as usize].map(|i| self.vertices[i as usize]);
            let d = (b.y - a.y) * (c.z - a.z) - (c.y - a.y) * (b.z - a.z);
            if d == 0.0 {
                continue;
            }
            let u = ((p.y - a.y) * (c.z - a.z) - (c.y - a.y) * (p.z - a.z)) / d;
            let v = ((b.y - a.y) * (p.z - a.z) - (p.y - a.y) * (b.z - a.z)) / d;
            let x = a.x + u * (b.x - a.x) + v * (c.x - a.x);
            if let Some(tol) = tol {
                let grazes =
                    [u, v, 1.0 - u - v].iter().all(|&w| w >= -GRAZE) && [u, v, 1.0 - u - v].iter().any(|&w| w <= GRAZE);
                if grazes && x > p.x - tol || (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && (x - p.x).abs() <= tol) {
                    return None;
                }
            }
            if u < 0.0 || v < 0.0 || u + v > 1.0 {
                continue;
            }
            if x > p.x {
                winding += if d > 0.0 { 1 } else { -1 };
            }
        }
        Some(winding)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_is_inside_a_cube_exactly_when_its_coordinates_are_between_its_faces() {
        let cube = crate::sim::mesh::TriSurface::unit_cube();
        let solid = Solid::around(cube.vertices, cube.triangles);
        let mut seed = 7u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as Real / (1u64 << 53) as Real * 1.6 - 0.3
        };
        for _ in 0..2000 {
            let p = Vec3::new(next(), next(), next());
            let truth = p.iter().all(|&c| (0.0..=1.0).contains(&c));
            if p.iter().any(|&c| c.abs() < 1e-6 || (c - 1.0).abs() < 1e-6) {
                continue;
            }
            assert_eq!(solid.contains(&p), truth, "{p:?}");
            // A ray through the diagonal of a face's two triangles is left undecided.
            if (p.y - p.z).abs() > 1e-6 {
                assert_eq!(solid.decides(&p, 1e-9), Some(truth), "{p:?}");
            }
        }
        // Along the diagonal y = z the two triangles of the faces x = 0 and 1 meet: a
        // count by round-off, undecided.
        assert_eq!(solid.decides(&Vec3::new(0.5, 0.25, 0.25), 1e-9), None);
        // On a face: undecided.
        assert_eq!(solid.decides(&Vec3::new(1.0, 0.3, 0.6), 1e-9), None);
    }
}
