//! Fracture during simulation: after each step, the criterion picks overstressed
//! elements, the crack is cut through them, the mesh is split by the virtual node
//! algorithm, and the body continues on the split mesh with its state carried over.
//! When the material comes apart, each fragment becomes a body of its own — its own
//! mesh, factorisation, state and fracture — and the body keeps the largest.
//!
//! The cuts live on the body's [`Domain`] (its rest mesh before it broke, or the part
//! of it a fragment covers); every split starts from it, so topology never drifts.
//! Each node copy of a new split takes the position and velocity of the copy that held
//! the same material before (pieces only ever get smaller).

use super::virtual_nodes::{Early, Meanwhile, split_domain_with};
use super::{
    CrackCriterion, Domain, EdgeCuts, SplitError, SplitMesh, StrengthSpread, StressField, TET_EDGES, split_domain,
};
use crate::sim::{Body, BodyError, Real, TetMesh, Vec3};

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
    /// Elements newly cut this step, as elements of the root mesh (the body's mesh
    /// before it first broke).
    pub cracked_elements: Vec<usize>,
    /// Area of the crack surface added this step (rest shape, one side), m².
    pub crack_area: Real,
    /// Whether the mesh topology changed (a crack opened, the body was rebuilt).
    pub topology_changed: bool,
    /// Fragments that broke off this step, waiting in [`Fracturing::take_fragments`].
    pub broken_off: usize,
    /// Of this step's fracture time, the seconds spent building the new bodies
    /// (element matrices and assembly; their factorisation happens in their next
    /// step, but for a large body left in one piece, and for the largest fragment of
    /// a large body that came apart, whose solvers are prepared here — ordering,
    /// symbolic analysis and, for the linear model, the factor for the last step's
    /// Δt — while the split's surface is drawn on another thread: these seconds
    /// overlap the drawing's).
    pub rebuild_seconds: Real,
    /// Of this step's fracture time, the seconds spent finding the overstressed
    /// elements (stresses, smoothing, principal stresses; every step, whether
    /// anything cracks or not). The rest, after `rebuild_seconds`, is the topology
    /// update (cuts, splits, carrying the state over).
    pub criterion_seconds: Real,
    /// Of the topology update, the seconds spent drawing the split's surface: the
    /// crack faces and the original surface clipped at the cracks, made manifold
    /// ([`SplitMesh::surface_seconds`]). For a large body these run on another thread
    /// beside the rebuild, and overlap `rebuild_seconds`.
    pub surface_seconds: Real,
}

/// A piece of material that broke off a body: a body of its own, with its fracture.
pub struct Fragment {
    /// The fragment's body, carrying the positions, velocities, pins and time of the
    /// material it holds.
    pub body: Body,
    /// Its fracture state, for it to break further.
    pub fracture: Fracturing,
}

/// The fracture state of one body.
pub struct Fracturing {
    domain: Domain,
    /// The domain's elements around each of its nodes.
    node_elements: Vec<Vec<u32>>,
    cuts: EdgeCuts,
    criterion: CrackCriterion,
    current: Option<SplitMesh>,
    field: StressField,
    broken_off: Vec<Fragment>,
    /// Whether any element may crack again ([`Fracturing::can_crack`]).
    may_crack: bool,
}

/// Whether an element holding the piece `piece` (its local nodes as bits) of a domain
/// element this body owns `owned` of (bits) may crack again: a whole element, or a
/// piece of two nodes or more of an element owned whole (see [`Fracturing::step`]).
fn may_crack_again(piece: u8, owned: u8) -> bool {
    piece == 0b1111 || (piece.count_ones() >= 2 && owned == 0b1111)
}

/// Whether any element of `split` (of `domain`) may crack again.
fn any_may_crack(split: &SplitMesh, domain: &Domain) -> bool {
    split
        .element_piece
        .iter()
        .zip(&split.element_origin)
        .any(|(&piece, &e)| may_crack_again(piece, domain.owned(e as usize)))
}

impl Fracturing {
    /// Fracture for `body`, whose current mesh is taken as the original.
    pub fn new(body: &Body, criterion: CrackCriterion) -> Self {
        let domain = Domain::new(body.mesh().clone());
        Self {
            node_elements: domain.node_elements(),
            domain,
            cuts: EdgeCuts::default(),
            criterion,
            current: None,
            field: StressField::new(body, criterion),
            broken_off: Vec::new(),
            may_crack: true,
        }
    }

    /// Whether the body may crack again: false once every element is a piece of one
    /// node or a piece of an element shared with another fragment (a small fragment
    /// cut out of cracked elements), none of which the criterion takes. Such a body
    /// never changes topology again, and its criterion is not run (after 100 steps of
    /// the 100K explode, 3,743 of its 3,834 bodies, with 119K of its 289K elements).
    pub fn can_crack(&self) -> bool {
        self.may_crack
    }

    /// The rest mesh and the material of it this body owns, which the cuts refer to.
    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// The cracks so far, on the domain mesh's edges.
    pub fn cuts(&self) -> &EdgeCuts {
        &self.cuts
    }

    /// The criterion's state: strengths and, with temporal smoothing, each element's
    /// time-averaged stress (carried over to the new elements at a topology change;
    /// not updated while the body cannot crack, [`Fracturing::can_crack`]).
    pub fn field(&self) -> &StressField {
        &self.field
    }

    /// The current split (`None` before the first crack opened).
    pub fn split(&self) -> Option<&SplitMesh> {
        self.current.as_ref()
    }

    /// Number of pieces the body's material is in (1 once fragments are taken off).
    pub fn fragment_count(&self) -> usize {
        self.current.as_ref().map_or(1, |s| s.fragments.len())
    }

    /// For each node of the body, the node of the root mesh it is a copy of.
    pub fn root_nodes(&self) -> Vec<u32> {
        let roots = self.domain.root_nodes();
        match &self.current {
            None => roots.to_vec(),
            Some(s) => s.node_origin.iter().map(|&n| roots[n as usize]).collect(),
        }
    }

    /// For each element of the body, the element of the root mesh it replicates.
    pub fn root_elements(&self) -> Vec<u32> {
        let roots = self.domain.root_elements();
        match &self.current {
            None => roots.to_vec(),
            Some(s) => s.element_origin.iter().map(|&e| roots[e as usize]).collect(),
        }
    }

    /// Takes the fragments that broke off the body since the last call.
    pub fn take_fragments(&mut self) -> Vec<Fragment> {
        std::mem::take(&mut self.broken_off)
    }

    /// Cracks the overstressed elements of `body` and, if a crack opened, rebuilds
    /// `body` on the split mesh with its state, material, settings and pins. If the
    /// material came apart, `body` keeps the largest fragment (by volume) and the
    /// others wait in [`Fracturing::take_fragments`].
    pub fn step(&mut self, body: &mut Body) -> Result<FractureEvents, FractureError> {
        if !self.may_crack {
            return Ok(FractureEvents::default());
        }
        let current = &self.current;
        let started = std::time::Instant::now();
        // An element is a candidate while its piece of material (the whole element, or
        // a replica's piece) has two nodes or more: a piece can crack again. A piece
        // is bounded by the crack that made it, which carries no traction, so only the
        // stress along that crack is the piece's own: what pulls across it comes from
        // its replica's void part (virtual nodes) being pulled about, and would carve
        // slivers off the crack face. The crack's plane is the one through the piece's
        // cut points as they are now. A piece of an element shared with another
        // fragment is not a candidate either: that element's material is fixed in shape
        // (see `reshapes_shared`), and a crack through the piece reshapes it. (On the
        // 100K explode every one of 594,802 such tries was undone, and they took most
        // of the per-step slots from elements that could crack.)
        let piece_of = |r: usize| current.as_ref().map_or(0b1111, |s| s.element_piece[r]);
        let (tets, domain_tets) = (body.mesh().tets(), self.domain.mesh().tets());
        let (cuts, domain) = (&self.cuts, &self.domain);
        let candidates = self.field.update_where(body, |r, sigma| match (piece_of(r), current) {
            (0b1111, _) | (_, None) => Some(*sigma),
            (piece, Some(split)) if !may_crack_again(piece, domain.owned(split.element_origin[r] as usize)) => None,
            (piece, Some(split)) => {
                let (t, orig) = (tets[r], domain_tets[split.element_origin[r] as usize]);
                let inside = |k: usize| piece & (1 << k) != 0;
                let p = |k: usize| body.position(t[k] as usize);
                // A piece's boundary crosses at most four edges.
                let (mut points, mut n) = ([Vec3::zeros(); 4], 0);
                for &(i, j) in TET_EDGES.iter().filter(|&&(i, j)| inside(i) != inside(j)) {
                    if let Some(c) = cuts.get(orig[i], orig[j]).filter(|_| n < 4) {
                        points[n] = p(i) + (p(j) - p(i)) * c;
                        n += 1;
                    }
                }
                let m = plane_normal(&points[..n])?;
                let project = crate::sim::Mat3::identity() - m * m.transpose();
                Some(project * sigma * project)
            }
        });
        let mut events = FractureEvents {
            criterion_seconds: started.elapsed().as_secs_f64(),
            ..Default::default()
        };
        if candidates.is_empty() {
            return Ok(events);
        }
        let mut cuts = self.cuts.clone();
        let mut cracked = Vec::new();
        for c in &candidates {
            let e = self
                .current
                .as_ref()
                .map_or(c.element, |s| s.element_origin[c.element] as usize);
            let mark = cuts.mark();
            let piece = piece_of(c.element);
            if !self.cut_with_ring(&mut cuts, e, piece, &c.normal) || self.reshapes_shared(&cuts, mark) {
                cuts.rollback(mark);
                continue;
            }
            cracked.push(e);
        }
        if cracked.is_empty() {
            return Ok(events);
        }
        let x = self.domain.mesh().nodes();
        let tets = self.domain.mesh().tets();
        events.crack_area = cracked
            .iter()
            .filter_map(|&e| cuts.crack_triangles(x, &tets[e], 0))
            .flatten()
            .map(|t| 0.5 * (t[1] - t[0]).cross(&(t[2] - t[0])).norm())
            .sum();
        events.cracked_elements = cracked
            .iter()
            .map(|&e| self.domain.root_elements()[e] as usize)
            .collect();
        let before = (body.node_count(), body.mesh().tet_count());
        let d_max = body.material().fracture_stress;
        let large = self.domain.mesh().tet_count() >= PARALLEL_REBUILD;
        // A large body that holds together is rebuilt (assembled, its solver
        // prepared: ordering, symbolic analysis and, for the linear model, the factor
        // for the last step's Δt) while the split's surface is drawn on another
        // thread, which then makes its stress field (the drawing is the shorter: on
        // the 100K explode's remnants ~85 ms against ~130); it gets the surface after.
        let (parent, this) = (&*body, &*self);
        let opened = |next: &SplitMesh| (next.mesh.node_count(), next.mesh.tet_count()) != before;
        let rebuild = |next: &SplitMesh| {
            opened(next).then(|| {
                let (old_replica, old_copy) = this.old_maps(next);
                let t = std::time::Instant::now();
                let rebuilt = carry_over_prepared(parent, next.mesh.clone(), |i| old_copy[i] as usize);
                (rebuilt, (old_replica, old_copy), t.elapsed().as_secs_f64())
            })
        };
        let field = |next: &SplitMesh| opened(next).then(|| keyed_field(next, d_max, this.criterion, &this.domain));
        // A large body that comes apart keeps its largest fragment, which is built the
        // same way (assembled, its solver prepared) and given its stress field while
        // the split's surface is drawn, on its elements alone: with no surface, which
        // it gets after (the surface is the only part of its split the drawing makes).
        // The other fragments, smaller, are built after the drawing.
        let apart = |next: &SplitMesh| {
            let (old_replica, old_copy) = this.old_maps(next);
            let volumes: Vec<Real> = (0..next.fragments.len()).map(|f| next.fragment_volume(f)).collect();
            let kept = largest(&volumes);
            let mut seconds = 0.0;
            let body = next.fragment_elements(kept).ok().map(|(mesh, copies)| {
                let elements = next.fragments[kept].iter().map(|&r| next.element_origin[r as usize]);
                let strength = strengths_of(elements, d_max, this.criterion, &this.domain);
                let (body, field) = join_if(
                    mesh.tet_count() >= PARALLEL_REBUILD,
                    || {
                        timed(&mut seconds, || {
                            carry_over_prepared(parent, mesh.clone(), |i| old_copy[copies[i] as usize] as usize)
                        })
                    },
                    || StressField::with_strengths(&mesh, this.criterion, strength),
                );
                EarlyFragment {
                    fragment: kept,
                    body,
                    field,
                    copies,
                }
            });
            ((old_replica, old_copy), body, seconds)
        };
        let meanwhile = Meanwhile {
            beside: rebuild,
            after: field,
            apart,
        };
        let (next, early) = split_domain_with(&self.domain, &cuts, large.then_some(meanwhile))?;
        if !opened(&next) {
            // A crack front inside the material: cut points recorded, nothing opened.
            self.cuts = cuts;
            return Ok(events);
        }
        events.topology_changed = true;
        events.surface_seconds = next.surface_seconds;
        // Each replica and node of `next` and the current body's one holding its
        // material: the state is carried over by them, and with temporal smoothing
        // each new replica carries the average of the old one.
        let (early, mut kept_early, (old_replica, old_copy)) = match early {
            Some(Early::Whole(Some((rebuilt, olds, seconds)), Some(field))) => {
                events.rebuild_seconds += seconds;
                (Some((rebuilt, field)), None, olds)
            }
            Some(Early::Apart((olds, kept, seconds))) => {
                events.rebuild_seconds += seconds;
                (None, kept, olds)
            }
            _ => (None, None, self.old_maps(&next)),
        };
        if next.fragments.len() == 1 {
            let (rebuilt, mut field) = match early {
                Some((rebuilt, field)) => (with_surface(rebuilt, &next)?, field),
                None => {
                    let (rebuilt, field) = join_if(
                        large,
                        || {
                            timed(&mut events.rebuild_seconds, || {
                                carry_over(body, next.mesh.clone(), |i| old_copy[i] as usize)
                            })
                        },
                        || keyed_field(&next, d_max, self.criterion, &self.domain),
                    );
                    (rebuilt?, field)
                }
            };
            self.carry_smoothed(&mut field, &old_replica, |r| r);
            let old = (
                std::mem::replace(body, rebuilt),
                std::mem::replace(&mut self.field, field),
            );
            self.may_crack = any_may_crack(&next, &self.domain);
            let old_split = self.current.replace(next);
            if large {
                // What a large body was is freed on another thread: milliseconds the
                // step need not wait for.
                rayon::spawn(move || drop((old, old_split)));
            }
            self.cuts = cuts;
            return Ok(events);
        }
        // The material came apart: one body per fragment, each on its own domain.
        let mut pieces = Vec::with_capacity(next.fragments.len());
        let subs = self.domain.fragments(&next, &cuts);
        // Each fragment's split of its own domain, from this one where it can be.
        let mut restricted = next.restricted(&self.domain, &subs).map(Vec::into_iter);
        // The early fragment was built on the elements of its restricted split.
        let from_restricted = restricted.is_some();
        for (f, (domain, sub_cuts, parent_element)) in subs.into_iter().enumerate() {
            let split = match restricted.as_mut().and_then(Iterator::next) {
                Some(split) => split,
                None => split_domain(&domain, &sub_cuts)?,
            };
            events.surface_seconds += split.surface_seconds;
            // Each node of the fragment's split is the node of `next` in the replica of
            // the same element holding the same material.
            let mut to_next = vec![0u32; split.mesh.node_count()];
            let mut replica_in_next = vec![0u32; split.mesh.tet_count()];
            for (r, t) in split.mesh.tets().iter().enumerate() {
                let e = parent_element[split.element_origin[r] as usize] as usize;
                let own = split.element_piece[r].trailing_zeros() as usize;
                let k = next
                    .replica_holding(e, own)
                    .expect("the fragment's material is a piece of the split");
                replica_in_next[r] = k as u32;
                for (a, &b) in t.iter().zip(&next.mesh.tets()[k]) {
                    to_next[*a as usize] = b;
                }
            }
            // (Its nodes are numbered as its split's by construction; checked, since
            // a mismatch would carry the wrong state.)
            let early = kept_early.take_if(|k| k.fragment == f && from_restricted && k.copies == to_next);
            let (fragment, mut field) = match early {
                Some(EarlyFragment {
                    body: fragment, field, ..
                }) => (with_surface(fragment, &split)?, field),
                None => {
                    let (fragment, field) = join_if(
                        split.mesh.tet_count() >= PARALLEL_REBUILD,
                        || {
                            timed(&mut events.rebuild_seconds, || {
                                carry_over(body, split.mesh.clone(), |i| old_copy[to_next[i] as usize] as usize)
                            })
                        },
                        || keyed_field(&split, d_max, self.criterion, &domain),
                    );
                    (fragment?, field)
                }
            };
            self.carry_smoothed(&mut field, &old_replica, |r| replica_in_next[r] as usize);
            let fracture = Fracturing {
                may_crack: any_may_crack(&split, &domain),
                node_elements: domain.node_elements(),
                field,
                domain,
                cuts: sub_cuts,
                criterion: self.criterion,
                current: Some(split),
                broken_off: Vec::new(),
            };
            pieces.push(Fragment {
                body: fragment,
                fracture,
            });
        }
        // The body keeps the largest piece (the first of equals).
        let volumes: Vec<Real> = pieces.iter().map(|p| p.body.mesh().material_volume()).collect();
        let kept = pieces.remove(largest(&volumes));
        let large = body.mesh().tet_count() >= PARALLEL_REBUILD;
        let old_body = std::mem::replace(body, kept.body);
        let broken_off = std::mem::take(&mut self.broken_off);
        let old_self = std::mem::replace(
            self,
            Fracturing {
                broken_off,
                ..kept.fracture
            },
        );
        if large {
            rayon::spawn(move || drop((old_body, old_self)));
        }
        events.broken_off = pieces.len();
        self.broken_off.extend(pieces);
        Ok(events)
    }

    /// Cuts element `e` (the piece of it holding the local nodes `piece` when that is
    /// not the whole element: a replica cracking again, [`EdgeCuts::cut_piece`]) and
    /// then, with the same normal, every unsplit element around the edges this cut:
    /// a plane through an edge's interior crosses every element around it, and any of
    /// them left whole would hold the crack closed beside it rather than at its
    /// front. Cuts may meet earlier cracks and cut their elements into more pieces.
    /// Returns false if nothing was cut.
    fn cut_with_ring(&self, cuts: &mut EdgeCuts, e: usize, piece: u8, normal: &Vec3) -> bool {
        let x = self.domain.mesh().nodes();
        let tets = self.domain.mesh().tets();
        let old: Vec<bool> = TET_EDGES
            .map(|(i, j)| cuts.get(tets[e][i], tets[e][j]).is_some())
            .to_vec();
        let added = if piece == 0b1111 {
            cuts.cut_element(x, &tets[e], normal)
        } else {
            cuts.cut_piece(x, &tets[e], piece, normal)
        };
        if added == 0 {
            return false;
        }
        for (k, &(i, j)) in TET_EDGES.iter().enumerate() {
            let (a, b) = (tets[e][i], tets[e][j]);
            if old[k] || cuts.get(a, b).is_none() {
                continue;
            }
            for &f in &self.node_elements[a as usize] {
                if tets[f as usize].contains(&b) && f as usize != e && cuts.piece_count(&tets[f as usize]) == 1 {
                    cuts.cut_element(x, &tets[f as usize], normal);
                }
            }
        }
        true
    }

    /// Whether the cuts made since `mark` change the shape of the material this body
    /// owns in an element it shares with another (an element a crack parted between
    /// fragments, of which it owns some pieces). That share was fixed when the
    /// fragments parted, so both keep their masses exactly; a cut that reshapes the
    /// owned pieces (a flat crack turning into walls to the centroid, a face's
    /// segment into two to its centre) would leave the surface enclosing other than
    /// the body's material. Cuts that only divide the owned material among more pieces
    /// are fine.
    fn reshapes_shared(&self, cuts: &EdgeCuts, mark: usize) -> bool {
        let (mesh, domain) = (self.domain.mesh(), &self.domain);
        let tets = mesh.tets();
        cuts.cut_since(mark).iter().any(|&(a, b)| {
            self.node_elements[a as usize].iter().any(|&f| {
                let (f, t) = (f as usize, &tets[f as usize]);
                let owned = domain.owned(f);
                if owned == 0b1111 || !t.contains(&b) {
                    return false;
                }
                let Some(volumes) = domain.tried_piece_volumes(cuts, f) else {
                    return true;
                };
                let mut held = 0.0;
                for (piece, v) in cuts.pieces(t).iter().zip(volumes) {
                    let m = super::virtual_nodes::mask_of(piece);
                    if m & owned == m {
                        held += v;
                    } else if m & owned != 0 {
                        return true;
                    }
                }
                let whole = mesh.tet_volume(f);
                (held - domain.owned_share(f) * whole).abs() > 1e-12 * whole
            })
        })
    }

    /// For each replica of `next`, the current body's replica holding its material
    /// ([`Self::old_replicas`]), and for each node of `next`, the current body's node
    /// ([`Self::old_copies`]).
    fn old_maps(&self, next: &SplitMesh) -> (Vec<u32>, Vec<u32>) {
        let old_replica = self.old_replicas(next);
        let old_copy = self.old_copies(next, &old_replica);
        (old_replica, old_copy)
    }

    /// For each replica of `next`, the replica of the current body whose piece holds
    /// its material (pieces only get smaller, so one does).
    fn old_replicas(&self, next: &SplitMesh) -> Vec<u32> {
        let owns = |r: usize| next.element_piece[r].trailing_zeros() as usize; // a material node of the new piece
        (0..next.mesh.tet_count())
            .map(|r| {
                let e = next.element_origin[r] as usize;
                match &self.current {
                    None => e as u32,
                    Some(cur) => cur
                        .replica_holding(e, owns(r))
                        .expect("pieces only get smaller, so an old replica holds the new piece")
                        as u32,
                }
            })
            .collect()
    }

    /// For each node of `next`, the node of the current body holding the same material
    /// (`old_replica`: [`Self::old_replicas`]).
    fn old_copies(&self, next: &SplitMesh, old_replica: &[u32]) -> Vec<u32> {
        let previous = self
            .current
            .as_ref()
            .map_or(self.domain.mesh().tets(), |cur| cur.mesh.tets());
        let mut old = vec![0u32; next.mesh.node_count()];
        for (t, &k) in next.mesh.tets().iter().zip(old_replica) {
            for (a, &b) in t.iter().zip(&previous[k as usize]) {
                old[*a as usize] = b;
            }
        }
        old
    }

    /// Carries the current field's time average (if it keeps one) over to `field`,
    /// made for a mesh whose replica `r` holds the material of `next`'s replica
    /// `in_next(r)` (`old_replica`: [`Self::old_replicas`] of `next`).
    fn carry_smoothed(&self, field: &mut StressField, old_replica: &[u32], in_next: impl Fn(usize) -> usize) {
        field.carry_smoothed(&self.field, |r| old_replica[in_next(r)] as usize);
    }
}

/// The unit normal of the plane through `points` (three or more, not all on a line):
/// the widest triangle among them, from the first point, the one farthest from it,
/// and the one farthest from the line through those two.
fn plane_normal(points: &[Vec3]) -> Option<Vec3> {
    let a = *points.first()?;
    let b = *points
        .iter()
        .max_by(|p, q| (*p - a).norm_squared().total_cmp(&(*q - a).norm_squared()))?;
    let n = points
        .iter()
        .map(|p| (b - a).cross(&(p - a)))
        .max_by(|u, v| u.norm_squared().total_cmp(&v.norm_squared()))?;
    n.try_normalize(1e-12 * (b - a).norm_squared())
}

/// The index of the largest of `volumes` (the first of equals): the piece a body
/// that comes apart keeps.
fn largest(volumes: &[Real]) -> usize {
    (0..volumes.len())
        .max_by(|&a, &b| volumes[a].total_cmp(&volumes[b]).then(b.cmp(&a)))
        .unwrap_or(0)
}

/// A body built before its split's surface was drawn, on that split's elements,
/// given the surface.
fn with_surface(body: Result<Body, BodyError>, split: &SplitMesh) -> Result<Body, FractureError> {
    let mut body = body?;
    debug_assert_eq!(body.mesh().tets(), split.mesh.tets());
    body.replace_surface(split.mesh.surface().clone())
        .map_err(SplitError::from)?;
    Ok(body)
}

/// [`carry_over`], with the solver prepared for `body`'s last step's Δt (ordering,
/// symbolic analysis and, for the linear model, the factor).
fn carry_over_prepared(body: &Body, mesh: TetMesh, old: impl Fn(usize) -> usize) -> Result<Body, BodyError> {
    let mut rebuilt = carry_over(body, mesh, old)?;
    rebuilt.prepare_solver(body.system_dt());
    Ok(rebuilt)
}

/// `f()`, adding the seconds it took to `seconds`.
fn timed<T>(seconds: &mut Real, f: impl FnOnce() -> T) -> T {
    let t = std::time::Instant::now();
    let out = f();
    *seconds += t.elapsed().as_secs_f64();
    out
}

/// The largest fragment of a large body that came apart, built while the split's
/// surface was drawn (see [`Fracturing::step`]).
struct EarlyFragment {
    /// Its index among the split's fragments.
    fragment: usize,
    /// Its body, on its elements with no surface yet, the solver prepared.
    body: Result<Body, BodyError>,
    field: StressField,
    /// For each of its nodes, the node of the split it is.
    copies: Vec<u32>,
}

/// A body on `mesh` (a split's, or a fragment's part of it) with `body`'s material
/// and settings, each node taking the position, velocity and pin of `body`'s node
/// `old(i)`, and `body`'s time.
fn carry_over(body: &Body, mesh: TetMesh, old: impl Fn(usize) -> usize) -> Result<Body, BodyError> {
    let mut rebuilt = Body::new(mesh, *body.material(), *body.settings())?;
    rebuilt.inherit_ordering(body, &old);
    let (p, v) = (body.positions_flat(), body.velocities_flat());
    let at = |flat: &[Real], i: usize| Vec3::new(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]);
    rebuilt.set_positions(|i, _| at(p, old(i)));
    rebuilt.set_velocities(|i, _| at(v, old(i)));
    rebuilt.pin_nodes((0..rebuilt.node_count() as u32).filter(|&i| body.is_pinned(old(i as usize))));
    rebuilt.set_time(body.time());
    Ok(rebuilt)
}

/// Bodies rebuilt on at least this many elements are assembled while their stress
/// field is made (and their old selves freed) on another of rayon's threads: the
/// 100K explode's 51,700-replica core re-splits every two or three steps while the
/// other core has stepped the small fragments and waits.
const PARALLEL_REBUILD: usize = 4096;

/// `(a(), b())`, the two on rayon's threads if `parallel`.
fn join_if<A: Send, B: Send>(parallel: bool, a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B + Send) -> (A, B) {
    if parallel { rayon::join(a, b) } else { (a(), b()) }
}

/// The stress field of a body rebuilt on `split` of `domain` with fracture stress
/// `d_max` (Pa), its random strengths keyed by root element.
fn keyed_field(split: &SplitMesh, d_max: Real, criterion: CrackCriterion, domain: &Domain) -> StressField {
    let strength = strengths_of(split.element_origin.iter().copied(), d_max, criterion, domain);
    StressField::with_strengths(&split.mesh, criterion, strength)
}

/// The strengths (Pa) of replicas of `domain`'s elements `elements`, one each, with
/// fracture stress `d_max` (Pa): each its root element's draw.
fn strengths_of(
    elements: impl ExactSizeIterator<Item = u32>,
    d_max: Real,
    criterion: CrackCriterion,
    domain: &Domain,
) -> Vec<Real> {
    match criterion.spread {
        StrengthSpread::None => vec![d_max; elements.len()],
        spread => {
            let per_element = domain.strengths(d_max, spread);
            elements.map(|e| per_element[e as usize]).collect()
        }
    }
}

/// Bodies breaking together without Bevy (tests, tools, the benchmark): each
/// [`FractureSet::step`] steps every body, cracks it, and adds the fragments that broke
/// off as bodies of their own.
#[derive(Default)]
pub struct FractureSet {
    /// The bodies with their fracture, the original first, fragments in the order they
    /// broke off.
    pub bodies: Vec<(Body, Fracturing)>,
}

/// What one [`FractureSet::step`] did, summed over the bodies.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SetStep {
    /// Elements newly cut, as elements of the root mesh.
    pub cracked_elements: Vec<usize>,
    /// Crack area added (rest shape, one side), m².
    pub crack_area: Real,
    /// Bodies whose topology changed.
    pub topology_changes: usize,
    /// Fragments that broke off.
    pub broken_off: usize,
    /// Time spent in the implicit Euler steps, s.
    pub step_seconds: Real,
    /// Time spent in fracture (criterion, cuts, splits, rebuilding bodies), s.
    pub fracture_seconds: Real,
    /// Of `fracture_seconds`, the time spent building new bodies (assembly, and a large
    /// body's solver: [`FractureEvents::rebuild_seconds`]), s.
    pub rebuild_seconds: Real,
    /// Of `fracture_seconds`, the time spent in the crack criterion, s.
    pub criterion_seconds: Real,
    /// Of `fracture_seconds`, the time spent drawing the splits' surfaces
    /// ([`FractureEvents::surface_seconds`]; overlapping `rebuild_seconds` for large
    /// bodies), s.
    pub surface_seconds: Real,
    /// Of `step_seconds`, the time of the body steps that refactored (a new body's
    /// first step: ordering, symbolic and numeric factorisation, one solve; less what
    /// fracture prepared, [`FractureEvents::rebuild_seconds`]), s.
    pub refactor_seconds: Real,
    /// Each body whose topology changed, in body order.
    pub changes: Vec<TopologyChange>,
}

/// One body's topology change in a [`FractureSet::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopologyChange {
    /// Index into [`FractureSet::bodies`] (the body as it was before the step; the
    /// fragments it broke into are added at the end).
    pub body: usize,
    /// Elements (replicas) of the body before the change.
    pub elements_before: usize,
    /// Elements newly cut.
    pub cracked: usize,
    /// Fragments that broke off.
    pub broken_off: usize,
    /// The body's fracture time this step (criterion, topology, assembly), s.
    pub seconds: Real,
}

/// Why a [`FractureSet::step`] failed, and on which body.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetError {
    /// A body's step failed.
    #[error("body {body}: {error}")]
    Step {
        /// Index into [`FractureSet::bodies`].
        body: usize,
        /// The failure.
        error: crate::sim::StepError,
    },
    /// A body's fracture failed.
    #[error("body {body}: {error}")]
    Fracture {
        /// Index into [`FractureSet::bodies`].
        body: usize,
        /// The failure.
        error: FractureError,
    },
}

impl FractureSet {
    /// A set holding `body`, breaking by `criterion`.
    pub fn new(body: Body, criterion: CrackCriterion) -> Self {
        let fracture = Fracturing::new(&body, criterion);
        Self {
            bodies: vec![(body, fracture)],
        }
    }

    /// Steps every body by `dt` (s), then fractures it. A body whose step or fracture
    /// fails is left as that part found it (see [`crate::sim::StepError`],
    /// [`FractureError`]) and the first such error by index is returned; the others
    /// have moved, and the fragments they broke into are in the set.
    ///
    /// The bodies are independent until their fragments join the set, so they are
    /// stepped in parallel (rayon); what each does, and the order fragments are added
    /// and events reported in, is the same as one after another, so runs stay
    /// bit-identical. The times in [`SetStep`] are summed over the bodies (with more
    /// than one core, more than the step's wall time).
    pub fn step(&mut self, dt: Real) -> Result<SetStep, SetError> {
        use rayon::prelude::*;
        let stepped: Vec<Result<(SetStep, Vec<Fragment>), SetError>> = self
            .bodies
            .par_iter_mut()
            .enumerate()
            .map(|(i, (body, fracture))| {
                let mut out = SetStep::default();
                let t = std::time::Instant::now();
                let stats = body.step(dt).map_err(|error| SetError::Step { body: i, error })?;
                let seconds = t.elapsed().as_secs_f64();
                out.step_seconds = seconds;
                if stats.refactored {
                    out.refactor_seconds = seconds;
                }
                let t = std::time::Instant::now();
                let elements_before = body.mesh().tet_count();
                let events = fracture
                    .step(body)
                    .map_err(|error| SetError::Fracture { body: i, error })?;
                out.fracture_seconds = t.elapsed().as_secs_f64();
                if events.topology_changed {
                    out.changes.push(TopologyChange {
                        body: i,
                        elements_before,
                        cracked: events.cracked_elements.len(),
                        broken_off: events.broken_off,
                        seconds: out.fracture_seconds,
                    });
                }
                out.cracked_elements = events.cracked_elements;
                out.crack_area = events.crack_area;
                out.topology_changes = events.topology_changed as usize;
                out.broken_off = events.broken_off;
                out.rebuild_seconds = events.rebuild_seconds;
                out.criterion_seconds = events.criterion_seconds;
                out.surface_seconds = events.surface_seconds;
                Ok((out, fracture.take_fragments()))
            })
            .collect();
        let mut out = SetStep::default();
        let (mut born, mut failed) = (Vec::new(), None);
        for result in stepped {
            let (one, fragments) = match result {
                Ok(done) => done,
                Err(error) => {
                    failed.get_or_insert(error);
                    continue;
                }
            };
            out.step_seconds += one.step_seconds;
            out.refactor_seconds += one.refactor_seconds;
            out.fracture_seconds += one.fracture_seconds;
            out.cracked_elements.extend(one.cracked_elements);
            out.crack_area += one.crack_area;
            out.topology_changes += one.topology_changes;
            out.broken_off += one.broken_off;
            out.rebuild_seconds += one.rebuild_seconds;
            out.criterion_seconds += one.criterion_seconds;
            out.surface_seconds += one.surface_seconds;
            out.changes.extend(one.changes);
            born.extend(fragments.into_iter().map(|f| (f.body, f.fracture)));
        }
        self.bodies.extend(born);
        failed.map_or(Ok(out), Err)
    }

    /// The bodies with a surface to draw. Fracture glues pieces of scaffolding alone
    /// (elements a finer drawn surface misses, which the mesher keeps with a sliver
    /// of material) back to their material, so these are all the bodies unless the
    /// original body had no surface to draw.
    pub fn drawn_bodies(&self) -> impl Iterator<Item = &Body> {
        self.bodies
            .iter()
            .map(|(b, _)| b)
            .filter(|b| !b.mesh().surface().triangles.is_empty())
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> Real {
        self.bodies.iter().map(|(b, _)| b.total_mass()).sum()
    }

    /// Total volume of material, m³.
    pub fn material_volume(&self) -> Real {
        self.bodies.iter().map(|(b, _)| b.mesh().material_volume()).sum()
    }

    /// Total energy (kinetic, elastic, gravitational), J.
    pub fn total_energy(&self) -> Real {
        self.bodies.iter().map(|(b, _)| b.total_energy()).sum()
    }
}
