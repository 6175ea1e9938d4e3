//! Global sparse matrices with 3×3 node blocks, stored as a full symmetric CSC pattern
//! so faer can factor them and a matrix–vector product is one pass.
//!
//! Column `3j + c` holds, for each node `i` adjacent to node `j` (sorted, `j` included),
//! the three rows `3i, 3i+1, 3i+2`. Every matrix of a body (stiffness, mass, the
//! implicit Euler system) shares one pattern, so they combine entry by entry.

use std::sync::Arc;

use crate::sim::{Mat3, Real};

/// The sparsity of every node-block matrix of a mesh.
#[derive(Debug)]
pub struct BlockPattern {
    /// Node count; the matrices are `3n × 3n`.
    pub nodes: usize,
    /// CSC column pointers, `3n + 1` entries. Column `3j + c`'s rows are three a
    /// neighbour of node `j`, in order ([`BlockPattern::rows`]): they are not stored
    /// (a 56K-element body's would be 35 MB, written in every rebuild and read in
    /// every product).
    pub col_ptr: Vec<usize>,
    adj_ptr: Vec<usize>,
    adj: Vec<u32>,
}

impl BlockPattern {
    /// The pattern of node pairs that share an element.
    pub fn from_elements(nodes: usize, tets: &[[u32; 4]]) -> Self {
        Self::with_element_slots(nodes, tets).0
    }

    /// [`BlockPattern::from_elements`] with every element's
    /// [`BlockPattern::element_slots`], found while each column is built (where its
    /// elements are at hand) rather than searched for afterwards: a 61K-element
    /// remnant's pattern and slots in 4.3 ms against 8.2 (medians of 15).
    pub fn with_element_slots(nodes: usize, tets: &[[u32; 4]]) -> (Self, Vec<[u32; 16]>) {
        // Each column node's rows (with repeats), bucketed by a counting sort, then
        // each column's distinct rows kept (marked by the column they were last met
        // in) and sorted: a neighbour is met once for each element the two share, so
        // most rows are repeats (sorting them all took 6.3 ms against 2.2 on a 61K-
        // element remnant of the 100K explode, 6.5 against 1.5 on the 96K lattice).
        let mut start = vec![0usize; nodes + 1];
        for t in tets {
            for &b in t {
                start[b as usize + 1] += 4;
            }
        }
        for j in 0..nodes {
            start[j + 1] += start[j];
        }
        let mut fill = start.clone();
        let mut rows = vec![0u32; start[nodes]];
        // Where each element's four groups of rows are, one a node.
        let mut groups = vec![[0usize; 4]; tets.len()];
        for (e, t) in tets.iter().enumerate() {
            for (b, &n) in t.iter().enumerate() {
                let at = &mut fill[n as usize];
                rows[*at..*at + 4].copy_from_slice(t);
                groups[e][b] = *at;
                *at += 4;
            }
        }
        let mut adj_ptr = vec![0usize; nodes + 1];
        let mut adj: Vec<u32> = Vec::with_capacity(rows.len() / 2);
        let mut met_in = vec![u32::MAX; nodes];
        // Each row node's slot in the column being built.
        let mut slot_of = vec![0u32; nodes];
        for j in 0..nodes {
            let first = adj.len();
            for &i in &rows[start[j]..start[j + 1]] {
                if met_in[i as usize] != j as u32 {
                    met_in[i as usize] = j as u32;
                    adj.push(i);
                }
            }
            adj[first..].sort_unstable();
            adj_ptr[j + 1] = adj.len();
            // The column's rows, read, become their slots in it.
            for (slot, &i) in adj[first..].iter().enumerate() {
                slot_of[i as usize] = slot as u32;
            }
            for row in &mut rows[start[j]..start[j + 1]] {
                *row = slot_of[*row as usize];
            }
        }
        let element_slots = groups
            .iter()
            .map(|g| {
                let mut s = [0u32; 16];
                for (b, &at) in g.iter().enumerate() {
                    s[4 * b..4 * b + 4].copy_from_slice(&rows[at..at + 4]);
                }
                s
            })
            .collect();
        let mut col_ptr = Vec::with_capacity(3 * nodes + 1);
        col_ptr.push(0);
        for j in 0..nodes {
            let block_rows = 3 * (adj_ptr[j + 1] - adj_ptr[j]);
            for c in 1..=3 {
                col_ptr.push(col_ptr[3 * j] + c * block_rows);
            }
        }
        let pattern = Self {
            nodes,
            col_ptr,
            adj_ptr,
            adj,
        };
        (pattern, element_slots)
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.col_ptr[3 * self.nodes]
    }

    /// The rows of column `col`'s entries, in order (sorted): `3i, 3i + 1, 3i + 2`
    /// for each neighbour `i` of node `col / 3`.
    pub fn rows(&self, col: usize) -> impl Iterator<Item = usize> + '_ {
        self.neighbours((col / 3) as u32)
            .iter()
            .flat_map(|&i| [3 * i as usize, 3 * i as usize + 1, 3 * i as usize + 2])
    }

    /// The position in `values` of column `col`'s diagonal entry (`None` only for a
    /// node in no element, which a [`crate::sim::TetMesh`] does not have).
    pub fn diagonal_entry(&self, col: usize) -> Option<usize> {
        let j = (col / 3) as u32;
        let slot = self.block_slot(j, j)?;
        Some(self.col_ptr[col] + 3 * slot as usize + col % 3)
    }

    /// Every column's rows (CSC row indices, sorted within each column): for
    /// handing the pattern to a sparse solver as is.
    pub fn row_indices(&self) -> Vec<usize> {
        (0..self.dim()).flat_map(|col| self.rows(col)).collect()
    }

    /// Dimension `3n`.
    pub fn dim(&self) -> usize {
        3 * self.nodes
    }

    /// The node graph (nodes sharing an element, each with itself) in CSC form:
    /// column pointers and sorted row indices, one entry per node block.
    pub fn node_graph(&self) -> (&[usize], &[u32]) {
        (&self.adj_ptr, &self.adj)
    }

    /// The nodes adjacent to node `j` (sharing an element with it, `j` included).
    pub fn neighbours(&self, j: u32) -> &[u32] {
        &self.adj[self.adj_ptr[j as usize]..self.adj_ptr[j as usize + 1]]
    }

    /// Position of row node `i` in the adjacency of column node `j`.
    pub fn block_slot(&self, i: u32, j: u32) -> Option<u32> {
        let list = &self.adj[self.adj_ptr[j as usize]..self.adj_ptr[j as usize + 1]];
        list.binary_search(&i).ok().map(|p| p as u32)
    }

    /// The sixteen block slots of an element, indexed `[4 * b + a]` for row node `a`
    /// and column node `b`; precomputed so re-assembly does no searching.
    pub fn element_slots(&self, t: &[u32; 4]) -> [u32; 16] {
        let mut s = [0u32; 16];
        for b in 0..4 {
            for a in 0..4 {
                s[4 * b + a] = self
                    .block_slot(t[a], t[b])
                    .expect("element nodes are adjacent in their own pattern");
            }
        }
        s
    }
}

/// A symmetric matrix on a [`BlockPattern`] (both triangles stored).
#[derive(Debug, Clone)]
pub struct SymMatrix {
    /// The shared pattern.
    pub pattern: Arc<BlockPattern>,
    /// Values, column by column ([`BlockPattern::col_ptr`], [`BlockPattern::rows`]).
    pub values: Vec<Real>,
}

impl SymMatrix {
    /// The zero matrix on `pattern`.
    pub fn zeros(pattern: Arc<BlockPattern>) -> Self {
        let values = vec![0.0; pattern.nnz()];
        Self { pattern, values }
    }

    /// Adds the 3×3 block `m` at (row node `i`, column node `j`), `slot` being `i`'s
    /// position in `j`'s adjacency ([`BlockPattern::block_slot`]).
    #[inline]
    pub fn add_block(&mut self, j: u32, slot: u32, m: &Mat3) {
        for c in 0..3 {
            let base = self.pattern.col_ptr[3 * j as usize + c] + 3 * slot as usize;
            for r in 0..3 {
                self.values[base + r] += m[(r, c)];
            }
        }
    }

    /// `y = A x`.
    pub fn mul_vec(&self, x: &[Real], y: &mut [Real]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        let p = &self.pattern;
        // Column by column as the scalar product would go, its rows read from the
        // node blocks (three rows a neighbour): the values and a node index a block,
        // half the memory of the values and a row index an entry (a large body's
        // product streams tens of megabytes).
        for j in 0..p.nodes {
            let near = p.neighbours(j as u32);
            for c in 0..3 {
                let col = 3 * j + c;
                let xc = x[col];
                if xc == 0.0 {
                    continue;
                }
                let values = &self.values[p.col_ptr[col]..p.col_ptr[col + 1]];
                for (&i, v) in near.iter().zip(values.chunks_exact(3)) {
                    let i = 3 * i as usize;
                    y[i] += v[0] * xc;
                    y[i + 1] += v[1] * xc;
                    y[i + 2] += v[2] * xc;
                }
            }
        }
    }

    /// The diagonal.
    pub fn diagonal(&self) -> Vec<Real> {
        let p = &self.pattern;
        (0..p.dim())
            .map(|col| p.diagonal_entry(col).map_or(0.0, |k| self.values[k]))
            .collect()
    }

    /// `½ xᵀ A x`.
    pub fn half_quadratic_form(&self, x: &[Real]) -> Real {
        let mut y = vec![0.0; x.len()];
        self.mul_vec(x, &mut y);
        0.5 * x.iter().zip(&y).map(|(a, b)| a * b).sum::<Real>()
    }

    /// Dense copy, for tests on small meshes.
    pub fn to_dense(&self) -> nalgebra::DMatrix<Real> {
        let p = &self.pattern;
        let mut d = nalgebra::DMatrix::zeros(p.dim(), p.dim());
        for col in 0..p.dim() {
            for (k, row) in (p.col_ptr[col]..p.col_ptr[col + 1]).zip(p.rows(col)) {
                d[(row, col)] = self.values[k];
            }
        }
        d
    }
}
