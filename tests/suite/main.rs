//! The integration tests, in one binary so Bevy is linked once. Each module checks one
//! group of physical facts; each test is named after the fact it checks.

// Tests index parallel per-node arrays, as the solver does.
#![allow(clippy::needless_range_loop)]

mod bad_input;
mod bssrdf;
mod cantilever;
mod contact;
mod corotational;
mod crack_cuts;
mod determinism;
mod element;
mod extremes;
mod fracture_criterion;
mod fracturing;
#[cfg(feature = "render")]
mod gpu_bssrdf;
#[cfg(feature = "render")]
mod gpu_pass;
#[cfg(feature = "render")]
mod gpu_render;
mod implicit_euler;
mod meshing;
mod ordering;
mod plugin_app;
#[cfg(feature = "rapier")]
mod rapier_contact;
mod render_scenes;
mod specular;
#[cfg(feature = "rapier")]
mod torus_drop;
mod tracer;
mod vibration;
mod virtual_nodes;

use bevy_fracture::sim::mesh::box_lattice;
use bevy_fracture::sim::{TetMesh, Vec3};

/// Whether two surfaces are the same, triangle for triangle and vertex for vertex,
/// their weights to the bit.
pub fn same_surface(a: &bevy_fracture::sim::EmbeddedSurface, b: &bevy_fracture::sim::EmbeddedSurface) -> bool {
    let bits = |s: &bevy_fracture::sim::EmbeddedSurface| -> Vec<[u64; 4]> {
        s.vertex_bary.iter().map(|w| w.map(f64::to_bits)).collect()
    };
    a.triangles == b.triangles && a.crack == b.crack && a.vertex_tet == b.vertex_tet && bits(a) == bits(b)
}

/// Feeds every bit of `body`'s positions and velocities to `h` (two runs of one scene
/// hash alike only if they end in the same state, to the bit).
pub fn hash_state(body: &bevy_fracture::sim::Body, h: &mut impl std::hash::Hasher) {
    use std::hash::Hash;
    for x in body.positions_flat().iter().chain(body.velocities_flat()) {
        x.to_bits().hash(h);
    }
}

/// A box mesh `[0, size]` with `cells` cubes along each axis.
pub fn boxed(size: [f64; 3], cells: [usize; 3]) -> TetMesh {
    box_lattice(Vec3::zeros(), Vec3::from(size), cells).expect("a box lattice is valid")
}

/// Cuts of a crack seeded on the first edge of `mesh` the plane `plane` (signed
/// distance, normal `n`) crosses: that edge at the crossing and its element by the
/// plane through it. `cuts.cut_through(mesh, &n)` runs it through the mesh.
pub fn seed_crack(mesh: &TetMesh, plane: impl Fn(&Vec3) -> f64, n: &Vec3) -> bevy_fracture::sim::fracture::EdgeCuts {
    use bevy_fracture::sim::fracture::{EdgeCuts, TET_EDGES};
    let x = mesh.nodes();
    let mut cuts = EdgeCuts::default();
    for t in mesh.tets() {
        for &(i, j) in &TET_EDGES {
            let (da, db) = (plane(&x[t[i] as usize]), plane(&x[t[j] as usize]));
            if da * db < 0.0 {
                cuts.cut_edge(t[i], t[j], da / (da - db));
                cuts.cut_element(x, t, n);
                return cuts;
            }
        }
    }
    cuts
}

/// A tiny deterministic generator (SplitMix64), so tests need no extra crate.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    pub fn signed(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}
