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

use std::collections::HashMap;

use super::EdgeCuts;
use crate::sim::{MeshError, Real, TetMesh, Vec3};

/// Why a mesh could not be split.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SplitError {
    /// An element's cuts leave more than two pieces (it was cut twice); not handled yet.
    #[error("element {element} is cut into {pieces} pieces; only two are supported so far")]
    TooManyPieces { element: usize, pieces: usize },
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
    /// Elements of `mesh` grouped into fragments (connected through shared nodes).
    pub fragments: Vec<Vec<u32>>,
}

impl SplitMesh {
    /// The mesh of one fragment on its own, with the original node of each of its
    /// nodes.
    pub fn fragment_mesh(&self, fragment: usize) -> Result<(TetMesh, Vec<u32>), MeshError> {
        let mut local = HashMap::new();
        let mut nodes = Vec::new();
        let mut origin = Vec::new();
        let mut tets = Vec::new();
        let mut fraction = Vec::new();
        for &e in &self.fragments[fragment] {
            let t = self.mesh.tets()[e as usize];
            tets.push(t.map(|n| {
                *local.entry(n).or_insert_with(|| {
                    nodes.push(self.mesh.nodes()[n as usize]);
                    origin.push(self.node_origin[n as usize]);
                    (nodes.len() - 1) as u32
                })
            }));
            fraction.push(self.mesh.material_fraction(e as usize));
        }
        Ok((TetMesh::fractured(nodes, tets, fraction)?, origin))
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        parent[i as usize] = parent[parent[i as usize] as usize];
        i = parent[i as usize];
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}

/// Splits `mesh` along `cuts` (see the module docs).
pub fn split(mesh: &TetMesh, cuts: &EdgeCuts) -> Result<SplitMesh, SplitError> {
    let x = mesh.nodes();
    // 1. Replicas: (element, local nodes of its piece, material fraction).
    let mut replicas: Vec<(usize, Vec<usize>, Real)> = Vec::with_capacity(mesh.tet_count());
    let mut first_replica = Vec::with_capacity(mesh.tet_count() + 1);
    for (e, t) in mesh.tets().iter().enumerate() {
        first_replica.push(replicas.len());
        let pieces = cuts.pieces(t);
        let base = mesh.material_fraction(e);
        match pieces.len() {
            1 => replicas.push((e, pieces[0].clone(), base)),
            2 => {
                let vols = cuts
                    .piece_volumes(x, t)
                    .ok_or(SplitError::TooManyPieces { element: e, pieces: 2 })?;
                let v = mesh.tet_volume(e);
                for (piece, vol) in pieces.into_iter().zip(vols) {
                    if vol <= 0.0 {
                        return Err(SplitError::EmptyPiece { element: e });
                    }
                    replicas.push((e, piece, base * vol / v));
                }
            }
            n => return Err(SplitError::TooManyPieces { element: e, pieces: n }),
        }
    }
    first_replica.push(replicas.len());
    // 2. Glue replicas across shared faces where their material meets.
    let mut parent: Vec<u32> = (0..(4 * replicas.len()) as u32).collect();
    let mut faces: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
    for (e, t) in mesh.tets().iter().enumerate() {
        for skip in 0..4 {
            let mut f: Vec<u32> = (0..4).filter(|&i| i != skip).map(|i| t[i]).collect();
            f.sort_unstable();
            faces.entry([f[0], f[1], f[2]]).or_default().push(e);
        }
    }
    let slot = |e: usize, node: u32| {
        mesh.tets()[e]
            .iter()
            .position(|&n| n == node)
            .expect("face node in element")
    };
    for (face, elems) in &faces {
        if elems.len() != 2 {
            continue;
        }
        let (e1, e2) = (elems[0], elems[1]);
        for r1 in first_replica[e1]..first_replica[e1 + 1] {
            for r2 in first_replica[e2]..first_replica[e2 + 1] {
                let holds = |r: usize, e: usize, n: u32| replicas[r].1.contains(&slot(e, n));
                if face.iter().any(|&n| holds(r1, e1, n) && holds(r2, e2, n)) {
                    for &n in face {
                        union(
                            &mut parent,
                            (4 * r1 + slot(e1, n)) as u32,
                            (4 * r2 + slot(e2, n)) as u32,
                        );
                    }
                }
            }
        }
    }
    // Within one replica, the four corners are distinct copies (never glued to each
    // other); across replicas of one element, corners of a node are glued only by the
    // face rule above.
    // 3. Node copies: one per union-find set.
    let mut copy_of_set: HashMap<u32, u32> = HashMap::new();
    let mut node_origin = Vec::new();
    let mut tets: Vec<[u32; 4]> = Vec::with_capacity(replicas.len());
    for (r, (e, _, _)) in replicas.iter().enumerate() {
        let t = mesh.tets()[*e];
        let mut out = [0u32; 4];
        for k in 0..4 {
            let root = find(&mut parent, (4 * r + k) as u32);
            out[k] = *copy_of_set.entry(root).or_insert_with(|| {
                node_origin.push(t[k]);
                (node_origin.len() - 1) as u32
            });
        }
        tets.push(out);
    }
    // 4. Replicas of one element with identical copies are one piece of material after
    //    all (the crack stops inside it): merge them.
    let mut merged_tets = Vec::with_capacity(tets.len());
    let mut fraction = Vec::with_capacity(tets.len());
    let mut element_origin = Vec::with_capacity(tets.len());
    let mut element_piece = Vec::with_capacity(tets.len());
    for e in 0..mesh.tet_count() {
        let mut here: Vec<([u32; 4], Real, u8)> = Vec::new();
        for r in first_replica[e]..first_replica[e + 1] {
            let mask = replicas[r].1.iter().fold(0u8, |m, &k| m | (1 << k));
            match here.iter_mut().find(|(t, _, _)| *t == tets[r]) {
                Some((_, f, m)) => {
                    *f += replicas[r].2;
                    *m |= mask;
                }
                None => here.push((tets[r], replicas[r].2, mask)),
            }
        }
        for (t, f, m) in here {
            merged_tets.push(t);
            fraction.push(f.min(1.0));
            element_origin.push(e as u32);
            element_piece.push(m);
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
    let mut groups: HashMap<u32, Vec<u32>> = HashMap::new();
    for e in 0..merged_tets.len() as u32 {
        groups.entry(find(&mut comp, e)).or_default().push(e);
    }
    let mut fragments: Vec<Vec<u32>> = groups.into_values().collect();
    fragments.sort_by_key(|f| f[0]);
    let mesh = TetMesh::fractured(nodes, merged_tets, fraction)?;
    Ok(SplitMesh {
        mesh,
        node_origin: kept_origin,
        element_origin,
        element_piece,
        fragments,
    })
}
