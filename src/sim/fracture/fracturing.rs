//! Fracture during simulation: after each step, the criterion picks overstressed
//! elements, the crack is cut through them, the mesh is split by the virtual node
//! algorithm, and the body continues on the split mesh with its state carried over.
//!
//! The cuts live on the *original* mesh; every split starts from it, so topology never
//! drifts. Each node copy of the new split takes the position and velocity of the
//! copy that held the same material before (pieces only ever get smaller).

use super::{CrackCriterion, EdgeCuts, SplitError, SplitMesh, StressField, TET_EDGES, split};
use crate::sim::{Body, BodyError, Real, TetMesh};

/// Why fracture could not proceed. The body is left as it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FractureError {
    /// The split failed.
    #[error(transparent)]
    Split(#[from] SplitError),
    /// The split mesh could not become a body.
    #[error(transparent)]
    Body(#[from] BodyError),
}

/// What one fracture step did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FractureEvents {
    /// Original elements newly cut this step.
    pub cracked_elements: Vec<usize>,
    /// Whether the mesh topology changed (a crack opened, the body was rebuilt).
    pub topology_changed: bool,
    /// Fragments after the step.
    pub fragments: usize,
}

/// The fracture state of one body.
pub struct Fracturing {
    original: TetMesh,
    /// The original elements around each original node.
    node_elements: Vec<Vec<u32>>,
    cuts: EdgeCuts,
    criterion: CrackCriterion,
    current: Option<SplitMesh>,
    field: StressField,
}

impl Fracturing {
    /// Fracture for `body`, whose current mesh is taken as the original.
    pub fn new(body: &Body, criterion: CrackCriterion) -> Self {
        let mut node_elements = vec![Vec::new(); body.node_count()];
        for (e, t) in body.mesh().tets().iter().enumerate() {
            for &n in t {
                node_elements[n as usize].push(e as u32);
            }
        }
        Self {
            node_elements,
            original: body.mesh().clone(),
            cuts: EdgeCuts::default(),
            criterion,
            current: None,
            field: StressField::new(body, criterion),
        }
    }

    /// The cracks so far, on the original mesh's edges.
    pub fn cuts(&self) -> &EdgeCuts {
        &self.cuts
    }

    /// The current split (`None` before the first crack opened).
    pub fn split(&self) -> Option<&SplitMesh> {
        self.current.as_ref()
    }

    /// Number of fragments.
    pub fn fragment_count(&self) -> usize {
        self.current.as_ref().map_or(1, |s| s.fragments.len())
    }

    /// Cracks the overstressed elements of `body` and, if a crack opened, rebuilds
    /// `body` on the split mesh with its state, material, settings and pins.
    pub fn step(&mut self, body: &mut Body) -> Result<FractureEvents, FractureError> {
        let (cuts, original, current) = (&self.cuts, &self.original, &self.current);
        let candidates = self.field.update_where(body, |e| {
            let e = current.as_ref().map_or(e, |s| s.element_origin[e] as usize);
            cuts.pieces(&original.tets()[e]).len() == 1
        });
        let mut events = FractureEvents {
            fragments: self.fragment_count(),
            ..Default::default()
        };
        if candidates.is_empty() {
            return Ok(events);
        }
        let mut cuts = self.cuts.clone();
        for c in &candidates {
            let e = self
                .current
                .as_ref()
                .map_or(c.element, |s| s.element_origin[c.element] as usize);
            let mark = cuts.mark();
            if !self.cut_with_ring(&mut cuts, e, &c.normal) {
                cuts.rollback(mark);
                continue;
            }
            events.cracked_elements.push(e);
        }
        if events.cracked_elements.is_empty() {
            return Ok(events);
        }
        let next = split(&self.original, &cuts)?;
        let before = (body.node_count(), body.mesh().tet_count());
        if (next.mesh.node_count(), next.mesh.tet_count()) == before {
            // A crack front inside the material: cut points recorded, nothing opened.
            self.cuts = cuts;
            return Ok(events);
        }
        let old_copy = self.old_copies(&next);
        let mut rebuilt = Body::new(next.mesh.clone(), *body.material(), *body.settings())?;
        let (p, v) = (body.positions_flat(), body.velocities_flat());
        let at = |flat: &[Real], i: usize| crate::sim::Vec3::new(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]);
        rebuilt.set_positions(|i, _| at(p, old_copy[i] as usize));
        rebuilt.set_velocities(|i, _| at(v, old_copy[i] as usize));
        rebuilt.pin_nodes((0..rebuilt.node_count() as u32).filter(|&i| body.is_pinned(old_copy[i as usize] as usize)));
        rebuilt.set_time(body.time());
        self.field = StressField::new(&rebuilt, self.criterion);
        *body = rebuilt;
        self.cuts = cuts;
        events.topology_changed = true;
        events.fragments = next.fragments.len();
        self.current = Some(next);
        Ok(events)
    }

    /// Cuts element `e` and then, with the same normal, every unsplit element around
    /// the edges this cut: a plane through an edge's interior crosses every element
    /// around it, and any of them left whole would hold the crack closed beside it
    /// rather than at its front. Returns false (the caller rolls the cuts back) if an
    /// element would be left in more than two pieces (a second crack through it, not
    /// handled yet) or nothing was cut.
    fn cut_with_ring(&self, cuts: &mut EdgeCuts, e: usize, normal: &crate::sim::Vec3) -> bool {
        let x = self.original.nodes();
        let tets = self.original.tets();
        let old: Vec<bool> = TET_EDGES
            .map(|(i, j)| cuts.get(tets[e][i], tets[e][j]).is_some())
            .to_vec();
        if cuts.cut_element(x, &tets[e], normal) == 0 {
            return false;
        }
        let mut touched: Vec<u32> = vec![e as u32];
        for (k, &(i, j)) in TET_EDGES.iter().enumerate() {
            let (a, b) = (tets[e][i], tets[e][j]);
            if old[k] || cuts.get(a, b).is_none() {
                continue;
            }
            for &f in &self.node_elements[a as usize] {
                if tets[f as usize].contains(&b) && f as usize != e && cuts.pieces(&tets[f as usize]).len() == 1 {
                    cuts.cut_element(x, &tets[f as usize], normal);
                    touched.push(f);
                }
            }
        }
        touched.iter().all(|&f| {
            tets[f as usize]
                .iter()
                .flat_map(|&n| self.node_elements[n as usize].iter())
                .all(|&g| cuts.pieces(&tets[g as usize]).len() <= 2)
        })
    }

    /// For each node of `next`, the node of the current body holding the same material.
    fn old_copies(&self, next: &SplitMesh) -> Vec<u32> {
        let mut old = vec![0u32; next.mesh.node_count()];
        for (r, t) in next.mesh.tets().iter().enumerate() {
            let e = next.element_origin[r] as usize;
            let own = next.element_piece[r].trailing_zeros() as usize; // a material node of the new piece
            let previous = match &self.current {
                None => self.original.tets()[e],
                Some(cur) => {
                    // The old replica of e whose piece holds that node.
                    let k = cur
                        .replica_holding(e, own)
                        .expect("pieces only get smaller, so an old replica holds the new piece");
                    cur.mesh.tets()[k]
                }
            };
            for k in 0..4 {
                old[t[k] as usize] = previous[k];
            }
        }
        old
    }
}
