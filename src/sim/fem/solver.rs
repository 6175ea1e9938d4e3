//! Solving the implicit Euler system `A v = b` (A symmetric positive definite):
//! faer's sparse Cholesky with its symbolic analysis computed once per pattern, or a
//! Jacobi-preconditioned conjugate gradient.

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Side};

use super::SymMatrix;
use crate::sim::Real;

/// Which linear solver the implicit step uses.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum LinearSolver {
    /// Sparse Cholesky (faer): exact to round-off; the factorisation is reused while
    /// Δt, material and topology stay the same. Default.
    #[default]
    Direct,
    /// Conjugate gradient with a Jacobi preconditioner, warm-started from the previous
    /// velocities: no factorisation, memory linear in the mesh, accuracy set by
    /// `tolerance` (relative residual ‖b − Av‖/‖b‖).
    ConjugateGradient {
        /// Relative residual to stop at; default 1e-8.
        tolerance: Real,
        /// Iteration cap; default 2000. Not converging is an error.
        max_iterations: usize,
    },
}

impl LinearSolver {
    /// Conjugate gradient with the default tolerance 1e-8 and at most 2000 iterations.
    pub fn cg() -> Self {
        Self::ConjugateGradient {
            tolerance: 1e-8,
            max_iterations: 2000,
        }
    }
}

/// Why a solve failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// The matrix is not positive definite (or is singular) to working precision.
    #[error("the system matrix is not positive definite")]
    NotPositiveDefinite,
    /// The sparse factorisation could not run (e.g. out of memory).
    #[error("sparse factorisation failed: {0}")]
    Factorization(String),
    /// The iterative solver stopped before reaching its tolerance.
    #[error("conjugate gradient did not converge: relative residual {residual:e} after {iterations} iterations")]
    NotConverged { iterations: usize, residual: Real },
}

/// The fill-reducing ordering of the direct solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FillOrdering {
    /// Both orders below are found and the one whose factor of the node graph is
    /// smaller is kept ([`block_fill`], which predicts the scalar factor's fill
    /// exactly); only that one is analysed on the scalar matrix. Default. Measured:
    /// minimum degree wins on 10K-element tori and on shattered bodies (pieces
    /// joined by cut elements), nested dissection on whole 100K-element ones.
    ///
    /// [`block_fill`]: super::block_fill
    #[default]
    Auto,
    /// Geometric nested dissection of the mesh's nodes (see [`nested_dissection`]).
    ///
    /// [`nested_dissection`]: super::nested_dissection
    NestedDissection,
    /// faer's approximate minimum degree on the node graph ([`minimum_degree`]: the
    /// same fill as on the scalar matrix, found on a ninth of the entries).
    ///
    /// [`minimum_degree`]: super::minimum_degree
    MinimumDegree,
}

/// The symbolic Cholesky analysis of a pattern in a node order (elimination tree,
/// supernodes), computed once and shared by every numeric factorisation on it.
///
/// faer is handed the matrix already permuted, one triangle of it, in the order
/// eliminated: it would otherwise permute the full matrix itself in every analysis
/// and every numeric factorisation (an entry at a time, both triangles read), and
/// the permuted triangle is made here a node block at a time (measured on the 100K
/// explode: faer's permutation was 6 % of the run's CPU time).
#[derive(Debug)]
pub struct Analysis {
    symbolic: SymbolicCholesky<u32>,
    /// `fwd[k]` is the degree of freedom eliminated `k`-th.
    fwd: Vec<u32>,
    /// The permuted triangle the numeric factorisation reads (the lower for a
    /// supernodal factor, the upper for a simplicial one): its pattern, and for each
    /// entry where it is in the full matrix's values.
    side: Side,
    col_ptr: Vec<u32>,
    row_idx: Vec<u32>,
    source: Vec<u32>,
    /// Stored entries of the pattern analysed (its matrices' `values` length).
    pattern_nnz: usize,
}

impl Analysis {
    /// Stored entries of the numeric factor.
    pub fn len_val(&self) -> usize {
        self.symbolic.len_val()
    }

    /// Whether the factor is supernodal (else simplicial).
    pub fn is_supernodal(&self) -> bool {
        matches!(self.symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_))
    }

    /// Overwrites the `columns` right-hand sides in `x` (column-major) with the
    /// solutions of `L Lᵀ` in the original numbering.
    fn solve_in_place(&self, values: &[Real], x: &mut [Real], columns: usize) {
        let n = self.fwd.len();
        let par = solve_parallelism();
        let req = self.symbolic.solve_in_place_scratch::<Real>(columns, par);
        SOLVE_SCRATCH.with(|kept| {
            // Memory for a large solve (many columns: contact's response of a large
            // body) is not kept; a solve inside a solve (none is made) would find the
            // kept memory taken.
            let mut fresh = SolveScratch::default();
            let small = n * columns * size_of::<Real>() + req.size_bytes() <= KEPT_SOLVE_SCRATCH;
            let mut kept = kept.try_borrow_mut().ok().filter(|_| small);
            let scratch = kept.as_deref_mut().unwrap_or(&mut fresh);
            let (permuted, mem) = scratch.take(n * columns, req);
            for (p, x) in permuted.chunks_exact_mut(n).zip(x.chunks_exact(n)) {
                for (p, &old) in p.iter_mut().zip(&self.fwd) {
                    *p = x[old as usize];
                }
            }
            LltRef::new(&self.symbolic, values).solve_in_place_with_conj(
                Conj::No,
                MatMut::from_column_major_slice_mut(permuted, n, columns),
                par,
                MemStack::new(mem),
            );
            for (p, x) in permuted.chunks_exact(n).zip(x.chunks_exact_mut(n)) {
                for (&p, &old) in p.iter().zip(&self.fwd) {
                    x[old as usize] = p;
                }
            }
        });
    }
}

/// The memory a thread's solves permute their right-hand sides into and faer's
/// scratch for them, kept from solve to solve: a shattered body's thousands of small
/// fragments each solve every step, and the two allocations a solve made (one of
/// them aligned) were a fifth of their step (the 10K explode's 218 fragments under
/// 50 elements: 2.4–2.7 µs a body-step with them, 1.85–1.9 without).
#[derive(Default)]
struct SolveScratch {
    permuted: Vec<Real>,
    mem: Option<(StackReq, MemBuffer)>,
}

impl SolveScratch {
    /// `len` entries to permute into (their values stale) and scratch for `req`.
    fn take(&mut self, len: usize, req: StackReq) -> (&mut [Real], &mut MemBuffer) {
        if self.permuted.len() < len {
            self.permuted.resize(len, 0.0);
        }
        let fits = |kept: &StackReq| kept.size_bytes() >= req.size_bytes() && kept.align_bytes() >= req.align_bytes();
        if !self.mem.as_ref().is_some_and(|(kept, _)| fits(kept)) {
            self.mem = Some((req, MemBuffer::new(req)));
        }
        let (_, mem) = self.mem.as_mut().expect("made above");
        (&mut self.permuted[..len], mem)
    }
}

/// Most bytes of solve memory a thread keeps (8 MiB: a 100K-element body's
/// single right-hand side is under one; many columns at once are not kept).
const KEPT_SOLVE_SCRATCH: usize = 8 << 20;

thread_local! {
    static SOLVE_SCRATCH: std::cell::RefCell<SolveScratch> = Default::default();
}

/// The shared symbolic analysis of a pattern.
pub type SymbolicFactor = Arc<Analysis>;

/// A triangle of a permuted matrix as CSC column pointers, sorted row indices and
/// (if asked for) each entry's index in the full pattern's values.
type Triangle = (Vec<u32>, Vec<u32>, Vec<u32>);

/// The upper triangle and, if `lower`, the lower of `pattern`'s matrices permuted to
/// the node order `order` (`order[k]` the node eliminated `k`-th, `rank` its
/// inverse), in one pass over the nodes (each node's neighbours ranked and sorted
/// once for both); the upper with its sources if `upper_source`, the lower always.
fn permuted_triangles(
    pattern: &super::BlockPattern,
    order: &[u32],
    rank: &[u32],
    upper_source: bool,
    lower: bool,
) -> (Triangle, Option<Triangle>) {
    let n = pattern.nodes;
    // Each node's half of its neighbours, nine entries a block, six on the diagonal.
    let half = (pattern.nnz() + 3 * n) / 2;
    let triangle = |source: bool| -> Triangle {
        let mut col_ptr = Vec::with_capacity(3 * n + 1);
        col_ptr.push(0u32);
        (
            col_ptr,
            Vec::with_capacity(half),
            Vec::with_capacity(if source { half } else { 0 }),
        )
    };
    let mut up = triangle(upper_source);
    let mut low = if lower { triangle(true) } else { Default::default() };
    let mut near: Vec<(u32, u32)> = Vec::new();
    // A neighbour's three rows (and where they are in the full matrix's values).
    let block = |t: &mut Triangle, i: u32, at: u32, source: bool| {
        t.1.extend_from_slice(&[3 * i, 3 * i + 1, 3 * i + 2]);
        if source {
            t.2.extend_from_slice(&[at, at + 1, at + 2]);
        }
    };
    for (k, &j) in order.iter().enumerate() {
        let k = k as u32;
        near.clear();
        near.extend(
            pattern
                .neighbours(j)
                .iter()
                .enumerate()
                .map(|(slot, &i)| (rank[i as usize], slot as u32)),
        );
        near.sort_unstable();
        // The neighbours ranked before k, the node itself (the diagonal block), and
        // those ranked after.
        let split = near.partition_point(|&(r, _)| r < k);
        let own = near.get(split).filter(|&&(r, _)| r == k).map(|&(_, slot)| slot);
        let (before, after) = (&near[..split], &near[split + own.is_some() as usize..]);
        for c in 0..3u32 {
            let base = pattern.col_ptr[3 * j as usize + c as usize] as u32;
            // The upper triangle's column: the rows of the nodes before, then the
            // diagonal block's rows down to the diagonal.
            for &(i, slot) in before {
                block(&mut up, i, base + 3 * slot, upper_source);
            }
            if let Some(own) = own {
                for r in 0..=c {
                    up.1.push(3 * k + r);
                    if upper_source {
                        up.2.push(base + 3 * own + r);
                    }
                }
            }
            up.0.push(up.1.len() as u32);
            if lower {
                // The lower's: the diagonal block's rows from the diagonal, then the
                // rows of the nodes after.
                if let Some(own) = own {
                    for r in c..3 {
                        low.1.push(3 * k + r);
                        low.2.push(base + 3 * own + r);
                    }
                }
                for &(i, slot) in after {
                    block(&mut low, i, base + 3 * slot, true);
                }
                low.0.push(low.1.len() as u32);
            }
        }
    }
    (up, lower.then_some(low))
}

/// The symbolic factor of `pattern`'s matrices with the nodes eliminated in `order`
/// (`order[k]` the node eliminated `k`-th: a fill-reducing order such as
/// [`nested_dissection`](super::nested_dissection) or
/// [`minimum_degree`](super::minimum_degree)).
pub fn analyse(pattern: &super::BlockPattern, order: &[u32]) -> Result<SymbolicFactor, SolveError> {
    let dim = pattern.dim();
    if dim > u32::MAX as usize / 2 || pattern.nnz() > u32::MAX as usize {
        return Err(SolveError::Factorization("a pattern past 32-bit indices".into()));
    }
    let Some(rank) = super::ordering::places(order, pattern.nodes) else {
        return Err(SolveError::Factorization(format!(
            "the elimination order ({} entries) is not one of the {} nodes each",
            order.len(),
            pattern.nodes
        )));
    };
    let fwd: Vec<u32> = order.iter().flat_map(|&i| [3 * i, 3 * i + 1, 3 * i + 2]).collect();
    // faer's analysis reads the upper triangle, and so does a simplicial
    // factorisation, which faer may choose only below `SUPERNODAL_DIM`: there the
    // triangle is made with its sources once, for both. From `SUPERNODAL_DIM` on the
    // factorisation is supernodal (below) and reads the lower triangle, made in the
    // same pass.
    let maybe_simplicial = dim < SUPERNODAL_DIM;
    let (upper, made_lower) = permuted_triangles(pattern, order, &rank, maybe_simplicial, !maybe_simplicial);
    let (col_ptr, row_idx, _) = &upper;
    let sym = SymbolicSparseColMatRef::new_checked(dim, dim, col_ptr, None, row_idx);
    // Supernodal from `SUPERNODAL_DIM` on: faer picks the simplicial factorisation
    // where the factor's flops per entry are few (under 40), as on bodies fracture made
    // (cracks cut the graph, so little fills in), but a node's three degrees of freedom
    // make every supernode three columns wide or more and there the supernodal kernels
    // win (see `SUPERNODAL_DIM`).
    let params = CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: if dim >= SUPERNODAL_DIM {
            SupernodalThreshold::FORCE_SUPERNODAL
        } else {
            SupernodalThreshold::AUTO
        },
        ..Default::default()
    };
    let symbolic = factorize_symbolic_cholesky(sym, Side::Upper, SymmetricOrdering::Identity, params)
        .map_err(|e| SolveError::Factorization(format!("{e:?}")))?;
    // The supernodal factorisation reads the lower triangle, the simplicial the upper.
    let lower = matches!(symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_));
    let (col_ptr, row_idx, source) = match (lower, made_lower) {
        (true, Some(made)) => made,
        (false, _) if upper.2.len() == upper.1.len() => upper,
        // The triangle faer's choice reads, with its sources.
        _ => {
            let (upper, made_lower) = permuted_triangles(pattern, order, &rank, !lower, lower);
            made_lower.unwrap_or(upper)
        }
    };
    Ok(Arc::new(Analysis {
        symbolic,
        fwd,
        side: if lower { Side::Lower } else { Side::Upper },
        col_ptr,
        row_idx,
        source,
        pattern_nnz: pattern.nnz(),
    }))
}

/// Systems of at least this many degrees of freedom are factored supernodally whatever
/// faer's flop rule says. Timed on the 100K explode's bodies (each factorisation, one
/// run each way): its 60K-DOF remnants factor in 29–47 ms against 63–91 simplicial,
/// 1K–2K-DOF fragments in 0.8–1.3 ms against 1.2–2.3, for a third more factor entries;
/// below ~1K the two differ by microseconds, and faer's choice is kept.
const SUPERNODAL_DIM: usize = 1024;

/// A solver bound to one system matrix.
pub enum SystemSolver {
    /// A numeric Cholesky factor on a shared symbolic one.
    Direct {
        symbolic: SymbolicFactor,
        values: Vec<Real>,
    },
    /// The Jacobi preconditioner (inverse diagonal) and tolerances.
    Cg {
        inv_diag: Vec<Real>,
        tolerance: Real,
        max_iterations: usize,
    },
}

impl SystemSolver {
    /// Prepares to solve with `a`: factors it numerically on `symbolic` (required for
    /// the direct solver) or builds the preconditioner.
    pub fn new(a: &SymMatrix, kind: LinearSolver, symbolic: Option<&SymbolicFactor>) -> Result<Self, SolveError> {
        match kind {
            LinearSolver::Direct => {
                let symbolic = symbolic
                    .ok_or_else(|| SolveError::Factorization("no symbolic analysis".into()))?
                    .clone();
                let dim = a.pattern.dim();
                if a.values.len() != symbolic.pattern_nnz || dim != symbolic.fwd.len() {
                    return Err(SolveError::Factorization(
                        "the matrix is not on the pattern that was analysed".into(),
                    ));
                }
                let permuted: Vec<Real> = symbolic.source.iter().map(|&k| a.values[k as usize]).collect();
                let sym = SymbolicSparseColMatRef::new_checked(dim, dim, &symbolic.col_ptr, None, &symbolic.row_idx);
                let mat = SparseColMatRef::new(sym, &permuted);
                let mut values = Vec::new();
                values
                    .try_reserve_exact(symbolic.len_val())
                    .map_err(|_| SolveError::Factorization("out of memory".into()))?;
                values.resize(symbolic.len_val(), 0.0);
                let par = factor_parallelism(symbolic.len_val());
                let f = &symbolic.symbolic;
                let mut mem = MemBuffer::try_new(f.factorize_numeric_llt_scratch::<Real>(par, Default::default()))
                    .map_err(|_| SolveError::Factorization("out of memory".into()))?;
                f.factorize_numeric_llt(
                    &mut values,
                    mat,
                    symbolic.side,
                    Default::default(),
                    par,
                    MemStack::new(&mut mem),
                    Default::default(),
                )
                .map_err(|_| SolveError::NotPositiveDefinite)?;
                Ok(Self::Direct { symbolic, values })
            }
            LinearSolver::ConjugateGradient {
                tolerance,
                max_iterations,
            } => {
                let inv_diag = a
                    .diagonal()
                    .iter()
                    .map(|&d| {
                        if d > 0.0 {
                            Ok(1.0 / d)
                        } else {
                            Err(SolveError::NotPositiveDefinite)
                        }
                    })
                    .collect::<Result<_, _>>()?;
                Ok(Self::Cg {
                    inv_diag,
                    tolerance,
                    max_iterations,
                })
            }
        }
    }

    /// Stored entries of the Cholesky factor (0 for CG): its memory is 8 bytes each.
    pub fn factor_nnz(&self) -> usize {
        match self {
            Self::Direct { values, .. } => values.len(),
            Self::Cg { .. } => 0,
        }
    }

    /// Solves `a x = b`; `x` holds the initial guess for CG on entry. Returns the
    /// iteration count (0 for the direct solver).
    pub fn solve(&self, a: &SymMatrix, b: &[Real], x: &mut [Real]) -> Result<usize, SolveError> {
        match self {
            Self::Direct { .. } => {
                x.copy_from_slice(b);
                self.apply_inverse(x);
                Ok(0)
            }
            Self::Cg {
                inv_diag,
                tolerance,
                max_iterations,
            } => pcg(
                a,
                |r, z| z.iter_mut().zip(r).zip(inv_diag).for_each(|((z, r), d)| *z = r * d),
                b,
                x,
                *tolerance,
                *max_iterations,
            ),
        }
    }

    /// Solves `a x = b` by conjugate gradient preconditioned with this solver's factor
    /// of a *nearby* matrix (e.g. last step's corotated system): a few iterations when
    /// the matrices are close. `x` is the initial guess. Errors if not converged.
    pub fn solve_nearby(
        &self,
        a: &SymMatrix,
        b: &[Real],
        x: &mut [Real],
        tolerance: Real,
        max_iterations: usize,
    ) -> Result<usize, SolveError> {
        pcg(
            a,
            |r, z| {
                z.copy_from_slice(r);
                self.apply_inverse(z);
            },
            b,
            x,
            tolerance,
            max_iterations,
        )
    }

    /// Overwrites the `columns` right-hand sides in `x` (column-major, `a`'s dimension
    /// each) with `A⁻¹` applied to them: one multi-column triangular solve with the
    /// factor (direct; when the factor is an earlier step's, this is the nearby
    /// matrix's inverse), or a Jacobi-preconditioned CG per column (CG; a column that
    /// misses the tolerance keeps its best iterate).
    pub(crate) fn inverse_columns(&self, a: &SymMatrix, x: &mut [Real], columns: usize) {
        let n = a.pattern.dim();
        match self {
            Self::Direct { symbolic, values } => symbolic.solve_in_place(values, x, columns),
            Self::Cg {
                inv_diag,
                tolerance,
                max_iterations,
            } => {
                for col in x.chunks_exact_mut(n) {
                    let b = col.to_vec();
                    col.iter_mut().zip(&b).zip(inv_diag).for_each(|((x, b), d)| *x = b * d);
                    let jacobi = |r: &[Real], z: &mut [Real]| {
                        z.iter_mut().zip(r).zip(inv_diag).for_each(|((z, r), d)| *z = r * d)
                    };
                    // Not converging leaves the last iterate: still a fair response.
                    let _ = pcg(a, jacobi, &b, col, *tolerance, *max_iterations);
                }
            }
        }
    }

    fn apply_inverse(&self, x: &mut [Real]) {
        if let Self::Direct { symbolic, values } = self {
            symbolic.solve_in_place(values, x, 1);
        }
    }
}

/// Triangular solves run on one thread: they are memory-bound and short (a
/// millisecond at 10K elements), and handing each to a thread pool cost more than it
/// saved (measured: on 2 cores a resting 2K torus spent 9 ms of a 13 ms step with
/// the pool's threads waking and yielding around factor-preconditioned iterations).
fn solve_parallelism() -> faer::Par {
    faer::Par::Seq
}

/// Factors below this many stored entries (80 MB) are factorised on one thread.
/// Measured on 2 cores (2026-12-18, two runs each): with faer's pool the notched bar's
/// refactorisations (1.7M-entry factors; `bench notched_bar --res 6`) took 27.7 / 27.5
/// ms per step against 13.3 / 13.9 on one thread, the soft 10K torus drop's mean step
/// 97 / 95 ms against 83 / 80, and the 100K torus's 47M-entry factor the same either
/// way (1.6–1.7 s); machines with more cores may gain from the pool sooner.
const PARALLEL_FACTOR_ENTRIES: usize = 10_000_000;

/// The parallelism of a numeric factorisation with `entries` stored entries: one
/// thread unless the factor is large ([`PARALLEL_FACTOR_ENTRIES`]), else faer's
/// global setting.
fn factor_parallelism(entries: usize) -> faer::Par {
    if entries < PARALLEL_FACTOR_ENTRIES {
        faer::Par::Seq
    } else {
        faer::get_global_parallelism()
    }
}

fn dot(a: &[Real], b: &[Real]) -> Real {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Preconditioned conjugate gradient; `precond(r, z)` sets `z = P⁻¹ r`.
pub(crate) fn pcg(
    a: &SymMatrix,
    precond: impl Fn(&[Real], &mut [Real]),
    b: &[Real],
    x: &mut [Real],
    tol: Real,
    max_it: usize,
) -> Result<usize, SolveError> {
    let n = b.len();
    let b_norm = dot(b, b).sqrt();
    if b_norm == 0.0 {
        x.iter_mut().for_each(|v| *v = 0.0);
        return Ok(0);
    }
    let mut r = vec![0.0; n];
    a.mul_vec(x, &mut r);
    r.iter_mut().zip(b).for_each(|(ri, bi)| *ri = bi - *ri);
    let mut z = vec![0.0; n];
    precond(&r, &mut z);
    let mut p = z.clone();
    let mut ap = vec![0.0; n];
    let mut rz = dot(&r, &z);
    for it in 0..=max_it {
        let res = dot(&r, &r).sqrt() / b_norm;
        if !res.is_finite() {
            return Err(SolveError::NotPositiveDefinite);
        }
        if res <= tol {
            return Ok(it);
        }
        if it == max_it {
            return Err(SolveError::NotConverged {
                iterations: it,
                residual: res,
            });
        }
        a.mul_vec(&p, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            return Err(SolveError::NotPositiveDefinite);
        }
        let alpha = rz / pap;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        precond(&r, &mut z);
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
    }
    unreachable!("the loop returns at it == max_it")
}
