//! The strategies of MODEL.md §7 and the derivation of their default weights λ*.
//!
//! | name | λ_u | λ_w | λ_v | map |
//! | --- | --- | --- | --- | --- |
//! | `cooperative` | 0 | 0 | 0 | — |
//! | `uav-tilt` | λ_u* | 0 | 0 | oracle |
//! | `usv-tilt` | 0 | λ_w* | 0 | oracle |
//! | `proposed` | λ_u* | λ_w* | 0 | oracle |
//! | `gp-mean` | λ_u* | λ_w,gp* | 0 | GP |
//! | `gp-mean-var` | λ_u* | λ_w,gp* | λ_v* | GP |
//!
//! The paper's λ belong to its own unpublished scaling; these are defined by what they
//! must do, from the other weights (see each function).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::landing::BRANCH_SWITCH_M;
use crate::sea::heading::HeadingMap;
use crate::stats::median;
use crate::tilt::TiltMap;

/// A landing strategy (MODEL.md §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// No tilt terms: consensus only.
    Cooperative,
    /// The multirotor times its landing with the oracle map (λ_u only).
    UavTilt,
    /// The platform seeks low tilt with the oracle map (λ_w only).
    UsvTilt,
    /// Both, with the oracle map.
    Proposed,
    /// Both, with the GP's posterior mean.
    GpMean,
    /// Both, with the GP's mean and a variance term on the platform.
    GpMeanVar,
    /// Beyond the paper, at sea: both, with the deck-motion predictor (the
    /// deck's tilt forecast from its recent history, mean and variance).
    Predictor,
}

impl Strategy {
    /// Every strategy, in the order of MODEL.md §7.
    pub const ALL: [Strategy; 7] = [
        Strategy::Cooperative,
        Strategy::UavTilt,
        Strategy::UsvTilt,
        Strategy::Proposed,
        Strategy::GpMean,
        Strategy::GpMeanVar,
        Strategy::Predictor,
    ];

    /// The strategy's name, as in configurations.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Cooperative => "cooperative",
            Strategy::UavTilt => "uav-tilt",
            Strategy::UsvTilt => "usv-tilt",
            Strategy::Proposed => "proposed",
            Strategy::GpMean => "gp-mean",
            Strategy::GpMeanVar => "gp-mean-var",
            Strategy::Predictor => "predictor",
        }
    }

    /// The multirotor times its descent with the map (λ_u > 0).
    #[must_use]
    pub fn multirotor_uses_map(self) -> bool {
        !matches!(self, Strategy::Cooperative | Strategy::UsvTilt)
    }

    /// The platform's goal pays for tilt (λ_w > 0).
    #[must_use]
    pub fn platform_uses_map(self) -> bool {
        !matches!(self, Strategy::Cooperative | Strategy::UavTilt)
    }

    /// The platform's goal pays for the map's variance (λ_v > 0).
    #[must_use]
    pub fn uses_variance(self) -> bool {
        self == Strategy::GpMeanVar
    }

    /// The map is the GP, not the oracle.
    #[must_use]
    pub fn uses_gp(self) -> bool {
        matches!(self, Strategy::GpMean | Strategy::GpMeanVar)
    }

    /// The map is the deck-motion predictor (at sea).
    #[must_use]
    pub fn uses_predictor(self) -> bool {
        self == Strategy::Predictor
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown strategy name.
#[derive(Debug, Clone, thiserror::Error)]
#[error(
    "unknown strategy `{0}` (valid: cooperative, uav-tilt, usv-tilt, proposed, gp-mean, gp-mean-var, predictor)"
)]
pub struct UnknownStrategy(pub String);

impl FromStr for Strategy {
    type Err = UnknownStrategy;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Strategy::ALL
            .into_iter()
            .find(|st| st.name() == s)
            .ok_or_else(|| UnknownStrategy(s.to_owned()))
    }
}

/// `|h'(h_d)|`: at `e = h_d` the landing function is ½ on whichever branch holds `h_d`,
/// so its slope is `¼ / s` with the branch's scale `s` (0.15 above the switch, 0.01 below).
#[must_use]
pub fn landing_slope_at_holding_height(holding_height_m: f64) -> f64 {
    let scale = if holding_height_m >= BRANCH_SWITCH_M {
        0.15
    } else {
        0.01
    };
    0.25 / scale
}

/// λ_u* (MODEL.md §7): the gate opens when the mean squared tilt over the multirotor's
/// horizon falls below `φ_open²`. At the holding height the coupling pulls the goal down
/// with `2 W_z h_d` and the tilt term pushes it up with `λ_u Σ_k μ_k |h'(h_d)|`; they balance
/// at `Σ_k μ_k = N_m φ_open²`:
///
/// ```text
/// λ_u* = 2 W_z h_d / (|h'(h_d)| N_m φ_open²)      [1/rad²]
/// ```
#[must_use]
pub fn lambda_u_star(w_z: f64, holding_height_m: f64, horizon: usize, phi_open_rad: f64) -> f64 {
    2.0 * w_z * holding_height_m
        / (landing_slope_at_holding_height(holding_height_m)
            * horizon as f64
            * phi_open_rad.powi(2))
}

/// `|∇_q Σ_{j<N_w} μ(q, T_w j/N_w)|`.
fn period_sum_slope(map: &dyn TiltMap, q: [f64; 2], n_w: usize) -> f64 {
    let g = map.period_mean(q, n_w).gradient;
    n_w as f64 * g[0].hypot(g[1])
}

/// Points on the edge of the box `[lo, hi]`, `per_side` per side.
fn box_edge(lo: [f64; 2], hi: [f64; 2], per_side: usize) -> Vec<([f64; 2], [f64; 2])> {
    let mut pts = Vec::with_capacity(4 * per_side);
    for i in 0..per_side {
        let s = (i as f64 + 0.5) / per_side as f64;
        let x = lo[0] + s * (hi[0] - lo[0]);
        let y = lo[1] + s * (hi[1] - lo[1]);
        pts.push(([x, lo[1]], [0.0, -1.0]));
        pts.push(([x, hi[1]], [0.0, 1.0]));
        pts.push(([lo[0], y], [-1.0, 0.0]));
        pts.push(([hi[0], y], [1.0, 0.0]));
    }
    pts
}

/// λ_h* for the heading map at sea: turning from the worst heading to the best
/// is worth the vessel holding `ε_hold = 0.1 m` (the "landing possible" hold margin) off
/// its goal at every stage, so the heading term never buys a turn with more station-keeping
/// error than the landing allows:
///
/// ```text
/// (λ_h/N) · N · (f_max − f_min) = Q_s · N · ε_hold²   ⇒   λ_h* = N Q_s ε_hold² / (f_max − f_min)
/// ```
///
/// (`Q_s` the larger position weight; 0 for a heading map flat to 1e-12 rad²).
#[must_use]
pub fn lambda_h_star(map: &HeadingMap, q_s: f64, horizon: usize) -> f64 {
    const EPS_HOLD_M: f64 = 0.1;
    let (lo, hi) = map.range();
    if hi - lo <= 1e-12 || !(hi - lo).is_finite() {
        return 0.0;
    }
    horizon as f64 * q_s * EPS_HOLD_M * EPS_HOLD_M / (hi - lo)
}

/// λ_w* for the oracle (MODEL.md §5.4): at the arena edge the tilt term's slope is 10× the
/// coupling's slope at 1 m of goal disagreement, `2 W_s · 1 m`, wherever on the edge the
/// map is flattest:
///
/// ```text
/// λ_w* = 10 · 2 W_s · 1 m / min_{q ∈ ∂arena} |∇_q Σ_j μ(q, t_j)|     [1/rad²]
/// ```
///
/// (5.1e3 for the harsh wave, whose slope is smallest at `qx = −1.5`). If the map is flat
/// somewhere on the edge the minimum is useless and the median over the edge is taken.
#[must_use]
pub fn lambda_w_star_oracle(map: &dyn TiltMap, arena_half_width: f64, w_s: f64, n_w: usize) -> f64 {
    let a = arena_half_width;
    let slopes: Vec<f64> = box_edge([-a, -a], [a, a], 25)
        .into_iter()
        .map(|(q, _)| period_sum_slope(map, q, n_w))
        .collect();
    let min = slopes.iter().copied().fold(f64::INFINITY, f64::min);
    let median = median(slopes);
    let slope = if min > 1e-3 * median { min } else { median };
    flat_or(slope, 20.0 * w_s)
}

/// `numerator / slope`, or 0 where the map is flat (`slope ≤ 1e-12`): a flat map's tilt
/// term is identically zero, whatever its weight.
fn flat_or(slope: f64, numerator: f64) -> f64 {
    if slope.is_finite() && slope > 1e-12 {
        numerator / slope
    } else {
        0.0
    }
}

/// λ_w,gp* (MODEL.md §7): the slope rule with the median of `|∇_q Σ_j μ|` over a 21×21 grid
/// of the data box (a GP's best point is interior, so its edge slope says nothing):
///
/// ```text
/// λ_w,gp* = 10 · 2 W_s · 1 m / median_{q ∈ box} |∇_q Σ_j μ(q, t_j)|
/// ```
#[must_use]
pub fn lambda_w_star_gp(
    map: &dyn TiltMap,
    lo: [f64; 2],
    hi: [f64; 2],
    w_s: f64,
    n_w: usize,
) -> f64 {
    let n = 21;
    let mut slopes = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            let q = [
                lo[0] + (hi[0] - lo[0]) * i as f64 / (n - 1) as f64,
                lo[1] + (hi[1] - lo[1]) * j as f64 / (n - 1) as f64,
            ];
            slopes.push(period_sum_slope(map, q, n_w));
        }
    }
    flat_or(median(slopes), 20.0 * w_s)
}

/// λ_v* (MODEL.md §7): the smallest `λ_v` at which the map cost `λ_w Σμ + λ_v Σσ²` rises
/// outward everywhere on the data box's edge (where the variance rises outward at all):
///
/// ```text
/// λ_v* = max_{q ∈ ∂box, ∂_n Σσ² > 0} (−λ_w ∂_n Σμ / ∂_n Σσ²)⁺      [1/rad⁴]
/// ```
#[must_use]
pub fn lambda_v_star(
    map: &dyn TiltMap,
    lo: [f64; 2],
    hi: [f64; 2],
    lambda_w: f64,
    n_w: usize,
) -> f64 {
    let mut need: f64 = 0.0;
    for (q, n) in box_edge(lo, hi, 25) {
        let gm = map.period_mean(q, n_w).gradient;
        let gv = map.period_mean_variance(q, n_w).gradient;
        let dm = gm[0] * n[0] + gm[1] * n[1];
        let dv = gv[0] * n[0] + gv[1] * n[1];
        if dv > 1e-12 && dm < 0.0 {
            need = need.max(-lambda_w * dm / dv);
        }
    }
    need
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tilt::WaveModel;

    #[test]
    fn names_round_trip() {
        for s in Strategy::ALL {
            assert_eq!(s.name().parse::<Strategy>().unwrap(), s);
        }
        let e = "bold".parse::<Strategy>().unwrap_err().to_string();
        assert!(e.contains("bold") && e.contains("gp-mean-var"));
    }

    #[test]
    fn lambda_u_balances_coupling_and_gate_at_phi_open() {
        // |h'(0.16)| = 1/0.6; W_z = 1e4, h_d = 0.16, N = 20, φ_open = 8.7°.
        let phi = 8.7f64.to_radians();
        let l = lambda_u_star(1e4, 0.16, 20, phi);
        let expected = 2.0 * 1e4 * 0.16 * 0.6 / (20.0 * phi * phi);
        assert!((l - expected).abs() < 1e-9 * expected);
        // The balance itself: pull = push when Σμ = N φ².
        let push = l * 20.0 * phi * phi / 0.6;
        assert!((push - 2.0 * 1e4 * 0.16).abs() < 1e-6);
    }

    #[test]
    fn lambda_w_for_the_harsh_wave_is_the_specs_value() {
        // min slope at qx = −1.5: Σ_j μ = 5 k² A² (qx + b)², slope 10 k² A² · 2.
        let w = WaveModel::harsh();
        let l = lambda_w_star_oracle(&w, 1.5, 100.0, 10);
        let k2 = (std::f64::consts::PI / 180.0).powi(2);
        let expected = 2000.0 / (10.0 * k2 * 64.0 * 2.0);
        assert!((l - expected).abs() < 1e-6 * expected, "{l} vs {expected}");
        assert!(
            (l - 5.1e3).abs() < 0.05e3,
            "MODEL.md §5.4 quotes 5.1e3: {l}"
        );
    }

    #[test]
    fn lambda_w_gp_rule_on_the_oracle_over_the_exp3_box() {
        // Over qx ∈ [−0.5, 0.5] the slope 10 k² A² (qx + b) has median at qx = 0.
        let w = WaveModel::harsh();
        let l = lambda_w_star_gp(&w, [-0.5, -0.5], [0.5, 0.5], 100.0, 10);
        let k2 = (std::f64::consts::PI / 180.0).powi(2);
        let expected = 2000.0 / (10.0 * k2 * 64.0 * 3.5);
        assert!((l - expected).abs() < 1e-6 * expected, "{l} vs {expected}");
    }
}
