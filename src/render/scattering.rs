//! Scattering materials: what the renderer needs to draw a body's surface and its
//! crack faces.

use super::Dipole;

/// Which terms of the BSSRDF are evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ScatteringModel {
    /// Dipole (multiple scattering) and single scattering. Default.
    #[default]
    Both,
    /// Multiple scattering only.
    DipoleOnly,
    /// Single scattering only.
    SingleOnly,
}

/// A translucent material measured per RGB channel (linear sRGB primaries).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScatteringMaterial {
    /// Reduced scattering coefficient σ_s′ per channel, 1/mm.
    pub sigma_s_prime: [f64; 3],
    /// Absorption coefficient σ_a per channel, 1/mm.
    pub sigma_a: [f64; 3],
    /// Relative index of refraction η (inside / outside). Default 1.3.
    pub eta: f64,
    /// Millimetres per scene unit: 1000 when a scene unit is a metre (default), so a
    /// marble statue keeps marble's real translucency; smaller values make a body look
    /// more translucent, as if it were that much smaller.
    pub mm_per_unit: f64,
    /// Which terms to evaluate. Default both.
    pub model: ScatteringModel,
}

macro_rules! jensen {
    ($(#[$doc:meta])* $name:ident, [$($s:expr),*], [$($a:expr),*]) => {
        $(#[$doc])*
        pub fn $name() -> Self {
            Self::measured([$($s),*], [$($a),*])
        }
    };
}

impl ScatteringMaterial {
    /// A material from measured coefficients (1/mm), η = 1.3, metres as scene units.
    pub fn measured(sigma_s_prime: [f64; 3], sigma_a: [f64; 3]) -> Self {
        Self {
            sigma_s_prime,
            sigma_a,
            eta: 1.3,
            mm_per_unit: 1000.0,
            model: ScatteringModel::Both,
        }
    }

    /// The dipole of channel `c` (0 = R, 1 = G, 2 = B), lengths in millimetres.
    pub fn dipole(&self, c: usize) -> Dipole {
        Dipole::new(self.sigma_s_prime[c], self.sigma_a[c], self.eta)
    }

    /// Every preset, with its name.
    pub fn presets() -> [(&'static str, Self); 12] {
        [
            ("apple", Self::apple()),
            ("chicken1", Self::chicken1()),
            ("chicken2", Self::chicken2()),
            ("cream", Self::cream()),
            ("ketchup", Self::ketchup()),
            ("marble", Self::marble()),
            ("potato", Self::potato()),
            ("skimmilk", Self::skim_milk()),
            ("skin1", Self::skin1()),
            ("skin2", Self::skin2()),
            ("spectralon", Self::spectralon()),
            ("wholemilk", Self::whole_milk()),
        ]
    }
}

/// Presets: Jensen, Marschner, Levoy & Hanrahan, "A Practical Model for Subsurface
/// Light Transport" (SIGGRAPH 2001), table 1 (σ_s′ and σ_a in 1/mm, η = 1.3), as
/// tabulated in pbrt-v3/v4 `media.cpp` (Mitsuba 0.6 gives chicken σ_a R ten times
/// smaller; pbrt's values are used).
impl ScatteringMaterial {
    jensen!(/// Apple.
        apple, [2.29, 2.39, 1.97], [0.0030, 0.0034, 0.046]);
    jensen!(/// Chicken, first sample.
        chicken1, [0.15, 0.21, 0.38], [0.015, 0.077, 0.19]);
    jensen!(/// Chicken, second sample.
        chicken2, [0.19, 0.25, 0.32], [0.018, 0.088, 0.20]);
    jensen!(/// Cream.
        cream, [7.38, 5.47, 3.15], [0.0002, 0.0028, 0.0163]);
    jensen!(/// Ketchup.
        ketchup, [0.18, 0.07, 0.03], [0.061, 0.97, 1.45]);
    jensen!(/// Marble.
        marble, [2.19, 2.62, 3.00], [0.0021, 0.0041, 0.0071]);
    jensen!(/// Potato.
        potato, [0.68, 0.70, 0.55], [0.0024, 0.0090, 0.12]);
    jensen!(/// Skim milk.
        skim_milk, [0.70, 1.22, 1.90], [0.0014, 0.0025, 0.0142]);
    jensen!(/// Skin, first sample.
        skin1, [0.74, 0.88, 1.01], [0.032, 0.17, 0.48]);
    jensen!(/// Skin, second sample.
        skin2, [1.09, 1.59, 1.79], [0.013, 0.070, 0.145]);
    jensen!(/// Spectralon (a near-perfect diffuse reflector: no absorption).
        spectralon, [11.6, 20.4, 14.9], [0.0, 0.0, 0.0]);
    jensen!(/// Whole milk.
        whole_milk, [2.55, 3.21, 3.77], [0.0011, 0.0024, 0.014]);
}
