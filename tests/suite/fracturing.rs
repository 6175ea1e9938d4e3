//! Fracture while stepping: below the fracture stress nothing happens; a notched bar
//! pulled apart cracks open at the notch first, and keeps stepping and cracking with
//! mass conserved to 1e-12 at every topology change and no NaN. (That the crack then
//! runs through the section and separates the bar is not yet true: cracking spreads
//! instead — see the fracture issue's notes.)

use bevy_fracture::sim::fracture::{CrackCriterion, Fracturing};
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

fn run(fracture_stress: f64, steps: usize) -> (Body, Fracturing, Vec<usize>) {
    let mut body = notched_bar(fracture_stress);
    let mut fracture = Fracturing::new(&body, CrackCriterion::default());
    let mass = body.total_mass();
    let mut changes = Vec::new();
    for step in 0..steps {
        // Up to 10 kN pulling the free end (nominal 1 MPa in the section), ramped over
        // 30 ms — ten times the 3 ms a stress wave takes to cross the bar — so the load
        // is quasi-static: a sudden pull would double the stress at the clamp as its
        // wave reflects there, and crack the bar at the wrong end.
        let ramp = (step as f64 / 30.0).min(1.0);
        let tip = body.mesh().nodes_where(|p| p.x > 1.0 - 1e-9);
        body.apply_force_to(&tip, Vec3::new(1e4 * ramp, 0.0, 0.0));
        body.step(1e-3).unwrap();
        let events = fracture.step(&mut body).unwrap();
        if events.topology_changed {
            changes.push(step);
            assert!(
                (body.total_mass() - mass).abs() < 1e-12 * mass,
                "mass conserved at step {step}"
            );
        }
        assert!(
            body.positions_flat()
                .iter()
                .chain(body.velocities_flat())
                .all(|v| v.is_finite())
        );
    }
    (body, fracture, changes)
}

#[test]
fn below_the_fracture_stress_the_bar_never_cracks() {
    let (body, fracture, changes) = run(5e6, 60);
    assert!(fracture.cuts().is_empty() && changes.is_empty());
    assert_eq!(fracture.fragment_count(), 1);
    assert_eq!(body.mesh().tet_count(), notched_bar(5e6).mesh().tet_count());
}

#[test]
fn a_notched_bar_pulled_apart_cracks_at_the_notch_first_and_keeps_stepping() {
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
        let ramp = (step as f64 / 30.0).min(1.0);
        let tip = body.mesh().nodes_where(|p| p.x > 1.0 - 1e-9);
        body.apply_force_to(&tip, Vec3::new(1e4 * ramp, 0.0, 0.0));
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
    // The split body keeps stepping, and cracking, with mass conserved and no NaN.
    let (_, _, changes) = run(1.5e6, 120);
    assert!(!changes.is_empty());
}
