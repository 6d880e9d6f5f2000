//! Tilt maps (MODEL.md §3): the squared tilt `f_w(q, t) = φ_tilt(q, t)²` in rad² over the
//! platform position `q = (qx, qy)` and the wave clock `t`, with its gradient and Hessian
//! in `q`, which the MPCs need. The prescribed wave model of the paper's Experiments 1
//! and 2 is the oracle; a learned GP (MODEL.md §4) or a logged recording plugs in behind the
//! same trait.

use std::f64::consts::PI;

use solver::Scalar;

pub mod gp_map;
pub mod spec;
pub use gp_map::GpMap;
pub use spec::MapSpec;

/// Value, gradient and Hessian in `q` of a map at one `(q, t)`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MapValue {
    /// `f_w`, rad².
    pub value: f64,
    /// `∂f_w/∂q`.
    pub gradient: [f64; 2],
    /// `∂²f_w/∂q²`.
    pub hessian: [[f64; 2]; 2],
}

impl MapValue {
    /// `self + w · other`, term by term.
    #[must_use]
    pub fn add_scaled(mut self, w: f64, other: &MapValue) -> Self {
        self.value += w * other.value;
        for i in 0..2 {
            self.gradient[i] += w * other.gradient[i];
            for j in 0..2 {
                self.hessian[i][j] += w * other.hessian[i][j];
            }
        }
        self
    }

    /// The map's second-order Taylor model about `q0`, evaluated at `q` for any scalar:
    ///
    /// ```text
    /// m(q) = f + ∇fᵀ(q − q0) + ½ (q − q0)ᵀ ∇²f (q − q0)
    /// ```
    ///
    /// At `q0 = re(q)` the model's value, gradient and Hessian are the map's, so a dual
    /// number `q` carries the map's exact first and second derivatives into an OCP written
    /// once for every scalar, although the map itself (a GP) is evaluated in `f64` only.
    pub fn taylor<T: Scalar>(&self, q0: [f64; 2], q: &[T]) -> T {
        let d = [q[0] - q0[0], q[1] - q0[1]];
        let h = &self.hessian;
        let quad = d[0] * d[0] * (0.5 * h[0][0])
            + d[0] * d[1] * (0.5 * (h[0][1] + h[1][0]))
            + d[1] * d[1] * (0.5 * h[1][1]);
        d[0] * self.gradient[0] + d[1] * self.gradient[1] + quad + self.value
    }
}

/// A spatial-temporal tilt map.
pub trait TiltMap: std::fmt::Debug {
    /// `f_w(q, t)` (for a GP its posterior mean `μ`) with its derivatives in `q`;
    /// `t_wave` is the wave's own clock, s.
    fn eval(&self, q: [f64; 2], t_wave: f64) -> MapValue;

    /// The map's latent variance `σ²(q, t)` with its derivatives in `q` (rad⁴); zero for a
    /// map that is known exactly.
    fn variance(&self, q: [f64; 2], t_wave: f64) -> MapValue {
        let _ = (q, t_wave);
        MapValue::default()
    }

    /// The squared tilt alone at `(q, t)`, rad²: [`TiltMap::eval`]'s value for a map of
    /// tilt (the default); a map whose value also prices other motion (a deck at sea, its
    /// heave rate) returns only its tilt part, which sets how high to hold above a tilted
    /// deck.
    fn tilt_sq(&self, q: [f64; 2], t_wave: f64) -> f64 {
        self.eval(q, t_wave).value
    }

    /// Whether [`TiltMap::eval`] prices more than the tilt (then [`TiltMap::tilt_sq`] is
    /// overridden); `false` by default.
    fn prices_more_than_tilt(&self) -> bool {
        false
    }

    /// Temporal period of the map, s (the GP's time input is taken modulo it).
    fn period_secs(&self) -> f64;

    /// The mean over one period sampled at `n` even phases, `(1/n) Σ_{j<n} f_w(q, T_w j/n)`
    /// with its derivatives (the platform's tilt term of MODEL.md §5 is `λ_w N_w` times this).
    fn period_mean(&self, q: [f64; 2], n: usize) -> MapValue {
        period_average(|t| self.eval(q, t), self.period_secs(), n)
    }

    /// The map as an instance file writes it (MODEL.md §10); `None` for a map that cannot be
    /// written (the default).
    fn spec(&self) -> Option<MapSpec> {
        None
    }

    /// How many of the map's own measurements lie within `radius_m` of `q` at a wave
    /// phase inside `t_wave_window = [t_from, t_to]` (s, compared modulo the period);
    /// `None` (the default) for a map that does not learn during the trial: one known
    /// exactly (the oracle) or fixed before it (an offline GP, whose design covers the data
    /// box and was validated when it was trained). The landing gate bounds and counts only
    /// what a learning map knows (`multirotor.gate`).
    fn samples_near(&self, q: [f64; 2], radius_m: f64, t_wave_window: [f64; 2]) -> Option<usize> {
        let _ = (q, radius_m, t_wave_window);
        None
    }

    /// The variance's mean over one period, as [`TiltMap::period_mean`].
    fn period_mean_variance(&self, q: [f64; 2], n: usize) -> MapValue {
        period_average(|t| self.variance(q, t), self.period_secs(), n)
    }
}

fn period_average(f: impl Fn(f64) -> MapValue, period_secs: f64, n: usize) -> MapValue {
    let n = n.max(1);
    let w = 1.0 / n as f64;
    (0..n).fold(MapValue::default(), |acc, j| {
        acc.add_scaled(w, &f(period_secs * j as f64 / n as f64))
    })
}

/// The rms tilt (rad) of `map` at `q` over one period, `√(mean_t f_w)`, the mean clamped
/// at zero (a GP mean can dip below it).
pub fn rms_tilt_over_period(map: &dyn TiltMap, q: [f64; 2], n: usize) -> f64 {
    map.period_mean(q, n).value.max(0.0).sqrt()
}

/// The prescribed wave (paper, Experiments 1 and 2), applied as the pad's pitch in the
/// carrier's frame (`β = 0`), so the tilt magnitude is `|θ|` whatever the heading:
///
/// ```text
/// θ(q, t) = A (qx + b) sin(π (T0 + t + qx))   [deg],   f_w = (π θ / 180)²   [rad²]
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WaveModel {
    /// Amplitude `A`, degrees per metre (2.3 "calm", 8 "harsh").
    pub amplitude_deg: f64,
    /// Offset `b`, m.
    pub offset_m: f64,
    /// Phase `T0`, s.
    pub phase_secs: f64,
}

impl Default for WaveModel {
    /// The harsh sea.
    fn default() -> Self {
        Self::harsh()
    }
}

impl WaveModel {
    /// The calm sea of Experiment 1 (`A = 2.3`).
    #[must_use]
    pub fn calm() -> Self {
        Self {
            amplitude_deg: 2.3,
            offset_m: 3.5,
            phase_secs: 5.0,
        }
    }

    /// The harsh sea of Experiments 2 and 3 (`A = 8`).
    #[must_use]
    pub fn harsh() -> Self {
        Self {
            amplitude_deg: 8.0,
            ..Self::calm()
        }
    }

    /// The pad pitch `θ(q, t)` in degrees.
    #[must_use]
    pub fn pitch_deg(&self, qx: f64, t_wave: f64) -> f64 {
        self.amplitude_deg * (qx + self.offset_m) * (PI * (self.phase_secs + t_wave + qx)).sin()
    }

    /// The pitch's envelope at `q_x`, degrees: `|A (q_x + b)|`, the largest `|θ(q, t)|` over
    /// a period.
    #[must_use]
    pub fn envelope_deg(&self, qx: f64) -> f64 {
        (self.amplitude_deg * (qx + self.offset_m)).abs()
    }

    /// The tilt angle `φ_tilt = |θ|` in radians.
    #[must_use]
    pub fn tilt_rad(&self, qx: f64, t_wave: f64) -> f64 {
        self.pitch_deg(qx, t_wave).abs().to_radians()
    }
}

impl TiltMap for WaveModel {
    /// With `φ = π(T0 + t + qx)`, `θ = A(qx + b) sin φ`, `θ' = A sin φ + A(qx + b)π cos φ`,
    /// `θ'' = 2Aπ cos φ − A(qx + b)π² sin φ` and `k = π/180`:
    /// `f = k²θ²`, `∂f/∂qx = 2k²θθ'`, `∂²f/∂qx² = 2k²(θ'² + θθ'')`; nothing depends on `qy`.
    fn eval(&self, q: [f64; 2], t_wave: f64) -> MapValue {
        let (a, r) = (self.amplitude_deg, q[0] + self.offset_m);
        let phi = PI * (self.phase_secs + t_wave + q[0]);
        let (s, c) = phi.sin_cos();
        let theta = a * r * s;
        let d1 = a * s + a * r * PI * c;
        let d2 = 2.0 * a * PI * c - a * r * PI * PI * s;
        let k2 = (PI / 180.0).powi(2);
        MapValue {
            value: k2 * theta * theta,
            gradient: [2.0 * k2 * theta * d1, 0.0],
            hessian: [[2.0 * k2 * (d1 * d1 + theta * d2), 0.0], [0.0, 0.0]],
        }
    }

    fn period_secs(&self) -> f64 {
        2.0
    }

    fn spec(&self) -> Option<MapSpec> {
        Some(MapSpec::Oracle {
            amplitude_deg: self.amplitude_deg,
            offset_m: self.offset_m,
            phase_secs: self.phase_secs,
            period_secs: self.period_secs(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harsh_wave_values_at_known_points() {
        let w = WaveModel::harsh();
        // qx = 0, t = 0: φ = 5π, sin = 0 → level.
        assert!(w.pitch_deg(0.0, 0.0).abs() < 1e-12);
        // qx = 0, t = 0.5: sin(5.5π) = −1 → θ = −8 · 3.5 = −28°.
        assert!((w.pitch_deg(0.0, 0.5) + 28.0).abs() < 1e-12);
        let v = w.eval([0.0, 0.3], 0.5);
        assert!((v.value - 28f64.to_radians().powi(2)).abs() < 1e-12);
        // The period of θ is 2 s; f_w = θ² repeats every 1 s.
        for t in [0.1, 0.37, 1.2] {
            assert!((w.pitch_deg(0.2, t) - w.pitch_deg(0.2, t + 2.0)).abs() < 1e-9);
            assert!(
                (w.eval([0.2, 0.0], t).value - w.eval([0.2, 0.0], t + 1.0).value).abs() < 1e-12
            );
        }
    }

    #[test]
    fn period_mean_of_the_wave_is_half_the_squared_amplitude() {
        // sin² has period 1 s; any n ≥ 3 even samples over 2 s average it to exactly ½.
        let w = WaveModel::harsh();
        let m = w.period_mean([0.7, 0.0], 10);
        let amp = (8.0_f64 * (0.7 + 3.5)).to_radians();
        assert!((m.value - 0.5 * amp * amp).abs() < 1e-12);
        let rms = rms_tilt_over_period(&w, [0.7, 0.0], 10);
        assert!((rms - amp / 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn taylor_model_carries_exact_derivatives_into_dual_numbers() {
        use num_dual::Dual2_64;
        let v = MapValue {
            value: 0.3,
            gradient: [0.7, -1.1],
            hessian: [[2.0, 0.4], [0.4, -3.0]],
        };
        let q0 = [0.3, -0.2];
        // Along a direction d, the second-order dual gives dᵀ∇f and dᵀ∇²f d.
        for d in [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.6, -2.0]] {
            let q = [
                Dual2_64::from_re(q0[0]) + Dual2_64::new(0.0, d[0], 0.0),
                Dual2_64::from_re(q0[1]) + Dual2_64::new(0.0, d[1], 0.0),
            ];
            let m = v.taylor(q0, &q);
            let slope = v.gradient[0] * d[0] + v.gradient[1] * d[1];
            let curv = d[0] * d[0] * v.hessian[0][0]
                + 2.0 * d[0] * d[1] * v.hessian[0][1]
                + d[1] * d[1] * v.hessian[1][1];
            assert!((m.re - v.value).abs() < 1e-15);
            assert!((m.v1 - slope).abs() < 1e-14, "{} vs {slope}", m.v1);
            assert!((m.v2 - curv).abs() < 1e-13, "{} vs {curv}", m.v2);
        }
        // In f64 away from q0 it is the quadratic itself.
        let at: f64 = v.taylor(q0, &[0.4_f64, -0.1]);
        let expected: f64 = 0.3 + 0.07 - 0.11 + 0.5 * (2.0 * 0.01 + 2.0 * 0.4 * 0.01 - 3.0 * 0.01);
        assert!((at - expected).abs() < 1e-15);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let w = WaveModel::harsh();
        let h = 1e-6;
        for &(qx, t) in &[(0.3, 0.1), (-0.7, 1.3), (1.2, 0.77)] {
            let v = w.eval([qx, 0.4], t);
            let vp = w.eval([qx + h, 0.4], t);
            let vm = w.eval([qx - h, 0.4], t);
            let g = (vp.value - vm.value) / (2.0 * h);
            let hh = (vp.gradient[0] - vm.gradient[0]) / (2.0 * h);
            assert!(
                (g - v.gradient[0]).abs() < 1e-6 * (1.0 + g.abs()),
                "{g} vs {}",
                v.gradient[0]
            );
            assert!(
                (hh - v.hessian[0][0]).abs() < 1e-5 * (1.0 + hh.abs()),
                "{hh} vs {}",
                v.hessian[0][0]
            );
            let vy = w.eval([qx, 0.4 + 0.1], t);
            assert!((vy.value - v.value).abs() < 1e-15, "no dependence on qy");
        }
    }
}
