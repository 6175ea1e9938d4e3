//! The virtual node algorithm (Molino, Bao & Fedkiw 2004; paper §1.5): split elements
//! are replicated, one replica per piece of material, and each node gets one copy per
//! connected piece of material around it, so the mesh gains exactly the degrees of
//! freedom the crack needs to open.
//!
//! Every replica keeps all four nodes of its element — those of its own piece are
//! "material" nodes, the others virtual copies that only carry the shape. Across a
//! face shared by two elements, two replicas are glued (their copies of the face's
//! three nodes identified) when both their pieces hold material at a common node of
//! that face. A node's copies are then the connected sets of (replica, corner) pairs.
//! A replica's mass and stiffness are weighted by its piece's share of the element's
//! volume, so mass is conserved exactly. Two replicas of one element that end up with
//! the same copies (a crack front that stops inside the material) are merged back.
//! On a mesh made from a finer surface, a piece cut off that holds only scaffolding
//! (elements outside the surface that the mesher keeps with a sliver of material) is
//! glued back to material it was cut from, so every fragment has a surface.

use rustc_hash::FxHashMap as HashMap;

use super::fine_clip::{self, GeoKey, Vtx};
use super::fine_surface::{FineSurface, Support};
use super::{EdgeCuts, StrengthSpread, TET_EDGES, TET_FACES};
use crate::sim::mesh::EmbeddedSurface;
use crate::sim::mesh::solid::Solid;
use crate::sim::{MeshError, Real, TetMesh, Vec3};

/// Why a mesh could not be split.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SplitError {
    /// A piece's volume came out non-positive (a degenerate cut).
    #[error("a piece of element {element} has no volume")]
    EmptyPiece { element: usize },
    /// The split mesh is invalid.
    #[error(transparent)]
    Mesh(#[from] MeshError),
}

/// A mesh after splitting: replicas over node copies, and the fragments they form.
#[derive(Debug, Clone)]
pub struct SplitMesh {
    /// The replica mesh (all fragments), with material fractions.
    pub mesh: TetMesh,
    /// For each node of `mesh`, the original node it copies.
    pub node_origin: Vec<u32>,
    /// For each element of `mesh`, the original element it replicates.
    pub element_origin: Vec<u32>,
    /// For each element of `mesh`, the local nodes (bits 0–3) of its piece of material.
    pub element_piece: Vec<u8>,
    /// Replicas are stored element by element: those of original element `e` are
    /// `first_replica[e]..first_replica[e + 1]`.
    pub first_replica: Vec<u32>,
    /// Elements of `mesh` grouped into fragments (connected through shared nodes).
    pub fragments: Vec<Vec<u32>>,
    /// Seconds spent drawing `mesh`'s surface (the crack faces and the original
    /// surface clipped at the cracks, made manifold), on the thread that drew it; 0
    /// for a fragment's split taken from its parent's ([`SplitMesh::restricted`]).
    pub surface_seconds: Real,
}

/// The replica of original element `e` whose piece holds local node `k`, from the
/// per-element ranges `first` (see [`SplitMesh::first_replica`]).
fn replica_holding(first: &[u32], piece: &[u8], e: usize, k: usize) -> Option<usize> {
    (first[e] as usize..first[e + 1] as usize).find(|&r| piece[r] & (1 << k) != 0)
}

impl SplitMesh {
    /// The replica of original element `e` whose piece holds its local node `k`.
    pub fn replica_holding(&self, e: usize, k: usize) -> Option<usize> {
        replica_holding(&self.first_replica, &self.element_piece, e, k)
    }

    /// The mesh of one fragment on its own, with the original node of each of its
    /// nodes.
    pub fn fragment_mesh(&self, fragment: usize) -> Result<(TetMesh, Vec<u32>), MeshError> {
        let part = self.part(&self.fragments[fragment], None, &mut PartScratch::for_split(self));
        let origin = part.copies.iter().map(|&n| self.node_origin[n as usize]).collect();
        Ok((
            TetMesh::fractured(part.nodes, part.tets, part.fraction, part.surface)?,
            origin,
        ))
    }

    /// Fragment `fragment`'s elements on their own, with no surface (a fragment's
    /// body can be built on them while the split's surface is drawn), and for each
    /// of their nodes, the node copy of this split it is: the mesh of its
    /// [`SplitMesh::restricted`] split, its surface aside.
    pub(crate) fn fragment_elements(&self, fragment: usize) -> Result<(TetMesh, Vec<u32>), MeshError> {
        let mut scratch = PartScratch::for_split(self);
        let part = self.part(&self.fragments[fragment], Some(&[]), &mut scratch);
        let mesh = TetMesh::fractured_from_checked(part.nodes, part.tets, part.fraction, EmbeddedSurface::default())?;
        Ok((mesh, part.copies))
    }

    /// Fragment `fragment`'s material volume, m³: its mesh's
    /// [`TetMesh::material_volume`], to the bit (the same terms in the same order).
    pub(crate) fn fragment_volume(&self, fragment: usize) -> Real {
        self.fragments[fragment]
            .iter()
            .map(|&r| self.mesh.material_fraction(r as usize) * self.mesh.tet_volume(r as usize))
            .sum()
    }

    /// The elements `replicas` (one fragment's, in order) on their own: their node
    /// copies numbered by first use, replica by replica, and the drawn surface's
    /// triangles on them (`triangles`, in order, or found among all), vertices numbered
    /// by first use. Leaves `scratch` as it found it.
    fn part(&self, replicas: &[u32], triangles: Option<&[u32]>, scratch: &mut PartScratch) -> Part {
        let mut part = Part::default();
        for (i, &r) in replicas.iter().enumerate() {
            scratch.replica[r as usize] = i as u32;
            part.tets.push(self.mesh.tets()[r as usize].map(|n| {
                let slot = &mut scratch.copy[n as usize];
                if *slot == NONE {
                    *slot = part.nodes.len() as u32;
                    part.nodes.push(self.mesh.nodes()[n as usize]);
                    part.copies.push(n);
                }
                *slot
            }));
            part.fraction.push(self.mesh.material_fraction(r as usize));
        }
        let s = self.mesh.surface();
        let found: Vec<u32>;
        let triangles = match triangles {
            Some(t) => t,
            None => {
                found = (0..s.triangles.len() as u32)
                    .filter(|&t| {
                        s.triangles[t as usize]
                            .iter()
                            .all(|&v| scratch.replica[s.vertex_tet[v as usize] as usize] != NONE)
                    })
                    .collect();
                &found
            }
        };
        let surface = &mut part.surface;
        for &ti in triangles {
            if !s.crack.is_empty() {
                surface.crack.push(s.is_crack(ti as usize));
            }
            surface.triangles.push(s.triangles[ti as usize].map(|v| {
                let slot = &mut scratch.vertex[v as usize];
                if *slot == NONE {
                    *slot = surface.vertex_tet.len() as u32;
                    surface
                        .vertex_tet
                        .push(scratch.replica[s.vertex_tet[v as usize] as usize]);
                    surface.vertex_bary.push(s.vertex_bary[v as usize]);
                }
                *slot
            }));
        }
        for &ti in triangles {
            for &v in &s.triangles[ti as usize] {
                scratch.vertex[v as usize] = NONE;
            }
        }
        for &r in replicas {
            scratch.replica[r as usize] = NONE;
        }
        for &n in &part.copies {
            scratch.copy[n as usize] = NONE;
        }
        part
    }

    /// The split of each fragment's own domain (`subs`: [`Domain::fragments`] of
    /// `parent` under this split, in fragment order), taken from this split instead of
    /// splitting each domain again — the same replicas, node copies (numbered the same
    /// way: by first use, replica by replica), material fractions and surface
    /// triangles, since a fragment's replicas were glued only to each other and its
    /// surface vertices are keyed by its own copies. Only for a domain drawn by its
    /// own boundary: on a fine surface, pieces of scaffolding glued back to a
    /// fragment are pieces of its own domain's split again (`None`).
    pub fn restricted(&self, parent: &Domain, subs: &[(Domain, EdgeCuts, Vec<u32>)]) -> Option<Vec<SplitMesh>> {
        if !parent.boundary_drawn || subs.len() != self.fragments.len() {
            return None;
        }
        let parent_tets = parent.mesh.tets();
        // Scratch maps, reset after each fragment: parent node and element to the
        // fragment domain's.
        let mut sub_node = vec![NONE; parent.mesh.node_count()];
        let mut sub_element = vec![NONE; parent_tets.len()];
        let mut scratch = PartScratch::for_split(self);
        let s = self.mesh.surface();
        // Each fragment's triangles (all of a triangle's vertices lie in replicas of
        // one fragment), in this split's order: one counting sort of them all.
        let mut fragment_of = vec![0u32; self.mesh.tet_count()];
        for (f, replicas) in self.fragments.iter().enumerate() {
            for &r in replicas {
                fragment_of[r as usize] = f as u32;
            }
        }
        let (by_fragment, start) = crate::sim::bucket_by(
            self.fragments.len(),
            || {
                s.triangles
                    .iter()
                    .enumerate()
                    .map(|(ti, tri)| (fragment_of[s.vertex_tet[tri[0] as usize] as usize], ti as u32))
            },
            |&(f, _)| f as usize,
        );
        let mut out = Vec::with_capacity(subs.len());
        for (f, ((sub, _, elements), replicas)) in subs.iter().zip(&self.fragments).enumerate() {
            for (l, &e) in elements.iter().enumerate() {
                sub_element[e as usize] = l as u32;
                for (&g, &n) in parent_tets[e as usize].iter().zip(&sub.mesh.tets()[l]) {
                    sub_node[g as usize] = n;
                }
            }
            let mine: Vec<u32> = by_fragment[start[f]..start[f + 1]].iter().map(|&(_, t)| t).collect();
            let part = self.part(replicas, Some(&mine), &mut scratch);
            let node_origin = part
                .copies
                .iter()
                .map(|&n| sub_node[self.node_origin[n as usize] as usize])
                .collect();
            let element_origin: Vec<u32> = replicas
                .iter()
                .map(|&r| sub_element[self.element_origin[r as usize] as usize])
                .collect();
            let element_piece = replicas.iter().map(|&r| self.element_piece[r as usize]).collect();
            let mut first_replica = vec![0u32; elements.len() + 1];
            for &l in &element_origin {
                first_replica[l as usize + 1] += 1;
            }
            for l in 0..elements.len() {
                first_replica[l + 1] += first_replica[l];
            }
            for &e in elements {
                sub_element[e as usize] = NONE;
                for &g in &parent_tets[e as usize] {
                    sub_node[g as usize] = NONE;
                }
            }
            let count = part.tets.len() as u32;
            out.push(SplitMesh {
                mesh: TetMesh::fractured_from_checked(part.nodes, part.tets, part.fraction, part.surface).ok()?,
                node_origin,
                element_origin,
                element_piece,
                first_replica,
                fragments: vec![(0..count).collect()],
                surface_seconds: 0.0,
            });
        }
        Some(out)
    }
}

/// One fragment's part of a split ([`SplitMesh::part`]).
#[derive(Default)]
struct Part {
    nodes: Vec<Vec3>,
    /// For each node, the split's node copy it is.
    copies: Vec<u32>,
    tets: Vec<[u32; 4]>,
    fraction: Vec<Real>,
    surface: EmbeddedSurface,
}

/// Maps from a split's node copies, replicas and surface vertices to a part's
/// (`NONE` where unset).
struct PartScratch {
    copy: Vec<u32>,
    replica: Vec<u32>,
    vertex: Vec<u32>,
}

impl PartScratch {
    fn for_split(split: &SplitMesh) -> Self {
        Self {
            copy: vec![NONE; split.mesh.node_count()],
            replica: vec![NONE; split.mesh.tet_count()],
            vertex: vec![NONE; split.mesh.surface().vertex_count()],
        }
    }
}

/// The root of `i` in the union-find forest `parent` (paths halved on the way).
pub(super) fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        parent[i as usize] = parent[parent[i as usize] as usize];
        i = parent[i as usize];
    }
    i
}

/// Joins the trees of `a` and `b` in `parent`, under the lower root.
pub(super) fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}

/// Bit mask of local nodes.
pub(super) fn mask_of(piece: &[usize]) -> u8 {
    piece.iter().fold(0u8, |m, &k| m | (1 << k))
}

/// No neighbour across a face.
const NONE: u32 = u32::MAX;

/// What a split starts from: a rest mesh — a body's original mesh, or the part of it a
/// fragment covers — and which of its material this body owns. A whole body owns every
/// element whole; a fragment that broke off owns some elements whole and one piece of
/// others (the material on its side of a crack through them).
#[derive(Debug, Clone)]
pub struct Domain {
    mesh: TetMesh,
    /// Per element, the local nodes (bits 0–3) whose material is this body's.
    owned: Vec<u8>,
    /// Per element, the share of its material this body owns, fixed when the body
    /// broke off: later cracks divide it among its pieces but never change it, so
    /// fragments that broke apart keep their masses exactly while their shared
    /// elements' crack geometry goes on changing in each separately.
    share: Vec<Real>,
    /// Per element, which faces ([`TET_FACES`] order, bits 0–3) lie on the root mesh's
    /// boundary.
    boundary: Vec<u8>,
    /// Per element, the element across each face ([`TET_FACES`] order), or `NONE`.
    adjacent: Vec<[u32; 4]>,
    /// Whether the root mesh is drawn by its own boundary faces.
    boundary_drawn: bool,
    /// Otherwise its fine surface, cut along the element faces (the part on this
    /// domain's elements).
    fine: Option<FineSurface>,
    /// And the root mesh's whole surface at rest, if it is closed, for telling which
    /// side of it a point is on where the part of it in one element cannot: near a
    /// sharp edge whose other face lies in a neighbour (shared by every fragment's
    /// domain).
    enclosed: Option<std::sync::Arc<Solid>>,
    /// For each node, the root mesh's node it is.
    root_node: Vec<u32>,
    /// For each element, the root mesh's element it is.
    root_element: Vec<u32>,
    /// The fine surface's clips in cut elements from earlier splits of this domain.
    clips: Kept<fine_clip::ClipCache>,
    /// The piece volumes of cut elements from earlier splits, with the cuts on the
    /// element's edges they were found for: a body that keeps cracking is split again
    /// every step, and most of its cut elements are unchanged.
    volumes: Kept<PieceVolumes>,
    /// What the pieces of cut elements drew in earlier splits, with the cuts on the
    /// element's edges they were drawn for (see [`fractured_surface`]).
    drawings: Kept<Drawings>,
    /// The mesh's edges, numbered, made at the first split ([`Domain::cut_signatures`]).
    edges: std::sync::OnceLock<Edges>,
    /// Each element's strength under a fracture stress and a spread of strengths,
    /// drawn by its root element ([`Domain::strengths`]).
    strengths: Kept<Option<Strengths>>,
}

/// Every element's strength (Pa) under a fracture stress (Pa) and a spread.
type Strengths = (Real, StrengthSpread, std::sync::Arc<[Real]>);

/// A mesh's edges: each element's six ([`TET_EDGES`] order) as numbers, and each
/// edge's number by its nodes (lower first).
#[derive(Debug, Clone)]
struct Edges {
    of_element: Vec<[u32; 6]>,
    number: HashMap<(u32, u32), u32>,
}

impl Edges {
    fn of(tets: &[[u32; 4]]) -> Self {
        let mut number: HashMap<(u32, u32), u32> = HashMap::default();
        let of_element = tets
            .iter()
            .map(|t| {
                TET_EDGES.map(|(i, j)| {
                    let next = number.len() as u32;
                    *number.entry((t[i].min(t[j]), t[i].max(t[j]))).or_insert(next)
                })
            })
            .collect();
        Self { of_element, number }
    }
}

/// Per cut element, the cut parameters on its six edges ([`cut_signature`]) and, per
/// piece (its local nodes as bits) drawn under them, its drawing ([`PieceDrawings`]).
type Drawings = PerElement<([u64; 6], PieceDrawings)>;

/// Per cut element, the cut parameters on its six edges (bits; `u64::MAX` uncut) and
/// its pieces' volumes under them, m³.
type PieceVolumes = PerElement<([u64; 6], Vec<Real>)>;

/// Something kept per element of a domain, in element order: a split reads its
/// elements' entries one after another (as a map by element, each lookup was a cache
/// miss, a large share of drawing a 56K-element remnant's surface).
#[derive(Debug)]
struct PerElement<V>(Vec<Option<V>>);

impl<V> Default for PerElement<V> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

impl<V> PerElement<V> {
    fn get(&self, e: u32) -> Option<&V> {
        self.0.get(e as usize)?.as_ref()
    }

    /// Element `e`'s entry, in a table made for `elements` elements.
    fn slot(&mut self, e: u32, elements: usize) -> &mut Option<V> {
        if self.0.len() < elements {
            self.0.resize_with(elements, || None);
        }
        &mut self.0[e as usize]
    }

    fn take(&mut self, e: u32) -> Option<V> {
        self.0.get_mut(e as usize)?.take()
    }
}

/// What a domain keeps from one split for the next (a cache); a copy of the domain
/// starts without it.
#[derive(Debug, Default)]
struct Kept<T>(std::sync::Mutex<T>);

impl<T: Default> Clone for Kept<T> {
    fn clone(&self) -> Self {
        Self(Default::default())
    }
}

impl<V: Clone> Kept<PerElement<V>> {
    /// What is kept in `kept` for `elements` (of this domain), keyed by their places
    /// in that list: the share of a fragment's domain made of them. An element's entry
    /// is moved out when `last(element)` (no other fragment takes it), else copied:
    /// a large body breaking a few fragments off hands its remnant tens of thousands
    /// of drawings, and copying them was most of the fragments' domains' making.
    fn carried(kept: &mut PerElement<V>, elements: &[u32], mut last: impl FnMut(u32) -> bool) -> Self {
        let share = elements
            .iter()
            .map(|&e| if last(e) { kept.take(e) } else { kept.get(e).cloned() })
            .collect();
        Self(std::sync::Mutex::new(PerElement(share)))
    }
}

impl<T> std::ops::Deref for Kept<T> {
    type Target = std::sync::Mutex<T>;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl Domain {
    /// The whole of `mesh`, owned whole.
    pub fn new(mesh: TetMesh) -> Self {
        let n = mesh.tet_count();
        let mut adjacent = vec![[NONE; 4]; n];
        let mut open: HashMap<[u32; 3], (u32, u8)> = HashMap::with_capacity_and_hasher(2 * n, Default::default());
        for (e, t) in mesh.tets().iter().enumerate() {
            for (f, face) in TET_FACES.iter().enumerate() {
                let mut key = face.map(|k| t[k]);
                key.sort_unstable();
                match open.remove(&key) {
                    Some((g, h)) => {
                        adjacent[e][f] = g;
                        adjacent[g as usize][h as usize] = e as u32;
                    }
                    None => {
                        open.insert(key, (e as u32, f as u8));
                    }
                }
            }
        }
        let boundary = adjacent
            .iter()
            .map(|a| (0..4).filter(|&f| a[f] == NONE).fold(0u8, |m, f| m | (1 << f)))
            .collect();
        let boundary_drawn = mesh.surface_is_boundary();
        let fine = (!boundary_drawn).then(|| FineSurface::cut(&mesh, &adjacent));
        let enclosed = fine.as_ref().and_then(|_| {
            let s = mesh.surface();
            let at_rest = s.positions(mesh.tets(), mesh.nodes());
            s.enclosed_volume(&at_rest)
                .is_ok()
                .then(|| std::sync::Arc::new(Solid::around(at_rest, s.triangles.clone())))
        });
        Self {
            owned: vec![0b1111; n],
            share: vec![1.0; n],
            fine,
            enclosed,
            boundary,
            adjacent,
            boundary_drawn,
            root_node: (0..mesh.node_count() as u32).collect(),
            root_element: (0..n as u32).collect(),
            clips: Kept::default(),
            volumes: Kept::default(),
            drawings: Kept::default(),
            edges: Default::default(),
            strengths: Kept::default(),
            mesh,
        }
    }

    /// Every element's [`cut_signature`] under `cuts`, to the bit: the cut edges are
    /// set in a table by edge number, which the elements then read, rather than each
    /// element looking its six edges up among the cuts (six hashed look-ups an element
    /// at every split: a 33K-element remnant's split made its replicas in 9.8 ms,
    /// median, against 7.6 from the table).
    fn cut_signatures(&self, cuts: &EdgeCuts) -> Vec<[u64; 6]> {
        let edges = self.edges.get_or_init(|| Edges::of(self.mesh.tets()));
        let mut table = vec![UNCUT; edges.number.len()];
        for ((a, b), t) in cuts.iter() {
            if let Some(&k) = edges.number.get(&(a, b)) {
                table[k as usize] = t.to_bits();
            }
        }
        edges
            .of_element
            .iter()
            .map(|ks| ks.map(|k| table[k as usize]))
            .collect()
    }

    /// The rest mesh the cuts refer to.
    pub fn mesh(&self) -> &TetMesh {
        &self.mesh
    }

    /// The local nodes (bits 0–3) of element `e` whose material this body owns.
    pub fn owned(&self, e: usize) -> u8 {
        self.owned[e]
    }

    /// The share of element `e`'s material this body owns (1 for an element owned
    /// whole; for one a crack parted between fragments, fixed when they parted).
    pub fn owned_share(&self, e: usize) -> Real {
        self.share[e]
    }

    /// For each node of [`Domain::mesh`], the node of the root mesh (the body's mesh
    /// before it first broke) it is.
    pub fn root_nodes(&self) -> &[u32] {
        &self.root_node
    }

    /// For each element of [`Domain::mesh`], the root mesh's element it is.
    pub fn root_elements(&self) -> &[u32] {
        &self.root_element
    }

    /// Each element's strength (Pa) with fracture stress `d_max` (Pa) and `spread`,
    /// drawn by its root element: a body's replicas take their element's, and every
    /// split of this domain reads the same ones (drawn again, a Weibull spread's
    /// logarithm and power for each element were 1.4–2.4 ms of a 56K-replica
    /// remnant's 10–13 ms stress field, at every re-split).
    pub(crate) fn strengths(&self, d_max: Real, spread: StrengthSpread) -> std::sync::Arc<[Real]> {
        let mut kept = self.strengths.lock().unwrap_or_else(|e| e.into_inner());
        match &*kept {
            Some((d, s, strengths)) if d.to_bits() == d_max.to_bits() && *s == spread => strengths.clone(),
            _ => {
                let roots = &self.root_element;
                let strengths: std::sync::Arc<[Real]> =
                    super::criterion::strengths(roots.len(), d_max, spread, |e| roots[e] as u64).into();
                *kept = Some((d_max, spread, strengths.clone()));
                strengths
            }
        }
    }

    /// [`EdgeCuts::piece_volumes`] of element `e` under cuts that may be undone (a
    /// crack being tried): taken from those a split kept (the domain's `volumes`) if
    /// its cuts are the same, but not kept, so it does not displace the volumes the
    /// next split needs (on the 100K explode, where tries are undone every step, this
    /// spares 104K of the 458K recomputations of kept volumes).
    pub(super) fn tried_piece_volumes(&self, cuts: &EdgeCuts, e: usize) -> Option<Vec<Real>> {
        let t = &self.mesh.tets()[e];
        let signature = cut_signature(cuts, t);
        let kept = self.volumes.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((s, v)) = kept.get(e as u32)
            && *s == signature
        {
            return Some(v.clone());
        }
        drop(kept);
        cuts.piece_volumes(self.mesh.nodes(), t)
    }

    /// The original elements around each node.
    pub fn node_elements(&self) -> Vec<Vec<u32>> {
        let mut around = vec![Vec::new(); self.mesh.node_count()];
        for (e, t) in self.mesh.tets().iter().enumerate() {
            for &n in t {
                around[n as usize].push(e as u32);
            }
        }
        around
    }

    /// The domain of each fragment of `split` (a split of this domain by `cuts`), with
    /// the cuts on its elements and, per element, the element of this domain it was.
    /// Each covers only the elements its fragment holds material of, so splitting it
    /// costs what the fragment costs, not the whole body.
    pub fn fragments(&self, split: &SplitMesh, cuts: &EdgeCuts) -> Vec<(Domain, EdgeCuts, Vec<u32>)> {
        let n = self.mesh.tet_count();
        // The fine surface's triangles by element.
        let mut fine_by_element: Vec<Vec<u32>> = vec![Vec::new(); if self.fine.is_some() { n } else { 0 }];
        if let Some(fine) = &self.fine {
            for (i, &e) in fine.element.iter().enumerate() {
                fine_by_element[e as usize].push(i as u32);
            }
        }
        let mut local_element = vec![NONE; n];
        let mut local_node = vec![NONE; self.mesh.node_count()];
        let mut out = Vec::with_capacity(split.fragments.len());
        let strengths = self.strengths.lock().unwrap_or_else(|e| e.into_inner()).clone();
        // How many fragments hold material of each element: the last to take an
        // element's kept volumes and drawings takes them from this domain (a cache: the
        // domain is replaced by the fragments' and only ever loses what it would
        // recompute).
        let mut holders = vec![0u32; n];
        for replicas in &split.fragments {
            let mut last = NONE;
            for &r in replicas {
                let e = split.element_origin[r as usize];
                // A fragment's replicas of one element are consecutive.
                if e != last {
                    holders[e as usize] += 1;
                    last = e;
                }
            }
        }
        let mut volumes = self.volumes.lock().unwrap_or_else(|e| e.into_inner());
        let mut drawings = self.drawings.lock().unwrap_or_else(|e| e.into_inner());
        for replicas in &split.fragments {
            let mut elements: Vec<u32> = Vec::new();
            let mut owned: Vec<u8> = Vec::new();
            let mut share: Vec<Real> = Vec::new();
            for &r in replicas {
                let e = split.element_origin[r as usize];
                if local_element[e as usize] == NONE {
                    local_element[e as usize] = elements.len() as u32;
                    elements.push(e);
                    owned.push(0);
                    share.push(0.0);
                }
                let l = local_element[e as usize] as usize;
                owned[l] |= split.element_piece[r as usize];
                share[l] += split.mesh.material_fraction(r as usize) / self.mesh.material_fraction(e as usize);
            }
            // The fragment's nodes keep this domain's order, so each edge runs from the
            // same end and its cut parameter is the same number (read from the other
            // end, 1 − (1 − t) can round away from t): the piece volumes and drawings
            // kept for its elements still match their cuts.
            let mut used: Vec<u32> = elements.iter().flat_map(|&e| self.mesh.tets()[e as usize]).collect();
            used.sort_unstable();
            used.dedup();
            let nodes: Vec<Vec3> = used.iter().map(|&g| self.mesh.nodes()[g as usize]).collect();
            let root_node: Vec<u32> = used.iter().map(|&g| self.root_node[g as usize]).collect();
            for (l, &g) in used.iter().enumerate() {
                local_node[g as usize] = l as u32;
            }
            let tets: Vec<[u32; 4]> = elements
                .iter()
                .map(|&e| self.mesh.tets()[e as usize].map(|g| local_node[g as usize]))
                .collect();
            // The fine surface on the fragment's elements (all of it on elements it
            // shares: its split keeps only its pieces' parts).
            let fine_parts = self.fine.as_ref().map(|fine| {
                let mut sub = FineSurface::default();
                let mut local_vertex: HashMap<u32, u32> = HashMap::default();
                let mut local_triangle: HashMap<u32, u32> = HashMap::default();
                let remap = |n: u32| local_node[n as usize];
                for &e in &elements {
                    for &ti in &fine_by_element[e as usize] {
                        let tri = fine.triangles[ti as usize].map(|v| {
                            *local_vertex.entry(v).or_insert_with(|| {
                                sub.positions.push(fine.positions[v as usize]);
                                sub.support.push(match fine.support[v as usize] {
                                    Support::Node(a) => Support::Node(remap(a)),
                                    Support::Edge(ab) => {
                                        let mut ab = ab.map(remap);
                                        ab.sort_unstable();
                                        Support::Edge(ab)
                                    }
                                    Support::Face(abc) => {
                                        let mut abc = abc.map(remap);
                                        abc.sort_unstable();
                                        Support::Face(abc)
                                    }
                                    Support::Interior(g) => Support::Interior(local_element[g as usize]),
                                });
                                (sub.positions.len() - 1) as u32
                            })
                        });
                        local_triangle.insert(ti, sub.triangles.len() as u32);
                        sub.triangles.push(tri);
                        sub.element.push(local_element[e as usize]);
                    }
                }
                (sub, local_vertex, local_triangle)
            });
            // The parent's clips of these elements, renumbered for the fragment.
            let clips = match &fine_parts {
                Some((_, vertices, triangles)) => {
                    let known = |n: u32| Some(n).filter(|&n| n != NONE);
                    let node = |g: u32| known(local_node[g as usize]);
                    let element = |e: u32| known(local_element[e as usize]);
                    let fine_vertex = |v: u32| vertices.get(&v).copied();
                    let fine_triangle = |t: u32| triangles.get(&t).copied();
                    let to = fine_clip::Renumbering {
                        node: &node,
                        element: &element,
                        fine_vertex: &fine_vertex,
                        fine_triangle: &fine_triangle,
                    };
                    let parent = self.clips.lock().unwrap_or_else(|e| e.into_inner());
                    parent.carried(&elements, &to)
                }
                None => fine_clip::ClipCache::default(),
            };
            let fine = fine_parts.map(|(sub, _, _)| sub);
            // The parent's piece volumes and drawings of these elements: the fragment's
            // first split meets the same cuts on them (its elements keep their local
            // node order).
            for &e in &elements {
                holders[e as usize] -= 1;
            }
            let kept_volumes = Kept::carried(&mut volumes, &elements, |e| holders[e as usize] == 0);
            let kept_drawings = Kept::carried(&mut drawings, &elements, |e| holders[e as usize] == 0);
            let surface = EmbeddedSurface::default();
            let fraction = elements
                .iter()
                .map(|&e| self.mesh.material_fraction(e as usize))
                .collect();
            let mut sub_cuts = EdgeCuts::default();
            for &e in &elements {
                let t = self.mesh.tets()[e as usize];
                for (a, b) in TET_EDGES.map(|(i, j)| (t[i].min(t[j]), t[i].max(t[j]))) {
                    if let Some(c) = cuts.get(a, b) {
                        sub_cuts.cut_edge(local_node[a as usize], local_node[b as usize], c);
                    }
                }
            }
            let mesh = TetMesh::fractured_from_checked(nodes, tets, fraction, surface)
                .expect("a fragment's elements are valid elements of a valid mesh");
            let domain = Domain {
                owned,
                share: share.into_iter().map(|w| w.min(1.0)).collect(),
                boundary: elements.iter().map(|&e| self.boundary[e as usize]).collect(),
                adjacent: elements
                    .iter()
                    .map(|&e| {
                        self.adjacent[e as usize].map(|g| if g == NONE { NONE } else { local_element[g as usize] })
                    })
                    .collect(),
                boundary_drawn: self.boundary_drawn,
                fine,
                enclosed: self.enclosed.clone(),
                root_node,
                root_element: elements.iter().map(|&e| self.root_element[e as usize]).collect(),
                clips: Kept(std::sync::Mutex::new(clips)),
                volumes: kept_volumes,
                drawings: kept_drawings,
                edges: Default::default(),
                // Its elements' strengths are theirs in the parent (drawn by root).
                strengths: Kept(std::sync::Mutex::new(strengths.as_ref().map(|(d, spread, all)| {
                    (*d, *spread, elements.iter().map(|&e| all[e as usize]).collect())
                }))),
                mesh,
            };
            // Reset the scratch maps for the next fragment.
            for &e in &elements {
                for &g in &self.mesh.tets()[e as usize] {
                    local_node[g as usize] = NONE;
                }
                local_element[e as usize] = NONE;
            }
            out.push((domain, sub_cuts, elements));
        }
        out
    }
}

/// Splits `mesh` along `cuts` (see the module docs): [`split_domain`] of the whole mesh.
pub fn split(mesh: &TetMesh, cuts: &EdgeCuts) -> Result<SplitMesh, SplitError> {
    split_domain(&Domain::new(mesh.clone()), cuts)
}

/// Splits the material `domain` owns along `cuts` (see the module docs).
pub fn split_domain(domain: &Domain, cuts: &EdgeCuts) -> Result<SplitMesh, SplitError> {
    split_domain_with(
        domain,
        cuts,
        None::<Meanwhile<fn(&SplitMesh), fn(&SplitMesh), fn(&SplitMesh)>>,
    )
    .map(|(split, _)| split)
}

/// What [`split_domain_with`] runs while a split's surface is drawn (the split they
/// see has every part but the surface, which is empty).
pub(crate) struct Meanwhile<B, A, P> {
    /// Run on another of rayon's threads when the material holds together in one
    /// fragment.
    pub beside: B,
    /// Run after the drawing, on the drawing's thread, when it holds together.
    pub after: A,
    /// Run on another of rayon's threads when the material came apart.
    pub apart: P,
}

/// A split, with what its [`Meanwhile`] returned if it ran.
pub(crate) type SplitWith<R, S, T> = (SplitMesh, Option<Early<R, S, T>>);

/// What the closures of a [`Meanwhile`] returned: `beside`'s and `after`'s, or
/// `apart`'s.
pub(crate) enum Early<R, S, T> {
    /// The material holds together.
    Whole(R, S),
    /// It came apart.
    Apart(T),
}

/// [`split_domain`], running `meanwhile`'s closures (if given) on the split while its
/// surface is drawn, for a mesh drawn by its own boundary: `beside` on another of
/// rayon's threads and `after` after the drawing on the drawing's thread when the
/// material holds together in one fragment, `apart` on another thread when it came
/// apart. Returns what they returned, if they ran.
pub(crate) fn split_domain_with<R: Send, S: Send, T: Send>(
    domain: &Domain,
    cuts: &EdgeCuts,
    meanwhile: Option<
        Meanwhile<
            impl FnOnce(&SplitMesh) -> R + Send,
            impl FnOnce(&SplitMesh) -> S + Send,
            impl FnOnce(&SplitMesh) -> T + Send,
        >,
    >,
) -> Result<SplitWith<R, S, T>, SplitError> {
    let mesh = &domain.mesh;
    let tets = mesh.tets();
    // 1. Replicas: (element, local nodes of its piece as bits, material fraction).
    let mut replicas: Vec<(usize, u8, Real)> = Vec::with_capacity(mesh.tet_count());
    let mut first_replica = Vec::with_capacity(mesh.tet_count() + 1);
    // Each element's cuts are read once (its six edges' parameters), and the kept
    // piece volumes are locked once for all of them: a large body re-split for a few
    // newly cut elements spent most of this step looking its cuts up again.
    let mut kept = domain.volumes.lock().unwrap_or_else(|e| e.into_inner());
    // Each element's signature, which the drawing reads too.
    let signatures = domain.cut_signatures(cuts);
    for (e, t) in tets.iter().enumerate() {
        first_replica.push(replicas.len());
        let own = domain.owned[e];
        let base = mesh.material_fraction(e);
        let share = base * domain.share[e];
        let signature = signatures[e];
        let (masks, count) = super::cuts::piece_masks(&signature.map(|s| s != UNCUT));
        if count == 1 {
            replicas.push((e, 0b1111, share));
            continue;
        }
        let slot = kept.slot(e as u32, tets.len());
        if slot.as_ref().is_none_or(|(s, _)| *s != signature) {
            let Some(volumes) = cuts.piece_volumes(mesh.nodes(), t) else {
                *slot = None;
                return Err(SplitError::EmptyPiece { element: e });
            };
            *slot = Some((signature, volumes));
        }
        let entry = slot.as_ref().expect("filled just above");
        // The owned pieces divide the owned share by their volumes.
        let mine = || masks[..count].iter().zip(&entry.1).filter(|&(&m, _)| m & own == m);
        let total: Real = mine().map(|(_, v)| v).sum();
        for (&m, &vol) in mine() {
            if vol <= 0.0 || total <= 0.0 {
                return Err(SplitError::EmptyPiece { element: e });
            }
            replicas.push((e, m, share * vol / total));
        }
    }
    drop(kept);
    first_replica.push(replicas.len());
    // 2. Glue replicas across shared faces where their material meets.
    let mut parent: Vec<u32> = (0..(4 * replicas.len()) as u32).collect();
    for e1 in 0..tets.len() {
        for (f, face) in TET_FACES.iter().enumerate() {
            let e2 = domain.adjacent[e1][f] as usize;
            if domain.adjacent[e1][f] == NONE || e2 < e1 {
                continue;
            }
            // The face's nodes' places in each element, found once a face (not once a
            // pair of replicas and node).
            let (k1, k2) = (
                *face,
                face.map(|k| {
                    tets[e2]
                        .iter()
                        .position(|&n| n == tets[e1][k])
                        .expect("face node in element")
                }),
            );
            for r1 in first_replica[e1]..first_replica[e1 + 1] {
                for r2 in first_replica[e2]..first_replica[e2 + 1] {
                    let (m1, m2) = (replicas[r1].1, replicas[r2].1);
                    if (0..3).any(|i| m1 & (1 << k1[i]) != 0 && m2 & (1 << k2[i]) != 0) {
                        for i in 0..3 {
                            union(&mut parent, (4 * r1 + k1[i]) as u32, (4 * r2 + k2[i]) as u32);
                        }
                    }
                }
            }
        }
    }
    // Within one replica, the four corners are distinct copies (never glued to each
    // other); across replicas of one element, corners of a node are glued only by the
    // face rule above.
    let glued = parent;
    // A mesh made from a finer surface keeps, around it, elements that surface misses
    // with the mesher's least material fraction (the lattice scaffolding that carries
    // the surface). A crack through them can leave a piece of scaffolding alone: a
    // "fragment" with mass but nothing to draw, which would fly about as an invisible
    // body. It is no material of the object, so it stays with the material it was cut
    // from: each such piece is glued back (its replica's copies identified with
    // another's), through one cut element, to a drawn fragment holding another piece
    // of that element. A fragment all of whose elements are scaffolding the surface
    // does not cross is glued before the surface is drawn; one that only the drawn
    // surface shows to be empty, after.
    let scaffolding: Vec<bool> = match &domain.fine {
        Some(fine) if !domain.boundary_drawn => {
            let mut crossed = vec![false; tets.len()];
            for &e in &fine.element {
                crossed[e as usize] = true;
            }
            (0..tets.len())
                .map(|e| !crossed[e] && mesh.material_fraction(e) < 0.5)
                .collect()
        }
        _ => Vec::new(),
    };
    // The corners glued by the face rule and by `links` (pairs of replicas of one
    // element whose copies are identified).
    let with_links = |links: &[(usize, usize)]| {
        let mut parent = glued.clone();
        for &(a, b) in links {
            for k in 0..4 {
                union(&mut parent, (4 * a + k) as u32, (4 * b + k) as u32);
            }
        }
        parent
    };
    let mut links: Vec<(usize, usize)> = Vec::new();
    let mut meanwhile = meanwhile;
    loop {
        let mut built = build_split(domain, &replicas, &first_replica, with_links(&links));
        // (A domain drawn by its own boundary has no scaffolding: nothing is glued
        // after the drawing, so the split is final before it.)
        if domain.boundary_drawn
            && let Some(Meanwhile { beside, after, apart }) = meanwhile.take()
        {
            let mut split = built.finish()?;
            let whole = split.fragments.len() == 1;
            let at = &split;
            let ((surface, seconds, then), side) = rayon::join(
                || {
                    let t = std::time::Instant::now();
                    let surface = fractured_surface(
                        domain,
                        cuts,
                        &signatures,
                        at.mesh.tets(),
                        &at.element_origin,
                        &at.element_piece,
                        &at.first_replica,
                    );
                    let seconds = t.elapsed().as_secs_f64();
                    (surface, seconds, whole.then(|| after(at)))
                },
                || if whole { Ok(beside(at)) } else { Err(apart(at)) },
            );
            split.surface_seconds = seconds;
            split.mesh.set_surface(surface)?;
            let early = match side {
                Ok(out) => then.map(|then| Early::Whole(out, then)),
                Err(out) => Some(Early::Apart(out)),
            };
            return Ok((split, early));
        }
        if scaffolding.is_empty() || built.fragments.len() < 2 {
            built.draw(domain, cuts, &signatures);
            return Ok((built.finish()?, None));
        }
        let maybe_drawn: Vec<bool> = built
            .fragments
            .iter()
            .map(|f| {
                f.iter()
                    .any(|&r| !scaffolding[built.element_origin[r as usize] as usize])
            })
            .collect();
        let early = built.void_links(&maybe_drawn);
        if !early.is_empty() {
            links.extend(early);
            continue;
        }
        built.draw(domain, cuts, &signatures);
        let drawn = built.drawn_fragments();
        let late = built.void_links(&drawn);
        if late.is_empty() {
            return Ok((built.finish()?, None));
        }
        // Gluing pieces with nothing drawn changes no drawn triangle (nor which
        // vertices they share), so the surface is kept, moved to the merged replicas.
        // A piece with nothing drawn may share its cut elements only with others like
        // it (a crack through the scaffolding beside a fragment that broke off before):
        // those are glued to the drawn ones first, then it to them, until no piece
        // with nothing drawn has a neighbour to be glued to.
        let mut surface = std::mem::take(&mut built.surface);
        let homes = surface.vertex_tet.clone();
        let mut late = late;
        loop {
            links.extend(late);
            let mut glued_split = build_split(domain, &replicas, &first_replica, with_links(&links));
            for (r, &home) in surface.vertex_tet.iter_mut().zip(&homes) {
                *r = glued_split.merged_of[built.source[home as usize]];
            }
            glued_split.surface = surface;
            glued_split.surface_seconds = built.surface_seconds;
            late = glued_split.void_links(&glued_split.drawn_fragments());
            if late.is_empty() {
                return Ok((glued_split.finish()?, None));
            }
            surface = std::mem::take(&mut glued_split.surface);
        }
    }
}

/// A split before its mesh is made: steps 3–5 of [`split_domain`].
struct Built {
    nodes: Vec<Vec3>,
    tets: Vec<[u32; 4]>,
    fraction: Vec<Real>,
    surface: EmbeddedSurface,
    node_origin: Vec<u32>,
    element_origin: Vec<u32>,
    element_piece: Vec<u8>,
    first_replica: Vec<u32>,
    fragments: Vec<Vec<u32>>,
    /// Seconds spent drawing `surface` ([`SplitMesh::surface_seconds`]).
    surface_seconds: Real,
    /// For each element of `tets`, one of the replicas of step 1 merged into it.
    source: Vec<usize>,
    /// For each replica of step 1, the element of `tets` it was merged into.
    merged_of: Vec<u32>,
}

impl Built {
    fn finish(self) -> Result<SplitMesh, SplitError> {
        let mesh = TetMesh::fractured_from_checked(self.nodes, self.tets, self.fraction, self.surface)?;
        Ok(SplitMesh {
            mesh,
            node_origin: self.node_origin,
            element_origin: self.element_origin,
            element_piece: self.element_piece,
            first_replica: self.first_replica,
            fragments: self.fragments,
            surface_seconds: self.surface_seconds,
        })
    }

    /// Draws the split's surface ([`fractured_surface`]).
    fn draw(&mut self, domain: &Domain, cuts: &EdgeCuts, signatures: &[[u64; 6]]) {
        let t = std::time::Instant::now();
        self.surface = fractured_surface(
            domain,
            cuts,
            signatures,
            &self.tets,
            &self.element_origin,
            &self.element_piece,
            &self.first_replica,
        );
        self.surface_seconds += t.elapsed().as_secs_f64();
    }

    /// Per fragment, whether its part of the drawn surface has a triangle.
    fn drawn_fragments(&self) -> Vec<bool> {
        let fragment_of = self.fragment_of();
        let mut drawn = vec![false; self.fragments.len()];
        for tri in &self.surface.triangles {
            drawn[fragment_of[self.surface.vertex_tet[tri[0] as usize] as usize] as usize] = true;
        }
        drawn
    }

    /// Per element, its fragment.
    fn fragment_of(&self) -> Vec<u32> {
        let mut fragment_of = vec![0u32; self.tets.len()];
        for (f, elements) in self.fragments.iter().enumerate() {
            for &r in elements {
                fragment_of[r as usize] = f as u32;
            }
        }
        fragment_of
    }

    /// Pairs of step-1 replicas gluing each fragment not `drawn` to a drawn one: the
    /// first element (in order) it shares with one.
    fn void_links(&self, drawn: &[bool]) -> Vec<(usize, usize)> {
        let fragment_of = self.fragment_of();
        let mut links = Vec::new();
        for (f, elements) in self.fragments.iter().enumerate() {
            if drawn[f] {
                continue;
            }
            let partner = elements.iter().find_map(|&r| {
                let e = self.element_origin[r as usize] as usize;
                (self.first_replica[e] as usize..self.first_replica[e + 1] as usize)
                    .find(|&q| drawn[fragment_of[q] as usize])
                    .map(|q| (self.source[r as usize], self.source[q]))
            });
            links.extend(partner);
        }
        links
    }
}

/// Steps 3–5 of [`split_domain`] from the replicas and the glued corners `parent`.
fn build_split(
    domain: &Domain,
    replicas: &[(usize, u8, Real)],
    first_replica: &[usize],
    mut parent: Vec<u32>,
) -> Built {
    let tets = domain.mesh.tets();
    let x = domain.mesh.nodes();
    // 3. Node copies: one per union-find set.
    let mut copy_of_set: Vec<u32> = vec![u32::MAX; parent.len()];
    let mut node_origin = Vec::new();
    let mut copies: Vec<[u32; 4]> = Vec::with_capacity(replicas.len());
    for (r, &(e, _, _)) in replicas.iter().enumerate() {
        let t = tets[e];
        let mut out = [0u32; 4];
        for k in 0..4 {
            let root = find(&mut parent, (4 * r + k) as u32);
            let slot = &mut copy_of_set[root as usize];
            if *slot == u32::MAX {
                node_origin.push(t[k]);
                *slot = (node_origin.len() - 1) as u32;
            }
            out[k] = *slot;
        }
        copies.push(out);
    }
    // 4. Replicas of one element with identical copies are one piece of material after
    //    all (the crack stops inside it): merge them.
    let mut merged_tets = Vec::with_capacity(copies.len());
    let mut fraction = Vec::with_capacity(copies.len());
    let mut element_origin = Vec::with_capacity(copies.len());
    let mut element_piece = Vec::with_capacity(copies.len());
    let mut source = Vec::with_capacity(copies.len());
    let mut merged_of = vec![0u32; copies.len()];
    for e in 0..tets.len() {
        let mut here: Vec<([u32; 4], Real, u8, usize)> = Vec::new();
        for r in first_replica[e]..first_replica[e + 1] {
            let (_, mask, f) = replicas[r];
            match here.iter_mut().find(|(t, _, _, _)| *t == copies[r]) {
                Some((_, g, m, _)) => {
                    *g += f;
                    *m |= mask;
                }
                None => here.push((copies[r], f, mask, r)),
            }
        }
        for (t, f, m, r) in here {
            for q in first_replica[e]..first_replica[e + 1] {
                if copies[q] == t {
                    merged_of[q] = merged_tets.len() as u32;
                }
            }
            merged_tets.push(t);
            fraction.push(f.min(1.0));
            element_origin.push(e as u32);
            element_piece.push(m);
            source.push(r);
        }
    }
    // Node copies no merged replica uses any more are dropped.
    let mut used = vec![u32::MAX; node_origin.len()];
    let mut kept_origin = Vec::new();
    for t in merged_tets.iter_mut() {
        for n in t.iter_mut() {
            if used[*n as usize] == u32::MAX {
                used[*n as usize] = kept_origin.len() as u32;
                kept_origin.push(node_origin[*n as usize]);
            }
            *n = used[*n as usize];
        }
    }
    let nodes: Vec<Vec3> = kept_origin.iter().map(|&o| x[o as usize]).collect();
    let mut first_replica = vec![0u32; tets.len() + 1];
    for &e in &element_origin {
        first_replica[e as usize + 1] += 1;
    }
    for e in 0..tets.len() {
        first_replica[e + 1] += first_replica[e];
    }
    // 5. Fragments: elements connected through shared node copies.
    let mut comp: Vec<u32> = (0..merged_tets.len() as u32).collect();
    let mut owner = vec![u32::MAX; nodes.len()];
    for (e, t) in merged_tets.iter().enumerate() {
        for &n in t {
            if owner[n as usize] == u32::MAX {
                owner[n as usize] = e as u32;
            } else {
                union(&mut comp, owner[n as usize], e as u32);
            }
        }
    }
    let mut groups: HashMap<u32, Vec<u32>> = HashMap::default();
    for e in 0..merged_tets.len() as u32 {
        groups.entry(find(&mut comp, e)).or_default().push(e);
    }
    let mut fragments: Vec<Vec<u32>> = groups.into_values().collect();
    fragments.sort_by_key(|f| f[0]);
    Built {
        nodes,
        tets: merged_tets,
        fraction,
        surface: EmbeddedSurface::default(),
        node_origin: kept_origin,
        element_origin,
        element_piece,
        first_replica,
        fragments,
        surface_seconds: 0.0,
        source,
        merged_of,
    }
}

/// The drawn surface of a split mesh. For a mesh drawn by its own boundary: each
/// replica's part of the root boundary faces plus its side of the cracks through its
/// element — a closed surface per fragment, since cracks meet edge to edge and
/// neighbours agree on how a face is divided. Vertices are shared by key: a node copy,
/// the cut point between two node copies, a face centre between three, an element's
/// centroid per replica. A crack that stops inside the material is a sheet whose two
/// sides meet along its front; where two sheets touch along an edge, the surface is
/// made manifold by giving each side its own vertices there ([`make_manifold`]). A
/// mesh with a finer embedded surface has that surface clipped at the cracks, with
/// the crack faces inside it ([`fine_clip::clip`]). `signatures` are the domain
/// elements' [`cut_signature`]s under `cuts` (the split read them already).
fn fractured_surface(
    domain: &Domain,
    cuts: &EdgeCuts,
    signatures: &[[u64; 6]],
    tets: &[[u32; 4]],
    element_origin: &[u32],
    element_piece: &[u8],
    first_replica: &[u32],
) -> EmbeddedSurface {
    use super::Corner;
    let mesh = &domain.mesh;
    let x = mesh.nodes();
    let mut surface = EmbeddedSurface::default();
    // The replica that drew each triangle.
    let mut drawn_by: Vec<u32> = Vec::new();
    // A node copy's vertex and a replica's centroid are looked up by index (most
    // corners are boundary faces' nodes); a cut point and a face centre by their
    // lowest copy, in a list of the points on that copy's edges (cut points) or one of
    // those on its faces (face centres): a map keyed by the copies put each of these
    // at a random place in a table larger than the caches, where the lists are read
    // in about the order they were made. Kept apart, a look-up reads half as many:
    // a 56K-replica remnant's 2.8 points a look-up against 6.0 in one list a copy.
    let copies = tets.iter().flatten().max().map_or(0, |&n| n as usize + 1);
    let mut node_vertex = vec![u32::MAX; copies];
    let mut centroid_vertex = vec![u32::MAX; tets.len()];
    // The first point of each list: copy `n`'s cut points at `2 n`, its face centres
    // at `2 n + 1`.
    let mut first_point = vec![u32::MAX; 2 * copies];
    // (the other copies — a cut point's second `u32::MAX` —, vertex, the next point
    // of its list); splits of blasted boxes and notched bars drew 0.4–2.1
    // vertices per replica: sized so the list grows once at most, not step by step.
    let mut points: Vec<([u32; 2], u32, u32)> = Vec::with_capacity(tets.len());
    let mut vertex =
        |surface: &mut EmbeddedSurface, r: usize, orig: &[u32; 4], signature: &[u64; 6], c: Corner| -> u32 {
            let t = &tets[r];
            let make = |surface: &mut EmbeddedSurface| {
                surface.vertex_tet.push(r as u32);
                surface.vertex_bary.push(signed_corner_weights(orig, signature, c));
                (surface.vertex_tet.len() - 1) as u32
            };
            let by_index = |slot: &mut u32, surface: &mut EmbeddedSurface| {
                if *slot == u32::MAX {
                    *slot = make(surface);
                }
                *slot
            };
            // Unordered: where both sides of a crack have the same copies (its front,
            // where the material still holds together) they share the vertex.
            let (lowest, others) = match c {
                Corner::Node(k) => return by_index(&mut node_vertex[t[k] as usize], surface),
                Corner::Centroid => return by_index(&mut centroid_vertex[r], surface),
                Corner::Cut(u, v) => (t[u].min(t[v]), [t[u].max(t[v]), u32::MAX]),
                Corner::FaceCenter([a, b, c]) => {
                    let mut k = [t[a], t[b], t[c]];
                    k.sort_unstable();
                    (k[0], [k[1], k[2]])
                }
            };
            let head = 2 * lowest as usize + (others[1] != u32::MAX) as usize;
            let mut i = first_point[head];
            while i != u32::MAX {
                let (key, id, next) = points[i as usize];
                if key == others {
                    return id;
                }
                i = next;
            }
            let id = make(surface);
            points.push((others, id, first_point[head]));
            first_point[head] = (points.len() - 1) as u32;
            id
        };
    let fan = |surface: &mut EmbeddedSurface, drawn_by: &mut Vec<u32>, r: usize, v: &[u32], crack: bool| {
        for k in 1..v.len().saturating_sub(1) {
            surface.triangles.push([v[0], v[k], v[k + 1]]);
            surface.crack.push(crack);
            drawn_by.push(r as u32);
        }
    };
    // What each cut element's pieces draw is kept from earlier splits while its cuts
    // hold (`Domain::drawings`): a body cracking again redraws only where it cracked.
    let mut kept = domain.drawings.lock().unwrap_or_else(|e| e.into_inner());
    let mut ids: Vec<u32> = Vec::new();
    // An uncut element's boundary faces, drawn afresh each time (nothing to keep).
    let mut fresh: Packed = Packed::new();
    for (r, (&e, &mask)) in element_origin.iter().zip(element_piece).enumerate() {
        // The fine surface's clipping draws the cracks (below); a replica holding the
        // whole element (uncut, or a crack stopping inside it) draws only boundary
        // faces.
        if !domain.boundary_drawn || (mask == 0b1111 && domain.boundary[e as usize] == 0) {
            continue;
        }
        let orig = mesh.tets()[e as usize];
        let boundary = domain.boundary[e as usize];
        let signature = signatures[e as usize];
        let drawing: &[u8] = if signature == [UNCUT; 6] {
            fresh.clear();
            draw_piece(&mut fresh, cuts, x, &orig, mask, boundary);
            &fresh
        } else {
            let (s, pieces) = kept.slot(e, mesh.tet_count()).get_or_insert_with(Default::default);
            if *s != signature {
                *s = signature;
                pieces.clear();
            }
            pieces.get_or_draw(mask, |out| draw_piece(out, cuts, x, &orig, mask, boundary))
        };
        // A replica's corner is one vertex wherever its polygons meet it: each is looked
        // up once a replica (a 56K-replica remnant's 282K triangles looked cut points
        // and face centres up 444K times rather than 565K).
        let mut known = [u32::MAX; CORNER_CODES];
        for (crack, corners) in polygons(drawing) {
            ids.clear();
            ids.extend(corners.iter().map(|&c| {
                let slot = &mut known[c as usize];
                if *slot == u32::MAX {
                    *slot = vertex(&mut surface, r, &orig, &signature, corner_of(c));
                }
                *slot
            }));
            fan(&mut surface, &mut drawn_by, r, &ids, crack);
        }
    }
    drop(kept);
    if let Some(fine) = domain.fine.as_ref().filter(|_| !domain.boundary_drawn) {
        // The fine surface clipped at the cracks; its vertices are shared by what they
        // are and the copies of the nodes they lie on, as the crack corners are.
        let mut fine_vertex: HashMap<(GeoKey, [u32; 4]), u32> = HashMap::default();
        // Vertices named by their element (where a fine edge crosses one of its cone
        // planes, a cone edge pierces a fine triangle, its centroid) are met only
        // while that element is clipped, whose polygons come one after another: they
        // are kept apart, in a small table emptied at each element, rather than at
        // random places in the large one (a cache miss each).
        let mut element_vertex: HashMap<(GeoKey, [u32; 4]), u32> = HashMap::default();
        let mut clipping = u32::MAX;
        let mut fine_first: Vec<Option<([u32; 4], u32)>> = vec![None; fine.positions.len()];
        let mut ids: Vec<u32> = Vec::new();
        let mut emit = |r: usize, poly: &[Vtx], crack: bool| {
            let orig = mesh.tets()[element_origin[r] as usize];
            let t = &tets[r];
            if element_origin[r] != clipping {
                clipping = element_origin[r];
                element_vertex.clear();
            }
            ids.clear();
            ids.extend(poly.iter().map(|v| {
                let mut copies = [u32::MAX; 4];
                for k in 0..4 {
                    if v.support & (1 << k) != 0 {
                        copies[k] = t[k];
                    }
                }
                copies.sort_unstable();
                // Most vertices are the fine surface's own, met with one set of
                // copies: look those up by index before hashing the full key.
                if let GeoKey::Fine(f) = v.key
                    && let Some((c, id)) = fine_first[f as usize]
                    && c == copies
                {
                    return id;
                }
                let table = match v.key {
                    GeoKey::ClipEdge(..)
                    | GeoKey::ConeEdge(..)
                    | GeoKey::Passing(..)
                    | GeoKey::Corner(fine_clip::GCorner::Centroid(_)) => &mut element_vertex,
                    _ => &mut fine_vertex,
                };
                let id = *table.entry((v.key, copies)).or_insert_with(|| {
                    surface.vertex_tet.push(r as u32);
                    surface.vertex_bary.push(barycentric(x, &orig, &v.pos, v.support));
                    (surface.vertex_tet.len() - 1) as u32
                });
                if let GeoKey::Fine(f) = v.key
                    && fine_first[f as usize].is_none()
                {
                    fine_first[f as usize] = Some((copies, id));
                }
                id
            }));
            for k in 1..ids.len().saturating_sub(1) {
                surface.triangles.push([ids[0], ids[k], ids[k + 1]]);
                surface.crack.push(crack);
                drawn_by.push(r as u32);
            }
        };
        // Elements the surface misses are inside it (fraction 1) or outside (kept with
        // the mesher's least fraction, 0.5 / 35).
        let solid = |e: usize| mesh.material_fraction(e) >= 0.5;
        fine_clip::clip(
            x,
            mesh.tets(),
            fine,
            cuts,
            element_piece,
            first_replica,
            &solid,
            domain.enclosed.as_deref(),
            &mut domain.clips.lock().unwrap_or_else(|e| e.into_inner()),
            &mut emit,
        );
    }
    let material = |r: u32, copy: u32| {
        let t = &tets[r as usize];
        (0..4).any(|k| t[k] == copy && element_piece[r as usize] & (1 << k) != 0)
    };
    let same_side = |a: u32, b: u32| tets[a as usize].iter().any(|&n| material(a, n) && material(b, n));
    make_manifold(&mut surface, tets, same_side, &drawn_by);
    surface
}

/// What a piece of an element draws, packed (a shattered body keeps tens of
/// thousands): per polygon a byte of its corner count (bit 7 set for crack), then its
/// corners ([`corner_code`]). Most fit inline, so a split reads a cut element's
/// drawings where it reads its entry, in element order (a drawing behind a pointer of
/// its own was a cache miss per cut element, ~20 % of the drawing loop's own time).
type Packed = smallvec::SmallVec<[u8; 48]>;

/// The drawings of one cut element's pieces under one set of cuts: per piece its
/// local nodes (bits), its drawing's length (two bytes, little-endian) and the
/// drawing ([`Packed`]): the polygons the piece draws, its parts of the element's
/// root-boundary faces, then its side of the crack through the element (walls are
/// triangles).
#[derive(Debug, Clone, Default)]
struct PieceDrawings(Packed);

impl PieceDrawings {
    /// Forgets every drawing (the element's cuts changed).
    fn clear(&mut self) {
        self.0.clear();
    }

    /// The drawing of the piece holding local nodes `mask`, drawn by `draw` (which
    /// appends it) if it is not kept yet.
    fn get_or_draw(&mut self, mask: u8, draw: impl FnOnce(&mut Packed)) -> &[u8] {
        let mut at = 0;
        while at < self.0.len() {
            let len = u16::from_le_bytes([self.0[at + 1], self.0[at + 2]]) as usize;
            if self.0[at] == mask {
                return &self.0[at + 3..at + 3 + len];
            }
            at += 3 + len;
        }
        self.0.extend_from_slice(&[mask, 0, 0]);
        draw(&mut self.0);
        let len = u16::try_from(self.0.len() - at - 3).expect("a piece draws fewer than 64K corners");
        self.0[at + 1..at + 3].copy_from_slice(&len.to_le_bytes());
        &self.0[at + 3..]
    }
}

/// The polygons of a [`Packed`] drawing, each as whether it is crack and its corners'
/// codes.
fn polygons(drawing: &[u8]) -> impl Iterator<Item = (bool, &[u8])> {
    let mut rest = drawing;
    std::iter::from_fn(move || {
        let (&head, tail) = rest.split_first()?;
        let (corners, next) = tail.split_at((head & 0x7f) as usize);
        rest = next;
        Some((head & 0x80 != 0, corners))
    })
}

/// A corner of an element as a byte: nodes 0–3, cut points 4 + 4 i + j, face centres
/// 20 + the node off the face, the centroid 24.
fn corner_code(c: super::Corner) -> u8 {
    use super::Corner;
    match c {
        Corner::Node(k) => k as u8,
        Corner::Cut(i, j) => (4 + 4 * i + j) as u8,
        Corner::FaceCenter([a, b, c]) => (20 + 6 - a - b - c) as u8,
        Corner::Centroid => 24,
    }
}

/// How many codes [`corner_code`] gives (0–24).
const CORNER_CODES: usize = 25;

/// The corner of [`corner_code`] `code`.
fn corner_of(code: u8) -> super::Corner {
    use super::Corner;
    match code {
        0..=3 => Corner::Node(code as usize),
        4..=19 => Corner::Cut((code as usize - 4) / 4, (code as usize - 4) % 4),
        20..=23 => {
            let off = code as usize - 20;
            let mut face = [0; 3];
            for (slot, k) in face.iter_mut().zip((0..4).filter(|&k| k != off)) {
                *slot = k;
            }
            Corner::FaceCenter(face)
        }
        _ => Corner::Centroid,
    }
}

/// Appends to `packed` what the piece holding local nodes `mask` of element `orig`
/// (rest positions `x`) draws, its element's root-boundary faces `boundary` (bits),
/// cut by `cuts` ([`Packed`]).
fn draw_piece(packed: &mut Packed, cuts: &EdgeCuts, x: &[Vec3], orig: &[u32; 4], mask: u8, boundary: u8) {
    use super::Corner;
    let mut polygon = |corners: &[Corner], crack: bool| {
        packed.push(corners.len() as u8 | if crack { 0x80 } else { 0 });
        packed.extend(corners.iter().map(|&c| corner_code(c)));
    };
    let piece: Vec<usize> = (0..4).filter(|&k| mask & (1 << k) != 0).collect();
    let planar = cuts.is_planar(orig);
    for (f, face) in TET_FACES.iter().enumerate() {
        if boundary & (1 << f) == 0 {
            continue;
        }
        let regions = if planar {
            vec![cuts.face_corners(orig, face, &piece)]
        } else {
            cuts.face_regions(orig, face)
                .into_iter()
                .filter(|(m, _)| m & mask != 0)
                .map(|(_, p)| p)
                .collect()
        };
        for mut corners in regions {
            // Fan from a crack front's cut point on an edge inside the piece (it lies
            // between two corners on one line), so no triangle is flat; else from a
            // node.
            let front = |c: &Corner| matches!(*c, Corner::Cut(u, v) if mask & (1 << u) != 0 && mask & (1 << v) != 0);
            if let Some(k) = corners
                .iter()
                .position(front)
                .or_else(|| corners.iter().position(|c| matches!(c, Corner::Node(_))))
            {
                corners.rotate_left(k);
            }
            polygon(&corners, false);
        }
    }
    if planar {
        if piece.len() < 4
            && let Some(ring) = cuts.crack_ring(x, orig, piece[0])
        {
            let ring: Vec<Corner> = ring.into_iter().map(|(i, j)| Corner::Cut(i, j)).collect();
            polygon(&ring, true);
        }
    } else if mask != 0b1111 {
        for wall in cuts.walls(orig, mask) {
            polygon(&wall, true);
        }
    }
}

/// An edge without a cut in [`cut_signature`].
const UNCUT: u64 = u64::MAX;

/// The cut parameters on element `t`'s six edges ([`TET_EDGES`]) as bits, each as
/// it is kept (from the edge's lower-numbered node: [`EdgeCuts::stored`]), [`UNCUT`]
/// where an edge has none: what the element's pieces, volumes and drawing depend on.
fn cut_signature(cuts: &EdgeCuts, t: &[u32; 4]) -> [u64; 6] {
    TET_EDGES.map(|(i, j)| cuts.stored(t[i], t[j]).map_or(UNCUT, Real::to_bits))
}

/// [`TET_EDGES`]' index of the edge between local nodes `i` and `j`.
const EDGE_INDEX: [[usize; 4]; 4] = [[6, 0, 1, 2], [0, 6, 3, 4], [1, 3, 6, 5], [2, 4, 5, 6]];

/// The weights of `corner` of element `t` whose cuts are `signature`
/// ([`cut_signature`]): [`EdgeCuts::corner_weights`] to the bit, without looking the
/// cuts up again.
fn signed_corner_weights(t: &[u32; 4], signature: &[u64; 6], corner: super::Corner) -> [Real; 4] {
    super::cuts::corner_weights_with(corner, |i, j| match signature[EDGE_INDEX[i][j]] {
        UNCUT => 0.0,
        bits => super::cuts::from_node(Real::from_bits(bits), t[i], t[j]),
    })
}

/// The barycentric weights of rest position `p` in element `t` (nodes `x`), kept to
/// the local nodes `support` (bits) it lies on.
fn barycentric(x: &[Vec3], t: &[u32; 4], p: &Vec3, support: u8) -> [Real; 4] {
    use crate::sim::mesh::tet_signed_volume;
    let n = t.map(|k| x[k as usize]);
    let v = tet_signed_volume(&n[0], &n[1], &n[2], &n[3]);
    let mut w = [0.0; 4];
    for k in 0..4 {
        if support & (1 << k) != 0 {
            let mut q = n;
            q[k] = *p;
            w[k] = (tet_signed_volume(&q[0], &q[1], &q[2], &q[3]) / v).max(0.0);
        }
    }
    let sum: Real = w.iter().sum();
    if sum > 0.0 {
        w.iter_mut().for_each(|c| *c /= sum);
    } else {
        let k = support.trailing_zeros().min(3) as usize;
        w[k] = 1.0;
    }
    w
}

/// Makes a closed surface whose sheets touch along edges (an edge in four triangles:
/// two coincident crack sides meeting two others) manifold: each use of an edge is
/// paired with an opposite use, preferring one drawn by a replica on the same side of
/// the crack (`same_side` of the two drawing replicas: they share material), and each
/// vertex gets one copy per fan of triangles around it that the pairing connects.
fn make_manifold(
    surface: &mut EmbeddedSurface,
    tets: &[[u32; 4]],
    same_side: impl Fn(u32, u32) -> bool,
    drawn_by: &[u32],
) {
    let tris = &surface.triangles;
    // Half-edges (3 t + k) by their edge {a, b} (lower vertex first) and then direction
    // (bit 31 set for the one from the higher vertex): both ways of an edge are one
    // range, the uses from the lower vertex first, each in triangle order. Bucketed by
    // the lower vertex (a counting sort), then each bucket (a vertex's few edges)
    // sorted by the higher one: the order a sort of all of them by edge would give.
    const BACK: u32 = 1 << 31;
    let half_edges = || {
        tris.iter().enumerate().flat_map(|(t, tri)| {
            (0..3).map(move |k| {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                (a.min(b), a.max(b), (3 * t + k) as u32 | if a > b { BACK } else { 0 })
            })
        })
    };
    let (half, bucket) = crate::sim::bucket_by(surface.vertex_tet.len(), half_edges, |&(low, _, _)| low as usize);
    let mut half: Vec<(u32, u32)> = half.into_iter().map(|(_, high, h)| (high, h)).collect();
    // Corners (3 t + k) joined into fans.
    let mut parent: Vec<u32> = (0..(3 * tris.len()) as u32).collect();
    let mut matched: Vec<(u32, u32)> = Vec::new();
    for low in 0..bucket.len() - 1 {
        let edges = &mut half[bucket[low]..bucket[low + 1]];
        edges.sort_unstable();
        let mut start = 0;
        while start < edges.len() {
            let high = edges[start].0;
            let mut end = start + 1;
            while end < edges.len() && edges[end].0 == high {
                end += 1;
            }
            let group = &edges[start..end];
            start = end;
            let mid = group.partition_point(|&(_, h)| h & BACK == 0);
            let (uses, back) = (&group[..mid], &group[mid..]);
            if high as usize == low || uses.is_empty() || back.is_empty() {
                continue;
            }
            // Nearly every edge is one use each way: paired without the search below.
            let join = |parent: &mut Vec<u32>, h: u32, g: u32| {
                let (t, k, t2, k2) = (h / 3, h % 3, g / 3, g % 3);
                // h runs a → b in t, g runs b → a in t2: a's corners and b's corners meet.
                union(parent, 3 * t + k, 3 * t2 + (k2 + 1) % 3);
                union(parent, 3 * t + (k + 1) % 3, 3 * t2 + k2);
            };
            if uses.len() == 1 && back.len() == 1 {
                let (h, g) = (uses[0].1, back[0].1 & !BACK);
                matched.push((h, g));
                join(&mut parent, h, g);
                continue;
            }
            let back: Vec<u32> = back.iter().map(|&(_, h)| h & !BACK).collect();
            let mut taken = vec![false; back.len()];
            for &(_, h) in uses {
                let t = h / 3;
                let pick = (0..back.len())
                    .find(|&i| {
                        !taken[i]
                            && (back.len() == 1 || same_side(drawn_by[t as usize], drawn_by[(back[i] / 3) as usize]))
                    })
                    .or_else(|| (0..back.len()).find(|&i| !taken[i]));
                let Some(i) = pick else { break };
                taken[i] = true;
                let g = back[i];
                matched.push((h, g));
                join(&mut parent, h, g);
            }
        }
    }
    let mut vertex_of_fan: Vec<u32> = vec![u32::MAX; parent.len()];
    let mut claimed = vec![false; surface.vertex_tet.len()];
    let mut triangles = std::mem::take(&mut surface.triangles);
    for (t, tri) in triangles.iter_mut().enumerate() {
        for k in 0..3 {
            let fan = find(&mut parent, (3 * t + k) as u32);
            let v = tri[k];
            let slot = &mut vertex_of_fan[fan as usize];
            if *slot == u32::MAX {
                *slot = if !claimed[v as usize] {
                    claimed[v as usize] = true;
                    v
                } else {
                    surface.vertex_tet.push(surface.vertex_tet[v as usize]);
                    surface.vertex_bary.push(surface.vertex_bary[v as usize]);
                    (surface.vertex_tet.len() - 1) as u32
                };
            }
            tri[k] = *slot;
        }
    }
    // Two sides of a crack sheet whose rim runs through both ends of an edge are two
    // edges between the same vertices (a flattened sphere's top and bottom chord):
    // every such pair but the first gets a midpoint vertex of its own, so each edge is
    // in exactly two triangles.
    // The pairs by their edge's lower vertex, in order (a counting sort, not a map of
    // every edge): a pair is a repeat if one before it in its vertex's run has the
    // same higher vertex.
    let ends: Vec<(u32, u32)> = matched
        .iter()
        .map(|&(h, _)| {
            let (t, k) = ((h / 3) as usize, (h % 3) as usize);
            let (a, b) = (triangles[t][k], triangles[t][(k + 1) % 3]);
            (a.min(b), a.max(b))
        })
        .collect();
    let (by_low, low_start) = crate::sim::bucket_by(
        surface.vertex_tet.len(),
        || ends.iter().enumerate().map(|(i, &(low, high))| (low, high, i as u32)),
        |&(low, _, _)| low as usize,
    );
    let mut repeats: Vec<u32> = Vec::new();
    for run in low_start.windows(2) {
        let run = &by_low[run[0]..run[1]];
        for (n, &(_, high, i)) in run.iter().enumerate() {
            if run[..n].iter().any(|&(_, h, _)| h == high) {
                repeats.push(i);
            }
        }
    }
    repeats.sort_unstable();
    // Midpoints per (triangle, local edge); a triangle with several split edges is
    // re-fanned once, below.
    let mut mid: HashMap<(u32, u8), u32> = HashMap::default();
    for (h, g) in repeats.into_iter().map(|i| matched[i as usize]) {
        let (t, k) = ((h / 3) as usize, (h % 3) as usize);
        let (a, b) = (triangles[t][k], triangles[t][(k + 1) % 3]);
        let r = drawn_by[t] as usize;
        let (Some(wa), Some(wb)) = (
            weights_in(surface, tets, a as usize, r),
            weights_in(surface, tets, b as usize, r),
        ) else {
            continue;
        };
        surface.vertex_tet.push(r as u32);
        surface.vertex_bary.push(std::array::from_fn(|i| 0.5 * (wa[i] + wb[i])));
        let m = (surface.vertex_tet.len() - 1) as u32;
        mid.insert((t as u32, k as u8), m);
        mid.insert((g / 3, (g % 3) as u8), m);
    }
    let mut split: Vec<u32> = mid.keys().map(|&(t, _)| t).collect();
    split.sort_unstable();
    split.dedup();
    for t in split {
        // The triangle's corners with the midpoints of its split edges, fanned from a
        // midpoint so no triangle is flat.
        let tri = triangles[t as usize];
        let mut poly = Vec::with_capacity(6);
        for k in 0..3u8 {
            poly.push(tri[k as usize]);
            if let Some(&m) = mid.get(&(t, k)) {
                poly.push(m);
            }
        }
        let start = (0..poly.len()).find(|&i| !tri.contains(&poly[i])).unwrap_or(0);
        poly.rotate_left(start);
        let crack = surface.is_crack(t as usize);
        for i in 1..poly.len() - 1 {
            let piece = [poly[0], poly[i], poly[i + 1]];
            if i == 1 {
                triangles[t as usize] = piece;
            } else {
                triangles.push(piece);
                if !surface.crack.is_empty() {
                    surface.crack.push(crack);
                }
            }
        }
    }
    surface.triangles = triangles;
}

/// The barycentric weights of surface vertex `v` in replica `r` (whose node copies
/// must include those `v` is weighted on), if it can be expressed there.
fn weights_in(surface: &EmbeddedSurface, tets: &[[u32; 4]], v: usize, r: usize) -> Option<[Real; 4]> {
    let (home, w) = (surface.vertex_tet[v] as usize, surface.vertex_bary[v]);
    let mut out = [0.0; 4];
    for k in 0..4 {
        if w[k] != 0.0 {
            let j = tets[r].iter().position(|&n| n == tets[home][k])?;
            out[j] += w[k];
        }
    }
    Some(out)
}
