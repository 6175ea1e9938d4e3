//! Fracture while stepping: below the fracture stress nothing happens; a notched bar
//! pulled apart cracks open at the notch first, the crack runs through the section
//! and the bar comes apart, with mass conserved to 1e-12 at every topology change and
//! no NaN.

use bevy_fracture::sim::fracture::{CrackCriterion, FractureSet, Fracturing};
use bevy_fracture::sim::mesh::box_lattice_where;
use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, Vec3};

/// The notched bar of `fracture_criterion.rs` (E = 100 MPa, ν = 0), clamped at x = 0.
fn notched_bar(fracture_stress: f64) -> Body {
    let keep = |i: usize, j: usize, _k: usize| !((i == 19 || i == 20) && j == 3);
    let mesh = box_lattice_where(Vec3::zeros(), Vec3::new(1.0, 0.1, 0.1), [40, 4, 4], keep).unwrap();
    let material = ElasticMaterial::new(1e8, 0.0, 1000.0).with_fracture_stress(fracture_stress);
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let mut body = Body::new(mesh, material, settings).unwrap();
    body.pin_where(|p| p.x < 1e-9);
    body
}

/// The pull on the bar's free end at `step`: up to 10 kN (nominal 1 MPa in the
/// section), ramped over 30 ms — ten times the 3 ms a stress wave takes to cross the
/// bar — so the load is quasi-static: a sudden pull would double the stress at the
/// clamp as its wave reflects there, and crack the bar at the wrong end. Applied to
/// the copies of the end's nodes (by rest position), whichever body holds them.
fn pull_tip(body: &mut Body, step: usize) {
    let ramp = (step as f64 / 30.0).min(1.0);
    let tip = body.mesh().nodes_where(|p| p.x > 1.0 - 1e-9);
    body.apply_force_to(&tip, Vec3::new(1e4 * ramp, 0.0, 0.0));
}

/// Pulls the notched bar for `steps` steps while it breaks. Returns the bodies and the
/// steps at which a topology changed. Checks at every step that mass is conserved to
/// 1e-12 and volume to 1e-9 over all bodies and that nothing went non-finite.
fn run(fracture_stress: f64, steps: usize) -> (FractureSet, Vec<usize>) {
    let body = notched_bar(fracture_stress);
    let (mass, volume) = (body.total_mass(), body.mesh().material_volume());
    let mut set = FractureSet::new(body, CrackCriterion::default());
    let mut changes = Vec::new();
    for step in 0..steps {
        for (body, _) in &mut set.bodies {
            pull_tip(body, step);
        }
        let before: Vec<usize> = set.bodies.iter().map(|(b, _)| b.mesh().tet_count()).collect();
        let report = set.step(1e-3).unwrap();
        // The report names every body that changed, as it was, and what broke off it.
        assert_eq!(report.changes.len(), report.topology_changes);
        assert_eq!(
            report.changes.iter().map(|c| c.broken_off).sum::<usize>(),
            report.broken_off
        );
        // (A crack front inside the material cuts without changing the topology.)
        assert!(report.changes.iter().map(|c| c.cracked).sum::<usize>() <= report.cracked_elements.len());
        assert_eq!(set.bodies.len(), before.len() + report.broken_off);
        assert!(report.changes.iter().all(|c| c.elements_before == before[c.body]));
        if report.topology_changes > 0 {
            changes.push(step);
            assert!(
                (set.total_mass() - mass).abs() < 1e-12 * mass,
                "mass conserved at step {step}"
            );
            assert!(
                (set.material_volume() - volume).abs() < 1e-9 * volume,
                "volume conserved at step {step}"
            );
        }
        for (body, _) in &set.bodies {
            assert!(
                body.positions_flat()
                    .iter()
                    .chain(body.velocities_flat())
                    .all(|v| v.is_finite())
            );
        }
    }
    (set, changes)
}

#[test]
fn below_the_fracture_stress_the_bar_never_cracks() {
    let (set, changes) = run(5e6, 60);
    assert_eq!(set.bodies.len(), 1);
    let (body, fracture) = &set.bodies[0];
    assert!(fracture.cuts().is_empty() && changes.is_empty());
    assert_eq!(fracture.fragment_count(), 1);
    assert_eq!(body.mesh().tet_count(), notched_bar(5e6).mesh().tet_count());
}

#[test]
fn a_notched_bar_pulled_apart_cracks_open_at_the_notch_first() {
    // Until the first crack opens, only the notch is overstressed.
    let mut body = notched_bar(1.5e6);
    let mut fracture = Fracturing::new(&body, CrackCriterion::default());
    let notch_x = |fracture: &Fracturing| {
        let split = fracture.split().expect("a crack opened");
        let original = notched_bar(1.5e6);
        (0..split.mesh.tet_count())
            .filter(|&r| split.mesh.material_fraction(r) < 1.0)
            .map(|r| {
                let t = original.mesh().tets()[split.element_origin[r] as usize];
                t.iter().map(|&n| original.mesh().nodes()[n as usize].x).sum::<f64>() / 4.0
            })
            .fold(0.0f64, |worst, x| worst.max((x - 0.5).abs()))
    };
    let mut first = None;
    for step in 0..200 {
        pull_tip(&mut body, step);
        body.step(1e-3).unwrap();
        if fracture.step(&mut body).unwrap().topology_changed {
            first = Some(step);
            break;
        }
    }
    let first = first.expect("the notch cracks open under 1.5 × the nominal stress");
    let off = notch_x(&fracture);
    eprintln!("first crack opened at step {first}, within {off:.3} m of the notch");
    assert!(
        off < 0.05,
        "the first crack is at the notch (worst element {off} m away)"
    );
}

#[test]
fn the_crack_runs_through_the_section_and_the_bar_comes_apart() {
    let (set, changes) = run(1.5e6, 120);
    eprintln!(
        "{} topology changes, {} bodies, {} → {} elements",
        changes.len(),
        set.bodies.len(),
        notched_bar(1.5e6).mesh().tet_count(),
        set.bodies.iter().map(|(b, _)| b.mesh().tet_count()).sum::<usize>()
    );
    // The clamped end and the pulled end are different bodies now.
    let holding = |x0: f64| {
        (0..set.bodies.len())
            .find(|&k| set.bodies[k].0.mesh().nodes().iter().any(|p| (p.x - x0).abs() < 1e-9))
            .unwrap()
    };
    let (clamped, pulled) = (holding(0.0), holding(1.0));
    assert_ne!(clamped, pulled, "the bar is in two bodies");
    for (body, fracture) in &set.bodies {
        assert_eq!(fracture.fragment_count(), 1, "each body is one piece of material");
        // Closed and outward, in the deformed shape and at rest, where it encloses
        // exactly the body's material.
        let (mesh, s) = (body.mesh(), body.mesh().surface());
        let deformed = body.enclosed_volume();
        assert!(
            deformed.is_ok_and(|v| v > 0.0),
            "each body's surface is closed: {deformed:?}"
        );
        let rest = s.enclosed_volume(&s.positions(mesh.tets(), mesh.nodes())).unwrap();
        let material = mesh.material_volume();
        assert!(
            (rest - material).abs() < 1e-6 * material,
            "the surface encloses the material: {rest} vs {material} m³"
        );
    }
    // The pulled piece flies off along the pull; the clamped one stays.
    let mean_vx = |k: usize| {
        let b = &set.bodies[k].0;
        (0..b.node_count()).map(|i| b.velocity(i).x).sum::<f64>() / b.node_count() as f64
    };
    assert!(
        mean_vx(pulled) > 0.0,
        "the free end flies off ({} m/s)",
        mean_vx(pulled)
    );
    assert!(
        mean_vx(pulled) > 10.0 * mean_vx(clamped).abs(),
        "the clamped end stays behind"
    );
}

#[test]
fn two_runs_of_the_breaking_bar_are_bit_identical() {
    use std::hash::{Hash, Hasher};
    let hash = || {
        let (set, changes) = run(1.5e6, 60);
        let mut h = std::collections::hash_map::DefaultHasher::new();
        for (body, fracture) in &set.bodies {
            crate::hash_state(body, &mut h);
            (body.mesh().tet_count(), fracture.cuts().len()).hash(&mut h);
        }
        (set.bodies.len(), changes, h.finish())
    };
    let (a, b) = (hash(), hash());
    assert!(!a.1.is_empty(), "the bar cracked");
    assert_eq!(a, b, "same topology, same cuts, same bits");
}

#[test]
fn a_wall_under_a_large_load_fails_at_its_base_where_the_bending_stress_is_largest() {
    // A 1 m × 1 m × 0.1 m wall clamped along its base, pushed over by a pressure on its
    // face. As a cantilever plate its bending moment, and so its tensile stress
    // σ = 6 M / t² with M = p H² / 2 per unit width, is largest at the base.
    let mesh = bevy_fracture::sim::mesh::box_lattice(Vec3::zeros(), Vec3::new(1.0, 1.0, 0.1), [10, 10, 2]).unwrap();
    let material = ElasticMaterial::new(1e8, 0.2, 2400.0).with_fracture_stress(2e5);
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    let mut body = Body::new(mesh, material, settings).unwrap();
    body.pin_where(|p| p.y < 1e-9);
    let mut fracture = Fracturing::new(&body, CrackCriterion::default());
    let original = body.mesh().clone();
    // Pressure rising to 2 kPa: base stress 6 (p/2) / t² = 0.6 MPa > d_max = 0.2 MPa.
    for step in 0..200 {
        let p = 2e3 * (step as f64 / 50.0).min(1.0);
        body.apply_surface_force(Vec3::new(0.0, 0.0, -p * 1.0), |x| (x.z - 0.1).abs() < 1e-9);
        body.step(1e-3).unwrap();
        if !fracture.step(&mut body).unwrap().cracked_elements.is_empty() {
            break;
        }
    }
    let cut: Vec<f64> = original
        .tets()
        .iter()
        .filter(|t| fracture.cuts().pattern(t).iter().any(|&c| c))
        .map(|t| t.iter().map(|&n| original.nodes()[n as usize].y).sum::<f64>() / 4.0)
        .collect();
    assert!(!cut.is_empty(), "the wall cracks");
    let highest = cut.iter().cloned().fold(0.0, f64::max);
    eprintln!("{} elements cut first, all below y = {highest:.3} m", cut.len());
    assert!(
        highest < 0.25,
        "the first cracks are at the base, where σ is largest (up to y = {highest})"
    );
}

#[test]
fn a_blast_shatters_a_body_with_a_fine_surface_into_closed_fragments() {
    // A sphere made from its surface, blown apart: every fragment has a closed,
    // outward surface (the sphere's surface clipped at the cracks plus crack faces
    // clipped at it), and the fragments hold the sphere's mass. No fragment is a
    // piece of the lattice scaffolding outside the surface alone (an invisible body
    // with mass): such pieces stay with the material they were cut from.
    use bevy_fracture::sim::fracture::StrengthSpread;
    let mesh = bevy_fracture::sim::mesh::sphere(0.5, bevy_fracture::sim::mesh::Resolution::TargetTets(1_500)).unwrap();
    let material = ElasticMaterial::new(1e8, 0.25, 2000.0).with_fracture_stress(1e5);
    let mut body = Body::new(mesh, material, BodySettings::default()).unwrap();
    let mass = body.total_mass();
    body.apply_explosion(Vec3::zeros(), 20.0 * mass, 0.75);
    let criterion = CrackCriterion {
        spread: StrengthSpread::Weibull { modulus: 6.0, seed: 1 },
        max_cracks_per_step: 256,
        ..Default::default()
    };
    let mut set = FractureSet::new(body, criterion);
    for _ in 0..15 {
        set.step(1e-3).unwrap();
    }
    let surfaced: Vec<&Body> = set.drawn_bodies().collect();
    assert!(
        surfaced.len() >= 10,
        "the blast shatters the sphere ({} fragments)",
        surfaced.len()
    );
    for (k, b) in surfaced.iter().enumerate() {
        let v = b.enclosed_volume();
        assert!(v.is_ok_and(|v| v > 0.0), "fragment {k}: {v:?}");
    }
    assert_eq!(
        surfaced.len(),
        set.bodies.len(),
        "fragments with nothing to draw (scaffolding alone)"
    );
    assert!((set.total_mass() - mass).abs() < 1e-12 * mass);
}

#[test]
fn a_blast_through_a_knotted_obj_surface_leaves_every_fragment_closed_and_drawn_at_every_step() {
    // The trefoil of the `explosion` example, meshed from its OBJ surface and blown
    // apart: after every step every fragment's surface (the knot's surface clipped at
    // the cracks, crack faces clipped at it) is closed and encloses a positive volume.
    // And no body is left with nothing to draw (a piece of the mesher's scaffolding
    // alone, flying about unseen with its sliver of mass). Three blasts that each
    // once failed: at 3,000 elements a crack wall in a sliver of material past a
    // sharp crease of the surface, placed by the nearer of two faces meeting there
    // (inside on one side of an element face, outside on the other), left a hole; at
    // 5,000 the surface dipping through a crack wall and back in a closed ring, which
    // split the wall nowhere, left another; and at 5,000 with another seed a crack
    // through the scaffolding beside a fragment that had broken off made two pieces
    // with nothing drawn that shared their cut elements only with each other.
    use bevy_fracture::sim::mesh::{Resolution, read_obj_surface, tetrahedralize_surface};
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/trefoil.obj")).unwrap();
    let surface = read_obj_surface(&bytes).unwrap();
    for (tets, seed) in [(3_000, 4), (5_000, 6), (5_000, 5)] {
        let mesh = tetrahedralize_surface(&surface, Resolution::TargetTets(tets)).unwrap();
        let bodies = blast_keeping_every_fragment_closed(mesh, seed, 7, &format!("{tets} elements, seed {seed}"));
        assert!(bodies >= 50, "the blast shatters the knot ({bodies} bodies)");
    }
}

/// Blasts `mesh` from its centre (20 m/s × its mass over 1.5 × its half-size,
/// Weibull strengths of modulus 6 from `seed`, at most 256 cracks per step) for
/// `steps` 1 ms steps, asserting after each that every fragment's surface is closed
/// with a positive volume and that every body has one, and at the end that the mass
/// is conserved to 1e-12; returns how many bodies there are then. `case` names the
/// run in the messages.
fn blast_keeping_every_fragment_closed(
    mesh: bevy_fracture::sim::mesh::TetMesh,
    seed: u64,
    steps: usize,
    case: &str,
) -> usize {
    blast_keeping_every_surface_closed(mesh, seed, steps, None, true, case)
}

/// [`blast_keeping_every_fragment_closed`] with an `impulse` (N·s; `None`: 20 m/s ×
/// the mass) and, unless `positive`, fragments allowed to enclose a negative volume
/// (a blast one step cannot resolve turns linear elements inside out), only closed.
fn blast_keeping_every_surface_closed(
    mesh: bevy_fracture::sim::mesh::TetMesh,
    seed: u64,
    steps: usize,
    impulse: Option<f64>,
    positive: bool,
    case: &str,
) -> usize {
    let (mut set, mass) = blast_set(mesh, seed, impulse);
    for step in 0..steps {
        set.step(1e-3).unwrap();
        for (k, b) in set.drawn_bodies().enumerate() {
            let v = b.enclosed_volume();
            assert!(
                v.is_ok_and(|v| v > 0.0 || !positive),
                "{case}, step {step}, fragment {k} of {}: {v:?}",
                set.bodies.len()
            );
        }
        assert_eq!(
            set.drawn_bodies().count(),
            set.bodies.len(),
            "{case}, step {step}: bodies with nothing to draw"
        );
    }
    assert!((set.total_mass() - mass).abs() < 1e-12 * mass);
    set.bodies.len()
}

/// `mesh` (E = 100 MPa, ν = 0.25, 2000 kg/m³, fracture stress 100 kPa) blasted from
/// its centre with `impulse` (N·s; `None`: 20 m/s × its mass) over 1.5 × its
/// half-size, breaking with Weibull strengths of modulus 6 from `seed` and at most
/// 256 cracks per step; with its mass, kg.
fn blast_set(mesh: bevy_fracture::sim::mesh::TetMesh, seed: u64, impulse: Option<f64>) -> (FractureSet, f64) {
    use bevy_fracture::sim::fracture::StrengthSpread;
    let material = ElasticMaterial::new(1e8, 0.25, 2000.0).with_fracture_stress(1e5);
    let mut body = Body::new(mesh, material, BodySettings::default()).unwrap();
    let (lo, hi) = body.mesh().bounds();
    let (center, half) = ((lo + hi) / 2.0, (hi - lo).max() / 2.0);
    let mass = body.total_mass();
    body.apply_explosion(center, impulse.unwrap_or(20.0 * mass), 1.5 * half);
    let criterion = CrackCriterion {
        spread: StrengthSpread::Weibull { modulus: 6.0, seed },
        max_cracks_per_step: 256,
        ..Default::default()
    };
    (FractureSet::new(body, criterion), mass)
}

/// A closed OBJ surface of a box `size` (m) about the origin, each face cut into
/// `n` × `n` squares of two triangles, outward.
fn box_obj(size: [f64; 3], n: usize) -> String {
    let mut index: std::collections::HashMap<[i64; 3], usize> = Default::default();
    let (mut vertices, mut faces) = (String::new(), String::new());
    let mut vertex = |p: [f64; 3]| {
        let key = p.map(|c| (c * 1e9).round() as i64);
        let next = index.len() + 1;
        *index.entry(key).or_insert_with(|| {
            vertices.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
            next
        })
    };
    for axis in 0..3 {
        let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
        for sign in [-1.0, 1.0] {
            for i in 0..n {
                for j in 0..n {
                    let at = |a: usize, b: usize| {
                        let mut p = [0.0; 3];
                        p[axis] = sign * size[axis] / 2.0;
                        p[u] = size[u] * (a as f64 / n as f64 - 0.5);
                        p[w] = size[w] * (b as f64 / n as f64 - 0.5);
                        p
                    };
                    let q = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)].map(&mut vertex);
                    let tris = if sign > 0.0 {
                        [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
                    } else {
                        [[q[0], q[2], q[1]], [q[0], q[3], q[2]]]
                    };
                    for t in tris {
                        faces.push_str(&format!("f {} {} {}\n", t[0], t[1], t[2]));
                    }
                }
            }
        }
    }
    vertices + &faces
}

#[test]
fn a_blast_through_boxes_whose_flat_faces_run_through_their_elements_centroids_leaves_every_fragment_closed() {
    // A 1 m × 1 m × 8 cm plate and a 40 cm cube meshed from their OBJ surfaces: the
    // mesher's lattice lies symmetric about their faces, so faces run exactly through
    // centroids of the elements straddling them and through the cut points of edges
    // crossing them, and the lines from a centroid to a corner can lie in a face.
    // Clipping there made one point under several names (the line to each corner
    // piercing the face at the centroid; a fine edge crossing a cone plane where the
    // line to a cut point pierces it; the surface's own vertex at a cut point met as
    // a cone edge's crossing), a crossing that is nowhere (a cone plane meeting an
    // edge that lies in it), and, on the cube, a trace on a crack wall running out
    // from its apex and back (a wedge of the face with no width), which set the
    // wall's side on one side of it only: holes in the fragments from the second
    // step on. After every step every fragment is closed, with positive volume, and
    // drawn.
    use bevy_fracture::sim::mesh::{Resolution, read_obj_surface, tetrahedralize_surface};
    for (name, size, cells, tets, seed, steps) in [
        ("the plate", [1.0, 1.0, 0.08], 12, 4_000, 1, 5),
        ("the cube", [0.4, 0.4, 0.4], 10, 5_000, 3, 8),
    ] {
        let surface = read_obj_surface(box_obj(size, cells).as_bytes()).unwrap();
        let mesh = tetrahedralize_surface(&surface, Resolution::TargetTets(tets)).unwrap();
        // The OBJ's coordinates are read as f32.
        let on_face = some_centroid(&mesh, |c| (0..3).any(|d| c[d].abs() == (size[d] / 2.0) as f32 as f64));
        assert!(on_face, "some element's centroid lies in a face of {name}");
        let bodies = blast_keeping_every_fragment_closed(mesh, seed, steps, name);
        assert!(bodies >= 30, "the blast shatters {name} ({bodies} bodies)");
    }
}

#[test]
fn a_blast_94_times_as_hard_leaves_every_fragment_of_a_plate_closed_where_a_crack_line_lies_in_its_face() {
    // The plate of the test above blasted 94 times as hard (3e5 N·s on its 160 kg,
    // nodes at ~1,100 m/s in a 1 ms step), which can turn linear elements inside out
    // in one step; its cracks then meet its face x = -0.5 m where the face runs
    // through an element's centroid and through the cut point of one of its edges,
    // cut at its middle: the line from the centroid to that point lies in the face,
    // and pierces it nowhere in particular. A vertex placed there (far outside the
    // element) and a crossing found where the clipped face ran along that line by
    // round-off left an edge in three triangles from the fourth step on. Every
    // fragment stays closed.
    use bevy_fracture::sim::mesh::{Resolution, read_obj_surface, tetrahedralize_surface};
    let surface = read_obj_surface(box_obj([1.0, 1.0, 0.08], 12).as_bytes()).unwrap();
    let mesh = tetrahedralize_surface(&surface, Resolution::TargetTets(9_000)).unwrap();
    let bodies = blast_keeping_every_surface_closed(mesh, 5, 5, Some(3e5), false, "the plate");
    assert!(bodies >= 30, "the blast shatters the plate ({bodies} bodies)");
}

#[test]
fn a_blast_past_a_sharp_tip_leaves_every_fragment_closed_where_the_tips_faces_lie_in_other_elements() {
    // A five-pointed star prism blasted 94 times as hard as the other blasts. An
    // element straddling a point's thin tip (the ridge x = 0.6 m, y = 0) is cut
    // twice; which of its crack walls lie in the material was judged by the
    // surface's part in that element alone, by its point nearest the wall. For a
    // wall past the tip that point was a corner of that part on an element face,
    // where the element held one triangle of one of the tip's faces and two of the
    // other's: their pseudonormal leant to the second face and put the wall inside,
    // its neighbour across an edge outside, and from the 30th step the fragment
    // holding it was open there. The whole surface, where it is closed, decides.
    use bevy_fracture::sim::mesh::{Resolution, read_obj_surface, tetrahedralize_surface};
    let surface = read_obj_surface(star_obj().as_bytes()).unwrap();
    let mesh = tetrahedralize_surface(&surface, Resolution::TargetTets(15_000)).unwrap();
    let bodies = blast_keeping_every_surface_closed(mesh, 88, 30, Some(3e5), false, "the star");
    assert!(bodies >= 100, "the blast shatters the star ({bodies} bodies)");
}

#[test]
fn a_blast_where_a_crack_runs_in_a_flat_face_through_elements_centroids_leaves_every_fragment_closed() {
    // An L-shaped prism whose face x = 0 runs, like the plate's, through the
    // centroids of the elements straddling it and the middles of their edges across
    // it, under a blast 94 times as hard. Cracks there cut those edges at their
    // middles, in the face: the cones from such an element's centroid over the
    // regions of its faces then had sides lying in the surface, and the surface's
    // polygons there went to the cones on both sides: the same replica drew one
    // twice, an open edge from the third step on. The cones' apex is now moved off
    // the surface, by 1e-3 of the element's size.
    use bevy_fracture::sim::mesh::{Resolution, read_obj_surface, tetrahedralize_surface};
    let outline = [
        [0.0, 0.0],
        [0.15, 0.0],
        [0.3, 0.0],
        [0.45, 0.0],
        [0.6, 0.0],
        [0.6, 0.05],
        [0.6, 0.1],
        [0.6, 0.15],
        [0.6, 0.2],
        [0.5, 0.2],
        [0.4, 0.2],
        [0.3, 0.2],
        [0.2, 0.2],
        [0.2, 0.3],
        [0.2, 0.4],
        [0.2, 0.5],
        [0.2, 0.6],
        [0.15, 0.6],
        [0.1, 0.6],
        [0.05, 0.6],
        [0.0, 0.6],
        [0.0, 0.45],
        [0.0, 0.3],
        [0.0, 0.15],
    ];
    let obj = prism_obj(&outline, [0.1, 0.1], &[-0.1, -0.05, 0.0, 0.05, 0.1]);
    let mesh = tetrahedralize_surface(
        &read_obj_surface(obj.as_bytes()).unwrap(),
        Resolution::TargetTets(6_000),
    )
    .unwrap();
    let on_face = some_centroid(&mesh, |c| c.x.abs() < 1e-12);
    assert!(on_face, "the face x = 0 runs through elements' centroids");
    let bodies = blast_keeping_every_surface_closed(mesh, 209, 4, Some(3e5), false, "the L prism");
    assert!(bodies >= 10, "the blast breaks the prism ({bodies} bodies)");
}

/// A closed OBJ surface of a five-pointed star prism: points 0.6 m and notches
/// 0.22 m from its axis (z), the first point on +x, 0.3 m thick about z = 0; its
/// coordinates rounded to 9 decimals, as in the OBJ the sweep that found the hole
/// blasted.
fn star_obj() -> String {
    let outline: Vec<[f64; 2]> = (0..10)
        .map(|k| {
            let (r, angle) = (
                if k % 2 == 0 { 0.6 } else { 0.22 },
                k as f64 * std::f64::consts::PI / 5.0,
            );
            [r * angle.cos(), r * angle.sin()].map(|c| format!("{c:.9}").parse().unwrap())
        })
        .collect();
    let layers: Vec<f64> = (0..7)
        .map(|l| format!("{:.9}", -0.15 + 0.05 * l as f64).parse().unwrap())
        .collect();
    prism_obj(&outline, [0.0, 0.0], &layers)
}

/// Whether the centroid of some element of `mesh` (at rest) satisfies `on`.
fn some_centroid(mesh: &bevy_fracture::sim::mesh::TetMesh, on: impl Fn(&Vec3) -> bool) -> bool {
    mesh.tets()
        .iter()
        .any(|t| on(&(t.iter().map(|&n| mesh.nodes()[n as usize]).sum::<Vec3>() / 4.0)))
}

/// A closed OBJ surface of the polygon `outline` (x, y, counter-clockwise; star-shaped
/// about `centre`) extruded through the heights `layers` (z, rising): its sides in
/// rows of quads between the layers, its ends fanned from `centre`, outward.
fn prism_obj(outline: &[[f64; 2]], centre: [f64; 2], layers: &[f64]) -> String {
    let (n, top) = (outline.len(), layers.len() - 1);
    let mut obj = String::new();
    for z in layers {
        for [x, y] in outline {
            obj.push_str(&format!("v {x} {y} {z}\n"));
        }
    }
    let (bottom, up) = (layers.len() * n + 1, layers.len() * n + 2);
    obj.push_str(&format!(
        "v {} {} {}\nv {} {} {}\n",
        centre[0], centre[1], layers[0], centre[0], centre[1], layers[top]
    ));
    for layer in 0..top {
        for k in 0..n {
            let (a, b) = (layer * n + k + 1, layer * n + (k + 1) % n + 1);
            obj.push_str(&format!("f {a} {b} {}\nf {a} {} {}\n", b + n, b + n, a + n));
        }
    }
    for k in 0..n {
        let next = (k + 1) % n;
        obj.push_str(&format!(
            "f {bottom} {} {}\nf {up} {} {}\n",
            next + 1,
            k + 1,
            top * n + k + 1,
            top * n + next + 1
        ));
    }
    obj
}

/// The notched bar pulled until its first crack opens at the notch (before it comes
/// apart): the body, its fracture (every overstressed element cracks in a step, no
/// per-step limit), and the replicas of the elements the crack split (those holding a
/// piece of two or more nodes, which can split further).
fn first_crack() -> (Body, Fracturing, Vec<usize>) {
    let criterion = CrackCriterion {
        max_cracks_per_step: usize::MAX,
        ..Default::default()
    };
    let mut set = FractureSet::new(notched_bar(1.5e6), criterion);
    for step in 0.. {
        for (body, _) in &mut set.bodies {
            pull_tip(body, step);
        }
        if set.step(1e-3).unwrap().topology_changes > 0 {
            break;
        }
    }
    assert_eq!(set.bodies.len(), 1, "the first crack does not part the bar");
    let (body, fracture) = set.bodies.pop().unwrap();
    let split = fracture.split().expect("the crack opened");
    let cut: Vec<usize> = (0..split.mesh.tet_count())
        .filter(|&r| split.element_piece[r] != 0b1111 && split.element_piece[r].count_ones() >= 2)
        .collect();
    assert!(!cut.is_empty());
    (body, fracture, cut)
}

/// Sets `body` to its rest shape stretched by `strain` along `axis` (ν = 0, so the
/// stress is uniaxial: E × strain along `axis` in every element, replicas included).
fn stretch(body: &mut Body, axis: Vec3, strain: f64) {
    let rest = body.mesh().nodes().to_vec();
    body.set_positions(|i, _| rest[i] + axis * (strain * rest[i].dot(&axis)));
    body.set_velocities(|_, _| Vec3::zeros());
}

#[test]
fn a_fragment_cut_out_of_cracked_elements_alone_says_it_can_crack_no_more_and_stays_whole() {
    // After a blast most fragments are made of pieces of cracked elements only: each
    // a piece of one node, or of an element shared with another fragment, which the
    // criterion never takes (the crack bounding it carries no traction; the element's
    // material is fixed in shape). Each body says whether it can crack again by exactly
    // that rule. One that cannot, stretched to ten times the fracture stress, stays
    // as it is; the same stretch cracks a body that can.
    use bevy_fracture::sim::mesh::box_lattice;
    let mesh = box_lattice(Vec3::zeros(), Vec3::new(2.0, 1.0, 1.0), [16, 8, 8]).unwrap();
    let (mut set, _) = blast_set(mesh, 3, None);
    let material = *set.bodies[0].0.material();
    let strain = 10.0 * material.fracture_stress / material.youngs_modulus;
    for _ in 0..12 {
        set.step(1e-3).unwrap();
    }
    let (mut spent, mut cracked_again, mut able) = (0, 0, 0);
    for (k, (b, fracture)) in set.bodies.iter_mut().enumerate() {
        let split = fracture.split().expect("every body of the blast is cut");
        let may = (0..b.mesh().tet_count()).any(|r| {
            let piece = split.element_piece[r];
            let owned = fracture.domain().owned(split.element_origin[r] as usize);
            piece == 0b1111 || (piece.count_ones() >= 2 && owned == 0b1111)
        });
        assert_eq!(fracture.can_crack(), may, "body {k}");
        stretch(b, Vec3::x(), strain);
        let events = fracture.step(b).unwrap();
        if may {
            able += 1;
            cracked_again += !events.cracked_elements.is_empty() as usize;
        } else {
            spent += 1;
            assert!(
                events.cracked_elements.is_empty() && !events.topology_changed,
                "body {k} cannot crack, yet cracked"
            );
        }
    }
    assert!(spent >= 10 && able >= 1, "{spent} bodies spent, {able} able to crack");
    assert!(
        cracked_again >= 1,
        "the stretch cracks none of the {able} bodies that can crack"
    );
}

#[test]
fn a_piece_of_a_cut_element_cracks_again_along_its_crack_but_not_across_it() {
    // A crack face carries no traction, so a piece of a cut element bears no stress
    // across the crack that made it: pulled across (along the bar, the first crack's
    // normal), its replica's stress is its void part's and must not crack it again
    // (that would carve slivers off the crack face). Pulled along the crack (across
    // the bar), the pieces crack again like whole elements, and the invariants hold.
    let strain = 2.0 * 1.5e6 / 1e8; // twice the strength, E = 100 MPa
    let roots = |f: &Fracturing, replicas: &[usize]| -> Vec<usize> {
        replicas.iter().map(|&r| f.root_elements()[r] as usize).collect()
    };

    let (mut body, mut fracture, cut) = first_crack();
    let cut_roots = roots(&fracture, &cut);
    stretch(&mut body, Vec3::x(), strain);
    assert!(
        cut.iter().any(|&r| body.principal_stress(r).0 > 1.5e6),
        "the cut elements' replicas are stressed past the strength"
    );
    let across = fracture.step(&mut body).unwrap();
    assert!(!across.cracked_elements.is_empty(), "whole elements crack");
    assert!(
        across.cracked_elements.iter().all(|e| !cut_roots.contains(e)),
        "no piece cracks again across its own crack"
    );

    let (mut body, mut fracture, cut) = first_crack();
    let cut_roots = roots(&fracture, &cut);
    let (mass, volume) = (body.total_mass(), body.mesh().material_volume());
    stretch(&mut body, Vec3::y(), strain);
    let along = fracture.step(&mut body).unwrap();
    let again: Vec<&usize> = along
        .cracked_elements
        .iter()
        .filter(|e| cut_roots.contains(e))
        .collect();
    eprintln!(
        "{} replicas of cut elements; across: {} elements crack; along: {}, {} of them cut before, {} fragments",
        cut.len(),
        across.cracked_elements.len(),
        along.cracked_elements.len(),
        again.len(),
        along.broken_off
    );
    assert!(!again.is_empty(), "pieces crack again along their crack");
    let mut bodies = vec![body];
    bodies.extend(fracture.take_fragments().into_iter().map(|f| f.body));
    let total: f64 = bodies.iter().map(|b| b.total_mass()).sum();
    let material: f64 = bodies.iter().map(|b| b.mesh().material_volume()).sum();
    assert!((total - mass).abs() < 1e-12 * mass, "mass conserved: {total} vs {mass}");
    assert!((material - volume).abs() < 1e-9 * volume, "volume conserved");
    for b in &bodies {
        let (mesh, s) = (b.mesh(), b.mesh().surface());
        let rest = s.enclosed_volume(&s.positions(mesh.tets(), mesh.nodes())).unwrap();
        let v = mesh.material_volume();
        assert!(
            (rest - v).abs() < 1e-6 * v,
            "closed, enclosing the material: {rest} vs {v}"
        );
    }
}

/// A bar of 12,288 elements (large enough to be rebuilt beside its surface's
/// drawing: 4,096 or more), E = 100 MPa, ν = 0, fracture stress 1.5 MPa, no gravity;
/// with its material and settings.
fn large_bar() -> (Body, ElasticMaterial, BodySettings) {
    let mesh = bevy_fracture::sim::mesh::box_lattice(Vec3::zeros(), Vec3::new(1.0, 0.25, 0.25), [32, 8, 8]).unwrap();
    assert!(mesh.tet_count() >= 4096, "{} elements", mesh.tet_count());
    let material = ElasticMaterial::new(1e8, 0.0, 1000.0).with_fracture_stress(1.5e6);
    let settings = BodySettings {
        gravity: Vec3::zeros(),
        ..Default::default()
    };
    (Body::new(mesh, material, settings).unwrap(), material, settings)
}

/// The body's first step (1 ms) solves with the factor fracture prepared (it does not
/// refactor) and gives, to 1e-12 of the largest speed, the velocities of a body built
/// afresh on its mesh and state and factorised in its own first step.
fn first_step_solves_with_the_prepared_factor(body: &mut Body, material: ElasticMaterial, settings: BodySettings) {
    let mut twin = Body::new(body.mesh().clone(), material, settings).unwrap();
    let (p, v) = (body.positions(), body.velocities_flat().to_vec());
    twin.set_positions(|i, _| p[i]);
    twin.set_velocities(|i, _| Vec3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2]));
    let (mine, theirs) = (body.step(1e-3).unwrap(), twin.step(1e-3).unwrap());
    assert!(!mine.refactored && theirs.refactored, "{mine:?} / {theirs:?}");
    let (a, b) = (body.velocities_flat(), twin.velocities_flat());
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let diff = a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    eprintln!("first step against a freshly factorised twin: |Δv| {diff:.2e} of {scale:.2e} m/s");
    assert!(
        diff <= 1e-12 * scale,
        "the same step to round-off: {diff:e} of {scale:e}"
    );
}

/// Five more free steps of 1 ms: finite, and no energy gained (implicit Euler only
/// dissipates).
fn steps_on_with_bounded_energy(body: &mut Body) {
    let before = body.total_energy();
    for _ in 0..5 {
        body.step(1e-3).unwrap();
    }
    assert!(
        body.total_energy().is_finite() && body.total_energy() <= before * (1.0 + 1e-9),
        "steps on, energy bounded: {} after {before}",
        body.total_energy()
    );
}

#[test]
fn a_large_body_cracked_open_in_one_piece_is_rebuilt_with_the_surface_its_split_drew() {
    // A body of 4,096 elements or more that holds together is rebuilt while its
    // split's surface is drawn, and gets that surface after: the body's surface must
    // be the split's, closed, and the body must step on (its solver was prepared
    // during the rebuild).
    let (mut body, material, settings) = large_bar();
    let criterion = CrackCriterion {
        max_cracks_per_step: 4,
        ..Default::default()
    };
    let mut fracture = Fracturing::new(&body, criterion);
    body.step(1e-3).unwrap(); // the step its solver is prepared for
    stretch(&mut body, Vec3::x(), 2.0 * 1.5e6 / 1e8);
    let events = fracture.step(&mut body).unwrap();
    assert!(events.topology_changed && events.broken_off == 0, "{events:?}");
    // Its surface was drawn (on the other thread), and that time is reported.
    assert!(events.surface_seconds > 0.0, "{events:?}");
    let split = fracture.split().expect("the cracks opened");
    let (mine, drawn) = (body.mesh().surface(), split.mesh.surface());
    assert!(!mine.triangles.is_empty());
    assert!(crate::same_surface(mine, drawn), "the split's surface, to the bit");
    let (mesh, rest) = (body.mesh(), mine.positions(body.mesh().tets(), body.mesh().nodes()));
    let (enclosed, v) = (mine.enclosed_volume(&rest).unwrap(), mesh.material_volume());
    assert!(
        (enclosed - v).abs() < 1e-6 * v,
        "closed, enclosing the material: {enclosed} vs {v}"
    );
    // Its factor for the last step's Δt was made with it (the linear model's matrix
    // depends on nothing else): its first step solves with it, as a body built on
    // the same mesh and state and factorised there does — to round-off, since the
    // rebuilt body eliminates in the order it inherited from the uncracked one
    // (`a_body_cracked_a_little_keeps_its_parents_elimination_order_and_its_fill`).
    first_step_solves_with_the_prepared_factor(&mut body, material, settings);
    steps_on_with_bounded_energy(&mut body);
}

#[test]
fn a_large_body_that_comes_apart_keeps_its_largest_fragment_on_that_fragments_own_split() {
    // A body of 4,096 elements or more that comes apart (the path that draws its
    // split's surface on one thread and builds its bodies from that split's parts,
    // `SplitMesh::restricted`) keeps the largest fragment. That body must be the
    // fragment's own: the elements, material and surface of its split, each node
    // where the material it holds was (the stretched rest shape), the mass of the
    // whole less what broke off, and it must step on with its energy bounded.
    // Strengths are spread (Weibull), as a game would set them, and each replica
    // keeps its root element's. The body is built while the split's surface is
    // drawn, its solver prepared for the last step's Δt: its first step solves with
    // that factor, as a body built on the same mesh and state and factorised there
    // does.
    let (mut body, material, settings) = large_bar();
    let mass = body.total_mass();
    let criterion = CrackCriterion {
        max_cracks_per_step: 4096,
        spread: bevy_fracture::sim::fracture::StrengthSpread::Weibull { modulus: 6.0, seed: 5 },
        ..Default::default()
    };
    let mut fracture = Fracturing::new(&body, criterion);
    body.step(1e-3).unwrap();
    let strain = 3.0 * 1.5e6 / 1e8;
    // Pulled until a crack crosses the section (the first steps' cracks end inside it).
    let mut steps = 0;
    let broken_off = loop {
        stretch(&mut body, Vec3::x(), strain);
        let events = fracture.step(&mut body).unwrap();
        steps += 1;
        if events.broken_off > 0 || steps == 8 {
            break events.broken_off;
        }
    };
    assert!(broken_off > 0, "came apart within {steps} steps");
    let fragments = fracture.take_fragments();
    let split = fracture.split().expect("the cracks opened");
    let kept = body.mesh();
    assert_eq!(kept.tets(), split.mesh.tets(), "the split's elements");
    assert!(
        (0..kept.tet_count()).all(|e| kept.material_fraction(e) == split.mesh.material_fraction(e)),
        "and material"
    );
    let mine = kept.surface();
    assert!(
        crate::same_surface(mine, split.mesh.surface()),
        "the split's surface, to the bit"
    );
    let rest = mine.positions(kept.tets(), kept.nodes());
    let (enclosed, v) = (mine.enclosed_volume(&rest).unwrap(), kept.material_volume());
    assert!(
        (enclosed - v).abs() < 1e-6 * v,
        "closed, enclosing the material: {enclosed} vs {v}"
    );
    for f in &fragments {
        assert!(f.body.mesh().material_volume() <= v, "the largest is kept");
    }
    let p = body.positions();
    let misplaced = (0..body.node_count())
        .filter(|&i| {
            let x = kept.nodes()[i];
            (p[i] - (x + Vec3::x() * (strain * x.x))).norm() > 1e-12
        })
        .count();
    assert_eq!(misplaced, 0, "every node where its material was");
    let total = body.total_mass() + fragments.iter().map(|f| f.body.total_mass()).sum::<f64>();
    assert!(
        (total - mass).abs() <= 1e-12 * mass,
        "mass conserved: {total} vs {mass}"
    );
    let roots = fracture.root_elements();
    let fresh = bevy_fracture::sim::fracture::StressField::for_mesh(body.mesh(), 1.5e6, criterion, |r| roots[r] as u64);
    assert!(
        (0..body.mesh().tet_count()).all(|r| fracture.field().strength(r).to_bits() == fresh.strength(r).to_bits()),
        "each replica keeps the strength drawn for its root element"
    );
    first_step_solves_with_the_prepared_factor(&mut body, material, settings);
    steps_on_with_bounded_energy(&mut body);
}

#[test]
fn pieces_of_elements_shared_with_another_fragment_take_none_of_the_per_step_slots() {
    // Fragments part through cut elements, each keeping its pieces of them with a
    // share of their material fixed then; a crack through such a piece would reshape
    // that material, so none is made. Such pieces must not be candidates either: with
    // one crack allowed per step, a fragment pulled hardest where it parted must still
    // crack, the slot going to an element that can.
    let criterion = CrackCriterion {
        max_cracks_per_step: 1,
        spatial_smoothing: 0.0,
        ..Default::default()
    };
    let mut set = FractureSet::new(notched_bar(1.5e6), criterion);
    for step in 0..2000 {
        for (body, _) in &mut set.bodies {
            pull_tip(body, step);
        }
        set.step(1e-3).unwrap();
        if set.bodies.len() > 1 {
            break;
        }
    }
    assert!(set.bodies.len() > 1, "the bar came apart");
    // The free piece (the bar's far end), and the replicas of its shared elements.
    let (mut body, mut fracture) = set
        .bodies
        .into_iter()
        .find(|(b, _)| b.mesh().nodes().iter().all(|p| p.x > 0.25))
        .expect("a piece of the far end broke off");
    let split = fracture.split().expect("a fragment's split").clone();
    let shared: Vec<usize> = (0..body.mesh().tet_count())
        .filter(|&r| fracture.domain().owned(split.element_origin[r] as usize) != 0b1111)
        .collect();
    assert!(!shared.is_empty(), "it parted through cut elements");
    let centroid_x = |r: usize| {
        body.mesh().tets()[r]
            .iter()
            .map(|&n| body.mesh().nodes()[n as usize].x)
            .sum::<f64>()
            / 4.0
    };
    let crack_x = shared.iter().map(|&r| centroid_x(r)).sum::<f64>() / shared.len() as f64;
    // Pulled across the bar (along the crack) the more the nearer the crack: the
    // uniaxial stress E ε g(x), g falling linearly from 1 at the crack, sheared by
    // nothing (u_x cancels ∂u_y/∂x), so its pieces there are the most stressed.
    let (strain, reach, y0) = (3.0 * 1.5e6 / 1e8, 0.3, 0.05);
    let rest = body.mesh().nodes().to_vec();
    body.set_positions(|i, _| {
        let (p, dy) = (rest[i], rest[i].y - y0);
        let g = 1.0 - (p.x - crack_x) / reach;
        p + Vec3::new(strain * dy * dy / (2.0 * reach), strain * dy * g, 0.0)
    });
    body.set_velocities(|_, _| Vec3::zeros());
    let most = (0..body.mesh().tet_count())
        .max_by(|&a, &b| body.principal_stress(a).0.total_cmp(&body.principal_stress(b).0))
        .unwrap();
    assert!(shared.contains(&most), "a shared piece is the most stressed replica");
    let shared_roots: Vec<usize> = shared.iter().map(|&r| fracture.root_elements()[r] as usize).collect();
    let events = fracture.step(&mut body).unwrap();
    eprintln!(
        "{} shared replicas, crack at x = {crack_x:.3}; cracked {:?}",
        shared.len(),
        events.cracked_elements
    );
    assert!(
        !events.cracked_elements.is_empty(),
        "the slot went to an element that can crack"
    );
    assert!(events.cracked_elements.iter().all(|e| !shared_roots.contains(e)));
}

#[test]
fn a_body_cracked_a_little_keeps_its_parents_elimination_order_and_its_fill() {
    // A body re-split for a few newly cut elements takes the order its factor was
    // analysed in, each node copy in its old node's place (copies of one node one
    // after another), instead of ordering its mesh afresh: as a sequence of root
    // nodes, the new order is the old one with some entries repeated. Cracks only take
    // connections away, so it fills the factor about as little as a fresh order does.
    let mut body = notched_bar(1.5e6);
    let mut fracture = Fracturing::new(&body, CrackCriterion::default());
    let roots_in_order = |body: &Body, fracture: &Fracturing| -> Vec<u32> {
        let roots = fracture.root_nodes();
        let mut seq: Vec<u32> = body
            .elimination_order()
            .unwrap()
            .iter()
            .map(|&n| roots[n as usize])
            .collect();
        seq.dedup();
        seq
    };
    let mut changes = 0;
    for step in 0..200 {
        pull_tip(&mut body, step);
        body.step(1e-3).unwrap();
        let (before, nodes) = (roots_in_order(&body, &fracture), body.node_count());
        let events = fracture.step(&mut body).unwrap();
        if !events.topology_changed || events.broken_off > 0 {
            continue;
        }
        body.step(1e-3).unwrap();
        let after = roots_in_order(&body, &fracture);
        let mut fresh = Body::new(body.mesh().clone(), *body.material(), *body.settings()).unwrap();
        fresh.step(1e-3).unwrap();
        eprintln!(
            "step {step}: {nodes} -> {} nodes, factor {} entries, fresh order {}",
            body.node_count(),
            body.factor_nnz(),
            fresh.factor_nnz()
        );
        assert!(body.node_count() > nodes);
        assert_eq!(after, before, "the parent's order, copies beside their nodes");
        assert!(
            (body.factor_nnz() as f64) < 1.1 * fresh.factor_nnz() as f64,
            "filling about as little as a fresh order"
        );
        changes += 1;
        if changes == 3 {
            return;
        }
    }
    panic!("the bar cracked open only {changes} times without coming apart");
}

#[test]
fn the_time_averaged_stress_survives_each_topology_change_in_the_replicas_holding_its_material() {
    // With temporal smoothing the criterion compares a moving average of each
    // element's stress; a crack renumbers the elements, and the average must follow
    // the material: every element of the rebuilt body, and of each fragment that broke
    // off, carries the average its material had (one of the old replicas of the same
    // root element, to the bit), not a restarted one — a body that cracks every step
    // would otherwise never be smoothed. Both rebuild paths: a small bar, and one of
    // 4,096 elements or more (rebuilt beside its surface's drawing).
    // A few cracks a step on the small bar, so that it cracks several times before it
    // comes apart (and a split body's averages are carried again).
    for (mut body, max_cracks_per_step) in [(notched_bar(1.5e6), 64), (large_bar().0, 4096)] {
        let criterion = CrackCriterion {
            // Half the weight to the last average at each 1 ms step.
            stress_time_constant: 1e-3 / std::f64::consts::LN_2,
            max_cracks_per_step,
            spread: bevy_fracture::sim::fracture::StrengthSpread::Weibull { modulus: 6.0, seed: 5 },
            ..Default::default()
        };
        let n = body.mesh().tet_count();
        let mut fracture = Fracturing::new(&body, criterion);
        body.step(1e-3).unwrap();
        let (mut changes, mut broken_off) = (0, 0);
        for _ in 0..12 {
            // A step for the average's time to pass, then the stretch it cracks under.
            body.step(1e-3).unwrap();
            stretch(&mut body, Vec3::x(), 3.0 * 1.5e6 / 1e8);
            // The average this step makes, on the elements as they are.
            let mut averaged = fracture.field().clone();
            averaged.update(&body);
            let mut by_root: std::collections::HashMap<u32, Vec<bevy_fracture::sim::Mat3>> = Default::default();
            for (r, &root) in fracture.root_elements().iter().enumerate() {
                by_root
                    .entry(root)
                    .or_default()
                    .push(averaged.smoothed_stress(r).unwrap());
            }
            let before = fracture.split().cloned();
            let events = fracture.step(&mut body).unwrap();
            if !events.topology_changed {
                continue;
            }
            changes += 1;
            if events.broken_off == 0 {
                // Still on its domain: each element carries exactly the average of the
                // old replica of its element whose piece holds its material.
                let next = fracture.split().expect("the cracks opened");
                for r in 0..next.mesh.tet_count() {
                    let e = next.element_origin[r] as usize;
                    let own = next.element_piece[r].trailing_zeros() as usize;
                    let old = before.as_ref().map_or(e, |b| b.replica_holding(e, own).unwrap());
                    assert_eq!(fracture.field().smoothed_stress(r), averaged.smoothed_stress(old));
                }
            }
            let fragments = fracture.take_fragments();
            broken_off += fragments.len();
            for f in std::iter::once(&fracture).chain(fragments.iter().map(|f| &f.fracture)) {
                for (r, root) in f.root_elements().iter().enumerate() {
                    let s = f.field().smoothed_stress(r).expect("the average is kept");
                    assert!(
                        by_root[root].contains(&s),
                        "element {r} (root {root}) carries its material's average"
                    );
                }
            }
        }
        eprintln!("{n} elements: {changes} topology changes, {broken_off} fragments broke off");
        assert!(
            changes >= 2 && broken_off > 0,
            "{changes} changes, {broken_off} broke off"
        );
    }
}

#[test]
fn every_replica_keeps_the_strength_drawn_for_its_root_element_through_re_splits_and_break_offs() {
    // With a Weibull spread each element's strength is drawn from its root element, so
    // material keeps its strength wherever it goes: every replica of every body —
    // the remnant re-split again and again, fragments on domains of their own, their
    // own re-splits — must carry exactly the strength a fresh field keyed by root
    // element gives it (the domains keep the draws rather than drawing again).
    use bevy_fracture::sim::fracture::{StrengthSpread, StressField};
    use bevy_fracture::sim::mesh::box_lattice;
    let mesh = box_lattice(Vec3::zeros(), Vec3::new(2.0, 1.0, 1.0), [12, 6, 6]).unwrap();
    let (lo, hi) = mesh.bounds();
    let material = ElasticMaterial::new(1e8, 0.25, 2000.0).with_fracture_stress(1e5);
    let mut body = Body::new(mesh, material, BodySettings::default()).unwrap();
    body.apply_explosion((lo + hi) / 2.0, 20.0 * body.total_mass(), 0.75 * (hi - lo).max());
    let criterion = CrackCriterion {
        spread: StrengthSpread::Weibull { modulus: 6.0, seed: 7 },
        max_cracks_per_step: 256,
        ..Default::default()
    };
    let mut set = FractureSet::new(body, criterion);
    let mut replicas = 0;
    for _ in 0..10 {
        set.step(1e-3).unwrap();
        for (body, fracture) in &set.bodies {
            let roots = fracture.root_elements();
            let fresh = StressField::for_mesh(body.mesh(), 1e5, criterion, |r| roots[r] as u64);
            for r in 0..body.mesh().tet_count() {
                assert_eq!(
                    fracture.field().strength(r).to_bits(),
                    fresh.strength(r).to_bits(),
                    "replica {r} of root element {}",
                    roots[r]
                );
            }
            replicas += fracture.split().map_or(0, |s| s.mesh.tet_count());
        }
    }
    assert!(
        set.bodies.len() > 20 && replicas > 10_000,
        "{} bodies",
        set.bodies.len()
    );
}
