//! The virtual node algorithm: without cuts the mesh is unchanged; a crack right
//! through a block splits it into two fragments whose volumes are those on either side
//! of the crack plane, with mass conserved to 1e-12; a crack front that stops inside
//! the material leaves one body; the fragments are bodies that separate; cracks that
//! cross or branch cut elements more than once and still leave closed fragments that
//! hold exactly the block's material.

use bevy_fracture::sim::fracture::{EdgeCuts, TET_EDGES, split};
use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, TetMesh, Vec3};

use crate::boxed;

/// The plane x = 0.335 + 0.2 y + 0.1 z: clear of every lattice node of a 4³ unit box,
/// with 0.485 m³ of the box on its −x side.
fn plane(p: &Vec3) -> f64 {
    p.x - 0.335 - 0.2 * p.y - 0.1 * p.z
}

/// Cuts `mesh` along the plane from one seeded edge, propagating element by element.
fn cut_through(mesh: &TetMesh, propagate: bool) -> EdgeCuts {
    let n = Vec3::new(1.0, -0.2, -0.1).normalize();
    let mut cuts = crate::seed_crack(mesh, plane, &n);
    if propagate {
        cuts.cut_through(mesh, &n);
    }
    cuts
}

fn material_volume(mesh: &TetMesh, elements: impl Iterator<Item = u32>) -> f64 {
    elements
        .map(|e| mesh.tet_volume(e as usize) * mesh.material_fraction(e as usize))
        .sum()
}

#[test]
fn without_cuts_the_mesh_is_unchanged() {
    let mesh = boxed([1.0, 1.0, 1.0], [3, 3, 3]);
    let s = split(&mesh, &EdgeCuts::default()).unwrap();
    assert_eq!(
        (s.mesh.node_count(), s.mesh.tet_count(), s.fragments.len()),
        (mesh.node_count(), mesh.tet_count(), 1)
    );
    assert!((0..s.mesh.tet_count()).all(|e| s.mesh.material_fraction(e) == 1.0));
}

#[test]
fn a_crack_through_the_block_makes_two_fragments_with_the_volumes_either_side() {
    let mesh = boxed([1.0, 1.0, 1.0], [4, 4, 4]);
    let cuts = cut_through(&mesh, true);
    let s = split(&mesh, &cuts).unwrap();
    assert_eq!(s.fragments.len(), 2, "the crack separates the block");
    let volumes: Vec<f64> = s
        .fragments
        .iter()
        .map(|f| material_volume(&s.mesh, f.iter().copied()))
        .collect();
    let total: f64 = volumes.iter().sum();
    assert!((total - 1.0).abs() < 1e-12, "mass (volume) conserved: {total}");
    let mut sorted = volumes.clone();
    sorted.sort_by(f64::total_cmp);
    assert!(
        (sorted[0] - 0.485).abs() < 1e-12 && (sorted[1] - 0.515).abs() < 1e-12,
        "either side of the plane: {volumes:?}"
    );
    // Every cut element became two replicas; every node on a cut edge got two copies.
    let split_elements = mesh.tets().iter().filter(|t| cuts.pieces(t).len() == 2).count();
    assert_eq!(s.mesh.tet_count(), mesh.tet_count() + split_elements);
    assert!(s.mesh.node_count() > mesh.node_count());
    for (i, &o) in s.node_origin.iter().enumerate() {
        assert_eq!(
            s.mesh.nodes()[i],
            mesh.nodes()[o as usize],
            "a copy starts where its node is"
        );
    }
}

#[test]
fn a_crack_front_inside_the_material_leaves_one_body() {
    let mesh = boxed([1.0, 1.0, 1.0], [4, 4, 4]);
    let cuts = cut_through(&mesh, false);
    assert!(!cuts.is_empty());
    let s = split(&mesh, &cuts).unwrap();
    assert_eq!(s.fragments.len(), 1);
    assert_eq!(
        (s.mesh.node_count(), s.mesh.tet_count()),
        (mesh.node_count(), mesh.tet_count()),
        "nothing opens"
    );
    let total = material_volume(&s.mesh, 0..s.mesh.tet_count() as u32);
    assert!((total - 1.0).abs() < 1e-12);
}

#[test]
fn the_fragments_are_bodies_that_separate_under_gravity() {
    let mesh = boxed([1.0, 1.0, 1.0], [4, 4, 4]);
    let s = split(&mesh, &cut_through(&mesh, true)).unwrap();
    let material = ElasticMaterial::new(1e7, 0.3, 1000.0);
    let mut bodies: Vec<Body> = (0..2)
        .map(|f| Body::new(s.fragment_mesh(f).unwrap().0, material, BodySettings::default()).unwrap())
        .collect();
    let total_mass: f64 = bodies.iter().map(|b| b.total_mass()).sum();
    assert!((total_mass - 1000.0).abs() < 1e-9, "mass conserved: {total_mass} kg");
    // Hold the fragment that has nodes on x = 0; let the other fall.
    let held = bodies
        .iter()
        .position(|b| b.mesh().nodes().iter().any(|p| p.x == 0.0))
        .unwrap();
    bodies[held].pin_where(|p| p.x == 0.0);
    let start: Vec<Vec3> = bodies.iter().map(|b| b.center_of_mass()).collect();
    for _ in 0..30 {
        for b in bodies.iter_mut() {
            b.step(1.0 / 60.0).unwrap();
        }
    }
    let drop: Vec<f64> = bodies
        .iter()
        .zip(&start)
        .map(|(b, s)| s.y - b.center_of_mass().y)
        .collect();
    let free = 1 - held;
    let g_fall = 0.5 * 9.81 * 0.5f64.powi(2);
    assert!(
        (drop[free] - g_fall).abs() < 0.1 * g_fall,
        "the free fragment falls freely: {} m vs {g_fall} m",
        drop[free]
    );
    assert!(drop[held] < 0.05, "the held fragment stays ({} m)", drop[held]);
}

/// The volume `tris` encloses, if closed and consistently oriented.
fn closed_volume(points: &[Vec3], tris: &[[u32; 3]]) -> Result<f64, String> {
    let surface = bevy_fracture::sim::EmbeddedSurface {
        triangles: tris.to_vec(),
        ..Default::default()
    };
    surface.enclosed_volume(points).map_err(|e| e.to_string())
}

#[test]
fn every_fragment_surface_is_closed_outward_and_encloses_its_material_volume() {
    let mesh = boxed([1.0, 1.0, 1.0], [4, 4, 4]);
    let cuts = cut_through(&mesh, true);
    assert_eq!(check_fragments(&mesh, &cuts).len(), 2);
    let s = split(&mesh, &cuts).unwrap();
    for f in 0..2 {
        let (fragment, _) = s.fragment_mesh(f).unwrap();
        let surface = fragment.surface();
        // Crack faces run through elements (their corners are cut points, not nodes),
        // and are marked as crack faces.
        let on_crack = surface
            .vertex_bary
            .iter()
            .filter(|w| w.iter().filter(|&&c| c > 0.0).count() == 2)
            .count();
        assert!(
            on_crack > 10,
            "fragment {f} has crack vertices inside edges ({on_crack})"
        );
        let marked = (0..surface.triangles.len()).filter(|&t| surface.is_crack(t)).count();
        assert!(
            marked > 0 && marked < surface.triangles.len(),
            "fragment {f}: {marked} crack faces"
        );
    }
    // The whole split mesh's surface is closed too (the two fragments' surfaces).
    let points = s.mesh.surface().positions(s.mesh.tets(), s.mesh.nodes());
    let total = closed_volume(&points, &s.mesh.surface().triangles).unwrap();
    assert!((total - 1.0).abs() < 1e-9, "both fragments enclose the block: {total}");
}

/// The second plane, y = 0.41 + 0.15 x − 0.07 z, crossing the first inside the box.
fn plane2(p: &Vec3) -> f64 {
    p.y - 0.41 - 0.15 * p.x + 0.07 * p.z
}

/// Cuts every edge of `mesh` that `f` changes sign along (where `keep` holds for both
/// ends) at its crossing, unless an earlier crack cut it already.
fn cut_by(mesh: &TetMesh, cuts: &mut EdgeCuts, f: impl Fn(&Vec3) -> f64, keep: impl Fn(&Vec3) -> bool) {
    let x = mesh.nodes();
    for t in mesh.tets() {
        for &(i, j) in &TET_EDGES {
            let (a, b) = (&x[t[i] as usize], &x[t[j] as usize]);
            let (da, db) = (f(a), f(b));
            if da * db < 0.0 && keep(a) && keep(b) {
                cuts.cut_edge(t[i], t[j], da / (da - db));
            }
        }
    }
}

/// Each fragment's surface is closed, outward and encloses its material to 1e-9, and
/// the fragments' material adds up to the block's to 1e-12. Returns the volumes.
fn check_fragments(mesh: &TetMesh, cuts: &EdgeCuts) -> Vec<f64> {
    let s = split(mesh, cuts).unwrap();
    let mut volumes = Vec::new();
    for f in 0..s.fragments.len() {
        let (fragment, _) = s.fragment_mesh(f).unwrap();
        let surface = fragment.surface();
        let points = surface.positions(fragment.tets(), fragment.nodes());
        let enclosed = closed_volume(&points, &surface.triangles).unwrap_or_else(|e| panic!("fragment {f}: {e}"));
        let material = fragment.material_volume();
        assert!(
            (enclosed - material).abs() < 1e-9 * material,
            "fragment {f}: surface encloses {enclosed}, material {material}"
        );
        volumes.push(material);
    }
    let total: f64 = volumes.iter().sum();
    assert!((total - mesh.volume()).abs() < 1e-12, "material conserved: {total}");
    volumes
}

/// Two cracks right through `mesh`, along [`plane`] and [`plane2`]; with `branch`,
/// the second only on the first's +x side, ending on it.
fn two_cracks(mesh: &TetMesh, branch: bool) -> EdgeCuts {
    let mut cuts = EdgeCuts::default();
    cut_by(mesh, &mut cuts, plane, |_| true);
    cut_by(mesh, &mut cuts, plane2, |p| !branch || plane(p) > 0.0);
    cuts
}

#[test]
fn two_cracks_that_cross_cut_elements_twice_and_make_four_closed_fragments() {
    let mesh = boxed([1.0, 1.0, 1.0], [5, 5, 5]);
    let cuts = two_cracks(&mesh, false);
    let twice = mesh.tets().iter().filter(|t| cuts.pieces(t).len() > 2).count();
    assert!(twice > 0, "elements on both planes are cut into more than two pieces");
    let mut volumes = check_fragments(&mesh, &cuts);
    assert_eq!(volumes.len(), 4, "two crossing cracks make four fragments: {volumes:?}");
    // Near the quadrants either side of both planes (edges on both planes keep only one
    // cut, so the crack follows the lattice within a cell there).
    volumes.sort_by(f64::total_cmp);
    let q = |sx: f64, sy: f64| {
        let n = 60;
        let mut inside = 0;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let p = Vec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) / n as f64;
                    inside += (plane(&p) * sx > 0.0 && plane2(&p) * sy > 0.0) as usize;
                }
            }
        }
        inside as f64 / (n * n * n) as f64
    };
    let mut expected = vec![q(1.0, 1.0), q(1.0, -1.0), q(-1.0, 1.0), q(-1.0, -1.0)];
    expected.sort_by(f64::total_cmp);
    for (v, e) in volumes.iter().zip(&expected) {
        assert!(
            (v - e).abs() < 0.03,
            "fragment volumes {volumes:?} near the quadrants {expected:?}"
        );
    }
}

#[test]
fn a_crack_that_branches_off_another_makes_three_closed_fragments() {
    // The first crack right through; the second only on its +x side, ending on it.
    let mesh = boxed([1.0, 1.0, 1.0], [5, 5, 5]);
    let volumes = check_fragments(&mesh, &two_cracks(&mesh, true));
    assert_eq!(volumes.len(), 3, "a branch on one side: {volumes:?}");
}

#[test]
fn a_crack_through_a_body_with_a_fine_surface_leaves_closed_fragments_clipped_at_the_crack() {
    // A sphere made from its surface (a fine surface embedded in a lattice): the plane
    // through it splits it into two fragments whose surfaces — the sphere's surface
    // clipped at the crack, plus the crack faces clipped at the sphere — are closed,
    // outward, and enclose the material on either side of the plane.
    let mesh = bevy_fracture::sim::mesh::sphere(0.5, bevy_fracture::sim::mesh::Resolution::TargetTets(3_000)).unwrap();
    let mut cuts = EdgeCuts::default();
    cut_by(&mesh, &mut cuts, |p| p.x - 0.0123 - 0.1 * p.y, |_| true);
    let s = split(&mesh, &cuts).unwrap();
    assert_eq!(s.fragments.len(), 2);
    let sphere = {
        let surface = mesh.surface();
        closed_volume(&surface.positions(mesh.tets(), mesh.nodes()), &surface.triangles).unwrap()
    };
    let area = |points: &[Vec3], t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| points[i as usize]);
        0.5 * (b - a).cross(&(c - a)).norm()
    };
    let sphere_area: f64 = {
        let surface = mesh.surface();
        let points = surface.positions(mesh.tets(), mesh.nodes());
        surface.triangles.iter().map(|t| area(&points, t)).sum()
    };
    let (mut total, mut original_area, mut crack_area) = (0.0, 0.0, 0.0);
    for f in 0..2 {
        let (fragment, _) = s.fragment_mesh(f).unwrap();
        let surface = fragment.surface();
        let points = surface.positions(fragment.tets(), fragment.nodes());
        for (k, t) in surface.triangles.iter().enumerate() {
            if surface.is_crack(k) {
                crack_area += area(&points, t);
            } else {
                original_area += area(&points, t);
            }
        }
        let enclosed = closed_volume(&points, &surface.triangles).unwrap_or_else(|e| panic!("fragment {f}: {e}"));
        let material = fragment.material_volume();
        eprintln!("fragment {f}: encloses {enclosed}, material {material}");
        // The material fractions are sampled (35 points per cut element): within 2 %.
        assert!(
            (enclosed - material).abs() < 0.02 * material,
            "fragment {f}: {enclosed} vs {material}"
        );
        // Crack faces run through elements: vertices inside them, not on their faces.
        let inside = surface
            .vertex_bary
            .iter()
            .filter(|w| w.iter().all(|&c| c > 0.0))
            .count();
        assert!(inside > 10, "fragment {f}: {inside} vertices inside elements");
        total += enclosed;
    }
    // The two surfaces share the crack exactly: together they enclose the sphere.
    assert!((total - sphere).abs() < 1e-9 * sphere, "{total} vs {sphere}");
    // Each triangle knows what it is: the original parts tile the sphere's surface, and
    // the crack faces are the plane's section of it, once per side (π (r² − d²) for a
    // round sphere; the polygonal one is within 2 %).
    assert!(
        (original_area - sphere_area).abs() < 1e-9 * sphere_area,
        "{original_area} vs {sphere_area}"
    );
    let d = 0.0123 / (1.0f64 + 0.01).sqrt();
    let disk = std::f64::consts::PI * (0.25 - d * d);
    assert!(
        (crack_area - 2.0 * disk).abs() < 0.02 * 2.0 * disk,
        "crack faces {crack_area} vs 2 × {disk}"
    );
}

#[test]
fn every_way_of_cutting_an_element_of_a_fine_surface_body_leaves_its_surface_closed() {
    // In elements the sphere's fine surface passes through: a corner cut off, a corner
    // cut off with a crack front ending on the far face (a face cut on all three
    // edges), a quad, and all six edges cut (four pieces). The neighbours see the cuts
    // on their edges as crack fronts. The split's whole surface stays closed.
    let mesh = bevy_fracture::sim::mesh::sphere(0.5, bevy_fracture::sim::mesh::Resolution::TargetTets(600)).unwrap();
    let patterns: [&[(usize, usize)]; 4] = [
        &[(0, 1), (0, 2), (0, 3)],
        &[(0, 1), (0, 2), (0, 3), (1, 2)],
        &[(0, 1), (0, 2), (1, 3), (2, 3)],
        &[(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)],
    ];
    let mut tried = 0;
    for pattern in patterns {
        for e in (0..mesh.tet_count()).step_by(5) {
            if mesh.material_fraction(e) >= 1.0 {
                continue; // the surface does not pass through it
            }
            let t = mesh.tets()[e];
            let mut cuts = EdgeCuts::default();
            for &(i, j) in pattern {
                cuts.cut_edge(t[i], t[j], 0.37 + 0.05 * i as f64);
            }
            let s = split(&mesh, &cuts).unwrap();
            let surface = s.mesh.surface();
            let points = surface.positions(s.mesh.tets(), s.mesh.nodes());
            closed_volume(&points, &surface.triangles)
                .unwrap_or_else(|err| panic!("{pattern:?} in element {e}: {err}"));
            tried += 1;
        }
    }
    assert!(tried > 100, "{tried} cases");
}

/// A split's surface as its triangles, each corner named by the replica it lies in and
/// its weights there (to 1e-9: a cut parameter read from the other end of its edge
/// rounds differently), each triangle turned to start at its least corner (so the
/// orientation stays), sorted: two surfaces that draw the same triangles compare
/// equal however their vertices are numbered.
fn drawn(s: &bevy_fracture::sim::fracture::SplitMesh) -> Vec<[(u32, [i64; 4]); 3]> {
    let surface = s.mesh.surface();
    let corner = |v: u32| {
        let v = v as usize;
        (
            surface.vertex_tet[v],
            surface.vertex_bary[v].map(|w| (w * 1e9).round() as i64),
        )
    };
    let mut out: Vec<_> = surface
        .triangles
        .iter()
        .map(|t| {
            let mut c = t.map(corner);
            let first = (0..3).min_by_key(|&k| c[k]).unwrap();
            c.rotate_left(first);
            c
        })
        .collect();
    out.sort_unstable();
    out
}

#[test]
fn each_fragment_split_taken_from_its_parent_split_is_the_split_of_its_own_domain() {
    use bevy_fracture::sim::fracture::{Domain, split_domain};
    // Crossing cracks (four fragments, elements cut twice) and a branch (three).
    let mesh = boxed([1.0, 1.0, 1.0], [5, 5, 5]);
    for (cuts, count) in [(two_cracks(&mesh, false), 4), (two_cracks(&mesh, true), 3)] {
        let domain = Domain::new(mesh.clone());
        let s = split_domain(&domain, &cuts).unwrap();
        let subs = domain.fragments(&s, &cuts);
        let taken = s
            .restricted(&domain, &subs)
            .expect("a block is drawn by its own boundary");
        assert_eq!(taken.len(), count);
        for (f, ((sub, sub_cuts, _), t)) in subs.iter().zip(&taken).enumerate() {
            let fresh = split_domain(sub, sub_cuts).unwrap();
            assert_eq!(
                t.mesh.tets(),
                fresh.mesh.tets(),
                "fragment {f}: the same replicas over the same copies"
            );
            assert_eq!(t.mesh.nodes(), fresh.mesh.nodes(), "fragment {f}");
            assert_eq!(
                (
                    &t.node_origin,
                    &t.element_origin,
                    &t.element_piece,
                    &t.first_replica,
                    &t.fragments
                ),
                (
                    &fresh.node_origin,
                    &fresh.element_origin,
                    &fresh.element_piece,
                    &fresh.first_replica,
                    &fresh.fragments
                ),
                "fragment {f}"
            );
            for r in 0..t.mesh.tet_count() {
                let (a, b) = (t.mesh.material_fraction(r), fresh.mesh.material_fraction(r));
                assert!(
                    (a - b).abs() <= 1e-15 * b,
                    "fragment {f}, replica {r}: material {a} against {b}"
                );
            }
            assert_eq!(drawn(t), drawn(&fresh), "fragment {f}: the same surface");
        }
    }
}

#[test]
fn a_fragment_flying_undeformed_is_solved_every_step_its_node_copies_may_be_nearly_massless() {
    // A free-flight step (`BodySettings::free_flight`) bounds its error by mass, which
    // says nothing of a node copy holding a sliver of material: the fragments of the
    // block cut right through are on a mesh fracture made, and are solved every step
    // though they fly undeformed, landing where implicit Euler's free fall does, to
    // round-off; the block itself, uncut, takes every step without a solve.
    let mesh = boxed([1.0, 1.0, 1.0], [4, 4, 4]);
    let s = split(&mesh, &cut_through(&mesh, true)).unwrap();
    assert_eq!(s.fragments.len(), 2);
    assert!(s.mesh.is_fractured() && !mesh.is_fractured());
    let (g, v0, dt, steps) = (Vec3::new(0.0, -9.81, 0.0), Vec3::new(1.0, 2.0, 0.0), 1.0 / 60.0, 20);
    let fly = |mesh: TetMesh| {
        let settings = BodySettings {
            gravity: g,
            ..Default::default()
        };
        let mut body = Body::new(mesh, ElasticMaterial::new(1e7, 0.3, 1000.0), settings).unwrap();
        body.set_velocities(|_, _| v0);
        let start = body.positions();
        let flights: usize = (0..steps).map(|_| body.step(dt).unwrap().free_flight as usize).sum();
        let n = steps as f64;
        let fall = v0 * (n * dt) + g * (dt * dt * n * (n + 1.0) / 2.0);
        let off = (0..body.node_count())
            .map(|i| (body.position(i) - start[i] - fall).norm())
            .fold(0.0, f64::max);
        (flights, off / fall.norm())
    };
    for f in 0..2 {
        let (flights, off) = fly(s.fragment_mesh(f).unwrap().0);
        eprintln!("fragment {f}: {flights} of {steps} steps without a solve, {off:.1e} of the path off the fall");
        assert_eq!(flights, 0, "fragment {f} is solved every step");
        assert!(off < 1e-9, "fragment {f} falls freely: {off:e} of the path off");
    }
    let (flights, _) = fly(mesh);
    assert_eq!(flights, steps, "the uncut block flies without a solve");
}

/// Whether two splits drew the same surface, vertex for vertex, to the bit.
fn same_surface(a: &bevy_fracture::sim::fracture::SplitMesh, b: &bevy_fracture::sim::fracture::SplitMesh) -> bool {
    crate::same_surface(a.mesh.surface(), b.mesh.surface())
}

#[test]
fn a_split_drawn_from_the_drawings_kept_by_earlier_splits_is_the_split_drawn_afresh() {
    use bevy_fracture::sim::fracture::{Domain, split_domain};
    // A crack front stopping inside the block, the same crack right through, a second
    // crossing it (elements cut again, into more pieces): a domain keeps what each cut
    // element's pieces drew, and a copy of it starts with nothing kept.
    let mesh = boxed([1.0, 1.0, 1.0], [5, 5, 5]);
    let domain = Domain::new(mesh.clone());
    let mut cuts = EdgeCuts::default();
    let stages: [&dyn Fn(&mut EdgeCuts); 3] = [
        &|c| cut_by(&mesh, c, plane, |p| p.y < 0.5),
        &|c| cut_by(&mesh, c, plane, |_| true),
        &|c| cut_by(&mesh, c, plane2, |_| true),
    ];
    let mut last = None;
    for (k, stage) in stages.iter().enumerate() {
        stage(&mut cuts);
        let kept = split_domain(&domain, &cuts).unwrap();
        let fresh = split_domain(&domain.clone(), &cuts).unwrap();
        assert!(
            same_surface(&kept, &fresh),
            "stage {k}: the kept drawings draw what a fresh split does"
        );
        last = Some(kept);
    }
    let s = last.unwrap();
    assert_eq!(s.fragments.len(), 4, "two crossing cracks");
    // Each fragment's domain carries its elements' drawings: cracked again, it draws
    // what its fresh copy does.
    let plane3 = |p: &Vec3| p.z - 0.53 - 0.1 * p.x;
    for (f, (sub, mut sub_cuts, _)) in domain.fragments(&s, &cuts).into_iter().enumerate() {
        let before = sub_cuts.len();
        cut_by(sub.mesh(), &mut sub_cuts, plane3, |_| true);
        assert!(sub_cuts.len() > before, "fragment {f}: the third crack crosses it");
        let kept = split_domain(&sub, &sub_cuts).unwrap();
        let fresh = split_domain(&sub.clone(), &sub_cuts).unwrap();
        assert!(
            same_surface(&kept, &fresh),
            "fragment {f}: the carried drawings draw what a fresh split does"
        );
    }
}

#[test]
fn a_fragment_domain_reads_every_cut_parameter_its_parent_reads_to_the_bit() {
    use bevy_fracture::sim::fracture::{Domain, split_domain};
    // What a domain keeps for its cut elements (piece volumes, drawings) is looked up
    // by the cut parameters on their edges: a fragment's domain must read the same
    // numbers from either end of each edge, or nothing kept would match its cuts.
    let mesh = boxed([1.0, 1.0, 1.0], [5, 5, 5]);
    let cuts = two_cracks(&mesh, false);
    let domain = Domain::new(mesh.clone());
    let s = split_domain(&domain, &cuts).unwrap();
    let mut compared = 0;
    for (sub, sub_cuts, _) in domain.fragments(&s, &cuts) {
        let root = sub.root_nodes();
        for t in sub.mesh().tets() {
            for &(i, j) in &TET_EDGES {
                for (a, b) in [(t[i], t[j]), (t[j], t[i])] {
                    let parent = cuts.get(root[a as usize], root[b as usize]).map(f64::to_bits);
                    assert_eq!(sub_cuts.get(a, b).map(f64::to_bits), parent, "edge {a}–{b}");
                    compared += parent.is_some() as usize;
                }
            }
        }
    }
    assert!(compared > 100, "{compared} cut edge ends compared");
}
