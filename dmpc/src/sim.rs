//! The kinematic simulator (SPEC 8): both vehicles and the pad on a fixed step, each MPC
//! at its own rate with its command held in between (zero-order hold), pose feedback at
//! 240 Hz with noise, the goal messages through seeded [`SimChannel`]s, touchdown on the
//! tilted pad plane, and the per-trial metrics.

use std::rc::Rc;

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::agent::{
    AbortReason, CommandSource, LandingPhase, MultirotorAgent, PlatformAgent, SolveStats,
};
use crate::channel::{AgentKind, Channel, ChannelStats, GoalMessage, SimChannel, standard_normal};
use crate::config::TrialConfig;
use crate::instance::{InstanceSource, OcpInstance};
use crate::models::multirotor::NX as MR_NX;
use crate::models::{PadPlane, ServoPad, TiltingPad};
use crate::tilt::{GpMap, TiltMap, WaveModel};

/// Why a trial could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// A GP strategy was asked for without a GP map.
    #[error("strategy `{0}` needs a GP map (a model file, or one trained with train-gp)")]
    MissingGp(&'static str),
    /// The GP map could not be built.
    #[error("GP map: {0}")]
    Gp(#[from] gp::GpError),
    /// An agent's solver could not be set up.
    #[error("{agent} MPC set-up: {source}")]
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
        }
    }
}

/// The outcome of a touchdown on the pad (SPEC 8): [`Outcome::TooFast`] if the vertical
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

/// The `q`-th quantile (0..1) of sorted data, linear interpolation.
#[must_use]
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos - pos.floor());
    if i + 1 < sorted.len() {
        sorted[i] * (1.0 - frac) + sorted[i + 1] * frac
    } else {
        sorted[i]
    }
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

/// Every per-trial metric of SPEC 8.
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
    /// Messages the inboxes rejected (stale/out of order/outside the arena).
    pub messages_rejected: u64,
    /// `(λ_w, λ_v)` the platform used.
    pub platform_lambdas: [f64; 2],
    /// Simulated duration, s.
    pub sim_duration_secs: f64,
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
    /// solve's OCP as an instance file (SPEC 10), handed to [`Self::instance`].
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
    let map: Rc<dyn TiltMap> = if strategy.uses_gp() {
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
    let arena = pc.model.arena_half_width;
    let multirotor = MultirotorAgent::new(mc, strategy, z_d, arena, Some(Rc::clone(&map)))
        .map_err(|source| SimError::Solver {
            agent: "multirotor",
            source,
        })?;
    let platform = PlatformAgent::new(
        pc,
        strategy,
        mc.stale_after_secs,
        Some(Rc::clone(&map)),
        weights_map,
        data_box,
    )
    .map_err(|source| SimError::Solver {
        agent: "platform",
        source,
    })?;
    Ok(Agents {
        multirotor,
        platform,
        gp_map,
    })
}

/// The trial's wave-clock offset, s: drawn uniformly over one period from the seed
/// (the first draw of the trial's seed stream, SPEC 8) or the configured fixed offset.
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
    let strategy = config.strategy;
    let wave: WaveModel = config.wave.model;
    let pad_model: TiltingPad = config.pad.clone();
    let mut seeds = ChaCha8Rng::seed_from_u64(config.seed);
    let wave_offset = draw_wave_offset(config, &mut seeds);
    let mut noise = Noise {
        rng: ChaCha8Rng::seed_from_u64(seeds.random::<u64>()),
    };
    let mut to_platform = SimChannel::new(config.channel.clone(), seeds.random::<u64>());
    let mut to_multirotor = SimChannel::new(config.channel.clone(), seeds.random::<u64>());

    let Agents {
        mut multirotor,
        mut platform,
        gp_map,
    } = build_agents(config, map_choice)?;
    let pc = &config.platform;
    let mc = &config.multirotor;
    let z_d = pc.deck_height_m;
    let arena = pc.model.arena_half_width;

    let dt = config.sim_dt_secs;
    let steps = (config.time_limit_secs / dt).ceil() as u64;
    let period = |rate_hz: f64| ((1.0 / rate_hz) / dt).round().max(1.0) as u64;
    let (mr_period, pf_period) = (period(mc.mpc.rate_hz), period(pc.mpc.rate_hz));
    let (mr_offset, pf_offset) = (
        (mc.mpc.start_offset_secs / dt).round() as u64,
        (pc.mpc.start_offset_secs / dt).round() as u64,
    );
    let sense_period = period(config.sensing.rate_hz);
    let sample_period = period(SAMPLE_RATE_HZ);
    let tilt_sample_period = period(1.0 / config.gp.sample_period_secs);
    let recondition_period = period(1.0 / config.gp.recondition_period_secs);

    // World state.
    let mut x_m = [0.0; MR_NX];
    x_m[..3].copy_from_slice(&mc.start_m);
    let mut x_s = pc.start;
    let mut pad = [0.0_f64; 2];
    // The firmware's frames, when the configuration asks for them.
    let mut servo = pad_model.servo_frames.then(ServoPad::new);
    let mut u_m = mc.model.hover_input();
    let mut u_s = [0.0; 2];
    let mut meas_m = x_m;
    let mut meas_s = x_s;
    let mut inbox_buf: Vec<GoalMessage> = Vec::new();

    let sense = |noise: &mut Noise, x_m: &[f64; MR_NX], x_s: &[f64; 3]| {
        let s = &config.sensing;
        let mut m = *x_m;
        for i in 0..3 {
            m[i] += noise.normal(s.position_noise_m);
            m[3 + i] += noise.normal(s.velocity_noise_m_s);
        }
        m[6] += noise.normal(s.attitude_noise_rad);
        m[7] += noise.normal(s.attitude_noise_rad);
        let mut p = *x_s;
        p[0] += noise.normal(s.position_noise_m);
        p[1] += noise.normal(s.position_noise_m);
        p[2] += noise.normal(s.attitude_noise_rad);
        (m, p)
    };

    let plane_of = |x_s: &[f64; 3], pad: [f64; 2]| PadPlane {
        centre: [x_s[0], x_s[1], z_d],
        heading_rad: x_s[2],
        attitude: pad,
    };

    let mut linear_energy = 0.0;
    let mut rotational_energy = 0.0;
    let mut distance = 0.0;
    let mut landing_allowed = f64::NAN;
    let mut outcome = Outcome::TimedOut;
    let mut touchdown = None::<([f64; 3], [f64; 2], f64, f64, f64)>;
    let mut end_step = steps;
    let half_side = 0.5 * pad_model.side_m;

    for i in 0..steps {
        let t = i as f64 * dt;
        let t_wave = t + wave_offset;

        if i % sense_period == 0 {
            (meas_m, meas_s) = sense(&mut noise, &x_m, &x_s);
        }

        // Platform period.
        if i >= pf_offset && (i - pf_offset) % pf_period == 0 {
            to_platform.receive(t, &mut inbox_buf);
            for m in inbox_buf.drain(..) {
                platform.receive(&m);
            }
            if observer.wants_instance(AgentKind::Platform, t) {
                platform.capture_next_solve(t_wave);
            }
            let d = platform.step(t, &meas_s);
            if let Some(mut inst) = platform.take_captured() {
                inst.source = Some(InstanceSource {
                    strategy: Some(strategy.name().into()),
                    seed: Some(config.seed),
                    phase: Some(phase_name(multirotor.phase()).into()),
                    note: None,
                });
                observer.instance(inst);
            }
            u_s = d.input;
            to_multirotor.send(t, d.message);
            let us = platform
                .stats()
                .times_secs
                .last()
                .map_or(f64::NAN, |s| s * 1e6);
            observer.platform_solve(t, &d.predicted_positions, us, d.source);
        }

        // Multirotor period.
        if i >= mr_offset && (i - mr_offset) % mr_period == 0 {
            to_multirotor.receive(t, &mut inbox_buf);
            for m in inbox_buf.drain(..) {
                multirotor.receive(&m);
            }
            if observer.wants_instance(AgentKind::Multirotor, t) {
                multirotor.capture_next_solve();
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
        }

        // Online learning: the platform measures its own tilt.
        if let Some(m) = &gp_map
            && config.gp.online
        {
            if i % tilt_sample_period == 0 {
                let tilt = TiltingPad::tilt_rad(pad).to_degrees()
                    + noise.normal(config.sensing.tilt_noise_deg);
                m.observe([x_s[0], x_s[1]], t_wave, tilt.to_radians().powi(2));
            }
            if i > 0 && i % recondition_period == 0 {
                // A rejected measurement only leaves the map as it was.
                let _ = m.recondition();
            }
        }

        if i % sample_period == 0 {
            observer.sample(&sample(
                t,
                &x_m,
                &x_s,
                pad,
                &multirotor,
                &platform,
                plane_of(&x_s, pad),
                mc.feet_offset_m,
            ));
        }

        // Integrate one step.
        let plane_before = plane_of(&x_s, pad);
        let mut xn = [0.0; MR_NX];
        mc.model.step(&x_m, &u_m, dt, &mut xn);
        x_m = xn;
        let mut sn = [0.0; 3];
        pc.model.step(&x_s, &u_s, dt, &mut sn);
        sn[0] = sn[0].clamp(-arena, arena);
        sn[1] = sn[1].clamp(-arena, arena);
        distance += (sn[0] - x_s[0]).hypot(sn[1] - x_s[1]);
        x_s = sn;
        let command = [wave.pitch_deg(x_s[0], t_wave + dt).to_radians(), 0.0];
        let pad_next = match servo.as_mut() {
            Some(servo) => {
                // The host sends the wave's command every step (a non-finite one is not
                // sent); the firmware moves in whole frames.
                servo.command_rad(command[0], command[1]).ok();
                servo.advance_secs(dt);
                servo.position_rad()
            }
            None => pad_model.step(pad, command, dt),
        };
        let rate = [(pad_next[0] - pad[0]) / dt, (pad_next[1] - pad[1]) / dt];
        pad = pad_next;
        linear_energy += 0.5 * pc.model.mass_kg * u_s[0] * u_s[0] * dt;
        rotational_energy += pad_model.rotational_energy(rate) * dt;

        // Touchdown.
        let plane = plane_of(&x_s, pad);
        let feet = [x_m[0], x_m[1], x_m[2] - mc.feet_offset_m];
        let surface = plane.height_at(feet[0], feet[1]);
        let on_pad_point = [feet[0], feet[1], surface];
        let local = plane.to_pad_frame(on_pad_point);
        let inside = local[0].abs() <= half_side && local[1].abs() <= half_side;
        if inside && feet[2] <= surface {
            let surface_rate = (surface - plane_before.height_at(feet[0], feet[1])) / dt;
            let speed = surface_rate - x_m[5];
            let tilt = TiltingPad::tilt_rad(pad);
            outcome = classify_touchdown(&config.touchdown, speed, tilt);
            touchdown = Some((on_pad_point, [local[0], local[1]], speed, tilt, t + dt));
            end_step = i + 1;
            break;
        } else if !inside && feet[2] <= z_d {
            outcome = Outcome::MissedPad;
            let tilt = TiltingPad::tilt_rad(pad);
            touchdown = Some((feet, [local[0], local[1]], -x_m[5], tilt, t + dt));
            end_step = i + 1;
            break;
        }
    }
    let t_end = end_step as f64 * dt;
    observer.sample(&sample(
        t_end,
        &x_m,
        &x_s,
        pad,
        &multirotor,
        &platform,
        plane_of(&x_s, pad),
        mc.feet_offset_m,
    ));

    let nan3 = [f64::NAN; 3];
    let (world, local, speed, tilt, t_td) =
        touchdown.unwrap_or((nan3, [f64::NAN; 2], f64::NAN, f64::NAN, f64::NAN));
    let (lambda_w, lambda_v) = platform.lambdas();
    Ok(TrialResult {
        strategy: strategy.name().to_owned(),
        seed: config.seed,
        platform_start: [pc.start[0], pc.start[1]],
        wave_amplitude_deg: wave.amplitude_deg,
        wave_offset_secs: wave_offset,
        outcome,
        success: outcome.is_success(),
        touchdown_tilt_deg: tilt.to_degrees(),
        touchdown_time_secs: t_td,
        touchdown_world_m: world,
        touchdown_pad_m: local,
        touchdown_speed_m_s: speed,
        landing_allowed_secs: landing_allowed,
        aborts: multirotor.aborts(),
        mean_linear_energy_j: linear_energy / t_end.max(dt),
        mean_rotational_energy_j: rotational_energy / t_end.max(dt),
        platform_distance_m: distance,
        multirotor_solves: SolveTimeSummary::from_stats(multirotor.stats()),
        platform_solves: SolveTimeSummary::from_stats(platform.stats()),
        messages_to_platform: to_platform.stats(),
        messages_to_multirotor: to_multirotor.stats(),
        messages_rejected: multirotor.inbox().rejected_out_of_order
            + multirotor.inbox().rejected_outside
            + platform.inbox().rejected_out_of_order
            + platform.inbox().rejected_outside,
        platform_lambdas: [lambda_w, lambda_v],
        sim_duration_secs: t_end,
    })
}

fn phase_name(phase: LandingPhase) -> &'static str {
    match phase {
        LandingPhase::Approach => "approach",
        LandingPhase::Descent => "descent",
    }
}

#[allow(clippy::too_many_arguments)]
fn sample(
    t: f64,
    x_m: &[f64; MR_NX],
    x_s: &[f64; 3],
    pad: [f64; 2],
    multirotor: &MultirotorAgent,
    platform: &PlatformAgent,
    plane: PadPlane,
    feet_offset_m: f64,
) -> Sample {
    Sample {
        t_secs: t,
        multirotor: *x_m,
        platform: *x_s,
        pad,
        tilt_deg: TiltingPad::tilt_rad(pad).to_degrees(),
        height_above_deck_m: x_m[2] - feet_offset_m - plane.height_at(x_m[0], x_m[1]),
        multirotor_goal: multirotor.goal(),
        platform_goal: platform.goal(),
        phase: multirotor.phase(),
    }
}
