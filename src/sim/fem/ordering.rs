//! Fill-reducing ordering for the sparse Cholesky factor, on the node graph (a node's
//! three degrees of freedom share their neighbours, so the scalar matrix adds nothing
//! but nine times the entries): geometric nested dissection, minimum degree, and the
//! fill of a node order's factor to choose between them, each order expanded to three
//! degrees of freedom per node.
//!
//! A mesh's nodes are split at the median of one axis; the nodes of one half that
//! touch the other form the separator, numbered last (less those touching nothing
//! else of their own half), and each half is ordered the same way down to parts of
//! [`LEAF`] nodes, which minimum degree orders; of the three axes and the two sides,
//! the cut with the smallest separator is taken. For meshes (well-shaped, with
//! coordinates) this bounds the fill like George's nested dissection (O(n^{4/3}) in
//! 3D), well below what minimum degree reaches on large 3D meshes; `cargo run
//! --release --example bench -- table` and `bench step --ordering nd|amd`
//! compare the two.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd;

use super::{BlockPattern, SolveError};
use crate::sim::Vec3;

/// Parts of at most this many nodes are ordered by minimum degree. Measured on the
/// node graphs of `bench step` meshes (2026-12-21, the separators taken from one side
/// only): leaves of 64 / 128 / 256 / 512 nodes gave a 100K-element box's factor
/// 48.7M / 48.6M / 49.0M / 49.5M entries (the earlier order — the longest axis's
/// cut alone, separators kept whole, leaves of 48 numbered as they came — 55.8M).
const LEAF: usize = 128;

/// The nested-dissection order of the nodes: `order[k]` is the node numbered `k`.
pub fn nested_dissection(coords: &[Vec3], pattern: &BlockPattern) -> Vec<u32> {
    let n = coords.len();
    let mut nodes: Vec<u32> = (0..n as u32).collect();
    let mut order = Vec::with_capacity(n);
    let mut scratch = Scratch {
        mark: vec![0; n],
        stamp: 0,
        local: vec![u32::MAX; n],
    };
    dissect(&mut nodes, coords, pattern, &mut order, &mut scratch);
    debug_assert_eq!(order.len(), n);
    order
}

/// Per-node marks (a part's nodes carry the current stamp; stamps only grow) and
/// each leaf node's index in its leaf.
struct Scratch {
    mark: Vec<u32>,
    stamp: u32,
    local: Vec<u32>,
}

/// Orders `nodes`: a leaf by minimum degree, a larger part as its two halves and
/// then the separator between them. Of the cuts at the median of each axis, taking
/// either side's nodes that touch the other as the separator, the one with the
/// fewest separator nodes is kept (fill grows with the separators' sizes: against
/// only the longest axis's cut from one side, the factors of `bench step` meshes have
/// 13–20 % fewer entries).
fn dissect(nodes: &mut [u32], coords: &[Vec3], pattern: &BlockPattern, order: &mut Vec<u32>, s: &mut Scratch) {
    if nodes.len() <= LEAF {
        order_leaf(nodes, pattern, order, &mut s.local);
        return;
    }
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    for &i in nodes.iter() {
        lo = lo.inf(&coords[i as usize]);
        hi = hi.sup(&coords[i as usize]);
    }
    let mut best = ((hi - lo).imax(), false, usize::MAX);
    for axis in (0..3).filter(|&a| hi[a] > lo[a]) {
        for from_above in [false, true] {
            let (_, separator) = bisect(nodes, coords, pattern, axis, from_above, s);
            if nodes.len() - separator < best.2 {
                best = (axis, from_above, nodes.len() - separator);
            }
        }
    }
    let (left_end, separator) = bisect(nodes, coords, pattern, best.0, best.1, s);
    let (left, right) = nodes.split_at_mut(left_end);
    let (inner, separator) = right.split_at_mut(separator - left_end);
    let separator = separator.to_vec();
    dissect(left, coords, pattern, order, s);
    dissect(inner, coords, pattern, order, s);
    order.extend_from_slice(&separator);
}

/// Splits `nodes` at the median along `axis` (the upper half first when
/// `from_above`) and rearranges them as `[left | right | separator]`, returning the
/// ends of the first two: the separator is the right half's nodes touching the left,
/// less those with no neighbour in the rest of the right half (they join the left:
/// what remains still separates).
fn bisect(
    nodes: &mut [u32],
    coords: &[Vec3],
    pattern: &BlockPattern,
    axis: usize,
    from_above: bool,
    s: &mut Scratch,
) -> (usize, usize) {
    let mut left_end = nodes.len() / 2;
    nodes.select_nth_unstable_by(left_end, |a, b| {
        let o = coords[*a as usize][axis].total_cmp(&coords[*b as usize][axis]);
        if from_above { o.reverse() } else { o }
    });
    s.stamp += 1;
    let left = s.stamp;
    for &i in &nodes[..left_end] {
        s.mark[i as usize] = left;
    }
    // The right half's nodes touching the left, moved to the end.
    let mut separator = nodes.len();
    let mut k = left_end;
    while k < separator {
        if pattern.neighbours(nodes[k]).iter().any(|&j| s.mark[j as usize] == left) {
            separator -= 1;
            nodes.swap(k, separator);
        } else {
            k += 1;
        }
    }
    if left_end == separator {
        // Nothing on the right but the separator: it stays as it is.
        return (left_end, separator);
    }
    s.stamp += 1;
    let inner = s.stamp;
    for &i in &nodes[left_end..separator] {
        s.mark[i as usize] = inner;
    }
    // Each separator node is looked at once, from the first as the split left it.
    let first = separator;
    for k in first..nodes.len() {
        if !pattern
            .neighbours(nodes[k])
            .iter()
            .any(|&j| s.mark[j as usize] == inner)
        {
            // [left | inner | separator]: the node takes the inner part's first
            // place, whose node moves to the separator's first place.
            nodes.swap(k, separator);
            nodes.swap(separator, left_end);
            left_end += 1;
            separator += 1;
        }
    }
    (left_end, separator)
}

/// Appends `nodes` to `order` in faer's approximate minimum degree order of the
/// subgraph they induce (as they come, should it fail). `local` is `u32::MAX` for
/// every node on entry and exit.
fn order_leaf(nodes: &[u32], pattern: &BlockPattern, order: &mut Vec<u32>, local: &mut [u32]) {
    let n = nodes.len();
    for (k, &i) in nodes.iter().enumerate() {
        local[i as usize] = k as u32;
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    col_ptr.push(0usize);
    let mut row_idx = Vec::new();
    for &i in nodes {
        let start = row_idx.len();
        row_idx.extend(
            pattern
                .neighbours(i)
                .iter()
                .map(|&j| local[j as usize])
                .filter(|&k| k != u32::MAX)
                .map(|k| k as usize),
        );
        row_idx[start..].sort_unstable();
        col_ptr.push(row_idx.len());
    }
    for &i in nodes {
        local[i as usize] = u32::MAX;
    }
    match amd_order(n, &col_ptr, &row_idx) {
        Ok(fwd) => order.extend(fwd.iter().map(|&k| nodes[k])),
        Err(_) => order.extend_from_slice(nodes),
    }
}

/// Each node's place in `order` (`order[k]` the node numbered `k`), or `None` if
/// `order` is not a permutation of the `nodes` nodes.
pub(crate) fn places(order: &[u32], nodes: usize) -> Option<Vec<u32>> {
    const UNPLACED: u32 = u32::MAX;
    if order.len() != nodes {
        return None;
    }
    let mut place = vec![UNPLACED; nodes];
    for (k, &node) in order.iter().enumerate() {
        let slot = place.get_mut(node as usize)?;
        if *slot != UNPLACED {
            return None;
        }
        *slot = k as u32;
    }
    Some(place)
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
    let (col_ptr, row_idx) = node_graph(pattern);
    let fwd = amd_order(pattern.nodes, &col_ptr, &row_idx)?;
    Ok(fwd.into_iter().map(|i| i as u32).collect())
}

/// faer's approximate minimum degree order of the `n`-node graph with CSC adjacency
/// `col_ptr`, `row_idx` (sorted): `order[k]` is the node numbered `k`.
fn amd_order(n: usize, col_ptr: &[usize], row_idx: &[usize]) -> Result<Vec<usize>, SolveError> {
    let graph = SymbolicSparseColMatRef::new_checked(n, n, col_ptr, None, row_idx);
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
    Ok(fwd)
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
