//! Closed triangle surface → tetrahedra, keeping the surface embedded.
//!
//! A cubic lattice is laid over the surface's bounds; a cell is kept when its centre is
//! inside the surface (winding number along a ray, binned per lattice row so the whole
//! lattice is classified in one sweep) or when a surface triangle overlaps it (exact
//! separating-axis test). Kept cells are split into six tetrahedra (Kuhn's
//! subdivision, conforming between neighbours). Cells that would meet their neighbours
//! only along an edge are filled in so the boundary stays edge-manifold. Each surface
//! vertex is then stored as barycentric coordinates of the tetrahedron that holds it,
//! so the drawn surface is the real one, not the lattice.
//!
//! Accuracy: the tetrahedra cover the surface by at most one cell. Elements in cells
//! the surface cuts are partly void: each gets the fraction of 35 interior sample
//! points that lie inside the surface as its material fraction, which weights its
//! mass and stiffness, so the body's mass is ρ × the enclosed volume to well under
//! 1 % (the per-element error averages out; see the mesher tests).
//! Cost: linear in cells plus (triangles × cells each overlaps).

use super::{EmbeddedSurface, MeshError, TetMesh};
use crate::sim::{Real, Vec3};

/// A triangle surface: the input of [`tetrahedralize_surface`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriSurface {
    /// Vertex positions, m.
    pub vertices: Vec<Vec3>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl TriSurface {
    /// Volume enclosed by the surface, m³ (divergence theorem; positive when outward).
    pub fn enclosed_volume(&self) -> Real {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize]);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// Total area, m².
    pub fn area(&self) -> Real {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize]);
                (b - a).cross(&(c - a)).norm() / 2.0
            })
            .sum()
    }

    fn check(&self) -> Result<(), MeshError> {
        if self.triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        if let Some(node) = self.vertices.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(MeshError::NonFiniteNode { node });
        }
        for (e, t) in self.triangles.iter().enumerate() {
            if let Some(&i) = t.iter().find(|&&i| i as usize >= self.vertices.len()) {
                return Err(MeshError::IndexOutOfRange {
                    tet: e,
                    index: i as usize,
                    nodes: self.vertices.len(),
                });
            }
        }
        Ok(())
    }
}

/// How fine to mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Resolution {
    /// Lattice cell edge length, m.
    CellSize(Real),
    /// About this many tetrahedra (the count reached is within a boundary layer of it).
    TargetTets(usize),
}

/// The six Kuhn tetrahedra of the unit cube, as corner indices (bit 0 = x, 1 = y, 2 = z),
/// each ordered for positive volume.
const KUHN: [[usize; 4]; 6] = kuhn_tets();

const fn kuhn_tets() -> [[usize; 4]; 6] {
    let perms = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
    let mut out = [[0; 4]; 6];
    let mut i = 0;
    while i < 6 {
        let p = perms[i];
        let a = 1 << p[0];
        let b = a | (1 << p[1]);
        // Even permutations of the axes give positive volume with (0, a, b, 7).
        let even = i == 0 || i == 3 || i == 4;
        out[i] = if even { [0, a, b, 7] } else { [0, b, a, 7] };
        i += 1;
    }
    out
}

/// Splits every selected cell of a lattice into Kuhn tetrahedra; returns the nodes, the
/// tetrahedra and, per cell, the index of its first tetrahedron (`u32::MAX` when unused).
pub(crate) fn lattice_tets(
    origin: Vec3,
    h: Vec3,
    dims: [usize; 3],
    keep: &[bool],
) -> (Vec<Vec3>, Vec<[u32; 4]>, Vec<u32>) {
    let [nx, ny, nz] = dims;
    let vid = |i: usize, j: usize, k: usize| i + (nx + 1) * (j + (ny + 1) * k);
    let mut node_of = vec![u32::MAX; (nx + 1) * (ny + 1) * (nz + 1)];
    let mut nodes = Vec::new();
    let mut tets = Vec::with_capacity(keep.iter().filter(|&&k| k).count() * 6);
    let mut first_tet = vec![u32::MAX; keep.len()];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let c = i + nx * (j + ny * k);
                if !keep[c] {
                    continue;
                }
                let mut corner = [0u32; 8];
                for (b, slot) in corner.iter_mut().enumerate() {
                    let (di, dj, dk) = (b & 1, (b >> 1) & 1, (b >> 2) & 1);
                    let g = vid(i + di, j + dj, k + dk);
                    if node_of[g] == u32::MAX {
                        node_of[g] = nodes.len() as u32;
                        nodes.push(Vec3::new(
                            origin.x + (i + di) as Real * h.x,
                            origin.y + (j + dj) as Real * h.y,
                            origin.z + (k + dk) as Real * h.z,
                        ));
                    }
                    *slot = node_of[g];
                }
                first_tet[c] = tets.len() as u32;
                for t in KUHN {
                    tets.push(t.map(|b| corner[b]));
                }
            }
        }
    }
    (nodes, tets, first_tet)
}

/// Does triangle `(a, b, c)` overlap the box `centre ± half`? Separating-axis test over
/// the box axes, the triangle normal and the nine edge cross products.
fn tri_box_overlap(centre: &Vec3, half: &Vec3, a: &Vec3, b: &Vec3, c: &Vec3) -> bool {
    let v = [a - centre, b - centre, c - centre];
    let f = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    let mut axes: Vec<Vec3> = Vec::with_capacity(13);
    axes.extend([Vec3::x(), Vec3::y(), Vec3::z()]);
    axes.push(f[0].cross(&f[1]));
    for e in [Vec3::x(), Vec3::y(), Vec3::z()] {
        for fj in &f {
            axes.push(e.cross(fj));
        }
    }
    axes.iter().all(|ax| {
        if ax.norm_squared() < 1e-30 {
            return true;
        }
        let p = [ax.dot(&v[0]), ax.dot(&v[1]), ax.dot(&v[2])];
        let r = half.x * ax.x.abs() + half.y * ax.y.abs() + half.z * ax.z.abs();
        let lo = p[0].min(p[1]).min(p[2]);
        let hi = p[0].max(p[1]).max(p[2]);
        !(lo > r || hi < -r)
    })
}

/// Meshes the inside of a closed, outward-oriented triangle surface with tetrahedra and
/// embeds the surface in them (see the module docs for the method and its accuracy).
pub fn tetrahedralize_surface(surface: &TriSurface, resolution: Resolution) -> Result<TetMesh, MeshError> {
    surface.check()?;
    let Resolution::TargetTets(target) = resolution else {
        return tetrahedralize_at(surface, resolution);
    };
    // The boundary layer of cut cells adds to the interior count, more so on coarse
    // meshes: rescale the cell size by the count reached until within 5 %.
    let mut h = (surface.enclosed_volume().abs() / (target.max(6) as Real / 6.0)).cbrt();
    let mut best = tetrahedralize_at(surface, Resolution::CellSize(h))?;
    for _ in 0..4 {
        let ratio = best.tet_count() as Real / target.max(1) as Real;
        if (ratio - 1.0).abs() < 0.05 {
            break;
        }
        h *= ratio.cbrt();
        let next = tetrahedralize_at(surface, Resolution::CellSize(h))?;
        let closer =
            (next.tet_count() as Real - target as Real).abs() < (best.tet_count() as Real - target as Real).abs();
        if closer {
            best = next;
        }
    }
    Ok(best)
}

fn tetrahedralize_at(surface: &TriSurface, resolution: Resolution) -> Result<TetMesh, MeshError> {
    let mut lo = Vec3::repeat(Real::INFINITY);
    let mut hi = Vec3::repeat(Real::NEG_INFINITY);
    for p in &surface.vertices {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let h = match resolution {
        Resolution::CellSize(h) => h,
        Resolution::TargetTets(n) => {
            let volume = surface.enclosed_volume().abs();
            (volume / (n.max(6) as Real / 6.0)).cbrt()
        }
    };
    if !(h.is_finite() && h > 0.0) {
        return Err(MeshError::Empty);
    }
    // Unequal offsets per axis: the lattice's planes — axis planes and the Kuhn
    // diagonals x − y, y − z, x − z = const — then miss the flat faces, straight
    // edges and diagonals a modelled surface puts at round coordinates, which would
    // otherwise lie exactly in element faces.
    let origin = lo - Vec3::new(0.5, 0.627, 0.811) * h;
    let dims: [usize; 3] = std::array::from_fn(|a| (((hi[a] - origin[a]) / h).ceil() as usize + 1).max(1));
    let [nx, ny, nz] = dims;
    let cell = |i: usize, j: usize, k: usize| i + nx * (j + ny * k);
    let mut keep = vec![false; nx * ny * nz];

    // 1. Cell centres inside the surface: one ray along +x per (j, k) row, winding number.
    //    The rays are nudged off the lattice by irrational fractions of a cell so they
    //    do not pass through the surface's vertices or edges on regular inputs.
    let (ey, ez) = (
        0.5 + 1e-4 * std::f64::consts::SQRT_2,
        0.5 + 1e-4 * std::f64::consts::PI / 3.0,
    );
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); ny * nz];
    for (ti, t) in surface.triangles.iter().enumerate() {
        let [a, b, c] = t.map(|i| surface.vertices[i as usize]);
        let ymin = a.y.min(b.y).min(c.y);
        let ymax = a.y.max(b.y).max(c.y);
        let zmin = a.z.min(b.z).min(c.z);
        let zmax = a.z.max(b.z).max(c.z);
        let j0 = ((ymin - origin.y) / h - ey).ceil().max(0.0) as isize;
        let j1 = (((ymax - origin.y) / h - ey).floor() as isize).min(ny as isize - 1);
        let k0 = ((zmin - origin.z) / h - ez).ceil().max(0.0) as isize;
        let k1 = (((zmax - origin.z) / h - ez).floor() as isize).min(nz as isize - 1);
        for k in k0..=k1 {
            for j in j0..=j1 {
                bins[j as usize + ny * k as usize].push(ti as u32);
            }
        }
    }
    let mut crossings: Vec<(Real, i32)> = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            let bin = &bins[j + ny * k];
            if bin.is_empty() {
                continue;
            }
            let (y, z) = (origin.y + (j as Real + ey) * h, origin.z + (k as Real + ez) * h);
            crossings.clear();
            for &ti in bin {
                let [a, b, c] = surface.triangles[ti as usize].map(|i| surface.vertices[i as usize]);
                // 2D barycentrics of (y, z) in the triangle's yz projection.
                let d = (b.y - a.y) * (c.z - a.z) - (c.y - a.y) * (b.z - a.z);
                if d == 0.0 {
                    continue;
                }
                let u = ((y - a.y) * (c.z - a.z) - (c.y - a.y) * (z - a.z)) / d;
                let v = ((b.y - a.y) * (z - a.z) - (y - a.y) * (b.z - a.z)) / d;
                if u < 0.0 || v < 0.0 || u + v > 1.0 {
                    continue;
                }
                let x = a.x + u * (b.x - a.x) + v * (c.x - a.x);
                crossings.push((x, if d > 0.0 { 1 } else { -1 }));
            }
            crossings.sort_unstable_by(|p, q| p.0.total_cmp(&q.0));
            let mut winding = 0;
            let mut next = 0;
            for i in 0..nx {
                let xc = origin.x + (i as Real + 0.5) * h;
                while next < crossings.len() && crossings[next].0 < xc {
                    winding += crossings[next].1;
                    next += 1;
                }
                if winding != 0 {
                    keep[cell(i, j, k)] = true;
                }
            }
        }
    }
    drop(bins);

    // 2. Cells a triangle overlaps (slightly enlarged so touching counts): kept, and
    //    partly void.
    let mut cut = vec![false; keep.len()];
    let half = Vec3::repeat(0.5 * h * (1.0 + 1e-9));
    let to_cell = |x: Real, a: usize| (((x - origin[a]) / h).floor().max(0.0) as usize).min(dims[a] - 1);
    for t in &surface.triangles {
        let [a, b, c] = t.map(|i| surface.vertices[i as usize]);
        let tlo = a.inf(&b).inf(&c);
        let thi = a.sup(&b).sup(&c);
        let (i0, i1) = (to_cell(tlo.x - 1e-9 * h, 0), to_cell(thi.x + 1e-9 * h, 0));
        let (j0, j1) = (to_cell(tlo.y - 1e-9 * h, 1), to_cell(thi.y + 1e-9 * h, 1));
        let (k0, k1) = (to_cell(tlo.z - 1e-9 * h, 2), to_cell(thi.z + 1e-9 * h, 2));
        for k in k0..=k1 {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let ci = cell(i, j, k);
                    if cut[ci] {
                        continue;
                    }
                    let centre = origin + Vec3::new(i as Real + 0.5, j as Real + 0.5, k as Real + 0.5) * h;
                    if tri_box_overlap(&centre, &half, &a, &b, &c) {
                        keep[ci] = true;
                        cut[ci] = true;
                    }
                }
            }
        }
    }

    // 3. No two cells may meet along an edge alone (the boundary would not be a manifold).
    let inside_only = keep.clone();
    fill_edge_contacts(&mut keep, dims);

    let (nodes, tets, first_tet) = lattice_tets(origin, Vec3::repeat(h), dims, &keep);

    // 4. Material fractions of the elements in cut (or filled-in) cells, by testing
    //    35 fixed interior points of each against the surface.
    let columns = super::solid::Solid::new(surface.vertices.clone(), surface.triangles.clone(), origin, h, ny, nz);
    let mut fraction = vec![1.0; tets.len()];
    for (c, &f) in first_tet.iter().enumerate() {
        // Whole cells (centre inside, no triangle through them) keep fraction 1.
        let whole = inside_only[c] && !cut[c];
        if f == u32::MAX || whole {
            continue;
        }
        for e in f as usize..f as usize + 6 {
            let x = tets[e].map(|n| nodes[n as usize]);
            let inside = SAMPLES
                .iter()
                .filter(|w| columns.contains(&(x[0] * w[0] + x[1] * w[1] + x[2] * w[2] + x[3] * w[3])))
                .count();
            // An element with no sample inside still keeps a sliver of material, so
            // its nodes have mass and the system stays definite.
            fraction[e] = (inside as Real / SAMPLES.len() as Real).max(0.5 / SAMPLES.len() as Real);
        }
    }

    // 5. Embed each surface vertex in the element of its cell that holds it best.
    let mut embedded = EmbeddedSurface {
        triangles: surface.triangles.clone(),
        vertex_tet: Vec::with_capacity(surface.vertices.len()),
        vertex_bary: Vec::with_capacity(surface.vertices.len()),
        crack: Vec::new(),
    };
    for p in &surface.vertices {
        let (ci, cj, ck) = (to_cell(p.x, 0), to_cell(p.y, 1), to_cell(p.z, 2));
        let mut best = (Real::NEG_INFINITY, 0u32, [0.0; 4]);
        // The vertex's own cell is kept (a triangle touches it); its neighbours are
        // searched too, for vertices on a cell face.
        for dk in -1i64..=1 {
            for dj in -1i64..=1 {
                for di in -1i64..=1 {
                    let (i, j, k) = (ci as i64 + di, cj as i64 + dj, ck as i64 + dk);
                    if i < 0 || j < 0 || k < 0 || i >= nx as i64 || j >= ny as i64 || k >= nz as i64 {
                        continue;
                    }
                    let f = first_tet[cell(i as usize, j as usize, k as usize)];
                    if f == u32::MAX {
                        continue;
                    }
                    for e in f..f + 6 {
                        let w = barycentric(&tets[e as usize].map(|n| nodes[n as usize]), p);
                        let m = w.iter().cloned().fold(Real::INFINITY, Real::min);
                        if m > best.0 {
                            best = (m, e, w);
                        }
                    }
                }
            }
        }
        embedded.vertex_tet.push(best.1);
        embedded.vertex_bary.push(best.2);
    }
    TetMesh::with_surface(nodes, tets, embedded)?.with_material_fractions(fraction)
}

/// Barycentric coordinates `((i, j, k, l) + ¼) / 5` with `i + j + k + l = 4`: 35
/// points spread through a tetrahedron, none on its boundary.
const SAMPLES: [[Real; 4]; 35] = sample_points();

const fn sample_points() -> [[Real; 4]; 35] {
    let mut out = [[0.0; 4]; 35];
    let mut n = 0;
    let mut i = 0;
    while i <= 4 {
        let mut j = 0;
        while i + j <= 4 {
            let mut k = 0;
            while i + j + k <= 4 {
                let l = 4 - i - j - k;
                out[n] = [
                    (i as Real + 0.25) / 5.0,
                    (j as Real + 0.25) / 5.0,
                    (k as Real + 0.25) / 5.0,
                    (l as Real + 0.25) / 5.0,
                ];
                n += 1;
                k += 1;
            }
            j += 1;
        }
        i += 1;
    }
    out
}

#[cfg(test)]
impl TriSurface {
    /// The unit cube's surface (corners at 0 and 1), outward, two triangles a face.
    pub(crate) fn unit_cube() -> Self {
        let vertices = (0..8)
            .map(|i| Vec3::new((i & 1) as Real, ((i >> 1) & 1) as Real, ((i >> 2) & 1) as Real))
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let triangles = quads
            .iter()
            .flat_map(|f| [[f[0], f[1], f[2]], [f[0], f[2], f[3]]])
            .collect();
        Self { vertices, triangles }
    }
}

/// Barycentric coordinates of `p` in the tetrahedron `x`.
pub(crate) fn barycentric(x: &[Vec3; 4], p: &Vec3) -> [Real; 4] {
    let m = crate::sim::Mat3::from_columns(&[x[1] - x[0], x[2] - x[0], x[3] - x[0]]);
    let w = m.try_inverse().map(|inv| inv * (p - x[0])).unwrap_or_else(Vec3::zeros);
    [1.0 - w.x - w.y - w.z, w.x, w.y, w.z]
}

/// Adds cells until no two kept cells share only an edge (with both other cells around
/// that edge empty).
fn fill_edge_contacts(keep: &mut [bool], [nx, ny, nz]: [usize; 3]) {
    let idx = |i: usize, j: usize, k: usize| i + nx * (j + ny * k);
    loop {
        let mut changed = false;
        // For each axis, the four cells around every interior lattice edge along it.
        for axis in 0..3 {
            let (na, nb, nc) = match axis {
                0 => (nx, ny, nz),
                1 => (ny, nz, nx),
                _ => (nz, nx, ny),
            };
            let at = |a: usize, b: usize, c: usize| match axis {
                0 => idx(a, b, c),
                1 => idx(c, a, b),
                _ => idx(b, c, a),
            };
            for c in 1..nc {
                for b in 1..nb {
                    for a in 0..na {
                        let q = [at(a, b - 1, c - 1), at(a, b, c - 1), at(a, b - 1, c), at(a, b, c)];
                        let k = q.map(|i| keep[i]);
                        if (k[0] && k[3] && !k[1] && !k[2]) || (k[1] && k[2] && !k[0] && !k[3]) {
                            let fill = if k[0] { q[1] } else { q[0] };
                            keep[fill] = true;
                            changed = true;
                        }
                    }
                }
            }
        }
        if !changed {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kuhn_tetrahedra_fill_the_unit_cube_with_positive_volumes() {
        let corner = |b: usize| Vec3::new((b & 1) as Real, ((b >> 1) & 1) as Real, ((b >> 2) & 1) as Real);
        let mut total = 0.0;
        for t in KUHN {
            let v = super::super::tet_signed_volume(&corner(t[0]), &corner(t[1]), &corner(t[2]), &corner(t[3]));
            assert!((v - 1.0 / 6.0).abs() < 1e-15, "{t:?} has volume {v}");
            total += v;
        }
        assert!((total - 1.0).abs() < 1e-15);
    }
}
