//! Clipping a fine embedded surface at the cracks, element by element.
//!
//! The surface is first cut along the element faces ([`FineSurface`]), so each of its
//! triangles lies in one element. In an element with cuts, the cracks divide it into
//! the cones from its centroid over the regions its cuts make on its faces
//! ([`EdgeCuts::face_regions`]); a piece of material is the union of its regions'
//! cones. Each surface triangle is clipped by each cone (by the planes through the
//! centroid and the region's edges) and the part inside goes to the replica of that
//! region's piece. Each crack wall (a cone side between regions of different pieces)
//! is split by the surface's trace on it and keeps the part behind the surface, inside
//! the material. Every new vertex is named by what it lies on, so the parts made on
//! either side of a wall, and by the elements on either side of a face, share their
//! vertices: each fragment's surface is closed.

use rustc_hash::FxHashMap as HashMap;

use super::fine_surface::{FineSurface, Support};
use super::virtual_nodes::{find, union};
use super::{Corner, EdgeCuts, TET_EDGES, TET_FACES};
use crate::sim::mesh::solid::Solid;
use crate::sim::mesh::tet_signed_volume;
use crate::sim::{Real, Vec3};

/// A corner of the crack geometry named by global (domain) ids, the same from every
/// element that sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum GCorner {
    Node(u32),
    Cut(u32, u32),
    FaceCenter([u32; 3]),
    Centroid(u32),
}

/// What a vertex of the clipped surface is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum GeoKey {
    /// A corner of the crack geometry.
    Corner(GCorner),
    /// A vertex of the cut fine surface.
    Fine(u32),
    /// Where the fine surface edge crosses the plane through element `e`'s centroid
    /// and two region corners.
    ClipEdge((u32, u32), u32, GCorner, GCorner),
    /// Where a fine surface edge on an element face crosses a segment of that face's
    /// cuts.
    FaceCross((u32, u32), GCorner, GCorner),
    /// Where the line from element `e`'s centroid to a corner pierces a fine triangle.
    ConeEdge(u32, u32, GCorner),
    /// A crossing one fine triangle's clip in one region names alone (triangle,
    /// region, side, edge; the edge's bit 31 set for the line to a cut point): one
    /// that a later side cuts away again, or one on a cone edge lying in the
    /// surface, which the weld joins to what meets it.
    Passing(u32, u32, u32, u32),
}

/// A vertex of a clipped polygon: its name, the local nodes (bits) of its element it
/// lies on (all four: inside), its rest position, and — for corners of the crack
/// geometry — its exact barycentric weights.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Vtx {
    pub key: GeoKey,
    pub support: u8,
    pub pos: Vec3,
}

/// A segment of the surface's trace on a wall, as the surface runs it, with the
/// surface's normal there.
type Trace = (Vtx, Vtx, Vec3);

/// A vertex while clipping: what it lies on too.
#[derive(Debug, Clone, Copy)]
struct Clip {
    v: Vtx,
    /// The fine edge it lies on (sorted vertex ids), if any.
    fine_edge: Option<(u32, u32)>,
    /// A second fine edge (a fine vertex lies on two of its triangle's edges).
    fine_edge2: Option<(u32, u32)>,
    /// The cone planes (index into the region's sides) it lies on, as bits.
    planes: u32,
}

/// The canonical rest position of a crack corner.
fn corner_pos(x: &[Vec3], cuts: &EdgeCuts, c: &GCorner, centroid: &Vec3) -> Vec3 {
    let cut = |a: u32, b: u32| {
        let t = cuts.get(a, b).unwrap_or(0.5);
        x[a as usize] + (x[b as usize] - x[a as usize]) * t
    };
    match *c {
        GCorner::Node(n) => x[n as usize],
        GCorner::Cut(a, b) => cut(a, b),
        GCorner::FaceCenter([a, b, c]) => (cut(a, b) + cut(b, c) + cut(a, c)) / 3.0,
        GCorner::Centroid(_) => *centroid,
    }
}

fn global(c: &Corner, t: &[u32; 4], e: u32) -> GCorner {
    match *c {
        Corner::Node(k) => GCorner::Node(t[k]),
        Corner::Cut(u, v) => GCorner::Cut(t[u].min(t[v]), t[u].max(t[v])),
        Corner::FaceCenter([a, b, c]) => {
            let mut f = [t[a], t[b], t[c]];
            f.sort_unstable();
            GCorner::FaceCenter(f)
        }
        Corner::Centroid => GCorner::Centroid(e),
    }
}

/// The local nodes (bits) a crack corner lies on.
fn corner_support(c: &Corner) -> u8 {
    match *c {
        Corner::Node(k) => 1 << k,
        Corner::Cut(u, v) => (1 << u) | (1 << v),
        Corner::FaceCenter([a, b, c]) => (1 << a) | (1 << b) | (1 << c),
        Corner::Centroid => 0b1111,
    }
}

/// The local nodes (bits) of element `t` a fine vertex lies on.
fn fine_support(s: &Support, t: &[u32; 4]) -> u8 {
    let bit = |n: u32| t.iter().position(|&m| m == n).map_or(0u8, |k| 1 << k);
    match s {
        Support::Node(n) => bit(*n),
        Support::Edge(e) => e.iter().fold(0, |m, &n| m | bit(n)),
        Support::Face(f) => f.iter().fold(0, |m, &n| m | bit(n)),
        Support::Interior(_) => 0b1111,
    }
}

/// Where the segment `a → b` crosses the line through `p`, `q` (all in the plane of
/// normal `n`), as a parameter from `a`.
fn segment_line_parameter(a: &Vec3, b: &Vec3, p: &Vec3, q: &Vec3, n: &Vec3) -> Real {
    let dir = q - p;
    let side = |y: &Vec3| dir.cross(&(y - p)).dot(n);
    let (da, db) = (side(a), side(b));
    if da == db { 0.5 } else { da / (da - db) }
}

/// Where the line from `c` through `r` pierces the plane of triangle `tri`; `None`
/// where the line runs along the plane (within [`SNAP`] of its direction), as a line
/// from a centroid lying in a flat surface to a cut point lying in it too does: it
/// pierces the plane nowhere in particular.
fn line_plane(c: &Vec3, r: &Vec3, tri: [&Vec3; 3]) -> Option<Vec3> {
    let n = (tri[1] - tri[0]).cross(&(tri[2] - tri[0]));
    let (dc, dr) = (n.dot(&(c - tri[0])), n.dot(&(r - tri[0])));
    if (dc - dr).abs() <= SNAP * n.norm() * (r - c).norm() {
        return None;
    }
    Some(c + (r - c) * (dc / (dc - dr)))
}

/// The parts of the fine surface each replica of a split holds, clipped at the
/// cracks, and the crack walls inside it: `emit(replica, polygon, is_crack)` for
/// each (outward). Elements
/// without cuts pass their triangles through whole.
#[allow(clippy::too_many_arguments)]
pub(crate) fn clip(
    x: &[Vec3],
    tets: &[[u32; 4]],
    fine: &FineSurface,
    cuts: &EdgeCuts,
    element_piece: &[u8],
    first_replica: &[u32],
    solid: &dyn Fn(usize) -> bool,
    enclosed: Option<&Solid>,
    cache: &mut ClipCache,
    emit: &mut dyn FnMut(usize, &[Vtx], bool),
) {
    // Each element's fine triangles, in order (one list: a split of a large body
    // allocated a list per element the surface crosses).
    let (in_elements, first) = crate::sim::bucket_by(
        tets.len(),
        || (0..fine.element.len() as u32).map(|i| (fine.element[i as usize], i)),
        |&(e, _)| e as usize,
    );
    let in_elements: Vec<u32> = in_elements.into_iter().map(|(_, i)| i).collect();
    let by_element = |e: usize| &in_elements[first[e]..first[e + 1]];
    let fine_vtx = |v: u32, t: &[u32; 4]| Vtx {
        key: GeoKey::Fine(v),
        support: fine_support(&fine.support[v as usize], t),
        pos: fine.positions[v as usize],
    };
    for (e, orig) in tets.iter().enumerate() {
        let replicas = first_replica[e] as usize..first_replica[e + 1] as usize;
        if replicas.is_empty() {
            continue;
        }
        let holding = |mask: u8| replicas.clone().find(|&r| element_piece[r] & mask != 0);
        let cut_here = cuts.pattern(orig).iter().any(|&c| c);
        if !cut_here {
            for &i in by_element(e) {
                let poly = fine.triangles[i as usize].map(|v| fine_vtx(v, orig));
                emit(replicas.start, &poly, false);
            }
            continue;
        }
        // The clip depends only on the element's cuts and how its pieces are grouped
        // into replicas: an element clipped by an earlier split of this domain the
        // same way is replayed.
        let edge_cuts = TET_EDGES.map(|(a, b)| cuts.get(orig[a], orig[b]).map_or(u64::MAX, Real::to_bits));
        let masks = || replicas.clone().map(|r| element_piece[r]);
        let same = |k: &&ClippedElement| k.signature.cuts == edge_cuts && k.signature.masks.iter().copied().eq(masks());
        if let Some(kept) = cache.0.get(&(e as u32)).filter(same) {
            for (mask, crack, poly) in kept.polygons() {
                if let Some(r) = replicas.clone().find(|&r| element_piece[r] == mask) {
                    emit(r, poly, crack);
                }
            }
            continue;
        }
        let (mut polygons, mut corners) = (Vec::new(), Vec::new());
        // The element's polygons are kept, then welded where clipping made one point
        // twice (`weld_coincident`), then drawn.
        let mut collect = |r: usize, poly: &[Vtx], crack: bool| {
            polygons.push((element_piece[r], crack, poly.len() as u32));
            corners.extend_from_slice(poly);
        };
        // The cones' apex: the centre of a flat crack's cut points, so its walls lie in
        // the crack and tile it; else the element's centroid.
        let centroid: Vec3 = match cuts.crack_ring(x, orig, 0).filter(|_| cuts.is_planar(orig)) {
            Some(ring) => {
                ring.iter()
                    .map(|&(i, j)| corner_pos(x, cuts, &global(&Corner::Cut(i, j), orig, e as u32), &Vec3::zeros()))
                    .sum::<Vec3>()
                    / ring.len() as Real
            }
            None => orig.iter().map(|&n| x[n as usize]).sum::<Vec3>() / 4.0,
        };
        // The element's extent, m: what is nearer a plane than `SNAP` of it is on it.
        let size = orig
            .iter()
            .map(|&n| (x[n as usize] - x[orig[0] as usize]).norm())
            .fold(0.0, Real::max);
        // An apex on the surface (a flat face through the element's centroid, where
        // the mesher's lattice is symmetric about it) puts cone sides in the surface,
        // and the surface's polygons there on the cones either side of them both:
        // moved off it, by far more than round-off and too little to see.
        let centroid = off_surface(fine, by_element(e), centroid, size);
        // A corner of the crack geometry as a vertex, and the cones' apex.
        let corner = |c: Corner| {
            let g = global(&c, orig, e as u32);
            Vtx {
                key: GeoKey::Corner(g),
                support: corner_support(&c),
                pos: corner_pos(x, cuts, &g, &centroid),
            }
        };
        let apex = corner(Corner::Centroid);
        // The regions of the element's faces, with their replicas.
        let mut regions: Vec<(u8, Vec<Corner>, usize)> = Vec::new();
        for face in &TET_FACES {
            for (mask, poly) in cuts.face_regions(orig, face) {
                if let Some(r) = holding(mask) {
                    regions.push((mask, poly, r));
                }
            }
        }
        // Trace of the surface on each wall: (wall's region index, side index) →
        // segments with the surface normal.
        let mut traces: HashMap<(usize, usize), Vec<Trace>> = HashMap::default();
        for &i in by_element(e) {
            let tri = fine.triangles[i as usize];
            let pts = tri.map(|v| &fine.positions[v as usize]);
            let normal = (pts[1] - pts[0]).cross(&(pts[2] - pts[0]));
            // The face (local node bits) a fine edge lies on, if any.
            let edge_on_face = |fa: u32, fb: u32| {
                let (sa, sb) = (
                    fine_support(&fine.support[fa as usize], orig),
                    fine_support(&fine.support[fb as usize], orig),
                );
                (0..4)
                    .map(|skip| 0b1111u8 & !(1 << skip))
                    .find(|&f| sa & !f == 0 && sb & !f == 0)
            };
            for (ri, (mask, corners, r)) in regions.iter().enumerate() {
                let n = corners.len();
                let gc: Vec<GCorner> = corners.iter().map(|c| global(c, orig, e as u32)).collect();
                let cp: Vec<Vec3> = gc.iter().map(|c| corner_pos(x, cuts, c, &centroid)).collect();
                let cs: Vec<u8> = corners.iter().map(corner_support).collect();
                // The cone's sides, between the corners that are not crack fronts on
                // an edge (those lie on the side along that element edge).
                let front =
                    |k: usize| matches!(corners[k], Corner::Cut(u, v) if mask & (1 << u) != 0 && mask & (1 << v) != 0);
                let keep: Vec<usize> = (0..n).filter(|&k| !front(k)).collect();
                let m = keep.len();
                // Per side: corner indices, plane key, the plane's points, sign, the
                // element edge it runs along (local node bits) if any.
                struct Side {
                    a: usize,
                    b: usize,
                    key: (GCorner, GCorner),
                    plane: [Vec3; 3],
                    sign: Real,
                    along: u8,
                    /// The signed volume below which a point is on the plane.
                    snap: Real,
                }
                let snap =
                    |plane: &[Vec3; 3]| SNAP * size * (plane[1] - plane[0]).cross(&(plane[2] - plane[0])).norm() / 6.0;
                let sides: Vec<Side> = (0..m)
                    .map(|j| {
                        let (a, b) = (keep[j], keep[(j + 1) % m]);
                        let along = cs[a] | cs[b];
                        if along.count_ones() == 2 {
                            // Along an element edge: the plane through it and the
                            // centroid, named by the edge, the same from every face.
                            let ends: Vec<u32> = (0..4).filter(|k| along & (1 << k) != 0).map(|k| orig[k]).collect();
                            let (lo, hi) = (ends[0].min(ends[1]), ends[0].max(ends[1]));
                            let (pl, ph) = (x[lo as usize], x[hi as usize]);
                            let sign = if (cp[b] - cp[a]).dot(&(ph - pl)) >= 0.0 {
                                1.0
                            } else {
                                -1.0
                            };
                            let plane = [centroid, pl, ph];
                            Side {
                                a,
                                b,
                                key: (GCorner::Node(lo), GCorner::Node(hi)),
                                snap: snap(&plane),
                                plane,
                                sign,
                                along,
                            }
                        } else {
                            let (g0, g1) = if gc[a] <= gc[b] { (a, b) } else { (b, a) };
                            let sign = if g0 == a { 1.0 } else { -1.0 };
                            let plane = [centroid, cp[g0], cp[g1]];
                            Side {
                                a,
                                b,
                                key: (gc[g0], gc[g1]),
                                snap: snap(&plane),
                                plane,
                                sign,
                                along: 0,
                            }
                        }
                    })
                    .collect();
                let mut poly: Vec<Clip> = (0..3)
                    .map(|k| Clip {
                        v: fine_vtx(tri[k], orig),
                        fine_edge: Some((tri[k].min(tri[(k + 1) % 3]), tri[k].max(tri[(k + 1) % 3]))),
                        fine_edge2: Some((tri[k].min(tri[(k + 2) % 3]), tri[k].max(tri[(k + 2) % 3]))),
                        planes: 0,
                    })
                    .collect();
                for (j, side) in sides.iter().enumerate() {
                    let [c0, c1, c2] = &side.plane;
                    let dist = |c: &Clip| -> Real {
                        if c.planes & (1 << j) != 0 {
                            return 0.0;
                        }
                        if side.along != 0 && c.v.support & !side.along == 0 {
                            return 0.0;
                        }
                        // On the plane up to round-off: a point the plane's line runs
                        // through in a flat surface (which the line to a corner can lie
                        // in) counts as on it, not a crossing that is nowhere.
                        let d = side.sign * tet_signed_volume(c0, c1, c2, &c.v.pos);
                        if d.abs() <= side.snap { 0.0 } else { d }
                    };
                    let d: Vec<Real> = poly.iter().map(dist).collect();
                    for (c, &dv) in poly.iter_mut().zip(&d) {
                        if dv == 0.0 {
                            c.planes |= 1 << j;
                        }
                    }
                    let mut next: Vec<Clip> = Vec::with_capacity(poly.len() + 2);
                    for k in 0..poly.len() {
                        let l = (k + 1) % poly.len();
                        if d[k] >= 0.0 {
                            next.push(poly[k]);
                        }
                        if (d[k] > 0.0 && d[l] < 0.0) || (d[k] < 0.0 && d[l] > 0.0) {
                            let (p, q) = (&poly[k], &poly[l]);
                            let common_edge = [p.fine_edge, p.fine_edge2]
                                .into_iter()
                                .flatten()
                                .find(|fe| q.fine_edge == Some(*fe) || q.fine_edge2 == Some(*fe));
                            let s = d[k] / (d[k] - d[l]);
                            let mut c = Clip {
                                v: Vtx {
                                    key: GeoKey::Passing(i, ri as u32, j as u32, k as u32),
                                    support: 0b1111,
                                    pos: p.v.pos + (q.v.pos - p.v.pos) * s,
                                },
                                fine_edge: None,
                                fine_edge2: None,
                                // On every plane the clipped edge lay on, and this one.
                                planes: (1 << j) | (p.planes & q.planes),
                            };
                            if let Some((fa, fb)) = common_edge {
                                let (pa, pb) = (&fine.positions[fa as usize], &fine.positions[fb as usize]);
                                c.fine_edge = Some((fa, fb));
                                let on_face = edge_on_face(fa, fb);
                                let side_on_face = on_face.filter(|f| (cs[side.a] | cs[side.b]) & !f == 0);
                                if let (Some(face_mask), 0) = (side_on_face, side.along) {
                                    // On a face, against a segment of that face's cuts:
                                    // the same point from the element across it.
                                    let mut sorted: Vec<u32> =
                                        (0..4).filter(|k| face_mask & (1 << k) != 0).map(|k| orig[k]).collect();
                                    sorted.sort_unstable();
                                    let fx: Vec<&Vec3> = sorted.iter().map(|&g| &x[g as usize]).collect();
                                    let nf = (fx[1] - fx[0]).cross(&(fx[2] - fx[0]));
                                    let (g0, g1) = if gc[side.a] <= gc[side.b] {
                                        (side.a, side.b)
                                    } else {
                                        (side.b, side.a)
                                    };
                                    let t = segment_line_parameter(pa, pb, &cp[g0], &cp[g1], &nf);
                                    c.v.key = GeoKey::FaceCross((fa, fb), gc[g0], gc[g1]);
                                    c.v.support = face_mask;
                                    c.v.pos = pa + (pb - pa) * t;
                                } else {
                                    let da = tet_signed_volume(c0, c1, c2, pa);
                                    let db = tet_signed_volume(c0, c1, c2, pb);
                                    let t = if da == db { 0.5 } else { da / (da - db) };
                                    c.v.key = GeoKey::ClipEdge((fa, fb), e as u32, side.key.0, side.key.1);
                                    c.v.pos = pa + (pb - pa) * t;
                                    if side.along != 0 {
                                        // The pyramid boundary: on the face the fine edge
                                        // lies on, if it does.
                                        if let Some(f) = on_face {
                                            c.v.support = f;
                                        }
                                    }
                                }
                            } else {
                                // Along an earlier side: the cone edge they share.
                                let shared = p.planes & q.planes & !(1 << j);
                                if let Some(o) = (0..m).find(|&o| shared & (1 << o) != 0) {
                                    let corner = if sides[o].b == side.a {
                                        Some(side.a)
                                    } else if sides[o].a == side.b {
                                        Some(side.b)
                                    } else {
                                        None
                                    };
                                    if let Some(cr) = corner {
                                        // A cone edge lying in the surface names no
                                        // one point: the crossing keeps its own name
                                        // and place, and the weld joins it to what
                                        // meets it there.
                                        if let Some(pos) = line_plane(&centroid, &cp[cr], pts) {
                                            c.v.key = GeoKey::ConeEdge(i, e as u32, gc[cr]);
                                            c.v.pos = pos;
                                        }
                                        c.planes |= 1 << o;
                                    }
                                }
                            }
                            next.push(c);
                        }
                    }
                    poly = next;
                    if poly.is_empty() {
                        break;
                    }
                }
                let mut out: Vec<Clip> = poly;
                out.dedup_by(|p, q| p.v.key == q.v.key);
                while out.len() > 1 && out[0].v.key == out[out.len() - 1].v.key {
                    out.pop();
                }
                if out.len() < 3 {
                    continue;
                }
                // Where a side along an element edge passes that edge's cut point, the
                // line from the centroid to it meets the polygon: a vertex there, as
                // the faces on which that point is a corner make one.
                let mut with_cuts: Vec<Clip> = Vec::with_capacity(out.len() + 2);
                for k in 0..out.len() {
                    let (p, q) = (out[k], out[(k + 1) % out.len()]);
                    with_cuts.push(p);
                    let on = p.planes & q.planes;
                    for (j, side) in sides.iter().enumerate() {
                        if side.along == 0 || on & (1 << j) == 0 {
                            continue;
                        }
                        let ends: Vec<usize> = (0..4).filter(|k| side.along & (1 << k) != 0).collect();
                        let (u, v) = (ends[0], ends[1]);
                        if cuts.get(orig[u], orig[v]).is_none() {
                            continue;
                        }
                        let g = global(&Corner::Cut(u, v), orig, e as u32);
                        if p.v.key == GeoKey::ConeEdge(i, e as u32, g) || q.v.key == GeoKey::ConeEdge(i, e as u32, g) {
                            continue;
                        }
                        let cpos = corner_pos(x, cuts, &g, &centroid);
                        let [c0, c1, c2] = &side.plane;
                        let nplane = (c1 - c0).cross(&(c2 - c0));
                        // Which side of the line from the centroid to the cut point, in
                        // the side's plane; within `SNAP` of the element's size, on it
                        // (an edge running along the line, as where the surface holds
                        // the line, crosses it nowhere).
                        let on_line = SNAP * size * (cpos - c0).norm() * nplane.norm();
                        let lside = |y: &Vec3| {
                            let l = (cpos - c0).cross(&(y - c0)).dot(&nplane);
                            if l.abs() <= on_line { 0.0 } else { l }
                        };
                        let (sp, sq) = (lside(&p.v.pos), lside(&q.v.pos));
                        if (sp > 0.0 && sq < 0.0) || (sp < 0.0 && sq > 0.0) {
                            // Where the surface lies in the side's plane the line
                            // crosses the edge inside it: there, under a name of its
                            // own (the line may cross the polygon twice), welded to
                            // what meets it.
                            let (key, pos) = match line_plane(&centroid, &cpos, pts) {
                                Some(pos) => (GeoKey::ConeEdge(i, e as u32, g), pos),
                                None => (
                                    GeoKey::Passing(i, ri as u32, j as u32, k as u32 | 1 << 31),
                                    p.v.pos + (q.v.pos - p.v.pos) * (sp / (sp - sq)),
                                ),
                            };
                            with_cuts.push(Clip {
                                v: Vtx {
                                    key,
                                    support: 0b1111,
                                    pos,
                                },
                                fine_edge: None,
                                fine_edge2: None,
                                planes: on,
                            });
                        }
                    }
                }
                let out = with_cuts;
                // Edges on a wall of this region: the surface's trace there. A flat
                // surface through the apex meets it under the names clipping gave it
                // there: the trace takes the apex's own, and an edge that is the apex
                // alone is none (it parts nothing).
                let traced = |c: &Clip| match (c.v.pos - centroid).norm() <= SNAP * size {
                    true => apex,
                    false => c.v,
                };
                for k in 0..out.len() {
                    let (a, b) = (&out[k], &out[(k + 1) % out.len()]);
                    let (p, q) = (traced(a), traced(b));
                    if p.key == q.key {
                        continue;
                    }
                    let on = a.planes & b.planes;
                    for (j, side) in sides.iter().enumerate() {
                        if on & (1 << j) != 0 && is_wall(&regions[ri], side.a, &holding) {
                            traces.entry((ri, side.a)).or_default().push((p, q, normal));
                        }
                    }
                }
                let poly: Vec<Vtx> = out.iter().map(|c| c.v).collect();
                collect(*r, &poly, false);
            }
        }
        // A trace that runs a segment and back (the surface touching a wall along a
        // line through the apex, from a wedge of it with no width) crosses nothing
        // there: both go.
        for trace in traces.values_mut() {
            let mut k = 0;
            while k < trace.len() {
                let (a, b) = (trace[k].0.key, trace[k].1.key);
                match (k + 1..trace.len()).find(|&j| trace[j].0.key == b && trace[j].1.key == a) {
                    Some(j) => {
                        trace.remove(j);
                        trace.remove(k);
                    }
                    None => k += 1,
                }
            }
        }
        // The walls, behind the surface.
        for (ri, (_, corners, r)) in regions.iter().enumerate() {
            let n = corners.len();
            for side in 0..n {
                if !is_wall(&regions[ri], side, &holding) {
                    continue;
                }
                let (a, b) = (corners[side], corners[(side + 1) % n]);
                let w = [b, a, Corner::Centroid].map(corner);
                let trace = traces.get(&(ri, side)).map(Vec::as_slice).unwrap_or(&[]);
                for part in split_wall(&w, trace) {
                    let inside = match part.1 {
                        Some(inside) => inside,
                        // An element the surface does not pass through is all material
                        // or all void.
                        None if by_element(e).is_empty() => solid(e),
                        // Else the whole surface tells, where it is closed and the
                        // point is clearly off it: the element's part of it alone
                        // misjudged a point past a sharp tip whose faces' fans the
                        // element's faces cut (`point_inside`).
                        None => {
                            let p = centroid_of(&part.0);
                            enclosed
                                .and_then(|s| s.decides(&p, SNAP * size))
                                .unwrap_or_else(|| point_inside(&fine_points(fine, by_element(e)), &p))
                        }
                    };
                    if inside {
                        collect(*r, &part.0, true);
                    }
                }
            }
        }
        // The names the element knows for points its polygons may meet again: the
        // surface's vertices in it, its nodes, its edges' cut points, the centres of
        // its cut faces.
        let mut known: Vec<Vtx> = Vec::new();
        for &i in by_element(e) {
            known.extend(fine.triangles[i as usize].map(|v| fine_vtx(v, orig)));
        }
        known.extend((0..4).map(|k| corner(Corner::Node(k))));
        let cut = |a: usize, b: usize| cuts.get(orig[a], orig[b]).is_some();
        known.extend(
            TET_EDGES
                .iter()
                .filter(|&&(a, b)| cut(a, b))
                .map(|&(a, b)| corner(Corner::Cut(a, b))),
        );
        for face in &TET_FACES {
            if face.iter().any(|&a| face.iter().any(|&b| a < b && cut(a, b))) {
                known.push(corner(Corner::FaceCenter(*face)));
            }
        }
        weld_coincident(&mut polygons, &mut corners, &known, SNAP * size);
        let mut at = 0;
        for &(mask, crack, n) in &polygons {
            if let Some(r) = replicas.clone().find(|&r| element_piece[r] == mask) {
                emit(r, &corners[at..at + n as usize], crack);
            }
            at += n as usize;
        }
        let signature = ClipSignature {
            cuts: edge_cuts,
            masks: masks().collect(),
        };
        cache.0.insert(
            e as u32,
            ClippedElement {
                signature,
                polygons,
                corners,
            },
        );
    }
}

/// How widely a vertex is named, most widely first: a vertex of the surface; a corner
/// of the crack geometry; a crossing on an element face (these three, 0–2, named
/// alike by every element that meets them); a crossing of a fine edge of this
/// element (the same from both triangles along it); the element's centroid; a point
/// of one triangle of this element.
fn reach(key: &GeoKey) -> u8 {
    match key {
        GeoKey::Fine(_) => 0,
        GeoKey::Corner(GCorner::Centroid(_)) => 4,
        GeoKey::Corner(_) => 1,
        GeoKey::FaceCross(..) => 2,
        GeoKey::ClipEdge(..) => 3,
        GeoKey::ConeEdge(..) | GeoKey::Passing(..) => 5,
    }
}

/// Relative to an element's extent, how near a point to a cone plane is on it, and
/// how near a point the element alone names is to another for them to be one.
const SNAP: Real = 1e-9;

/// Relative to their coordinates, how near two points named alike by every element
/// that meets them (a crack corner, a crossing on a face, a surface vertex) are one:
/// a bound of the two points alone, so every element decides alike.
const SHARED_SNAP: Real = 1e-10;

/// Gives one name to the vertices of an element's polygons that clipping made at one
/// point under different names, and drops the edges and polygons that collapse.
/// Where a fine edge runs through the line from the centroid to a corner, the point
/// is a crossing of that edge with a cone side (named by the edge) and the line's
/// piercing of each of the two triangles along it (named by the triangle); where a
/// flat surface runs through the centroid, every cone edge pierces it there; where it
/// runs through a cut point, that corner is a vertex of the surface too, and the
/// lines to it from the centroids of the elements around its edge pierce the surface
/// there, each named by its own element. Each polygon met the point under the name
/// its own clip found first, so the polygons meeting there did not share it (holes in
/// the fragments of a plate and a star prism). The name kept is the most widely known
/// (see [`reach`]) among the polygons' and `known`'s (the surface's vertices and the
/// crack corners the element sees), then the least by order. Names other elements
/// use too are renamed only to one they know as well, by a rule of the two points
/// alone ([`SHARED_SNAP`]): a crossing on a face or a crack corner to the surface's
/// vertex or the corner at its point (the elements across the face, around the edge,
/// hold triangles of the surface there: it crosses them). The element's own names
/// are renamed to the best name within `tol` (m).
fn weld_coincident(polygons: &mut Vec<(u8, bool, u32)>, corners: &mut Vec<Vtx>, known: &[Vtx], tol: Real) {
    // Points are swept in order along a direction no flat face of a mesh lies across
    // (along x, a face at constant x would be one long run): any two within `widest`
    // of each other are within `reach_along` along it.
    let along = |p: &Vec3| p.x + 0.754_877_666_2 * p.y + 0.569_840_291 * p.z;
    let widest = tol.max(SHARED_SNAP * corners.iter().chain(known).map(|v| v.pos.amax()).fold(0.0, Real::max));
    let reach_along = 1.5 * widest;
    // Most elements have no two names at one point: found by a sweep of the points
    // alone before anything is keyed.
    let item = |k: u32| match (k as usize).checked_sub(corners.len()) {
        None => &corners[k as usize],
        Some(i) => &known[i],
    };
    let mut order: Vec<(Real, u32)> = (0..(corners.len() + known.len()) as u32)
        .map(|k| (along(&item(k).pos), k))
        .collect();
    order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let any_near = (0..order.len()).any(|i| {
        order[i + 1..]
            .iter()
            .take_while(|o| o.0 - order[i].0 <= reach_along)
            .any(|o| {
                let (a, b) = (item(order[i].1), item(o.1));
                a.key != b.key && (reach(&a.key) > 0 || reach(&b.key) > 0) && (a.pos - b.pos).norm() <= widest
            })
    });
    if !any_near {
        return;
    }
    // Each name once (a name is one point), in order along the sweep.
    let mut named: Vec<Vtx> = corners.iter().chain(known).copied().collect();
    named.sort_unstable_by_key(|v| v.key);
    named.dedup_by(|a, b| a.key == b.key);
    named.sort_unstable_by(|a, b| along(&a.pos).total_cmp(&along(&b.pos)).then(a.key.cmp(&b.key)));
    let rank = |i: usize| (reach(&named[i].key), named[i].key);
    let shared = |i: usize| reach(&named[i].key) <= 2;
    // Pairs near enough to be one: shared names among themselves by their own rule,
    // the element's own names with any name within `tol`.
    let (mut among_shared, mut own) = (Vec::new(), Vec::new());
    for i in 0..named.len() {
        for j in i + 1..named.len() {
            if along(&named[j].pos) - along(&named[i].pos) > reach_along {
                break;
            }
            let (p, q) = (&named[i].pos, &named[j].pos);
            let d = (p - q).norm();
            if shared(i) && shared(j) {
                if d <= SHARED_SNAP * p.amax().max(q.amax()) {
                    among_shared.push((i as u32, j as u32));
                }
            } else if d <= tol {
                own.push((i as u32, j as u32));
            }
        }
    }
    // Each group's best name (by its root), the members offering theirs.
    let best_of = |groups: &mut Vec<u32>, best: &mut Vec<usize>, i: usize, candidate: usize| {
        let r = find(groups, i as u32) as usize;
        if rank(candidate) < rank(best[r]) {
            best[r] = candidate;
        }
    };
    // Shared names: one per group, the best.
    let mut shared_groups: Vec<u32> = (0..named.len() as u32).collect();
    for &(i, j) in &among_shared {
        union(&mut shared_groups, i, j);
    }
    let mut shared_best: Vec<usize> = (0..named.len()).collect();
    for i in 0..named.len() {
        best_of(&mut shared_groups, &mut shared_best, i, i);
    }
    let mut shared_name: Vec<usize> = (0..named.len())
        .map(|i| shared_best[find(&mut shared_groups, i as u32) as usize])
        .collect();
    // The element's own names: grouped with one another, each group taking the best of
    // its own names and of the shared names near any of them.
    let mut own_groups: Vec<u32> = (0..named.len() as u32).collect();
    for &(i, j) in own.iter().filter(|&&(i, j)| !shared(i as usize) && !shared(j as usize)) {
        union(&mut own_groups, i, j);
    }
    let mut own_best: Vec<usize> = (0..named.len()).collect();
    for i in (0..named.len()).filter(|&i| !shared(i)) {
        best_of(&mut own_groups, &mut own_best, i, i);
    }
    for &(i, j) in &own {
        let (mine, other) = if shared(i as usize) { (j, i) } else { (i, j) };
        if shared(other as usize) {
            best_of(
                &mut own_groups,
                &mut own_best,
                mine as usize,
                shared_name[other as usize],
            );
        }
    }
    for i in (0..named.len()).filter(|&i| !shared(i)) {
        shared_name[i] = own_best[find(&mut own_groups, i as u32) as usize];
    }
    // Renamed, a vertex takes its name's position and the nodes it lies on. The
    // surface's own vertices keep theirs.
    let rename: HashMap<GeoKey, Vtx> = (0..named.len())
        .filter(|&i| shared_name[i] != i && reach(&named[i].key) > 0)
        .map(|i| (named[i].key, named[shared_name[i]]))
        .collect();
    if rename.is_empty() {
        return;
    }
    let (old_polygons, old_corners) = (std::mem::take(polygons), std::mem::take(corners));
    let mut at = 0;
    for (mask, crack, n) in old_polygons {
        let mut poly: Vec<Vtx> = old_corners[at..at + n as usize]
            .iter()
            .map(|v| rename.get(&v.key).copied().unwrap_or(*v))
            .collect();
        at += n as usize;
        poly.dedup_by(|p, q| p.key == q.key);
        while poly.len() > 1 && poly[0].key == poly[poly.len() - 1].key {
            poly.pop();
        }
        if poly.len() >= 3 {
            polygons.push((mask, crack, poly.len() as u32));
            corners.extend(poly);
        }
    }
}

/// What a cut element's clip depends on besides the domain: the cut parameter of
/// each of its edges (bits; `u64::MAX` uncut) and its replicas' pieces.
#[derive(Debug, Clone, PartialEq)]
struct ClipSignature {
    cuts: [u64; 6],
    masks: Vec<u8>,
}

/// A cut element's clip: what it emitted, by the emitting replica's piece.
#[derive(Debug, Clone)]
struct ClippedElement {
    signature: ClipSignature,
    /// Per polygon emitted, in order: the emitting replica's piece, whether it is
    /// crack, its corner count.
    polygons: Vec<(u8, bool, u32)>,
    /// The polygons' corners one after another (one list per element: a list per
    /// polygon was an allocation and a free each, a large share of a shattering
    /// body's time as its domain's clips were copied to fragments and dropped).
    corners: Vec<Vtx>,
}

impl ClippedElement {
    /// Each polygon emitted: the piece, whether crack, its corners.
    fn polygons(&self) -> impl Iterator<Item = (u8, bool, &[Vtx])> {
        let mut at = 0;
        self.polygons.iter().map(move |&(mask, crack, n)| {
            let poly = &self.corners[at..at + n as usize];
            at += n as usize;
            (mask, crack, poly)
        })
    }
}

/// The clips of a domain's cut elements from its earlier splits. Clipping the fine
/// surface in the cut elements is nearly all of a split's surface work, and an
/// element keeps its cuts from split to split (they only grow), so each is clipped
/// again only when its cuts or its replicas changed.
#[derive(Debug, Default)]
pub(crate) struct ClipCache(HashMap<u32, ClippedElement>);

/// How a part of a domain renumbers what clips name: `None` for what it lacks.
pub(crate) struct Renumbering<'a> {
    pub node: &'a dyn Fn(u32) -> Option<u32>,
    pub element: &'a dyn Fn(u32) -> Option<u32>,
    pub fine_vertex: &'a dyn Fn(u32) -> Option<u32>,
    pub fine_triangle: &'a dyn Fn(u32) -> Option<u32>,
}

impl ClipCache {
    /// The clips of `elements` (element `elements[l]` becomes `l`) for a domain made
    /// of them — a fragment's, whose elements keep their cuts and, where it owns all
    /// of an element's pieces, its replicas — with every name renumbered and put back
    /// in the order a fresh clip gives it.
    pub(crate) fn carried(&self, elements: &[u32], to: &Renumbering) -> ClipCache {
        let mut out = HashMap::default();
        for (l, e) in elements.iter().enumerate() {
            let Some(kept) = self.0.get(e) else { continue };
            let corners: Option<Vec<Vtx>> = kept
                .corners
                .iter()
                .map(|v| {
                    Some(Vtx {
                        key: renumber_key(&v.key, to)?,
                        ..*v
                    })
                })
                .collect();
            if let Some(corners) = corners {
                let clipped = ClippedElement {
                    signature: kept.signature.clone(),
                    polygons: kept.polygons.clone(),
                    corners,
                };
                out.insert(l as u32, clipped);
            }
        }
        ClipCache(out)
    }
}

fn renumber_corner(c: &GCorner, to: &Renumbering) -> Option<GCorner> {
    Some(match *c {
        GCorner::Node(n) => GCorner::Node((to.node)(n)?),
        GCorner::Cut(a, b) => {
            let (a, b) = ((to.node)(a)?, (to.node)(b)?);
            GCorner::Cut(a.min(b), a.max(b))
        }
        GCorner::FaceCenter(f) => {
            let mut f = [(to.node)(f[0])?, (to.node)(f[1])?, (to.node)(f[2])?];
            f.sort_unstable();
            GCorner::FaceCenter(f)
        }
        GCorner::Centroid(e) => GCorner::Centroid((to.element)(e)?),
    })
}

/// A clip vertex's name with `to`'s numbers, pairs ordered as the clip orders them.
fn renumber_key(key: &GeoKey, to: &Renumbering) -> Option<GeoKey> {
    let edge = |(a, b): (u32, u32)| -> Option<(u32, u32)> {
        let (a, b) = ((to.fine_vertex)(a)?, (to.fine_vertex)(b)?);
        Some((a.min(b), a.max(b)))
    };
    let pair = |a: &GCorner, b: &GCorner| -> Option<(GCorner, GCorner)> {
        let (a, b) = (renumber_corner(a, to)?, renumber_corner(b, to)?);
        Some(if a <= b { (a, b) } else { (b, a) })
    };
    Some(match key {
        GeoKey::Corner(c) => GeoKey::Corner(renumber_corner(c, to)?),
        GeoKey::Fine(v) => GeoKey::Fine((to.fine_vertex)(*v)?),
        GeoKey::ClipEdge(fe, e, a, b) => {
            let (a, b) = pair(a, b)?;
            GeoKey::ClipEdge(edge(*fe)?, (to.element)(*e)?, a, b)
        }
        GeoKey::FaceCross(fe, a, b) => {
            let (a, b) = pair(a, b)?;
            GeoKey::FaceCross(edge(*fe)?, a, b)
        }
        GeoKey::ConeEdge(t, e, c) => {
            GeoKey::ConeEdge((to.fine_triangle)(*t)?, (to.element)(*e)?, renumber_corner(c, to)?)
        }
        GeoKey::Passing(t, r, j, k) => GeoKey::Passing((to.fine_triangle)(*t)?, *r, *j, *k),
    })
}

/// Whether side `side` of region `reg` is a crack wall: a segment between cut points
/// (not along an element edge) with another piece's region across it.
fn is_wall(reg: &(u8, Vec<Corner>, usize), side: usize, holding: &dyn Fn(u8) -> Option<usize>) -> bool {
    let (mask, poly, r) = reg;
    let n = poly.len();
    let (p, q) = (poly[side], poly[(side + 1) % n]);
    if matches!(p, Corner::Node(_)) || matches!(q, Corner::Node(_)) {
        return false;
    }
    let Some((a, b)) = [p, q].into_iter().find_map(|c| match c {
        Corner::Cut(a, b) => Some((a, b)),
        _ => None,
    }) else {
        return false;
    };
    let across = if mask & (1 << a) != 0 { b } else { a };
    holding(1 << across) != Some(*r)
}

/// The fine triangles of an element as point triples.
fn fine_points(fine: &FineSurface, triangles: &[u32]) -> Vec<[Vec3; 3]> {
    triangles
        .iter()
        .map(|&i| fine.triangles[i as usize].map(|v| fine.positions[v as usize]))
        .collect()
}

/// `p` (the cones' apex), moved off the surface's `triangles` if it is within 1e-6 of
/// `size` (m) of it (on it but for round-off, as where the lattice is symmetric about
/// a flat face): to 1e-3 of `size` behind the nearest triangle's plane. (Moved to 1e-6,
/// the cone sides' crossings of the surface beside the apex were too close together
/// for the clip's 1e-9 snap to tell their sides apart, and a blast left a hole there.)
fn off_surface(fine: &FineSurface, triangles: &[u32], p: Vec3, size: Real) -> Vec3 {
    let (near, step) = (1e-6 * size, 1e-3 * size);
    let mut nearest: Option<(Real, Vec3, Vec3)> = None;
    for &i in triangles {
        let t = &fine.triangles[i as usize].map(|v| fine.positions[v as usize]);
        let d = (closest_on_triangle(t, &p) - p).norm();
        if d <= near
            && nearest.is_none_or(|(bd, _, _)| d < bd)
            && let Some(n) = (t[1] - t[0]).cross(&(t[2] - t[0])).try_normalize(0.0)
        {
            nearest = Some((d, n, t[0]));
        }
    }
    match nearest {
        Some((_, n, a)) => p - n * (n.dot(&(p - a)) + step),
        None => p,
    }
}

fn centroid_of(poly: &[Vtx]) -> Vec3 {
    poly.iter().map(|v| v.pos).sum::<Vec3>() / poly.len().max(1) as Real
}

/// Whether `p` is behind the surface (inside the material) by the element's nearest
/// surface point `q`: the side of `p − q` against the angle-weighted pseudonormal at
/// `q` (Bærentzen & Aanæs 2005), the sum over the triangles nearest `p` — all those
/// meeting at `q` when it is on an edge or a corner — of their unit normals, each
/// weighted by its angle at `q` where `q` is its corner. A single triangle's normal
/// (the first of those tied) is not enough there: past a ridge sharper than a right
/// angle the two faces' normals put `p` on opposite sides, and a wall in a sliver of
/// material across a crease came out inside on one side of an element face and
/// outside on the other, a hole in the fragment's surface. Where the element's faces
/// cut such a fan (the other triangles in a neighbour) the partial pseudonormal can
/// lean either way, so this is what a wall is judged by only where the whole surface
/// cannot tell (it is not closed, or the point is on it).
fn point_inside(triangles: &[[Vec3; 3]], p: &Vec3) -> bool {
    // The nearest point so far, its squared distance, the pseudonormal of the
    // triangles tied there. Tied up to round-off: the nearest points of triangles
    // meeting at `q` are `q` found along different edges.
    let mut nearest: Option<(Vec3, Real, Vec3)> = None;
    for t in triangles {
        let q = closest_on_triangle(t, p);
        let d2 = (p - q).norm_squared();
        let size = (t[1] - t[0]).norm_squared().max((t[2] - t[0]).norm_squared());
        let tol = 1e-18 * (d2 + size);
        let tied = match &nearest {
            Some((_, bd2, _)) if d2 > bd2 + tol => continue,
            Some((best, bd2, _)) => d2 >= bd2 - tol && (q - best).norm_squared() <= tol,
            None => false,
        };
        let Some(n) = (t[1] - t[0]).cross(&(t[2] - t[0])).try_normalize(0.0) else {
            continue;
        };
        let weight = match (0..3).find(|&k| (t[k] - q).norm_squared() <= tol) {
            Some(k) => (t[(k + 1) % 3] - t[k]).angle(&(t[(k + 2) % 3] - t[k])),
            None => 1.0,
        };
        match &mut nearest {
            Some((_, _, normal)) if tied => *normal += n * weight,
            _ => nearest = Some((q, d2, n * weight)),
        }
    }
    nearest.is_none_or(|(q, _, normal)| (p - q).dot(&normal) <= 0.0)
}

/// The point of triangle `t` closest to `p`.
fn closest_on_triangle(t: &[Vec3; 3], p: &Vec3) -> Vec3 {
    let n = (t[1] - t[0]).cross(&(t[2] - t[0]));
    let nn = n.norm_squared();
    if nn == 0.0 {
        return t[0];
    }
    // Project, then clamp to the edges if outside.
    let proj = p - n * (n.dot(&(p - t[0])) / nn);
    let inside = (0..3).all(|k| (t[(k + 1) % 3] - t[k]).cross(&(proj - t[k])).dot(&n) >= 0.0);
    if inside {
        return proj;
    }
    let mut best = t[0];
    let mut bd = Real::INFINITY;
    for k in 0..3 {
        let (a, b) = (t[k], t[(k + 1) % 3]);
        let ab = b - a;
        let s = ((p - a).dot(&ab) / ab.norm_squared().max(Real::MIN_POSITIVE)).clamp(0.0, 1.0);
        let q = a + ab * s;
        let d = (p - q).norm_squared();
        if d < bd {
            bd = d;
            best = q;
        }
    }
    best
}

/// Splits wall triangle `w` (oriented out of its piece) by the surface's trace on it
/// (segments with the surface normal) into parts, each with whether it lies behind
/// the surface (`None`: no trace beside it).
fn split_wall(w: &[Vtx; 3], trace: &[Trace]) -> Vec<(Vec<Vtx>, Option<bool>)> {
    if trace.is_empty() {
        return vec![(w.to_vec(), None)];
    }
    // Chains of segments, joined where they share a vertex.
    let mut next: HashMap<GeoKey, usize> = HashMap::default();
    let mut has_prev: HashMap<GeoKey, bool> = HashMap::default();
    for (i, (a, b, _)) in trace.iter().enumerate() {
        next.insert(a.key, i);
        has_prev.insert(b.key, true);
    }
    let mut parts: Vec<(Vec<Vtx>, Option<bool>)> = vec![(w.to_vec(), None)];
    let mut used = vec![false; trace.len()];
    // The chain of segments from `start` on, until it ends or meets a used one: its
    // vertices, the first segment's start to the last one's end.
    let walk = |start: usize, used: &mut [bool]| {
        let mut chain = vec![trace[start].0];
        let mut i = start;
        loop {
            used[i] = true;
            chain.push(trace[i].1);
            match next.get(&trace[i].1.key) {
                Some(&j) if !used[j] => i = j,
                _ => break,
            }
        }
        chain
    };
    for start in 0..trace.len() {
        if !used[start] && !has_prev.contains_key(&trace[start].0.key) {
            // From its open start.
            let chain = walk(start, &mut used);
            split_by_chain(&mut parts, &chain);
        }
    }
    // What is left are closed loops: the surface dipping through the wall and back
    // without reaching its edges (a dimple across a crack). A loop bounds a disk of
    // the wall on the other side of the surface from the wall around it. The disk is
    // a part of its own, turned as the wall is; the wall around it, the part the loop
    // lies in less the disk, is that part and the disk reversed (a disk and its
    // reverse cancel: the same plane, every edge once each way), each behind the
    // surface or not by the rule below.
    let wall_normal = (w[1].pos - w[0].pos).cross(&(w[2].pos - w[0].pos));
    let mut holes: Vec<(usize, usize)> = Vec::new();
    for start in 0..trace.len() {
        if used[start] {
            continue;
        }
        let mut ring = walk(start, &mut used);
        // Closed: it ends where it started (the end is not repeated).
        if ring.len() < 4 || ring.pop().map(|end| end.key) != Some(ring[0].key) {
            continue;
        }
        let area: Vec3 = (0..ring.len())
            .map(|k| ring[k].pos.cross(&ring[(k + 1) % ring.len()].pos))
            .sum();
        if area.dot(&wall_normal) < 0.0 {
            ring.reverse();
        }
        let around = match parts.len() {
            1 => 0,
            _ => match (0..parts.len()).find(|&k| encloses(&parts[k].0, &ring[0].pos, &wall_normal)) {
                Some(k) => k,
                None => continue,
            },
        };
        let reversed: Vec<Vtx> = ring.iter().rev().copied().collect();
        holes.push((around, parts.len()));
        parts.push((ring, None));
        parts.push((reversed, None));
    }
    // Each part is behind the surface if it runs a trace segment backwards (it lies on
    // the segment's right), in front if forwards: decided by the sheet beside it, so
    // traces that come and go through one edge of the wall are told apart.
    for part in parts.iter_mut() {
        let n = part.0.len();
        for k in 0..n {
            let (p, q) = (part.0[k].key, part.0[(k + 1) % n].key);
            if let Some((a, _, _)) = trace
                .iter()
                .find(|(a, b, _)| (a.key == p && b.key == q) || (a.key == q && b.key == p))
            {
                part.1 = Some(a.key == q);
                break;
            }
        }
    }
    // The wall around a loop is on the other side of the surface from its disk, when
    // the loop is outermost: one inside another's disk (the surface folded back
    // through the wall twice) borders that disk, not the wall, whichever was found
    // first.
    for &(around, disk) in &holes {
        let nested = holes.iter().any(|&(other_around, other)| {
            other != disk && other_around == around && encloses(&parts[other].0, &parts[disk].0[0].pos, &wall_normal)
        });
        if parts[around].1.is_none() && !nested {
            parts[around].1 = parts[disk].1.map(|inside| !inside);
        }
    }
    parts
}

/// Whether the point `p`, in the plane of polygon `poly` (normal `normal`), lies
/// inside it (its winding number about `p` in that plane, which is not zero).
fn encloses(poly: &[Vtx], p: &Vec3, normal: &Vec3) -> bool {
    let mut winding = 0.0;
    for k in 0..poly.len() {
        let (a, b) = (poly[k].pos - p, poly[(k + 1) % poly.len()].pos - p);
        winding += a.cross(&b).dot(normal).atan2(a.dot(&b) * normal.norm());
    }
    winding.abs() > std::f64::consts::PI
}

/// Splits the part whose boundary holds both ends of `chain` along it.
fn split_by_chain(parts: &mut Vec<(Vec<Vtx>, Option<bool>)>, chain: &[Vtx]) {
    let (first, last) = (chain[0], chain[chain.len() - 1]);
    for pi in 0..parts.len() {
        let poly = parts[pi].0.clone();
        let (Some(poly), Some(ia), Some(ib)) = insert_on_boundary(&poly, &first, &last) else {
            continue;
        };
        // poly[ia] = first, poly[ib] = last. The chain runs first → last; the part on
        // its left (boundary from last back round to first) and on its right.
        let n = poly.len();
        let mut left: Vec<Vtx> = Vec::new();
        let mut k = ib;
        loop {
            left.push(poly[k]);
            if k == ia {
                break;
            }
            k = (k + 1) % n;
        }
        // left: last … first along the boundary; then the chain's inside back to last.
        left.extend(chain[1..chain.len() - 1].iter().copied());
        let mut right: Vec<Vtx> = Vec::new();
        let mut k = ia;
        loop {
            right.push(poly[k]);
            if k == ib {
                break;
            }
            k = (k + 1) % n;
        }
        right.extend(chain[1..chain.len() - 1].iter().rev().copied());
        // Which side is behind the surface `split_wall` settles by the segment
        // beside each final part.
        parts.remove(pi);
        parts.extend([left, right].into_iter().filter(|p| p.len() >= 3).map(|p| (p, None)));
        return;
    }
}

/// Inserts the points `a` and `b` (on the polygon's boundary, or already its
/// corners) into the polygon's boundary; returns it and their indices.
fn insert_on_boundary(poly: &[Vtx], a: &Vtx, b: &Vtx) -> (Option<Vec<Vtx>>, Option<usize>, Option<usize>) {
    let mut p = poly.to_vec();
    for v in [a, b] {
        if p.iter().any(|q| q.key == v.key) {
            continue;
        }
        // The boundary edge it is nearest to (it lies on it up to round-off).
        let mut best: Option<(usize, Real)> = None;
        for k in 0..p.len() {
            let (s, t) = (p[k].pos, p[(k + 1) % p.len()].pos);
            let st = t - s;
            let u = ((v.pos - s).dot(&st) / st.norm_squared().max(Real::MIN_POSITIVE)).clamp(0.0, 1.0);
            let d = (v.pos - (s + st * u)).norm();
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((k, d));
            }
        }
        let scale = p.iter().map(|q| q.pos.norm()).fold(1.0, Real::max);
        match best {
            Some((k, d)) if d <= 1e-9 * scale => p.insert(k + 1, *v),
            _ => return (None, None, None),
        }
    }
    let ia = p.iter().position(|q| q.key == a.key);
    let ib = p.iter().position(|q| q.key == b.key);
    (Some(p), ia, ib)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vtx(key: GeoKey, pos: Vec3) -> Vtx {
        Vtx {
            key,
            support: 0b1111,
            pos,
        }
    }

    /// A ridge along x, sharper than a right angle (40°): the material lies below,
    /// between face A (leaving the ridge downwards towards −y) and face B (towards +y),
    /// both turned outward, with their outward unit normals.
    fn ridge() -> ([Vec3; 3], [Vec3; 3], Vec3, Vec3) {
        let (s, c) = (20f64.to_radians().sin(), 20f64.to_radians().cos());
        let (o0, o1) = (Vec3::new(-1.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0));
        let (a, b) = (Vec3::new(0.0, -s, -c) * 2.0, Vec3::new(0.0, s, -c) * 2.0);
        ([o0, a, o1], [o0, o1, b], Vec3::new(0.0, -c, s), Vec3::new(0.0, c, s))
    }

    #[test]
    fn past_a_sharp_ridge_a_point_is_outside_whichever_face_is_met_first() {
        let (a, b, na, nb) = ridge();
        for (t, n) in [(&a, na), (&b, nb)] {
            let m = (t[1] - t[0]).cross(&(t[2] - t[0])).normalize();
            assert!((m - n).norm() < 1e-12, "the faces are turned outward");
        }
        // Outside, nearest the ridge itself, nearly along B's normal: by A's normal
        // alone (A's nearest point is the ridge too) it would be inside.
        let p = (nb + na * 0.01) * 0.1;
        for t in [&a, &b] {
            assert!(
                closest_on_triangle(t, &p).norm() < 1e-12,
                "the nearest point is on the ridge"
            );
        }
        assert!(p.dot(&na) < 0.0, "face A's normal alone puts it behind the surface");
        assert!(!point_inside(&[a, b], &p), "A first");
        assert!(!point_inside(&[b, a], &p), "B first");
        // Inside the wedge.
        let q = Vec3::new(0.2, 0.0, -0.1);
        assert!(point_inside(&[a, b], &q) && point_inside(&[b, a], &q));
        // Outside above the ridge, and beside either face (a point on it half a metre
        // down, moved out along its normal).
        for r in [Vec3::new(0.0, 0.0, 0.1), a[1] * 0.25 + na * 0.1, b[2] * 0.25 + nb * 0.1] {
            assert!(!point_inside(&[a, b], &r) && !point_inside(&[b, a], &r), "{r:?}");
        }
    }

    /// Signed area (along +z) of the parts behind the surface, and how many times
    /// they run the directed edge `from → to`.
    fn behind(parts: &[(Vec<Vtx>, Option<bool>)], from: GeoKey, to: GeoKey) -> (Real, usize) {
        let mut area = 0.0;
        let mut runs = 0;
        for (poly, inside) in parts {
            if *inside != Some(true) {
                continue;
            }
            for k in 0..poly.len() {
                let (p, q) = (&poly[k], &poly[(k + 1) % poly.len()]);
                area += 0.5 * p.pos.cross(&q.pos).z;
                runs += (p.key == from && q.key == to) as usize;
            }
        }
        (area, runs)
    }

    /// A wall turned towards +z, area 1/2.
    fn wall() -> [Vtx; 3] {
        [
            vtx(GeoKey::Corner(GCorner::Node(0)), Vec3::new(0.0, 0.0, 0.0)),
            vtx(GeoKey::Corner(GCorner::Node(1)), Vec3::new(1.0, 0.0, 0.0)),
            vtx(GeoKey::Corner(GCorner::Node(2)), Vec3::new(0.0, 1.0, 0.0)),
        ]
    }

    /// The parts behind the surface run each trace segment once, backwards (with the
    /// surface's own piece, every edge of a ring is in two polygons, once each way),
    /// never forwards, and cover `want` of the wall.
    fn behind_is(parts: &[(Vec<Vtx>, Option<bool>)], trace: &[Trace], want: Real, case: &str) {
        for (a, b, _) in trace {
            let (area, runs) = behind(parts, b.key, a.key);
            assert_eq!(
                runs, 1,
                "{case}: the segment {:?} → {:?} is run back once",
                a.key, b.key
            );
            assert!((area - want).abs() < 1e-12, "{case}: area behind {area}, want {want}");
            assert_eq!(behind(parts, a.key, b.key).1, 0, "{case}: and never forwards");
        }
    }

    #[test]
    fn a_surface_dipping_through_a_wall_and_back_parts_the_disk_it_rings_from_the_wall_around_it() {
        // A wall turned towards +z (area 1/2), and the trace of a surface crossing it
        // in a closed square ring (area 1/100) that never reaches its edges.
        let w = wall();
        let ring: Vec<Vtx> = [(0.2, 0.2), (0.3, 0.2), (0.3, 0.3), (0.2, 0.3)]
            .iter()
            .enumerate()
            .map(|(k, &(x, y))| vtx(GeoKey::Fine(k as u32), Vec3::new(x, y, 0.0)))
            .collect();
        for turned in [false, true] {
            let mut ring = ring.clone();
            if turned {
                ring.reverse();
            }
            let trace: Vec<Trace> = (0..4).map(|k| (ring[k], ring[(k + 1) % 4], Vec3::z())).collect();
            let parts = split_wall(&w, &trace);
            assert!(parts.iter().all(|(_, inside)| inside.is_some()), "every part is placed");
            // Behind the surface: the ring's disk when the ring runs clockwise round
            // it (the disk lies on the segments' right), else the wall around it.
            let want = if turned { 0.01 } else { 0.5 - 0.01 };
            behind_is(&parts, &trace, want, &format!("turned {turned}"));
        }
    }

    /// Whether every directed edge of `polygons` (over `corners`) from or to a point
    /// near the origin is met once the other way: the fan about it closes.
    fn paired(polygons: &[(u8, bool, u32)], corners: &[Vtx]) -> bool {
        let mut edges: Vec<(GeoKey, GeoKey, bool)> = Vec::new();
        let mut at = 0;
        for &(_, _, n) in polygons {
            let poly = &corners[at..at + n as usize];
            at += n as usize;
            edges.extend((0..poly.len()).map(|k| {
                let (p, q) = (&poly[k], &poly[(k + 1) % poly.len()]);
                (p.key, q.key, p.pos.norm() < 1e-9 || q.pos.norm() < 1e-9)
            }));
        }
        edges
            .iter()
            .filter(|e| e.2)
            .all(|&(a, b, _)| edges.iter().filter(|e| (e.0, e.1) == (b, a)).count() == 1)
    }

    #[test]
    fn a_point_clipping_named_twice_gets_one_name_and_a_surface_vertex_keeps_its_own() {
        // Four triangles of one element fanned about a point: two name it as a fine
        // edge's crossing with a cone plane, two as where the line to a cut point
        // pierces their triangle, a rounding error apart. The fan is open until the
        // names are one: the crossing's, known to both triangles along that edge.
        let cone = GeoKey::ConeEdge(7, 0, GCorner::Cut(0, 1));
        let crossing = GeoKey::ClipEdge((3, 4), 0, GCorner::Node(0), GCorner::Node(1));
        let ring = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)].map(|(x, y)| Vec3::new(x, y, 0.0));
        let centre = |k: usize| match k % 2 {
            0 => vtx(crossing, Vec3::zeros()),
            _ => vtx(cone, Vec3::new(1e-16, -1e-16, 0.0)),
        };
        let fan = || {
            let mut polygons = Vec::new();
            let mut corners = Vec::new();
            for k in 0..4 {
                corners.push(centre(k));
                corners.push(vtx(GeoKey::Fine(k as u32), ring[k]));
                corners.push(vtx(GeoKey::Fine(((k + 1) % 4) as u32), ring[(k + 1) % 4]));
                polygons.push((0b1111, false, 3));
            }
            (polygons, corners)
        };
        let (mut polygons, mut corners) = fan();
        assert!(
            !paired(&polygons, &corners),
            "two names for the centre leave the fan open"
        );
        weld_coincident(&mut polygons, &mut corners, &[], 1e-12);
        assert!(paired(&polygons, &corners), "one name closes it");
        assert!(corners.iter().all(|v| v.key != cone), "the crossing's name is kept");
        // A surface vertex at the point: every other name takes the surface's, which
        // the elements around it use for it, and it keeps its own.
        let (mut polygons, mut corners) = fan();
        let surface = vtx(GeoKey::Fine(9), Vec3::new(-1e-16, 0.0, 0.0));
        weld_coincident(&mut polygons, &mut corners, &[surface], 1e-12);
        assert!(paired(&polygons, &corners));
        let centres: Vec<GeoKey> = corners.iter().filter(|v| v.pos.norm() < 1e-9).map(|v| v.key).collect();
        assert!(
            centres.len() == 4 && centres.iter().all(|&k| k == GeoKey::Fine(9)),
            "{centres:?}"
        );
        // Farther apart than the tolerance, points stay apart.
        let (mut polygons, mut corners) = fan();
        for v in corners.iter_mut().filter(|v| v.key == cone) {
            v.pos = Vec3::new(1e-6, 0.0, 0.0);
        }
        weld_coincident(&mut polygons, &mut corners, &[], 1e-12);
        assert!(
            corners.iter().any(|v| v.key == cone),
            "a point 1 µm away is another point"
        );
    }

    #[test]
    fn a_ring_inside_another_rings_disk_parts_the_annulus_from_both_whichever_ring_is_met_first() {
        // The wall of the test above, crossed by a surface folded twice: an outer
        // square ring (0.2–0.4, area 0.04) and, inside its disk, an inner one
        // (0.25–0.35, area 0.01) turned the other way, as one sheet bent back on
        // itself makes them. Behind the surface (the segments' right): the wall
        // outside the outer ring and the inner disk, or, turned, the annulus.
        let w = wall();
        let square = |lo: Real, hi: Real, first: u32| -> Vec<Vtx> {
            [(lo, lo), (hi, lo), (hi, hi), (lo, hi)]
                .iter()
                .enumerate()
                .map(|(k, &(x, y))| vtx(GeoKey::Fine(first + k as u32), Vec3::new(x, y, 0.0)))
                .collect()
        };
        let segments = |ring: &[Vtx]| -> Vec<Trace> {
            (0..ring.len())
                .map(|k| (ring[k], ring[(k + 1) % ring.len()], Vec3::z()))
                .collect()
        };
        for turned in [false, true] {
            for inner_first in [false, true] {
                let mut outer = square(0.2, 0.4, 0);
                let mut inner = square(0.25, 0.35, 10);
                inner.reverse();
                if turned {
                    outer.reverse();
                    inner.reverse();
                }
                let trace: Vec<Trace> = match inner_first {
                    false => [segments(&outer), segments(&inner)].concat(),
                    true => [segments(&inner), segments(&outer)].concat(),
                };
                let parts = split_wall(&w, &trace);
                let case = format!("turned {turned}, inner ring first {inner_first}");
                assert!(
                    parts.iter().all(|(_, inside)| inside.is_some()),
                    "{case}: every part is placed"
                );
                let want = if turned { 0.04 - 0.01 } else { 0.5 - 0.04 + 0.01 };
                behind_is(&parts, &trace, want, &case);
            }
        }
    }
}
