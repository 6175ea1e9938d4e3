//! Fracture (paper §1.4–1.5): the criterion — which elements crack this step and
//! along which plane (`criterion`); cracks as cut points on edges, with each element's
//! pieces, face regions, crack polygons or walls and piece volumes (`cuts`); the
//! virtual node algorithm over the material a body owns, with the fragments' closed
//! surfaces (`virtual_nodes`; a fine embedded surface is cut along the element faces
//! in `fine_surface` and clipped at the cracks in `fine_clip`); and fracture while
//! stepping, fragments becoming bodies of their own (`fracturing`).

mod criterion;
mod cuts;
mod fine_clip;
mod fine_surface;
mod fracturing;
mod virtual_nodes;

pub use criterion::{CrackCandidate, CrackCriterion, StrengthSpread, StressField, element_neighbours};
pub use cuts::{Corner, EdgeCuts, MIN_CUT_PARAMETER, TET_EDGES, TET_FACES};
pub use fracturing::{
    FractureError, FractureEvents, FractureSet, Fracturing, Fragment, SetError, SetStep, TopologyChange,
};
pub use virtual_nodes::{Domain, SplitError, SplitMesh, split, split_domain};
