//! The bursting marble and glass balls of `shatter_render`, shared with the benchmark's
//! `render` scenario.

use bevy_fracture::render::{Camera, DirectionalLight, RenderScene, ScatteringMaterial, SurfaceMaterial};
use bevy_fracture::sim::fracture::{CrackCriterion, FractureSet, StrengthSpread};
use bevy_fracture::sim::mesh::{Resolution, sphere_surface, tetrahedralize_surface};
use bevy_fracture::sim::{Body, BodySettings, ElasticMaterial, TetMesh, Vec3};

/// Centres of the marble ball (left) and the glass ball (right), m.
pub const CENTERS: [[f64; 3]; 2] = [[-0.065, 0.08, 0.0], [0.065, 0.08, 0.0]];

/// A ball of radius 5 cm at `center`, made from an icosphere surface.
pub fn ball_mesh(center: Vec3, tets: usize) -> TetMesh {
    let mut surface = sphere_surface(0.05, 3);
    for v in &mut surface.vertices {
        *v += center;
    }
    tetrahedralize_surface(&surface, Resolution::TargetTets(tets)).expect("an icosphere meshes")
}

/// Brittle enough to break under the blast: E and strength scaled down (marble
/// 50 MPa, glass 70 MPa, both 50 kPa mean strength).
pub fn materials() -> [ElasticMaterial; 2] {
    [
        ElasticMaterial::new(5e7, 0.25, 2700.0).with_fracture_stress(5e4),
        ElasticMaterial::new(7e7, 0.22, 2500.0).with_fracture_stress(5e4),
    ]
}

/// Weibull strengths (modulus 6), up to 256 elements cracking per step.
pub fn criterion() -> CrackCriterion {
    CrackCriterion {
        spread: StrengthSpread::Weibull { modulus: 6.0, seed: 3 },
        max_cracks_per_step: 256,
        ..Default::default()
    }
}

/// The blast: 4 m/s × the body's mass (N·s), over 8 cm.
pub const BLAST_SPEED: f64 = 4.0;
/// Reach of the blast, m.
pub const BLAST_RADIUS: f64 = 0.08;

/// The marble ball (left) and the glass ball (right), `tets` tetrahedra each, with
/// the blasts at their centres just set off.
pub fn bursting_balls(tets: usize) -> [FractureSet; 2] {
    let [marble, glass] = materials();
    [(CENTERS[0], marble), (CENTERS[1], glass)].map(|(c, material)| {
        let center = Vec3::from(c);
        let mut body = Body::new(ball_mesh(center, tets), material, BodySettings::default()).expect("a valid body");
        let impulse = BLAST_SPEED * body.total_mass();
        body.apply_explosion(center, impulse, BLAST_RADIUS);
        FractureSet::new(body, criterion())
    })
}

fn add(scene: &mut RenderScene, set: &FractureSet, surface: SurfaceMaterial, key: Option<u64>) -> usize {
    let mut bodies = 0;
    for body in set.drawn_bodies() {
        scene.add_simulated_body(key.map(|k| k + bodies as u64), body, surface, surface);
        bodies += 1;
    }
    bodies
}

/// As [`scene_of`], each fragment keyed (for a `BvhCache`).
pub fn keyed_scene_of(sets: &[FractureSet; 2]) -> RenderScene {
    scene_with(sets, true).0
}

/// The balls' fragments on a grey ground, lit from the upper left under a dim sky:
/// marble (Jensen et al.'s measured coefficients, a metre per scene unit, crack faces
/// too) and glass (η = 1.5). Returns the scene and its number of fragments.
pub fn scene_of(sets: &[FractureSet; 2]) -> (RenderScene, usize) {
    scene_with(sets, false)
}

fn scene_with(sets: &[FractureSet; 2], keyed: bool) -> (RenderScene, usize) {
    let l = Vec3::new(-0.5, 1.0, 0.6).normalize();
    let mut scene = RenderScene::new(
        DirectionalLight {
            direction: [l.x, l.y, l.z],
            irradiance: [3.0, 2.9, 2.7],
        },
        [0.12, 0.14, 0.18],
    );
    let ground = SurfaceMaterial::Diffuse {
        albedo: [0.45, 0.45, 0.42],
    };
    let g = [[-1.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]];
    scene.add_body(&g, &[[0, 2, 1], [0, 3, 2]], &[], ground, ground);
    let key = |k: u64| keyed.then_some(k << 32);
    let marble = SurfaceMaterial::Scattering(ScatteringMaterial::marble());
    let pieces = add(&mut scene, &sets[0], marble, key(1))
        + add(&mut scene, &sets[1], SurfaceMaterial::Glass { eta: 1.5 }, key(2));
    (scene, pieces)
}

/// Looking at both balls from the front, slightly above.
pub fn camera(width: u32, height: u32) -> Camera {
    Camera {
        eye: [0.0, 0.14, 0.36],
        target: [0.0, 0.07, 0.0],
        up: [0.0, 1.0, 0.0],
        vertical_fov_deg: 40.0,
        width,
        height,
    }
}
