//! The kinematic simulator (MODEL.md §8): both vehicles and the pad on a fixed step, each MPC
//! at its own rate with its command held in between (zero-order hold), pose feedback at
//! 240 Hz with noise, the goal messages through seeded [`SimChannel`]s, touchdown on the
//! tilted pad plane, and the per-trial metrics.
//!
//! **Stepping.** Every `Δt = 1 ms` the multirotor `ẋ_m = f_m(x_m, u_m)`, the carrier
//! `q̇ = f_s(q, u_s)` and the pad (its servos tracking the wave's `[α, β](q, t)`) advance by
//! one RK4 step; the multirotor's MPC runs every `δ_m = 0.02 s` and the platform's every
//! `δ_s = 0.1 s`, each on the feedback it last received, and the goal each sends reaches the
//! other through its channel (latency, jitter, drops, outages).
//!
//! **Touchdown.** The pad is the plane through its centre `c` with normal `n = R e_z`,
//! `R = R_z(ψ) R_y(α) R_x(β)`: its height under the point `(x, y)` is
//! `z_pad(x, y) = c_z − (n_x (x − c_x) + n_y (y − c_y)) / n_z`. Touchdown is the first step at
//! which the feet, `l_f` below the vehicle's reference point, reach that height inside the
//! footprint `|d_x|, |d_y| ≤ s/2` (`d` the contact's offset from the centre in the pad's
//! frame); feet below the deck outside it are a *missed pad*. With the vertical speed
//! relative to the pad `v_rel = ż_pad − v_z` (positive downward) and the pad's tilt
//! `φ = acos(cos α cos β)` ([`classify_touchdown`]):
//!
//! ```text
//! v_rel > v_td (0.5 m/s)         → too fast
//! tan φ > μ_s (0.30)             → too steep
//! otherwise                      → success
//! ```
//!
//! No touchdown by `t_max` (30 s) is a time-out. Under the realism model's contact a
//! success must also sit out the settle on the moving deck (`slipped`, `tipped over`,
//! `thrown off` otherwise).
//!
//! **Metrics.** Besides the touchdown's tilt, time and place, the trial reports the
//! platform's mean linear kinetic energy `(1/T) ∫ ½ m v² dt` and the pad's mean rotational
//! kinetic energy `(1/T) ∫ ½ I (α̇² + β̇²) dt` over the trial's duration `T`, each agent's
//! solve-time statistics and the messages sent and dropped.

use std::collections::VecDeque;
use std::rc::Rc;

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::agent::{
    AbortReason, CommandSource, GiveUp, LandingPhase, MultirotorAgent, PlatformAgent,
    PlatformDecision, SolveStats,
};
use crate::channel::{AgentKind, Channel, ChannelStats, GoalMessage, SimChannel, standard_normal};
use crate::config::{CarrierKind, TrialConfig};
use crate::instance::{InstanceSource, OcpInstance};
use crate::models::multirotor::NX as MR_NX;
use crate::models::{PadPlane, ServoPad, TiltingPad};
use crate::realism::{Actuation, MocapLink, ServoLink};
use crate::sea::deck::RaoCache;
use crate::sea::heading::{HEADING_MAP_ORDER, HeadingMap};
use crate::sea::maps::{DeckForecastMap, DeckOracle, LiveDeckMap};
use crate::sea::{Deck, DeckMotion, SeaConfig, VesselPose};
use crate::stats::quantile;
use crate::tilt::{GpMap, TiltMap, WaveModel};
use crate::wire::{Pose, Vehicle, quaternion_from_rpy, roll_pitch_yaw_of};

/// Why a trial could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// A strategy that needs a sea (`[sea]`) was asked for without one.
    #[error("strategy `{0}` needs a deck at sea (a `[sea]` table)")]
    NeedsSea(&'static str),
    /// A GP strategy was asked for without a GP map.
    #[error("strategy `{0}` needs a GP map (a model file, or one trained with train-gp)")]
    MissingGp(&'static str),
    /// The GP map could not be built.
    #[error("GP map")]
    Gp(#[from] gp::GpError),
    /// The sea's deck could not be built (a bad record file).
    #[error("sea")]
    Sea(#[from] crate::sea::SeaError),
    /// An agent's solver could not be set up.
    #[error("{agent} MPC set-up")]
    Solver {
        /// Which agent.
        agent: &'static str,
        /// The solver's error.
        source: solver::SolveError,
    },
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// On the pad, slow enough, flat enough.
    Success,
    /// The feet went below the deck outside the pad's footprint.
    MissedPad,
    /// On the pad, but the vertical speed relative to the pad was above the limit.
    TooFast,
    /// On the pad, but `tan φ_tilt > μ_s`: the vehicle would slide.
    TooSteep,
    /// No touchdown by the time limit.
    TimedOut,
    /// The multirotor gave up after `multirotor.max_aborted_descents` aborted descents
    /// (the trial ends there; [`TrialResult::gave_up`] says why).
    GaveUp,
    /// On the moving deck, it slid while settling: the friction cone `|f_t| ≤ μ_s f_n`
    /// was left (realism `contact`).
    Slipped,
    /// On the moving deck, it tipped over while settling: the contact force left the
    /// footprint (realism `contact`).
    TippedOver,
    /// On the moving deck, the deck fell away faster than gravity while settling
    /// (`f_n ≤ 0`, realism `contact`).
    ThrownOff,
}

impl Outcome {
    /// `true` for [`Outcome::Success`].
    #[must_use]
    pub fn is_success(self) -> bool {
        self == Outcome::Success
    }

    /// A short human-readable reason.
    #[must_use]
    pub fn reason(self) -> &'static str {
        match self {
            Outcome::Success => "landed on the pad",
            Outcome::MissedPad => "feet below the deck outside the pad",
            Outcome::TooFast => "touchdown faster than the limit",
            Outcome::TooSteep => "pad tilted beyond the friction limit",
            Outcome::TimedOut => "no touchdown before the time limit",
            Outcome::GaveUp => "gave up after the bound on aborted descents",
            Outcome::Slipped => "slid on the moving deck while settling",
            Outcome::TippedOver => "tipped over on the moving deck while settling",
            Outcome::ThrownOff => "thrown off the moving deck while settling",
        }
    }
}

/// The outcome of a touchdown on the pad (MODEL.md §8): [`Outcome::TooFast`] if the vertical
/// speed relative to the pad `speed_m_s` (positive downward) exceeds the limit,
/// [`Outcome::TooSteep`] if `tan φ_tilt > μ_s` for the tilt `tilt_rad`, else
/// [`Outcome::Success`].
#[must_use]
pub fn classify_touchdown(
    touchdown: &crate::config::TouchdownConfig,
    speed_m_s: f64,
    tilt_rad: f64,
) -> Outcome {
    if speed_m_s > touchdown.max_speed_m_s {
        Outcome::TooFast
    } else if tilt_rad.tan() > touchdown.friction {
        Outcome::TooSteep
    } else {
        Outcome::Success
    }
}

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

/// A snapshot of the world, for recordings and time-series plots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Trial time, s.
    pub t_secs: f64,
    /// Multirotor state `[p, v, φ, θ]`.
    pub multirotor: [f64; MR_NX],
    /// Platform `[px, py, ψ]`.
    pub platform: [f64; 3],
    /// Pad `[α, β]`, rad.
    pub pad: [f64; 2],
    /// Tilt `φ_tilt`, deg.
    pub tilt_deg: f64,
    /// Feet height above the pad surface below them, m.
    pub height_above_deck_m: f64,
    /// Multirotor goal.
    pub multirotor_goal: [f64; 3],
    /// Platform goal.
    pub platform_goal: [f64; 2],
    /// Landing phase.
    pub phase: LandingPhase,
    /// The deck's heave at the pad, m (0 off the sea).
    #[serde(default)]
    pub deck_heave_m: f64,
}

/// Events of a trial as it runs (a recorder, a plot, a test).
pub trait TrialObserver {
    /// Called every `sample_period` of simulated time and at the end.
    fn sample(&mut self, sample: &Sample) {
        let _ = sample;
    }
    /// After each multirotor solve: predicted positions, solve time, source.
    fn multirotor_solve(
        &mut self,
        t_secs: f64,
        predicted: &[[f64; 3]],
        solve_us: f64,
        source: CommandSource,
    ) {
        let _ = (t_secs, predicted, solve_us, source);
    }
    /// After each platform solve.
    fn platform_solve(
        &mut self,
        t_secs: f64,
        predicted: &[[f64; 2]],
        solve_us: f64,
        source: CommandSource,
    ) {
        let _ = (t_secs, predicted, solve_us, source);
    }
    /// A descent was abandoned.
    fn abort(&mut self, t_secs: f64, reason: AbortReason) {
        let _ = (t_secs, reason);
    }
    /// Asked before each solve of `agent` at trial time `t_secs`: `true` records that
    /// solve's OCP as an instance file (MODEL.md §10), handed to [`Self::instance`].
    fn wants_instance(&mut self, agent: AgentKind, t_secs: f64) -> bool {
        let _ = (agent, t_secs);
        false
    }
    /// The OCP of a solve that [`Self::wants_instance`] asked for, exactly as it was
    /// solved (its initial guess is the solver's warm start).
    fn instance(&mut self, instance: OcpInstance) {
        let _ = instance;
    }
}

/// An observer that does nothing.
#[derive(Debug, Default)]
pub struct NoObserver;
impl TrialObserver for NoObserver {}

/// Keeps every sample (for plots and tests).
#[derive(Debug, Default)]
pub struct Trace {
    /// Samples in time order.
    pub samples: Vec<Sample>,
}
impl TrialObserver for Trace {
    fn sample(&mut self, sample: &Sample) {
        self.samples.push(sample.clone());
    }
}

/// Passes every event on to `inner` and keeps the samples too (a recording and a trace of
/// the same trial).
pub struct Traced<'a> {
    /// The observer every event goes to.
    pub inner: &'a mut dyn TrialObserver,
    /// The samples, in time order.
    pub trace: Trace,
}

impl std::fmt::Debug for Traced<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Traced")
            .field("samples", &self.trace.samples.len())
            .finish_non_exhaustive()
    }
}

impl<'a> Traced<'a> {
    /// `inner`, traced.
    pub fn new(inner: &'a mut dyn TrialObserver) -> Self {
        Self {
            inner,
            trace: Trace::default(),
        }
    }
}

impl TrialObserver for Traced<'_> {
    fn sample(&mut self, sample: &Sample) {
        self.trace.sample(sample);
        self.inner.sample(sample);
    }
    fn multirotor_solve(
        &mut self,
        t_secs: f64,
        predicted: &[[f64; 3]],
        solve_us: f64,
        source: CommandSource,
    ) {
        self.inner
            .multirotor_solve(t_secs, predicted, solve_us, source);
    }
    fn platform_solve(
        &mut self,
        t_secs: f64,
        predicted: &[[f64; 2]],
        solve_us: f64,
        source: CommandSource,
    ) {
        self.inner
            .platform_solve(t_secs, predicted, solve_us, source);
    }
    fn abort(&mut self, t_secs: f64, reason: AbortReason) {
        self.inner.abort(t_secs, reason);
    }
    fn wants_instance(&mut self, agent: AgentKind, t_secs: f64) -> bool {
        self.inner.wants_instance(agent, t_secs)
    }
    fn instance(&mut self, instance: OcpInstance) {
        self.inner.instance(instance);
    }
}

/// The deck motion a trial at sea met, as a deck record (`time_s, roll, pitch, heave`):
/// what the moving vessel's deck did at the pad, to play on the real pad
/// (`pad wave --record FILE --from H`) or to replay in simulation (`[sea] record = FILE`,
/// `record_start_secs = H`, with `wave.random_phase = false` and no phase offset, so the
/// record's clock is the trial's).
///
/// Its rows are the `H = sea.history_secs` before the trial, the vessel at rest at its
/// start as the learned maps saw it, every `1/SAMPLE_RATE_HZ` s (the trace's own rate),
/// and then the trace's samples (the pad's `[α, β]` is the deck's `[pitch, roll]`, and its
/// heave); the time column is 0 at the history's start, so the trial starts `H` s into
/// it. Between rows a replay interpolates linearly. `None` off the sea.
///
/// # Errors
/// [`SimError::Sea`] if the deck cannot be built or the rows do not make a record (too
/// many, or a sample that is not finite).
pub fn deck_record_of_trial(
    config: &TrialConfig,
    samples: &[Sample],
) -> Result<Option<crate::sea::DeckRecord>, SimError> {
    let Some(sea) = &config.sea else {
        return Ok(None);
    };
    let seeds = TrialSeeds::of(config);
    let deck = Deck::build(sea, seeds.sea)?;
    let at_start = VesselPose::at_rest(config.platform.start);
    let h = sea.history_secs;
    let dt = 1.0 / SAMPLE_RATE_HZ;
    let rows_before = (h / dt).round() as usize;
    let rows = rows_before + samples.len();
    if rows > crate::sea::record::MAX_ROWS {
        return Err(crate::sea::SeaError::Invalid(format!(
            "deck record of the trial: {rows} rows, more than {}",
            crate::sea::record::MAX_ROWS
        ))
        .into());
    }
    let mut cols: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(rows));
    let mut push = |t: f64, roll: f64, pitch: f64, heave: f64| {
        // The trace's last sample may repeat the time of the one before it.
        if cols[0].last().is_none_or(|&last| t > last) {
            for (c, v) in cols.iter_mut().zip([t, roll, pitch, heave]) {
                c.push(v);
            }
        }
    };
    let mut cache = RaoCache::default();
    let t0_wave = seeds.wave_offset_secs;
    for k in 0..rows_before {
        let t = k as f64 * dt;
        let m = deck.motion_cached(&mut cache, &at_start, t0_wave - h + t);
        push(t, m.roll_rad, m.pitch_rad, m.heave_m);
    }
    for s in samples {
        push(h + s.t_secs, s.pad[1], s.pad[0], s.deck_heave_m);
    }
    let [t, roll, pitch, heave] = cols;
    Ok(Some(crate::sea::DeckRecord::new(t, roll, pitch, heave)?))
}

/// The tilt map the agents use for a trial.
#[derive(Debug, Clone)]
pub enum MapChoice {
    /// The oracle: the wave model itself.
    Oracle,
    /// A GP (online learning per the configuration).
    Gp(Box<gp::GaussianProcess>),
}

/// The GP the online map starts from: the prior's hyperparameters (learned beforehand)
/// conditioned on its first `n` training points only. The λ* and the goal box still come
/// from the prior, so the weights do not depend on how little the map knows yet.
///
/// # Errors
/// [`gp::GpError`] if the GP cannot be rebuilt.
pub fn online_start(
    prior: &gp::GaussianProcess,
    n: usize,
) -> Result<gp::GaussianProcess, gp::GpError> {
    let n = n.clamp(1, prior.len());
    let d = prior.input_dim();
    let data = gp::Dataset::from_flat(
        d,
        prior.inputs()[..n * d].to_vec(),
        prior.targets()[..n].to_vec(),
    )?;
    gp::GaussianProcess::builder(prior.kernel().clone(), data)
        .noise_variance(prior.noise_variance())
        .prior_mean(prior.prior_mean())
        .input_period(prior.input_period())
        .build()
}

/// Samples per second handed to the observer.
const SAMPLE_RATE_HZ: f64 = 50.0;

#[derive(Debug)]
struct Noise {
    rng: ChaCha8Rng,
}

impl Noise {
    fn normal(&mut self, sd: f64) -> f64 {
        if sd == 0.0 {
            0.0
        } else {
            sd * standard_normal(&mut self.rng)
        }
    }
}

/// The two agents of a trial, on the map of its strategy.
#[derive(Debug)]
pub struct Agents {
    /// The multirotor agent.
    pub multirotor: MultirotorAgent,
    /// The platform agent.
    pub platform: PlatformAgent,
    /// The GP map both use, when the strategy uses one (online learning updates it).
    pub gp_map: Option<Rc<GpMap>>,
    /// At sea, the map the world keeps up to date (the oracle's pose, the forecast's
    /// measurements).
    pub live_deck: Option<LiveDeckMap>,
}

/// Builds both agents of `config` on the map its strategy asks for: the oracle (the wave
/// model itself) or the GP of `map_choice` (online: started from the prior's first
/// points, with the prior setting the weights and the goal box). The simulator and the
/// hardware loop (`dmpc-cli run --hw`) both start here.
///
/// # Errors
/// A GP strategy without a GP, a GP that cannot be built, or a solver set-up error.
pub fn build_agents(config: &TrialConfig, map_choice: &MapChoice) -> Result<Agents, SimError> {
    let strategy = config.strategy;
    let wave: WaveModel = config.wave.model;
    // The map both agents use (and, online, the prior that sets the weights and the box).
    let mut gp_map: Option<Rc<GpMap>> = None;
    let mut weights_map: Option<Rc<dyn TiltMap>> = None;
    let mut data_box = None;
    let mut live = None;
    let mut heave_envelope_m = 0.0;
    let mut heading = None;
    let map: Rc<dyn TiltMap> = if let Some(sea) = &config.sea {
        let m = sea_map(config, sea)?;
        data_box = m.data_box;
        live = m.live;
        heave_envelope_m = m.heave_envelope_m;
        heading = m.heading;
        m.map
    } else if strategy.uses_predictor() {
        return Err(SimError::NeedsSea(strategy.name()));
    } else if strategy.uses_gp() {
        let MapChoice::Gp(gp) = map_choice else {
            return Err(SimError::MissingGp(strategy.name()));
        };
        let prior = GpMap::new(gp.as_ref().clone())?;
        data_box = Some(prior.data_box());
        let m = if config.gp.online {
            weights_map = Some(Rc::new(prior));
            Rc::new(GpMap::online(
                online_start(gp, config.gp.initial_samples)?,
                config.gp.window,
            )?)
        } else {
            Rc::new(prior)
        };
        gp_map = Some(Rc::clone(&m));
        m
    } else {
        Rc::new(wave)
    };

    let pc = &config.platform;
    let mc = &config.multirotor;
    let z_d = pc.deck_height_m;
    let arena = pc.arena_half_width_m();
    let side = config.pad.side_m;
    let mut multirotor =
        MultirotorAgent::new(mc, strategy, z_d, side, arena, Some(Rc::clone(&map))).map_err(
            |source| SimError::Solver {
                agent: "multirotor",
                source,
            },
        )?;
    multirotor.set_touchdown_limits(&config.touchdown, &config.pad);
    let platform = PlatformAgent::new(
        pc,
        strategy,
        mc.freshness_limits(),
        Some(Rc::clone(&map)),
        weights_map,
        data_box,
    )
    .map_err(|source| SimError::Solver {
        agent: "platform",
        source,
    })?;
    let mut platform = platform;
    if heave_envelope_m > 0.0 {
        // The multirotor's goal follows the heaving deck below its nominal height.
        platform.set_min_goal_altitude_m(z_d - heave_envelope_m);
    }
    // The platform's spatial job at sea: how the vessel lies to the waves.
    if let Some(h) = heading {
        let q_s = pc.usv.weights.q[0].max(pc.usv.weights.q[1]);
        let lambda_h = pc
            .lambda_h
            .unwrap_or_else(|| crate::strategy::lambda_h_star(&h, q_s, pc.mpc.horizon));
        if lambda_h > 0.0 {
            platform.set_heading_map(Rc::new(h), lambda_h);
        }
    }
    Ok(Agents {
        multirotor,
        platform,
        gp_map,
        live_deck: live,
    })
}

/// The map of a trial at sea and what keeps it live.
struct SeaMap {
    map: Rc<dyn TiltMap>,
    live: Option<LiveDeckMap>,
    data_box: Option<([f64; 2], [f64; 2])>,
    /// The deck's heave envelope at the start ([`Deck::heave_envelope_m`]), m.
    heave_envelope_m: f64,
    /// The deck's quiescence against the heading at the start, where the platform uses it
    /// (on the vessel, for a strategy whose platform uses a map and not the paper's GP;
    /// never for a record).
    heading: Option<HeadingMap>,
}

/// The sea's map for the strategy at sea: the deck oracle (`uav-tilt`, `usv-tilt`,
/// `proposed`, and the unused map of `cooperative`), the paper's periodic GP learned from
/// the deck's tilt over the `history_secs` before the trial (`gp-mean`, `gp-mean-var`), or
/// the deck-motion predictor started from that history (`predictor`). All see the deck
/// the world plays (the same seed); the learned two only through noisy measurements.
fn sea_map(config: &TrialConfig, sea: &SeaConfig) -> Result<SeaMap, SimError> {
    let seeds = TrialSeeds::of(config);
    let deck = Deck::build(sea, seeds.sea)?;
    let x0 = config.platform.start;
    let at_start = VesselPose::at_rest(x0);
    let heave_envelope_m = deck.heave_envelope_m(&at_start);
    let strategy = config.strategy;
    // The platform's spatial job at sea, on the vessel, for the strategies whose platform
    // uses a map (the paper's GP strategies keep the paper's map alone).
    let heading = if config.platform.carrier == CarrierKind::Usv
        && strategy.platform_uses_map()
        && !strategy.uses_gp()
    {
        HeadingMap::fit(
            &deck,
            at_start.position_m,
            sea.heave_rate_weight,
            HEADING_MAP_ORDER,
        )?
    } else {
        None
    };
    let t0_wave = seeds.wave_offset_secs;
    let period = sea.state.peak_period_secs;
    let noise_deg = config.sensing.tilt_noise_deg;
    if strategy.uses_gp() {
        let plan = crate::learn::SamplingPlan::default();
        let data = crate::sea::maps::sample_deck(
            &deck,
            plan.n,
            plan.q_lo,
            plan.q_hi,
            x0[2],
            [t0_wave - sea.history_secs, t0_wave],
            noise_deg,
            seeds.sea ^ 0x0067_7000,
        )?;
        let fit = crate::learn::fit_tilt_gp(data, period, 2, seeds.sea, &mut |_| {})?;
        let map = GpMap::new(fit.gp)?;
        let data_box = Some(map.data_box());
        return Ok(SeaMap {
            map: Rc::new(map),
            live: None,
            data_box,
            heave_envelope_m,
            heading,
        });
    }
    if strategy.uses_predictor() {
        let forecast = Rc::new(DeckForecastMap::new(
            &sea.predictor,
            sea.heave_rate_weight,
            period,
        )?);
        let mut rng = ChaCha8Rng::seed_from_u64(seeds.sea ^ 0x0f0e_ca57);
        let dt = sea.predictor.dt_secs();
        let n = (sea.predictor.window_secs / dt).ceil() as usize + 1;
        let angle_sd = noise_deg.to_radians();
        let mut rao_cache = RaoCache::default();
        for j in (1..=n).rev() {
            let t = t0_wave - dt * j as f64;
            let m = deck.motion_cached(&mut rao_cache, &at_start, t);
            forecast.observe(
                t,
                [
                    m.roll_rad + angle_sd * standard_normal(&mut rng),
                    m.pitch_rad + angle_sd * standard_normal(&mut rng),
                    m.heave_m + sea.heave_noise_m * standard_normal(&mut rng),
                    m.heave_rate_m_s + sea.heave_rate_noise_m_s * standard_normal(&mut rng),
                ],
            );
        }
        return Ok(SeaMap {
            map: Rc::clone(&forecast) as Rc<dyn TiltMap>,
            live: Some(LiveDeckMap::Forecast(forecast)),
            data_box: None,
            heave_envelope_m,
            heading,
        });
    }
    let oracle = Rc::new(DeckOracle::new(
        deck,
        at_start,
        sea.heave_rate_weight,
        period,
    ));
    Ok(SeaMap {
        map: Rc::clone(&oracle) as Rc<dyn TiltMap>,
        live: Some(LiveDeckMap::Oracle(oracle)),
        data_box: None,
        heave_envelope_m,
        heading,
    })
}

/// How long before the trial's start the strategy's map reads the deck, s: the paper's
/// periodic GP learns from the `sea.history_secs` before it, the predictor starts from
/// `⌈W/Δ⌉ + 1` samples `Δ` apart (its window `W`), the other maps read none.
fn history_read_secs(config: &TrialConfig, sea: &SeaConfig) -> f64 {
    if config.strategy.uses_gp() {
        sea.history_secs
    } else if config.strategy.uses_predictor() {
        let dt = sea.predictor.dt_secs();
        dt * ((sea.predictor.window_secs / dt).ceil() + 1.0)
    } else {
        0.0
    }
}

/// A deck record must hold every instant the trial reads: record time (from its first
/// row) `s + o − H` to `s + o + T`, with `s = sea.record_start_secs`, `o` the wave clock's
/// offset, `H` the history the strategy's map reads ([`history_read_secs`]) and `T =
/// time_limit_secs`. A record that ran out would hold its end row for the rest of the
/// trial (a still deck nobody recorded), so a short record is refused before the trial
/// starts, with the numbers that would make it fit.
///
/// # Errors
/// [`crate::sea::SeaError::Invalid`] naming `sea.record` and the window.
fn check_record_covers(
    config: &TrialConfig,
    sea: &SeaConfig,
    deck: &Deck,
    offset_secs: f64,
) -> Result<(), crate::sea::SeaError> {
    let Deck::Record { record, .. } = deck else {
        return Ok(());
    };
    let [first, last] = record.span_secs();
    let length = last - first;
    let path = sea
        .record
        .as_ref()
        .map_or_else(String::new, |p| format!(" {}", p.display()));
    let s = sea.record_start_secs;
    let t = config.time_limit_secs;
    let begin = s + offset_secs;
    let history = history_read_secs(config, sea);
    // A thousandth of the simulator's step: the sum's rounding, not a real shortfall.
    let tol = 1e-3 * config.sim_dt_secs;
    if begin >= length {
        return Err(crate::sea::SeaError::Invalid(format!(
            "sea.record{path}: the trial starts {begin:.3} s after its first row (sea.record_start_secs {s} + the wave clock's offset {offset_secs:.3} s), at or after its end: the record is {length:.3} s long ({} rows)",
            record.len()
        )));
    }
    if begin - history < -tol {
        return Err(crate::sea::SeaError::Invalid(format!(
            "sea.record{path}: strategy {} reads the {history:.3} s of deck before the trial, but the trial starts {begin:.3} s after the record's first row (sea.record_start_secs {s} + the wave clock's offset {offset_secs:.3} s): set sea.record_start_secs to at least {:.3}",
            config.strategy,
            history - offset_secs
        )));
    }
    if begin + t > length + tol {
        return Err(crate::sea::SeaError::Invalid(format!(
            "sea.record{path}: the record is {length:.3} s long ({} rows), but the trial plays it from {begin:.3} s (sea.record_start_secs {s} + the wave clock's offset {offset_secs:.3} s) for time_limit_secs {t} s, to {:.3} s: it would hold its last row for the trial's last {:.3} s. Set time_limit_secs to at most {:.3}, or give a longer record",
            record.len(),
            begin + t,
            begin + t - length,
            length - begin
        )));
    }
    Ok(())
}

/// The trial's wave-clock offset, s: drawn uniformly over one period from the seed
/// (the first draw of the trial's seed stream, MODEL.md §8) or the configured fixed offset.
#[must_use]
pub fn wave_offset_secs(config: &TrialConfig) -> f64 {
    draw_wave_offset(config, &mut ChaCha8Rng::seed_from_u64(config.seed))
}

fn draw_wave_offset(config: &TrialConfig, seeds: &mut ChaCha8Rng) -> f64 {
    if config.wave.random_phase {
        seeds.random::<f64>() * config.wave.model.period_secs()
    } else {
        config.wave.phase_offset_secs
    }
}

/// The trial's random streams, drawn from its seed in a fixed order (MODEL.md §8): the wave
/// clock's offset, then the seeds of the sensor noise and of the two links.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialSeeds {
    /// Offset of the wave clock, s.
    pub wave_offset_secs: f64,
    /// Seed of the sensor noise (poses, the pad's own tilt measurement).
    pub noise: u64,
    /// Seed of the multirotor → platform link.
    pub to_platform: u64,
    /// Seed of the platform → multirotor link.
    pub to_multirotor: u64,
    /// Seed of the realism model's effects (drawn after the links, so they are as before
    /// it).
    pub realism: u64,
    /// Seed of the sea's realisation (`[sea]`; drawn last, so the others are as before it).
    pub sea: u64,
}

impl TrialSeeds {
    /// The streams of `config.seed`.
    #[must_use]
    pub fn of(config: &TrialConfig) -> Self {
        let mut seeds = ChaCha8Rng::seed_from_u64(config.seed);
        let wave_offset_secs = draw_wave_offset(config, &mut seeds);
        let noise = seeds.random::<u64>();
        let to_platform = seeds.random::<u64>();
        let to_multirotor = seeds.random::<u64>();
        let realism = seeds.random::<u64>();
        let sea = seeds.random::<u64>();
        Self {
            wave_offset_secs,
            noise,
            to_platform,
            to_multirotor,
            realism,
            sea,
        }
    }

    /// The link into `receiver` (the simulator's channel model, seeded).
    #[must_use]
    pub fn channel_to(&self, config: &TrialConfig, receiver: AgentKind) -> SimChannel {
        let seed = match receiver {
            AgentKind::Platform => self.to_platform,
            AgentKind::Multirotor => self.to_multirotor,
        };
        SimChannel::new(config.channel.clone(), seed)
    }
}

/// A periodic activity of rate `r` on the simulator's fixed step `dt`, from step `i_0`:
/// its `k`-th run (k = 0, 1, ...) is due at `t_k = i_0 dt + k / r` and runs on the first
/// step at or after it, `i_k = i_0 + ⌈k / (r dt)⌉`. Scheduled by accumulated time, so the
/// long-run rate is exactly `r` whether or not `1/r` is a whole number of steps (240 Hz on
/// a 1 ms step runs 4 or 5 steps apart, 240 times a second; a period rounded to 4 steps
/// gave 250 Hz). A rate above `1/dt` runs every step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Periodic {
    offset: u64,
    /// Runs per step, `r dt` (at most 1).
    per_step: f64,
    rate_hz: f64,
    dt_secs: f64,
}

/// Slack on `j r dt` against rounding (`25 · 0.24` is `6 − 1e-15`): far below the smallest
/// fractional part of a run count that is not whole.
const RUN_COUNT_SLACK: f64 = 1e-9;

impl Periodic {
    /// Rate `rate_hz` on the step `dt_secs`, first run on step `offset`.
    #[must_use]
    pub fn new(rate_hz: f64, dt_secs: f64, offset: u64) -> Self {
        Self {
            offset,
            per_step: (rate_hz * dt_secs).min(1.0),
            rate_hz: rate_hz.min(1.0 / dt_secs),
            dt_secs,
        }
    }

    /// Runs on the steps `i_0..=i_0 + j`: `⌊j r dt⌋ + 1`.
    fn runs_through(&self, j: u64) -> u64 {
        (j as f64 * self.per_step + RUN_COUNT_SLACK).floor() as u64 + 1
    }

    /// The step of the `k`-th run, `i_0 + ⌈k / (r dt)⌉` (the first `j` with
    /// `runs_through(j) > k`, so it agrees with [`Self::is_due`] bit for bit).
    #[must_use]
    pub fn step_of(&self, k: u64) -> u64 {
        let mut j = ((k as f64 - RUN_COUNT_SLACK) / self.per_step)
            .ceil()
            .max(0.0) as u64;
        while j > 0 && self.runs_through(j - 1) > k {
            j -= 1;
        }
        while self.runs_through(j) <= k {
            j += 1;
        }
        self.offset + j
    }

    /// The period `1 / r`, s.
    #[must_use]
    pub fn period_secs(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// The due time of the `k`-th run, `t_k = i_0 dt + k / r`, s.
    #[must_use]
    pub fn time_of(&self, k: u64) -> f64 {
        self.offset as f64 * self.dt_secs + k as f64 / self.rate_hz
    }

    /// Whether the activity runs on step `i`.
    #[must_use]
    pub fn is_due(&self, i: u64) -> bool {
        i == self.offset
            || (i > self.offset
                && self.runs_through(i - self.offset) > self.runs_through(i - self.offset - 1))
    }

    /// The last step at or before `i` on which it ran (`None` before its first).
    #[must_use]
    pub fn last_due(&self, i: u64) -> Option<u64> {
        (i >= self.offset).then(|| self.step_of(self.runs_through(i - self.offset) - 1))
    }

    /// The first step at or after `i` on which it runs.
    #[must_use]
    pub fn next_due(&self, i: u64) -> u64 {
        if i <= self.offset {
            self.offset
        } else {
            self.step_of(self.runs_through(i - self.offset - 1))
        }
    }
}

/// Which step of the simulator's fixed step `dt` each periodic activity runs on: step
/// `i` is at trial time `i dt`; each activity is a [`Periodic`] (an MPC of rate `r` with
/// start offset `t_0` from step `round(t_0/dt)`, the others from step 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// The simulator's step, s.
    pub dt_secs: f64,
    /// Steps until the time limit.
    pub steps: u64,
    multirotor: Periodic,
    platform: Periodic,
    sense: Periodic,
    sample: Periodic,
    tilt_sample: Periodic,
    recondition: Periodic,
}

impl Schedule {
    /// The schedule of `config`.
    #[must_use]
    pub fn of(config: &TrialConfig) -> Self {
        let dt = config.sim_dt_secs;
        let (mc, pc) = (&config.multirotor, &config.platform);
        let from_zero = |rate_hz: f64| Periodic::new(rate_hz, dt, 0);
        let offset = |secs: f64| (secs / dt).round() as u64;
        Self {
            dt_secs: dt,
            steps: (config.time_limit_secs / dt).ceil() as u64,
            multirotor: Periodic::new(mc.mpc.rate_hz, dt, offset(mc.mpc.start_offset_secs)),
            platform: Periodic::new(pc.mpc.rate_hz, dt, offset(pc.mpc.start_offset_secs)),
            sense: from_zero(config.sensing.rate_hz),
            sample: from_zero(SAMPLE_RATE_HZ),
            tilt_sample: from_zero(1.0 / config.gp.sample_period_secs),
            recondition: from_zero(1.0 / config.gp.recondition_period_secs),
        }
    }

    /// Trial time of step `i`, s.
    #[must_use]
    pub fn time_secs(&self, i: u64) -> f64 {
        i as f64 * self.dt_secs
    }

    fn of_agent(&self, agent: AgentKind) -> &Periodic {
        match agent {
            AgentKind::Multirotor => &self.multirotor,
            AgentKind::Platform => &self.platform,
        }
    }

    /// Whether `agent`'s MPC runs on step `i`.
    #[must_use]
    pub fn is_due(&self, agent: AgentKind, i: u64) -> bool {
        self.of_agent(agent).is_due(i)
    }

    /// The last step at or before `i` on which `agent`'s MPC ran (`None` before its first).
    #[must_use]
    pub fn last_due(&self, agent: AgentKind, i: u64) -> Option<u64> {
        self.of_agent(agent).last_due(i)
    }

    /// The first step at or after `i` on which `agent`'s MPC runs.
    #[must_use]
    pub fn next_due(&self, agent: AgentKind, i: u64) -> u64 {
        self.of_agent(agent).next_due(i)
    }

    /// `agent`'s MPC period, s.
    #[must_use]
    pub fn period_secs(&self, agent: AgentKind) -> f64 {
        self.of_agent(agent).period_secs()
    }

    /// The pose feedback's schedule (MODEL.md §8: 240 Hz).
    #[must_use]
    pub fn sensing(&self) -> &Periodic {
        &self.sense
    }

    /// Whether the poses are measured on step `i`.
    #[must_use]
    pub fn senses(&self, i: u64) -> bool {
        self.sense.is_due(i)
    }

    /// The last step at or before `i` on which the poses were measured.
    #[must_use]
    pub fn last_sense(&self, i: u64) -> u64 {
        self.sense.last_due(i).unwrap_or(0)
    }

    /// Whether the observer gets a [`Sample`] on step `i`.
    #[must_use]
    pub fn samples(&self, i: u64) -> bool {
        self.sample.is_due(i)
    }

    /// Whether the platform measures its own tilt on step `i` (online learning).
    #[must_use]
    pub fn samples_tilt(&self, i: u64) -> bool {
        self.tilt_sample.is_due(i)
    }

    /// The last step at or before `i` on which the platform measured its tilt.
    #[must_use]
    pub fn last_tilt_sample(&self, i: u64) -> u64 {
        self.tilt_sample.last_due(i).unwrap_or(0)
    }

    /// Whether the online GP is reconditioned on step `i`.
    #[must_use]
    pub fn reconditions(&self, i: u64) -> bool {
        i > 0 && self.recondition.is_due(i)
    }
}

/// The end of a trial on contact with the deck level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Touchdown {
    /// How it ended (never [`Outcome::TimedOut`]).
    pub outcome: Outcome,
    /// Contact point, world, m (the feet, for a missed pad).
    pub world_m: [f64; 3],
    /// Contact point in the pad's frame `[x, y]`, m.
    pub pad_m: [f64; 2],
    /// Vertical speed relative to the pad, m/s (positive downward).
    pub speed_m_s: f64,
    /// Pad tilt, rad.
    pub tilt_rad: f64,
    /// Trial time, s.
    pub t_secs: f64,
}

/// The vehicle sitting on the deck after contact with the realism model's `contact`
/// (motors off, carried by the contact point while it settles).
#[derive(Debug, Clone, Copy)]
struct Settling {
    /// The touchdown as it was at contact (its outcome is decided when settling ends).
    touchdown: Touchdown,
    /// The contact point in the pad's frame, m.
    local: [f64; 3],
    /// The contact point last step, world, m.
    point: [f64; 3],
    /// Its velocity last step, m/s.
    velocity: [f64; 3],
    /// Its acceleration, low-passed with the feet's compliance, m/s².
    acceleration: [f64; 3],
}

/// One step of the world's state kept for motion capture's latency.
#[derive(Debug, Clone, Copy)]
struct Snapshot {
    t_secs: f64,
    x_m: [f64; MR_NX],
    x_s: [f64; 3],
    nu_s: [f64; 3],
    u_s: [f64; 2],
}

/// The simulated world (MODEL.md §8): the multirotor, the carrier and the pad playing the
/// wave, their sensors, integrated on the fixed step with the commands held in between,
/// and the realism model's effects on top ([`crate::realism`]).
/// The in-process trial ([`run_trial`]) and the simulator process of the distributed
/// system (`dmpc-cli world`) both run this.
#[derive(Debug)]
pub struct World {
    config: TrialConfig,
    noise: Noise,
    wave_offset_secs: f64,
    /// Multirotor state `[p, v, φ, θ]`.
    pub x_m: [f64; MR_NX],
    /// Carrier pose `[p_x, p_y, ψ]`.
    pub x_s: [f64; 3],
    /// The vessel carrier's body velocities `[u, v, r]` (m/s, m/s, rad/s; zero on the
    /// unicycle, whose speed is its command).
    pub nu_s: [f64; 3],
    /// Pad attitude `[α, β]`, rad.
    pub pad: [f64; 2],
    /// The pad controller's own position (the rate-limited command), before the servos'
    /// lag and backlash; equal to `pad` without the realism model's `servo`.
    pad_commanded: [f64; 2],
    servo: Option<ServoPad>,
    u_s: [f64; 2],
    linear_energy: f64,
    rotational_energy: f64,
    distance: f64,
    t_secs: f64,
    actuation: Actuation,
    mocap: MocapLink,
    servo_link: ServoLink,
    history: VecDeque<Snapshot>,
    settling: Option<Settling>,
    /// The deck's motion source under `[sea]` (none: the prescribed wave drives the pad).
    deck: Option<Deck>,
    /// The deck's motion at the pad now (zero without `[sea]`).
    deck_motion: DeckMotion,
    /// The sea's RAOs at the vessel's recent heading and velocity.
    rao_cache: RaoCache,
}

impl World {
    /// The world of `config` at its start, with the trial's seeds.
    ///
    /// # Errors
    /// [`SimError::Sea`] if the `[sea]` deck cannot be built (an unreadable record).
    pub fn new(config: &TrialConfig, seeds: &TrialSeeds) -> Result<Self, SimError> {
        let mut x_m = [0.0; MR_NX];
        x_m[..3].copy_from_slice(&config.multirotor.start_m);
        let deck = match &config.sea {
            Some(sea) => {
                let deck = Deck::build(sea, seeds.sea)?;
                check_record_covers(config, sea, &deck, seeds.wave_offset_secs)?;
                Some(deck)
            }
            None => None,
        };
        let mut world = Self {
            config: config.clone(),
            noise: Noise {
                rng: ChaCha8Rng::seed_from_u64(seeds.noise),
            },
            wave_offset_secs: seeds.wave_offset_secs,
            x_m,
            x_s: config.platform.start,
            nu_s: [0.0; 3],
            pad: [0.0; 2],
            pad_commanded: [0.0; 2],
            servo: config.pad.servo_frames.then(ServoPad::new),
            u_s: [0.0; 2],
            linear_energy: 0.0,
            rotational_energy: 0.0,
            distance: 0.0,
            t_secs: 0.0,
            actuation: Actuation::new(&config.realism, seeds.realism),
            mocap: MocapLink::new(&config.realism, seeds.realism),
            servo_link: ServoLink::new(&config.realism),
            history: VecDeque::new(),
            settling: None,
            deck,
            deck_motion: DeckMotion::default(),
            rao_cache: RaoCache::default(),
        };
        if let Some(deck) = &world.deck {
            // The deck at t = 0 (the carrier at rest at its start).
            let pose = world.vessel_pose();
            let t0 = world.t_wave_secs(0.0);
            world.deck_motion = deck.motion_cached(&mut world.rao_cache, &pose, t0);
            world.pad = world.deck_motion.attitude();
            world.pad_commanded = world.pad;
        }
        Ok(world)
    }

    /// The deck's heave, roll, pitch and rates at the pad now (all zero without `[sea]`).
    #[must_use]
    pub fn deck_motion(&self) -> DeckMotion {
        self.deck_motion
    }

    /// The deck's motion source (`[sea]`), if any.
    #[must_use]
    pub fn deck(&self) -> Option<&Deck> {
        self.deck.as_ref()
    }

    /// The wave clock at trial time `t_secs`, s.
    #[must_use]
    pub fn t_wave_secs(&self, t_secs: f64) -> f64 {
        t_secs + self.wave_offset_secs
    }

    /// Whether the multirotor sits on the deck, settling (realism `contact`): its motors
    /// are off and its commands no longer act.
    #[must_use]
    pub fn is_settling(&self) -> bool {
        self.settling.is_some()
    }

    /// The per-trial thrust coefficient of the realism model's `thrust_error` (1 without).
    #[must_use]
    pub fn thrust_gain(&self) -> f64 {
        self.actuation.thrust_gain()
    }

    /// Motion-capture frames lost so far (realism `mocap`), `[multirotor, carrier]`.
    #[must_use]
    pub fn frames_dropped(&self) -> [u64; 2] {
        self.mocap.dropped
    }

    /// The pose feedback: both bodies' poses with the sensors' noise (MODEL.md §8), as motion
    /// capture and the estimators would give them. The multirotor's orientation is
    /// `q(φ, θ, 0)`, the carrier's `q(0, 0, ψ)` at the deck height, with its velocity
    /// `(v cos ψ, v sin ψ, 0)` from the last command. With the realism model's `mocap`
    /// each pose is of the state its latency ago, and a lost frame is `None`.
    pub fn sense(&mut self) -> [Option<Pose>; 2] {
        let (x_m, x_s, nu_s, u_s) = if self.mocap.is_active() {
            let age = self.mocap.age_secs();
            let at = self.t_secs - age;
            let snap = self
                .history
                .iter()
                .rev()
                .find(|h| h.t_secs <= at + 1e-9)
                .or(self.history.front())
                .copied();
            snap.map_or((self.x_m, self.x_s, self.nu_s, self.u_s), |h| {
                (h.x_m, h.x_s, h.nu_s, h.u_s)
            })
        } else {
            (self.x_m, self.x_s, self.nu_s, self.u_s)
        };
        let carrier_velocity = self.carrier_velocity(&x_s, &nu_s, &u_s);
        let s = &self.config.sensing;
        let n = &mut self.noise;
        let x = &x_m;
        let mut p = [0.0; 3];
        let mut v = [0.0; 3];
        for i in 0..3 {
            p[i] = x[i] + n.normal(s.position_noise_m);
            v[i] = x[3 + i] + n.normal(s.velocity_noise_m_s);
        }
        let roll = x[6] + n.normal(s.attitude_noise_rad);
        let pitch = x[7] + n.normal(s.attitude_noise_rad);
        let multirotor = Pose {
            vehicle: Vehicle::Multirotor,
            position_m: p,
            orientation_wxyz: quaternion_from_rpy(roll, pitch, 0.0),
            velocity_mps: v,
        };
        let c = &x_s;
        let cx = c[0] + n.normal(s.position_noise_m);
        let cy = c[1] + n.normal(s.position_noise_m);
        let deck_z_offset = if self.deck.is_some() {
            self.deck_motion.heave_m + n.normal(s.position_noise_m)
        } else {
            0.0
        };
        let heading = c[2] + n.normal(s.attitude_noise_rad);
        let carrier = Pose {
            vehicle: Vehicle::Carrier,
            // The deck's height as motion capture sees it: heaving at sea, with the
            // sensor's noise (drawn only there, so the trials off the sea keep their
            // noise streams).
            position_m: [cx, cy, self.config.platform.deck_height_m + deck_z_offset],
            orientation_wxyz: quaternion_from_rpy(0.0, 0.0, heading),
            velocity_mps: [carrier_velocity[0], carrier_velocity[1], 0.0],
        };
        let arrive = [self.mocap.arrives(0), self.mocap.arrives(1)];
        [
            arrive[0].then_some(multirotor),
            arrive[1].then_some(carrier),
        ]
    }

    /// The platform's own measurement of its tilt for online learning: its position
    /// `[p_x, p_y]` and the squared tilt `φ_tilt²` (rad²) with the tilt sensor's noise
    /// (`tilt_noise_deg`, added to the tilt in degrees).
    pub fn measure_tilt(&mut self) -> ([f64; 2], f64) {
        let tilt = TiltingPad::tilt_rad(self.pad).to_degrees()
            + self.noise.normal(self.config.sensing.tilt_noise_deg);
        ([self.x_s[0], self.x_s[1]], tilt.to_radians().powi(2))
    }

    /// The vessel's pose now: the carrier's position, heading and velocity.
    #[must_use]
    pub fn vessel_pose(&self) -> VesselPose {
        VesselPose {
            position_m: [self.x_s[0], self.x_s[1]],
            heading_rad: self.x_s[2],
            velocity_m_s: self.carrier_velocity(&self.x_s, &self.nu_s, &self.u_s),
        }
    }

    /// The carrier's velocity in the world frame, m/s: the vessel's `R(ψ) [u, v]`, or the
    /// unicycle's last commanded speed along its heading, `v (cos ψ, sin ψ)`.
    fn carrier_velocity(&self, x_s: &[f64; 3], nu_s: &[f64; 3], u_s: &[f64; 2]) -> [f64; 2] {
        let (s, c) = x_s[2].sin_cos();
        match self.config.platform.carrier {
            CarrierKind::Unicycle => [u_s[0] * c, u_s[0] * s],
            CarrierKind::Usv => [nu_s[0] * c - nu_s[1] * s, nu_s[0] * s + nu_s[1] * c],
        }
    }

    /// The vessel's own measurement of its body velocities `[u, v, r]` now (its navigation
    /// filter's speeds and its gyro's yaw rate, with `platform.usv.speed_noise_m_s` and
    /// `yaw_rate_noise_rad_s`); on the unicycle `[0, 0, 0]` and no noise drawn.
    pub fn measure_carrier_velocity(&mut self) -> [f64; 3] {
        if self.config.platform.carrier != CarrierKind::Usv {
            return [0.0; 3];
        }
        let u = &self.config.platform.usv;
        let (sv, sr) = (u.speed_noise_m_s, u.yaw_rate_noise_rad_s);
        let n = &mut self.noise;
        [
            self.nu_s[0] + n.normal(sv),
            self.nu_s[1] + n.normal(sv),
            self.nu_s[2] + n.normal(sr),
        ]
    }

    /// The platform agent's measurement: the carrier's pose `meas_s` (as motion capture
    /// gave it), and on the vessel its own velocities now ([`Self::measure_carrier_velocity`]).
    pub fn carrier_measurement(&mut self, meas_s: &[f64; 3]) -> Vec<f64> {
        let mut x = meas_s.to_vec();
        if self.config.platform.carrier == CarrierKind::Usv {
            x.extend(self.measure_carrier_velocity());
        }
        x
    }

    /// The deck's own measurement of its motion (at sea): roll and pitch (rad) with the
    /// tilt sensor's noise (`sensing.tilt_noise_deg`), heave (m) with `sea.heave_noise_m`,
    /// heave rate (m/s) with `sea.heave_rate_noise_m_s`.
    pub fn measure_deck(&mut self) -> [f64; 4] {
        let m = self.deck_motion;
        let angle_sd = self.config.sensing.tilt_noise_deg.to_radians();
        let (heave_sd, rate_sd) = self
            .config
            .sea
            .as_ref()
            .map_or((0.0, 0.0), |s| (s.heave_noise_m, s.heave_rate_noise_m_s));
        [
            m.roll_rad + self.noise.normal(angle_sd),
            m.pitch_rad + self.noise.normal(angle_sd),
            m.heave_m + self.noise.normal(heave_sd),
            m.heave_rate_m_s + self.noise.normal(rate_sd),
        ]
    }

    /// The pad's plane now.
    #[must_use]
    pub fn plane(&self) -> PadPlane {
        plane_of(
            &self.x_s,
            self.pad,
            self.config.platform.deck_height_m + self.deck_motion.heave_m,
        )
    }

    /// Integrates one step from trial time `t_secs` with the commands `u_m`, `u_s` (the
    /// carrier clamped to the arena, the pad following the wave's command through its
    /// rate limit and quantum, or the firmware's frames, and the realism model's effects),
    /// and returns the touchdown if the feet reached the deck level in this step (with the
    /// realism model's `contact`, once the vehicle has settled on the deck or failed to).
    pub fn advance(&mut self, t_secs: f64, u_m: &[f64; 3], u_s: &[f64; 2]) -> Option<Touchdown> {
        let dt = self.config.sim_dt_secs;
        let plane_before = self.plane();
        if self.settling.is_none() {
            self.step_multirotor(t_secs, u_m, &plane_before);
        }
        self.step_platform(t_secs, u_s);
        self.t_secs = t_secs + dt;
        if self.mocap.is_active() {
            self.remember();
        }
        if self.settling.is_some() {
            return self.settle_step();
        }
        self.touchdown(t_secs, &plane_before)
    }

    /// The multirotor's step: the model with the command as the plant gets it.
    fn step_multirotor(&mut self, t_secs: f64, u_m: &[f64; 3], plane_before: &PadPlane) {
        let dt = self.config.sim_dt_secs;
        let mc = &self.config.multirotor;
        let mut xn = [0.0; MR_NX];
        if self.actuation.is_active() {
            let x = &self.x_m;
            let rotor_height = x[2] - plane_before.height_at(x[0], x[1]);
            let u = self.actuation.input(t_secs, dt, u_m, rotor_height);
            mc.model.step(&self.x_m, &u, dt, &mut xn);
            if self.actuation.has_air() {
                let a = self.actuation.air_acceleration(dt, &self.x_m[3..6]);
                for i in 0..3 {
                    xn[i] += 0.5 * a[i] * dt * dt;
                    xn[3 + i] += a[i] * dt;
                }
            }
        } else {
            mc.model.step(&self.x_m, u_m, dt, &mut xn);
        }
        self.x_m = xn;
    }

    /// The carrier's and the pad's step, and the energies.
    fn step_platform(&mut self, t_secs: f64, u_s: &[f64; 2]) {
        let dt = self.config.sim_dt_secs;
        let t_wave = self.t_wave_secs(t_secs);
        let (sn, kinetic_j) = self.step_carrier(u_s);
        self.distance += (sn[0] - self.x_s[0]).hypot(sn[1] - self.x_s[1]);
        self.x_s = sn;
        self.u_s = *u_s;
        let pad = self.pad;
        if let Some(deck) = &self.deck {
            // On a vessel the pad is the deck: it moves as the hull does.
            let pose = self.vessel_pose();
            self.deck_motion = deck.motion_cached(&mut self.rao_cache, &pose, t_wave + dt);
            self.pad = self.deck_motion.attitude();
            self.pad_commanded = self.pad;
            let rate = [
                self.deck_motion.pitch_rate_rad_s,
                self.deck_motion.roll_rate_rad_s,
            ];
            self.linear_energy += kinetic_j * dt;
            self.rotational_energy += self.config.pad.rotational_energy(rate) * dt;
            return;
        }
        let wave = &self.config.wave.model;
        let command = [wave.pitch_deg(self.x_s[0], t_wave + dt).to_radians(), 0.0];
        let commanded_next = match self.servo.as_mut() {
            Some(servo) => {
                // The host sends the wave's command every step (a non-finite one is not
                // sent); the firmware moves in whole frames.
                servo.command_rad(command[0], command[1]).ok();
                servo.advance_secs(dt);
                servo.position_rad()
            }
            None => self.config.pad.step(self.pad_commanded, command, dt),
        };
        self.pad_commanded = commanded_next;
        let pad_next = self.servo_link.step(commanded_next, dt);
        let rate = [(pad_next[0] - pad[0]) / dt, (pad_next[1] - pad[1]) / dt];
        self.pad = pad_next;
        self.linear_energy += kinetic_j * dt;
        self.rotational_energy += self.config.pad.rotational_energy(rate) * dt;
    }

    /// The carrier's step with the command `u_s` held: its next pose (clamped to the
    /// arena) and its kinetic energy, J. The unicycle's `½ m v²` of its command; the
    /// vessel's `½ νᵀMν` (with added mass), its velocity into a wall of the arena lost
    /// (the basin's fenders stop it).
    fn step_carrier(&mut self, u_s: &[f64; 2]) -> ([f64; 3], f64) {
        let dt = self.config.sim_dt_secs;
        let pc = &self.config.platform;
        let arena = pc.arena_half_width_m();
        match pc.carrier {
            CarrierKind::Unicycle => {
                let mut sn = [0.0; 3];
                pc.model.step(&self.x_s, u_s, dt, &mut sn);
                sn[0] = sn[0].clamp(-arena, arena);
                sn[1] = sn[1].clamp(-arena, arena);
                (sn, 0.5 * pc.model.mass_kg * u_s[0] * u_s[0])
            }
            CarrierKind::Usv => {
                let model = &pc.usv.model;
                let x = [
                    self.x_s[0],
                    self.x_s[1],
                    self.x_s[2],
                    self.nu_s[0],
                    self.nu_s[1],
                    self.nu_s[2],
                ];
                let mut xn = [0.0; 6];
                model.step(&x, u_s, dt, &mut xn);
                let clamped = [xn[0].clamp(-arena, arena), xn[1].clamp(-arena, arena)];
                if xn[0].abs() > arena || xn[1].abs() > arena {
                    xn[3] = 0.0;
                    xn[4] = 0.0;
                }
                self.nu_s = [xn[3], xn[4], xn[5]];
                ([clamped[0], clamped[1], xn[2]], model.kinetic_energy_j(&xn))
            }
        }
    }

    /// Keeps this step's state for motion capture's latency (as many steps as its
    /// longest latency spans, and two more).
    fn remember(&mut self) {
        let keep = (self.mocap.max_age_secs() / self.config.sim_dt_secs).ceil() as usize + 2;
        while self.history.len() >= keep {
            self.history.pop_front();
        }
        self.history.push_back(Snapshot {
            t_secs: self.t_secs,
            x_m: self.x_m,
            x_s: self.x_s,
            nu_s: self.nu_s,
            u_s: self.u_s,
        });
    }

    /// The touchdown check after a flying step from `t_secs`.
    fn touchdown(&mut self, t_secs: f64, plane_before: &PadPlane) -> Option<Touchdown> {
        let dt = self.config.sim_dt_secs;
        let mc = &self.config.multirotor;
        let z_d = self.config.platform.deck_height_m;
        let x_m = &self.x_m;
        let plane = self.plane();
        let half_side = 0.5 * self.config.pad.side_m;
        let feet = [x_m[0], x_m[1], x_m[2] - mc.feet_offset_m];
        let surface = plane.height_at(feet[0], feet[1]);
        let on_pad_point = [feet[0], feet[1], surface];
        let local = plane.to_pad_frame(on_pad_point);
        let inside = local[0].abs() <= half_side && local[1].abs() <= half_side;
        let tilt_rad = TiltingPad::tilt_rad(self.pad);
        if inside && feet[2] <= surface {
            if self.config.realism.contact.is_none() {
                let surface_rate = (surface - plane_before.height_at(feet[0], feet[1])) / dt;
                let speed = surface_rate - x_m[5];
                return Some(Touchdown {
                    outcome: classify_touchdown(&self.config.touchdown, speed, tilt_rad),
                    world_m: on_pad_point,
                    pad_m: [local[0], local[1]],
                    speed_m_s: speed,
                    tilt_rad,
                    t_secs: t_secs + dt,
                });
            }
            // The contact point's velocity with the deck, and the speed along the normal.
            let local = [local[0], local[1], 0.0];
            let point = plane.from_pad_frame(local);
            let before = plane_before.from_pad_frame(local);
            let velocity = [0, 1, 2].map(|i| (point[i] - before[i]) / dt);
            let n = plane.normal();
            let speed: f64 = (0..3).map(|i| (velocity[i] - x_m[3 + i]) * n[i]).sum();
            let touchdown = Touchdown {
                outcome: Outcome::Success,
                world_m: point,
                pad_m: [local[0], local[1]],
                speed_m_s: speed,
                tilt_rad,
                t_secs: t_secs + dt,
            };
            if speed > self.config.touchdown.max_speed_m_s {
                return Some(Touchdown {
                    outcome: Outcome::TooFast,
                    ..touchdown
                });
            }
            self.settling = Some(Settling {
                touchdown,
                local,
                point,
                velocity,
                acceleration: [0.0; 3],
            });
            self.ride(point, velocity);
            None
        } else if !inside && feet[2] <= z_d + self.deck_motion.heave_m {
            Some(Touchdown {
                outcome: Outcome::MissedPad,
                world_m: feet,
                pad_m: [local[0], local[1]],
                speed_m_s: -x_m[5],
                tilt_rad,
                t_secs: t_secs + dt,
            })
        } else {
            None
        }
    }

    /// The vehicle carried by the deck: its feet at the contact point `point`, level with
    /// the world (attitude zero), moving with it.
    fn ride(&mut self, point: [f64; 3], velocity: [f64; 3]) {
        let l_f = self.config.multirotor.feet_offset_m;
        self.x_m = [
            point[0],
            point[1],
            point[2] + l_f,
            velocity[0],
            velocity[1],
            velocity[2],
            0.0,
            0.0,
        ];
    }

    /// One step on the deck (realism `contact`): the force the deck must supply to carry
    /// the vehicle, `f = a_c − g`, against the friction cone and the footprint; the end
    /// of the landing once settled or failed.
    fn settle_step(&mut self) -> Option<Touchdown> {
        let dt = self.config.sim_dt_secs;
        let contact = self.config.realism.contact.clone()?;
        let plane = self.plane();
        let mut st = self.settling?;
        let point = plane.from_pad_frame(st.local);
        let velocity = [0, 1, 2].map(|i| (point[i] - st.point[i]) / dt);
        let raw = [0, 1, 2].map(|i| (velocity[i] - st.velocity[i]) / dt);
        let g = crate::realism::lag_gain(dt, contact.compliance_secs);
        for i in 0..3 {
            st.acceleration[i] += g * (raw[i] - st.acceleration[i]);
        }
        st.point = point;
        st.velocity = velocity;
        self.settling = Some(st);
        self.ride(point, velocity);

        let gravity = self.config.multirotor.model.gravity;
        let f = [
            st.acceleration[0],
            st.acceleration[1],
            st.acceleration[2] + gravity,
        ];
        let n = plane.normal();
        let f_n: f64 = (0..3).map(|i| f[i] * n[i]).sum();
        let f_t = (0..3)
            .map(|i| (f[i] - f_n * n[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let outcome = if f_n <= 0.0 {
            Some(Outcome::ThrownOff)
        } else if f_t > f_n * contact.footprint_half_width_m / contact.com_height_m {
            Some(Outcome::TippedOver)
        } else if f_t > self.config.touchdown.friction * f_n {
            Some(Outcome::Slipped)
        } else if self.t_secs >= st.touchdown.t_secs + contact.settle_secs - 1e-9 {
            Some(Outcome::Success)
        } else {
            None
        };
        outcome.map(|outcome| Touchdown {
            outcome,
            ..st.touchdown
        })
    }

    /// A snapshot at trial time `t_secs` with the agents' goals and phase.
    #[must_use]
    pub fn sample(
        &self,
        t_secs: f64,
        multirotor_goal: [f64; 3],
        platform_goal: [f64; 2],
        phase: LandingPhase,
    ) -> Sample {
        let x_m = &self.x_m;
        Sample {
            t_secs,
            multirotor: *x_m,
            platform: self.x_s,
            pad: self.pad,
            tilt_deg: TiltingPad::tilt_rad(self.pad).to_degrees(),
            height_above_deck_m: x_m[2]
                - self.config.multirotor.feet_offset_m
                - self.plane().height_at(x_m[0], x_m[1]),
            multirotor_goal,
            platform_goal,
            phase,
            deck_heave_m: self.deck_motion.heave_m,
        }
    }

    /// The world's part of the trial's metrics, ended at trial time `t_end_secs` by
    /// `touchdown` (or the time limit); the agents' parts (solves, messages, aborts, the
    /// time landing was allowed, λ) are left at their defaults for the caller.
    #[must_use]
    pub fn result(&self, touchdown: Option<&Touchdown>, t_end_secs: f64) -> TrialResult {
        let c = &self.config;
        let dt = c.sim_dt_secs;
        let nan3 = [f64::NAN; 3];
        TrialResult {
            strategy: c.strategy.name().to_owned(),
            seed: c.seed,
            platform_start: [c.platform.start[0], c.platform.start[1]],
            wave_amplitude_deg: c.wave.model.amplitude_deg,
            wave_offset_secs: self.wave_offset_secs,
            outcome: touchdown.map_or(Outcome::TimedOut, |t| t.outcome),
            success: touchdown.is_some_and(|t| t.outcome.is_success()),
            touchdown_tilt_deg: touchdown.map_or(f64::NAN, |t| t.tilt_rad.to_degrees()),
            touchdown_time_secs: touchdown.map_or(f64::NAN, |t| t.t_secs),
            touchdown_world_m: touchdown.map_or(nan3, |t| t.world_m),
            touchdown_pad_m: touchdown.map_or([f64::NAN; 2], |t| t.pad_m),
            touchdown_speed_m_s: touchdown.map_or(f64::NAN, |t| t.speed_m_s),
            landing_allowed_secs: f64::NAN,
            aborts: 0,
            gave_up: None,
            stale_goal_periods: 0,
            mean_linear_energy_j: self.linear_energy / t_end_secs.max(dt),
            mean_rotational_energy_j: self.rotational_energy / t_end_secs.max(dt),
            platform_distance_m: self.distance,
            multirotor_solves: SolveTimeSummary::default(),
            platform_solves: SolveTimeSummary::default(),
            messages_to_platform: ChannelStats::default(),
            messages_to_multirotor: ChannelStats::default(),
            messages_rejected: 0,
            messages_malformed: 0,
            messages_unknown_sender: 0,
            platform_lambdas: [f64::NAN; 2],
            platform_lambda_h: 0.0,
            sim_duration_secs: t_end_secs,
        }
    }
}

fn plane_of(x_s: &[f64; 3], pad: [f64; 2], deck_height_m: f64) -> PadPlane {
    PadPlane {
        centre: [x_s[0], x_s[1], deck_height_m],
        heading_rad: x_s[2],
        attitude: pad,
    }
}

/// The multirotor's measured state `[p, v, φ, θ]` from its pose (roll and pitch of the
/// orientation's Z-Y-X angles).
#[must_use]
pub fn multirotor_state_of(pose: &Pose) -> [f64; MR_NX] {
    let [roll, pitch, _] = roll_pitch_yaw_of(pose.orientation_wxyz);
    let (p, v) = (pose.position_m, pose.velocity_mps);
    [p[0], p[1], p[2], v[0], v[1], v[2], roll, pitch]
}

/// The carrier's measured state `[p_x, p_y, ψ]` from its pose.
#[must_use]
pub fn carrier_state_of(pose: &Pose) -> [f64; 3] {
    let [_, _, yaw] = roll_pitch_yaw_of(pose.orientation_wxyz);
    [pose.position_m[0], pose.position_m[1], yaw]
}

/// Runs one trial.
///
/// # Errors
/// An invalid configuration, a GP strategy without a GP, or a solver set-up error. Once
/// running, a trial always ends with an [`Outcome`]: solver failures degrade to fallbacks.
pub fn run_trial(
    config: &TrialConfig,
    map_choice: &MapChoice,
    observer: &mut dyn TrialObserver,
) -> Result<TrialResult, SimError> {
    config.validate()?;
    let seeds = TrialSeeds::of(config);
    let mut world = World::new(config, &seeds)?;
    let mut to_platform = seeds.channel_to(config, AgentKind::Platform);
    let mut to_multirotor = seeds.channel_to(config, AgentKind::Multirotor);

    let Agents {
        mut multirotor,
        mut platform,
        gp_map,
        live_deck,
    } = build_agents(config, map_choice)?;
    let mc = &config.multirotor;
    let schedule = Schedule::of(config);

    let mut u_m = mc.model.hover_input();
    let mut u_s = [0.0; 2];
    let mut meas_m = world.x_m;
    let mut meas_s = world.x_s;
    let mut deck_z = config.platform.deck_height_m;
    let mut inbox_buf: Vec<GoalMessage> = Vec::new();
    let mut landing_allowed = f64::NAN;
    let mut touchdown = None;
    let mut end_step = schedule.steps;

    for i in 0..schedule.steps {
        let t = schedule.time_secs(i);
        let t_wave = world.t_wave_secs(t);

        if schedule.senses(i) {
            sense(&mut world, &mut meas_m, &mut meas_s, &mut deck_z);
        }

        // Platform period.
        if schedule.is_due(AgentKind::Platform, i) {
            to_platform.receive(t, &mut inbox_buf);
            for m in inbox_buf.drain(..) {
                let _ = platform.receive(&m);
            }
            let measured = world.carrier_measurement(&meas_s);
            let d = platform_period(
                config,
                &mut platform,
                multirotor.phase(),
                [t, t_wave],
                &measured,
                observer,
            );
            u_s = d.input;
            to_multirotor.send(t, d.message);
        }

        // Multirotor period (none once it sits on the deck with its motors off).
        if schedule.is_due(AgentKind::Multirotor, i) && !world.is_settling() {
            to_multirotor.receive(t, &mut inbox_buf);
            for m in inbox_buf.drain(..) {
                let _ = multirotor.receive(&m);
            }
            if observer.wants_instance(AgentKind::Multirotor, t) {
                multirotor.capture_next_solve();
            }
            if mc.track_deck_heave {
                multirotor.set_deck_heave(deck_z - config.platform.deck_height_m);
                multirotor.set_deck_tilt(TiltingPad::tilt_rad(world.plane().attitude));
            }
            let d = multirotor.step(t, t_wave, &meas_m);
            if let Some(mut inst) = multirotor.take_captured() {
                if let Some(src) = &mut inst.source {
                    src.seed = Some(config.seed);
                }
                observer.instance(inst);
            }
            u_m = d.input;
            to_platform.send(t, d.message);
            if d.phase == LandingPhase::Descent && landing_allowed.is_nan() {
                landing_allowed = t;
            }
            if let Some(reason) = d.abort {
                observer.abort(t, reason);
            }
            let us = multirotor
                .stats()
                .times_secs
                .last()
                .map_or(f64::NAN, |s| s * 1e6);
            observer.multirotor_solve(t, &d.predicted_positions, us, d.source);
            if multirotor.gave_up().is_some() {
                end_step = i;
                break;
            }
        }

        // At sea: the oracle follows the vessel, the predictor takes the deck's measurements.
        if let Some(live) = &live_deck {
            keep_live(live, &mut world, t_wave);
        }

        // Online learning: the platform measures its own tilt.
        if let Some(m) = &gp_map
            && config.gp.online
        {
            learn_online(m, &schedule, i, &mut world, t_wave);
        }

        if schedule.samples(i) {
            observer.sample(&world.sample(
                t,
                multirotor.goal(),
                platform.goal(),
                multirotor.phase(),
            ));
        }

        if let Some(td) = world.advance(t, &u_m, &u_s) {
            touchdown = Some(td);
            end_step = i + 1;
            break;
        }
    }
    let t_end = schedule.time_secs(end_step);
    observer.sample(&world.sample(
        t_end,
        multirotor.goal(),
        platform.goal(),
        multirotor.phase(),
    ));

    Ok(trial_result(
        &world,
        touchdown.as_ref(),
        t_end,
        (&multirotor, &platform),
        [&to_platform, &to_multirotor],
        landing_allowed,
    ))
}

/// The metrics of a trial of [`run_trial`] that ended at `t_end` (s): the world's part,
/// the agents' (solves, aborts, λ) and the links'.
fn trial_result(
    world: &World,
    touchdown: Option<&Touchdown>,
    t_end: f64,
    (multirotor, platform): (&MultirotorAgent, &PlatformAgent),
    [to_platform, to_multirotor]: [&SimChannel; 2],
    landing_allowed: f64,
) -> TrialResult {
    let (lambda_w, lambda_v) = platform.lambdas();
    let world_part = world.result(touchdown, t_end);
    let gave_up = multirotor.gave_up().filter(|_| touchdown.is_none());
    TrialResult {
        outcome: if gave_up.is_some() {
            Outcome::GaveUp
        } else {
            world_part.outcome
        },
        gave_up,
        stale_goal_periods: multirotor.stale_periods(),
        landing_allowed_secs: landing_allowed,
        aborts: multirotor.aborts(),
        multirotor_solves: SolveTimeSummary::from_stats(multirotor.stats()),
        platform_solves: SolveTimeSummary::from_stats(platform.stats()),
        messages_to_platform: to_platform.stats(),
        messages_to_multirotor: to_multirotor.stats(),
        messages_rejected: multirotor.inbox().rejected_out_of_order
            + multirotor.inbox().rejected_outside
            + platform.inbox().rejected_out_of_order
            + platform.inbox().rejected_outside,
        messages_malformed: 0,
        messages_unknown_sender: 0,
        platform_lambdas: [lambda_w, lambda_v],
        platform_lambda_h: platform.lambda_h(),
        ..world_part
    }
}

/// The pose feedback of [`run_trial`]: what a receiver of the poses decodes (bit for bit
/// the distributed system's); a frame lost (realism `mocap`) leaves the last one in place.
fn sense(world: &mut World, meas_m: &mut [f64; MR_NX], meas_s: &mut [f64; 3], deck_z: &mut f64) {
    let [m, s] = world.sense().map(|p| p.map(Pose::as_received));
    if let Some(m) = m {
        *meas_m = multirotor_state_of(&m);
    }
    if let Some(s) = s {
        *meas_s = carrier_state_of(&s);
        *deck_z = s.position_m[2];
    }
}

/// One platform period of [`run_trial`] at `[t, t_wave]` (trial and wave clocks, s): the
/// solve on the measured carrier state, the instance capture and the observer's report.
fn platform_period(
    config: &TrialConfig,
    platform: &mut PlatformAgent,
    multirotor_phase: LandingPhase,
    [t, t_wave]: [f64; 2],
    meas_s: &[f64],
    observer: &mut dyn TrialObserver,
) -> PlatformDecision {
    if observer.wants_instance(AgentKind::Platform, t) {
        platform.capture_next_solve(t_wave);
    }
    let d = platform.step(t, meas_s);
    if let Some(mut inst) = platform.take_captured() {
        inst.source = Some(InstanceSource {
            strategy: Some(config.strategy.name().into()),
            seed: Some(config.seed),
            phase: Some(phase_name(multirotor_phase).into()),
            note: None,
        });
        observer.instance(inst);
    }
    let us = platform
        .stats()
        .times_secs
        .last()
        .map_or(f64::NAN, |s| s * 1e6);
    observer.platform_solve(t, &d.predicted_positions, us, d.source);
    d
}

/// Online learning on step `i` of [`run_trial`]: the platform measures its own tilt when
/// the schedule says so, and the map is reconditioned on its period.
/// One step of a [`LiveDeckMap`] at wave-clock time `t_wave`.
fn keep_live(live: &LiveDeckMap, world: &mut World, t_wave: f64) {
    match live {
        LiveDeckMap::Oracle(oracle) => oracle.set_pose(world.vessel_pose()),
        LiveDeckMap::Forecast(forecast) => {
            if forecast.is_due(t_wave) {
                forecast.observe(t_wave, world.measure_deck());
            }
        }
    }
}

fn learn_online(map: &GpMap, schedule: &Schedule, i: u64, world: &mut World, t_wave: f64) {
    if schedule.samples_tilt(i) {
        let (q, tilt_sq) = world.measure_tilt();
        map.observe(q, t_wave, tilt_sq);
    }
    if schedule.reconditions(i) {
        // A rejected measurement only leaves the map as it was.
        let _ = map.recondition();
    }
}

fn phase_name(phase: LandingPhase) -> &'static str {
    match phase {
        LandingPhase::Approach => "approach",
        LandingPhase::Descent => "descent",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_s_last_and_next_due_steps_agree_with_a_scan() {
        let mut config = TrialConfig::default();
        config.multirotor.mpc.start_offset_secs = 0.007;
        config.platform.mpc.start_offset_secs = 0.0;
        let s = Schedule::of(&config);
        for agent in [AgentKind::Multirotor, AgentKind::Platform] {
            for i in 0..400 {
                let last = (0..=i).rev().find(|&j| s.is_due(agent, j));
                assert_eq!(s.last_due(agent, i), last, "{agent:?} last at {i}");
                let next = (i..).find(|&j| s.is_due(agent, j)).unwrap();
                assert_eq!(s.next_due(agent, i), next, "{agent:?} next at {i}");
            }
        }
        assert!(s.is_due(AgentKind::Multirotor, 7) && !s.is_due(AgentKind::Multirotor, 0));
        for i in 0..100 {
            assert_eq!(
                s.last_sense(i),
                (0..=i).rev().find(|&j| s.senses(j)).unwrap()
            );
        }
    }

    #[test]
    fn poses_come_at_exactly_240_hz_by_accumulated_time() {
        // 240 Hz on a 1 ms step: 4 or 5 steps apart, 2400 samples in 10 s (a period
        // rounded to 4 steps gave 2500), the k-th on step ⌈k / 0.24⌉.
        let s = Schedule::of(&TrialConfig::default());
        let steps: Vec<u64> = (0..100_000).filter(|&i| s.senses(i)).collect();
        assert_eq!(steps.len(), 24_000);
        assert_eq!(&steps[..7], &[0, 5, 9, 13, 17, 21, 25]);
        for (k, &i) in steps.iter().enumerate() {
            assert_eq!(i, (k as u64 * 25).div_ceil(6), "sample {k}");
            assert_eq!(s.sensing().step_of(k as u64), i);
            assert!(s.sensing().time_of(k as u64) <= s.time_secs(i) + 1e-12);
        }
        for i in 0..2000 {
            assert_eq!(
                s.last_sense(i),
                (0..=i).rev().find(|&j| s.senses(j)).unwrap(),
                "step {i}"
            );
            assert_eq!(
                s.sensing().next_due(i),
                (i..).find(|&j| s.senses(j)).unwrap()
            );
        }
        // Rates that divide the step keep their whole periods (the MPCs: 20 and 100 steps).
        let mr: Vec<u64> = (0..1000)
            .filter(|&i| s.is_due(AgentKind::Multirotor, i))
            .collect();
        assert_eq!(mr, (0..50).map(|k| 20 * k).collect::<Vec<_>>());
        let pf: Vec<u64> = (0..1000)
            .filter(|&i| s.is_due(AgentKind::Platform, i))
            .collect();
        assert_eq!(pf, (0..10).map(|k| 5 + 100 * k).collect::<Vec<_>>());
        // Faster than the step: every step.
        let fast = Periodic::new(5000.0, 1e-3, 3);
        assert!((3..50).all(|i| fast.is_due(i)) && !fast.is_due(2));
    }
}
