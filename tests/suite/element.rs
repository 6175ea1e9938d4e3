//! Element stiffness: symmetry, rigid modes, consistency with the energy, patch test.

use bevy_fracture::sim::fem::{ElementShape, element_stiffness, element_stiffness_block, stress_from_strain};
use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, Vec3};
use nalgebra::{SVector, SymmetricEigen};

use crate::{Rng, boxed};

fn irregular_tet() -> [Vec3; 4] {
    [
        Vec3::new(0.1, -0.2, 0.05),
        Vec3::new(1.3, 0.1, -0.1),
        Vec3::new(0.2, 0.9, 0.3),
        Vec3::new(0.4, 0.35, 1.1),
    ]
}

#[test]
fn element_stiffness_is_symmetric_psd_with_exactly_six_rigid_modes() {
    let material = ElasticMaterial::new(5e9, 0.3, 2000.0);
    let shape = ElementShape::new(&irregular_tet());
    let k = element_stiffness(&shape, &material);
    let scale = k.abs().max();
    assert!((k - k.transpose()).abs().max() < 1e-12 * scale, "K_j is symmetric");
    let eig = SymmetricEigen::new(k);
    let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    let zero = 1e-10 * scale;
    assert!(ev.iter().all(|&l| l > -zero), "K_j is positive semi-definite: {ev:?}");
    let zeros = ev.iter().filter(|&&l| l.abs() < zero).count();
    assert_eq!(
        zeros, 6,
        "exactly six zero eigenvalues (3 translations + 3 rotations): {ev:?}"
    );
    assert!(
        ev[6] > 1e-3 * scale,
        "the seventh eigenvalue is a real deformation mode"
    );
}

#[test]
fn closed_form_blocks_equal_the_papers_v_bt_e_b() {
    let material = ElasticMaterial::new(7e10, 0.22, 2500.0);
    let shape = ElementShape::new(&irregular_tet());
    let k = element_stiffness(&shape, &material);
    for a in 0..4 {
        for b in 0..4 {
            let block = element_stiffness_block(&shape, material.lambda(), material.mu(), a, b);
            let reference = k.fixed_view::<3, 3>(3 * a, 3 * b);
            assert!(
                (block - reference).abs().max() < 1e-9 * k.abs().max(),
                "block ({a},{b})"
            );
        }
    }
}

#[test]
fn elastic_forces_match_finite_differences_of_the_energy() {
    let mesh = boxed([1.0, 0.5, 0.5], [2, 1, 1]);
    let mut body = Body::new(mesh, ElasticMaterial::new(1e6, 0.35, 1000.0), BodySettings::default()).unwrap();
    let mut rng = Rng(7);
    let offsets: Vec<Vec3> = (0..body.node_count())
        .map(|_| Vec3::new(rng.signed(), rng.signed(), rng.signed()) * 0.01)
        .collect();
    body.set_positions(|i, x| x + offsets[i]);
    let forces = body.elastic_forces();
    let base: Vec<Vec3> = body.positions();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    let fmax = forces.iter().map(|f| f.norm()).fold(0.0, f64::max);
    for i in 0..body.node_count() {
        for c in 0..3 {
            let mut at = |d: f64| {
                body.set_positions(|j, _| {
                    let mut p = base[j];
                    if j == i {
                        p[c] += d;
                    }
                    p
                });
                body.elastic_energy()
            };
            let fd = -(at(h) - at(-h)) / (2.0 * h);
            worst = worst.max((fd - forces[i][c]).abs());
        }
    }
    assert!(
        worst < 1e-6 * fmax,
        "central differences of U agree with −K u: worst {worst:e} vs |f| {fmax:e}"
    );
}

#[test]
fn patch_test_linear_field_gives_constant_strain_and_stress() {
    // u(x) = G x + c with a general (non-symmetric) gradient G.
    let g = nalgebra::Matrix3::new(1e-3, 2e-4, -3e-4, 5e-4, -7e-4, 1e-4, -2e-4, 4e-4, 6e-4);
    let c = Vec3::new(0.01, -0.02, 0.03);
    let material = ElasticMaterial::new(2e9, 0.3, 1000.0);
    let mesh = boxed([1.0, 0.7, 0.4], [4, 3, 2]);
    let mut body = Body::new(mesh, material, BodySettings::default()).unwrap();
    body.set_positions(|_, x| x + g * x + c);
    let eps = (g + g.transpose()) * 0.5;
    let expected = nalgebra::Matrix3::identity() * (material.lambda() * eps.trace()) + eps * (2.0 * material.mu());
    for e in 0..body.mesh().tet_count() {
        let s = body.element_stress(e);
        assert!(
            (s - expected).abs().max() < 1e-9 * expected.abs().max(),
            "element {e}: {s} vs {expected}"
        );
    }
    // The strain operator too: e = B û is the Voigt strain of G.
    let shape = ElementShape::new(&irregular_tet());
    let u = irregular_tet().map(|x| g * x + c);
    let e = shape.strain(&u);
    let voigt = SVector::<f64, 6>::from([
        eps[(0, 0)],
        eps[(1, 1)],
        eps[(2, 2)],
        2.0 * eps[(0, 1)],
        2.0 * eps[(1, 2)],
        2.0 * eps[(2, 0)],
    ]);
    assert!((e - voigt).abs().max() < 1e-15);
    assert!((stress_from_strain(&material, &e) - expected).abs().max() < 1e-9 * expected.abs().max());
}

#[test]
fn patch_test_interior_nodes_are_in_equilibrium_under_a_linear_field() {
    let g = nalgebra::Matrix3::new(1e-3, 2e-4, -3e-4, 5e-4, -7e-4, 1e-4, -2e-4, 4e-4, 6e-4);
    let mesh = boxed([1.0, 1.0, 1.0], [4, 4, 4]);
    let mut body = Body::new(mesh, ElasticMaterial::new(2e9, 0.3, 1000.0), BodySettings::default()).unwrap();
    body.set_positions(|_, x| x + g * x);
    let f = body.elastic_forces();
    let fmax = f.iter().map(|v| v.norm()).fold(0.0, f64::max);
    let mut interior = 0;
    for (i, x) in body.mesh().nodes().iter().enumerate() {
        if x.iter().all(|&c| c > 1e-9 && c < 1.0 - 1e-9) {
            interior += 1;
            assert!(f[i].norm() < 1e-9 * fmax, "interior node {i} feels {}", f[i]);
        }
    }
    assert_eq!(interior, 27);
}

#[test]
fn lumped_and_consistent_mass_both_total_rho_v() {
    use bevy_fracture::sim::MassModel;
    for mass in [MassModel::Lumped, MassModel::Consistent] {
        let mesh = boxed([1.0, 0.5, 0.25], [3, 2, 1]);
        let settings = BodySettings {
            mass,
            ..Default::default()
        };
        let body = Body::new(mesh, ElasticMaterial::new(1e6, 0.3, 1200.0), settings).unwrap();
        let ones: Vec<f64> = (0..body.dof_count())
            .map(|i| if i % 3 == 0 { 1.0 } else { 0.0 })
            .collect();
        let mut y = vec![0.0; ones.len()];
        body.mass_matrix().mul_vec(&ones, &mut y);
        let total: f64 = y.iter().sum();
        assert!((total - 1200.0 * 0.125).abs() < 1e-12, "{mass:?}: 1ᵀ M 1 = {total}");
    }
}

#[test]
fn uniaxial_tension_has_its_principal_stress_along_the_load_axis() {
    // Stretch along a tilted axis n with ν = 0: σ = E ε n nᵀ, so τ_max = E ε along ±n.
    let n = Vec3::new(1.0, 2.0, -0.5).normalize();
    let strain = 1e-4;
    let material = ElasticMaterial::new(3e9, 0.0, 1000.0);
    let mut body = Body::new(boxed([1.0, 1.0, 1.0], [2, 2, 2]), material, BodySettings::default()).unwrap();
    body.set_positions(|_, x| x + n * (strain * n.dot(x)));
    for e in 0..body.mesh().tet_count() {
        let (tau, dir) = body.principal_stress(e);
        assert!((tau - 3e9 * strain).abs() < 1e-6 * 3e9 * strain, "τ_max = {tau}");
        assert!(dir.dot(&n).abs() > 1.0 - 1e-9, "n_max = {dir} vs {n}");
    }
}
