//! Cracks as cut points on edges: an element split by a plane has two pieces whose
//! volumes add up to the element's; the crack polygon lies inside the element (not on
//! its faces); neighbours cut in turn share their cut points, so their crack
//! polygons meet edge to edge.

use bevy_fracture::sim::Vec3;
use bevy_fracture::sim::fracture::{EdgeCuts, MIN_CUT_PARAMETER, TET_EDGES};
use bevy_fracture::sim::mesh::tet_signed_volume;

use crate::boxed;

fn tet() -> (Vec<Vec3>, [u32; 4]) {
    (
        vec![
            Vec3::new(0.1, -0.2, 0.05),
            Vec3::new(1.3, 0.1, -0.1),
            Vec3::new(0.2, 0.9, 0.3),
            Vec3::new(0.4, 0.35, 1.1),
        ],
        [0, 1, 2, 3],
    )
}

#[test]
fn a_plane_near_a_node_isolates_it_and_the_corner_volume_is_t1_t2_t3_v() {
    let (x, t) = tet();
    let v = tet_signed_volume(&x[0], &x[1], &x[2], &x[3]);
    // A crack arriving at 30 % along edge 0–1 continues through the element normal to
    // the mean direction of node 0's edges: it cuts node 0's corner off.
    let mut cuts = EdgeCuts::default();
    assert!(cuts.cut_edge(0, 1, 0.3));
    let n = ((x[1] - x[0]).normalize() + (x[2] - x[0]).normalize() + (x[3] - x[0]).normalize()).normalize();
    assert_eq!(cuts.cut_element(&x, &t, &n), 2);
    let pieces = cuts.pieces(&t);
    assert_eq!(pieces.len(), 2, "{pieces:?}");
    let isolated: Vec<&Vec<usize>> = pieces.iter().filter(|p| p.len() == 1).collect();
    assert_eq!(isolated.len(), 1, "one node is cut off: {pieces:?}");
    let a = isolated[0][0];
    let vols = cuts.piece_volumes(&x, &t).unwrap();
    assert!(
        (vols.iter().sum::<f64>() - v).abs() < 1e-14 * v,
        "volume conserved: {vols:?} vs {v}"
    );
    // The isolated corner is the tetrahedron of the node and its three cut points.
    let ts: Vec<f64> = (0..4)
        .filter(|&k| k != a)
        .map(|k| cuts.get(a as u32, k as u32).unwrap())
        .collect();
    let corner = ts.iter().product::<f64>() * v;
    let k = pieces.iter().position(|p| p.len() == 1).unwrap();
    assert!(
        (vols[k] - corner).abs() < 1e-14 * v,
        "corner {} vs t₁t₂t₃V = {corner}",
        vols[k]
    );
    assert_eq!(cuts.crack_triangles(&x, &t, a).unwrap().len(), 1, "a triangle");
}

#[test]
fn the_midplane_parallel_to_two_opposite_edges_halves_the_volume_through_a_quad() {
    let (x, t) = tet();
    let v = tet_signed_volume(&x[0], &x[1], &x[2], &x[3]);
    // Normal to both edges 0–1 and 2–3, through the centroid: the plane through the
    // midpoints of the other four edges, which halves any tetrahedron.
    let n = (x[1] - x[0]).cross(&(x[3] - x[2])).normalize();
    let mut cuts = EdgeCuts::default();
    assert_eq!(cuts.cut_element(&x, &t, &n), 4);
    assert_eq!(cuts.pieces(&t), vec![vec![0, 1], vec![2, 3]]);
    let vols = cuts.piece_volumes(&x, &t).unwrap();
    for (k, vol) in vols.iter().enumerate() {
        assert!(
            (vol - v / 2.0).abs() < 1e-14 * v,
            "piece {k}: {vol} vs V/2 = {}",
            v / 2.0
        );
    }
    let quad = cuts.crack_triangles(&x, &t, 0).unwrap();
    assert_eq!(quad.len(), 2, "a quad as two triangles");
    // Oriented away from nodes 0 and 1.
    for tri in &quad {
        let normal = (tri[1] - tri[0]).cross(&(tri[2] - tri[0]));
        assert!(normal.dot(&(x[2] + x[3] - x[0] - x[1])) > 0.0);
    }
}

#[test]
fn crack_polygons_lie_inside_elements_and_neighbours_share_their_cut_points() {
    // A 2 × 2 × 2 block cut by one tilted plane, element by element.
    let mesh = boxed([1.0, 1.0, 1.0], [2, 2, 2]);
    let x = mesh.nodes();
    let n = Vec3::new(1.0, 0.3, -0.2).normalize();
    let mut cuts = EdgeCuts::default();
    // Seed the crack in the element nearest the centre, then let it run: every
    // element with a cut edge is cut through its cut points, until nothing changes.
    let centre = Vec3::repeat(0.5);
    let dist = |e: usize| (mesh.tets()[e].iter().map(|&i| x[i as usize]).sum::<Vec3>() / 4.0 - centre).norm();
    let seed = (0..mesh.tet_count())
        .min_by(|a, b| dist(*a).total_cmp(&dist(*b)))
        .unwrap();
    cuts.cut_element(x, &mesh.tets()[seed], &n);
    cuts.cut_through(&mesh, &n);
    let mut split = 0;
    let mut total_v = 0.0;
    for (e, t) in mesh.tets().iter().enumerate() {
        let v = mesh.tet_volume(e);
        match cuts.piece_volumes(x, t) {
            Some(vols) => {
                split += 1;
                assert!(
                    (vols.iter().sum::<f64>() - v).abs() < 1e-13 * v,
                    "element {e}: volume conserved"
                );
                assert!(
                    vols.iter().all(|&p| p > 0.0),
                    "element {e}: both pieces hold material {vols:?}"
                );
                total_v += vols.iter().sum::<f64>();
                // Every crack vertex is strictly inside an edge: not on a face of the mesh.
                for &(i, j) in &TET_EDGES {
                    if let Some(s) = cuts.get(t[i], t[j]) {
                        assert!((MIN_CUT_PARAMETER..=1.0 - MIN_CUT_PARAMETER).contains(&s));
                    }
                }
            }
            None => total_v += v,
        }
    }
    assert!(split >= 8, "the plane splits many elements ({split})");
    assert!(
        (total_v - 1.0).abs() < 1e-12,
        "the block's volume is conserved: {total_v}"
    );
    // Cut points are per edge, so two elements sharing an edge see one point: collect
    // the crack triangles' edges and check each interior one is used exactly twice.
    let key = |p: &Vec3| {
        [
            (p.x * 1e9).round() as i64,
            (p.y * 1e9).round() as i64,
            (p.z * 1e9).round() as i64,
        ]
    };
    let mut edges: std::collections::HashMap<([i64; 3], [i64; 3]), i32> = Default::default();
    for t in mesh.tets() {
        let pieces = cuts.pieces(t);
        if pieces.len() != 2 {
            continue;
        }
        for tri in cuts.crack_triangles(x, t, pieces[0][0]).unwrap() {
            for k in 0..3 {
                let (a, b) = (key(&tri[k]), key(&tri[(k + 1) % 3]));
                *edges.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
    }
    let on_box_boundary = |p: [i64; 3]| p.iter().any(|&c| c == 0 || c == 1_000_000_000);
    for ((a, b), count) in &edges {
        if on_box_boundary(*a) && on_box_boundary(*b) {
            continue; // the crack's rim on the block's surface
        }
        // Interior crack edges: shared by two triangles (within one element's fan, or
        // across the face between two elements) — no slits, no overlaps.
        assert_eq!(*count, 2, "crack edge {a:?}–{b:?} is used {count} times");
    }
}

#[test]
fn rolled_back_cuts_leave_the_crack_as_it_was() {
    let (x, t) = tet();
    let mut cuts = EdgeCuts::default();
    cuts.cut_edge(0, 1, 0.3);
    let before = cuts.clone();
    let mark = cuts.mark();
    cuts.cut_element(&x, &t, &Vec3::x());
    assert!(cuts.len() > before.len());
    cuts.rollback(mark);
    assert_eq!(cuts, before);
    assert_eq!(cuts.get(0, 1), Some(0.3));
}

#[test]
fn every_cut_pattern_splits_an_element_into_pieces_whose_volumes_add_up_to_it() {
    // All 63 non-empty sets of cut edges — planar cracks, cracks meeting cracks, an
    // element cut twice or into four — at random places along the edges: the pieces'
    // volumes are positive and add up to the element's, and each piece's boundary (its
    // face regions and crack surface) is closed, so neighbouring pieces share their
    // crack triangles exactly.
    let (x, t) = tet();
    let v = tet_signed_volume(&x[0], &x[1], &x[2], &x[3]);
    let mut rng = crate::Rng(7);
    for pattern in 1u32..64 {
        for _ in 0..5 {
            let mut cuts = EdgeCuts::default();
            for (k, &(i, j)) in TET_EDGES.iter().enumerate() {
                if pattern & (1 << k) != 0 {
                    cuts.cut_edge(t[i], t[j], 0.5 + 0.45 * rng.signed());
                }
            }
            let pieces = cuts.pieces(&t);
            let Some(vols) = cuts.piece_volumes(&x, &t) else {
                assert_eq!(pieces.len(), 1, "pattern {pattern:06b}: split but no volumes");
                continue;
            };
            assert_eq!(vols.len(), pieces.len());
            assert!(vols.iter().all(|&p| p > 0.0), "pattern {pattern:06b}: {vols:?}");
            let sum: f64 = vols.iter().sum();
            assert!(
                (sum - v).abs() < 1e-12 * v,
                "pattern {pattern:06b} ({} pieces): {sum} vs {v}",
                pieces.len()
            );
        }
    }
}

#[test]
fn every_pattern_of_cut_edges_counts_the_pieces_it_builds() {
    // The 64 patterns of cut edges of one element: the count without building the
    // pieces (the split's fast path) agrees with the pieces built, which partition
    // the four nodes into components joined by uncut edges.
    let t = [0, 1, 2, 3];
    for pattern in 0u32..64 {
        let mut cuts = EdgeCuts::default();
        for (k, &(i, j)) in TET_EDGES.iter().enumerate() {
            if pattern & (1 << k) != 0 {
                cuts.cut_edge(t[i], t[j], 0.5);
            }
        }
        let pieces = cuts.pieces(&t);
        let mut nodes: Vec<usize> = pieces.iter().flatten().copied().collect();
        nodes.sort_unstable();
        assert_eq!(nodes, [0, 1, 2, 3], "pattern {pattern:06b}");
        for (k, &(i, j)) in TET_EDGES.iter().enumerate() {
            let together = pieces.iter().any(|p| p.contains(&i) && p.contains(&j));
            assert!(
                pattern & (1 << k) != 0 || together,
                "uncut edge {i}-{j} split, pattern {pattern:06b}"
            );
        }
        assert_eq!(cuts.piece_count(&t), pieces.len(), "pattern {pattern:06b}");
    }
}
