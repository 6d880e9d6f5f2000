//! The hardware trial loop ([`run_hw_loop`]): the simulator's two agents with their I/O
//! through the hardware traits. Where the trial phase's commands come from is a
//! [`Commander`] (`super::commander`): both agents in this process ([`LocalAgents`],
//! `run --hw`, [`run_hw_trial`]) or the agent processes over zenoh
//! (`super::remote::RemoteAgents`, `world --hw`, feature `zenoh`). Everything here is the
//! loop's, the same for both; the devices are a [`Devices`] of one `R: RigParts`
//! (`super::rig`), pre-flight is `super::preflight`, what the run reports `super::report`.
//!
//! Each control period (`hw.control_period_secs` = `Δt`, the multirotor's MPC period) at
//! host time `t`:
//! 1. drain the [`PoseSource`](hw::pose::PoseSource); each body's velocity is the
//!    first-order-filtered finite difference of its positions (`v ← v + α (Δp/Δt − v)`,
//!    `α = Δt / (τ + Δt)`), its roll and pitch (multirotor) or heading (carrier) come from
//!    the quaternion;
//! 2. the watchdogs: Ctrl-C (the abort flag), pose age of either body, pad silence, the
//!    commander's ([`Commander::watch`]: a remote agent lost), geofence (multirotor in x,
//!    y, z; carrier in x, y), link errors, consecutive solver failures, the trial's time
//!    limit (`time_limit_secs`, trial time) and the run's (`hw.max_duration_secs`, take-off
//!    included);
//! 3. the phase: take-off (the safe action's altitude law, [`safe_hold_input`], on a
//!    reference that climbs at `v_max = takeoff_speed_m_s` and brakes at 1 m/s² into the
//!    start altitude, `ż_ref = min(v_max, √(2 (z_start − z_ref)))`), the trial (the
//!    commander's commands; the pad plays the wave
//!    `θ(q_x, t) = A (q_x + b) sin(π (T0 + t + q_x))` of MODEL.md §3 at the carrier's
//!    measured `q_x`, one period ahead), or the abort path;
//! 4. send: `u = [φ_c, θ_c, T]` through [`Crazyflie::send`](hw::crazyflie::Crazyflie::send)
//!    (clamped, thrust mapped by the [`hw::crazyflie::ThrustMap`], a yaw rate `−2 ψ` holds
//!    yaw at 0), the carrier's `(v, ω)` through
//!    [`GroundRobot::command`](hw::ground::GroundRobot::command) at the platform's rate
//!    (clamped, with its watchdog), the pad's angles through
//!    [`Pad::set_tilt`](hw::Pad::set_tilt) (clamped to ±60°, 0.5° grid);
//! 5. sleep until `t + Δt` on the [`Clock`] (the simulated world integrates then).
//!
//! The pad attitude the loop believes is the firmware's own servo model
//! ([`ServoPad`]) fed with the targets the pad acknowledged. The surface below the feet is
//! the pad's plane (MODEL.md §2.3) at that attitude, centred at the carrier's `(q_x, q_y,
//! z_d)`. Touchdown is the feet (`l_f` below the multirotor's reference point) within
//! `touchdown_height_m` of that surface inside the pad's footprint (`|x|, |y| ≤ s/2` in the
//! pad's frame): the thrust is cut (one zero-thrust setpoint, then disarm), the pad
//! commanded level, the robot stopped, and the touchdown classified as in the simulator
//! ([`classify_touchdown`]) by its speed relative to the surface and the pad's tilt.
//!
//! The abort path, on the first fault: no more SET_TILT; the pad is commanded level
//! (NEUTRAL, retried at most three times, 0.5 s apart, if it fails: the firmware levels
//! by itself 0.5 s after its last SET_TILT), the robot stopped, and the multirotor — under
//! the `hold` policy — goes to the holding altitude above the fault's x-y position (clamped
//! into the geofence),
//!
//! ```text
//! z_hold = z_d + max(h_d + 0.02, l_f + ½ s sin φ̄ + c_d)
//! ```
//!
//! with `φ̄` the largest tilt the trial can command
//! ([`HwTrialConfig::max_commanded_tilt_rad`]), so the feet clear the pad's raised edge by
//! `c_d` whatever its attitude at the fault ([`safe_hold_input`]); once settled there
//! (within 5 cm, `|v_z| < 0.1` m/s), it holds for `abort_hold_secs`, then lands in place at
//! `land_speed_m_s` on whatever is below it (the level pad or the floor); under `land` it
//! lands in place at once. A second Ctrl-C, poses lost during the abort, a Crazyflie link
//! that stays down, or an abort that outlasts `abort_timeout_secs` stops the motors at
//! once (emergency stop).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use dmpc::agent::safe_hold_input;
use dmpc::models::multirotor::NX as MR_NX;
use dmpc::models::servo_pad::ServoPad;
use dmpc::models::{PadPlane, TiltingPad};
use dmpc::sim::{MapChoice, classify_touchdown, wave_offset_secs};
use hw::HwError;
use hw::error::display_chain;

use super::config::{AbortPolicy, HwTrialConfig};
use super::poses::{BODY_NAMES, BodyEstimate, drain};
use super::preflight::checks;

pub use super::commander::{
    AgentsSummary, Commander, LocalAgents, Measured, PeriodCommands, TrialPeriod,
};
pub use super::preflight::preflight;
pub use super::report::{
    AbortReport, Fault, HwRunError, HwTrialResult, Preflight, RunEnd, Sent, Touchdown,
};
pub use super::rig::{Clock, Devices, Rig, RigParts, WallClock};

/// The loop's state between periods.
struct Run<'a> {
    config: &'a HwTrialConfig,
    fault: Option<(Fault, f64)>,
    abort: Option<AbortReport>,
    touchdown: Option<Touchdown>,
    pad_level_pending: bool,
    /// NEUTRAL attempts that failed, and when the last one was made (host time).
    neutral_failures: u32,
    last_neutral_try: f64,
    last_pad_ack: f64,
    cf_errors: u32,
    ground_errors: u32,
    sent: Sent,
}

impl Run<'_> {
    fn raise(&mut self, fault: Fault, now: f64) {
        if self.fault.is_none() {
            tracing::warn!(t = now, %fault, "fault: abort");
            self.fault = Some((fault, now));
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Takeoff {
        z_ref: f64,
    },
    Trial,
    /// `settled`: since when the multirotor has been within 5 cm of the holding altitude
    /// with |v_z| < 0.1 m/s.
    AbortHold {
        settled: Option<f64>,
        xy: [f64; 2],
    },
    AbortLand {
        z_ref: f64,
        xy: [f64; 2],
    },
    Done,
}

/// Runs pre-flight, then the trial with its watchdogs and abort path, and leaves the
/// multirotor disarmed (or stopped), the pad level and the robot stopped: `run --hw`, both
/// agents in this process ([`LocalAgents`] on [`run_hw_loop`]).
///
/// # Errors
/// [`HwRunError`] for a failed pre-flight check or set-up; once armed, every fault ends
/// in the abort path and a result.
pub fn run_hw_trial<R: RigParts>(
    config: &HwTrialConfig,
    map: &MapChoice,
    rig: &mut Devices<R>,
    abort_flag: &AtomicBool,
) -> Result<HwTrialResult, HwRunError> {
    config.validate()?;
    let mut agents = LocalAgents::new(config, map)?;
    run_hw_loop(config, rig, abort_flag, &mut agents)
}

/// The hardware loop with its commands from `agents`: pre-flight, [`Commander::ready`],
/// arming, take-off, the trial, the abort path (see the module's documentation).
///
/// The phases are a state machine (`Phase`): each period (`period`) runs the watchdogs,
/// enters the abort path on a new fault (`enter_abort`), then the current phase's function
/// (`takeoff`, `trial_period` with its touchdown check `touched_down`, `abort_hold`,
/// `abort_land`), which returns the commands to send and the next phase.
///
/// # Errors
/// [`HwRunError`] for a failed pre-flight check, set-up, or agents not ready; once armed,
/// every fault ends in the abort path and a result.
pub fn run_hw_loop<R: RigParts, A: Commander + ?Sized>(
    config: &HwTrialConfig,
    rig: &mut Devices<R>,
    abort_flag: &AtomicBool,
    agents: &mut A,
) -> Result<HwTrialResult, HwRunError> {
    config.validate()?;
    // Pre-flight.
    let (pre, est) = checks(config, rig)?;
    agents.ready()?;

    let mut lp = Loop::new(config, rig.clock.now(), est);
    rig.crazyflie
        .arm()
        .map_err(|e| HwRunError::Crazyflie(format!("arming: {}", display_chain(&e))))?;
    lp.run.sent.setpoints += 1;

    let period_secs = config.hw.control_period_secs;
    let mut next = lp.t_begin;
    loop {
        if period(&mut lp, rig, abort_flag, agents) == Flow::Stop {
            break;
        }
        next += period_secs;
        if next < rig.clock.now() {
            lp.run.sent.overruns += 1;
            next = rig.clock.now(); // overrun: do not try to catch up
        }
        rig.clock.sleep_until(next);
    }
    Ok(finish(lp, rig, pre, agents))
}

/// Whether the loop goes on after a step of a period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Flow {
    /// On to the next step (or period).
    Go,
    /// Leave the loop now (an emergency stop, or the phase is [`Phase::Done`]).
    Stop,
}

/// The loop's state across periods: its bookkeeping ([`Run`]), the pose estimates, the
/// host's pad model, the phase and the trial's clock.
struct Loop<'a> {
    run: Run<'a>,
    est: [BodyEstimate; 2],
    servo: ServoPad,
    phase: Phase,
    /// Host time of arming (the run's start).
    t_begin: f64,
    /// Host time the trial phase started (NaN before).
    trial_start: f64,
    /// Trial time the landing logic first descended.
    landing_allowed: Option<f64>,
    /// Trial periods so far.
    k_trial: u64,
    /// The pad surface's height below the feet in the previous period.
    prev_surface: Option<f64>,
    /// Host time of the previous period.
    last_time: f64,
    /// The abort path's holding altitude, m ([`HwTrialConfig::abort_holding_altitude_m`]).
    z_hold: f64,
    /// The trial's wave clock offset, s.
    wave_offset: f64,
}

impl<'a> Loop<'a> {
    /// The state at arming, host time `t_begin`, from pre-flight's pose estimates.
    fn new(config: &'a HwTrialConfig, t_begin: f64, est: [BodyEstimate; 2]) -> Self {
        let tc = &config.trial;
        let servo = ServoPad::new();
        let run = Run {
            config,
            fault: None,
            abort: None,
            touchdown: None,
            pad_level_pending: false,
            neutral_failures: 0,
            last_neutral_try: f64::NEG_INFINITY,
            last_pad_ack: t_begin,
            cf_errors: 0,
            ground_errors: 0,
            sent: Sent::default(),
        };
        Self {
            run,
            est,
            servo,
            phase: Phase::Takeoff {
                z_ref: f64::NAN, // set from the first pose
            },
            t_begin,
            trial_start: f64::NAN,
            landing_allowed: None,
            k_trial: 0,
            prev_surface: None,
            last_time: t_begin,
            z_hold: config.abort_holding_altitude_m(),
            wave_offset: wave_offset_secs(tc),
        }
    }
}

/// What the loop measures in one period (from the pose estimates and the pad model).
#[derive(Debug, Clone, Copy)]
struct Sensed {
    /// The multirotor's state `[p, v, φ, θ]`.
    x_m: [f64; MR_NX],
    /// The multirotor's yaw, rad.
    yaw_m: f64,
    /// The carrier's `[p_x, p_y, ψ]`.
    x_s: [f64; 3],
    /// The multirotor's feet, world.
    feet: [f64; 3],
    /// The pad surface's height below the feet.
    surface: f64,
    /// The point below the feet in the pad's frame.
    local: [f64; 3],
    /// Whether the feet are over the pad's footprint.
    inside: bool,
    /// The surface's vertical speed below the feet.
    surface_rate: f64,
}

/// What a phase's period sends, and the phase that follows.
#[derive(Debug, Clone, Copy)]
struct Step {
    /// The multirotor's `[φ_c, θ_c, T]`, if a setpoint is sent.
    u_m: Option<[f64; 3]>,
    /// `Some(angles)`: SET_TILT; `None`: NEUTRAL if a levelling is pending.
    pad_cmd: Option<[f64; 2]>,
    /// The next period's phase.
    next: Phase,
}

impl Step {
    /// Nothing to send; `next` follows.
    fn silent(next: Phase) -> Self {
        Self {
            u_m: None,
            pad_cmd: None,
            next,
        }
    }
}

/// One control period: poses, watchdogs, the abort transition, the phase, send.
fn period<R: RigParts, A: Commander + ?Sized>(
    lp: &mut Loop<'_>,
    rig: &mut Devices<R>,
    abort_flag: &AtomicBool,
    agents: &mut A,
) -> Flow {
    let config = lp.run.config;
    let pose = &config.hw.pose;
    let now = rig.clock.now();
    let dt_host = (now - lp.last_time).max(0.0);
    lp.last_time = now;
    let bodies = [pose.multirotor_body, pose.platform_body];
    if let Err(e) = drain(
        &mut rig.poses,
        bodies,
        &mut lp.est,
        now,
        pose.velocity_filter_secs,
    ) {
        lp.run.raise(
            Fault::StalePose {
                body: format!("pose source ({})", display_chain(&e)),
                age_secs: f64::INFINITY,
            },
            now,
        );
    }
    // The host's pad model advances on the host clock.
    lp.servo.advance_secs(dt_host);

    if watchdogs(lp, rig, abort_flag, agents, now) == Flow::Stop {
        return Flow::Stop;
    }
    let s = sense(lp, dt_host);
    enter_abort(lp, rig, agents, &s, now);

    // The phase's commands, and the transition.
    let phase = lp.phase;
    let step = match phase {
        Phase::Takeoff { z_ref } => takeoff(lp, &s, z_ref, now),
        Phase::Trial => trial_period(lp, rig, agents, &s, now),
        Phase::AbortHold { settled, xy } => abort_hold(lp, &s, settled, xy, now),
        Phase::AbortLand { z_ref, xy } => abort_land(lp, rig, &s, z_ref, xy),
        Phase::Done => Step::silent(Phase::Done),
    };
    lp.phase = step.next;
    send(lp, rig, &step, s.yaw_m, now)
}

/// The watchdogs: Ctrl-C, pose age, geofence, the run's duration, the abort's timeout,
/// pad silence, the commander's. [`Flow::Stop`] after an emergency stop.
fn watchdogs<R: RigParts, A: Commander + ?Sized>(
    lp: &mut Loop<'_>,
    rig: &mut Devices<R>,
    abort_flag: &AtomicBool,
    agents: &mut A,
    now: f64,
) -> Flow {
    let config = lp.run.config;
    let hw = &config.hw;
    let aborting = matches!(lp.phase, Phase::AbortHold { .. } | Phase::AbortLand { .. });
    if abort_flag.swap(false, Ordering::SeqCst) {
        if aborting {
            emergency(rig, &mut lp.run, "a second Ctrl-C during the abort", now);
            return Flow::Stop;
        }
        lp.run.raise(Fault::UserAbort, now);
    }
    for (i, e) in lp.est.iter().enumerate() {
        let age = e.age(now);
        if age > hw.max_pose_age_secs {
            if aborting && i == 0 {
                emergency(
                    rig,
                    &mut lp.run,
                    "multirotor poses lost during the abort",
                    now,
                );
                lp.phase = Phase::Done;
            }
            lp.run.raise(
                Fault::StalePose {
                    body: BODY_NAMES[i].into(),
                    age_secs: age,
                },
                now,
            );
        }
    }
    if lp.phase == Phase::Done {
        return Flow::Stop;
    }
    if !aborting {
        for (i, e) in lp.est.iter().enumerate() {
            if let Some((axis, value, range)) = hw.geofence.violation(e.position(), i == 0) {
                lp.run.raise(
                    Fault::Geofence {
                        body: BODY_NAMES[i].into(),
                        axis: axis.into(),
                        value,
                        range,
                    },
                    now,
                );
            }
        }
        if now - lp.t_begin >= hw.max_duration_secs {
            lp.run.raise(
                Fault::MaxDuration {
                    secs: hw.max_duration_secs,
                },
                now,
            );
        }
    } else if let Some((_, t_fault)) = lp.run.fault
        && now - t_fault > hw.abort_timeout_secs
    {
        emergency(rig, &mut lp.run, "the abort did not land in time", now);
        return Flow::Stop;
    }
    if now - lp.run.last_pad_ack > hw.max_pad_silence_secs && !lp.run.pad_level_pending {
        lp.run.raise(
            Fault::PadLink {
                reason: format!(
                    "no acknowledgement for {:.3} s (hw.max_pad_silence_secs)",
                    now - lp.run.last_pad_ack
                ),
            },
            now,
        );
    }
    let t_trial = (lp.phase == Phase::Trial).then_some(now - lp.trial_start);
    if let Some(fault) = agents.watch(now, t_trial) {
        lp.run.raise(fault, now);
    }
    Flow::Go
}

/// The measured states, and the pad's surface below the feet.
fn sense(lp: &mut Loop<'_>, dt_host: f64) -> Sensed {
    let config = lp.run.config;
    let tc = &config.trial;
    let m = &lp.est[0];
    let mut x_m = [0.0; MR_NX];
    x_m[..3].copy_from_slice(&m.position());
    x_m[3..6].copy_from_slice(&m.velocity);
    x_m[6] = m.rpy[0];
    x_m[7] = m.rpy[1];
    let yaw_m = m.rpy[2];
    let s = &lp.est[1];
    let sp = s.position();
    let x_s = [sp[0], sp[1], s.rpy[2]];
    let plane = PadPlane {
        centre: [x_s[0], x_s[1], tc.platform.deck_height_m],
        heading_rad: x_s[2],
        attitude: lp.servo.position_rad(),
    };
    let feet = [x_m[0], x_m[1], x_m[2] - tc.multirotor.feet_offset_m];
    let surface = plane.height_at(feet[0], feet[1]);
    let local = plane.to_pad_frame([feet[0], feet[1], surface]);
    let half_side = 0.5 * tc.pad.side_m;
    let inside = local[0].abs() <= half_side && local[1].abs() <= half_side;
    let surface_rate = lp
        .prev_surface
        .map_or(0.0, |p| (surface - p) / dt_host.max(1e-6));
    lp.prev_surface = Some(surface);
    Sensed {
        x_m,
        yaw_m,
        x_s,
        feet,
        surface,
        local,
        inside,
        surface_rate,
    }
}

/// The transition into the abort path on a new fault: the pad to level, the robot
/// stopped, the agents told, the multirotor to hold (or land) at the fault's x-y.
fn enter_abort<R: RigParts, A: Commander + ?Sized>(
    lp: &mut Loop<'_>,
    rig: &mut Devices<R>,
    agents: &mut A,
    s: &Sensed,
    now: f64,
) {
    let config = lp.run.config;
    let hw = &config.hw;
    let Some((fault, t_fault)) = lp.run.fault.clone() else {
        return;
    };
    if lp.run.abort.is_some() {
        return;
    }
    lp.run.abort = Some(AbortReport {
        reason: fault,
        t_secs: t_fault,
        policy: hw.abort_policy,
        holding_altitude_m: (hw.abort_policy == AbortPolicy::Hold).then_some(lp.z_hold),
        landed_at_m: None,
        emergency_stop: None,
        pad_level: false,
    });
    lp.run.pad_level_pending = true;
    stop_ground(rig, &mut lp.run, now);
    agents.aborting();
    // Hold the horizontal position of the fault (land in place); a position outside the
    // geofence is brought back to its edge first.
    let fence = &hw.geofence;
    let xy = [
        s.x_m[0].clamp(fence.x[0], fence.x[1]),
        s.x_m[1].clamp(fence.y[0], fence.y[1]),
    ];
    lp.phase = match hw.abort_policy {
        AbortPolicy::Hold => Phase::AbortHold { settled: None, xy },
        AbortPolicy::Land => Phase::AbortLand {
            z_ref: s.x_m[2],
            xy,
        },
    };
}

/// Take-off: the safe action's altitude law on a reference that climbs at
/// `takeoff_speed_m_s` and brakes at 1 m/s² into the start altitude
/// (`v_ref = min(v_max, sqrt(2 · 1 · (z_start − z_ref)))`); the trial starts once the
/// multirotor is there (within 5 cm, |v_z| < 0.1 m/s).
fn takeoff(lp: &mut Loop<'_>, s: &Sensed, z_ref: f64, now: f64) -> Step {
    let config = lp.run.config;
    let hw = &config.hw;
    let mc = &config.trial.multirotor;
    let start_z = mc.start_m[2];
    let x_m = &s.x_m;
    let z_ref = if z_ref.is_nan() { x_m[2] } else { z_ref };
    let braking = (2.0 * (start_z - z_ref).max(0.0)).sqrt();
    let vz = hw.takeoff_speed_m_s.min(braking);
    let az = if braking < hw.takeoff_speed_m_s && vz > 0.0 {
        -1.0
    } else {
        0.0
    };
    let z_ref = (z_ref + vz * hw.control_period_secs).min(start_z);
    let u_m = Some(safe_hold_input(&mc.model, x_m, None, [z_ref, vz, az]));
    lp.run.pad_level_pending = true;
    let mut next = Phase::Takeoff { z_ref };
    if (x_m[2] - start_z).abs() < 0.05 && x_m[5].abs() < 0.1 {
        next = Phase::Trial;
        lp.trial_start = now;
    }
    Step {
        u_m,
        pad_cmd: None,
        next,
    }
}

/// A period of the trial (the approach and the descent, the agents' commands): the
/// carrier's command, the pad's wave, the trial's time limit, then touchdown or a miss.
fn trial_period<R: RigParts, A: Commander + ?Sized>(
    lp: &mut Loop<'_>,
    rig: &mut Devices<R>,
    agents: &mut A,
    s: &Sensed,
    now: f64,
) -> Step {
    let config = lp.run.config;
    let tc = &config.trial;
    let period = config.hw.control_period_secs;
    let t = now - lp.trial_start;
    let t_wave = t + lp.wave_offset;
    let est = &lp.est;
    let bodies = [0, 1].map(|i| Measured {
        position_m: est[i].position(),
        orientation_wxyz: est[i]
            .last
            .map_or([1.0, 0.0, 0.0, 0.0], |s| s.orientation_wxyz),
        velocity_mps: est[i].velocity,
    });
    let c = agents.trial_period(&TrialPeriod {
        k: lp.k_trial,
        now,
        t,
        t_wave,
        x_m: &s.x_m,
        x_s: &s.x_s,
        bodies,
    });
    if let Some([v, omega]) = c.u_s {
        match rig.ground.command(secs(now), v, omega) {
            Ok(_) => {
                lp.run.sent.ground_commands += 1;
                lp.run.ground_errors = 0;
            }
            Err(e) => ground_error(&mut lp.run, &e, now),
        }
    }
    if c.descent && lp.landing_allowed.is_none() {
        lp.landing_allowed = Some(t);
    }
    if let Some(fault) = c.fault {
        lp.run.raise(fault, now);
    }
    if t >= tc.time_limit_secs {
        lp.run.raise(
            Fault::TimeLimit {
                secs: tc.time_limit_secs,
            },
            now,
        );
    }
    let pad_cmd = Some([
        tc.wave
            .model
            .pitch_deg(s.x_s[0], t_wave + period)
            .to_radians(),
        0.0,
    ]);
    lp.run.pad_level_pending = false;
    lp.k_trial += 1;
    if touched_down(lp, rig, s, t, now) {
        return Step::silent(Phase::Done);
    }
    Step {
        u_m: Some(c.u_m),
        pad_cmd,
        next: Phase::Trial,
    }
}

/// Touchdown: the feet within `touchdown_height_m` of the pad's surface inside its
/// footprint; the thrust cut, the pad levelled, the robot stopped, the touchdown
/// classified. A miss (the feet at deck height outside the footprint) is a fault.
fn touched_down<R: RigParts>(
    lp: &mut Loop<'_>,
    rig: &mut Devices<R>,
    s: &Sensed,
    t: f64,
    now: f64,
) -> bool {
    let config = lp.run.config;
    let tc = &config.trial;
    let height = s.feet[2] - s.surface;
    if s.inside && height <= config.hw.touchdown_height_m {
        let speed = s.surface_rate - s.x_m[5];
        let tilt = TiltingPad::tilt_rad(lp.servo.position_rad());
        lp.run.touchdown = Some(Touchdown {
            outcome: classify_touchdown(&tc.touchdown, speed, tilt),
            t_secs: now,
            trial_time_secs: t,
            tilt_deg: tilt.to_degrees(),
            world_m: [s.feet[0], s.feet[1], s.surface],
            pad_m: [s.local[0], s.local[1]],
            speed_m_s: speed,
        });
        cut_thrust(rig, &mut lp.run);
        lp.run.pad_level_pending = true;
        stop_ground(rig, &mut lp.run, now);
        level_pad(rig, &mut lp.run, now);
        return true;
    }
    if !s.inside && s.feet[2] <= tc.platform.deck_height_m {
        lp.run.raise(Fault::MissedPad, now);
    }
    false
}

/// The abort path's hold (`hold` policy): at the holding altitude above `xy`; once
/// settled there for `abort_hold_secs`, land in place.
fn abort_hold(lp: &mut Loop<'_>, s: &Sensed, settled: Option<f64>, xy: [f64; 2], now: f64) -> Step {
    let config = lp.run.config;
    let model = &config.trial.multirotor.model;
    let x_m = &s.x_m;
    let u_m = Some(safe_hold_input(model, x_m, Some(xy), [lp.z_hold, 0.0, 0.0]));
    let in_band = (x_m[2] - lp.z_hold).abs() < 0.05 && x_m[5].abs() < 0.1;
    let settled = if in_band { settled.or(Some(now)) } else { None };
    let next = match settled {
        Some(t0) if now - t0 >= config.hw.abort_hold_secs => Phase::AbortLand { z_ref: x_m[2], xy },
        _ => Phase::AbortHold { settled, xy },
    };
    Step {
        u_m,
        pad_cmd: None,
        next,
    }
}

/// The abort path's landing in place at `land_speed_m_s` on whatever is below: the
/// (level) pad inside its footprint, else the floor; the thrust cut on arrival.
fn abort_land<R: RigParts>(
    lp: &mut Loop<'_>,
    rig: &mut Devices<R>,
    s: &Sensed,
    z_ref: f64,
    xy: [f64; 2],
) -> Step {
    let config = lp.run.config;
    let hw = &config.hw;
    let mc = &config.trial.multirotor;
    let below = if s.inside { s.surface } else { 0.0 };
    let z_ref =
        (z_ref - hw.land_speed_m_s * hw.control_period_secs).max(below + mc.feet_offset_m - 0.05);
    let u_m = safe_hold_input(
        &mc.model,
        &s.x_m,
        Some(xy),
        [z_ref, -hw.land_speed_m_s, 0.0],
    );
    if s.feet[2] - below <= hw.touchdown_height_m {
        cut_thrust(rig, &mut lp.run);
        if let Some(a) = lp.run.abort.as_mut() {
            a.landed_at_m = Some([s.feet[0], s.feet[1], below]);
        }
        return Step::silent(Phase::Done);
    }
    Step {
        u_m: Some(u_m),
        pad_cmd: None,
        next: Phase::AbortLand { z_ref, xy },
    }
}

/// Sends the period's commands: the setpoint, the pad's (SET_TILT, or NEUTRAL while a
/// levelling is pending), the ground robot's watchdog tick. [`Flow::Stop`] after an
/// emergency stop or once the phase is [`Phase::Done`].
fn send<R: RigParts>(
    lp: &mut Loop<'_>,
    rig: &mut Devices<R>,
    step: &Step,
    yaw_m: f64,
    now: f64,
) -> Flow {
    let config = lp.run.config;
    let hw = &config.hw;
    if let Some(u) = step.u_m {
        match rig.crazyflie.send(u[0], u[1], -2.0 * yaw_m, u[2]) {
            Ok(_) => {
                lp.run.sent.setpoints += 1;
                lp.run.cf_errors = 0;
            }
            Err(e) => {
                lp.run.cf_errors += 1;
                if lp.run.cf_errors >= hw.max_link_errors {
                    if lp.run.abort.is_some() {
                        emergency(
                            rig,
                            &mut lp.run,
                            &format!("Crazyflie link down: {}", display_chain(&e)),
                            now,
                        );
                        return Flow::Stop;
                    }
                    lp.run.raise(
                        Fault::CrazyflieLink {
                            reason: display_chain(&e),
                        },
                        now,
                    );
                }
            }
        }
    }
    if let Some([pitch, roll]) = step.pad_cmd.filter(|_| lp.run.fault.is_none()) {
        match rig.pad.set_tilt(pitch, roll) {
            Ok(applied) => {
                lp.run.sent.pad_commands += 1;
                lp.run.last_pad_ack = rig.clock.now();
                lp.servo.command_cdeg(applied.pitch_cdeg, applied.roll_cdeg);
            }
            Err(e) => lp.run.raise(
                Fault::PadLink {
                    reason: display_chain(&e),
                },
                now,
            ),
        }
    } else if lp.run.pad_level_pending && lp.phase != Phase::Done {
        level_pad(rig, &mut lp.run, now);
    }
    if let Err(e) = rig.ground.tick(secs(now)) {
        ground_error(&mut lp.run, &e, now);
    }
    if lp.phase == Phase::Done {
        return Flow::Stop;
    }
    Flow::Go
}

/// After the loop: everything left safe (the pad level, the robot stopped, the
/// multirotor disarmed), the agents' summary, the result.
fn finish<R: RigParts, A: Commander + ?Sized>(
    lp: Loop<'_>,
    rig: &mut Devices<R>,
    pre: Preflight,
    agents: &mut A,
) -> HwTrialResult {
    let mut run = lp.run;
    let config = run.config;
    let tc = &config.trial;
    if run.pad_level_pending {
        level_pad(rig, &mut run, rig.clock.now());
    }
    stop_ground(rig, &mut run, rig.clock.now());
    rig.crazyflie.disarm();
    let summary = agents.finish(rig.clock.now());

    let end = match (&run.abort, &run.touchdown) {
        (Some(a), _) if a.emergency_stop.is_some() => RunEnd::AbortedStopped,
        (Some(_), _) => RunEnd::AbortedLanded,
        (None, _) => RunEnd::Landed,
    };
    let stats = rig.pad.stats();
    run.sent.pad_timeouts = stats.timeouts;
    run.sent.pad_reconnects = stats.reconnects;
    HwTrialResult {
        strategy: tc.strategy.name().into(),
        seed: tc.seed,
        end,
        preflight: pre,
        trial_start_secs: lp.trial_start - lp.t_begin,
        touchdown: run.touchdown,
        abort: run.abort,
        landing_allowed_secs: lp.landing_allowed,
        descents_aborted: summary.descents_aborted,
        duration_secs: rig.clock.now() - lp.t_begin,
        wave_offset_secs: lp.wave_offset,
        sent: run.sent,
        multirotor_solves: summary.multirotor_solves,
        platform_solves: summary.platform_solves,
        messages_to_platform: summary.messages_to_platform,
        messages_to_multirotor: summary.messages_to_multirotor,
        ros2: None,
    }
}

fn ground_error(run: &mut Run<'_>, e: &HwError, now: f64) {
    run.ground_errors += 1;
    if run.ground_errors >= run.config.hw.max_link_errors {
        run.raise(
            Fault::GroundLink {
                reason: display_chain(e),
            },
            now,
        );
    }
}

fn stop_ground<R: RigParts>(rig: &mut Devices<R>, run: &mut Run<'_>, now: f64) {
    match rig.ground.stop() {
        Ok(()) => run.sent.ground_commands += 1,
        Err(e) => ground_error(run, &e, now),
    }
}

/// NEUTRAL attempts after which the host stops trying (each blocks the loop for up to
/// `(pad_retries + 1) × pad_timeout_secs`); the firmware levels by itself 0.5 s after its
/// last SET_TILT anyway.
const MAX_NEUTRAL_FAILURES: u32 = 3;

fn level_pad<R: RigParts>(rig: &mut Devices<R>, run: &mut Run<'_>, now: f64) {
    // After a failure, retry at most every 0.5 s, a few times.
    if run.neutral_failures >= MAX_NEUTRAL_FAILURES
        || (run.neutral_failures > 0 && now - run.last_neutral_try < 0.5)
    {
        return;
    }
    run.last_neutral_try = now;
    match rig.pad.neutral() {
        Ok(_) => {
            run.sent.pad_commands += 1;
            run.last_pad_ack = rig.clock.now();
            run.pad_level_pending = false;
            if let Some(a) = run.abort.as_mut() {
                a.pad_level = true;
            }
        }
        Err(e) => {
            run.neutral_failures += 1;
            tracing::warn!(t = now, error = %e, "pad NEUTRAL not acknowledged");
        }
    }
}

/// Touchdown: one zero-thrust setpoint, then no more setpoints (the commander stops the
/// motors).
fn cut_thrust<R: RigParts>(rig: &mut Devices<R>, run: &mut Run<'_>) {
    match rig.crazyflie.send(0.0, 0.0, 0.0, 0.0) {
        Ok(_) => run.sent.setpoints += 1,
        Err(e) => {
            tracing::warn!(error = %e, "thrust cut not delivered: emergency stop");
            let _ = rig.crazyflie.emergency_stop();
        }
    }
    rig.crazyflie.disarm();
}

fn emergency<R: RigParts>(rig: &mut Devices<R>, run: &mut Run<'_>, why: &str, now: f64) {
    tracing::error!(t = now, why, "emergency stop");
    let delivered = rig.crazyflie.emergency_stop();
    let why = match delivered {
        Ok(()) => why.to_owned(),
        Err(e) => format!("{why} (STOP not delivered: {})", display_chain(&e)),
    };
    if run.abort.is_none() {
        let (reason, t) = run.fault.clone().unwrap_or((Fault::UserAbort, now));
        run.abort = Some(AbortReport {
            reason,
            t_secs: t,
            policy: run.config.hw.abort_policy,
            holding_altitude_m: None,
            landed_at_m: None,
            emergency_stop: None,
            pad_level: false,
        });
    }
    if let Some(a) = run.abort.as_mut() {
        a.emergency_stop = Some(why);
    }
    run.pad_level_pending = true;
    stop_ground(rig, run, now);
}

/// Host seconds as a `Duration` (negative or non-finite as zero).
fn secs(t: f64) -> Duration {
    Duration::try_from_secs_f64(t).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> HwTrialConfig {
        HwTrialConfig::from_toml("").unwrap_or_else(|e| panic!("{e}"))
    }

    /// The multirotor at height `z_m` climbing at `vz_m_s`, level, over nothing.
    fn sensed(z_m: f64, vz_m_s: f64) -> Sensed {
        let mut x_m = [0.0; MR_NX];
        x_m[2] = z_m;
        x_m[5] = vz_m_s;
        Sensed {
            x_m,
            yaw_m: 0.0,
            x_s: [1.0, 1.0, 0.0],
            feet: [0.0, 0.0, z_m - 0.03],
            surface: 1.0,
            local: [-1.0, -1.0, 0.0],
            inside: false,
            surface_rate: 0.0,
        }
    }

    #[test]
    fn take_off_climbs_at_the_set_speed_then_brakes_at_one_m_s2_into_the_start() {
        let c = config();
        let (dt, v_max) = (c.hw.control_period_secs, c.hw.takeoff_speed_m_s);
        let start_z = c.trial.multirotor.start_m[2];
        let model = &c.trial.multirotor.model;
        let mut lp = Loop::new(&c, 0.0, [BodyEstimate::default(); 2]);
        // Far below: the reference climbs at v_max = 0.5 m/s, no acceleration.
        let s = sensed(0.2, 0.0);
        let step = takeoff(&mut lp, &s, f64::NAN, 0.1);
        assert_eq!(
            step.next,
            Phase::Takeoff {
                z_ref: 0.2 + v_max * dt
            }
        );
        let u = safe_hold_input(model, &s.x_m, None, [0.2 + v_max * dt, v_max, 0.0]);
        assert_eq!(step.u_m, Some(u));
        // 2 cm below the start: ż_ref = √(2 · 1 · 0.02) = 0.2 m/s, braking at −1 m/s².
        let z_ref = start_z - 0.02;
        let step = takeoff(&mut lp, &s, z_ref, 0.2);
        let v = 0.2_f64;
        assert!((v - (2.0 * (start_z - z_ref)).sqrt()).abs() < 1e-9);
        let Phase::Takeoff { z_ref: next } = step.next else {
            panic!("{:?}", step.next);
        };
        assert!((next - (z_ref + v * dt)).abs() < 1e-9, "{next}");
        let u = safe_hold_input(model, &s.x_m, None, [next, v, -1.0]);
        let got = step.u_m.unwrap_or_default();
        assert!(
            got.iter().zip(u).all(|(a, b)| (a - b).abs() < 1e-9),
            "{got:?} vs {u:?}"
        );
        // Within 5 cm of the start and |v_z| < 0.1 m/s: the trial starts now.
        let step = takeoff(&mut lp, &sensed(start_z - 0.049, 0.09), start_z, 0.3);
        assert_eq!(step.next, Phase::Trial);
        assert!((lp.trial_start - 0.3).abs() < 1e-12);
        let step = takeoff(&mut lp, &sensed(start_z - 0.051, 0.0), start_z, 0.4);
        assert!(
            matches!(step.next, Phase::Takeoff { .. }),
            "{:?}",
            step.next
        );
    }

    #[test]
    fn the_abort_holds_the_holding_altitude_for_abort_hold_secs_once_settled() {
        let c = config();
        let hold = c.hw.abort_hold_secs;
        let mut lp = Loop::new(&c, 0.0, [BodyEstimate::default(); 2]);
        assert!((lp.z_hold - c.abort_holding_altitude_m()).abs() < 1e-15);
        let xy = [0.3, -0.4];
        let model = &c.trial.multirotor.model;
        // Out of the band (6 cm low): not settled, the altitude law toward z_hold.
        let s = sensed(lp.z_hold - 0.06, 0.0);
        let step = abort_hold(&mut lp, &s, Some(1.0), xy, 2.0);
        assert_eq!(step.next, Phase::AbortHold { settled: None, xy });
        let u = safe_hold_input(model, &s.x_m, Some(xy), [lp.z_hold, 0.0, 0.0]);
        assert_eq!(step.u_m, Some(u));
        // In the band: settled from now; after abort_hold_secs, land in place from here.
        let s = sensed(lp.z_hold + 0.04, -0.05);
        let step = abort_hold(&mut lp, &s, None, xy, 3.0);
        assert_eq!(
            step.next,
            Phase::AbortHold {
                settled: Some(3.0),
                xy
            }
        );
        let step = abort_hold(&mut lp, &s, Some(3.0), xy, 3.0 + 0.999 * hold);
        assert_eq!(
            step.next,
            Phase::AbortHold {
                settled: Some(3.0),
                xy
            }
        );
        let step = abort_hold(&mut lp, &s, Some(3.0), xy, 3.0 + hold);
        assert_eq!(
            step.next,
            Phase::AbortLand {
                z_ref: s.x_m[2],
                xy
            }
        );
    }
}
