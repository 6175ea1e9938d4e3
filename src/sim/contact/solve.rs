//! The constrained implicit solve: the contacts' Delassus operator from the body's own
//! inverse, a projected Gauss–Seidel over it with Coulomb cones, and the velocity
//! shared with free rigid bodies.
//!
//! With `v₀` the unconstrained solution of `A v = b`, contact impulses `J` give
//! `v = v₀ + A⁻¹ J`. On the contact nodes' degrees of freedom that is
//! `u = u₀ + W λ` with `W = C A⁻¹ Cᵀ` (plus each rigid other's own response), the
//! operator rigid-body engines call the Delassus matrix; every contact's impulse `λ`
//! (normal, two tangents) is found by projected Gauss–Seidel: the normal impulse never
//! pulls and holds `n · u ≥ target`, the tangential impulse stops the slide inside the
//! cone `|λ_t| ≤ μ λ_n` and rubs at its rim outside it. The solution is the
//! complementarity problem's, so a stiff body held at several points is not forced
//! into shape (an active-set solve of the full system could, and pumped energy into
//! small stiff fragments), and each sweep only lowers the contact energy.

use super::{ContactSettings, RigidResponse};
use crate::sim::{Mat3, Real, Vec3};

/// One contact of one node with one other object:
/// `n · (v_node − v_other) ≥ target`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NodeConstraint {
    pub node: usize,
    pub normal: Vec3,
    /// Lower bound of the relative normal velocity, m/s (closes the gap, pushes out a
    /// penetration, or bounces).
    pub target: Real,
    /// The other surface's velocity at the contact, m/s.
    pub velocity: Vec3,
    /// Index of the other object in the solve's list.
    pub other: usize,
    pub mu_static: Real,
    pub mu_kinetic: Real,
}

/// The other objects touched, in the order [`NodeConstraint::other`] indexes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Other {
    pub rigid: Option<RigidResponse>,
}

/// The outcome: per constraint, the impulse it applied to its node (N·s).
pub(crate) struct Solved {
    pub impulses: Vec<Vec3>,
    /// Gauss–Seidel sweeps.
    pub passes: usize,
    /// Right-hand sides solved with the body's inverse (Delassus columns and the
    /// final correction).
    pub iterations: usize,
    pub active_nodes: usize,
    pub sliding_nodes: usize,
    pub unconverged: bool,
    /// Nodes sliding at the end, with the direction of their kinetic impulse: the
    /// next step rubs them with the kinetic coefficient.
    pub sliding: Vec<(usize, Vec3)>,
}

/// The system and the constraints of one constrained solve.
pub(crate) struct Problem<'a> {
    /// Overwrites `columns` column-major right-hand sides with `A⁻¹` applied to them.
    pub inverse: &'a dyn Fn(&mut [Real], usize),
    /// Velocities at the start of the step.
    pub start: &'a [Real],
    pub constraints: &'a [NodeConstraint],
    pub others: &'a [Other],
    /// A node's position (where impulses on rigid others act).
    pub points: &'a dyn Fn(usize) -> Vec3,
    /// A node's sliding direction in the previous step, if it slid.
    pub sliding: &'a dyn Fn(usize) -> Option<Vec3>,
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

fn cross_matrix(r: &Vec3) -> Mat3 {
    Mat3::new(0.0, -r.z, r.y, r.z, 0.0, -r.x, -r.y, r.x, 0.0)
}

/// Most constraints in one Delassus operator: it is dense (memory and each sweep grow
/// with the square), so beyond this the most violated are solved and the rest wait
/// for the next step (reported as unconverged).
const MAX_CONSTRAINTS: usize = 768;

/// Most velocity change a contact solve may give a node, in units of the fastest
/// approach or bound (plus 1 m/s).
const MAX_CHANGE: Real = 4.0;

/// Rounds of adding the constraints the solution violates.
const ROUNDS: usize = 3;

/// Solves for the contact impulses; `v` holds the unconstrained solution on entry and
/// the constrained one on return. Only contacts the motion would violate enter the
/// operator: first those the unconstrained motion violates, then, round by round,
/// those the solution violates (a body just split along a crack touches its sibling
/// at every crack vertex, and nearly all of those part).
pub(crate) fn solve_with_contacts(problem: &Problem, v: &mut [Real], settings: &ContactSettings) -> Solved {
    let constraints = problem.constraints;
    let free = v.to_vec();
    let violation = |c: &NodeConstraint, v: &[Real]| c.target - c.normal.dot(&(v3(v, c.node) - c.velocity));
    let scale = constraints
        .iter()
        .map(|c| c.target.abs().max(violation(c, &free).abs()))
        .fold(1e-3, Real::max);
    let mut chosen = vec![false; constraints.len()];
    let mut out = Solved {
        impulses: vec![Vec3::zeros(); constraints.len()],
        passes: 0,
        iterations: 0,
        active_nodes: 0,
        sliding_nodes: 0,
        unconverged: false,
        sliding: Vec::new(),
    };
    let mut capped = false;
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
        if subset.len() > MAX_CONSTRAINTS {
            subset.sort_by(|&a, &b| violation(&constraints[b], &free).total_cmp(&violation(&constraints[a], &free)));
            subset.truncate(MAX_CONSTRAINTS);
            capped = true;
        }
        let picked: Vec<NodeConstraint> = subset.iter().map(|&c| constraints[c]).collect();
        v.copy_from_slice(&free);
        let solved = solve_set(
            &Problem {
                constraints: &picked,
                ..*problem
            },
            v,
            settings,
        );
        out.impulses.iter_mut().for_each(|j| *j = Vec3::zeros());
        for (&c, j) in subset.iter().zip(&solved.impulses) {
            out.impulses[c] = *j;
        }
        out.passes += solved.passes;
        out.iterations += solved.iterations;
        out.active_nodes = solved.active_nodes;
        out.sliding_nodes = solved.sliding_nodes;
        out.unconverged = solved.unconverged || capped;
        out.sliding = solved.sliding;
        if capped {
            break;
        }
    }
    out
}

/// The Delassus operator and Gauss–Seidel over every constraint of `problem`.
fn solve_set(problem: &Problem, v: &mut [Real], settings: &ContactSettings) -> Solved {
    let Problem {
        inverse,
        start,
        constraints,
        others,
        points,
        sliding,
    } = *problem;
    let n = v.len();
    let m = constraints.len();
    // The contact nodes and their slots in the Delassus block.
    let mut nodes: Vec<usize> = Vec::new();
    let mut slot_of = rustc_hash::FxHashMap::<usize, usize>::default();
    let slots: Vec<usize> = constraints
        .iter()
        .map(|k| {
            *slot_of.entry(k.node).or_insert_with(|| {
                nodes.push(k.node);
                nodes.len() - 1
            })
        })
        .collect();
    let k = nodes.len();
    // G = (A⁻¹) restricted to the contact nodes' degrees of freedom, 3k × 3k.
    let mut g = vec![0.0; 9 * k * k];
    let mut solves = 0;
    let mut columns = vec![0.0; n * CHUNK.min(3 * k)];
    for first in (0..3 * k).step_by(CHUNK) {
        let count = CHUNK.min(3 * k - first);
        let block = &mut columns[..n * count];
        block.iter_mut().for_each(|x| *x = 0.0);
        for c in 0..count {
            let dof = 3 * nodes[(first + c) / 3] + (first + c) % 3;
            block[c * n + dof] = 1.0;
        }
        inverse(block, count);
        solves += count;
        for c in 0..count {
            for (row, &node) in nodes.iter().enumerate() {
                for d in 0..3 {
                    g[(first + c) * 3 * k + 3 * row + d] = block[c * n + 3 * node + d];
                }
            }
        }
    }
    let g_block = |a: usize, b: usize| -> Mat3 {
        // Column-major 3k × 3k: entry (row, col) at col * 3k + row.
        Mat3::from_fn(|i, j| g[(3 * b + j) * 3 * k + 3 * a + i])
    };
    // Per constraint: its basis, the rigid other's lever arm, the Delassus blocks.
    let bases: Vec<Mat3> = constraints.iter().map(|c| basis(&c.normal)).collect();
    let arms: Vec<Vec3> = constraints
        .iter()
        .map(|c| {
            others[c.other]
                .rigid
                .map_or(Vec3::zeros(), |r| points(c.node) - r.center)
        })
        .collect();
    let mut w = vec![Mat3::zeros(); m * m];
    for a in 0..m {
        for b in 0..m {
            let mut block = g_block(slots[a], slots[b]);
            if constraints[a].other == constraints[b].other
                && let Some(r) = others[constraints[a].other].rigid
            {
                // The rigid other moves by −λ: its point velocity shifts by
                // −(M⁻¹ + [r_a]ₓᵀ I⁻¹ [r_b]ₓ) λ, so the relative velocity by +.
                let (ra, rb) = (cross_matrix(&arms[a]), cross_matrix(&arms[b]));
                block += Mat3::identity() * r.inv_mass + ra.transpose() * r.inv_inertia * rb;
            }
            w[a * m + b] = bases[a] * block * bases[b].transpose();
        }
    }
    // Free relative velocities in each contact's basis, and each cone's radius.
    let mut u: Vec<Vec3> = constraints
        .iter()
        .zip(&bases)
        .map(|(c, b)| b * (v3(v, c.node) - c.velocity))
        .collect();
    let mu: Vec<Real> = constraints
        .iter()
        .zip(&bases)
        .map(|(c, b)| {
            let was = b * (v3(start, c.node) - c.velocity);
            let slid = sliding(c.node).is_some() || was.yz().norm() > SLIP_SPEED;
            if slid { c.mu_kinetic } else { c.mu_static }
        })
        .collect();
    let mut lambda = vec![Vec3::zeros(); m];
    // Velocities the sweeps are measured against: the bounds and the free approach.
    let scale = constraints
        .iter()
        .zip(&u)
        .map(|(c, u)| c.target.abs().max(u.norm()))
        .fold(1e-3, Real::max);
    let mut converged = false;
    let mut sweeps = 0;
    for _ in 0..settings.max_iterations.max(1) {
        sweeps += 1;
        let mut largest: Real = 0.0;
        for a in 0..m {
            let waa = &w[a * m + a];
            let old = lambda[a];
            let target = constraints[a].target;
            // Normal first: hold n · u at the target without pulling.
            let mut new = old;
            if waa[(0, 0)] > 0.0 {
                new.x = (old.x - (u[a].x - target) / waa[(0, 0)]).max(0.0);
            }
            // Then stop the slide, inside the cone.
            let tangential = u[a].yz() + (waa.fixed_view::<2, 1>(1, 0) * (new.x - old.x));
            let wtt = waa.fixed_view::<2, 2>(1, 1).into_owned();
            let step = wtt
                .try_inverse()
                .map_or(nalgebra::Vector2::zeros(), |i| -(i * tangential));
            let mut t = old.yz() + step;
            let limit = mu[a] * new.x;
            if t.norm() > limit {
                t *= limit / t.norm().max(1e-300);
            }
            new.y = t.x;
            new.z = t.y;
            let delta = new - old;
            if delta.norm_squared() == 0.0 {
                continue;
            }
            lambda[a] = new;
            for b in 0..m {
                u[b] += w[b * m + a] * delta;
            }
            // Velocity change this update made at its own contact, m/s.
            largest = largest.max((waa * delta).norm());
        }
        if largest <= settings.tolerance * scale {
            converged = true;
            break;
        }
    }
    // v = v₀ + A⁻¹ J with J the nodes' impulses.
    let mut impulses = vec![Vec3::zeros(); m];
    let mut j = vec![0.0; n];
    for (a, c) in constraints.iter().enumerate() {
        impulses[a] = bases[a].transpose() * lambda[a];
        for d in 0..3 {
            j[3 * c.node + d] += impulses[a][d];
        }
    }
    inverse(&mut j, 1);
    solves += 1;
    // A contact only stops, pushes out or bounces: no node's velocity changes by
    // much more than the fastest approach or bound. Where it would (no solution: a
    // piece squeezed between two walls closing on it), the impulses are scaled down
    // to that, so a contact never launches a body.
    let cap = MAX_CHANGE * scale + 1.0;
    let largest = j
        .chunks_exact(3)
        .map(|d| Vec3::new(d[0], d[1], d[2]).norm())
        .fold(0.0, Real::max);
    let mut limited = false;
    if largest > cap {
        let s = cap / largest;
        j.iter_mut().for_each(|x| *x *= s);
        impulses.iter_mut().for_each(|x| *x *= s);
        lambda.iter_mut().for_each(|x| *x *= s);
        limited = true;
    }
    v.iter_mut().zip(&j).for_each(|(v, dv)| *v += dv);
    let mut active = vec![false; k];
    let mut out_sliding = Vec::new();
    for (a, c) in constraints.iter().enumerate() {
        if lambda[a].x <= 0.0 {
            continue;
        }
        active[slots[a]] = true;
        let t = lambda[a].yz();
        let slide = u[a].yz();
        if slide.norm() > SLIP_SPEED && t.norm() > 0.0 {
            let dir = bases[a].transpose() * Vec3::new(0.0, t.x, t.y);
            out_sliding.push((c.node, dir.normalize()));
        }
    }
    out_sliding.sort_by_key(|s| s.0);
    out_sliding.dedup_by_key(|s| s.0);
    Solved {
        impulses,
        passes: sweeps,
        iterations: solves,
        active_nodes: active.iter().filter(|&&x| x).count(),
        sliding_nodes: out_sliding.len(),
        unconverged: !converged || limited,
        sliding: out_sliding,
    }
}
