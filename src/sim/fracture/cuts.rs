//! Cracks stored as cut points on mesh edges (DESIGN.md's recommended representation).
//!
//! A cut is a parameter `t ∈ (0, 1)` along an edge, measured from its lower-numbered
//! node. An edge is shared by every element around it, so neighbours see the same cut
//! points and their crack polygons meet exactly: no slits, no overlaps. Within one
//! element the cut edges form a marching-tetrahedra pattern: three around a node
//! isolate it (a triangle), four in a cycle split the nodes two and two (a quad); any
//! other pattern is a crack front still inside the element, whose material stays
//! connected. An element's material pieces are the connected components of its four
//! nodes through uncut edges.

use rustc_hash::FxHashMap as HashMap;

use crate::sim::mesh::tet_signed_volume;
use crate::sim::{Real, Vec3};

/// The six edges of a tetrahedron, as local node pairs.
pub const TET_EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// The faces of a positively oriented tetrahedron, outward (as in `TetMesh`).
const FACES: [[usize; 3]; 4] = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];

/// Cut points are kept at least this far (in `t`) from an edge's ends, so a crack
/// polygon never degenerates onto an element face or a node.
pub const MIN_CUT_PARAMETER: Real = 0.02;

/// A corner of a crack or face polygon inside one element: one of its nodes (local
/// index), or the cut point on its edge between two local nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Corner {
    /// Local node `k`.
    Node(usize),
    /// The cut point on the edge from local node `i` to `j`.
    Cut(usize, usize),
    /// The mean of the three cut points of a face whose three edges are all cut (local
    /// nodes of the face, sorted): the cracks on that face meet there.
    FaceCenter([usize; 3]),
    /// The element's centroid: where the cracks inside an element cut into more than
    /// two pieces, or with a face cut on all three edges, meet.
    Centroid,
}

/// The faces of a positively oriented tetrahedron, outward (as in `TetMesh`).
pub const TET_FACES: [[usize; 3]; 4] = FACES;

/// The cut points of a body's cracks.
#[derive(Debug, Clone, Default)]
pub struct EdgeCuts {
    cuts: HashMap<(u32, u32), Real>,
    /// Edges in the order they were cut, so tentative cuts can be withdrawn.
    order: Vec<(u32, u32)>,
}

impl PartialEq for EdgeCuts {
    /// Equal when the same edges are cut at the same places, in whatever order.
    fn eq(&self, other: &Self) -> bool {
        self.cuts == other.cuts
    }
}

impl EdgeCuts {
    /// The cut on edge `(a, b)` as a parameter from `a` toward `b`.
    pub fn get(&self, a: u32, b: u32) -> Option<Real> {
        self.stored(a, b).map(|t| from_node(t, a, b))
    }

    /// Cuts edge `(a, b)` at parameter `t` from `a` (clamped to
    /// [`MIN_CUT_PARAMETER`], 1 − that), unless it is cut already; returns whether it
    /// was added.
    pub fn cut_edge(&mut self, a: u32, b: u32, t: Real) -> bool {
        if a == b || self.get(a, b).is_some() || !t.is_finite() {
            return false;
        }
        let t = t.clamp(MIN_CUT_PARAMETER, 1.0 - MIN_CUT_PARAMETER);
        let (lo, hi) = (a.min(b), a.max(b));
        self.cuts.insert((lo, hi), if a == lo { t } else { 1.0 - t });
        self.order.push((lo, hi));
        true
    }

    /// A mark to [`EdgeCuts::rollback`] to: the number of cuts made so far.
    pub fn mark(&self) -> usize {
        self.order.len()
    }

    /// Withdraws every cut made since `mark`.
    pub fn rollback(&mut self, mark: usize) {
        for key in self.order.drain(mark.min(self.order.len())..) {
            self.cuts.remove(&key);
        }
    }

    /// The edges `(a, b)`, `a < b`, cut since `mark` ([`EdgeCuts::mark`]).
    pub fn cut_since(&self, mark: usize) -> &[(u32, u32)] {
        &self.order[mark.min(self.order.len())..]
    }

    /// The cut edges `((a, b), t)` with `a < b` and `t` measured from `a`, in the
    /// order they were cut.
    pub fn iter(&self) -> impl Iterator<Item = ((u32, u32), Real)> + '_ {
        self.order.iter().map(|k| (*k, self.cuts[k]))
    }

    /// Number of cut edges.
    pub fn len(&self) -> usize {
        self.cuts.len()
    }

    /// Whether nothing is cut.
    pub fn is_empty(&self) -> bool {
        self.cuts.is_empty()
    }

    /// The cut point on edge `(a, b)` for node positions `x`.
    pub fn point(&self, x: &[Vec3], a: u32, b: u32) -> Option<Vec3> {
        self.get(a, b)
            .map(|t| x[a as usize] + (x[b as usize] - x[a as usize]) * t)
    }

    /// Which of the element's six edges ([`TET_EDGES`]) are cut.
    pub fn pattern(&self, tet: &[u32; 4]) -> [bool; 6] {
        TET_EDGES.map(|(i, j)| self.get(tet[i], tet[j]).is_some())
    }

    /// Cuts element `tet` (rest positions `x`) by a plane of normal close to `normal`
    /// that contains its existing cut points, so a crack entering from a neighbour
    /// continues from where it arrived: through the element's centroid when it has
    /// none, through the one point, or containing the segment of two (the normal tilted
    /// as little as possible); through the centroid of three or more. Edges the plane
    /// crosses that are not cut yet get cut points. If the element is still not split
    /// after that (a crack front the plane cannot carry on), the smallest
    /// marching-tetrahedra pattern that contains its cuts is completed, at edge
    /// midpoints. Returns how many cuts were added.
    pub fn cut_element(&mut self, x: &[Vec3], tet: &[u32; 4], normal: &Vec3) -> usize {
        let existing: Vec<Vec3> = TET_EDGES
            .iter()
            .filter_map(|&(i, j)| self.point(x, tet[i], tet[j]))
            .collect();
        let (origin, n) = match existing.len() {
            0 => (tet.iter().map(|&k| x[k as usize]).sum::<Vec3>() / 4.0, *normal),
            1 => (existing[0], *normal),
            2 => {
                let d = (existing[1] - existing[0]).normalize();
                let tilted = normal - d * normal.dot(&d);
                (
                    existing[0],
                    if tilted.norm() > 1e-6 {
                        tilted.normalize()
                    } else {
                        *normal
                    },
                )
            }
            k => (existing.iter().sum::<Vec3>() / k as Real, *normal),
        };
        let mut added = 0;
        for &(i, j) in &TET_EDGES {
            let (a, b) = (tet[i], tet[j]);
            if self.get(a, b).is_some() {
                continue;
            }
            let (da, db) = ((x[a as usize] - origin).dot(&n), (x[b as usize] - origin).dot(&n));
            if da * db < 0.0 && self.cut_edge(a, b, da / (da - db)) {
                added += 1;
            }
        }
        if self.pieces(tet).len() == 1 {
            added += self.complete_pattern(tet);
        }
        added
    }

    /// Cuts the material of a split element that holds its local nodes `piece` (bits
    /// 0–3: a replica's piece) by a plane of normal `normal` through that material's
    /// centroid (estimated as the mean of its nodes and of the cut points bounding it),
    /// so a replica overstressed in turn cracks again instead of holding the stress
    /// forever. Only edges inside the piece (both ends in it, uncut) are cut: the
    /// element's other edges belong to its other pieces. If the plane crosses none of
    /// them (it is parallel to the piece's edges), the inside edge most nearly along
    /// `normal` is cut at its midpoint. Returns how many cuts were added (0 for a piece
    /// of one node, which nothing can split further).
    pub fn cut_piece(&mut self, x: &[Vec3], tet: &[u32; 4], piece: u8, normal: &Vec3) -> usize {
        let inside = |k: usize| piece & (1 << k) != 0;
        let edges: Vec<(usize, usize)> = TET_EDGES
            .iter()
            .copied()
            .filter(|&(i, j)| inside(i) && inside(j) && self.get(tet[i], tet[j]).is_none())
            .collect();
        if edges.is_empty() {
            return 0;
        }
        let mut points: Vec<Vec3> = (0..4).filter(|&k| inside(k)).map(|k| x[tet[k] as usize]).collect();
        points.extend(
            TET_EDGES
                .iter()
                .filter(|&&(i, j)| inside(i) != inside(j))
                .filter_map(|&(i, j)| self.point(x, tet[i], tet[j])),
        );
        let origin = points.iter().sum::<Vec3>() / points.len() as Real;
        let mut added = 0;
        for &(i, j) in &edges {
            let (a, b) = (tet[i], tet[j]);
            let (da, db) = (
                (x[a as usize] - origin).dot(normal),
                (x[b as usize] - origin).dot(normal),
            );
            if da * db < 0.0 && self.cut_edge(a, b, da / (da - db)) {
                added += 1;
            }
        }
        if added == 0 {
            let along = |&(i, j): &(usize, usize)| {
                let d = x[tet[j] as usize] - x[tet[i] as usize];
                d.dot(normal).abs() / d.norm().max(Real::MIN_POSITIVE)
            };
            let best = edges.iter().copied().max_by(|p, q| along(p).total_cmp(&along(q)));
            if let Some((i, j)) = best {
                added += self.cut_edge(tet[i], tet[j], 0.5) as usize;
            }
        }
        added
    }

    /// Runs the crack already seeded in `cuts` through the whole of `mesh` (rest
    /// positions) with normal `normal`: every element with a cut edge is cut through
    /// its cut points, until nothing changes — a pre-fractured body, or a crack staged
    /// for a scene. Returns the cuts added.
    pub fn cut_through(&mut self, mesh: &crate::sim::TetMesh, normal: &Vec3) -> usize {
        let mut total = 0;
        loop {
            let mut added = 0;
            for t in mesh.tets() {
                if self.pattern(t).iter().any(|&c| c) {
                    added += self.cut_element(mesh.nodes(), t, normal);
                }
            }
            if added == 0 {
                return total;
            }
            total += added;
        }
    }

    /// Adds the fewest cuts (at edge midpoints) that turn the element's cut edges into
    /// a triangle around a node or a quad splitting the nodes two and two; returns how
    /// many (0 if it has no cuts or no pattern contains them).
    fn complete_pattern(&mut self, tet: &[u32; 4]) -> usize {
        let cut = self.pattern(tet);
        if !cut.iter().any(|&c| c) {
            return 0;
        }
        // The seven splits of four nodes: one node off (4), two and two (3).
        let splits: [&[usize]; 7] = [&[0], &[1], &[2], &[3], &[0, 1], &[0, 2], &[0, 3]];
        let best = splits
            .iter()
            .map(|side| {
                let crossing: Vec<bool> = TET_EDGES
                    .iter()
                    .map(|&(i, j)| side.contains(&i) != side.contains(&j))
                    .collect();
                let contains = (0..6).all(|k| !cut[k] || crossing[k]);
                let missing = (0..6).filter(|&k| crossing[k] && !cut[k]).count();
                (contains, missing, crossing)
            })
            .filter(|(contains, _, _)| *contains)
            .min_by_key(|(_, missing, _)| *missing);
        let Some((_, _, crossing)) = best else { return 0 };
        let mut added = 0;
        for (k, &(i, j)) in TET_EDGES.iter().enumerate() {
            if crossing[k] && !cut[k] && self.cut_edge(tet[i], tet[j], 0.5) {
                added += 1;
            }
        }
        added
    }

    /// The number of the element's material pieces ([`EdgeCuts::pieces`]), without
    /// building them.
    pub fn piece_count(&self, tet: &[u32; 4]) -> usize {
        piece_count_of(&self.pattern(tet))
    }

    /// The element's material pieces: the connected components of its local nodes
    /// through uncut edges, each sorted, in order of their smallest node.
    pub fn pieces(&self, tet: &[u32; 4]) -> Vec<Vec<usize>> {
        let cut = self.pattern(tet);
        let mut parent = [0usize, 1, 2, 3];
        fn find(p: &mut [usize; 4], i: usize) -> usize {
            let mut r = i;
            while p[r] != r {
                r = p[r];
            }
            p[i] = r;
            r
        }
        for (k, &(i, j)) in TET_EDGES.iter().enumerate() {
            if !cut[k] {
                let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
                parent[ri.max(rj)] = ri.min(rj);
            }
        }
        let roots: [usize; 4] = std::array::from_fn(|i| find(&mut parent, i));
        let mut pieces: Vec<Vec<usize>> = Vec::new();
        for i in 0..4 {
            match pieces.iter_mut().find(|p| roots[p[0]] == roots[i]) {
                Some(p) => p.push(i),
                None => pieces.push(vec![i]),
            }
        }
        pieces
    }

    /// The crack surface inside a split element around the piece that holds local node
    /// `side`, as triangles oriented out of that piece, for node positions `x`: the
    /// flat polygon of a planar crack, else the piece's walls. `None` unless split.
    pub fn crack_triangles(&self, x: &[Vec3], tet: &[u32; 4], side: usize) -> Option<Vec<[Vec3; 3]>> {
        if !self.is_planar(tet) {
            let piece = self.pieces(tet).into_iter().find(|p| p.contains(&side))?;
            let mask = piece.iter().fold(0u8, |m, &k| m | (1 << k));
            let walls = self.walls(tet, mask);
            return (!walls.is_empty()).then(|| {
                walls
                    .iter()
                    .map(|w| w.map(|c| self.corner_position(x, tet, c)))
                    .collect()
            });
        }
        let ring = self.crack_ring(x, tet, side)?;
        let pts: Vec<Vec3> = ring
            .iter()
            .map(|&(i, j)| self.point(x, tet[i], tet[j]))
            .collect::<Option<_>>()?;
        Some((1..pts.len() - 1).map(|k| [pts[0], pts[k], pts[k + 1]]).collect())
    }

    /// The cut edges (local node pairs) around the crack polygon of a split element,
    /// in order, oriented so that the fan `(r₀, r_k, r_{k+1})` faces away from the
    /// piece holding local node `side`. Both pieces get the same cyclic order and fan
    /// diagonal, reversed, so their crack triangles coincide.
    pub fn crack_ring(&self, x: &[Vec3], tet: &[u32; 4], side: usize) -> Option<Vec<(usize, usize)>> {
        let pieces = self.pieces(tet);
        if pieces.len() != 2 {
            return None;
        }
        let own = pieces.iter().find(|p| p.contains(&side))?;
        // Cut edges between the pieces, ordered so that consecutive ones share a node.
        let mut ring: Vec<(usize, usize)> = TET_EDGES
            .iter()
            .copied()
            .filter(|&(i, j)| own.contains(&i) != own.contains(&j))
            .collect();
        if ring.len() == 4 {
            // ac, ad, bc, bd → ac, ad, bd, bc.
            let shares = |e: (usize, usize), f: (usize, usize)| e.0 == f.0 || e.0 == f.1 || e.1 == f.0 || e.1 == f.1;
            for k in 1..3 {
                if !shares(ring[k - 1], ring[k]) {
                    let m = (k + 1..4).find(|&m| shares(ring[k - 1], ring[m]))?;
                    ring.swap(k, m);
                }
            }
        }
        let pts: Vec<Vec3> = ring
            .iter()
            .map(|&(i, j)| self.point(x, tet[i], tet[j]))
            .collect::<Option<_>>()?;
        // Orient away from the piece: toward the other piece's nodes.
        let own_c: Vec3 = own.iter().map(|&i| x[tet[i] as usize]).sum::<Vec3>() / own.len() as Real;
        let crack_c: Vec3 = pts.iter().sum::<Vec3>() / pts.len() as Real;
        let area_normal: Vec3 = (1..pts.len() - 1)
            .map(|k| (pts[k] - pts[0]).cross(&(pts[k + 1] - pts[0])))
            .sum();
        if area_normal.dot(&(crack_c - own_c)) < 0.0 {
            ring[1..].reverse();
        }
        Some(ring)
    }

    /// The corners of the part of face `face` (local nodes, outward order) that the
    /// piece `piece` holds: its nodes in the piece and the cut points where the face's
    /// boundary leaves or enters it — or, on an edge inside the piece, where a crack
    /// front ends — in the face's order.
    pub fn face_corners(&self, tet: &[u32; 4], face: &[usize; 3], piece: &[usize]) -> Vec<Corner> {
        let mut poly = Vec::with_capacity(5);
        for k in 0..3 {
            let (u, v) = (face[k], face[(k + 1) % 3]);
            let (iu, iv) = (piece.contains(&u), piece.contains(&v));
            if iu {
                poly.push(Corner::Node(u));
            }
            // A cut inside the piece (a crack front ending on this edge) is kept as
            // a corner too, so the face meets its neighbour's vertex there.
            if (iu || iv) && self.get(tet[u], tet[v]).is_some() {
                poly.push(Corner::Cut(u, v));
            }
        }
        poly
    }

    /// Where a corner of element `tet` is, for node positions `x`.
    pub fn corner_position(&self, x: &[Vec3], tet: &[u32; 4], corner: Corner) -> Vec3 {
        let w = self.corner_weights(tet, corner);
        (0..4).map(|k| x[tet[k] as usize] * w[k]).sum()
    }

    /// A corner of element `tet` as barycentric weights of its four nodes.
    pub fn corner_weights(&self, tet: &[u32; 4], corner: Corner) -> [Real; 4] {
        corner_weights_with(corner, |i, j| self.get(tet[i], tet[j]).unwrap_or(0.0))
    }

    /// The cut on edge `(a, b)` as it is kept: the parameter from the lower-numbered
    /// node toward the higher ([`EdgeCuts::get`] turns it to run from `a`).
    pub(crate) fn stored(&self, a: u32, b: u32) -> Option<Real> {
        self.cuts.get(&(a.min(b), a.max(b))).copied()
    }

    /// Material volume of each piece of a split element (same order as
    /// [`EdgeCuts::pieces`]), by the divergence theorem over the piece's boundary: its
    /// parts of the element's faces plus its crack surface — the flat polygon of a
    /// planar crack, else the walls to the centroid. Neighbouring pieces share their
    /// crack triangles, so the volumes add up to the element's exactly (to round-off).
    /// `None` unless split.
    pub fn piece_volumes(&self, x: &[Vec3], tet: &[u32; 4]) -> Option<Vec<Real>> {
        let pieces = self.pieces(tet);
        if pieces.len() < 2 {
            return None;
        }
        let c: Vec3 = tet.iter().map(|&n| x[n as usize]).sum::<Vec3>() / 4.0;
        if !self.is_planar(tet) {
            // Each piece is the cone from the centroid over its face regions.
            let mut volumes = vec![0.0; pieces.len()];
            for face in &FACES {
                for (mask, poly) in self.face_regions(tet, face) {
                    let k = pieces.iter().position(|p| p.iter().any(|&n| mask & (1 << n) != 0))?;
                    let pts: Vec<Vec3> = poly.iter().map(|&q| self.corner_position(x, tet, q)).collect();
                    for m in 1..pts.len().saturating_sub(1) {
                        volumes[k] += tet_signed_volume(&c, &pts[0], &pts[m], &pts[m + 1]);
                    }
                }
            }
            return Some(volumes);
        }
        let reference = self.crack_triangles(x, tet, pieces[0][0])?;
        let mut volumes = Vec::with_capacity(2);
        for (k, piece) in pieces.iter().enumerate() {
            let mut v = 0.0;
            for face in FACES {
                let poly = self.face_part(x, tet, &face, piece);
                for m in 1..poly.len().saturating_sub(1) {
                    v += tet_signed_volume(&c, &poly[0], &poly[m], &poly[m + 1]);
                }
            }
            for t in &reference {
                // The first piece's crack points away from it; the second sees it reversed.
                let s = tet_signed_volume(&c, &t[0], &t[1], &t[2]);
                v += if k == 0 { s } else { -s };
            }
            volumes.push(v);
        }
        Some(volumes)
    }

    /// Whether the element's crack is one flat polygon between two pieces (a triangle
    /// or quad of cut points, [`EdgeCuts::crack_ring`]); otherwise — more than two
    /// pieces, or a face cut on all three edges — its cracks are walls from the
    /// cracks on its faces to its centroid ([`EdgeCuts::walls`]).
    pub fn is_planar(&self, tet: &[u32; 4]) -> bool {
        let pattern = self.pattern(tet);
        piece_count_of(&pattern) == 2 && !FACES.iter().any(|f| all_cut(&pattern, f))
    }

    /// The regions the cuts divide face `face` (local nodes, outward order) into, as
    /// seen by the face alone — so both elements sharing it agree: each region's local
    /// nodes (bits 0–3) and its corners in the face's order. Two cut edges part their
    /// common node from the other two by the segment between their cut points; three
    /// part every node from the others by segments to the face centre; a single cut
    /// is a crack front ending on the edge (a corner, no segment).
    pub fn face_regions(&self, tet: &[u32; 4], face: &[usize; 3]) -> Vec<(u8, Vec<Corner>)> {
        face_regions_of(&self.pattern(tet), face)
    }

    /// The crack walls bounding piece `piece` (local nodes as bits; a union of pieces
    /// is bounded by the walls to the rest) of an element whose crack is not planar
    /// ([`EdgeCuts::is_planar`]): for every segment on a face between a region of the
    /// piece and a region outside it, the triangle from that segment to the centroid,
    /// oriented out of the piece. The pieces, each the cone from the centroid over its
    /// face regions, tile the element exactly.
    pub fn walls(&self, tet: &[u32; 4], piece: u8) -> Vec<[Corner; 3]> {
        let pattern = self.pattern(tet);
        let mut walls = Vec::new();
        for face in &FACES {
            for (mask, poly) in face_regions_of(&pattern, face) {
                if mask & piece == 0 {
                    continue;
                }
                let n = poly.len();
                for k in 0..n {
                    let (p, q) = (poly[k], poly[(k + 1) % n]);
                    if matches!(p, Corner::Node(_)) || matches!(q, Corner::Node(_)) {
                        continue;
                    }
                    // The node across the segment: the end of its cut edge outside
                    // this region.
                    let Some((a, b)) = [p, q].into_iter().find_map(|c| match c {
                        Corner::Cut(a, b) => Some((a, b)),
                        _ => None,
                    }) else {
                        continue;
                    };
                    let across = if mask & (1 << a) != 0 { b } else { a };
                    if piece & (1 << across) == 0 {
                        walls.push([q, p, Corner::Centroid]);
                    }
                }
            }
        }
        walls
    }

    /// The part of face `face` (local, outward) held by the piece `piece`, as points.
    fn face_part(&self, x: &[Vec3], tet: &[u32; 4], face: &[usize; 3], piece: &[usize]) -> Vec<Vec3> {
        self.face_corners(tet, face, piece)
            .into_iter()
            .map(|c| self.corner_position(x, tet, c))
            .collect()
    }
}

/// The index in [`TET_EDGES`] of the edge between local nodes `a` and `b`.
fn edge_index(a: usize, b: usize) -> usize {
    match (a.min(b), a.max(b)) {
        (0, 1) => 0,
        (0, 2) => 1,
        (0, 3) => 2,
        (1, 2) => 3,
        (1, 3) => 4,
        _ => 5,
    }
}

/// [`EdgeCuts::piece_count`] of an element whose edges are cut as `pattern`.
fn piece_count_of(cut: &[bool; 6]) -> usize {
    piece_masks(cut).1
}

/// The material pieces of an element whose edges [`TET_EDGES`] are cut where `cut`
/// says, as masks of their local nodes (bits 0–3) in order of their smallest node
/// (the order of [`EdgeCuts::pieces`]), and how many there are.
pub(super) fn piece_masks(cut: &[bool; 6]) -> ([u8; 4], usize) {
    if *cut == [false; 6] {
        return ([0b1111, 0, 0, 0], 1);
    }
    let mut root = [0u8, 1, 2, 3];
    // Each node takes the least label across its uncut edges; every pass carries
    // labels one edge further at least, and a path joins four nodes in three.
    for _ in 0..3 {
        for (k, &(i, j)) in TET_EDGES.iter().enumerate() {
            if !cut[k] {
                let m = root[i].min(root[j]);
                (root[i], root[j]) = (m, m);
            }
        }
    }
    // A piece's label is its smallest node, so labels in order are pieces in order.
    let (mut masks, mut count) = ([0u8; 4], 0);
    for label in 0..4u8 {
        let mask = (0..4).filter(|&i| root[i] == label).fold(0u8, |m, i| m | (1 << i));
        if mask != 0 {
            masks[count] = mask;
            count += 1;
        }
    }
    (masks, count)
}

/// Whether all three edges of face `face` (local nodes) are cut under `pattern`.
fn all_cut(pattern: &[bool; 6], face: &[usize; 3]) -> bool {
    (0..3).all(|i| pattern[edge_index(face[i], face[(i + 1) % 3])])
}

/// [`EdgeCuts::face_regions`] of an element whose edges are cut as `pattern`
/// ([`EdgeCuts::pattern`]): one lookup of each edge's cut, not one per use.
fn face_regions_of(pattern: &[bool; 6], face: &[usize; 3]) -> Vec<(u8, Vec<Corner>)> {
    let cut = |a: usize, b: usize| pattern[edge_index(a, b)];
    let three = all_cut(pattern, face);
    let mut label = [0usize, 1, 2];
    for i in 0..3 {
        if !cut(face[i], face[(i + 1) % 3]) {
            let (a, b) = (label[i], label[(i + 1) % 3]);
            let (lo, hi) = (a.min(b), a.max(b));
            label.iter_mut().filter(|l| **l == hi).for_each(|l| *l = lo);
        }
    }
    let mut center = *face;
    center.sort_unstable();
    let mut regions: Vec<(u8, Vec<Corner>)> = Vec::new();
    for l in 0..3 {
        let mask = (0..3).filter(|&i| label[i] == l).fold(0u8, |m, i| m | (1 << face[i]));
        if mask == 0 {
            continue;
        }
        let inside = |k: usize| mask & (1 << k) != 0;
        let mut poly = Vec::with_capacity(6);
        for k in 0..3 {
            let (u, v) = (face[k], face[(k + 1) % 3]);
            if inside(u) {
                poly.push(Corner::Node(u));
            }
            if cut(u, v) && (inside(u) || inside(v)) {
                poly.push(Corner::Cut(u, v));
            }
        }
        if three {
            // A corner region: node, cut, (centre), cut — the centre goes between
            // its two cut points.
            let n = poly.len();
            if let Some(k) =
                (0..n).find(|&k| matches!(poly[k], Corner::Cut(..)) && matches!(poly[(k + 1) % n], Corner::Cut(..)))
            {
                poly.insert(k + 1, Corner::FaceCenter(center));
            }
        }
        regions.push((mask, poly));
    }
    regions
}

/// A corner of an element as barycentric weights of its four nodes, with
/// `param(i, j)` the cut parameter on its edge from local node `i` toward `j` (0 where
/// uncut).
pub(crate) fn corner_weights_with(corner: Corner, param: impl Fn(usize, usize) -> Real) -> [Real; 4] {
    let mut w = [0.0; 4];
    let add_cut = |w: &mut [Real; 4], i: usize, j: usize, share: Real| {
        let t = param(i, j);
        w[i] += share * (1.0 - t);
        w[j] += share * t;
    };
    match corner {
        Corner::Node(k) => w[k] = 1.0,
        Corner::Cut(i, j) => add_cut(&mut w, i, j, 1.0),
        Corner::FaceCenter([a, b, c]) => {
            for (i, j) in [(a, b), (b, c), (a, c)] {
                add_cut(&mut w, i, j, 1.0 / 3.0);
            }
        }
        Corner::Centroid => w = [0.25; 4],
    }
    w
}

/// A cut kept as `stored` ([`EdgeCuts::stored`]: from the edge's lower-numbered node)
/// as the parameter from `a` toward `b`.
pub(crate) fn from_node(stored: Real, a: u32, b: u32) -> Real {
    if a < b { stored } else { 1.0 - stored }
}
