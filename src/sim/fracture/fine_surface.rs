//! A fine embedded surface cut along the element faces, so every triangle lies in one
//! element: what fracture clips at the cracks inside each element.
//!
//! For each surface triangle and each tetrahedron it passes through (flooding from the
//! elements of its corners): the triangle's plane cuts the tetrahedron in a convex
//! polygon whose corners are the mesh edges whose ends lie on opposite sides of the
//! plane (a node exactly on it counts as in front, so neighbours agree); that polygon
//! is clipped by the triangle's three edges. Vertices are named by what they lie on —
//! a mesh edge piercing the triangle, a surface edge crossing an element face, a
//! surface vertex — and placed by a formula of those entities alone, so the elements
//! on either side of a face make the same vertices and the cut surface stays closed.

use rustc_hash::FxHashMap as HashMap;

use super::TET_FACES;
use crate::sim::{Real, TetMesh, Vec3};

/// Crossings this close to an end of an edge (as a fraction of it) are that end: a
/// surface vertex on an element face, a node in a triangle's plane. The parameter is
/// computed from the same entities by every element, so all of them snap alike.
const SNAP: Real = 1e-9;

/// What a vertex of the cut surface is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum FineKey {
    /// A vertex of the original surface.
    Vertex(u32),
    /// Where the original surface edge (lower vertex first) crosses the plane of the
    /// mesh face (sorted nodes).
    EdgeFace((u32, u32), [u32; 3]),
    /// Where the mesh edge (sorted nodes) pierces the original triangle.
    EdgeTri((u32, u32), u32),
    /// A mesh node lying in the original triangle's plane, as the triangle meets it.
    NodeTri(u32, u32),
}

/// The smallest mesh simplex a vertex lies on: a node, an edge, a face (sorted global
/// nodes) or an element's interior.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Support {
    Node(u32),
    Edge([u32; 2]),
    Face([u32; 3]),
    Interior(u32),
}

/// The cut surface.
#[derive(Debug, Clone, Default)]
pub(crate) struct FineSurface {
    /// Rest position of each vertex.
    pub positions: Vec<Vec3>,
    /// What each vertex lies on.
    pub support: Vec<Support>,
    /// Triangles, outward as the original surface.
    pub triangles: Vec<[u32; 3]>,
    /// The element (of the mesh it was cut for) each triangle lies in.
    pub element: Vec<u32>,
}

/// Signed volume-like distance of `p` from the plane through `s` (in that order).
fn plane_distance(s: [&Vec3; 3], p: &Vec3) -> Real {
    (s[1] - s[0]).cross(&(s[2] - s[0])).dot(&(p - s[0]))
}

impl FineSurface {
    /// Cuts the embedded surface of `mesh` along its element faces; `adjacent[e][f]`
    /// is the element across face `f` ([`TET_FACES`] order) of element `e`, or
    /// `u32::MAX`.
    pub fn cut(mesh: &TetMesh, adjacent: &[[u32; 4]]) -> Self {
        let s = mesh.surface();
        let x = mesh.nodes();
        let tets = mesh.tets();
        let original = s.positions(tets, x);
        let mut out = FineSurface::default();
        let mut index: HashMap<FineKey, u32> = HashMap::default();
        let mut seen: Vec<u32> = vec![u32::MAX; tets.len()];
        let mut side: HashMap<u32, bool> = HashMap::default();
        for (ti, tri) in s.triangles.iter().enumerate() {
            let ti = ti as u32;
            let corners = tri.map(|v| original[v as usize]);
            let plane = [&corners[0], &corners[1], &corners[2]];
            let normal = (corners[1] - corners[0]).cross(&(corners[2] - corners[0]));
            if normal.norm() == 0.0 {
                continue; // a degenerate triangle encloses nothing
            }
            side.clear();
            let mut front = |n: u32| {
                *side
                    .entry(n)
                    .or_insert_with(|| plane_distance(plane, &x[n as usize]) >= 0.0)
            };
            let mut queue: Vec<u32> = tri.iter().map(|&v| s.vertex_tet[v as usize]).collect();
            while let Some(e) = queue.pop() {
                if seen[e as usize] == ti {
                    continue;
                }
                seen[e as usize] = ti;
                let t = tets[e as usize];
                let faces: [[u32; 3]; 4] = std::array::from_fn(|f| {
                    let mut g = TET_FACES[f].map(|k| t[k]);
                    g.sort_unstable();
                    g
                });
                // The plane's section of the element: corners on the crossing edges.
                let ahead: [bool; 4] = std::array::from_fn(|k| front(t[k]));
                let ahead_count = ahead.iter().filter(|&&a| a).count();
                if ahead_count == 0 || ahead_count == 4 {
                    continue;
                }
                let lone = if ahead_count == 1 || ahead_count == 3 {
                    (0..4).find(|&k| ahead[k] == (ahead_count == 1))
                } else {
                    None
                };
                let mut ring: Vec<(usize, usize)> = match lone {
                    Some(a) => (0..4).filter(|&k| k != a).map(|k| (a, k)).collect(),
                    None => {
                        let us: Vec<usize> = (0..4).filter(|&k| ahead[k]).collect();
                        let them: Vec<usize> = (0..4).filter(|&k| !ahead[k]).collect();
                        vec![(us[0], them[0]), (us[0], them[1]), (us[1], them[1]), (us[1], them[0])]
                    }
                };
                let mut poly: Vec<Corner> = ring
                    .iter()
                    .map(|&(i, j)| {
                        let (m, n) = (t[i].min(t[j]), t[i].max(t[j]));
                        // A node (all but) in the plane is that node.
                        let key = match edge_tri_parameter(x, &original, s, (m, n), ti) {
                            u if u < SNAP => FineKey::NodeTri(m, ti),
                            u if u > 1.0 - SNAP => FineKey::NodeTri(n, ti),
                            _ => FineKey::EdgeTri((m, n), ti),
                        };
                        let p = position(&key, x, &original, s);
                        Corner {
                            key,
                            p,
                            faces: faces_of(&key, &faces),
                            edges: 0,
                        }
                    })
                    .collect();
                // Counter-clockwise about the triangle's normal.
                let area: Vec3 = (1..poly.len() - 1)
                    .map(|k| (poly[k].p - poly[0].p).cross(&(poly[k + 1].p - poly[0].p)))
                    .sum();
                if area.dot(&normal) < 0.0 {
                    poly.reverse();
                    ring.reverse();
                }
                // Clip by the triangle's three edges (inside: to their left).
                for k in 0..3 {
                    let (a, b) = (tri[k], tri[(k + 1) % 3]);
                    let (pa, pb) = (corners[k], corners[(k + 1) % 3]);
                    let edge = (a.min(b), a.max(b));
                    let dist = |c: &Corner| -> Real {
                        if c.edges & (1 << k) != 0 {
                            0.0
                        } else {
                            (pb - pa).cross(&(c.p - pa)).dot(&normal)
                        }
                    };
                    let d: Vec<Real> = poly.iter().map(dist).collect();
                    let mut next = Vec::with_capacity(poly.len() + 2);
                    for i in 0..poly.len() {
                        let j = (i + 1) % poly.len();
                        if d[i] >= 0.0 {
                            next.push(poly[i]);
                        }
                        if (d[i] > 0.0 && d[j] < 0.0) || (d[i] < 0.0 && d[j] > 0.0) {
                            let (p, q) = (&poly[i], &poly[j]);
                            let common_face = p.faces & q.faces;
                            let common_edge = p.edges & q.edges;
                            let key = if common_edge != 0 {
                                // Along another triangle edge: the vertex between them.
                                let other = common_edge.trailing_zeros() as usize;
                                let v = if (other + 1) % 3 == k {
                                    tri[(k) % 3]
                                } else {
                                    tri[(k + 1) % 3]
                                };
                                FineKey::Vertex(v)
                            } else if common_face != 0 {
                                let g = faces[common_face.trailing_zeros() as usize];
                                // (Beyond the segment's ends, on its line, the corner is
                                // cut away by the next edges.)
                                match edge_face_parameter(x, &original, edge, g) {
                                    t if t.abs() < SNAP => FineKey::Vertex(edge.0),
                                    t if (t - 1.0).abs() < SNAP => FineKey::Vertex(edge.1),
                                    _ => FineKey::EdgeFace(edge, g),
                                }
                            } else {
                                // Not reached for a consistent section; its own name.
                                FineKey::NodeTri(u32::MAX - k as u32, ti)
                            };
                            let p = position(&key, x, &original, s);
                            let mut c = Corner {
                                key,
                                p,
                                faces: faces_of(&key, &faces),
                                edges: edges_of(&key, tri),
                            };
                            c.edges |= 1 << k;
                            if common_edge == 0 {
                                // On the face the clipped polygon edge lay on, even
                                // where the crossing is a surface vertex.
                                c.faces |= common_face;
                            }
                            next.push(c);
                        }
                    }
                    poly = next;
                    if poly.is_empty() {
                        break;
                    }
                }
                poly.dedup_by(|a, b| a.key == b.key);
                while poly.len() > 1 && poly[0].key == poly[poly.len() - 1].key {
                    poly.pop();
                }
                if poly.len() < 3 {
                    continue;
                }
                // Neighbours across every face the piece reaches.
                let reached = poly.iter().fold(0u8, |m, c| m | c.faces);
                for f in 0..4 {
                    let g = adjacent[e as usize][f];
                    if reached & (1 << f) != 0 && g != u32::MAX && seen[g as usize] != ti {
                        queue.push(g);
                    }
                }
                let ids: Vec<u32> = poly
                    .iter()
                    .map(|c| {
                        *index.entry(c.key).or_insert_with(|| {
                            out.positions.push(c.p);
                            out.support.push(support(&c.key, s, tets, e));
                            (out.positions.len() - 1) as u32
                        })
                    })
                    .collect();
                for k in 1..ids.len() - 1 {
                    out.triangles.push([ids[0], ids[k], ids[k + 1]]);
                    out.element.push(e);
                }
            }
        }
        out
    }
}

/// A corner of a piece being clipped: its name, position, the element faces (bits,
/// local) and triangle edges (bits) it lies on.
#[derive(Debug, Clone, Copy)]
struct Corner {
    key: FineKey,
    p: Vec3,
    faces: u8,
    edges: u8,
}

/// The local faces (bits) of an element (`faces`: sorted nodes) a vertex lies on.
fn faces_of(key: &FineKey, faces: &[[u32; 3]; 4]) -> u8 {
    (0..4).filter(|&f| lies_on(key, &faces[f])).fold(0, |m, f| m | (1 << f))
}

/// The edges (bits, edge k from corner k to k + 1) of triangle `tri` a vertex lies on.
fn edges_of(key: &FineKey, tri: &[u32; 3]) -> u8 {
    let mut m = 0;
    for k in 0..3 {
        let (a, b) = (tri[k], tri[(k + 1) % 3]);
        let on = match *key {
            FineKey::Vertex(v) => v == a || v == b,
            FineKey::EdgeFace(e, _) => e == (a.min(b), a.max(b)),
            _ => false,
        };
        if on {
            m |= 1 << k;
        }
    }
    m
}

/// Whether the vertex `key` lies on the face with sorted nodes `face` by construction.
fn lies_on(key: &FineKey, face: &[u32; 3]) -> bool {
    match key {
        FineKey::Vertex(_) => false,
        FineKey::EdgeFace(_, f) => f == face,
        FineKey::EdgeTri((a, b), _) => face.contains(a) && face.contains(b),
        FineKey::NodeTri(n, _) => face.contains(n),
    }
}

/// Where the line of surface edge `(a, b)` crosses the plane of face `face`, as a
/// parameter from `a` (in [0, 1] on the edge).
fn edge_face_parameter(x: &[Vec3], original: &[Vec3], (a, b): (u32, u32), face: [u32; 3]) -> Real {
    let pts = face.map(|n| &x[n as usize]);
    let (da, db) = (
        plane_distance(pts, &original[a as usize]),
        plane_distance(pts, &original[b as usize]),
    );
    if da == db { 0.5 } else { da / (da - db) }
}

/// Where the mesh edge `(m, n)` pierces the plane of surface triangle `ti`, as a
/// parameter from `m`.
fn edge_tri_parameter(
    x: &[Vec3],
    original: &[Vec3],
    s: &crate::sim::EmbeddedSurface,
    (m, n): (u32, u32),
    ti: u32,
) -> Real {
    let tri = s.triangles[ti as usize];
    let pts = tri.map(|v| &original[v as usize]);
    let (dm, dn) = (plane_distance(pts, &x[m as usize]), plane_distance(pts, &x[n as usize]));
    if dm == dn {
        0.5
    } else {
        (dm / (dm - dn)).clamp(0.0, 1.0)
    }
}

/// The position of a vertex, from its key alone.
fn position(key: &FineKey, x: &[Vec3], original: &[Vec3], s: &crate::sim::EmbeddedSurface) -> Vec3 {
    match *key {
        FineKey::Vertex(v) => original[v as usize],
        FineKey::EdgeFace((a, b), face) => {
            let t = edge_face_parameter(x, original, (a, b), face);
            let (pa, pb) = (original[a as usize], original[b as usize]);
            pa + (pb - pa) * t
        }
        FineKey::EdgeTri((m, n), ti) => {
            let t = edge_tri_parameter(x, original, s, (m, n), ti);
            x[m as usize] + (x[n as usize] - x[m as usize]) * t
        }
        FineKey::NodeTri(n, _) => x.get(n as usize).copied().unwrap_or_else(Vec3::zeros),
    }
}

/// What a vertex lies on (`e`: the element it was made in).
fn support(key: &FineKey, s: &crate::sim::EmbeddedSurface, tets: &[[u32; 4]], e: u32) -> Support {
    match *key {
        FineKey::Vertex(v) => {
            let home = tets[s.vertex_tet[v as usize] as usize];
            let w = s.vertex_bary[v as usize];
            let on: Vec<u32> = (0..4).filter(|&k| w[k] != 0.0).map(|k| home[k]).collect();
            match on.len() {
                1 => Support::Node(on[0]),
                2 => Support::Edge([on[0].min(on[1]), on[0].max(on[1])]),
                3 => {
                    let mut f = [on[0], on[1], on[2]];
                    f.sort_unstable();
                    Support::Face(f)
                }
                _ => Support::Interior(s.vertex_tet[v as usize]),
            }
        }
        FineKey::EdgeFace(_, face) => Support::Face(face),
        FineKey::EdgeTri((m, n), _) => Support::Edge([m, n]),
        FineKey::NodeTri(..) => Support::Interior(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::EmbeddedSurface;
    use crate::sim::mesh::{Resolution, TriSurface, read_obj_surface, sphere, tetrahedralize_surface, torus};

    fn adjacency(mesh: &TetMesh) -> Vec<[u32; 4]> {
        let mut adjacent = vec![[u32::MAX; 4]; mesh.tet_count()];
        let mut open: std::collections::HashMap<[u32; 3], (usize, usize)> = Default::default();
        for (e, t) in mesh.tets().iter().enumerate() {
            for (f, face) in TET_FACES.iter().enumerate() {
                let mut key = face.map(|k| t[k]);
                key.sort_unstable();
                if let Some((g, h)) = open.remove(&key) {
                    adjacent[e][f] = g as u32;
                    adjacent[g][h] = e as u32;
                } else {
                    open.insert(key, (e, f));
                }
            }
        }
        adjacent
    }

    #[test]
    fn the_surface_cut_along_element_faces_is_closed_and_encloses_the_same_volume() {
        // A cube whose faces lie on lattice planes: surface vertices on element faces,
        // edges and nodes — the degenerate cases.
        let cube = TriSurface::unit_cube();
        let trefoil = read_obj_surface(include_bytes!("../../../assets/trefoil.obj")).unwrap();
        for mesh in [
            torus(0.5, 0.2, Resolution::TargetTets(3_000)).unwrap(),
            sphere(0.5, Resolution::TargetTets(2_000)).unwrap(),
            tetrahedralize_surface(&trefoil, Resolution::TargetTets(5_000)).unwrap(),
            tetrahedralize_surface(&cube, Resolution::CellSize(0.25)).unwrap(),
            tetrahedralize_surface(&cube, Resolution::CellSize(0.3)).unwrap(),
        ] {
            let cut = FineSurface::cut(&mesh, &adjacency(&mesh));
            let surface = EmbeddedSurface {
                triangles: cut.triangles.clone(),
                ..Default::default()
            };
            let enclosed = surface.enclosed_volume(&cut.positions).expect("closed");
            let s = mesh.surface();
            let original = EmbeddedSurface {
                triangles: s.triangles.clone(),
                ..Default::default()
            }
            .enclosed_volume(&s.positions(mesh.tets(), mesh.nodes()))
            .unwrap();
            assert!(
                (enclosed - original).abs() < 1e-12 * original,
                "{enclosed} vs {original}"
            );
            // Every piece lies in its element: its centroid's barycentric weights there
            // are all non-negative (to round-off).
            for (t, &e) in cut.triangles.iter().zip(&cut.element) {
                let c = t.iter().map(|&v| cut.positions[v as usize]).sum::<Vec3>() / 3.0;
                let n = mesh.tets()[e as usize].map(|k| mesh.nodes()[k as usize]);
                let v = crate::sim::mesh::tet_signed_volume(&n[0], &n[1], &n[2], &n[3]);
                for f in TET_FACES {
                    let mut q = n;
                    let opposite = (0..4).find(|k| !f.contains(k)).unwrap();
                    q[opposite] = c;
                    let w = crate::sim::mesh::tet_signed_volume(&q[0], &q[1], &q[2], &q[3]) / v;
                    assert!(w > -1e-9, "piece outside its element ({w})");
                }
            }
            assert!(cut.triangles.len() > s.triangles.len());
        }
    }
}
