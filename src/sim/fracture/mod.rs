//! Fracture (paper §1.4–1.5). So far: the criterion — which elements crack this step
//! and along which plane — and the crack representation as cut points on edges, with
//! each split element's pieces, crack polygons and piece volumes. The virtual node
//! algorithm that turns pieces into replica elements and opens the cracks comes next.

mod criterion;
mod cuts;
mod fine_clip;
mod fine_surface;
mod fracturing;
mod virtual_nodes;

pub use criterion::{CrackCandidate, CrackCriterion, StrengthSpread, StressField, element_neighbours};
pub use cuts::{Corner, EdgeCuts, MIN_CUT_PARAMETER, TET_EDGES, TET_FACES};
pub use fracturing::{FractureError, FractureEvents, FractureSet, Fracturing, Fragment, SetError, SetStep};
pub use virtual_nodes::{Domain, SplitError, SplitMesh, split, split_domain};
