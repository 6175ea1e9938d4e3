//! The constrained implicit solve: the contacts' Delassus operator from each body's
//! own inverse, a projected Gauss–Seidel over it with Coulomb cones, shared by every
//! body that touches another, and the velocity shared with free rigid bodies.
//!
//! With `v₀` a body's unconstrained solution of `A v = b`, contact impulses `J` give
//! `v = v₀ + A⁻¹ J`. On the contact nodes' degrees of freedom that is
//! `u = u₀ + W λ` with `W = C A⁻¹ Cᵀ` (plus each rigid other's own response), the
//! operator rigid-body engines call the Delassus matrix; every contact's impulse `λ`
//! (normal, two tangents) is found by projected Gauss–Seidel: the normal impulse never
//! pulls and holds `n · u ≥ target`, the tangential impulse stops the slide inside the
//! cone `|λ_t| ≤ μ λ_n` and rubs at its rim outside it. The solution is the
//! complementarity problem's, so a stiff body held at several points is not forced
//! into shape (an active-set solve of the full system could, and pumped energy into
//! small stiff fragments), and each sweep only lowers the contact energy.
//!
//! A contact between two deformable bodies pushes a node of one against a point of
//! the other's surface (a weighted sum of its nodes): its row of `W` takes both
//! bodies' inverses, so every body of a pile is solved at once and the impulse one
//! body takes is exactly the reaction the other gives (no lagged reactions, no guess
//! at how heavy the other answers).

use super::{ContactSettings, PARTNER_NODES, RigidResponse};
use crate::sim::{Body, Mat3, Real, Vec3};

/// A point of another body in the same solve: `Σ weights[i] · v(nodes[i])`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Partner {
    /// The other body's index in the solve.
    pub body: usize,
    pub nodes: [u32; PARTNER_NODES],
    pub weights: [Real; PARTNER_NODES],
    pub len: usize,
}

/// One contact of one node of one body with one other object:
/// `n · (v_node − v_other) ≥ target`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NodeConstraint {
    /// The body's index in the solve.
    pub body: usize,
    pub node: usize,
    pub normal: Vec3,
    /// Lower bound of the relative normal velocity, m/s (closes the gap, pushes out a
    /// penetration, or bounces).
    pub target: Real,
    /// The other surface's velocity at the contact, m/s (besides a partner's nodes).
    pub velocity: Vec3,
    /// Where the other object is touched when that is not at the node (a collider's
    /// corner pressing on the body's face), m: a rigid other takes its impulse there.
    pub at: Option<Vec3>,
    /// Index of the other object in the solve's list.
    pub other: usize,
    /// When the other object is a body of the same solve: where it is touched.
    pub partner: Option<Partner>,
    pub mu_static: Real,
    pub mu_kinetic: Real,
}

/// The other objects touched, in the order [`NodeConstraint::other`] indexes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Other {
    pub rigid: Option<RigidResponse>,
}

/// The bodies and constraints of one constrained solve.
pub(crate) struct Problem<'a> {
    pub bodies: &'a [&'a Body],
    pub constraints: &'a [NodeConstraint],
    pub others: &'a [Other],
    /// Per constraint, the impulse to start the sweeps from (N·s, world frame): what
    /// the same contact applied last step, zero for a new one; empty for none (a cold
    /// start).
    pub warm: &'a [Vec3],
}

/// The outcome: per constraint, the impulse it applied to its node (N·s; a partner
/// took the opposite, shared by its weights).
pub(crate) struct Solved {
    pub impulses: Vec<Vec3>,
    /// Gauss–Seidel sweeps.
    pub passes: usize,
    /// Right-hand sides solved with the bodies' inverses (Delassus columns and the
    /// final corrections).
    pub iterations: usize,
    /// Per body: nodes constrained, nodes sliding.
    pub active_nodes: Vec<usize>,
    pub unconverged: bool,
    /// Per body, nodes sliding at the end, with the direction of their kinetic
    /// impulse: the next step rubs them with the kinetic coefficient.
    pub sliding: Vec<Vec<(usize, Vec3)>>,
    /// Per body, whether its impulses were scaled down to the most velocity change a
    /// solve may give (no solution: a piece squeezed between surfaces closing on it).
    pub shrunk: Vec<bool>,
}

impl Solved {
    /// Whether constraint `c`'s impulse is a good start for the next solve of the
    /// same contact: not one scaled down for want of a solution (going on from it
    /// would only push harder).
    pub fn warm_from(&self, c: &NodeConstraint) -> bool {
        entries(c).all(|(b, _, _)| !self.shrunk[b])
    }
}

/// Tangential speeds below this, m/s, count as not sliding.
const SLIP_SPEED: Real = 1e-4;

/// Right-hand sides per multi-column solve (bounds the memory of the Delassus build).
const CHUNK: usize = 96;

fn v3(x: &[Real], i: usize) -> Vec3 {
    Vec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2])
}

/// Rows: the normal and two unit tangents.
fn basis(n: &Vec3) -> Mat3 {
    let helper = if n.x.abs() < 0.6 { Vec3::x() } else { Vec3::y() };
    let t1 = n.cross(&helper).normalize();
    let t2 = n.cross(&t1);
    Mat3::from_rows(&[n.transpose(), t1.transpose(), t2.transpose()])
}

/// Most constraints touching one body in one solve: its operator is dense (memory
/// and each sweep grow with the square), so beyond this the most violated are solved
/// and the rest wait for the next step (reported as unconverged).
const MAX_CONSTRAINTS: usize = 768;

/// Most velocity change a contact solve may give a node, in units of the fastest
/// approach or bound (plus 1 m/s).
const MAX_CHANGE: Real = 4.0;

/// Rounds of adding the constraints the solution violates.
const ROUNDS: usize = 3;

/// The nodes (with signed weights) whose velocities a constraint's relative velocity
/// is made of: its own node (+1) and its partner's (−weight).
fn entries(c: &NodeConstraint) -> impl Iterator<Item = (usize, usize, Real)> + '_ {
    let own = std::iter::once((c.body, c.node, 1.0));
    let partner = c
        .partner
        .iter()
        .flat_map(|p| (0..p.len).map(move |i| (p.body, p.nodes[i] as usize, -p.weights[i])));
    own.chain(partner)
}

/// A constraint's relative velocity `v_node − v_partner − v_other` under `v`.
fn relative(c: &NodeConstraint, v: &[&mut [Real]]) -> Vec3 {
    entries(c).map(|(b, node, s)| v3(v[b], node) * s).sum::<Vec3>() - c.velocity
}

/// Solves for the contact impulses; `v` holds each body's unconstrained solution on
/// entry and the constrained one on return. Only contacts the motion would violate
/// enter the operator: first those the unconstrained motion violates, then, round by
/// round, those the solution violates (a body just split along a crack touches its
/// sibling at every crack vertex, and nearly all of those part).
pub(crate) fn solve_with_contacts(problem: &Problem, v: &mut [&mut [Real]], settings: &ContactSettings) -> Solved {
    let constraints = problem.constraints;
    let bodies = problem.bodies.len();
    let free: Vec<Vec<Real>> = v.iter().map(|v| v.to_vec()).collect();
    let violation = |c: &NodeConstraint, v: &[&mut [Real]]| c.target - c.normal.dot(&relative(c, v));
    let initial: Vec<Real> = constraints.iter().map(|c| violation(c, v)).collect();
    let scale = constraints
        .iter()
        .zip(&initial)
        .map(|(c, x)| c.target.abs().max(x.abs()))
        .fold(1e-3, Real::max);
    let mut chosen = vec![false; constraints.len()];
    let mut out = Solved {
        impulses: vec![Vec3::zeros(); constraints.len()],
        passes: 0,
        iterations: 0,
        active_nodes: vec![0; bodies],
        unconverged: false,
        sliding: vec![Vec::new(); bodies],
        shrunk: vec![false; bodies],
    };
    let mut capped = false;
    // With warm starts, each round starts from the impulses the last one found (or the
    // caller's): the constraints it adds change the solution only near them.
    let mut start: Vec<Vec3> = if problem.warm.len() == constraints.len() {
        problem.warm.to_vec()
    } else {
        vec![Vec3::zeros(); constraints.len()]
    };
    for _ in 0..ROUNDS {
        let mut added = 0;
        for (c, k) in constraints.iter().enumerate() {
            if !chosen[c] && violation(k, v) > 1e-6 * scale {
                chosen[c] = true;
                added += 1;
            }
        }
        if added == 0 {
            break;
        }
        let mut subset: Vec<usize> = (0..constraints.len()).filter(|&c| chosen[c]).collect();
        // Each body's operator is dense: at most MAX_CONSTRAINTS touch one body, the
        // most violated first.
        let touched = |c: usize| {
            let own = constraints[c].body;
            let partner = constraints[c].partner.map(|p| p.body).filter(|&b| b != own);
            std::iter::once(own).chain(partner)
        };
        let mut per_body = vec![0usize; bodies];
        for &c in &subset {
            touched(c).for_each(|b| per_body[b] += 1);
        }
        if per_body.iter().any(|&n| n > MAX_CONSTRAINTS) {
            subset.sort_by(|&a, &b| initial[b].total_cmp(&initial[a]));
            per_body.iter_mut().for_each(|n| *n = 0);
            subset.retain(|&c| {
                let touched: Vec<usize> = touched(c).collect();
                let fits = touched.iter().all(|&b| per_body[b] < MAX_CONSTRAINTS);
                if fits {
                    touched.iter().for_each(|&b| per_body[b] += 1);
                }
                fits
            });
            subset.sort_unstable();
            capped = true;
        }
        let picked: Vec<NodeConstraint> = subset.iter().map(|&c| constraints[c]).collect();
        let warm: Vec<Vec3> = subset.iter().map(|&c| start[c]).collect();
        for (v, free) in v.iter_mut().zip(&free) {
            v.copy_from_slice(free);
        }
        let solved = solve_set(
            &Problem {
                constraints: &picked,
                warm: &warm,
                ..*problem
            },
            v,
            settings,
        );
        out.impulses.iter_mut().for_each(|j| *j = Vec3::zeros());
        for (k, (&c, j)) in subset.iter().zip(&solved.impulses).enumerate() {
            out.impulses[c] = *j;
            start[c] = if settings.warm_start && solved.warm_from(&picked[k]) {
                *j
            } else {
                Vec3::zeros()
            };
        }
        out.passes += solved.passes;
        out.iterations += solved.iterations;
        out.active_nodes = solved.active_nodes;
        out.unconverged = solved.unconverged || capped;
        out.sliding = solved.sliding;
        out.shrunk = solved.shrunk;
        if capped {
            break;
        }
    }
    out
}

/// One body's share of the operator: its contact nodes and `A⁻¹` restricted to them.
struct Block {
    slot_of: rustc_hash::FxHashMap<usize, usize>,
    /// Column-major 3k × 3k (shared with the body's [`DelassusCache`]).
    g: std::sync::Arc<Vec<Real>>,
    k: usize,
}

/// Most nodes whose block a body keeps between solves: 3k × 3k entries, 75 MB at
/// this (larger contact sets are solved afresh each time).
const MAX_CACHED_NODES: usize = 1024;

/// `A⁻¹` among a body's nodes of its last contact solve (3 × 3 blocks), kept while
/// its factor is the same: a body that rests on the same nodes step after step, or
/// whose contact set grows over the rounds of one step, needs triangular solves only
/// for the nodes it did not have (the rest of a new node's row follows by symmetry).
/// Kept in the factor's own frame ([`Body::factor_inverse_columns`]) and turned with
/// the body on use, so a body turning as it rests keeps it.
#[derive(Default)]
pub(crate) struct DelassusCache {
    /// [`Body::factor_key`] it was made with.
    generation: Option<u64>,
    slot_of: rustc_hash::FxHashMap<usize, usize>,
    /// Column-major 3u × 3u over the cached nodes' slots.
    g: std::sync::Arc<Vec<Real>>,
}

impl Block {
    fn build(body: &Body, nodes: Vec<usize>, n: usize) -> (Self, usize) {
        let k = nodes.len();
        let k3 = 3 * k;
        let key = body.factor_key();
        let mut cache = body.delassus_cache().lock().unwrap_or_else(|e| e.into_inner());
        if key.is_none() || cache.generation != key {
            *cache = DelassusCache {
                generation: key,
                ..Default::default()
            };
        }
        let slot_of: rustc_hash::FxHashMap<usize, usize> =
            nodes.iter().enumerate().map(|(s, &node)| (node, s)).collect();
        let mut g = vec![0.0; k3 * k3];
        // What the cache holds already: its entries between nodes both asked for.
        let old: Vec<Option<usize>> = nodes.iter().map(|node| cache.slot_of.get(node).copied()).collect();
        let u3 = 3 * cache.slot_of.len();
        for (a, oa) in old.iter().enumerate() {
            let Some(oa) = oa else { continue };
            for (b, ob) in old.iter().enumerate() {
                let Some(ob) = ob else { continue };
                for c in 0..3 {
                    for r in 0..3 {
                        g[(3 * b + c) * k3 + 3 * a + r] = cache.g[(3 * ob + c) * u3 + 3 * oa + r];
                    }
                }
            }
        }
        // The rest: one column per degree of freedom of each new node, and each old
        // node's row of it by symmetry.
        let fresh: Vec<usize> = (0..k).filter(|&s| old[s].is_none()).collect();
        let mut solves = 0;
        let mut columns = vec![0.0; n * CHUNK.min(3 * fresh.len()).max(1)];
        for first in (0..3 * fresh.len()).step_by(CHUNK) {
            let count = CHUNK.min(3 * fresh.len() - first);
            let block = &mut columns[..n * count];
            block.iter_mut().for_each(|x| *x = 0.0);
            for c in 0..count {
                let dof = 3 * nodes[fresh[(first + c) / 3]] + (first + c) % 3;
                block[c * n + dof] = 1.0;
            }
            body.factor_inverse_columns(block, count);
            solves += count;
            for c in 0..count {
                let col = 3 * fresh[(first + c) / 3] + (first + c) % 3;
                for (row, &node) in nodes.iter().enumerate() {
                    for d in 0..3 {
                        let value = block[c * n + 3 * node + d];
                        g[col * k3 + 3 * row + d] = value;
                        if old[row].is_some() {
                            g[(3 * row + d) * k3 + col] = value;
                        }
                    }
                }
            }
        }
        let g = std::sync::Arc::new(g);
        if key.is_some() && k <= MAX_CACHED_NODES {
            cache.slot_of = slot_of.clone();
            cache.g = g.clone();
        } else {
            *cache = DelassusCache::default();
        }
        // Kept in the factor's frame; the body's inverse is that turned by the
        // rotation `R` it has turned by since, `R Gᵢⱼ Rᵀ` on each 3 × 3 block.
        let g = match body.factor_turn() {
            None => g,
            Some(r) => {
                let mut turned = vec![0.0; k3 * k3];
                for b in 0..k {
                    for a in 0..k {
                        let block = Mat3::from_fn(|i, j| g[(3 * b + j) * k3 + 3 * a + i]);
                        let t = r * block * r.transpose();
                        for j in 0..3 {
                            for i in 0..3 {
                                turned[(3 * b + j) * k3 + 3 * a + i] = t[(i, j)];
                            }
                        }
                    }
                }
                std::sync::Arc::new(turned)
            }
        };
        (Self { slot_of, g, k }, solves)
    }
}

/// How one constraint's impulse moves one body: the velocity change at each of the
/// body's contact slots per unit impulse in the constraint's basis (3k × 3,
/// column-major), and where the constraint's own nodes sit among those slots.
struct Response {
    body: usize,
    columns: Vec<Real>,
    /// (slot, signed weight) of the constraint's nodes in this body.
    taps: Vec<(usize, Real)>,
}

/// The Delassus operator and Gauss–Seidel over every constraint of `problem`.
fn solve_set(problem: &Problem, v: &mut [&mut [Real]], settings: &ContactSettings) -> Solved {
    let Problem {
        bodies,
        constraints,
        others,
        warm,
    } = *problem;
    let m = constraints.len();
    // Each body's contact nodes, its own or a partner's.
    let mut nodes: Vec<Vec<usize>> = vec![Vec::new(); bodies.len()];
    let mut seen = rustc_hash::FxHashSet::<(usize, usize)>::default();
    for c in constraints {
        for (b, node, _) in entries(c) {
            if seen.insert((b, node)) {
                nodes[b].push(node);
            }
        }
    }
    let mut solves = 0;
    let blocks: Vec<Block> = nodes
        .into_iter()
        .enumerate()
        .map(|(b, nodes)| {
            let (block, s) = Block::build(bodies[b], nodes, v[b].len());
            solves += s;
            block
        })
        .collect();
    let bases: Vec<Mat3> = constraints.iter().map(|c| basis(&c.normal)).collect();
    // Lever arms of rigid others.
    let arms: Vec<Vec3> = constraints
        .iter()
        .map(|c| {
            others[c.other].rigid.map_or(Vec3::zeros(), |r| {
                c.at.unwrap_or_else(|| bodies[c.body].node_position(c.node)) - r.center
            })
        })
        .collect();
    // Per constraint, its response in each body it touches.
    let responses: Vec<Vec<Response>> = constraints
        .iter()
        .zip(&bases)
        .map(|(c, basis)| {
            let mut out: Vec<Response> = Vec::new();
            for (b, node, s) in entries(c) {
                let block = &blocks[b];
                let slot = block.slot_of[&node];
                let r = match out.iter().position(|r| r.body == b) {
                    Some(i) => &mut out[i],
                    None => {
                        out.push(Response {
                            body: b,
                            columns: vec![0.0; 9 * block.k],
                            taps: Vec::new(),
                        });
                        out.last_mut().expect("just pushed")
                    }
                };
                r.taps.push((slot, s));
                // columns[:, j] += s · G[:, slot block] · basisᵀ[:, j]
                let k3 = 3 * block.k;
                for j in 0..3 {
                    let e = basis.row(j);
                    for d in 0..3 {
                        let w = s * e[d];
                        if w == 0.0 {
                            continue;
                        }
                        let col = &block.g[(3 * slot + d) * k3..(3 * slot + d + 1) * k3];
                        for (x, g) in r.columns[j * k3..(j + 1) * k3].iter_mut().zip(col) {
                            *x += w * g;
                        }
                    }
                }
            }
            out
        })
        .collect();
    // Velocity changes so far: per body at its contact slots, per rigid other.
    let mut du: Vec<Vec<Real>> = blocks.iter().map(|b| vec![0.0; 3 * b.k]).collect();
    let mut rigid_dv = vec![(Vec3::zeros(), Vec3::zeros()); others.len()];
    // A constraint's relative velocity in its basis: the free motion's (`v` stays
    // that through the sweeps) plus the changes so far.
    let free: Vec<Vec3> = constraints.iter().map(|c| relative(c, v)).collect();
    // The velocity change so far of constraint `a`'s rigid other at the contact.
    let other_change = |a: usize, rigid_dv: &[(Vec3, Vec3)]| -> Vec3 {
        let c = &constraints[a];
        match others[c.other].rigid {
            Some(_) => rigid_dv[c.other].0 + rigid_dv[c.other].1.cross(&arms[a]),
            None => Vec3::zeros(),
        }
    };
    let velocity = |a: usize, du: &[Vec<Real>], rigid_dv: &[(Vec3, Vec3)]| -> Vec3 {
        let mut u = free[a];
        for r in &responses[a] {
            for &(slot, s) in &r.taps {
                u += v3(&du[r.body], slot) * s;
            }
        }
        u -= other_change(a, rigid_dv);
        bases[a] * u
    };
    // Diagonal blocks of W in each constraint's basis.
    let diagonal: Vec<Mat3> = (0..m)
        .map(|a| {
            let c = &constraints[a];
            let mut w = Mat3::zeros();
            for r in &responses[a] {
                let k3 = 3 * blocks[r.body].k;
                for &(slot, s) in &r.taps {
                    // Rows of the tap's velocity change per unit λ_j, into the basis.
                    let dv = Mat3::from_fn(|i, j| r.columns[j * k3 + 3 * slot + i]);
                    w += bases[a] * dv * s;
                }
            }
            if let Some(rb) = others[c.other].rigid {
                let x = cross(&arms[a]);
                w += bases[a]
                    * (Mat3::identity() * rb.inv_mass + x.transpose() * rb.inv_inertia * x)
                    * bases[a].transpose();
            }
            w
        })
        .collect();
    let starts: Vec<&[Real]> = bodies.iter().map(|b| b.velocities_flat()).collect();
    let mu: Vec<Real> = constraints
        .iter()
        .zip(&bases)
        .map(|(c, b)| {
            let was = b * (entries(c).map(|(k, node, s)| v3(starts[k], node) * s).sum::<Vec3>() - c.velocity);
            let slid = bodies[c.body].sliding_direction(c.node).is_some() || was.yz().norm() > SLIP_SPEED;
            if slid { c.mu_kinetic } else { c.mu_static }
        })
        .collect();
    let mut lambda = vec![Vec3::zeros(); m];
    // Velocities the sweeps are measured against: the bounds and the free approach.
    let scale = (0..m)
        .map(|a| constraints[a].target.abs().max(velocity(a, &du, &rigid_dv).norm()))
        .fold(1e-3, Real::max);
    // Warm start: a resting contact's impulse is nearly last step's, so the sweeps
    // start from it (inside this step's cone) and only correct it. From zero, a block
    // resting on a face of redundant contacts runs to the cap every step, and what the
    // sweeps leave undone lets it drift.
    for (a, j) in warm.iter().enumerate() {
        let mut start = bases[a] * j;
        start.x = start.x.max(0.0);
        let t = into_cone(start.yz(), mu[a] * start.x);
        start.y = t.x;
        start.z = t.y;
        if start.norm_squared() == 0.0 {
            continue;
        }
        lambda[a] = start;
        apply(
            a,
            &start,
            &responses[a],
            &mut du,
            &mut rigid_dv,
            constraints,
            others,
            &bases,
            &arms,
        );
    }
    // The tangential blocks' inverses, for the sweeps' friction updates.
    let tangential_inverse: Vec<Option<nalgebra::Matrix2<Real>>> = diagonal
        .iter()
        .map(|w| w.fixed_view::<2, 2>(1, 1).into_owned().try_inverse())
        .collect();
    let mut converged = false;
    let mut sweeps = 0;
    for _ in 0..settings.max_iterations.max(1) {
        sweeps += 1;
        let mut largest: Real = 0.0;
        for a in 0..m {
            let waa = &diagonal[a];
            let u = velocity(a, &du, &rigid_dv);
            let old = lambda[a];
            let target = constraints[a].target;
            // Normal first: hold n · u at the target without pulling.
            let mut new = old;
            if waa[(0, 0)] > 0.0 {
                new.x = (old.x - (u.x - target) / waa[(0, 0)]).max(0.0);
            }
            // Then stop the slide, inside the cone.
            let tangential = u.yz() + (waa.fixed_view::<2, 1>(1, 0) * (new.x - old.x));
            let step = tangential_inverse[a].map_or(nalgebra::Vector2::zeros(), |i| -(i * tangential));
            let t = into_cone(old.yz() + step, mu[a] * new.x);
            new.y = t.x;
            new.z = t.y;
            let delta = new - old;
            if delta.norm_squared() == 0.0 {
                continue;
            }
            lambda[a] = new;
            apply(
                a,
                &delta,
                &responses[a],
                &mut du,
                &mut rigid_dv,
                constraints,
                others,
                &bases,
                &arms,
            );
            // Velocity change this update made at its own contact, m/s.
            largest = largest.max((waa * delta).norm());
        }
        if largest <= settings.tolerance * scale {
            converged = true;
            break;
        }
    }
    // v = v₀ + A⁻¹ J per body, with J its nodes' impulses.
    let mut impulses: Vec<Vec3> = (0..m).map(|a| bases[a].transpose() * lambda[a]).collect();
    let mut changes = body_changes(constraints, &impulses, v);
    solves += changes.iter().filter(|j| j.is_some()).count();
    corrections(bodies, &mut changes);
    // A contact only stops, pushes out or bounces: no node's velocity changes by much
    // more than the fastest approach or bound. Where it would (no solution: a piece
    // squeezed between two walls closing on it), the impulses of the bodies concerned
    // are scaled down to that, so a contact never launches a body.
    let cap = MAX_CHANGE * scale + 1.0;
    let shrink: Vec<Real> = changes
        .iter()
        .map(|dv| {
            let largest = dv.as_ref().map_or(0.0, |dv| {
                dv.chunks_exact(3)
                    .map(|d| Vec3::new(d[0], d[1], d[2]).norm())
                    .fold(0.0, Real::max)
            });
            if largest > cap { cap / largest } else { 1.0 }
        })
        .collect();
    let limited = shrink.iter().any(|&s| s < 1.0);
    if limited {
        for (a, c) in constraints.iter().enumerate() {
            let s = entries(c).map(|(b, _, _)| shrink[b]).fold(1.0, Real::min);
            impulses[a] *= s;
            lambda[a] *= s;
        }
        changes = body_changes(constraints, &impulses, v);
        solves += changes.iter().filter(|j| j.is_some()).count();
        corrections(bodies, &mut changes);
    }
    for (v, dv) in v.iter_mut().zip(&changes) {
        if let Some(dv) = dv {
            v.iter_mut().zip(dv).for_each(|(v, dv)| *v += dv);
        }
    }
    let mut active = vec![rustc_hash::FxHashSet::<usize>::default(); bodies.len()];
    let mut out_sliding = vec![Vec::new(); bodies.len()];
    for (a, c) in constraints.iter().enumerate() {
        if lambda[a].x <= 0.0 {
            continue;
        }
        active[c.body].insert(c.node);
        let t = lambda[a].yz();
        // The bodies' velocities `v` now hold the impulses' effect (`du` is that
        // effect again, at the contact slots: not added twice); a rigid other's is
        // still apart.
        let slide = (bases[a] * (relative(c, v) - other_change(a, &rigid_dv))).yz();
        if slide.norm() > SLIP_SPEED && t.norm() > 0.0 {
            let dir = bases[a].transpose() * Vec3::new(0.0, t.x, t.y);
            out_sliding[c.body].push((c.node, dir.normalize()));
        }
    }
    for s in &mut out_sliding {
        s.sort_by_key(|s: &(usize, Vec3)| s.0);
        s.dedup_by_key(|s| s.0);
    }
    Solved {
        impulses,
        passes: sweeps,
        iterations: solves,
        active_nodes: active.iter().map(|a| a.len()).collect(),
        unconverged: !converged || limited,
        sliding: out_sliding,
        shrunk: shrink.iter().map(|&s| s < 1.0).collect(),
    }
}

/// Adds the effect of a change `delta` (in the constraint's basis) of constraint
/// `a`'s impulse to the bodies' and rigid others' velocity changes.
#[allow(clippy::too_many_arguments)]
fn apply(
    a: usize,
    delta: &Vec3,
    responses: &[Response],
    du: &mut [Vec<Real>],
    rigid_dv: &mut [(Vec3, Vec3)],
    constraints: &[NodeConstraint],
    others: &[Other],
    bases: &[Mat3],
    arms: &[Vec3],
) {
    for r in responses {
        let k3 = du[r.body].len();
        let (c0, rest) = r.columns.split_at(k3);
        let (c1, c2) = rest.split_at(k3);
        if delta.iter().all(|&d| d != 0.0) {
            // One pass, each entry taking the three columns in the order the
            // separate passes below would (the same sums).
            for (((x, a), b), c) in du[r.body].iter_mut().zip(c0).zip(c1).zip(c2) {
                *x += delta[0] * a;
                *x += delta[1] * b;
                *x += delta[2] * c;
            }
            continue;
        }
        for (j, column) in [c0, c1, c2].into_iter().enumerate() {
            if delta[j] == 0.0 {
                continue;
            }
            for (x, c) in du[r.body].iter_mut().zip(column) {
                *x += delta[j] * c;
            }
        }
    }
    let c = &constraints[a];
    if let Some(rb) = others[c.other].rigid {
        // The rigid other takes the opposite impulse.
        let j = bases[a].transpose() * delta;
        rigid_dv[c.other].0 -= j * rb.inv_mass;
        rigid_dv[c.other].1 -= rb.inv_inertia * arms[a].cross(&j);
    }
}

/// The tangential impulse `t` brought inside the friction cone's circle of radius
/// `limit` (scaled onto its rim when outside).
fn into_cone(t: nalgebra::Vector2<Real>, limit: Real) -> nalgebra::Vector2<Real> {
    if t.norm() > limit {
        t * (limit / t.norm().max(1e-300))
    } else {
        t
    }
}

/// Per body, the nodal impulse vector of the constraints' impulses (`None` for a body
/// no constraint touches).
fn body_changes(constraints: &[NodeConstraint], impulses: &[Vec3], v: &[&mut [Real]]) -> Vec<Option<Vec<Real>>> {
    let mut out: Vec<Option<Vec<Real>>> = vec![None; v.len()];
    for (c, j) in constraints.iter().zip(impulses) {
        if j.norm_squared() == 0.0 {
            continue;
        }
        for (b, node, s) in entries(c) {
            let x = out[b].get_or_insert_with(|| vec![0.0; v[b].len()]);
            for d in 0..3 {
                x[3 * node + d] += s * j[d];
            }
        }
    }
    out
}

/// Turns each body's nodal impulses into its velocity change, `A⁻¹ J`.
fn corrections(bodies: &[&Body], changes: &mut [Option<Vec<Real>>]) {
    for (body, j) in bodies.iter().zip(changes.iter_mut()) {
        if let Some(j) = j {
            body.inverse_columns(j, 1);
        }
    }
}

fn cross(r: &Vec3) -> Mat3 {
    Mat3::new(0.0, -r.z, r.y, r.z, 0.0, -r.x, -r.y, r.x, 0.0)
}
