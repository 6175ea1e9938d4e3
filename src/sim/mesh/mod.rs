//! Tetrahedral meshes: the container and its validation, builders and file readers.

mod builders;
mod embedded;
mod readers;
pub(crate) mod solid;
mod surface_to_tets;
mod tet_mesh;

pub use builders::{box_lattice, box_lattice_where, sphere, sphere_surface, torus, torus_surface};
pub use embedded::{EmbeddedSurface, OpenEdge};
pub use readers::{ReadError, read_gmsh, read_obj_surface, read_tetgen};
pub use surface_to_tets::{Resolution, TriSurface, tetrahedralize_surface};
pub use tet_mesh::{DEGENERATE_VOLUME_TOLERANCE, MeshError, TetMesh, tet_signed_volume};
