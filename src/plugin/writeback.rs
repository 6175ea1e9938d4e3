//! Deformed surfaces to `Mesh` assets, centres of mass to `Transform`s.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;

use super::components::{FractureMesh, SimBody};
use crate::sim::Body;

/// Positions relative to the centre of mass, and area-weighted vertex normals.
fn surface_attributes(body: &Body) -> (Vec3, Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let com = body.center_of_mass();
    let p: Vec<[f32; 3]> = body
        .surface_positions()
        .iter()
        .map(|x| [(x.x - com.x) as f32, (x.y - com.y) as f32, (x.z - com.z) as f32])
        .collect();
    let mut n = vec![Vec3::ZERO; p.len()];
    for t in &body.mesh().surface().triangles {
        let [a, b, c] = t.map(|i| Vec3::from(p[i as usize]));
        let face = (b - a).cross(c - a);
        for &i in t {
            n[i as usize] += face;
        }
    }
    let normals = n.iter().map(|v| v.normalize_or(Vec3::Y).to_array()).collect();
    (Vec3::new(com.x as f32, com.y as f32, com.z as f32), p, normals)
}

/// A new `Mesh` holding a body's surface.
pub(crate) fn surface_mesh(body: &Body) -> Mesh {
    let (_, positions, normals) = surface_attributes(body);
    let indices: Vec<u32> = body.mesh().surface().triangles.iter().flatten().copied().collect();
    Mesh::new(PrimitiveTopology::TriangleList, RenderAssetUsages::default())
        .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
        .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, normals)
        .with_inserted_indices(Indices::U32(indices))
}

/// Writes every body's deformed surface and centre of mass.
pub(crate) fn write_back(
    mut bodies: Query<(&SimBody, Option<&FractureMesh>, &mut Transform)>,
    mut meshes: Option<ResMut<Assets<Mesh>>>,
) {
    for (sim, handle, mut transform) in &mut bodies {
        let (com, positions, normals) = surface_attributes(&sim.0);
        *transform = Transform::from_translation(com);
        if let (Some(handle), Some(meshes)) = (handle, meshes.as_mut())
            && let Some(mut mesh) = meshes.get_mut(&handle.0)
        {
            if mesh.count_vertices() != positions.len() {
                // The body was rebuilt by fracture: new surface, new triangles.
                *mesh = surface_mesh(&sim.0);
            } else {
                mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, positions);
                mesh.insert_attribute(Mesh::ATTRIBUTE_NORMAL, normals);
            }
        }
    }
}
