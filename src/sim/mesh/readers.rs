//! Mesh file readers: Gmsh `.msh` (v4.1 ASCII and binary through `mshio`, v2 ASCII by
//! hand), TetGen `.node`/`.ele`, and Wavefront OBJ surfaces (through `tobj`).
//!
//! Every reader takes bytes, never panics on malformed input, and returns a validated
//! mesh or a [`ReadError`] saying what was wrong and where.

use std::collections::HashMap;

use super::{MeshError, TetMesh, TriSurface};
use crate::sim::Vec3;

/// Why a file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadError {
    /// The bytes are not a file of this format.
    #[error("{format}: {message} (line {line})")]
    Parse {
        format: &'static str,
        line: usize,
        message: String,
    },
    /// The file is well formed but uses a feature this reader does not support.
    #[error("{format}: unsupported: {message}")]
    Unsupported { format: &'static str, message: String },
    /// The file holds no tetrahedra (or, for OBJ, no triangles).
    #[error("{format}: the file holds no {what}")]
    Nothing { format: &'static str, what: &'static str },
    /// An element refers to a node the file does not define.
    #[error("{format}: element {element} refers to undefined node {node}")]
    UndefinedNode {
        format: &'static str,
        element: usize,
        node: i64,
    },
    /// The mesh read is not a valid [`TetMesh`].
    #[error("the mesh read is invalid: {0}")]
    Mesh(#[from] MeshError),
}

/// Reads a Gmsh mesh (`.msh`): format 4.1 (ASCII or binary) or 2.2 (ASCII). Only the
/// linear tetrahedra (element type 4) are kept; nodes no tetrahedron uses are dropped.
pub fn read_gmsh(bytes: &[u8]) -> Result<TetMesh, ReadError> {
    const F: &str = "gmsh";
    let head = String::from_utf8_lossy(&bytes[..bytes.len().min(64)]).into_owned();
    let version = head
        .split_whitespace()
        .skip_while(|w| *w != "$MeshFormat")
        .nth(1)
        .ok_or_else(|| ReadError::Parse {
            format: F,
            line: 1,
            message: "no $MeshFormat header".into(),
        })?
        .to_string();
    if version.starts_with("2.") {
        return read_gmsh_v2(bytes);
    }
    if !version.starts_with("4.1") {
        return Err(ReadError::Unsupported {
            format: F,
            message: format!("MSH version {version} (4.1 and 2.2 are read)"),
        });
    }
    let msh = guard(F, || mshio::parse_msh_bytes(bytes).map_err(|e| format!("{e}")))?.map_err(|message| {
        ReadError::Parse {
            format: F,
            line: 0,
            message,
        }
    })?;
    let mut index_of_tag: HashMap<u64, u32> = HashMap::new();
    let mut nodes = Vec::new();
    if let Some(n) = &msh.data.nodes {
        let mut next_tag = n.min_node_tag;
        for block in &n.node_blocks {
            let mut local_tags = vec![0u64; block.nodes.len()];
            match &block.node_tags {
                Some(map) => {
                    for (&tag, &i) in map {
                        if let Some(slot) = local_tags.get_mut(i) {
                            *slot = tag;
                        }
                    }
                }
                None => {
                    for t in local_tags.iter_mut() {
                        *t = next_tag;
                        next_tag += 1;
                    }
                }
            }
            for (node, tag) in block.nodes.iter().zip(local_tags) {
                index_of_tag.insert(tag, nodes.len() as u32);
                nodes.push(Vec3::new(node.x, node.y, node.z));
            }
        }
    }
    let mut tets = Vec::new();
    if let Some(e) = &msh.data.elements {
        for block in &e.element_blocks {
            if block.element_type != mshio::ElementType::Tet4 {
                continue;
            }
            for el in &block.elements {
                if el.nodes.len() < 4 {
                    return Err(ReadError::Parse {
                        format: F,
                        line: 0,
                        message: "a tetrahedron with fewer than 4 nodes".into(),
                    });
                }
                let mut t = [0u32; 4];
                for k in 0..4 {
                    t[k] = *index_of_tag.get(&el.nodes[k]).ok_or(ReadError::UndefinedNode {
                        format: F,
                        element: tets.len(),
                        node: el.nodes[k] as i64,
                    })?;
                }
                tets.push(t);
            }
        }
    }
    finish(F, nodes, tets)
}

/// Runs a third-party parser so that a panic inside it becomes an error.
fn guard<T>(format: &'static str, f: impl FnOnce() -> T + std::panic::UnwindSafe) -> Result<T, ReadError> {
    std::panic::catch_unwind(f).map_err(|_| ReadError::Parse {
        format,
        line: 0,
        message: "the parser rejected the input".into(),
    })
}

/// Drops unused nodes, then validates.
fn finish(format: &'static str, nodes: Vec<Vec3>, tets: Vec<[u32; 4]>) -> Result<TetMesh, ReadError> {
    if tets.is_empty() {
        return Err(ReadError::Nothing {
            format,
            what: "tetrahedra",
        });
    }
    let mut new_index = vec![u32::MAX; nodes.len()];
    let mut kept = Vec::new();
    let tets = tets
        .into_iter()
        .map(|t| {
            t.map(|i| {
                let slot = &mut new_index[i as usize];
                if *slot == u32::MAX {
                    *slot = kept.len() as u32;
                    kept.push(nodes[i as usize]);
                }
                *slot
            })
        })
        .collect();
    Ok(TetMesh::new(kept, tets)?)
}

/// Whitespace-separated tokens with their line numbers, `#` comments removed.
fn tokens(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines().enumerate().flat_map(|(l, line)| {
        line.split('#')
            .next()
            .unwrap_or("")
            .split_whitespace()
            .map(move |w| (l + 1, w))
    })
}

struct Tokens<'a, I: Iterator<Item = (usize, &'a str)>> {
    it: I,
    line: usize,
    format: &'static str,
}

impl<'a, I: Iterator<Item = (usize, &'a str)>> Tokens<'a, I> {
    fn word(&mut self) -> Result<&'a str, ReadError> {
        let (l, w) = self.it.next().ok_or(ReadError::Parse {
            format: self.format,
            line: self.line,
            message: "unexpected end of file".into(),
        })?;
        self.line = l;
        Ok(w)
    }
    fn parse<T: std::str::FromStr>(&mut self, what: &str) -> Result<T, ReadError> {
        let w = self.word()?;
        w.parse().map_err(|_| ReadError::Parse {
            format: self.format,
            line: self.line,
            message: format!("expected {what}, found {w:?}"),
        })
    }
    fn expect(&mut self, keyword: &str) -> Result<(), ReadError> {
        let w = self.word()?;
        if w == keyword {
            Ok(())
        } else {
            Err(ReadError::Parse {
                format: self.format,
                line: self.line,
                message: format!("expected {keyword}, found {w:?}"),
            })
        }
    }
}

/// Counts read from a file are capped so that a corrupt count cannot ask for terabytes.
const MAX_COUNT: usize = 1 << 28;

fn count<'a, I: Iterator<Item = (usize, &'a str)>>(t: &mut Tokens<'a, I>, what: &str) -> Result<usize, ReadError> {
    let n: usize = t.parse(what)?;
    if n > MAX_COUNT {
        return Err(ReadError::Parse {
            format: t.format,
            line: t.line,
            message: format!("{what} {n} is implausibly large"),
        });
    }
    Ok(n)
}

fn read_gmsh_v2(bytes: &[u8]) -> Result<TetMesh, ReadError> {
    const F: &str = "gmsh";
    let text = std::str::from_utf8(bytes).map_err(|_| ReadError::Unsupported {
        format: F,
        message: "binary MSH 2 (save as ASCII or 4.1)".into(),
    })?;
    let mut t = Tokens {
        it: tokens(text),
        line: 1,
        format: F,
    };
    t.expect("$MeshFormat")?;
    let _version = t.word()?;
    let file_type: u32 = t.parse("file type")?;
    if file_type != 0 {
        return Err(ReadError::Unsupported {
            format: F,
            message: "binary MSH 2".into(),
        });
    }
    let _data_size = t.word()?;
    t.expect("$EndMeshFormat")?;
    let mut index_of_tag: HashMap<i64, u32> = HashMap::new();
    let mut nodes = Vec::new();
    let mut tets = Vec::new();
    while let Some((l, section)) = t.it.next() {
        t.line = l;
        match section {
            "$Nodes" => {
                let n = count(&mut t, "node count")?;
                for _ in 0..n {
                    let tag: i64 = t.parse("node tag")?;
                    let p = Vec3::new(t.parse("x")?, t.parse("y")?, t.parse("z")?);
                    index_of_tag.insert(tag, nodes.len() as u32);
                    nodes.push(p);
                }
                t.expect("$EndNodes")?;
            }
            "$Elements" => {
                let n = count(&mut t, "element count")?;
                for _ in 0..n {
                    let _tag: i64 = t.parse("element tag")?;
                    let kind: u32 = t.parse("element type")?;
                    let ntags = count(&mut t, "tag count")?;
                    for _ in 0..ntags {
                        let _: i64 = t.parse("tag")?;
                    }
                    let nn = match kind {
                        1 => 2,
                        2 => 3,
                        3 => 4,
                        4 => 4,
                        5 => 8,
                        6 => 6,
                        7 => 5,
                        8 => 3,
                        9 => 6,
                        10 => 9,
                        11 => 10,
                        15 => 1,
                        k => {
                            return Err(ReadError::Unsupported {
                                format: F,
                                message: format!("element type {k}"),
                            });
                        }
                    };
                    let mut ids = [0i64; 10];
                    for id in ids.iter_mut().take(nn) {
                        *id = t.parse("node index")?;
                    }
                    if kind == 4 {
                        let mut tet = [0u32; 4];
                        for k in 0..4 {
                            tet[k] = *index_of_tag.get(&ids[k]).ok_or(ReadError::UndefinedNode {
                                format: F,
                                element: tets.len(),
                                node: ids[k],
                            })?;
                        }
                        tets.push(tet);
                    }
                }
                t.expect("$EndElements")?;
            }
            s if s.starts_with('$') && !s.starts_with("$End") => {
                // Skip an unknown section up to its end marker.
                let end = format!("$End{}", &s[1..]);
                while t.word()? != end {}
            }
            other => {
                return Err(ReadError::Parse {
                    format: F,
                    line: l,
                    message: format!("unexpected {other:?}"),
                });
            }
        }
    }
    finish(F, nodes, tets)
}

/// Reads a TetGen mesh from the text of its `.node` and `.ele` files (indices may start
/// at 0 or 1, as TetGen allows; attributes and boundary markers are skipped).
pub fn read_tetgen(node_file: &[u8], ele_file: &[u8]) -> Result<TetMesh, ReadError> {
    const F: &str = "tetgen";
    let as_text = |b: &[u8]| {
        std::str::from_utf8(b).map(str::to_owned).map_err(|_| ReadError::Parse {
            format: F,
            line: 0,
            message: "not UTF-8 text".into(),
        })
    };
    let (node_text, ele_text) = (as_text(node_file)?, as_text(ele_file)?);
    let mut t = Tokens {
        it: tokens(&node_text),
        line: 1,
        format: F,
    };
    let n = count(&mut t, "node count")?;
    let dim: usize = t.parse("dimension")?;
    if dim != 3 {
        return Err(ReadError::Unsupported {
            format: F,
            message: format!("dimension {dim}"),
        });
    }
    let attributes = count(&mut t, "attribute count")?;
    let markers: usize = t.parse("boundary-marker flag")?;
    let mut index_of_id: HashMap<i64, u32> = HashMap::new();
    let mut nodes = Vec::with_capacity(n.min(1 << 20));
    for _ in 0..n {
        let id: i64 = t.parse("node index")?;
        let p = Vec3::new(t.parse("x")?, t.parse("y")?, t.parse("z")?);
        for _ in 0..attributes + markers.min(1) {
            let _: f64 = t.parse("attribute")?;
        }
        index_of_id.insert(id, nodes.len() as u32);
        nodes.push(p);
    }
    let mut t = Tokens {
        it: tokens(&ele_text),
        line: 1,
        format: F,
    };
    let m = count(&mut t, "element count")?;
    let per: usize = t.parse("nodes per tetrahedron")?;
    if per != 4 && per != 10 {
        return Err(ReadError::Unsupported {
            format: F,
            message: format!("{per} nodes per tetrahedron"),
        });
    }
    let region: usize = t.parse("region-attribute flag")?;
    let mut tets = Vec::with_capacity(m.min(1 << 20));
    for e in 0..m {
        let _id: i64 = t.parse("element index")?;
        let mut tet = [0u32; 4];
        for k in 0..per {
            let id: i64 = t.parse("node index")?;
            if k < 4 {
                tet[k] = *index_of_id.get(&id).ok_or(ReadError::UndefinedNode {
                    format: F,
                    element: e,
                    node: id,
                })?;
            }
        }
        for _ in 0..region.min(1) {
            let _: f64 = t.parse("region attribute")?;
        }
        tets.push(tet);
    }
    finish(F, nodes, tets)
}

/// Reads a triangle surface from Wavefront OBJ bytes (all objects merged; polygons are
/// triangulated; materials ignored). Pass it to
/// [`tetrahedralize_surface`](super::tetrahedralize_surface) to get a solid.
pub fn read_obj_surface(bytes: &[u8]) -> Result<TriSurface, ReadError> {
    const F: &str = "obj";
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    let mut reader = std::io::Cursor::new(bytes);
    let (models, _) = guard(F, move || {
        tobj::load_obj_buf(&mut reader, &options, |_| Err(tobj::LoadError::GenericFailure)).map_err(|e| e.to_string())
    })?
    .map_err(|message| ReadError::Parse {
        format: F,
        line: 0,
        message,
    })?;
    let mut surface = TriSurface::default();
    for m in models {
        let base = surface.vertices.len() as u32;
        let p = &m.mesh.positions;
        for c in p.chunks_exact(3) {
            surface.vertices.push(Vec3::new(c[0] as f64, c[1] as f64, c[2] as f64));
        }
        for tri in m.mesh.indices.chunks_exact(3) {
            let t = [tri[0], tri[1], tri[2]];
            if let Some(&bad) = t.iter().find(|&&i| (i as usize) >= p.len() / 3) {
                return Err(ReadError::UndefinedNode {
                    format: F,
                    element: surface.triangles.len(),
                    node: bad as i64,
                });
            }
            surface.triangles.push(t.map(|i| base + i));
        }
    }
    if surface.triangles.is_empty() {
        return Err(ReadError::Nothing {
            format: F,
            what: "triangles",
        });
    }
    if let Some(node) = surface.vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
        return Err(ReadError::Mesh(MeshError::NonFiniteNode { node }));
    }
    Ok(surface)
}
