//! Fracture (paper §1.4–1.5). So far: the criterion — which elements crack this step
//! and along which plane. The virtual node algorithm that opens the cracks comes next.

mod criterion;

pub use criterion::{CrackCandidate, CrackCriterion, StrengthSpread, StressField, element_neighbours};
