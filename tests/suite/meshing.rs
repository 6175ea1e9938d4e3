//! Mesh builders and the surface mesher: valid, closed, outward boundaries; volumes;
//! the original surface embedded exactly.

use bevy_fracture::sim::mesh::{
    Resolution, read_obj_surface, sphere, sphere_surface, tet_signed_volume, tetrahedralize_surface, torus,
    torus_surface,
};
use bevy_fracture::sim::{TetMesh, Vec3};

use crate::boxed;

/// The boundary encloses the mesh volume (so it is closed and outward-oriented).
fn assert_boundary_encloses_volume(mesh: &TetMesh) {
    let enclosed: f64 = mesh
        .boundary_faces()
        .iter()
        .map(|f| {
            tet_signed_volume(
                &Vec3::zeros(),
                &mesh.nodes()[f[0] as usize],
                &mesh.nodes()[f[1] as usize],
                &mesh.nodes()[f[2] as usize],
            )
        })
        .sum();
    assert!(
        (enclosed - mesh.volume()).abs() < 1e-9 * mesh.volume(),
        "boundary encloses {enclosed}, elements hold {}",
        mesh.volume()
    );
}

#[test]
fn box_lattice_has_exact_volume_and_a_closed_outward_boundary() {
    let mesh = boxed([2.0, 1.0, 0.5], [4, 3, 2]);
    assert_eq!(mesh.tet_count(), 4 * 3 * 2 * 6);
    assert!((mesh.volume() - 1.0).abs() < 1e-12);
    assert_boundary_encloses_volume(&mesh);
    // Every boundary node is a surface vertex, embedded on itself.
    let s = mesh.surface();
    let pos = s.positions(mesh.tets(), mesh.nodes());
    assert_eq!(s.triangles.len(), mesh.boundary_faces().len());
    for p in &pos {
        assert!(
            p.iter()
                .zip([2.0, 1.0, 0.5])
                .any(|(&c, m)| c.abs() < 1e-12 || (c - m).abs() < 1e-12),
            "{p} is on the box"
        );
    }
}

fn assert_surface_embedded(mesh: &TetMesh, original: &[Vec3]) {
    let s = mesh.surface();
    assert_eq!(s.vertex_count(), original.len());
    let pos = s.positions(mesh.tets(), mesh.nodes());
    for (v, (p, q)) in pos.iter().zip(original).enumerate() {
        assert!((p - q).norm() < 1e-12, "vertex {v} reproduced from its element");
        let w = s.vertex_bary[v];
        assert!(
            w.iter().all(|&x| x > -1e-9),
            "vertex {v} lies inside its element: {w:?}"
        );
    }
}

#[test]
fn torus_from_its_surface_is_valid_covers_it_and_embeds_it_exactly() {
    let surface = torus_surface(0.5, 0.2, 64, 24);
    let mesh = tetrahedralize_surface(&surface, Resolution::CellSize(0.05)).unwrap();
    assert_boundary_encloses_volume(&mesh);
    assert_surface_embedded(&mesh, &surface.vertices);
    let (inner, outer) = (surface.enclosed_volume(), mesh.volume());
    // Covers the solid, by at most about one cell layer (area × h).
    assert!(
        outer > inner && outer < inner + surface.area() * 0.05 * 1.2,
        "tets {outer} vs surface {inner}"
    );
}

#[test]
fn target_tet_counts_are_met_within_ten_percent() {
    for target in [2_000, 10_000, 40_000] {
        let t = torus(0.5, 0.2, Resolution::TargetTets(target)).unwrap();
        let s = sphere(0.5, Resolution::TargetTets(target)).unwrap();
        for (name, n) in [("torus", t.tet_count()), ("sphere", s.tet_count())] {
            let r = n as f64 / target as f64;
            assert!((r - 1.0).abs() < 0.1, "{name}: {n} tets for a target of {target}");
        }
    }
}

#[test]
fn sphere_volume_converges_to_four_thirds_pi_r_cubed() {
    let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.125;
    let mut last = f64::INFINITY;
    for h in [0.2, 0.1, 0.05] {
        let mesh = sphere(0.5, Resolution::CellSize(h)).unwrap();
        let err = (mesh.volume() - exact) / exact;
        assert!(
            err > 0.0 && err < last,
            "the lattice over-covers less as it refines: {err} at h = {h}"
        );
        last = err;
    }
}

#[test]
fn obj_surface_reads_and_meshes_with_its_vertices_embedded() {
    let s = sphere_surface(1.0, 2);
    let mut text = String::from("# icosphere\no ball\n");
    for v in &s.vertices {
        text += &format!("v {} {} {}\n", v.x, v.y, v.z);
    }
    for t in &s.triangles {
        text += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    let read = read_obj_surface(text.as_bytes()).unwrap();
    // tobj renumbers vertices in order of first use: compare triangle corners.
    assert_eq!(read.triangles.len(), s.triangles.len());
    for (a, b) in read.triangles.iter().zip(&s.triangles) {
        for k in 0..3 {
            assert!((read.vertices[a[k] as usize] - s.vertices[b[k] as usize]).norm() < 1e-6);
        }
    }
    let mesh = tetrahedralize_surface(&read, Resolution::TargetTets(5_000)).unwrap();
    // OBJ stores f32-rounded text; compare with what was read.
    assert_surface_embedded(&mesh, &read.vertices);
}

#[test]
fn a_knotted_obj_surface_meshes_into_a_valid_solid_that_covers_it() {
    let bytes = std::fs::read("assets/trefoil.obj").unwrap();
    let surface = read_obj_surface(&bytes).unwrap();
    let inside = surface.enclosed_volume();
    assert!(inside > 0.0, "the OBJ is outward-oriented ({inside} m³)");
    let mesh = tetrahedralize_surface(&surface, Resolution::TargetTets(20_000)).unwrap();
    assert_boundary_encloses_volume(&mesh);
    assert_surface_embedded(&mesh, &surface.vertices);
    assert!(mesh.volume() > inside, "the lattice covers the knot");
    assert!(
        (mesh.tet_count() as f64 / 20_000.0 - 1.0).abs() < 0.1,
        "{} tets",
        mesh.tet_count()
    );
}

#[test]
fn material_fractions_make_the_mass_that_of_the_enclosed_solid() {
    use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial};
    // Down to a few cells across the thinnest part (the trefoil's 0.18 m tube is 4
    // cells across at 20K elements, where the lattice alone holds 1.9 times its volume).
    let cases = [
        ("sphere", sphere_surface(0.5, 5), [5_000, 40_000]),
        ("torus", torus_surface(0.5, 0.2, 128, 48), [5_000, 40_000]),
        (
            "trefoil",
            read_obj_surface(&std::fs::read("assets/trefoil.obj").unwrap()).unwrap(),
            [20_000, 80_000],
        ),
    ];
    for (name, surface, targets) in cases {
        let exact = surface.enclosed_volume();
        for target in targets {
            let mesh = tetrahedralize_surface(&surface, Resolution::TargetTets(target)).unwrap();
            let (lattice, material) = (mesh.volume(), mesh.material_volume());
            let err = (material - exact).abs() / exact;
            eprintln!(
                "{name} {target}: lattice covers {:+.1} %, material volume {:+.2} %",
                (lattice / exact - 1.0) * 100.0,
                (material / exact - 1.0) * 100.0
            );
            assert!(
                err < 0.01,
                "{name} at {target} tets: material volume {material} vs enclosed {exact}"
            );
            let body = Body::new(mesh, ElasticMaterial::new(1e6, 0.3, 1000.0), BodySettings::default()).unwrap();
            assert!(
                (body.total_mass() - 1000.0 * material).abs() < 1e-9 * body.total_mass(),
                "mass is ρ × material volume"
            );
        }
    }
}
