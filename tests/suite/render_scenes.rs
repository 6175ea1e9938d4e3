//! Scenes shared by the tracer tests: a marble block cracked in two by the virtual node
//! algorithm (its halves pulled apart so the crack faces show), a faceted glass ball,
//! and a diffuse ground, under a distant light and a dim environment.

use bevy_fracture::render::{Camera, DirectionalLight, RenderScene, ScatteringMaterial, SurfaceMaterial};
use bevy_fracture::sim::Vec3;
use bevy_fracture::sim::fracture::split;
use bevy_fracture::sim::mesh::sphere_surface;

/// A glass ball of radius `r` at `c`, faceted (icosphere, `levels` subdivisions).
pub fn add_glass_ball(scene: &mut RenderScene, c: [f64; 3], r: f64, levels: u32, eta: f64) {
    let s = sphere_surface(r, levels);
    let v: Vec<[f64; 3]> = s
        .vertices
        .iter()
        .map(|p| [p.x + c[0], p.y + c[1], p.z + c[2]])
        .collect();
    let glass = SurfaceMaterial::Glass { eta };
    scene.add_body(&v, &s.triangles, &[], glass, glass);
}

/// A 0.1 m marble block cracked through by a tilted plane, the two fragments moved
/// 8 mm apart along the plane's normal; crack faces marked (drawn with the interior).
#[cfg_attr(not(feature = "render"), allow(dead_code))]
pub fn add_cracked_marble_block(scene: &mut RenderScene, interior: SurfaceMaterial) -> usize {
    add_cracked_block(
        scene,
        SurfaceMaterial::Scattering(ScatteringMaterial::marble()),
        interior,
    )
}

/// As [`add_cracked_marble_block`], all of `material`.
pub fn add_cracked_marble_block_of(scene: &mut RenderScene, material: SurfaceMaterial) -> usize {
    add_cracked_block(scene, material, material)
}

fn add_cracked_block(scene: &mut RenderScene, surface_material: SurfaceMaterial, interior: SurfaceMaterial) -> usize {
    let mesh = crate::boxed([0.1, 0.1, 0.1], [3, 3, 3]);
    let n = Vec3::new(1.0, 0.3, -0.2).normalize();
    let plane = |p: &Vec3| (p - Vec3::new(0.052, 0.05, 0.05)).dot(&n);
    // Seed the crack on one edge the plane crosses, then run it through the block.
    let mut cuts = crate::seed_crack(&mesh, plane, &n);
    cuts.cut_through(&mesh, &n);
    let s = split(&mesh, &cuts).expect("a plane through a block splits");
    assert_eq!(s.fragments.len(), 2);
    let mut nodes = s.mesh.nodes().to_vec();
    let mut moved = vec![false; nodes.len()];
    for &e in &s.fragments[1] {
        for &k in &s.mesh.tets()[e as usize] {
            moved[k as usize] = true;
        }
    }
    let side = if plane(&nodes[s.mesh.tets()[s.fragments[1][0] as usize][0] as usize]) > 0.0 {
        1.0
    } else {
        -1.0
    };
    for (p, m) in nodes.iter_mut().zip(&moved) {
        if *m {
            *p += n * (0.004 * side);
        } else {
            *p -= n * (0.004 * side);
        }
        // Stand the block on the ground (y = 0) at the origin.
        *p += Vec3::new(-0.05, 0.004, -0.05);
    }
    let surface = s.mesh.surface();
    let v: Vec<[f64; 3]> = surface
        .positions(s.mesh.tets(), &nodes)
        .iter()
        .map(|p| [p.x, p.y, p.z])
        .collect();
    scene.add_body(&v, &surface.triangles, &surface.crack, surface_material, interior);
    surface.crack.iter().filter(|&&c| c).count()
}

/// A grey ground square of half-width `h` at y = 0.
pub fn add_ground(scene: &mut RenderScene, h: f64) {
    let v = [[-h, 0.0, -h], [h, 0.0, -h], [h, 0.0, h], [-h, 0.0, h]];
    let grey = SurfaceMaterial::Diffuse {
        albedo: [0.5, 0.5, 0.5],
    };
    scene.add_body(&v, &[[0, 2, 1], [0, 3, 2]], &[], grey, grey);
}

/// The light from above-front-left and a dim blue-grey sky.
pub fn lit_scene() -> RenderScene {
    let l = Vec3::new(-0.4, 1.0, 0.5).normalize();
    RenderScene::new(
        DirectionalLight {
            direction: [l.x, l.y, l.z],
            irradiance: [3.0, 2.9, 2.7],
        },
        [0.15, 0.18, 0.22],
    )
}

/// The marble block and a glass ball beside it on the ground.
#[cfg_attr(not(feature = "render"), allow(dead_code))]
pub fn marble_and_glass() -> RenderScene {
    let mut scene = lit_scene();
    add_ground(&mut scene, 0.4);
    let cracks = add_cracked_marble_block(&mut scene, SurfaceMaterial::Scattering(ScatteringMaterial::marble()));
    assert!(cracks > 0, "the crack faces are drawn");
    add_glass_ball(&mut scene, [0.12, 0.045, 0.02], 0.045, 2, 1.5);
    scene
}

/// Looking at the block and the ball from the front, slightly above.
pub fn camera(width: u32, height: u32) -> Camera {
    Camera {
        eye: [0.05, 0.16, 0.42],
        target: [0.04, 0.04, 0.0],
        up: [0.0, 1.0, 0.0],
        vertical_fov_deg: 40.0,
        width,
        height,
    }
}
