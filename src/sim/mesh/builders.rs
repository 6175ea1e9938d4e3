//! Mesh builders: a box lattice, and a torus and a sphere through
//! [`tetrahedralize_surface`] so their smooth surfaces are embedded.

use super::surface_to_tets::lattice_tets;
use super::{MeshError, Resolution, TetMesh, TriSurface, tetrahedralize_surface};
use crate::sim::{Real, Vec3};

/// A box `[min, max]` split into `cells[0] × cells[1] × cells[2]` cubes of six
/// tetrahedra each (Kuhn's subdivision: conforming, every element the same shape up to
/// a reflection). The drawn surface is the box's boundary.
///
/// A zero cell count returns [`MeshError::Empty`], an empty box
/// [`MeshError::Degenerate`].
pub fn box_lattice(min: Vec3, max: Vec3, cells: [usize; 3]) -> Result<TetMesh, MeshError> {
    box_lattice_where(min, max, cells, |_, _, _| true)
}

/// A box lattice like [`box_lattice`] keeping only the cells `(i, j, k)` for which
/// `keep` holds — notches, slots, L-shapes. Cells that would meet the rest only along
/// an edge make the boundary non-manifold and are reported as [`MeshError`]s; unused
/// lattice nodes are left out.
pub fn box_lattice_where(
    min: Vec3,
    max: Vec3,
    cells: [usize; 3],
    keep: impl Fn(usize, usize, usize) -> bool,
) -> Result<TetMesh, MeshError> {
    if cells.contains(&0) {
        return Err(MeshError::Empty);
    }
    let size = max - min;
    let h = Vec3::new(
        size.x / cells[0] as Real,
        size.y / cells[1] as Real,
        size.z / cells[2] as Real,
    );
    let [nx, ny, nz] = cells;
    let mask: Vec<bool> = (0..nx * ny * nz)
        .map(|c| keep(c % nx, (c / nx) % ny, c / (nx * ny)))
        .collect();
    let (nodes, tets, _) = lattice_tets(min, h, cells, &mask);
    TetMesh::new(nodes, tets)
}

/// A torus about the z axis: major radius `major` (centre of the tube), minor radius
/// `minor` (tube radius), m; `segments` around the ring and `sides` around the tube.
pub fn torus_surface(major: Real, minor: Real, segments: usize, sides: usize) -> TriSurface {
    let (segments, sides) = (segments.max(3), sides.max(3));
    let mut s = TriSurface::default();
    for i in 0..segments {
        let u = std::f64::consts::TAU * i as Real / segments as Real;
        for j in 0..sides {
            let v = std::f64::consts::TAU * j as Real / sides as Real;
            let rho = major + minor * v.cos();
            s.vertices
                .push(Vec3::new(rho * u.cos(), rho * u.sin(), minor * v.sin()));
        }
    }
    let id = |i: usize, j: usize| ((i % segments) * sides + (j % sides)) as u32;
    for i in 0..segments {
        for j in 0..sides {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            s.triangles.push([a, b, c]);
            s.triangles.push([a, c, d]);
        }
    }
    s
}

/// An icosphere of radius `radius`, m, centred at the origin, subdivided `levels` times
/// (20 · 4^levels triangles).
pub fn sphere_surface(radius: Real, levels: u32) -> TriSurface {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<Vec3> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| Vec3::from(*p).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut midpoint = |a: u32, b: u32, v: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push(((v[a as usize] + v[b as usize]) / 2.0).normalize());
                (v.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(f.len() * 4);
        for [a, b, c] in f {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = next;
    }
    TriSurface {
        vertices: v.into_iter().map(|p| p * radius).collect(),
        triangles: f,
    }
}

/// Cell size a resolution asks for inside a body of `volume` m³.
fn cell_size(resolution: Resolution, volume: Real) -> Real {
    match resolution {
        Resolution::CellSize(h) => h,
        Resolution::TargetTets(n) => (volume / (n.max(6) as Real / 6.0)).cbrt(),
    }
}

/// A solid torus (see [`torus_surface`]) meshed at `resolution`; its smooth surface,
/// tessellated about twice as finely as the lattice, is embedded in the elements.
pub fn torus(major: Real, minor: Real, resolution: Resolution) -> Result<TetMesh, MeshError> {
    let volume = 2.0 * std::f64::consts::PI.powi(2) * major * minor * minor;
    let h = cell_size(resolution, volume);
    let segments = ((std::f64::consts::TAU * (major + minor) / (0.5 * h)).ceil() as usize).clamp(12, 2048);
    let sides = ((std::f64::consts::TAU * minor / (0.5 * h)).ceil() as usize).clamp(8, 1024);
    tetrahedralize_surface(&torus_surface(major, minor, segments, sides), resolution)
}

/// A solid ball of `radius`, m, meshed at `resolution`, with an icosphere surface about
/// twice as fine as the lattice embedded in it.
pub fn sphere(radius: Real, resolution: Resolution) -> Result<TetMesh, MeshError> {
    let volume = 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
    let h = cell_size(resolution, volume);
    // Icosphere edge ≈ 1.05 r / 2^levels.
    let levels = ((1.05 * radius / (0.5 * h)).log2().ceil().max(1.0) as u32).min(8);
    tetrahedralize_surface(&sphere_surface(radius, levels), resolution)
}
