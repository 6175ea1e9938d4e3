//! Tetrahedral meshes as Bevy assets: `.msh` (Gmsh), `.node` (TetGen, with its `.ele`
//! beside it) and `.obj` (a closed surface, tetrahedralised with its surface embedded).

use std::sync::Arc;

use bevy::asset::io::Reader;
use bevy::asset::{Asset, AssetLoader, LoadContext};
use bevy::reflect::TypePath;
use serde::{Deserialize, Serialize};

use crate::sim::TetMesh;
use crate::sim::mesh::{
    MeshError, ReadError, Resolution, read_gmsh, read_obj_surface, read_tetgen, tetrahedralize_surface,
};

/// A loaded tetrahedral mesh. Spawn it with [`FracturableBodyFromAsset`].
///
/// [`FracturableBodyFromAsset`]: super::FracturableBodyFromAsset
#[derive(Asset, TypePath, Debug, Clone)]
pub struct TetMeshAsset(pub Arc<TetMesh>);

/// Loads [`TetMeshAsset`]s.
#[derive(Default, TypePath)]
pub struct TetMeshLoader;

/// How an OBJ surface is tetrahedralised (ignored for volume meshes).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TetMeshLoaderSettings {
    /// About how many tetrahedra to make from an OBJ surface. Default 20 000.
    pub target_tets: usize,
}

impl Default for TetMeshLoaderSettings {
    fn default() -> Self {
        Self { target_tets: 20_000 }
    }
}

/// Why a mesh asset could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum TetMeshLoadError {
    /// The file (or the `.ele` beside a `.node`) could not be read.
    #[error("could not read the mesh file: {0}")]
    Io(String),
    /// The file is not a valid mesh of its format.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The surface could not be tetrahedralised.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// The extension is none of `msh`, `node`, `obj`.
    #[error("unknown mesh extension {0:?}")]
    Extension(String),
}

impl AssetLoader for TetMeshLoader {
    type Asset = TetMeshAsset;
    type Settings = TetMeshLoaderSettings;
    type Error = TetMeshLoadError;

    async fn load(
        &self,
        reader: &mut dyn Reader,
        settings: &TetMeshLoaderSettings,
        load_context: &mut LoadContext<'_>,
    ) -> Result<TetMeshAsset, TetMeshLoadError> {
        let mut bytes = Vec::new();
        reader
            .read_to_end(&mut bytes)
            .await
            .map_err(|e| TetMeshLoadError::Io(e.to_string()))?;
        let path = load_context.path().path().to_path_buf();
        let extension = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        let mesh = match extension.as_str() {
            "msh" => read_gmsh(&bytes)?,
            "node" => {
                let ele = load_context
                    .read_asset_bytes(path.with_extension("ele"))
                    .await
                    .map_err(|e| TetMeshLoadError::Io(e.to_string()))?;
                read_tetgen(&bytes, &ele)?
            }
            "obj" => tetrahedralize_surface(&read_obj_surface(&bytes)?, Resolution::TargetTets(settings.target_tets))?,
            other => return Err(TetMeshLoadError::Extension(other.to_string())),
        };
        Ok(TetMeshAsset(Arc::new(mesh)))
    }

    fn extensions(&self) -> &[&str] {
        &["msh", "node", "obj"]
    }
}
