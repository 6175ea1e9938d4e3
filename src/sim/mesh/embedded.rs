//! The drawn surface, embedded in the tetrahedra by barycentric coordinates.

use super::tet_mesh::MeshError;
use crate::sim::{Real, Vec3};

/// A triangle surface whose vertices ride on the tetrahedra: vertex `v` sits at
/// `Σ_k bary[v][k] · node[tets[tet[v]][k]]`, so it follows the deformation exactly as
/// the material around it does. The surface can be finer than the simulation mesh.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EmbeddedSurface {
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// The element that holds each vertex.
    pub vertex_tet: Vec<u32>,
    /// Barycentric coordinates of each vertex in its element (they sum to 1).
    pub vertex_bary: Vec<[Real; 4]>,
    /// Per triangle, whether it is a crack face (to be drawn with the material's
    /// interior) rather than part of the original surface; empty when none is.
    pub crack: Vec<bool>,
}

impl EmbeddedSurface {
    /// The boundary of a tetrahedral mesh as an embedded surface: one vertex per
    /// boundary node, placed on that node of an element that holds it.
    pub(crate) fn from_boundary(tets: &[[u32; 4]], boundary: &[[u32; 3]]) -> Self {
        let mut vertex_of_node: std::collections::HashMap<u32, u32> = Default::default();
        let mut surface = EmbeddedSurface::default();
        for f in boundary {
            surface.triangles.push(f.map(|n| {
                *vertex_of_node.entry(n).or_insert_with(|| {
                    surface.vertex_tet.push(u32::MAX);
                    surface.vertex_bary.push([0.0; 4]);
                    (surface.vertex_tet.len() - 1) as u32
                })
            }));
        }
        for (e, t) in tets.iter().enumerate() {
            for (k, n) in t.iter().enumerate() {
                if let Some(&v) = vertex_of_node.get(n) {
                    let v = v as usize;
                    if surface.vertex_tet[v] == u32::MAX {
                        surface.vertex_tet[v] = e as u32;
                        surface.vertex_bary[v][k] = 1.0;
                    }
                }
            }
        }
        surface
    }

    /// Whether triangle `t` is a crack face (see [`EmbeddedSurface::crack`]).
    pub fn is_crack(&self, t: usize) -> bool {
        self.crack.get(t).copied().unwrap_or(false)
    }

    /// Number of surface vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_tet.len()
    }

    /// The volume the surface encloses for vertex positions `points` (m³), if it is
    /// closed and consistently oriented: every edge in exactly two triangles, once in
    /// each direction. Outward-oriented surfaces enclose a positive volume.
    pub fn enclosed_volume(&self, points: &[Vec3]) -> Result<Real, OpenEdge> {
        let mut directed: std::collections::HashMap<(u32, u32), u32> =
            std::collections::HashMap::with_capacity(3 * self.triangles.len());
        for t in &self.triangles {
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let (forward, backward) = (directed[&(a, b)], directed.get(&(b, a)).copied().unwrap_or(0));
                if forward != 1 || backward != 1 {
                    return Err(OpenEdge {
                        a,
                        b,
                        forward,
                        backward,
                    });
                }
            }
        }
        // About the centroid, so a surface far from the origin loses no digits.
        let c: Vec3 = points.iter().sum::<Vec3>() / points.len().max(1) as Real;
        Ok(self
            .triangles
            .iter()
            .map(|t| {
                let [a, b, d] = t.map(|i| points[i as usize] - c);
                a.dot(&b.cross(&d)) / 6.0
            })
            .sum())
    }

    /// Positions of the surface vertices given the element node positions `nodes`.
    pub fn positions(&self, tets: &[[u32; 4]], nodes: &[Vec3]) -> Vec<Vec3> {
        self.vertex_tet
            .iter()
            .zip(&self.vertex_bary)
            .map(|(&e, w)| {
                let t = tets[e as usize];
                (0..4).map(|k| nodes[t[k] as usize] * w[k]).sum()
            })
            .collect()
    }

    pub(crate) fn validate(&self, tet_count: usize) -> Result<(), MeshError> {
        if self.vertex_tet.len() != self.vertex_bary.len() {
            return Err(MeshError::BadEmbedding {
                vertex: self.vertex_tet.len().min(self.vertex_bary.len()),
                reason: "vertex_tet and vertex_bary differ in length",
            });
        }
        for (v, (&e, w)) in self.vertex_tet.iter().zip(&self.vertex_bary).enumerate() {
            if e as usize >= tet_count {
                return Err(MeshError::BadEmbedding {
                    vertex: v,
                    reason: "element index out of range",
                });
            }
            let sum: Real = w.iter().sum();
            if !w.iter().all(|x| x.is_finite()) || (sum - 1.0).abs() > 1e-9 {
                return Err(MeshError::BadEmbedding {
                    vertex: v,
                    reason: "barycentric coordinates do not sum to 1",
                });
            }
        }
        if !self.crack.is_empty() && self.crack.len() != self.triangles.len() {
            return Err(MeshError::BadEmbedding {
                vertex: 0,
                reason: "crack flags and triangles differ in length",
            });
        }
        for t in &self.triangles {
            if let Some(&i) = t.iter().find(|&&i| i as usize >= self.vertex_tet.len()) {
                return Err(MeshError::BadEmbedding {
                    vertex: i as usize,
                    reason: "triangle refers to a missing vertex",
                });
            }
        }
        Ok(())
    }
}

/// An edge of a surface that is not in exactly two triangles, once each way (the
/// surface has a hole, a fold or a flipped triangle there).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("surface edge {a}–{b} is used {forward} times forward and {backward} back (closed: 1 and 1)")]
pub struct OpenEdge {
    /// First vertex.
    pub a: u32,
    /// Second vertex.
    pub b: u32,
    /// Triangles using the edge from `a` to `b`.
    pub forward: u32,
    /// Triangles using it from `b` to `a`.
    pub backward: u32,
}
