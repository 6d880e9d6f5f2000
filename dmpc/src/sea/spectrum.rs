//! Sea states: the JONSWAP wave spectrum (with Pierson-Moskowitz as its `γ = 1` case), a
//! cos-power directional spreading, and their realisation as a seeded sum of long-crested
//! components.
//!
//! Formulas of DNV-RP-C205 *Environmental conditions and environmental loads* (2010/2021),
//! §3.5.5 (spectra) and §3.5.8 (spreading), angular frequency `ω` in rad/s:
//!
//! ```text
//! S_PM(ω) = (5/16) H_s² ω_p⁴ ω⁻⁵ exp(−(5/4)(ω/ω_p)⁻⁴)                    (3.5.5.1)
//! S_J(ω)  = A_γ S_PM(ω) γ^exp(−½((ω − ω_p)/(σ ω_p))²)                   (3.5.5.2)
//!           σ = 0.07 for ω ≤ ω_p, 0.09 above;  A_γ = 1 − 0.287 ln γ
//! D(θ)    = Γ(1 + n/2) / (√π Γ(½ + n/2)) cos^n(θ − θ_p),  |θ − θ_p| ≤ π/2   (3.5.8.4)
//! ```
//!
//! `A_γ` is DNV's approximate normaliser; this module normalises the JONSWAP spectrum
//! exactly instead (the realised `H_s = 4√m₀` is the requested one; `A_γ` is within 2 %
//! of the exact normaliser over `1 ≤ γ ≤ 7`, a test checks it). Deep water: `k = ω²/g`.

use std::f64::consts::PI;

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use super::SeaError;

/// Gravity, m/s² (MODEL.md §2.1).
pub const G: f64 = 9.81;

/// The most wave components a realisation may have (frequencies × directions).
pub const MAX_COMPONENTS: usize = 4096;

/// A sea state: the spectrum's parameters and how it is realised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SeaState {
    /// Significant wave height `H_s = 4√m₀`, m.
    pub significant_height_m: f64,
    /// Peak period `T_p = 2π/ω_p`, s.
    pub peak_period_secs: f64,
    /// Peak enhancement `γ` (1: Pierson-Moskowitz; 3.3: the JONSWAP mean), in `[1, 7]`.
    pub peak_enhancement: f64,
    /// Spreading exponent `n` of `cos^n` (DNV: 2-4 for wind sea, 6+ for swell); 0 for a
    /// long-crested sea (all components travel in `direction_rad`).
    pub spreading_exponent: f64,
    /// Mean direction the waves travel *toward*, world frame, rad (0: along +x).
    pub direction_rad: f64,
    /// Frequency components.
    pub frequencies: usize,
    /// Direction components (1 for a long-crested sea).
    pub directions: usize,
    /// Lowest and highest component frequency as multiples of `ω_p`.
    pub band: [f64; 2],
}

impl Default for SeaState {
    /// A short, moderate sea scaled to the testbed (see `docs/DECISIONS.md`): `H_s = 0.2 m`,
    /// `T_p = 2 s`, `γ = 3.3`, `cos²` spreading about 2.4 rad (toward −x, +y: on the bow
    /// of a vessel heading −x... and on the port quarter of one heading +x, so it rolls and
    /// pitches), 48 × 5 components.
    fn default() -> Self {
        Self {
            significant_height_m: 0.2,
            peak_period_secs: 2.0,
            peak_enhancement: 3.3,
            spreading_exponent: 2.0,
            direction_rad: 2.4,
            frequencies: 48,
            directions: 5,
            band: [0.5, 3.5],
        }
    }
}

/// One long-crested component `a cos(ω t − k (x cos θ + y sin θ) + ε)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Component {
    /// Amplitude `a`, m.
    pub amplitude_m: f64,
    /// Angular frequency `ω`, rad/s.
    pub omega_rad_s: f64,
    /// Wave number `k = ω²/g`, rad/m.
    pub wavenumber_rad_m: f64,
    /// Direction of travel `θ`, rad.
    pub direction_rad: f64,
    /// Phase `ε`, rad.
    pub phase_rad: f64,
}

impl Component {
    /// The phase `χ = ω t − k (x cos θ + y sin θ) + ε` at the world point `(x, y)`.
    #[must_use]
    pub fn phase_at(&self, t_secs: f64, x_m: f64, y_m: f64) -> f64 {
        let (s, c) = self.direction_rad.sin_cos();
        self.omega_rad_s * t_secs - self.wavenumber_rad_m * (x_m * c + y_m * s) + self.phase_rad
    }
}

/// The largest average steepness of a sea of peak period `T_p` (DNV-RP-C205 3.5.5.4): 1/15
/// up to `T_p = 8 s`, 1/25 from 15 s, linear in `T_p` between (API RP 2MET gives 1/16-1/20
/// for severe seas).
#[must_use]
pub fn max_steepness(peak_period_secs: f64) -> f64 {
    let t = peak_period_secs.clamp(8.0, 15.0);
    1.0 / 15.0 + (t - 8.0) / 7.0 * (1.0 / 25.0 - 1.0 / 15.0)
}

impl SeaState {
    /// The average steepness `S_p = 2π H_s / (g T_p²)` (`H_s` over the deep-water length of
    /// the peak wave).
    #[must_use]
    pub fn steepness(&self) -> f64 {
        std::f64::consts::TAU * self.significant_height_m
            / (G * self.peak_period_secs * self.peak_period_secs)
    }

    /// Checks every field, naming the first bad one.
    ///
    /// # Errors
    /// [`SeaError::Invalid`] for a non-finite or out-of-range value, or a sea steeper than
    /// [`max_steepness`].
    pub fn validate(&self) -> Result<(), SeaError> {
        let bad =
            |field: &str, why: &str| Err(SeaError::Invalid(format!("sea.state.{field}: {why}")));
        let h = self.significant_height_m;
        if !(h.is_finite() && (0.0..=20.0).contains(&h)) {
            return bad("significant_height_m", "must be in [0, 20] m");
        }
        let tp = self.peak_period_secs;
        if !(tp.is_finite() && (0.5..=30.0).contains(&tp)) {
            return bad("peak_period_secs", "must be in [0.5, 30] s");
        }
        let steepest = max_steepness(tp);
        if h > 0.0 && self.steepness() > steepest {
            return bad(
                "significant_height_m",
                &format!(
                    "{h} m at T_p = {tp} s is steeper than a sea can be: S_p = 2π H_s/(g T_p²) \
                     = 1/{:.1} > 1/{:.0} (DNV-RP-C205 3.5.5.4; such waves break): at most \
                     {:.3} m, or a longer peak_period_secs",
                    1.0 / self.steepness(),
                    1.0 / steepest,
                    steepest * G * tp * tp / std::f64::consts::TAU
                ),
            );
        }
        let g = self.peak_enhancement;
        if !(g.is_finite() && (1.0..=7.0).contains(&g)) {
            return bad(
                "peak_enhancement",
                "γ must be in [1, 7] (DNV-RP-C205 3.5.5)",
            );
        }
        let n = self.spreading_exponent;
        if !(n.is_finite() && (0.0..=50.0).contains(&n)) {
            return bad("spreading_exponent", "must be in [0, 50]");
        }
        if !self.direction_rad.is_finite() {
            return bad("direction_rad", "must be finite");
        }
        if self.frequencies == 0 || self.directions == 0 {
            return bad(
                "frequencies",
                "frequencies and directions must be at least 1",
            );
        }
        if self.frequencies.saturating_mul(self.directions) > MAX_COMPONENTS {
            return bad(
                "frequencies",
                &format!("frequencies × directions must be at most {MAX_COMPONENTS}"),
            );
        }
        let [lo, hi] = self.band;
        if !(lo.is_finite()
            && hi.is_finite()
            && (0.05..1.0).contains(&lo)
            && 1.0 < hi
            && hi <= 10.0)
        {
            return bad(
                "band",
                "must satisfy 0.05 ≤ lo < 1 < hi ≤ 10 (multiples of ω_p)",
            );
        }
        Ok(())
    }

    /// Peak frequency `ω_p = 2π/T_p`, rad/s.
    #[must_use]
    pub fn peak_omega(&self) -> f64 {
        2.0 * PI / self.peak_period_secs
    }

    /// The Pierson-Moskowitz spectrum of this `H_s` and `T_p`, m²·s/rad (3.5.5.1).
    #[must_use]
    pub fn pierson_moskowitz(&self, omega: f64) -> f64 {
        if omega <= 0.0 {
            return 0.0;
        }
        let wp = self.peak_omega();
        let h = self.significant_height_m;
        let r = wp / omega;
        5.0 / 16.0 * h * h * wp.powi(4) * omega.powi(-5) * (-1.25 * r.powi(4)).exp()
    }

    /// The peak-enhancement factor `γ^exp(−½((ω − ω_p)/(σ ω_p))²)` (1 for PM).
    #[must_use]
    pub fn peak_factor(&self, omega: f64) -> f64 {
        let wp = self.peak_omega();
        let sigma = if omega <= wp { 0.07 } else { 0.09 };
        let e = ((omega - wp) / (sigma * wp)).powi(2);
        self.peak_enhancement.powf((-0.5 * e).exp())
    }

    /// DNV's approximate normaliser `A_γ = 1 − 0.287 ln γ`.
    #[must_use]
    pub fn dnv_normaliser(&self) -> f64 {
        1.0 - 0.287 * self.peak_enhancement.ln()
    }

    /// The exact normaliser: `∫ S_PM dω / ∫ S_PM γ^(…) dω` over `(0, ∞)` (1 for PM).
    #[must_use]
    pub fn exact_normaliser(&self) -> f64 {
        if self.peak_enhancement <= 1.0 {
            return 1.0;
        }
        let unnormalised = spectral_moment(
            |w| self.pierson_moskowitz(w) * self.peak_factor(w),
            self.peak_omega(),
            0,
        );
        let pm = spectral_moment(|w| self.pierson_moskowitz(w), self.peak_omega(), 0);
        if unnormalised > 0.0 {
            pm / unnormalised
        } else {
            1.0
        }
    }

    /// The JONSWAP spectrum `S(ω)`, m²·s/rad, normalised exactly so that `∫S = H_s²/16`.
    #[must_use]
    pub fn spectrum(&self, omega: f64) -> f64 {
        self.spectrum_with(self.exact_normaliser(), omega)
    }

    fn spectrum_with(&self, normaliser: f64, omega: f64) -> f64 {
        normaliser * self.pierson_moskowitz(omega) * self.peak_factor(omega)
    }

    /// The spectral moment `m_n = ∫₀^∞ ωⁿ S(ω) dω` by quadrature (n ≥ −1; finite for n < 4).
    #[must_use]
    pub fn moment(&self, n: i32) -> f64 {
        let a = self.exact_normaliser();
        spectral_moment(|w| self.spectrum_with(a, w), self.peak_omega(), n)
    }

    /// The zero-crossing period `T_z = 2π √(m₀/m₂)`, s.
    #[must_use]
    pub fn zero_crossing_period_secs(&self) -> f64 {
        2.0 * PI * (self.moment(0) / self.moment(2)).sqrt()
    }

    /// The spreading function `D(θ)` about the mean direction, 1/rad (3.5.8.4); with
    /// `n = 0` the sea is long-crested and this is not used.
    #[must_use]
    pub fn spreading(&self, relative_rad: f64) -> f64 {
        let n = self.spreading_exponent;
        if relative_rad.abs() > PI / 2.0 {
            return 0.0;
        }
        let norm = (ln_gamma(1.0 + 0.5 * n) - ln_gamma(0.5 + 0.5 * n)).exp() / PI.sqrt();
        norm * relative_rad.cos().max(0.0).powf(n)
    }

    /// The seeded realisation: `frequencies` bins of equal width over
    /// `[band₀ ω_p, band₁ ω_p]`, each component at a random frequency inside its bin (so the
    /// record does not repeat after `2π/Δω`), `directions` bins of equal width over
    /// `±π/2` about the mean direction, amplitudes `a = √(2 S(ω) D(θ) Δω Δθ)` (with
    /// `D Δθ` renormalised to sum to one over the bins), phases uniform.
    ///
    /// # Errors
    /// [`SeaError::Invalid`] from [`SeaState::validate`].
    pub fn realise(&self, seed: u64) -> Result<Vec<Component>, SeaError> {
        self.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let wp = self.peak_omega();
        let [lo, hi] = [self.band[0] * wp, self.band[1] * wp];
        let dw = (hi - lo) / self.frequencies as f64;
        let weights = self.direction_weights();
        let a = self.exact_normaliser();
        let mut out = Vec::with_capacity(self.frequencies * weights.len());
        for i in 0..self.frequencies {
            let omega = lo + dw * (i as f64 + rng.random::<f64>());
            let s = self.spectrum_with(a, omega);
            for &(theta, w) in &weights {
                out.push(Component {
                    amplitude_m: (2.0 * s * w * dw).sqrt(),
                    omega_rad_s: omega,
                    wavenumber_rad_m: omega * omega / G,
                    direction_rad: theta,
                    phase_rad: 2.0 * PI * rng.random::<f64>(),
                });
            }
        }
        Ok(out)
    }

    /// The direction bins `(θ_j, w_j)` with `Σ w_j = 1`.
    fn direction_weights(&self) -> Vec<(f64, f64)> {
        let m = self.directions;
        if m == 1 || self.spreading_exponent == 0.0 {
            return vec![(self.direction_rad, 1.0)];
        }
        let dth = PI / m as f64;
        let raw: Vec<(f64, f64)> = (0..m)
            .map(|j| {
                let rel = -PI / 2.0 + dth * (j as f64 + 0.5);
                (self.direction_rad + rel, self.spreading(rel) * dth)
            })
            .collect();
        let total: f64 = raw.iter().map(|r| r.1).sum();
        raw.into_iter().map(|(t, w)| (t, w / total)).collect()
    }
}

/// `∫₀^∞ ωⁿ S(ω) dω` by composite Simpson on `ω = ω_p eᵘ`, `u ∈ [−3, 6]` (below, the
/// factor `exp(−1.25 e^{12})` vanishes), with the tail beyond `ω₁ = ω_p e⁶`, where the
/// spectrum decays as `C ω⁻⁵`, added in closed form: `C ω₁^{n−4}/(4 − n)`.
fn spectral_moment(s: impl Fn(f64) -> f64, wp: f64, n: i32) -> f64 {
    let (s0, s1, m) = (-3.0_f64, 6.0_f64, 6000usize);
    let h = (s1 - s0) / m as f64;
    let f = |u: f64| {
        let w = wp * u.exp();
        w.powi(n) * s(w) * w
    };
    let mut sum = f(s0) + f(s1);
    for j in 1..m {
        let u = s0 + h * j as f64;
        sum += if j % 2 == 1 { 4.0 } else { 2.0 } * f(u);
    }
    let body = sum * h / 3.0;
    let w1 = wp * s1.exp();
    let c = s(w1) * w1.powi(5);
    body + c * w1.powi(n - 4) / f64::from(4 - n)
}

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, nine coefficients; relative error about 1e-15).
#[must_use]
pub fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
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
        // Reflection: Γ(x)Γ(1 − x) = π / sin(πx).
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + 7.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The surface elevation `ζ(x, y, t) = Σ a cos χ` of a realisation, m.
#[must_use]
pub fn elevation(components: &[Component], t_secs: f64, x_m: f64, y_m: f64) -> f64 {
    components
        .iter()
        .map(|c| c.amplitude_m * c.phase_at(t_secs, x_m, y_m).cos())
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pm(h: f64, tp: f64) -> SeaState {
        SeaState {
            significant_height_m: h,
            peak_period_secs: tp,
            peak_enhancement: 1.0,
            ..SeaState::default()
        }
    }

    /// The Pierson-Moskowitz moments in closed form: with `y = (5/4)(ω_p/ω)⁴`,
    /// `m_n = (H_s²/16) ω_pⁿ (5/4)^{n/4} Γ(1 − n/4)`.
    fn pm_moment(h: f64, tp: f64, n: i32) -> f64 {
        let wp = 2.0 * PI / tp;
        let nf = f64::from(n);
        h * h / 16.0 * wp.powi(n) * 1.25_f64.powf(nf / 4.0) * ln_gamma(1.0 - nf / 4.0).exp()
    }

    #[test]
    fn a_sea_steeper_than_breaking_is_refused_by_name() {
        // T_p = 2 s: the peak wave is g T²/2π = 6.245 m long; S_p ≤ 1/15 is H_s ≤ 0.416 m.
        let mut s = SeaState {
            significant_height_m: 0.41,
            ..SeaState::default()
        };
        assert!(s.validate().is_ok());
        s.significant_height_m = 0.42;
        let e = s.validate().unwrap_err().to_string();
        assert!(
            e.contains("sea.state.significant_height_m") && e.contains("0.42"),
            "{e}"
        );
        assert!(e.contains("at most 0.416 m"), "{e}");
        // A longer period carries it; from 15 s the limit is 1/25.
        s.peak_period_secs = 2.1;
        assert!(s.validate().is_ok());
        assert!((max_steepness(20.0) - 0.04).abs() < 1e-15);
        assert!((max_steepness(11.5) - (1.0 / 15.0 + 1.0 / 25.0) / 2.0).abs() < 1e-15);
    }

    #[test]
    fn ln_gamma_matches_known_values() {
        // Γ(1/2) = √π, Γ(3/4) = 1.2254167024651776, Γ(5/4) = 0.9064024770554771, Γ(5) = 24.
        assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-14);
        assert!((ln_gamma(0.75).exp() - 1.225_416_702_465_177_6).abs() < 1e-13);
        assert!((ln_gamma(1.25).exp() - 0.906_402_477_055_477).abs() < 1e-13);
        assert!((ln_gamma(5.0).exp() - 24.0).abs() < 1e-11);
    }

    #[test]
    fn pierson_moskowitz_moments_match_the_closed_form() {
        for (h, tp) in [(0.3, 2.5), (2.0, 8.0), (5.5, 12.0)] {
            let s = pm(h, tp);
            for n in [-1, 0, 1, 2] {
                let (num, exact) = (s.moment(n), pm_moment(h, tp, n));
                assert!(
                    (num - exact).abs() < 1e-6 * exact,
                    "H_s {h}, T_p {tp}, m_{n}: {num} vs {exact}"
                );
            }
            // DNV-RP-C205 3.5.5.5: T_z = 0.7104 T_p for PM ((5π/4)^{-1/4} exactly).
            let tz = s.zero_crossing_period_secs();
            assert!((tz / tp - (1.25 * PI).powf(-0.25)).abs() < 1e-7);
            assert!((tz / tp - 0.7104).abs() < 1e-4);
        }
    }

    #[test]
    fn jonswap_is_normalised_to_hs_and_matches_dnv_periods() {
        for gamma in [1.0, 2.0, 3.3, 5.0, 7.0] {
            let s = SeaState {
                peak_enhancement: gamma,
                ..pm(1.5, 7.0)
            };
            let m0 = s.moment(0);
            assert!(
                (4.0 * m0.sqrt() - 1.5).abs() < 1e-6,
                "γ {gamma}: H_s {}",
                4.0 * m0.sqrt()
            );
            // DNV's A_γ approximates the exact normaliser within 2 % (its stated use).
            let (a_dnv, a) = (s.dnv_normaliser(), s.exact_normaliser());
            assert!(
                (a_dnv / a - 1.0).abs() < 0.02,
                "γ {gamma}: A_γ {a_dnv} vs {a}"
            );
            // DNV-RP-C205 3.5.5.5: T_z/T_p = 0.6673 + 0.05037γ − 0.006230γ² + 0.0003341γ³.
            let fit =
                0.6673 + 0.05037 * gamma - 0.006230 * gamma.powi(2) + 0.0003341 * gamma.powi(3);
            let tz = s.zero_crossing_period_secs() / 7.0;
            assert!(
                (tz - fit).abs() < 0.01,
                "γ {gamma}: T_z/T_p {tz} vs DNV {fit}"
            );
        }
        // The spectrum peaks at ω_p.
        let s = SeaState::default();
        let wp = s.peak_omega();
        assert!(s.spectrum(wp) > s.spectrum(0.97 * wp) && s.spectrum(wp) > s.spectrum(1.03 * wp));
    }

    #[test]
    fn spreading_integrates_to_one() {
        for n in [1.0, 2.0, 4.0, 10.0] {
            let s = SeaState {
                spreading_exponent: n,
                ..SeaState::default()
            };
            let m = 20_000;
            let h = PI / m as f64;
            let total: f64 = (0..m)
                .map(|j| s.spreading(-PI / 2.0 + h * (j as f64 + 0.5)) * h)
                .sum();
            assert!((total - 1.0).abs() < 1e-6, "n {n}: ∫D = {total}");
        }
    }

    #[test]
    fn a_realisation_has_the_spectrum_s_variance_and_is_seeded() {
        let s = SeaState {
            frequencies: 200,
            directions: 3,
            ..SeaState::default()
        };
        let a = s.realise(7).unwrap();
        assert_eq!(a, s.realise(7).unwrap());
        assert_ne!(a, s.realise(8).unwrap());
        // Σ a²/2 is the band's share of m₀ (the band [0.5, 3.5] ω_p holds > 99 % of it).
        let m0 = s.moment(0);
        let discrete: f64 = a.iter().map(|c| 0.5 * c.amplitude_m.powi(2)).sum();
        assert!((discrete / m0 - 1.0).abs() < 0.03, "{discrete} vs {m0}");
        // The time average of ζ² over a long record is that variance (ergodic).
        let (dt, steps) = (0.05, 40_000);
        let var: f64 = (0..steps)
            .map(|i| elevation(&a, dt * f64::from(i), 0.3, -0.2).powi(2))
            .sum::<f64>()
            / f64::from(steps);
        assert!(
            (var / discrete - 1.0).abs() < 0.1,
            "record variance {var} vs {discrete}"
        );
        // Deep-water dispersion.
        for c in &a {
            assert!((c.wavenumber_rad_m - c.omega_rad_s.powi(2) / G).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_sea_states_name_the_field() {
        let cases: [(&str, SeaState); 5] = [
            (
                "significant_height_m",
                SeaState {
                    significant_height_m: f64::NAN,
                    ..SeaState::default()
                },
            ),
            (
                "peak_period_secs",
                SeaState {
                    peak_period_secs: 0.0,
                    ..SeaState::default()
                },
            ),
            (
                "peak_enhancement",
                SeaState {
                    peak_enhancement: 9.0,
                    ..SeaState::default()
                },
            ),
            (
                "frequencies",
                SeaState {
                    frequencies: 100_000,
                    ..SeaState::default()
                },
            ),
            (
                "band",
                SeaState {
                    band: [1.2, 3.0],
                    ..SeaState::default()
                },
            ),
        ];
        for (field, s) in cases {
            let e = s.realise(1).unwrap_err().to_string();
            assert!(e.contains(field), "{field}: {e}");
        }
    }
}
