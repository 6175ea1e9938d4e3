//! The maximum principal stress criterion (§1.4), with the smoothing and strength
//! spread that keep cracks from following the mesh.
//!
//! Per element, σ is the element's (corotated) stress. Raw per-element stress makes
//! mesh-dependent, arbitrary cracks (Bao et al. 2007 average it over time for this
//! reason), so the stress compared is smoothed: in space, a blend of the element's own
//! and its face neighbours' volume-weighted mean; in time, an exponential moving
//! average with a time constant in seconds (so it means the same at any time
//! step). Each element's strength is `d_max`, or drawn from a Weibull distribution
//! with mean `d_max` (brittle materials fail at their weakest flaw), from a seed and
//! the element index so runs are reproducible. An element cracks when its
//! smoothed τ_max exceeds its strength; at most `max_cracks_per_step` do per step, the
//! most overstressed first, normal to the smoothed stress's principal direction n_max.

use crate::sim::fem::principal_stress;
use crate::sim::{Body, Mat3, Real, TetMesh, Vec3};

/// Random spread of element strengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StrengthSpread {
    /// Every element has strength `d_max`.
    None,
    /// Weibull with modulus `modulus` (glass ≈ 5–10, ceramics ≈ 10–20; larger is more
    /// uniform: the coefficient of variation is about 1.2/modulus), scaled so the mean
    /// strength is `d_max`; drawn from `seed` and the element index.
    Weibull {
        /// Weibull modulus m, dimensionless, > 0.
        modulus: Real,
        /// Seed of the per-element draws.
        seed: u64,
    },
}

/// How elements are chosen to crack.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrackCriterion {
    /// Weight of the face neighbours' mean stress in the compared stress, in [0, 1].
    /// 0 = the element's own stress; default 0.5.
    pub spatial_smoothing: Real,
    /// Time constant τ of the moving average of each element's stress, s; 0 = none
    /// (default; so is a negative τ). The first update starts the average at the stress it finds; at
    /// each later one the last average keeps the weight exp(−Δt/τ), Δt the body time
    /// since the last update, so a stress σ applied at time 0 to a body at rest reads
    /// σ (1 − exp(−t/τ)) at time t whatever the step (an element held at 1.5 × its
    /// strength cracks once t > τ ln 3). An update without the body's time advancing
    /// leaves the average as it was. The average follows the material through cracks:
    /// each element of a split body (or fragment) carries the average of the element
    /// that held its material, and the time it was last updated.
    pub stress_time_constant: Real,
    /// Strength spread. Default none.
    pub spread: StrengthSpread,
    /// At most this many elements crack per step (the most overstressed). Default 64.
    pub max_cracks_per_step: usize,
}

impl Default for CrackCriterion {
    fn default() -> Self {
        Self {
            spatial_smoothing: 0.5,
            stress_time_constant: 0.0,
            spread: StrengthSpread::None,
            max_cracks_per_step: 64,
        }
    }
}

/// An element the criterion selected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrackCandidate {
    /// The element.
    pub element: usize,
    /// Its smoothed largest principal stress τ_max, Pa.
    pub tau_max: Real,
    /// Its strength, Pa.
    pub strength: Real,
    /// The crack plane's unit normal n_max (the direction of τ_max).
    pub normal: Vec3,
}

/// The face neighbours of every element (elements sharing a triangle with it).
pub fn element_neighbours(mesh: &TetMesh) -> Vec<Vec<u32>> {
    let nb = Neighbours::new(mesh);
    (0..mesh.tet_count()).map(|e| nb.of(e).to_vec()).collect()
}

/// Each element's face neighbours in one list (compressed rows): a shattered body
/// has tens of thousands of elements, and a list each was an allocation each, made
/// and freed at every re-split.
#[derive(Debug, Clone, Default)]
struct Neighbours {
    start: Vec<u32>,
    list: Vec<u32>,
}

impl Neighbours {
    fn new(mesh: &TetMesh) -> Self {
        let face = |t: &[u32; 4], skip: usize| {
            let mut f = [0u32; 3];
            let mut k = 0;
            for (i, &n) in t.iter().enumerate() {
                if i != skip {
                    f[k] = n;
                    k += 1;
                }
            }
            f.sort_unstable();
            f
        };
        // Faces with their element, bucketed by their lowest node, each bucket then
        // sorted: the order one sort of all of them would give.
        let faces = || {
            mesh.tets()
                .iter()
                .enumerate()
                .flat_map(move |(e, t)| (0..4).map(move |skip| (face(t, skip), e as u32)))
        };
        let (mut faces, start) = crate::sim::bucket_by(mesh.node_count(), faces, |(f, _)| f[0] as usize);
        // Each element's neighbours in the order they are met.
        let mut pairs = Vec::new();
        for n in 0..mesh.node_count() {
            let bucket = &mut faces[start[n]..start[n + 1]];
            bucket.sort_unstable();
            for w in bucket.windows(2) {
                if w[0].0 == w[1].0 {
                    pairs.push((w[0].1, w[1].1));
                    pairs.push((w[1].1, w[0].1));
                }
            }
        }
        let (sorted, start) = crate::sim::bucket_by(mesh.tet_count(), || pairs.iter().copied(), |&(e, _)| e as usize);
        Self {
            start: start.into_iter().map(|s| s as u32).collect(),
            list: sorted.into_iter().map(|(_, n)| n).collect(),
        }
    }

    fn of(&self, e: usize) -> &[u32] {
        &self.list[self.start[e] as usize..self.start[e + 1] as usize]
    }
}

/// The criterion's state for one body: neighbours, strengths, the time-smoothed stress.
#[derive(Debug, Clone)]
pub struct StressField {
    criterion: CrackCriterion,
    neighbours: Neighbours,
    volumes: Vec<Real>,
    strength: Vec<Real>,
    /// The least of `strength`, Pa.
    weakest: Real,
    /// Per element, the summed `volumes` of its face neighbours, m³.
    neighbour_volume: Vec<Real>,
    smoothed: Option<Vec<Sym3>>,
    /// The body's time at the update that made `smoothed`, s.
    smoothed_at: Real,
    /// Each step's raw stresses and their norms (kept to reuse the memory).
    raw: Vec<Sym3>,
    norms: Vec<Real>,
}

impl StressField {
    /// The criterion for `body` with fracture stress `body.material().fracture_stress`.
    pub fn new(body: &Body, criterion: CrackCriterion) -> Self {
        Self::with_keys(body, criterion, |e| e as u64)
    }

    /// As [`StressField::new`], drawing element `e`'s random strength from `key(e)`:
    /// fracture keys the replicas of a broken body by the element they came from, so
    /// material keeps its strength through every topology change.
    pub fn with_keys(body: &Body, criterion: CrackCriterion, key: impl Fn(usize) -> u64) -> Self {
        Self::for_mesh(body.mesh(), body.material().fracture_stress, criterion, key)
    }

    /// As [`StressField::with_keys`], for a body on `mesh` whose fracture stress is
    /// `d_max`, Pa: made from the mesh alone, so fracture builds it while the body is
    /// assembled.
    pub fn for_mesh(mesh: &TetMesh, d_max: Real, criterion: CrackCriterion, key: impl Fn(usize) -> u64) -> Self {
        let strength = strengths(mesh.tet_count(), d_max, criterion.spread, key);
        Self::with_strengths(mesh, criterion, strength)
    }

    /// As [`StressField::for_mesh`], with each element's strength given (Pa).
    pub(crate) fn with_strengths(mesh: &TetMesh, criterion: CrackCriterion, strength: Vec<Real>) -> Self {
        let neighbours = Neighbours::new(mesh);
        let volumes: Vec<Real> = (0..mesh.tet_count())
            .map(|e| mesh.tet_volume(e) * mesh.material_fraction(e))
            .collect();
        Self {
            weakest: strength.iter().copied().fold(Real::INFINITY, Real::min),
            criterion,
            neighbour_volume: (0..mesh.tet_count())
                .map(|e| neighbours.of(e).iter().map(|&n| volumes[n as usize]).sum())
                .collect(),
            neighbours,
            volumes,
            strength,
            smoothed: None,
            smoothed_at: 0.0,
            raw: Vec::new(),
            norms: Vec::new(),
        }
    }

    /// Strength of element `e`, Pa.
    pub fn strength(&self, e: usize) -> Real {
        self.strength[e]
    }

    /// Element `e`'s time-smoothed stress after the last update, Pa: `None` while
    /// [`CrackCriterion::stress_time_constant`] is 0 (nothing is averaged) and before
    /// the first update.
    pub fn smoothed_stress(&self, e: usize) -> Option<Mat3> {
        self.smoothed.as_ref().map(|s| s[e].to_mat())
    }

    /// Carries the time average over a topology change: element `e` of this field
    /// (made for the new mesh) takes `old`'s smoothed stress of element `from(e)`, the
    /// element that held its material before. Without it the average would restart
    /// at every crack, and a body that cracks every step would never be smoothed.
    /// Nothing happens while `old` keeps no average.
    pub(crate) fn carry_smoothed(&mut self, old: &StressField, from: impl Fn(usize) -> usize) {
        self.smoothed = old
            .smoothed
            .as_ref()
            .map(|s| (0..self.strength.len()).map(|e| s[from(e)]).collect());
        self.smoothed_at = old.smoothed_at;
    }

    /// Updates the smoothed stress from the body's current state and returns the
    /// elements that crack this step, most overstressed (τ_max / strength) first.
    pub fn update(&mut self, body: &Body) -> Vec<CrackCandidate> {
        self.update_where(body, |_, s| Some(*s))
    }

    /// [`StressField::update`] with each element's smoothed stress passed through
    /// `compared(element, σ)`: the stress the element's strength is compared with (no
    /// larger than σ in the Frobenius norm: it is asked only of elements whose σ could
    /// pass their strength), or `None` when the element is not a candidate (it must
    /// not take the per-step slots). A piece of material bounded by a crack, say, carries no traction
    /// across it, so the part of its stress acting on the crack is not its own.
    pub fn update_where(
        &mut self,
        body: &Body,
        compared: impl Fn(usize, &Mat3) -> Option<Mat3>,
    ) -> Vec<CrackCandidate> {
        let mut raw = std::mem::take(&mut self.raw);
        raw.clear();
        raw.reserve(body.mesh().tet_count());
        body.for_each_element_stress(|m| raw.push(Sym3::from_mat(&m)));
        let mut norms = std::mem::take(&mut self.norms);
        norms.clear();
        let tau = self.criterion.stress_time_constant;
        // With a time average, the weight the last one keeps: exp(−Δt/τ) for the
        // body time Δt since it was made (none has passed if the time went back).
        let now = body.time();
        let average = (tau > 0.0).then(|| (-(now - self.smoothed_at).max(0.0) / tau).exp());
        let averaged = average.is_some();
        // The norms bound the blend without it (below); the time average blends
        // every element.
        if !averaged {
            norms.extend(raw.iter().map(|s| s.norm()));
        }
        // The spatial blend is a convex combination of elements' stresses, so no
        // element's is above the largest raw one (|λ| ≤ ‖σ‖_F): when that is below
        // every strength and no earlier stress is blended in, nothing cracks, and
        // the smoothing is skipped.
        let largest = norms.iter().copied().fold(0.0, Real::max);
        let out = if !averaged && largest <= self.weakest {
            self.smoothed = None;
            Vec::new()
        } else {
            if averaged {
                self.smoothed_at = now;
            }
            ranked(
                self.candidates(&raw, &norms, average, compared),
                self.criterion.max_cracks_per_step,
            )
        };
        self.raw = raw;
        self.norms = norms;
        out
    }

    /// The elements whose smoothed stress passes their strength, in element order;
    /// `average`: the weight the last time average keeps, if one is kept.
    fn candidates(
        &mut self,
        raw: &[Sym3],
        norms: &[Real],
        average: Option<Real>,
        compared: impl Fn(usize, &Mat3) -> Option<Mat3>,
    ) -> Vec<CrackCandidate> {
        let w = self.criterion.spatial_smoothing.clamp(0.0, 1.0);
        let (neighbours, volumes, around, strength) =
            (&self.neighbours, &self.volumes, &self.neighbour_volume, &self.strength);
        // Own stress blended with the face neighbours' volume-weighted mean.
        let blended = |e: usize| -> Sym3 {
            let nb = neighbours.of(e);
            if nb.is_empty() || around[e] <= 0.0 || w == 0.0 {
                return raw[e];
            }
            let mean = nb
                .iter()
                .fold(Sym3::ZERO, |m, &n| m.add(&raw[n as usize].scale(volumes[n as usize])))
                .div(around[e]);
            raw[e].scale(1.0 - w).add(&mean.scale(w))
        };
        let candidate = |e: usize, s: &Sym3| -> Option<CrackCandidate> {
            // Most elements are far below their strength, or compressed, and the
            // eigen-decomposition is skipped for them (and `compared`: a
            // projection's largest eigenvalue is at most the larger of σ's and 0,
            // and strengths are positive); it runs for the elements that crack.
            if s.norm() <= strength[e] {
                return None;
            }
            let s = s.to_mat();
            if below_strength(&s, strength[e]) {
                return None;
            }
            let s = compared(e, &s)?;
            if below_strength(&s, strength[e]) {
                return None;
            }
            let (tau, normal) = principal_stress(&s);
            (tau > strength[e]).then_some(CrackCandidate {
                element: e,
                tau_max: tau,
                strength: strength[e],
                normal,
            })
        };
        if let Some(a) = average {
            // The time average needs every element's smoothed stress, kept for the
            // next step: updated in place (the blend reads only raw stresses), each
            // element tested as it is.
            let mut out = Vec::new();
            let smoothed = match self.smoothed.take().filter(|p| p.len() == raw.len()) {
                Some(mut prev) => {
                    for (e, p) in prev.iter_mut().enumerate() {
                        *p = blended(e).scale(1.0 - a).add(&p.scale(a));
                        out.extend(candidate(e, p));
                    }
                    prev
                }
                None => {
                    let spatial: Vec<Sym3> = (0..raw.len()).map(blended).collect();
                    out.extend(spatial.iter().enumerate().filter_map(|(e, s)| candidate(e, s)));
                    spatial
                }
            };
            self.smoothed = Some(smoothed);
            return out;
        }
        // Without it only the elements whose blend could pass their strength are
        // blended: ‖(1 − w) σ_e + w Σ V_n σ_n / V‖ ≤ (1 − w) ‖σ_e‖ + w Σ V_n ‖σ_n‖ / V
        // (with a margin for rounding), one number per neighbour where the blend
        // reads nine.
        (0..raw.len())
            .filter(|&e| {
                let nb = neighbours.of(e);
                let bound = if nb.is_empty() || around[e] <= 0.0 || w == 0.0 {
                    norms[e]
                } else {
                    let mean = nb
                        .iter()
                        .map(|&n| norms[n as usize] * volumes[n as usize])
                        .sum::<Real>()
                        / around[e];
                    norms[e] * (1.0 - w) + mean * w
                };
                bound * (1.0 + 1e-9) > strength[e]
            })
            .filter_map(|e| candidate(e, &blended(e)))
            .collect()
    }
}

/// A symmetric 3 × 3 matrix by its six entries `[xx, yy, zz, xy, xz, yz]`: the
/// criterion's stresses, which it blends and averages every element every step (a
/// shattered body's hundreds of thousands). Its arithmetic is entry by entry, as
/// [`Mat3`]'s, so every entry and the norm come out as they would on the full
/// matrix, bit for bit; two thirds of the reads, writes and products.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sym3([Real; 6]);

impl Sym3 {
    const ZERO: Self = Self([0.0; 6]);

    /// The symmetric part of `m` (`m` itself when it is symmetric, to the bit).
    fn from_mat(m: &Mat3) -> Self {
        let off = |i: usize, j: usize| (m[(i, j)] + m[(j, i)]) * 0.5;
        Self([m[(0, 0)], m[(1, 1)], m[(2, 2)], off(0, 1), off(0, 2), off(1, 2)])
    }

    fn to_mat(self) -> Mat3 {
        let [xx, yy, zz, xy, xz, yz] = self.0;
        Mat3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
    }

    fn map2(&self, other: &Self, f: impl Fn(Real, Real) -> Real) -> Self {
        Self(std::array::from_fn(|k| f(self.0[k], other.0[k])))
    }

    fn add(&self, other: &Self) -> Self {
        self.map2(other, |a, b| a + b)
    }

    fn scale(&self, x: Real) -> Self {
        Self(self.0.map(|a| a * x))
    }

    fn div(&self, x: Real) -> Self {
        Self(self.0.map(|a| a / x))
    }

    /// The Frobenius norm, summed as [`Mat3::norm`] sums it (column by column).
    fn norm(&self) -> Real {
        let [xx, yy, zz, xy, xz, yz] = self.0;
        let column = |a: Real, b: Real, c: Real| a * a + b * b + c * c;
        (0.0 + column(xx, xy, xz) + column(xy, yy, yz) + column(xz, yz, zz)).sqrt()
    }
}

/// Sorts candidates most overstressed first and keeps the per-step bound.
fn ranked(mut out: Vec<CrackCandidate>, bound: usize) -> Vec<CrackCandidate> {
    out.sort_by(|x, y| {
        (y.tau_max / y.strength)
            .total_cmp(&(x.tau_max / x.strength))
            .then(x.element.cmp(&y.element))
    });
    out.truncate(bound);
    out
}

/// Whether every eigenvalue of the symmetric `s` is below `strength` (> 0), found
/// without its eigen-decomposition: the norm bound `|λ| ≤ ‖s‖_F` first (most
/// elements), then Sylvester's criterion on `t I − s` (positive definite exactly
/// when every eigenvalue is below `t`: its leading minors are positive), which
/// also settles compressed elements, whose norm may be far above their strength.
/// `t` sits a relative 1e-9 below the strength, so rounding never skips an element
/// the eigen-decomposition would find above it.
fn below_strength(s: &Mat3, strength: Real) -> bool {
    let norm = s.norm();
    if norm <= strength {
        return true;
    }
    let t = strength - 1e-9 * (strength + norm);
    let m = Mat3::identity() * t - s;
    m[(0, 0)] > 0.0 && m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)] > 0.0 && m.determinant() > 0.0
}

/// The strengths of `count` elements, Pa: `d_max` each, or with a Weibull spread
/// `d_max` times a draw keyed by `key(e)` for element `e`.
pub(crate) fn strengths(count: usize, d_max: Real, spread: StrengthSpread, key: impl Fn(usize) -> u64) -> Vec<Real> {
    match spread {
        StrengthSpread::None => vec![d_max; count],
        StrengthSpread::Weibull { modulus, seed } => {
            let weibull = Weibull::unit_mean(modulus);
            (0..count).map(|e| d_max * weibull.draw(seed, key(e))).collect()
        }
    }
}

/// The Weibull distribution of modulus `m` scaled to unit mean: draws
/// `(−ln U)^{1/m} / Γ(1 + 1/m)`, U from SplitMix64 of (seed, index). Γ is found once
/// per distribution, not per draw (a rebuilt body draws every element's strength).
struct Weibull {
    exponent: Real,
    scale: Real,
}

impl Weibull {
    fn unit_mean(modulus: Real) -> Self {
        let m = modulus.max(1e-3);
        Self {
            exponent: 1.0 / m,
            scale: gamma(1.0 + 1.0 / m),
        }
    }

    fn draw(&self, seed: u64, index: u64) -> Real {
        let mut z = seed
            ^ index
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(0x632B_E59B_D9B4_E019);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        // U in (0, 1]: never 0, so −ln U is finite.
        let u = ((z >> 11) as Real + 1.0) / (1u64 << 53) as Real;
        (-u.ln()).powf(self.exponent) / self.scale
    }
}

/// Γ(x) for x > 0 (Lanczos, g = 7, nine terms: about 15 digits).
fn gamma(x: Real) -> Real {
    const G: [Real; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return std::f64::consts::PI / ((std::f64::consts::PI * x).sin() * gamma(1.0 - x));
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let mut a = G[0];
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as Real);
    }
    (2.0 * std::f64::consts::PI).sqrt() * t.powf(x + 0.5) * (-t).exp() * a
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fixed sequence (xorshift from `seed`) uniform in [−2, 2).
    fn uniform(seed: u64) -> impl FnMut() -> Real {
        let mut z = seed;
        move || {
            z ^= z << 13;
            z ^= z >> 7;
            z ^= z << 17;
            (z >> 11) as Real / (1u64 << 53) as Real * 4.0 - 2.0
        }
    }

    #[test]
    fn below_strength_agrees_with_the_largest_eigenvalue() {
        // Symmetric stresses of every kind (tension along any axis, compression,
        // shear), from a fixed sequence; near the strength only a 1e-9 band may
        // differ, and there below_strength must say "no" (never skip a candidate).
        let mut next = uniform(0x2545_F491_4F6C_DD1D);
        let (mut above, mut below) = (0, 0);
        for _ in 0..20_000 {
            let a = Mat3::from_fn(|_, _| next());
            let s = (a + a.transpose()) * 0.5;
            let largest = s.symmetric_eigenvalues().max();
            let skip = below_strength(&s, 1.0);
            if largest >= 1.0 {
                assert!(!skip, "{s} has an eigenvalue {largest} ≥ 1");
                above += 1;
            } else if largest < 1.0 - 1e-8 {
                assert!(skip, "{s}: every eigenvalue below 1 (largest {largest})");
                below += 1;
            }
        }
        assert!(above > 1000 && below > 1000, "{above} above, {below} below");
    }

    #[test]
    fn symmetric_stresses_blend_and_measure_as_full_matrices_to_the_bit() {
        // The criterion keeps six entries a stress; what it compares must be what the
        // full matrices give (the same cracks), so the blend, the time average and
        // the norm are checked bit for bit on random symmetric stresses.
        let mut uniform = uniform(0x9E37_79B9_7F4A_7C15);
        let mut next = || uniform() * 1e6;
        for _ in 0..20_000 {
            let mut sym = || {
                let a = Mat3::from_fn(|_, _| next());
                a + a.transpose()
            };
            let (own, n1, n2, n3, prev) = (sym(), sym(), sym(), sym(), sym());
            let (v, w, a) = ([next().abs(), next().abs(), next().abs()], 0.5, 0.3);
            let around = v[0] + v[1] + v[2];
            let full = {
                let mean = [n1, n2, n3].iter().zip(v).map(|(n, v)| n * v).sum::<Mat3>() / around;
                (own * (1.0 - w) + mean * w) * (1.0 - a) + prev * a
            };
            let s = |m: &Mat3| Sym3::from_mat(m);
            let mean = [s(&n1), s(&n2), s(&n3)]
                .iter()
                .zip(v)
                .fold(Sym3::ZERO, |m, (n, v)| m.add(&n.scale(v)))
                .div(around);
            let six = s(&own)
                .scale(1.0 - w)
                .add(&mean.scale(w))
                .scale(1.0 - a)
                .add(&s(&prev).scale(a));
            assert_eq!(six.to_mat(), full);
            assert_eq!(six.norm().to_bits(), full.norm().to_bits());
            assert_eq!(s(&own).norm().to_bits(), own.norm().to_bits());
        }
    }

    #[test]
    fn gamma_matches_factorials_and_root_pi() {
        for (n, f) in [(1.0, 1.0), (2.0, 1.0), (5.0, 24.0), (7.0, 720.0)] {
            assert!((gamma(n) - f).abs() < 1e-12 * f);
        }
        assert!((gamma(0.5) - std::f64::consts::PI.sqrt()).abs() < 1e-13);
    }
}
