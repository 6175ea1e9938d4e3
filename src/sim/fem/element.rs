//! One linear tetrahedron: shape gradients, the strain–displacement operator `P H_j`
//! (paper eq. 13–14), the isotropic elasticity matrix `E` (eq. 15, with the slips noted
//! in REFERENCES.md corrected) and the element stiffness `K_j = V (P H)ᵀ E (P H)`
//! (eq. 16–18).
//!
//! Strains and stresses use Voigt order `[xx, yy, zz, xy, yz, zx]` with engineering shear
//! strains (`γ_xy = 2 ε_xy`), so `U = ½ V eᵀ σ`.

use nalgebra::{SMatrix, SVector, SymmetricEigen};

use crate::sim::{ElasticMaterial, Mat3, Real, Vec3};

/// What an element keeps of its rest shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElementShape {
    /// Rest volume V_j, m³.
    pub volume: Real,
    /// Gradients of the four linear shape functions, 1/m (they sum to zero).
    pub grads: [Vec3; 4],
}

impl ElementShape {
    /// Shape of the tetrahedron with rest nodes `x` (positively oriented).
    pub fn new(x: &[Vec3; 4]) -> Self {
        let dm = Mat3::from_columns(&[x[1] - x[0], x[2] - x[0], x[3] - x[0]]);
        let volume = dm.determinant() / 6.0;
        // Validated meshes are never singular; a zero inverse keeps this total.
        let inv = dm.try_inverse().unwrap_or_else(Mat3::zeros);
        let g1 = inv.row(0).transpose();
        let g2 = inv.row(1).transpose();
        let g3 = inv.row(2).transpose();
        Self {
            volume,
            grads: [-(g1 + g2 + g3), g1, g2, g3],
        }
    }

    /// Small-strain tensor (engineering shear, Voigt) for node displacements `u`.
    pub fn strain(&self, u: &[Vec3; 4]) -> SVector<Real, 6> {
        let mut grad_u = Mat3::zeros();
        for a in 0..4 {
            grad_u += u[a] * self.grads[a].transpose();
        }
        SVector::<Real, 6>::from([
            grad_u[(0, 0)],
            grad_u[(1, 1)],
            grad_u[(2, 2)],
            grad_u[(0, 1)] + grad_u[(1, 0)],
            grad_u[(1, 2)] + grad_u[(2, 1)],
            grad_u[(2, 0)] + grad_u[(0, 2)],
        ])
    }
}

/// The 6×12 strain–displacement matrix `P H_j`: `e = (P H_j) û` with `û` the twelve node
/// displacement components `[u0x, u0y, u0z, u1x, …]`.
pub fn strain_displacement(shape: &ElementShape) -> SMatrix<Real, 6, 12> {
    let mut b = SMatrix::<Real, 6, 12>::zeros();
    for (a, g) in shape.grads.iter().enumerate() {
        let c = 3 * a;
        b[(0, c)] = g.x;
        b[(1, c + 1)] = g.y;
        b[(2, c + 2)] = g.z;
        b[(3, c)] = g.y;
        b[(3, c + 1)] = g.x;
        b[(4, c + 1)] = g.z;
        b[(4, c + 2)] = g.y;
        b[(5, c)] = g.z;
        b[(5, c + 2)] = g.x;
    }
    b
}

/// The isotropic elasticity matrix `E` of eq. 15 in Voigt form with engineering shear:
/// `λ + 2μ` on the normal diagonal, `λ` off it, `μ` (= G) on the shear diagonal.
pub fn elasticity_matrix(material: &ElasticMaterial) -> SMatrix<Real, 6, 6> {
    let (l, m) = (material.lambda(), material.mu());
    let mut e = SMatrix::<Real, 6, 6>::zeros();
    for i in 0..3 {
        for j in 0..3 {
            e[(i, j)] = if i == j { l + 2.0 * m } else { l };
        }
        e[(3 + i, 3 + i)] = m;
    }
    e
}

/// Cauchy stress tensor σ = E e for a Voigt strain `e`, Pa.
pub fn stress_from_strain(material: &ElasticMaterial, e: &SVector<Real, 6>) -> Mat3 {
    let s = elasticity_matrix(material) * e;
    Mat3::new(s[0], s[3], s[5], s[3], s[1], s[4], s[5], s[4], s[2])
}

/// `K_j = V (P H)ᵀ E (P H)` (eq. 17), the 12×12 element stiffness, N/m.
pub fn element_stiffness(shape: &ElementShape, material: &ElasticMaterial) -> SMatrix<Real, 12, 12> {
    let b = strain_displacement(shape);
    b.transpose() * elasticity_matrix(material) * b * shape.volume
}

/// The 3×3 block `K_ab` of [`element_stiffness`] coupling nodes `a` and `b`, in closed
/// form: `V (λ g_a g_bᵀ + μ g_b g_aᵀ + μ (g_a·g_b) I)`. Same numbers, a twentieth of the
/// work; assembly uses this.
#[inline]
pub fn element_stiffness_block(shape: &ElementShape, lambda: Real, mu: Real, a: usize, b: usize) -> Mat3 {
    let (ga, gb) = (&shape.grads[a], &shape.grads[b]);
    let v = shape.volume;
    (ga * gb.transpose() * lambda + gb * ga.transpose() * mu + Mat3::identity() * (mu * ga.dot(gb))) * v
}

/// Largest principal stress τ_max and its unit direction n_max (paper §1.4), from the
/// eigen-decomposition of the symmetric stress tensor.
pub fn principal_stress(sigma: &Mat3) -> (Real, Vec3) {
    let eig = SymmetricEigen::new(*sigma);
    let mut k = 0;
    for i in 1..3 {
        if eig.eigenvalues[i] > eig.eigenvalues[k] {
            k = i;
        }
    }
    (eig.eigenvalues[k], eig.eigenvectors.column(k).into_owned())
}
