//! The touchdown guard (MODEL.md §6, steps 5-6): whether the multirotor's last plan,
//! made at `t_p`, meets the deck unsafely within [`GUARD_LOOKAHEAD_SECS`]; a descent it
//! trips aborts ([`crate::agent::AbortReason::UnsafeTouchdown`]).
//!
//! Where the pad's centre will be is known only from the platform's goal `q*`, `a` old and
//! moving at up to `|q̇*|` ([`pad_offset_bound_m`]), so the plan's stage `k` (at
//! `t_k = t_p + k δ_m`, `τ_k = t_k − t` ahead of now) may be
//! `r_k = |p_k − q*| + |q̇*| (a + max(0, τ_k))` off the centre. With the deck's centre at
//! `z_d`, its heave rising at `ż⁺ = max(0, ż)`, the largest predicted tilt `φ̄`, the feet
//! `l_f` below the reference point and the pad's side `s`, the **predicted contact** is the
//! first stage `k ≥ 1` with
//!
//! ```text
//! z_k − l_f ≤ z_d + ż⁺ max(0, τ_k) + min(r_k, ½ s) sin φ̄
//! ```
//!
//! (none, or `τ_k > GUARD_LOOKAHEAD_SECS`: no trip). The contact is unsafe on any of three
//! conditions, checked in this order:
//!
//! 1. **fast or off the pad** ([`GuardTrip::FastOrOff`]): the contact speed, with the pad
//!    tilting at its largest rate `ω_max` under the feet and the heave rising,
//!    `−v_z,k + ω_max r_k + ż⁺ > GUARD_SPEED_FRACTION · v_td`, or `r_k > ¼ s` (half way to
//!    the pad's edge), or either is NaN;
//! 2. **the map's deck too steep** ([`GuardTrip::MapSteep`], with a map): at stage `k` or
//!    `k + 1` the map's bound on the squared tilt at `q*`,
//!    `u_j = f_tilt(q*, t + τ_j) + κ σ_j`, exceeds `φ_lim² = (GUARD_FRICTION_FRACTION ·
//!    atan μ_s)²` or is NaN;
//! 3. **the measured deck too steep** ([`GuardTrip::MeasuredSteep`], at sea): the measured
//!    tilt carried on at its rate, `φ_m + max(0, φ̇_m) max(0, τ_k) > φ_lim`, or NaN.

use crate::config::TouchdownConfig;
use crate::freshness::PeerGoal;
use crate::models::multirotor::NX as MR_NX;
use crate::tilt::TiltMap;

use super::gate::GatePrediction;
use super::solve::Plan;

/// The touchdown guard's share of the touchdown speed limit `v_td`: a descent whose last
/// plan, with the pad's motion at the contact, meets the deck faster than `0.9 v_td`
/// aborts, leaving the rest for what the plan does not model.
pub const GUARD_SPEED_FRACTION: f64 = 0.9;

/// The touchdown guard's share of the friction angle `atan μ_s`: a descent whose last plan
/// meets the deck where the map's bound on the tilt exceeds `0.9 atan μ_s` aborts.
pub const GUARD_FRICTION_FRACTION: f64 = 0.9;

/// How far ahead the touchdown guard looks for the plan's contact, s: the plan made while
/// the goal still descends lands later than it says, and a contact this near can still be
/// braked (from 0.5 m/s at the 7 m/s² of spare thrust, `T_max − g`, in `v²/2a` = 18 mm).
pub const GUARD_LOOKAHEAD_SECS: f64 = 0.3;

/// Why the touchdown guard aborts a descent ([`touchdown_guard`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum GuardTrip {
    /// Faster than the speed margin, or too far off the pad's centre.
    FastOrOff,
    /// The map's bound on the tilt beyond the friction margin.
    MapSteep,
    /// The deck's measured tilt, carried on at its rate to the contact, beyond the
    /// friction margin while the map's bound was not.
    MeasuredSteep,
}

/// What the guard reads of the multirotor and its surroundings.
#[derive(Debug, Clone, Copy)]
pub(super) struct GuardInputs<'a> {
    /// The last plan (its states `x_0..x_N`, made at `t_p`).
    pub(super) plan: &'a Plan,
    /// The plan's step `δ_m`, s.
    pub(super) dt_secs: f64,
    /// `l_f`, the feet below the reference point, m.
    pub(super) feet_offset_m: f64,
    /// `s`, the pad's side, m.
    pub(super) pad_side_m: f64,
    /// `ω_max`, the pad's largest tilt rate, rad/s.
    pub(super) pad_rate_rad_s: f64,
    /// `v_td` and `μ_s`.
    pub(super) touchdown: &'a TouchdownConfig,
    /// `ż`, the deck's heave rate, m/s.
    pub(super) heave_rate_m_s: f64,
    /// `(φ_m, φ̇_m)`, the deck's measured tilt and its rate, rad and rad/s (`None` when not
    /// measured).
    pub(super) measured_tilt: Option<(f64, f64)>,
    /// The tilt map (`None`: no map condition).
    pub(super) map: Option<&'a dyn TiltMap>,
    /// The platform's goal as received (its age `a` and peak speed `|q̇*|`).
    pub(super) peer: &'a PeerGoal,
}

/// How far from the pad's centre a point `p` may be at `ahead` s from `now_secs`, m:
/// the centre is known only as the platform's goal q*, `a` old and moving at up to
/// `|q̇*|` (the largest speed of its goals over the `a` before the newest,
/// [`PeerGoal::peak_goal_speed_m_s`]), so `r = |p − q*| + |q̇*| (a + max(0, ahead))`.
pub(super) fn pad_offset_bound_m(
    peer: &PeerGoal,
    p: [f64; 2],
    q: [f64; 2],
    now_secs: f64,
    ahead: f64,
) -> f64 {
    let age = peer.age_secs(now_secs).unwrap_or(0.0);
    let speed = peer.peak_goal_speed_m_s(age);
    (p[0] - q[0]).hypot(p[1] - q[1]) + speed * (age + ahead.max(0.0))
}

/// The guard's verdict on the plan in `inputs` (see the module's doc), with the gate's
/// `φ̄` and `κ`, the platform's goal `q`, the trial and wave clocks `[t, t_wave]` and the
/// deck's centre `z_d`; `None` is safe.
pub(super) fn touchdown_guard(
    inputs: &GuardInputs<'_>,
    gate: &GatePrediction,
    q: [f64; 2],
    [now_secs, t_wave_secs]: [f64; 2],
    z_d: f64,
) -> Option<GuardTrip> {
    let states = &inputs.plan.states;
    let stages = states.len() / MR_NX;
    let l_f = inputs.feet_offset_m;
    let dt = inputs.dt_secs;
    let rise = gate
        .max_tilt_rad
        .clamp(0.0, std::f64::consts::FRAC_PI_2)
        .sin();
    let heave_rate = inputs.heave_rate_m_s.max(0.0);
    let ahead_of = |k: usize| inputs.plan.t0_secs + dt * k as f64 - now_secs;
    let offset_of = |k: usize| {
        let p = &states[k * MR_NX..k * MR_NX + 2];
        pad_offset_bound_m(inputs.peer, [p[0], p[1]], q, now_secs, ahead_of(k))
    };
    let half_side = 0.5 * inputs.pad_side_m;
    let k = (1..stages).find(|&k| {
        let deck = z_d + heave_rate * ahead_of(k).max(0.0);
        states[k * MR_NX + 2] - l_f <= deck + offset_of(k).min(half_side) * rise
    })?;
    if ahead_of(k) > GUARD_LOOKAHEAD_SECS {
        return None;
    }
    let r = offset_of(k);
    let speed = -states[k * MR_NX + 5] + inputs.pad_rate_rad_s * r + heave_rate;
    let fast = speed.is_nan() || speed > GUARD_SPEED_FRACTION * inputs.touchdown.max_speed_m_s;
    if fast || r.is_nan() || r > 0.5 * half_side {
        tracing::debug!(
            t = now_secs,
            speed,
            r,
            "touchdown guard: too fast or off the pad"
        );
        return Some(GuardTrip::FastOrOff);
    }
    let map = inputs.map?;
    let limit_rad = GUARD_FRICTION_FRACTION * inputs.touchdown.friction.atan();
    let limit = limit_rad.powi(2);
    let map_prices_more = map.prices_more_than_tilt();
    let steep = (k..=(k + 1).min(stages - 1)).any(|j| {
        let t = t_wave_secs + ahead_of(j);
        let tilt_sq = if map_prices_more {
            map.tilt_sq(q, t)
        } else {
            map.eval(q, t).value
        };
        let sd = if gate.kappa > 0.0 {
            map.variance(q, t).value.max(0.0).sqrt()
        } else {
            0.0
        };
        let u = tilt_sq + gate.kappa * sd;
        u.is_nan() || u > limit
    });
    if steep {
        tracing::debug!(t = now_secs, "touchdown guard: too steep");
        return Some(GuardTrip::MapSteep);
    }
    // What the vehicle measures of the deck now, carried on at its rate to the contact.
    let measured_steep = inputs.measured_tilt.is_some_and(|(tilt, rate)| {
        let at_contact = tilt + rate.max(0.0) * ahead_of(k).max(0.0);
        at_contact.is_nan() || at_contact > limit_rad
    });
    if measured_steep {
        tracing::debug!(t = now_secs, "touchdown guard: the measured deck too steep");
    }
    measured_steep.then_some(GuardTrip::MeasuredSteep)
}
