//! Bad input: each invalid mesh and material gets its typed error; random bytes fed to
//! each reader return an error, never a panic.

use bevy_fracture::sim::mesh::{MeshError, ReadError, read_gmsh, read_obj_surface, read_tetgen};
use bevy_fracture::sim::{Body, BodyError, BodySettings, Damping, ElasticMaterial, MaterialError, TetMesh, Vec3};

use crate::Rng;

fn unit_tet() -> Vec<Vec3> {
    vec![Vec3::zeros(), Vec3::x(), Vec3::y(), Vec3::z()]
}

#[test]
fn every_invalid_mesh_returns_its_typed_error() {
    assert_eq!(TetMesh::new(vec![], vec![]).unwrap_err(), MeshError::Empty);
    assert!(matches!(
        TetMesh::new(unit_tet(), vec![[0, 1, 2, 9]]),
        Err(MeshError::IndexOutOfRange { tet: 0, index: 9, .. })
    ));
    assert!(matches!(
        TetMesh::new(unit_tet(), vec![[0, 1, 1, 3]]),
        Err(MeshError::RepeatedNode { tet: 0, node: 1 })
    ));
    assert!(matches!(
        TetMesh::new(unit_tet(), vec![[0, 2, 1, 3]]),
        Err(MeshError::Inverted { tet: 0, .. })
    ));
    let flat = vec![Vec3::zeros(), Vec3::x(), Vec3::y(), Vec3::new(0.3, 0.3, 1e-12)];
    assert!(matches!(
        TetMesh::new(flat, vec![[0, 1, 2, 3]]),
        Err(MeshError::Degenerate { tet: 0, .. })
    ));
    let mut nan = unit_tet();
    nan[2].y = f64::NAN;
    assert_eq!(
        TetMesh::new(nan, vec![[0, 1, 2, 3]]).unwrap_err(),
        MeshError::NonFiniteNode { node: 2 }
    );
    assert!(matches!(
        TetMesh::new(unit_tet(), vec![[0, 1, 2, 3], [1, 2, 0, 3]]),
        Err(MeshError::DuplicateElement { first: 0, second: 1 })
    ));
    let mut extra = unit_tet();
    extra.push(Vec3::new(5.0, 5.0, 5.0));
    assert_eq!(
        TetMesh::new(extra, vec![[0, 1, 2, 3]]).unwrap_err(),
        MeshError::UnreferencedNode { node: 4 }
    );
    // Three tetrahedra on one face.
    let nodes = vec![
        Vec3::zeros(),
        Vec3::x(),
        Vec3::y(),
        Vec3::z(),
        Vec3::new(0.2, 0.2, 2.0),
        Vec3::new(0.3, 0.3, -1.0),
    ];
    assert!(matches!(
        TetMesh::new(nodes, vec![[0, 1, 2, 3], [0, 1, 2, 4], [0, 2, 1, 5]]),
        Err(MeshError::NonManifoldFace { count: 3, .. })
    ));
    // Two tetrahedra sharing only an edge: that edge has four boundary triangles.
    let nodes = vec![
        Vec3::zeros(),
        Vec3::x(),
        Vec3::y(),
        Vec3::z(),
        Vec3::new(0.0, -1.0, 0.0),
        Vec3::new(0.0, 0.0, -1.0),
    ];
    assert!(matches!(
        TetMesh::new(nodes, vec![[0, 1, 2, 3], [0, 1, 4, 5]]),
        Err(MeshError::NonManifoldEdge { count: 4, .. })
    ));
}

#[test]
fn every_impossible_material_returns_its_typed_error() {
    let ok = ElasticMaterial::new(1e6, 0.3, 1000.0);
    assert_eq!(ok.validate(), Ok(()));
    let cases = [
        (
            ElasticMaterial {
                youngs_modulus: 0.0,
                ..ok
            },
            MaterialError::YoungsModulus(0.0),
        ),
        (
            ElasticMaterial {
                youngs_modulus: -1.0,
                ..ok
            },
            MaterialError::YoungsModulus(-1.0),
        ),
        (
            ElasticMaterial {
                poisson_ratio: 0.5,
                ..ok
            },
            MaterialError::PoissonRatio(0.5),
        ),
        (
            ElasticMaterial {
                poisson_ratio: -0.1,
                ..ok
            },
            MaterialError::PoissonRatio(-0.1),
        ),
        (ElasticMaterial { density: 0.0, ..ok }, MaterialError::Density(0.0)),
        (
            ElasticMaterial {
                damping: Damping::Uniform(-1.0),
                ..ok
            },
            MaterialError::Damping(-1.0),
        ),
        (
            ElasticMaterial {
                damping: Damping::Rayleigh { alpha: 0.0, beta: -2.0 },
                ..ok
            },
            MaterialError::Damping(-2.0),
        ),
        (
            ElasticMaterial {
                fracture_stress: 0.0,
                ..ok
            },
            MaterialError::FractureStress(0.0),
        ),
    ];
    for (m, err) in cases {
        assert_eq!(m.validate(), Err(err));
    }
    assert!(matches!(
        ElasticMaterial {
            youngs_modulus: f64::NAN,
            ..ok
        }
        .validate(),
        Err(MaterialError::YoungsModulus(_))
    ));
    let mesh = TetMesh::new(unit_tet(), vec![[0, 1, 2, 3]]).unwrap();
    let bad = ElasticMaterial { density: -5.0, ..ok };
    assert!(matches!(
        Body::new(mesh, bad, BodySettings::default()),
        Err(BodyError::ElasticMaterial(MaterialError::Density(_)))
    ));
    for preset in [
        ElasticMaterial::glass(),
        ElasticMaterial::ceramic(),
        ElasticMaterial::marble(),
        ElasticMaterial::concrete(),
        ElasticMaterial::acrylic(),
        ElasticMaterial::steel(),
        ElasticMaterial::rubber(),
        ElasticMaterial::ice(),
    ] {
        assert_eq!(preset.validate(), Ok(()), "{preset:?}");
    }
}

#[test]
fn a_non_finite_step_is_an_error_and_leaves_the_state_intact() {
    let mesh = TetMesh::new(unit_tet(), vec![[0, 1, 2, 3]]).unwrap();
    let mut body = Body::new(mesh, ElasticMaterial::new(1e6, 0.3, 1000.0), BodySettings::default()).unwrap();
    body.step(0.01).unwrap();
    let before = (body.positions_flat().to_vec(), body.velocities_flat().to_vec());
    body.apply_force(3, Vec3::new(f64::INFINITY, 0.0, 0.0));
    assert!(body.step(0.01).is_err());
    assert_eq!(
        (body.positions_flat().to_vec(), body.velocities_flat().to_vec()),
        before
    );
    assert!(body.step(-1.0).is_err() && body.step(f64::NAN).is_err());
}

fn random_bytes(seed: u64, len: usize, printable: bool) -> Vec<u8> {
    let mut rng = Rng(seed);
    (0..len)
        .map(|_| {
            let b = rng.next_u64() as u8;
            let alphabet = b" 0123456789.-e\n$#abcdefMshFormatNodesElements";
            if printable {
                alphabet[b as usize % alphabet.len()]
            } else {
                b
            }
        })
        .collect()
}

#[test]
fn random_bytes_fed_to_every_reader_return_errors_never_panics() {
    let prefixes: [&[u8]; 4] = [
        b"",
        b"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n",
        b"$MeshFormat\n2.2 0 8\n$EndMeshFormat\n",
        b"4 3 0 0\n",
    ];
    for seed in 0..200u64 {
        for printable in [false, true] {
            let body = random_bytes(seed, 16 + (seed as usize * 37) % 3000, printable);
            for prefix in prefixes {
                let bytes = [prefix, &body[..]].concat();
                assert!(read_gmsh(&bytes).is_err());
                assert!(read_tetgen(&bytes, &body).is_err());
                // OBJ accepts nearly anything as text; it must still not panic, and
                // must not return a surface with no triangles.
                if let Ok(s) = read_obj_surface(&bytes) {
                    assert!(!s.triangles.is_empty());
                }
            }
        }
    }
}

#[test]
fn truncated_and_corrupted_files_are_typed_errors() {
    let good = std::fs::read("assets/cube.msh").unwrap();
    let mesh = read_gmsh(&good).unwrap();
    assert_eq!(mesh.tet_count(), 24);
    for cut in [10, good.len() / 3, good.len() / 2, good.len() - 20] {
        assert!(read_gmsh(&good[..cut]).is_err(), "truncated at {cut}");
    }
    let v2 = std::fs::read("assets/tet2.msh").unwrap();
    assert_eq!(read_gmsh(&v2).unwrap().tet_count(), 2);
    let text = String::from_utf8(v2)
        .unwrap()
        .replace("3 4 2 0 1 1 3 2 5", "3 4 2 0 1 1 3 2 9");
    assert!(matches!(
        read_gmsh(text.as_bytes()),
        Err(ReadError::UndefinedNode { .. })
    ));
    let node = std::fs::read("assets/cube.node").unwrap();
    let ele = std::fs::read("assets/cube.ele").unwrap();
    assert_eq!(read_tetgen(&node, &ele).unwrap().tet_count(), 6);
    assert!(read_tetgen(&node, &ele[..ele.len() / 2]).is_err());
    assert!(matches!(
        read_obj_surface(b"v 0 0 0\nv 1 0 0\n"),
        Err(ReadError::Nothing { .. })
    ));
}
