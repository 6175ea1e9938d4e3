//! Elastic materials: Young's modulus, Poisson ratio, density, damping and the fracture
//! stress, with validation and presets for real materials.

use crate::sim::Real;

/// What is impossible about a material.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MaterialError {
    /// Young's modulus must be positive and finite.
    #[error("Young's modulus must be positive and finite, got {0} Pa")]
    YoungsModulus(Real),
    /// Poisson's ratio must lie in [0, 0.5).
    #[error("Poisson's ratio must lie in [0, 0.5), got {0}")]
    PoissonRatio(Real),
    /// Density must be positive and finite.
    #[error("density must be positive and finite, got {0} kg/m³")]
    Density(Real),
    /// Damping coefficients must be non-negative and finite.
    #[error("damping coefficients must be non-negative and finite, got {0}")]
    Damping(Real),
    /// The fracture stress must be positive (use `Real::INFINITY` for unbreakable).
    #[error("fracture stress must be positive, got {0} Pa")]
    FractureStress(Real),
}

/// Viscous damping, the `C` of `M p̈ + C ṗ + K (p − x) = f_ext` (paper eq. 19).
///
/// Note that implicit Euler itself damps: a mode of angular frequency ω loses a factor
/// `1/√(1 + (ωΔt)²)` of its amplitude per step even with `Damping::None`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Damping {
    /// No viscous damping.
    None,
    /// `C = μ I` as in the paper: every degree of freedom feels a drag of `μ` N·s/m
    /// (the same for every node, whatever its mass, so it depends on the mesh).
    Uniform(Real),
    /// Rayleigh damping `C = α M + β K`: `α` in 1/s damps slow motion (and rigid
    /// motion), `β` in s damps fast modes; a mode ω gets the damping ratio
    /// `α/(2ω) + βω/2`.
    Rayleigh {
        /// Mass-proportional coefficient α, 1/s.
        alpha: Real,
        /// Stiffness-proportional coefficient β, s.
        beta: Real,
    },
}

/// An isotropic, linear elastic material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElasticMaterial {
    /// Young's modulus E, Pa. Default 1e7 (a stiff rubber).
    pub youngs_modulus: Real,
    /// Poisson's ratio ν, dimensionless, in [0, 0.5). Default 0.3.
    pub poisson_ratio: Real,
    /// Density ρ, kg/m³. Default 1000.
    pub density: Real,
    /// Viscous damping. Default Rayleigh with α = 0, β = 0 (none beyond implicit Euler's).
    pub damping: Damping,
    /// Fracture stress d_max, Pa: an element whose largest principal stress exceeds it
    /// cracks (paper §1.4). Default `INFINITY` (never breaks).
    pub fracture_stress: Real,
}

impl Default for ElasticMaterial {
    fn default() -> Self {
        Self {
            youngs_modulus: 1e7,
            poisson_ratio: 0.3,
            density: 1000.0,
            damping: Damping::Rayleigh { alpha: 0.0, beta: 0.0 },
            fracture_stress: Real::INFINITY,
        }
    }
}

impl ElasticMaterial {
    /// A material with the given E (Pa), ν and ρ (kg/m³), no damping and no fracture.
    pub fn new(youngs_modulus: Real, poisson_ratio: Real, density: Real) -> Self {
        Self {
            youngs_modulus,
            poisson_ratio,
            density,
            ..Default::default()
        }
    }

    /// Sets the damping.
    pub fn with_damping(mut self, damping: Damping) -> Self {
        self.damping = damping;
        self
    }

    /// Sets the fracture stress d_max, Pa.
    pub fn with_fracture_stress(mut self, d_max: Real) -> Self {
        self.fracture_stress = d_max;
        self
    }

    /// Checks E > 0, 0 ≤ ν < 0.5, ρ > 0, damping ≥ 0, d_max > 0.
    pub fn validate(&self) -> Result<(), MaterialError> {
        let ok = |x: Real| x.is_finite() && x > 0.0;
        if !ok(self.youngs_modulus) {
            return Err(MaterialError::YoungsModulus(self.youngs_modulus));
        }
        if !(self.poisson_ratio >= 0.0 && self.poisson_ratio < 0.5) {
            return Err(MaterialError::PoissonRatio(self.poisson_ratio));
        }
        if !ok(self.density) {
            return Err(MaterialError::Density(self.density));
        }
        let nonneg = |x: Real| x.is_finite() && x >= 0.0;
        match self.damping {
            Damping::None => {}
            Damping::Uniform(mu) if !nonneg(mu) => return Err(MaterialError::Damping(mu)),
            Damping::Rayleigh { alpha, .. } if !nonneg(alpha) => return Err(MaterialError::Damping(alpha)),
            Damping::Rayleigh { beta, .. } if !nonneg(beta) => return Err(MaterialError::Damping(beta)),
            _ => {}
        }
        if self.fracture_stress.is_nan() || self.fracture_stress <= 0.0 {
            return Err(MaterialError::FractureStress(self.fracture_stress));
        }
        Ok(())
    }

    /// Lamé's first parameter λ = Eν / ((1+ν)(1−2ν)), Pa.
    pub fn lambda(&self) -> Real {
        let (e, nu) = (self.youngs_modulus, self.poisson_ratio);
        e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    }

    /// Shear modulus μ = G = E / (2(1+ν)), Pa.
    pub fn mu(&self) -> Real {
        self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))
    }

    /// Thin-bar wave speed c = √(E/ρ), m/s.
    pub fn bar_wave_speed(&self) -> Real {
        (self.youngs_modulus / self.density).sqrt()
    }

    /// Dilatational (P-) wave speed √((λ + 2μ)/ρ), m/s: sets the highest frequencies.
    pub fn p_wave_speed(&self) -> Real {
        ((self.lambda() + 2.0 * self.mu()) / self.density).sqrt()
    }

    /// Soda-lime glass: E = 70 GPa, ν = 0.22, ρ = 2500 kg/m³, tensile strength 40 MPa.
    /// Source: Shelby, *Introduction to Glass Science and Technology* (2005), table of
    /// soda-lime properties; strength is the usual design value for annealed glass.
    pub fn glass() -> Self {
        Self::new(70e9, 0.22, 2500.0).with_fracture_stress(40e6)
    }

    /// Alumina ceramic (96 %): E = 300 GPa, ν = 0.21, ρ = 3720 kg/m³, flexural strength
    /// 300 MPa. Source: CoorsTek AD-96 data sheet; Callister, *Materials Science and
    /// Engineering*, table B.1–B.4.
    pub fn ceramic() -> Self {
        Self::new(300e9, 0.21, 3720.0).with_fracture_stress(300e6)
    }

    /// Marble (Carrara): E = 50 GPa, ν = 0.25, ρ = 2700 kg/m³, tensile strength 10 MPa.
    /// Source: Goodman, *Introduction to Rock Mechanics* (1989), tables 3.1 and 6.2.
    pub fn marble() -> Self {
        Self::new(50e9, 0.25, 2700.0).with_fracture_stress(10e6)
    }

    /// Normal-weight concrete: E = 30 GPa, ν = 0.2, ρ = 2400 kg/m³, tensile strength
    /// 3 MPa. Source: Eurocode 2 (EN 1992-1-1) table 3.1, class C30/37.
    pub fn concrete() -> Self {
        Self::new(30e9, 0.2, 2400.0).with_fracture_stress(3e6)
    }

    /// A stiff polymer, PMMA (acrylic): E = 3.2 GPa, ν = 0.35, ρ = 1180 kg/m³, tensile
    /// strength 70 MPa. Source: Callister, *Materials Science and Engineering*, tables
    /// B.2–B.4.
    pub fn acrylic() -> Self {
        Self::new(3.2e9, 0.35, 1180.0).with_fracture_stress(70e6)
    }

    /// Structural steel: E = 200 GPa, ν = 0.3, ρ = 7850 kg/m³, tensile strength 400 MPa.
    /// Source: Eurocode 3 (EN 1993-1-1) §3.2.6, grade S235 ultimate strength.
    pub fn steel() -> Self {
        Self::new(200e9, 0.3, 7850.0).with_fracture_stress(400e6)
    }

    /// Natural rubber, nearly incompressible: E = 2 MPa, ν = 0.49, ρ = 920 kg/m³,
    /// tensile strength 20 MPa. Source: Gent, *Engineering with Rubber* (2012), ch. 1.
    pub fn rubber() -> Self {
        Self::new(2e6, 0.49, 920.0).with_fracture_stress(20e6)
    }

    /// Freshwater ice near 0 °C: E = 9 GPa, ν = 0.33, ρ = 917 kg/m³, tensile strength
    /// 1 MPa. Source: Petrovic, "Mechanical properties of ice and snow", J. Mater. Sci.
    /// 38 (2003) 1–6.
    pub fn ice() -> Self {
        Self::new(9e9, 0.33, 917.0).with_fracture_stress(1e6)
    }
}
