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

mod agents;
mod error;
mod metrics;
mod observer;
mod outcome;
mod schedule;
mod sea_maps;
mod seeds;
mod world;

pub use agents::{Agents, MapChoice, build_agents, online_start};
pub use error::SimError;
pub use metrics::{SolveTimeSummary, TrialResult};
pub use observer::{NoObserver, Sample, Trace, Traced, TrialObserver};
pub use outcome::{Outcome, Touchdown, classify_touchdown};
pub use schedule::{Periodic, Schedule};
pub use sea_maps::deck_record_of_trial;
pub use seeds::{TrialSeeds, wave_offset_secs};
pub use world::World;

use crate::agent::{LandingPhase, MultirotorAgent, PlatformAgent, PlatformDecision};
use crate::channel::{AgentKind, Channel, GoalMessage, SimChannel};
use crate::config::TrialConfig;
use crate::instance::InstanceSource;
use crate::models::TiltingPad;
use crate::models::multirotor::NX as MR_NX;
use crate::sea::maps::LiveDeckMap;
use crate::tilt::GpMap;
use crate::wire::{Pose, roll_pitch_yaw_of};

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

/// Online learning on step `i` of [`run_trial`]: the platform measures its own tilt when
/// the schedule says so, and the map is reconditioned on its period.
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
