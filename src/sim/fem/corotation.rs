//! Rotation extraction for corotational elements.

use nalgebra::{Unit, UnitQuaternion};

use crate::sim::{Mat3, Real, Vec3};

/// Angle, rad, below which the rotation iteration stops.
pub const ROTATION_TOLERANCE: Real = 1e-7;

/// The rotation part of a deformation gradient `f`, by the iteration of Müller et al.,
/// "A Robust Method to Extract the Rotational Part of Deformations" (MIG 2016), warm
/// started from `q` (the previous step's rotation): robust for inverted and degenerate
/// elements, where a polar decomposition is not, and a few iterations when warm.
///
/// It stops when the correction falls below `ROTATION_TOLERANCE` (1e-7 rad): a rotation that
/// far off reads as a strain of that size, far below any strain that matters here
/// (glass breaks at 6e-4); 1e-9 took 60 % longer per step on a 10K-element torus.
pub fn extract_rotation(f: &Mat3, q: &mut UnitQuaternion<Real>, max_iterations: usize) {
    for _ in 0..max_iterations {
        let r = q.to_rotation_matrix();
        let r = r.matrix();
        let num = r.column(0).cross(&f.column(0)) + r.column(1).cross(&f.column(1)) + r.column(2).cross(&f.column(2));
        let den = (r.column(0).dot(&f.column(0)) + r.column(1).dot(&f.column(1)) + r.column(2).dot(&f.column(2))).abs()
            + 1e-9;
        let omega: Vec3 = num / den;
        let w = omega.norm();
        if w < ROTATION_TOLERANCE {
            break;
        }
        *q = UnitQuaternion::from_axis_angle(&Unit::new_unchecked(omega / w), w) * *q;
        q.renormalize();
    }
}
