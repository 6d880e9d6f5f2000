//! The landing gate (MODEL.md §6, step 3; λ_u* of §7): what the tilt map predicts at the
//! landing location `q*` (the platform's goal) over the multirotor's horizon, and whether
//! that is a window to descend in.
//!
//! The threshold is relative to the deck's motion at `q*`,
//!
//! ```text
//! φ_rms,period(q*) = √( max(0, (1/M) Σ_{j<M} f_w(q*, T_w j/M)) )      (M = 40 phases)
//! φ_open          = max(ρ_open φ_rms,period(q*), φ_floor)             (ρ_open = 0.77)
//! ```
//!
//! (an absolute `φ_open` when `multirotor.phi_open_deg` is set; the floor is
//! [`PHI_OPEN_FLOOR_DEG`] or `gate.open_below_deg`, whichever is larger). Over the
//! horizon's stages `t_k = t + k δ_m`, `k = 1..N`, each stage bounds the squared tilt by
//!
//! ```text
//! u_k = μ(q*, t_k) + κ σ(q*, t_k)        ū = max(0, (1/N) Σ_k u_k)
//! ```
//!
//! (`κ = gate.ucb_kappa` on a map that counts its own measurements, else 0; `ū` is
//! `max(0, max_k u_k)` with `gate.statistic = "max"`). The gate is **open** when
//! `√ū ≤ φ_open`; the tilt term's weight is `c_tilt = λ_u N ū` with
//! `λ_u* = 2 W_z h_d / (|h'(h_d)| N φ_open²)` (so `c_tilt` balances the coupling's pull
//! exactly when `ū = φ_open²`). It **can close** when `φ_rms,period(q*) > φ_open` (a still
//! deck or a node line never closes it). The largest tilt over the horizon,
//! `φ̄ = √max(0, max_k (f_tilt(q*, t_k) + κ σ_k))`, sets the holding altitude
//! ([`crate::landing::holding_altitude_m`]); a non-finite query gives `φ̄ = π/2`, `ū = 0` and
//! no evidence.

use crate::config::{GateStatistic, MultirotorConfig};
use crate::strategy;
use crate::tilt::{TiltMap, rms_tilt_over_period};

/// Phases sampled per period to compute the rms tilt at the landing location.
const RMS_PHASES: usize = 40;

/// The smallest gate threshold φ_open, deg: half the pad's 0.5° quantum. A tilt finer than
/// that cannot be timed, and on a still deck the relative φ_open (`ρ_open · 0`) would be 0
/// and λ_u* infinite (docs/DECISIONS.md, "A still deck").
pub const PHI_OPEN_FLOOR_DEG: f64 = 0.25;

/// The gate's view of the map over one horizon ([`predict`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct GatePrediction {
    /// `φ_open`, rad (0 without a map).
    pub(super) phi_open_rad: f64,
    /// The gate can close at the landing location.
    pub(super) can_close: bool,
    /// `ū`, the horizon's mean upper confidence bound of `f_w`, rad².
    pub(super) mean_ucb: f64,
    /// `φ̄ = √max(0, max_k (f_tilt(q*, t_k) + κ σ_k))`, the largest tilt the map predicts
    /// over the horizon, rad (π/2 when a query failed: the worst the deck can be).
    pub(super) max_tilt_rad: f64,
    /// `λ_u`, 1/rad²: `multirotor.lambda_u`, or `λ_u*` at this `φ_open`.
    pub(super) lambda_u: f64,
    /// The map has the evidence to land (always, for a map whose evidence is not counted).
    pub(super) evidence: bool,
    /// `κ` of the bound `μ + κ σ` (0 on a map whose evidence is not counted).
    pub(super) kappa: f64,
}

impl Default for GatePrediction {
    /// No map: no gate.
    fn default() -> Self {
        Self {
            phi_open_rad: 0.0,
            can_close: false,
            mean_ucb: 0.0,
            max_tilt_rad: 0.0,
            lambda_u: 0.0,
            evidence: true,
            kappa: 0.0,
        }
    }
}

/// `(φ_open, φ_rms,period)` at the landing location `q*`, rad: the configured or
/// relative threshold `ρ_open φ_rms,period(q*)`, at least [`PHI_OPEN_FLOOR_DEG`] and
/// `gate.open_below_deg`.
fn phi_open(cfg: &MultirotorConfig, map: &dyn TiltMap, q: [f64; 2]) -> (f64, f64) {
    let rms = rms_tilt_over_period(map, q, RMS_PHASES);
    let phi = match cfg.phi_open_deg {
        Some(deg) => deg.to_radians(),
        None => cfg.rho_open * rms,
    };
    let floor = cfg
        .gate
        .open_below_deg
        .unwrap_or(PHI_OPEN_FLOOR_DEG)
        .max(PHI_OPEN_FLOOR_DEG);
    (phi.max(floor.to_radians()), rms)
}

/// The gate's view of the map at the landing location `q*` over the horizon (MODEL.md §6;
/// docs/DECISIONS.md, "Landing gate under map uncertainty"). On a map that learns
/// online (one that counts its own measurements, [`TiltMap::samples_near`]) each stage
/// takes the upper confidence bound of the squared tilt, `u_k = μ_k + κ σ_k` (rad²,
/// `σ_k` the latent standard deviation); on any other map `u_k = μ_k`. Their mean
/// `ū = max(0, (1/N) Σ_k u_k)` times the gate: it is open when `√ū ≤ φ_open`, and the
/// tilt term's weight is `c_tilt = λ_u N ū`. The online map also needs the evidence to
/// land: at least `n_min` measurements within `r` of `q*` at the horizon's wave phases
/// `[t + δ_m, t + N δ_m]`.
pub(super) fn predict(
    cfg: &MultirotorConfig,
    map: &dyn TiltMap,
    q: [f64; 2],
    t_wave_secs: f64,
) -> GatePrediction {
    let gate = &cfg.gate;
    let (n, dt) = (cfg.mpc.horizon, cfg.mpc.dt_secs);
    let (phi_open_rad, period_rms) = phi_open(cfg, map, q);
    let window = [t_wave_secs + dt, t_wave_secs + dt * n as f64];
    let counted = map.samples_near(q, gate.sample_radius_m, window);
    let kappa = if counted.is_some() {
        gate.ucb_kappa
    } else {
        0.0
    };
    let (mut sum_ucb, mut max_ucb, mut max_tilt_ucb) = (0.0_f64, 0.0_f64, 0.0_f64);
    // A map of tilt alone answers `tilt_sq` with its value: no second query.
    let map_prices_more = map.prices_more_than_tilt();
    for k in 1..=n {
        let t = t_wave_secs + dt * k as f64;
        let sd = if kappa > 0.0 {
            map.variance(q, t).value.max(0.0).sqrt()
        } else {
            0.0
        };
        let value = map.eval(q, t).value;
        let u = value + kappa * sd;
        sum_ucb += u;
        // NaN propagates into the sum (checked below), not into the maxima.
        max_ucb = max_ucb.max(u);
        let tilt_sq = if map_prices_more {
            map.tilt_sq(q, t)
        } else {
            value
        };
        max_tilt_ucb = max_tilt_ucb.max(tilt_sq + kappa * sd);
    }
    // A failed query (non-finite) is no evidence: no latch, and a descent aborts.
    let evidence = sum_ucb.is_finite() && counted.is_none_or(|count| count >= gate.min_samples);
    GatePrediction {
        phi_open_rad,
        // The deck's rms tilt over a whole period at q* is above φ_open: the gate can
        // close (it is not a still deck, or a node line).
        can_close: period_rms > phi_open_rad,
        mean_ucb: if !sum_ucb.is_finite() {
            0.0
        } else if gate.statistic == GateStatistic::Max {
            max_ucb.max(0.0)
        } else {
            (sum_ucb / n as f64).max(0.0)
        },
        max_tilt_rad: if sum_ucb.is_finite() {
            max_tilt_ucb.sqrt().min(std::f64::consts::FRAC_PI_2)
        } else {
            std::f64::consts::FRAC_PI_2
        },
        lambda_u: cfg.lambda_u.unwrap_or_else(|| {
            strategy::lambda_u_star(cfg.weights.w[2], cfg.holding_height_m, n, phi_open_rad)
        }),
        evidence,
        kappa,
    }
}
