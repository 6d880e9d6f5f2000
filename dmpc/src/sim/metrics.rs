//! The per-trial metrics (MODEL.md §8): the [`TrialResult`] and each agent's
//! [`SolveTimeSummary`] (median, 95th percentile and maximum of its solve times, µs).

use serde::{Deserialize, Serialize};

use super::outcome::Outcome;
use crate::agent::{GiveUp, SolveStats};
use crate::channel::ChannelStats;
use crate::stats::quantile;

/// Percentiles of one agent's solve times.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SolveTimeSummary {
    /// Solves.
    pub count: usize,
    /// Median, µs.
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub median_us: f64,
    /// 95th percentile, µs.
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub p95_us: f64,
    /// Maximum, µs.
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub max_us: f64,
    /// Failed solves.
    pub failures: u64,
    /// Periods commanded from the previous plan after a failure.
    pub fallback_plan: u64,
    /// Periods commanded by the safe action.
    pub fallback_safe: u64,
    /// Mean SQP iterations per solve.
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub mean_sqp_iterations: f64,
    /// Mean interior-point iterations per solve.
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub mean_qp_iterations: f64,
}

impl SolveTimeSummary {
    /// The summary of an agent's solve statistics.
    #[must_use]
    pub fn from_stats(s: &SolveStats) -> Self {
        let mut t: Vec<f64> = s.times_secs.iter().map(|t| t * 1e6).collect();
        t.sort_by(f64::total_cmp);
        let n = t.len().max(1) as f64;
        Self {
            count: t.len(),
            median_us: quantile(&t, 0.5),
            p95_us: quantile(&t, 0.95),
            max_us: t.last().copied().unwrap_or(f64::NAN),
            failures: s.failures,
            fallback_plan: s.fallback_plan,
            fallback_safe: s.fallback_safe,
            mean_sqp_iterations: s.sqp_iterations as f64 / n,
            mean_qp_iterations: s.qp_iterations as f64 / n,
        }
    }
}

/// Every per-trial metric of MODEL.md §8.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    /// Strategy.
    pub strategy: String,
    /// Seed.
    pub seed: u64,
    /// Platform start `[x, y]`, m.
    pub platform_start: [f64; 2],
    /// Wave amplitude `A`, deg/m.
    pub wave_amplitude_deg: f64,
    /// Offset of the wave clock drawn for this trial, s.
    pub wave_offset_secs: f64,
    /// Outcome.
    pub outcome: Outcome,
    /// `true` iff the outcome is a success.
    pub success: bool,
    /// Tilt of the pad at touchdown, deg (NaN without touchdown).
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub touchdown_tilt_deg: f64,
    /// Trial time of touchdown, s (NaN without).
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub touchdown_time_secs: f64,
    /// Contact point, world, m.
    #[serde(with = "crate::serde_nan::array_nan")]
    pub touchdown_world_m: [f64; 3],
    /// Contact point in the pad's frame `[x, y]`, m.
    #[serde(with = "crate::serde_nan::array_nan")]
    pub touchdown_pad_m: [f64; 2],
    /// Vertical speed relative to the pad at contact, m/s (positive downward).
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub touchdown_speed_m_s: f64,
    /// Time at which landing was first allowed, s (NaN if never).
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub landing_allowed_secs: f64,
    /// Descents abandoned.
    pub aborts: u64,
    /// Why the multirotor gave up (outcome `gave-up`), else `null`.
    #[serde(default)]
    pub gave_up: Option<GiveUp>,
    /// Multirotor periods in which the platform's goal was stale (silent or delayed
    /// beyond the limits of [`crate::freshness`]): why a time-out never landed.
    #[serde(default)]
    pub stale_goal_periods: u64,
    /// Average linear kinetic energy of the platform `½ m v²` until the end, J.
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub mean_linear_energy_j: f64,
    /// Average rotational kinetic energy of the pad `½ I (α̇² + β̇²)`, J.
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub mean_rotational_energy_j: f64,
    /// Distance driven by the platform, m.
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub platform_distance_m: f64,
    /// Multirotor solve times.
    pub multirotor_solves: SolveTimeSummary,
    /// Platform solve times.
    pub platform_solves: SolveTimeSummary,
    /// Multirotor → platform messages.
    pub messages_to_platform: ChannelStats,
    /// Platform → multirotor messages.
    pub messages_to_multirotor: ChannelStats,
    /// Messages the inboxes rejected (stale/out of order/outside the arena; distributed,
    /// also the numbers the transports refused: duplicates, replays, beyond the window).
    pub messages_rejected: u64,
    /// Distributed: the agents' received payloads that did not decode (0 in-process).
    #[serde(default)]
    pub messages_malformed: u64,
    /// Distributed: the agents' received messages from unknown sender ids (0 in-process).
    #[serde(default)]
    pub messages_unknown_sender: u64,
    /// `(λ_w, λ_v)` the platform used.
    #[serde(with = "crate::serde_nan::array_nan")]
    pub platform_lambdas: [f64; 2],
    /// `λ_h` of the vessel's heading term at sea (0 without one).
    #[serde(default)]
    pub platform_lambda_h: f64,
    /// Simulated duration, s.
    pub sim_duration_secs: f64,
}

impl TrialResult {
    /// The outcome's reason: [`GiveUp`]'s (`gave-up: 5 aborted descents (last:
    /// stale-goal) at 9.120 s`), or [`Outcome::reason`] with the stale periods of a
    /// time-out.
    #[must_use]
    pub fn reason(&self) -> String {
        match (self.outcome, self.gave_up) {
            (Outcome::GaveUp, Some(g)) => g.to_string(),
            (Outcome::TimedOut, _) if self.stale_goal_periods > 0 => format!(
                "{}; the platform's goal was stale in {} multirotor periods",
                self.outcome.reason(),
                self.stale_goal_periods
            ),
            (o, _) => o.reason().to_owned(),
        }
    }
}
