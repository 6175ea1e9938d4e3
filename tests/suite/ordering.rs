//! Fill-reducing orders of the direct solver, found on the node graph: its factor's
//! fill predicts the scalar factor's exactly, minimum degree on nodes fills the
//! factor as little as on the scalar matrix, nested dissection numbers every node
//! once and fills a 3D lattice's factor well below minimum degree, and `Auto` keeps
//! the smaller of the two orders. The pattern they order is each node's neighbours,
//! once each, and the block slots assembly adds into name them.

use bevy_fracture::sim::fem::{
    BlockPattern, FillOrdering, analyse, block_fill, dof_permutation, minimum_degree, nested_dissection,
};
use bevy_fracture::sim::mesh::{Resolution, box_lattice, torus};
use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, TetMesh, Vec3};
use faer::perm::PermRef;
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{CholeskySymbolicParams, SymmetricOrdering, factorize_symbolic_cholesky};

fn mesh() -> TetMesh {
    torus(0.5, 0.2, Resolution::TargetTets(3000)).unwrap()
}

/// Entries of the scalar factor's lower triangle (a simplicial analysis, which stores
/// exactly the structural non-zeros) in the node order `order`.
fn scalar_fill(pattern: &BlockPattern, order: &[u32]) -> usize {
    let (fwd, inv) = dof_permutation(order);
    let (n, rows) = (pattern.dim(), pattern.row_indices());
    let sym = SymbolicSparseColMatRef::new_checked(n, n, &pattern.col_ptr, None, &rows);
    let params = CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SIMPLICIAL,
        ..Default::default()
    };
    let ordering = SymmetricOrdering::Custom(PermRef::new_checked(&fwd, &inv, n));
    factorize_symbolic_cholesky(sym, faer::Side::Lower, ordering, params)
        .unwrap()
        .len_val()
}

#[test]
fn the_node_graphs_fill_predicts_the_scalar_factors_fill_exactly() {
    let mesh = mesh();
    let pattern = BlockPattern::from_elements(mesh.node_count(), mesh.tets());
    let n = pattern.nodes;
    let orders = [
        ("nested dissection", nested_dissection(mesh.nodes(), &pattern)),
        ("minimum degree", minimum_degree(&pattern).unwrap()),
        ("identity", (0..n as u32).collect()),
    ];
    for (name, order) in orders {
        let blocks = block_fill(&pattern, &order, None).unwrap();
        // Nine entries per block below the diagonal, six in each diagonal block.
        assert_eq!(9 * blocks - 3 * n, scalar_fill(&pattern, &order), "{name}");
        // Counting stops once past a budget (the fill of the order compared with).
        assert_eq!(block_fill(&pattern, &order, Some(blocks)), Some(blocks), "{name}");
        assert_eq!(block_fill(&pattern, &order, Some(blocks - 1)), None, "{name}");
    }
}

#[test]
fn minimum_degree_on_the_node_graph_fills_the_factor_as_little_as_on_the_scalar_matrix() {
    let mesh = mesh();
    let pattern = BlockPattern::from_elements(mesh.node_count(), mesh.tets());
    let on_nodes = analyse(&pattern, &minimum_degree(&pattern).unwrap()).unwrap().len_val();
    // faer's own minimum degree on the scalar matrix, analysed by faer.
    let (n, rows) = (pattern.dim(), pattern.row_indices());
    let sym = SymbolicSparseColMatRef::new_checked(n, n, &pattern.col_ptr, None, &rows);
    let params = CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
        ..Default::default()
    };
    let on_scalars = factorize_symbolic_cholesky(sym, faer::Side::Lower, SymmetricOrdering::Amd, params)
        .unwrap()
        .len_val();
    let ratio = on_nodes as f64 / on_scalars as f64;
    eprintln!("factor entries: node graph {on_nodes}, scalar matrix {on_scalars} ({ratio:.4})");
    assert!((ratio - 1.0).abs() < 0.02, "ratio {ratio}");
}

#[test]
fn auto_keeps_the_order_whose_factor_is_smaller() {
    let fill = |ordering| {
        let settings = BodySettings {
            ordering,
            ..Default::default()
        };
        let mut body = Body::new(mesh(), ElasticMaterial::new(1e7, 0.3, 1000.0), settings).unwrap();
        body.step(1e-3).unwrap();
        body.factor_nnz()
    };
    let (nd, amd, auto) = (
        fill(FillOrdering::NestedDissection),
        fill(FillOrdering::MinimumDegree),
        fill(FillOrdering::Auto),
    );
    eprintln!("factor entries: nested dissection {nd}, minimum degree {amd}, auto {auto}");
    assert_ne!(nd, amd, "the test needs orders that differ");
    assert_eq!(auto, nd.min(amd));
}

#[test]
fn nested_dissection_numbers_every_node_once_and_fills_a_lattice_well_below_minimum_degree() {
    // A 2:1:1 box of 18 × 9 × 9 cells (the benchmark's 10K-element box): on 3D
    // meshes, small separators numbered last bound the fill below what minimum degree
    // reaches (measured: 139,906 blocks against 162,140, 0.86; cutting only the
    // longest axis from one side, leaves numbered as they came: 164,078, 1.01).
    let mesh = box_lattice(Vec3::zeros(), Vec3::new(2.0, 1.0, 1.0), [18, 9, 9]).unwrap();
    let pattern = BlockPattern::from_elements(mesh.node_count(), mesh.tets());
    let order = nested_dissection(mesh.nodes(), &pattern);
    let mut seen = vec![false; mesh.node_count()];
    for &i in &order {
        assert!(!seen[i as usize], "node {i} numbered twice");
        seen[i as usize] = true;
    }
    assert_eq!(order.len(), mesh.node_count(), "every node numbered");
    let nd = block_fill(&pattern, &order, None).unwrap();
    let amd = block_fill(&pattern, &minimum_degree(&pattern).unwrap(), None).unwrap();
    let ratio = nd as f64 / amd as f64;
    eprintln!("factor blocks: nested dissection {nd}, minimum degree {amd} ({ratio:.3})");
    assert!(
        ratio < 0.9,
        "nested dissection fills {ratio:.3} of minimum degree's factor"
    );
}

#[test]
fn the_factor_in_any_elimination_order_solves_the_system_in_the_bodys_numbering() {
    // faer is handed the matrix already permuted (one triangle, in elimination
    // order), and the solve permutes in and out itself: a wrong permutation leaves
    // errors of order one (the solution's own size).
    use crate::boxed;
    use bevy_fracture::sim::MassModel;
    use bevy_fracture::sim::fem::{LinearSolver, SymMatrix, SystemSolver};
    for (mesh, supernodal) in [
        (boxed([1.0, 0.5, 0.5], [3, 2, 2]), false),
        (boxed([1.0, 0.5, 0.5], [8, 4, 4]), true),
    ] {
        let settings = BodySettings {
            mass: MassModel::Consistent,
            ..Default::default()
        };
        let body = Body::new(mesh, ElasticMaterial::new(1e7, 0.3, 1000.0), settings).unwrap();
        let pattern = body.stiffness().pattern.clone();
        let n = pattern.nodes;
        // A = M + Δt² K at Δt = 1 ms: what a step solves.
        let mut a = SymMatrix::zeros(pattern.clone());
        for (k, v) in a.values.iter_mut().enumerate() {
            *v = body.mass_matrix().values[k] + 1e-6 * body.stiffness().values[k];
        }
        let x_true: Vec<f64> = (0..3 * n).map(|i| ((i * 7919) % 101) as f64 / 50.0 - 1.0).collect();
        let mut b = vec![0.0; 3 * n];
        a.mul_vec(&x_true, &mut b);
        let orders = [
            ("nested dissection", nested_dissection(body.mesh().nodes(), &pattern)),
            ("minimum degree", minimum_degree(&pattern).unwrap()),
            ("reversed", (0..n as u32).rev().collect()),
        ];
        for (name, order) in orders {
            let analysis = analyse(&pattern, &order).unwrap();
            assert_eq!(analysis.is_supernodal(), supernodal, "{name}: {n} nodes");
            let solver = SystemSolver::new(&a, LinearSolver::Direct, Some(&analysis)).unwrap();
            let mut x = vec![0.0; 3 * n];
            solver.solve(&a, &b, &mut x).unwrap();
            let err = x.iter().zip(&x_true).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
            assert!(err < 1e-10, "{name}, {n} nodes: error {err:e}");
        }
    }
}

#[test]
fn an_order_that_is_not_a_permutation_or_a_matrix_on_another_pattern_is_a_typed_error() {
    use bevy_fracture::sim::fem::{LinearSolver, SolveError, SymMatrix, SystemSolver};
    let mesh = mesh();
    let pattern = BlockPattern::from_elements(mesh.node_count(), mesh.tets());
    let n = pattern.nodes as u32;
    let mut repeated: Vec<u32> = (0..n).collect();
    repeated[1] = 0;
    for (name, order) in [
        ("a node twice", repeated),
        ("too short", (0..n - 1).collect()),
        ("out of range", (1..=n).collect()),
    ] {
        assert!(
            matches!(analyse(&pattern, &order), Err(SolveError::Factorization(_))),
            "{name}"
        );
    }
    let analysis = analyse(&pattern, &minimum_degree(&pattern).unwrap()).unwrap();
    let other = crate::boxed([1.0, 0.5, 0.5], [3, 2, 2]);
    let other = std::sync::Arc::new(BlockPattern::from_elements(other.node_count(), other.tets()));
    let a = SymMatrix::zeros(other);
    assert!(matches!(
        SystemSolver::new(&a, LinearSolver::Direct, Some(&analysis)),
        Err(SolveError::Factorization(_))
    ));
}

/// The pattern every matrix of a body is assembled on: each node's column lists, in
/// increasing order and once each, exactly the nodes it shares an element with, and
/// the block slots found while the pattern is built (where assembly adds an
/// element's sixteen blocks) name, for each of an element's node pairs, the row node
/// in the column node's list — the slots a search of each list finds. On a lattice
/// and on a split mesh, whose node copies share elements in fewer ways.
#[test]
fn each_elements_block_slots_name_its_nodes_in_the_pattern_it_is_assembled_on() {
    use bevy_fracture::sim::fracture::split;
    let lattice = box_lattice(Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0), [4, 4, 4]).unwrap();
    let n = Vec3::new(1.0, -0.2, -0.1).normalize();
    let plane = |p: &Vec3| p.x - 0.335 - 0.2 * p.y - 0.1 * p.z;
    let mut cuts = crate::seed_crack(&lattice, plane, &n);
    cuts.cut_through(&lattice, &n);
    let cracked = split(&lattice, &cuts).unwrap().mesh;
    assert!(
        cracked.node_count() > lattice.node_count(),
        "the crack made node copies"
    );
    for (name, mesh) in [("lattice", &lattice), ("split", &cracked)] {
        let (pattern, slots) = BlockPattern::with_element_slots(mesh.node_count(), mesh.tets());
        let mut near = vec![std::collections::BTreeSet::new(); mesh.node_count()];
        for t in mesh.tets() {
            for &a in t {
                near[a as usize].extend(t.iter().copied());
            }
        }
        for (j, expected) in near.iter().enumerate() {
            let list = pattern.neighbours(j as u32);
            assert!(
                list.iter().copied().eq(expected.iter().copied()),
                "{name}: node {j}'s column"
            );
        }
        assert_eq!(slots.len(), mesh.tet_count());
        for (t, s) in mesh.tets().iter().zip(&slots) {
            assert_eq!(*s, pattern.element_slots(t), "{name}: the searched slots");
            for b in 0..4 {
                for a in 0..4 {
                    assert_eq!(pattern.neighbours(t[b])[s[4 * b + a] as usize], t[a], "{name}");
                }
            }
        }
    }
}
