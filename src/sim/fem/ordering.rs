//! Fill-reducing ordering for the sparse Cholesky factor, on the node graph (a node's
//! three degrees of freedom share their neighbours, so the scalar matrix adds nothing
//! but nine times the entries): geometric nested dissection, minimum degree, and the
//! fill of a node order's factor to choose between them, each order expanded to three
//! degrees of freedom per node.
//!
//! A mesh's nodes are split at the median of their longest extent; the nodes of one
//! half that touch the other form the separator, numbered last, and each half is
//! ordered the same way. For meshes (well-shaped, with coordinates) this bounds the
//! fill like George's nested dissection (O(n^{4/3}) in 3D), well below what minimum
//! degree reaches on large 3D meshes; `cargo run --release --example bench -- table`
//! compares the two.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd;

use super::{BlockPattern, SolveError};
use crate::sim::Vec3;

/// Below this many nodes a part is numbered as it is.
const LEAF: usize = 48;

/// The nested-dissection order of the nodes: `order[k]` is the node numbered `k`.
pub fn nested_dissection(coords: &[Vec3], pattern: &BlockPattern) -> Vec<u32> {
    let n = coords.len();
    let mut nodes: Vec<u32> = (0..n as u32).collect();
    let mut order = Vec::with_capacity(n);
    let mut mark = vec![0u32; n];
    let mut stamp = 0u32;
    // An explicit stack: (range start, range end) of `nodes`, and whether the range's
    // separator (stored after it) is pending.
    dissect(&mut nodes, coords, pattern, &mut order, &mut mark, &mut stamp);
    debug_assert_eq!(order.len(), n);
    order
}

fn dissect(
    nodes: &mut [u32],
    coords: &[Vec3],
    pattern: &BlockPattern,
    order: &mut Vec<u32>,
    mark: &mut [u32],
    stamp: &mut u32,
) {
    if nodes.len() <= LEAF {
        order.extend_from_slice(nodes);
        return;
    }
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    for &i in nodes.iter() {
        lo = lo.inf(&coords[i as usize]);
        hi = hi.sup(&coords[i as usize]);
    }
    let axis = (hi - lo).imax();
    let mid = nodes.len() / 2;
    nodes.select_nth_unstable_by(mid, |a, b| {
        coords[*a as usize][axis].total_cmp(&coords[*b as usize][axis])
    });
    *stamp += 1;
    let left_stamp = *stamp;
    for &i in &nodes[..mid] {
        mark[i as usize] = left_stamp;
    }
    // Separator: right-half nodes adjacent to the left half, moved to the end.
    let (left, right) = nodes.split_at_mut(mid);
    let mut end = right.len();
    let mut k = 0;
    while k < end {
        let i = right[k];
        if pattern.neighbours(i).iter().any(|&j| mark[j as usize] == left_stamp) {
            end -= 1;
            right.swap(k, end);
        } else {
            k += 1;
        }
    }
    // Leave the marks of this level behind before recursing (stamps only grow).
    let (inner, separator) = right.split_at_mut(end);
    let separator = separator.to_vec();
    dissect(left, coords, pattern, order, mark, stamp);
    dissect(inner, coords, pattern, order, mark, stamp);
    order.extend_from_slice(&separator);
}

/// Expands a node order to degrees of freedom: `(forward, inverse)` with
/// `forward[new] = old`.
pub fn dof_permutation(node_order: &[u32]) -> (Vec<usize>, Vec<usize>) {
    let n = 3 * node_order.len();
    let mut fwd = Vec::with_capacity(n);
    for &i in node_order {
        fwd.extend([3 * i as usize, 3 * i as usize + 1, 3 * i as usize + 2]);
    }
    let mut inv = vec![0; n];
    for (new, &old) in fwd.iter().enumerate() {
        inv[old] = new;
    }
    (fwd, inv)
}

/// The node graph of `pattern` with `usize` indices, as faer takes it.
fn node_graph(pattern: &BlockPattern) -> (Vec<usize>, Vec<usize>) {
    let (col_ptr, row_idx) = pattern.node_graph();
    (col_ptr.to_vec(), row_idx.iter().map(|&i| i as usize).collect())
}

fn out_of_memory<E>(_: E) -> SolveError {
    SolveError::Factorization("out of memory".into())
}

/// faer's approximate minimum degree on the node graph: `order[k]` is the node
/// numbered `k`. A node's three degrees of freedom have the same neighbours, so this
/// orders the scalar matrix as well as minimum degree on it does (which finds them
/// indistinguishable and numbers them together) on a ninth of the entries.
pub fn minimum_degree(pattern: &BlockPattern) -> Result<Vec<u32>, SolveError> {
    let n = pattern.nodes;
    let (col_ptr, row_idx) = node_graph(pattern);
    let graph = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
    let (mut fwd, mut inv) = (vec![0usize; n], vec![0usize; n]);
    let mut mem = MemBuffer::try_new(amd::order_scratch::<usize>(n, row_idx.len())).map_err(out_of_memory)?;
    amd::order(
        &mut fwd,
        &mut inv,
        graph,
        amd::Control::default(),
        MemStack::new(&mut mem),
    )
    .map_err(out_of_memory)?;
    Ok(fwd.into_iter().map(|i| i as u32).collect())
}

/// Node blocks of the Cholesky factor of `pattern`'s matrices in the node order
/// `order` (the lower triangle, diagonal blocks included): each block below the
/// diagonal is nine stored entries, each diagonal one six, so orders compare by it as
/// by the scalar factor's fill. Counted by walking each row's subtree of the
/// elimination tree (Liu), in time proportional to the count; `None` as soon as it
/// passes `budget`, so a poor order costs no more than the order it is compared with.
pub fn block_fill(pattern: &BlockPattern, order: &[u32], budget: Option<usize>) -> Option<usize> {
    const NONE: u32 = u32::MAX;
    let n = pattern.nodes;
    let mut position = vec![0u32; n];
    for (k, &node) in order.iter().enumerate() {
        position[node as usize] = k as u32;
    }
    let mut parent = vec![NONE; n];
    let mut visited = vec![NONE; n];
    let (mut count, budget) = (n, budget.unwrap_or(usize::MAX));
    for (k, &node) in order.iter().enumerate() {
        let k = k as u32;
        visited[k as usize] = k;
        for &neighbour in pattern.neighbours(node) {
            let mut i = position[neighbour as usize];
            // Row k of the factor: the path from each earlier neighbour up the
            // elimination tree to the first node already on it.
            while i < k && visited[i as usize] != k {
                visited[i as usize] = k;
                if parent[i as usize] == NONE {
                    parent[i as usize] = k;
                }
                count += 1;
                i = parent[i as usize];
            }
        }
        if count > budget {
            return None;
        }
    }
    Some(count)
}
