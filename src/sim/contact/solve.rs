//! The constrained implicit solve: node velocity constraints inside `A v = b`, an
//! active set over them, Coulomb friction by stick and slip, and the velocity shared
//! with free rigid bodies.

use super::{ContactSettings, RigidResponse};
use crate::sim::fem::SymMatrix;
use crate::sim::{Mat3, Real, Vec3};

/// One contact of one node with one other object:
/// `n · (v_node − v_other) ≥ target` while active.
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
    pub passes: usize,
    pub iterations: usize,
    pub active_nodes: usize,
    pub sliding_nodes: usize,
    pub unconverged: bool,
    /// Nodes sliding at the end, with the direction of their kinetic impulse: the
    /// next step starts from it (a sliding node keeps sliding without first testing
    /// stick).
    pub sliding: Vec<(usize, Vec3)>,
}

#[derive(Clone, Copy, PartialEq)]
enum Friction {
    Stick,
    /// Sliding with a kinetic impulse along this unit direction (opposing the slip).
    Slip(Vec3),
}

/// Per constrained node: which of its constraints push, and how it rubs.
struct NodeState {
    node: usize,
    /// Indices into the constraint list (all of this node's).
    constraints: Vec<usize>,
    active: Vec<bool>,
    friction: Friction,
    /// Kinetic friction impulse magnitude, N·s.
    friction_impulse: Real,
    /// Stick/slip switches this step: capped, so a node on the edge of its friction
    /// cone cannot cycle.
    switches: u32,
    /// Whether the slip direction was measured from the node's own slide.
    measured: bool,
}

/// Tangential speeds below this, m/s, give no sliding direction (round-off would
/// point the kinetic impulse anywhere).
const SLIP_SPEED: Real = 1e-4;

/// Stick/slip switches a node may make in one step.
const MAX_SWITCHES: u32 = 2;

/// The filter of one node: velocity `v = S v + z` with `S` a projector.
struct Filter {
    s: Mat3,
    z: Vec3,
}

fn v3(x: &[Real], i: usize) -> Vec3 {
    Vec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2])
}

fn set3(x: &mut [Real], i: usize, v: &Vec3) {
    x[3 * i..3 * i + 3].copy_from_slice(v.as_slice());
}

/// Solves `A v = b` with the node constraints active where they must be. `v` holds
/// the unconstrained solution on entry (the initial guess) and the constrained one on
/// return; `precond(r, z)` sets `z ≈ A⁻¹ r` (the body's factorisation, or Jacobi).
/// The system and the constraints of one constrained solve.
pub(crate) struct Problem<'a> {
    pub a: &'a SymMatrix,
    /// `precond(r, z)` sets `z ≈ A⁻¹ r` (the body's factorisation, or Jacobi).
    pub precond: &'a dyn Fn(&[Real], &mut [Real]),
    pub b: &'a [Real],
    /// Velocities at the start of the step.
    pub start: &'a [Real],
    pub constraints: &'a [NodeConstraint],
    pub others: &'a [Other],
    /// A node's position (where impulses on rigid others act).
    pub points: &'a dyn Fn(usize) -> Vec3,
    /// A node's sliding direction in the previous step, if it slid.
    pub sliding: &'a dyn Fn(usize) -> Option<Vec3>,
}

pub(crate) fn solve_with_contacts(problem: &Problem, v: &mut [Real], settings: &ContactSettings) -> Solved {
    let Problem {
        a,
        precond,
        b,
        start,
        constraints,
        others,
        points,
        sliding,
    } = *problem;
    let n = b.len();
    let free = v.to_vec();
    // Group constraints by node.
    let mut nodes: Vec<NodeState> = Vec::new();
    let mut index = rustc_hash::FxHashMap::<usize, usize>::default();
    for (c, k) in constraints.iter().enumerate() {
        let slot = *index.entry(k.node).or_insert_with(|| {
            nodes.push(NodeState {
                node: k.node,
                constraints: Vec::new(),
                active: Vec::new(),
                friction: sliding(k.node).map_or(Friction::Stick, Friction::Slip),
                friction_impulse: 0.0,
                switches: 0,
                measured: false,
            });
            nodes.len() - 1
        });
        nodes[slot].constraints.push(c);
        nodes[slot].active.push(false);
    }
    // Shift of each rigid other's normal velocity from its impulse (two-way coupling).
    let mut shift = vec![Vec3::zeros(); others.len()];
    let target_of = |k: &NodeConstraint, shift: &[Vec3]| k.target + k.normal.dot(&(k.velocity + shift[k.other]));
    let scale = constraints
        .iter()
        .map(|k| target_of(k, &shift).abs())
        .fold(1.0, Real::max);
    let eps_v = 1e-9 * scale;
    let mut out = Solved {
        impulses: vec![Vec3::zeros(); constraints.len()],
        passes: 0,
        iterations: 0,
        active_nodes: 0,
        sliding_nodes: 0,
        unconverged: false,
        sliding: Vec::new(),
    };
    let mut extra = vec![0.0; n];
    let mut impulse = vec![0.0; n];
    let coupled = others.iter().any(|o| o.rigid.is_some());
    let rounds = if coupled { 3 } else { 1 };
    // Per rigid other: (shift along its normal, total normal impulse) of earlier rounds.
    let mut secant: Vec<Vec<(Real, Real)>> = vec![Vec::new(); others.len()];
    for round in 0..rounds {
        // Activate every constraint the current velocity violates.
        let activate = |nodes: &mut Vec<NodeState>, v: &[Real], shift: &[Vec3]| {
            let mut changed = false;
            for st in nodes.iter_mut() {
                let vel = v3(v, st.node);
                for (j, &c) in st.constraints.iter().enumerate() {
                    let k = &constraints[c];
                    if !st.active[j] && k.normal.dot(&vel) < target_of(k, shift) - eps_v {
                        st.active[j] = true;
                        changed = true;
                    }
                }
            }
            changed
        };
        if round == 0 {
            activate(&mut nodes, v, &shift);
        }
        let mut converged = false;
        for _ in 0..settings.passes.max(1) {
            out.passes += 1;
            // Kinetic friction enters as a known impulse.
            extra.iter_mut().for_each(|x| *x = 0.0);
            let filters: Vec<Option<Filter>> = nodes
                .iter()
                .map(|st| {
                    let f = filter(st, constraints, &shift);
                    if let (Some(_), Friction::Slip(dir)) = (&f, st.friction) {
                        let add = dir * st.friction_impulse;
                        for d in 0..3 {
                            extra[3 * st.node + d] += add[d];
                        }
                    }
                    f
                })
                .collect();
            let rhs: Vec<Real> = b.iter().zip(&extra).map(|(b, e)| b + e).collect();
            let (iters, ok) = filtered_pcg(a, precond, &rhs, v, &nodes, &filters, settings);
            out.iterations += iters;
            // Constraint impulses: what the filter had to add, A v − b.
            a.mul_vec(v, &mut impulse);
            let mut changed = false;
            for (st, f) in nodes.iter_mut().zip(&filters) {
                if f.is_none() {
                    continue;
                }
                let j_total = v3(&impulse, st.node) - v3(&rhs, st.node);
                let (lambdas, tangential) = split_impulse(st, constraints, &j_total);
                // Release the most strongly pulling constraint, if any.
                let worst = lambdas
                    .iter()
                    .enumerate()
                    .filter(|(_, l)| l.1 < 0.0)
                    .min_by(|x, y| x.1.1.total_cmp(&y.1.1));
                let push: Real = lambdas.iter().map(|l| l.1.max(0.0)).sum();
                if let Some((_, &(j, l))) = worst
                    && l < -1e-9 * push.max(j_total.norm()).max(1e-300)
                {
                    st.active[j] = false;
                    changed = true;
                    continue;
                }
                let mu_s = active_mean(st, constraints, |k| k.mu_static);
                let mu_k = active_mean(st, constraints, |k| k.mu_kinetic);
                match st.friction {
                    Friction::Stick => {
                        let t = tangential.norm();
                        if t > mu_s * push * (1.0 + 1e-9) && t > 0.0 && st.switches < MAX_SWITCHES {
                            // Against the way it slides without contact, if it does;
                            // else along the impulse that held it.
                            let p = projector(st, constraints);
                            let other: Vec3 = active_mean(st, constraints, |k| k.velocity + shift[k.other]);
                            let tangent = |x: &[Real]| (Mat3::identity() - p) * (v3(x, st.node) - other);
                            let (was, drift) = (tangent(start), tangent(&free));
                            let (dir, measured) = if was.norm() > SLIP_SPEED {
                                (-was.normalize(), true)
                            } else if drift.norm() > SLIP_SPEED {
                                (-drift.normalize(), false)
                            } else {
                                (tangential / t, false)
                            };
                            st.friction = Friction::Slip(dir);
                            st.measured = measured;
                            st.friction_impulse = mu_k * push;
                            st.switches += 1;
                            changed = true;
                        }
                    }
                    Friction::Slip(dir) => {
                        // Relative sliding velocity in the tangent plane.
                        let vel = v3(v, st.node);
                        let other: Vec3 = active_mean(st, constraints, |k| k.velocity + shift[k.other]);
                        let p = projector(st, constraints);
                        let slide = (Mat3::identity() - p) * (vel - other);
                        let s = slide.norm();
                        let new_impulse = mu_k * push;
                        // The slide reversed since the direction was taken from it: the
                        // kinetic impulse overshoots, so the node sticks.
                        if st.measured && slide.dot(&dir) > 0.0 && st.switches < MAX_SWITCHES {
                            // Friction reversed the slide within the step: it sticks.
                            st.friction = Friction::Stick;
                            st.switches += 1;
                            changed = true;
                        } else if s > SLIP_SPEED {
                            let new_dir = -slide / s;
                            if (new_dir - dir).norm() > 1e-3 {
                                changed = true;
                            }
                            st.friction = Friction::Slip(new_dir);
                            st.measured = true;
                        }
                        if (new_impulse - st.friction_impulse).abs() > 1e-3 * new_impulse.abs().max(1e-300) {
                            changed = true;
                        }
                        st.friction_impulse = new_impulse;
                    }
                }
            }
            changed |= activate(&mut nodes, v, &shift);
            if !changed && ok {
                converged = true;
                break;
            }
        }
        out.unconverged = !converged;
        // Record each constraint's impulse.
        a.mul_vec(v, &mut impulse);
        out.impulses.iter_mut().for_each(|j| *j = Vec3::zeros());
        for st in &nodes {
            if !st.active.iter().any(|&x| x) {
                continue;
            }
            // Against the original right-hand side, so a kinetic impulse counts too.
            let j_total = v3(&impulse, st.node) - v3(b, st.node);
            let (lambdas, _) = split_impulse(st, constraints, &j_total);
            let push: Real = lambdas.iter().map(|l| l.1.max(0.0)).sum();
            let normal_part: Vec3 = lambdas
                .iter()
                .map(|&(j, l)| constraints[st.constraints[j]].normal * l)
                .sum();
            let tangential = j_total - normal_part;
            for &(j, l) in &lambdas {
                let share = if push > 0.0 {
                    l.max(0.0) / push
                } else {
                    1.0 / lambdas.len() as Real
                };
                out.impulses[st.constraints[j]] = constraints[st.constraints[j]].normal * l + tangential * share;
            }
        }
        if round + 1 == rounds {
            break;
        }
        // Two-way coupling: find the normal velocity each rigid other keeps after
        // receiving the opposite impulse (linear in the shift: a secant step).
        for (o, other) in others.iter().enumerate() {
            let Some(rigid) = other.rigid else { continue };
            let (mut total, mut weight, mut point) = (Vec3::zeros(), 0.0, Vec3::zeros());
            for (c, k) in constraints.iter().enumerate() {
                if k.other == o {
                    let j = out.impulses[c];
                    total += j;
                    weight += j.norm();
                    point += points(k.node) * j.norm();
                }
            }
            if weight <= 0.0 {
                continue;
            }
            let point = point / weight;
            let dir = total.normalize();
            let m_eff = rigid.effective_mass(&point, &dir);
            let psi = total.norm();
            let u_now = shift[o].dot(&dir);
            secant[o].push((u_now, psi));
            let u_next = match secant[o].as_slice() {
                [.., (u0, p0), (u1, p1)] if (u1 - u0).abs() > 1e-300 => {
                    let s = (p1 - p0) / (u1 - u0);
                    if s.is_finite() && s >= 0.0 {
                        // u = −ψ(u)/m, ψ(u) = p0 + s (u − u0).
                        -(p0 - s * u0) / (m_eff + s)
                    } else {
                        -psi / m_eff
                    }
                }
                _ => -psi / m_eff,
            };
            shift[o] = dir * u_next;
        }
    }
    out.active_nodes = nodes.iter().filter(|st| st.active.iter().any(|&x| x)).count();
    for st in &nodes {
        if let (true, Friction::Slip(dir)) = (st.active.iter().any(|&x| x), st.friction) {
            out.sliding.push((st.node, dir));
        }
    }
    out.sliding_nodes = out.sliding.len();
    out
}

/// The mean of `f` over a node's active constraints (zero when none is active).
fn active_mean<T>(st: &NodeState, constraints: &[NodeConstraint], f: impl Fn(&NodeConstraint) -> T) -> T
where
    T: Default + std::ops::Add<Output = T> + std::ops::Div<Real, Output = T>,
{
    let (mut sum, mut count) = (T::default(), 0);
    for (j, &c) in st.constraints.iter().enumerate() {
        if st.active[j] {
            sum = sum + f(&constraints[c]);
            count += 1;
        }
    }
    if count == 0 { sum } else { sum / count as Real }
}

/// The active normals of a node, dropping ones nearly parallel to an earlier one
/// (keeping the larger target). Returns (constraint slot, normal).
fn active_normals(st: &NodeState, constraints: &[NodeConstraint]) -> Vec<(usize, Vec3)> {
    let mut list: Vec<(usize, Vec3)> = Vec::new();
    for (j, &c) in st.constraints.iter().enumerate() {
        if !st.active[j] {
            continue;
        }
        let n = constraints[c].normal;
        if let Some(k) = list.iter().position(|(_, m)| m.dot(&n) > 0.99) {
            if constraints[c].target > constraints[st.constraints[list[k].0]].target {
                list[k] = (j, n);
            }
            continue;
        }
        if list.len() < 3 {
            list.push((j, n));
        }
    }
    // The normals must be independent for the filter; drop a dependent third.
    if list.len() == 3 {
        let m = Mat3::from_columns(&[list[0].1, list[1].1, list[2].1]);
        if m.determinant().abs() < 1e-3 {
            list.pop();
        }
    }
    if list.len() == 2 && list[0].1.cross(&list[1].1).norm() < 1e-3 {
        list.pop();
    }
    list
}

/// Projector onto the span of a node's active normals.
fn projector(st: &NodeState, constraints: &[NodeConstraint]) -> Mat3 {
    let list = active_normals(st, constraints);
    gram(&list.iter().map(|x| x.1).collect::<Vec<_>>()).0
}

/// For normals `N` (rows): the projector `Nᵀ (N Nᵀ)⁻¹ N` and `Nᵀ (N Nᵀ)⁻¹`.
fn gram(normals: &[Vec3]) -> (Mat3, Vec<Vec3>) {
    let m = normals.len();
    if m == 0 {
        return (Mat3::zeros(), Vec::new());
    }
    let mut g = nalgebra::DMatrix::<Real>::zeros(m, m);
    for i in 0..m {
        for j in 0..m {
            g[(i, j)] = normals[i].dot(&normals[j]);
        }
    }
    let gi = g.try_inverse().unwrap_or_else(|| nalgebra::DMatrix::identity(m, m));
    // Dual vectors d_i = Σ_j N_j gi[j][i]: n_k · d_i = δ_ki.
    let duals: Vec<Vec3> = (0..m).map(|i| (0..m).map(|j| normals[j] * gi[(j, i)]).sum()).collect();
    let mut p = Mat3::zeros();
    for i in 0..m {
        p += duals[i] * normals[i].transpose();
    }
    (p, duals)
}

/// The node's filter for its active constraints, or `None` when none is active.
fn filter(st: &NodeState, constraints: &[NodeConstraint], shift: &[Vec3]) -> Option<Filter> {
    let list = active_normals(st, constraints);
    if list.is_empty() {
        return None;
    }
    let normals: Vec<Vec3> = list.iter().map(|x| x.1).collect();
    let (p, duals) = gram(&normals);
    // Normal part: n_i · v = target_i (absolute).
    let mut z = Vec3::zeros();
    for (i, &(j, _)) in list.iter().enumerate() {
        let k = &constraints[st.constraints[j]];
        z += duals[i] * (k.target + k.normal.dot(&(k.velocity + shift[k.other])));
    }
    match st.friction {
        Friction::Stick => {
            // Tangential velocity of the other side (mean over active constraints).
            let other = active_mean(st, constraints, |k| k.velocity + shift[k.other]);
            Some(Filter {
                s: Mat3::zeros(),
                z: z + (Mat3::identity() - p) * other,
            })
        }
        Friction::Slip(_) => Some(Filter {
            s: Mat3::identity() - p,
            z,
        }),
    }
}

/// Splits a node's constraint impulse into a multiplier per active normal (slot,
/// value, N·s) and the tangential rest.
fn split_impulse(st: &NodeState, constraints: &[NodeConstraint], j: &Vec3) -> (Vec<(usize, Real)>, Vec3) {
    let list = active_normals(st, constraints);
    let normals: Vec<Vec3> = list.iter().map(|x| x.1).collect();
    let (p, duals) = gram(&normals);
    let lambdas = list
        .iter()
        .zip(&duals)
        .map(|(&(slot, _), d)| (slot, d.dot(j)))
        .collect();
    (lambdas, (Mat3::identity() - p) * j)
}

/// Baraff & Witkin's modified preconditioned conjugate gradient: solves `A v = b` on
/// the free components with the filtered ones prescribed, `v = S v + z` per node.
/// Returns (iterations, converged).
fn filtered_pcg(
    a: &SymMatrix,
    precond: &dyn Fn(&[Real], &mut [Real]),
    b: &[Real],
    x: &mut [Real],
    nodes: &[NodeState],
    filters: &[Option<Filter>],
    settings: &ContactSettings,
) -> (usize, bool) {
    let n = b.len();
    let apply_s = |y: &mut [Real]| {
        for (st, f) in nodes.iter().zip(filters) {
            if let Some(f) = f {
                let w = f.s * v3(y, st.node);
                set3(y, st.node, &w);
            }
        }
    };
    for (st, f) in nodes.iter().zip(filters) {
        if let Some(f) = f {
            let w = f.s * v3(x, st.node) + f.z;
            set3(x, st.node, &w);
        }
    }
    let dot = |p: &[Real], q: &[Real]| p.iter().zip(q).map(|(a, b)| a * b).sum::<Real>();
    let mut r = vec![0.0; n];
    a.mul_vec(x, &mut r);
    r.iter_mut().zip(b).for_each(|(r, b)| *r = b - *r);
    apply_s(&mut r);
    let mut sb = b.to_vec();
    apply_s(&mut sb);
    let b_norm = dot(&sb, &sb).sqrt().max(dot(b, b).sqrt() * 1e-12).max(1e-300);
    let mut c = vec![0.0; n];
    precond(&r, &mut c);
    apply_s(&mut c);
    let mut d = c.clone();
    let mut delta = dot(&r, &c);
    let mut q = vec![0.0; n];
    for it in 0..=settings.max_iterations {
        let res = dot(&r, &r).sqrt() / b_norm;
        if !res.is_finite() {
            return (it, false);
        }
        if res <= settings.tolerance {
            return (it, true);
        }
        if it == settings.max_iterations {
            return (it, false);
        }
        a.mul_vec(&d, &mut q);
        apply_s(&mut q);
        let dq = dot(&d, &q);
        if dq <= 0.0 {
            return (it, false);
        }
        let alpha = delta / dq;
        for i in 0..n {
            x[i] += alpha * d[i];
            r[i] -= alpha * q[i];
        }
        precond(&r, &mut c);
        apply_s(&mut c);
        let delta_new = dot(&r, &c);
        let beta = delta_new / delta;
        delta = delta_new;
        for i in 0..n {
            d[i] = c[i] + beta * d[i];
        }
    }
    (settings.max_iterations, false)
}
