//! Fill-reducing ordering for the sparse Cholesky factor: geometric nested dissection
//! of the node graph, expanded to three degrees of freedom per node.
//!
//! A mesh's nodes are split at the median of their longest extent; the nodes of one
//! half that touch the other form the separator, numbered last, and each half is
//! ordered the same way. For meshes (well-shaped, with coordinates) this bounds the
//! fill like George's nested dissection (O(n^{4/3}) in 3D), well below what minimum
//! degree reaches on large 3D meshes; `cargo run --release --example bench -- table`
//! compares the two.

use super::BlockPattern;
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
