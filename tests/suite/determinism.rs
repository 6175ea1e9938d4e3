//! Determinism: two runs of the same scene give bit-identical state (a hash of every
//! position and velocity bit), for each element model and solver.

use std::hash::Hasher;

use bevy_fracture::sim::mesh::{Resolution, torus};
use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, ElementModel, LinearSolver, Vec3};

fn run(model: ElementModel, solver: LinearSolver) -> u64 {
    let mesh = torus(0.5, 0.2, Resolution::TargetTets(1_500)).unwrap();
    let settings = BodySettings {
        model,
        solver,
        ..Default::default()
    };
    let mut body = Body::new(mesh, ElasticMaterial::new(1e6, 0.3, 1000.0), settings).unwrap();
    body.pin_where(|p| p.y < -0.6);
    body.apply_impulse_where(Vec3::new(30.0, 0.0, 10.0), |p| p.y > 0.5);
    for _ in 0..15 {
        body.step(1.0 / 60.0).unwrap();
    }
    let mut h = std::collections::hash_map::DefaultHasher::new();
    crate::hash_state(&body, &mut h);
    h.finish()
}

#[test]
fn two_runs_of_the_same_scene_are_bit_identical() {
    for model in [ElementModel::Linear, ElementModel::Corotational] {
        for solver in [LinearSolver::Direct, LinearSolver::cg()] {
            let (a, b) = (run(model, solver), run(model, solver));
            assert_eq!(a, b, "{model:?} with {solver:?}");
        }
    }
}
