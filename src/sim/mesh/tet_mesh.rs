//! [`TetMesh`]: rest positions and tetrahedra, validated on construction.

use rustc_hash::FxHashMap as HashMap;

use super::EmbeddedSurface;
use crate::sim::{Real, Vec3};

/// An element whose volume is below this fraction of the cube of its longest edge is
/// degenerate. A regular tetrahedron has `V / l³ = 1/(6√2) ≈ 0.118`; this tolerance
/// rejects only slivers ten million times flatter than that.
pub const DEGENERATE_VOLUME_TOLERANCE: Real = 1e-8;

/// What is wrong with a mesh. Every variant names the offending element or node.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    /// The mesh has no nodes or no tetrahedra.
    #[error("the mesh has no tetrahedra")]
    Empty,
    /// A node coordinate is NaN or infinite.
    #[error("node {node} has a non-finite coordinate")]
    NonFiniteNode { node: usize },
    /// A tetrahedron refers to a node that does not exist.
    #[error("tetrahedron {tet} refers to node {index}, but there are only {nodes} nodes")]
    IndexOutOfRange { tet: usize, index: usize, nodes: usize },
    /// A tetrahedron uses the same node twice.
    #[error("tetrahedron {tet} uses node {node} twice")]
    RepeatedNode { tet: usize, node: usize },
    /// A tetrahedron's signed volume is negative (its nodes are in the wrong order).
    #[error("tetrahedron {tet} is inverted (signed volume {volume:e} m³)")]
    Inverted { tet: usize, volume: Real },
    /// A tetrahedron's volume is below [`DEGENERATE_VOLUME_TOLERANCE`] × (longest edge)³.
    #[error("tetrahedron {tet} is degenerate (volume {volume:e} m³ < {threshold:e} m³)")]
    Degenerate { tet: usize, volume: Real, threshold: Real },
    /// Two tetrahedra have the same four nodes.
    #[error("tetrahedra {first} and {second} have the same nodes")]
    DuplicateElement { first: usize, second: usize },
    /// A node is used by no tetrahedron.
    #[error("node {node} is not used by any tetrahedron")]
    UnreferencedNode { node: usize },
    /// A triangle is shared by more than two tetrahedra.
    #[error("face {face:?} is shared by {count} tetrahedra (at most two allowed)")]
    NonManifoldFace { face: [u32; 3], count: usize },
    /// A boundary edge is used by other than two boundary triangles.
    #[error("boundary edge {edge:?} is used by {count} boundary triangles (exactly two required)")]
    NonManifoldEdge { edge: [u32; 2], count: usize },
    /// A material fraction is missing or outside (0, 1].
    #[error("material fraction of tetrahedron {tet} is missing or outside (0, 1]")]
    BadFraction { tet: usize },
    /// The embedded surface refers to a missing tetrahedron or has bad coordinates.
    #[error("embedded surface vertex {vertex} is invalid: {reason}")]
    BadEmbedding { vertex: usize, reason: &'static str },
}

/// The four faces of a positively oriented tetrahedron, each listed so that its
/// right-hand normal points out of the element (away from the opposite node).
pub(crate) const TET_FACES: [[usize; 3]; 4] = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];

/// Signed volume of the tetrahedron `(a, b, c, d)`, m³: `det[b−a, c−a, d−a] / 6`,
/// positive for the orientation every element of a [`TetMesh`] must have.
pub fn tet_signed_volume(a: &Vec3, b: &Vec3, c: &Vec3, d: &Vec3) -> Real {
    (b - a).cross(&(c - a)).dot(&(d - a)) / 6.0
}

/// A tetrahedral mesh in its rest configuration.
///
/// Invariants (checked by [`TetMesh::new`]): every element has positive volume above the
/// degeneracy tolerance, no element repeats, every node is used, every face is shared
/// by at most two elements and every boundary edge by exactly two boundary triangles.
#[derive(Debug, Clone)]
pub struct TetMesh {
    nodes: Vec<Vec3>,
    tets: Vec<[u32; 4]>,
    surface: EmbeddedSurface,
    /// Fraction of each element's volume that holds material, in (0, 1]; `None` for
    /// all ones.
    fraction: Option<Vec<Real>>,
    /// Whether fracture made the mesh (see [`TetMesh::is_fractured`]).
    fractured: bool,
}

impl TetMesh {
    /// Validates and builds a mesh whose drawn surface is its own boundary.
    pub fn new(nodes: Vec<Vec3>, tets: Vec<[u32; 4]>) -> Result<Self, MeshError> {
        let boundary = validate(&nodes, &tets)?;
        let surface = EmbeddedSurface::from_boundary(&tets, &boundary);
        Ok(Self {
            nodes,
            tets,
            surface,
            fraction: None,
            fractured: false,
        })
    }

    /// Validates and builds a mesh that carries a finer surface embedded in its elements.
    pub fn with_surface(nodes: Vec<Vec3>, tets: Vec<[u32; 4]>, surface: EmbeddedSurface) -> Result<Self, MeshError> {
        validate(&nodes, &tets)?;
        surface.validate(tets.len())?;
        Ok(Self {
            nodes,
            tets,
            surface,
            fraction: None,
            fractured: false,
        })
    }

    /// The same mesh — elements, embedded surface, material fractions — with its
    /// nodes moved to `nodes` (placed in the world, say); fails if that inverts or
    /// flattens an element (or the count of nodes is not the mesh's).
    pub fn with_nodes(&self, nodes: Vec<Vec3>) -> Result<Self, MeshError> {
        validate(&nodes, &self.tets)?;
        Ok(Self {
            nodes,
            tets: self.tets.clone(),
            surface: self.surface.clone(),
            fraction: self.fraction.clone(),
            fractured: self.fractured,
        })
    }

    /// A mesh made by fracture (the virtual node algorithm's replicas) with its drawn
    /// surface: every element-level invariant and the surface are checked, but not
    /// manifoldness — replicas of a cut element overlap in space and their boundary is
    /// not a manifold of the lattice.
    pub fn fractured(
        nodes: Vec<Vec3>,
        tets: Vec<[u32; 4]>,
        fraction: Vec<Real>,
        surface: EmbeddedSurface,
    ) -> Result<Self, MeshError> {
        validate_elements_inner(&nodes, &tets)?;
        Self::fractured_from_checked(nodes, tets, fraction, surface)
    }

    /// [`TetMesh::fractured`] of elements that are copies of a checked mesh's, each
    /// node a copy of a node of it at the same rest position (a split's replicas, a
    /// fragment's part of them): their shapes are the checked elements' shapes, so
    /// only the surface and the fractions are checked again (in debug builds, the
    /// elements too). Checking every element's shape again was 3 % of the 100K
    /// explode's time, a remnant of 56K elements checked at every re-split.
    pub(crate) fn fractured_from_checked(
        nodes: Vec<Vec3>,
        tets: Vec<[u32; 4]>,
        fraction: Vec<Real>,
        surface: EmbeddedSurface,
    ) -> Result<Self, MeshError> {
        debug_assert_eq!(validate_elements_inner(&nodes, &tets), Ok(()));
        if nodes.is_empty() || tets.is_empty() {
            return Err(MeshError::Empty);
        }
        surface.validate(tets.len())?;
        Self {
            nodes,
            tets,
            surface,
            fraction: None,
            fractured: true,
        }
        .with_material_fractions(fraction)
    }

    /// Replaces the drawn surface (fracture draws a split's surface while its body is
    /// built on the mesh), checked as [`TetMesh::fractured`] checks it.
    pub(crate) fn set_surface(&mut self, surface: EmbeddedSurface) -> Result<(), MeshError> {
        surface.validate(self.tets.len())?;
        self.surface = surface;
        Ok(())
    }

    /// Whether fracture made the mesh ([`TetMesh::fractured`]): its elements are
    /// replicas of cut ones, each holding a piece of the material, so node copies may
    /// carry next to no mass.
    pub fn is_fractured(&self) -> bool {
        self.fractured
    }

    /// Whether the drawn surface is the elements' own boundary (one vertex per
    /// boundary node) rather than a finer surface embedded in them.
    pub fn surface_is_boundary(&self) -> bool {
        let s = &self.surface;
        s.triangles.len() == boundary_faces(&self.tets).len()
            && s.vertex_bary
                .iter()
                .all(|w| w.iter().filter(|&&c| c == 1.0).count() == 1)
    }

    /// Sets the fraction of each element's volume that holds material (elements that
    /// stick out of an embedded surface are partly void): mass and stiffness are
    /// weighted by it. Each value must lie in (0, 1].
    pub fn with_material_fractions(mut self, fraction: Vec<Real>) -> Result<Self, MeshError> {
        if fraction.len() != self.tets.len() {
            return Err(MeshError::BadFraction {
                tet: fraction.len().min(self.tets.len()),
            });
        }
        if let Some(tet) = fraction.iter().position(|&w| !(w > 0.0 && w <= 1.0)) {
            return Err(MeshError::BadFraction { tet });
        }
        self.fraction = Some(fraction);
        Ok(self)
    }

    /// Fraction of element `e`'s volume that holds material, in (0, 1].
    pub fn material_fraction(&self, e: usize) -> Real {
        self.fraction.as_ref().map_or(1.0, |f| f[e])
    }

    /// Volume of material, m³: `Σ fraction_e V_e` (the mass is ρ times this).
    pub fn material_volume(&self) -> Real {
        (0..self.tets.len())
            .map(|e| self.material_fraction(e) * self.tet_volume(e))
            .sum()
    }

    /// Rest positions of the nodes, m.
    pub fn nodes(&self) -> &[Vec3] {
        &self.nodes
    }

    /// The tetrahedra, positively oriented, as node indices.
    pub fn tets(&self) -> &[[u32; 4]] {
        &self.tets
    }

    /// The surface that is drawn: embedded in the elements by barycentric coordinates.
    pub fn surface(&self) -> &EmbeddedSurface {
        &self.surface
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Number of tetrahedra.
    pub fn tet_count(&self) -> usize {
        self.tets.len()
    }

    /// Rest volume of element `e`, m³.
    pub fn tet_volume(&self, e: usize) -> Real {
        let [a, b, c, d] = self.tets[e].map(|i| self.nodes[i as usize]);
        tet_signed_volume(&a, &b, &c, &d)
    }

    /// Total rest volume, m³.
    pub fn volume(&self) -> Real {
        (0..self.tets.len()).map(|e| self.tet_volume(e)).sum()
    }

    /// The outward-oriented boundary triangles (faces that belong to one element).
    pub fn boundary_faces(&self) -> Vec<[u32; 3]> {
        boundary_faces(&self.tets)
    }

    /// Indices of the nodes for which `inside(rest position)` holds.
    pub fn nodes_where(&self, inside: impl Fn(&Vec3) -> bool) -> Vec<u32> {
        (0..self.nodes.len() as u32)
            .filter(|&i| inside(&self.nodes[i as usize]))
            .collect()
    }

    /// Axis-aligned bounds of the rest nodes, `(min, max)`, m.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::repeat(Real::INFINITY);
        let mut hi = Vec3::repeat(Real::NEG_INFINITY);
        for p in &self.nodes {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (lo, hi)
    }
}

fn sorted3(f: [u32; 3]) -> [u32; 3] {
    let mut s = f;
    s.sort_unstable();
    s
}

/// Faces that occur once, in the orientation of their element.
pub(crate) fn boundary_faces(tets: &[[u32; 4]]) -> Vec<[u32; 3]> {
    let mut faces: Vec<([u32; 3], [u32; 3])> = Vec::with_capacity(tets.len() * 4);
    for t in tets {
        for f in TET_FACES {
            let face = [t[f[0]], t[f[1]], t[f[2]]];
            faces.push((sorted3(face), face));
        }
    }
    faces.sort_unstable_by_key(|f| f.0);
    let mut out = Vec::new();
    let mut i = 0;
    while i < faces.len() {
        let mut j = i + 1;
        while j < faces.len() && faces[j].0 == faces[i].0 {
            j += 1;
        }
        if j - i == 1 {
            out.push(faces[i].1);
        }
        i = j;
    }
    out
}

/// Checks every invariant of [`TetMesh`]; returns the boundary faces on success.
fn validate(nodes: &[Vec3], tets: &[[u32; 4]]) -> Result<Vec<[u32; 3]>, MeshError> {
    validate_elements_inner(nodes, tets)?;
    validate_manifold(tets)
}

/// The element-level checks of [`validate`]: nodes, indices, volumes, unreferenced
/// nodes and duplicates.
fn validate_elements_inner(nodes: &[Vec3], tets: &[[u32; 4]]) -> Result<(), MeshError> {
    if nodes.is_empty() || tets.is_empty() {
        return Err(MeshError::Empty);
    }
    if let Some(node) = nodes.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(MeshError::NonFiniteNode { node });
    }
    let mut used = vec![false; nodes.len()];
    for (e, t) in tets.iter().enumerate() {
        for (k, &i) in t.iter().enumerate() {
            if i as usize >= nodes.len() {
                return Err(MeshError::IndexOutOfRange {
                    tet: e,
                    index: i as usize,
                    nodes: nodes.len(),
                });
            }
            if t[..k].contains(&i) {
                return Err(MeshError::RepeatedNode {
                    tet: e,
                    node: i as usize,
                });
            }
            used[i as usize] = true;
        }
        let [a, b, c, d] = t.map(|i| nodes[i as usize]);
        let volume = tet_signed_volume(&a, &b, &c, &d);
        let longest = [b - a, c - a, d - a, c - b, d - b, d - c]
            .iter()
            .map(|v| v.norm())
            .fold(0.0, Real::max);
        let threshold = DEGENERATE_VOLUME_TOLERANCE * longest.powi(3);
        if volume.abs() <= threshold {
            return Err(MeshError::Degenerate {
                tet: e,
                volume,
                threshold,
            });
        }
        if volume < 0.0 {
            return Err(MeshError::Inverted { tet: e, volume });
        }
    }
    if let Some(node) = used.iter().position(|u| !u) {
        return Err(MeshError::UnreferencedNode { node });
    }
    let mut seen: HashMap<[u32; 4], usize> = HashMap::with_capacity_and_hasher(tets.len(), Default::default());
    for (e, t) in tets.iter().enumerate() {
        let mut key = *t;
        key.sort_unstable();
        if let Some(&first) = seen.get(&key) {
            return Err(MeshError::DuplicateElement { first, second: e });
        }
        seen.insert(key, e);
    }
    Ok(())
}

/// Faces shared by at most two elements, boundary edges by exactly two triangles.
fn validate_manifold(tets: &[[u32; 4]]) -> Result<Vec<[u32; 3]>, MeshError> {
    // Faces: at most two elements each.
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(tets.len() * 4);
    for t in tets {
        for f in TET_FACES {
            faces.push(sorted3([t[f[0]], t[f[1]], t[f[2]]]));
        }
    }
    faces.sort_unstable();
    let mut i = 0;
    while i < faces.len() {
        let mut j = i + 1;
        while j < faces.len() && faces[j] == faces[i] {
            j += 1;
        }
        if j - i > 2 {
            return Err(MeshError::NonManifoldFace {
                face: faces[i],
                count: j - i,
            });
        }
        i = j;
    }
    // Boundary edges: exactly two boundary triangles each.
    let boundary = boundary_faces(tets);
    let mut edges: Vec<[u32; 2]> = Vec::with_capacity(boundary.len() * 3);
    for f in &boundary {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            edges.push([a.min(b), a.max(b)]);
        }
    }
    edges.sort_unstable();
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j] == edges[i] {
            j += 1;
        }
        if j - i != 2 {
            return Err(MeshError::NonManifoldEdge {
                edge: edges[i],
                count: j - i,
            });
        }
        i = j;
    }
    Ok(boundary)
}
