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

    /// Number of surface vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_tet.len()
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
