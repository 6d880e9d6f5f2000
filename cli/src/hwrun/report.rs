//! What a hardware run reports: why it could not start ([`HwRunError`], pre-flight and
//! set-up), the fault that sent it down the abort path ([`Fault`]), and the result
//! ([`HwTrialResult`]: pre-flight, touchdown or abort, what was sent, the agents'
//! solves and messages), serialised as the JSON of `run --hw --json`.

use dmpc::channel::ChannelStats;
use dmpc::sim::{Outcome, SimError, SolveTimeSummary};
use hw::HwError;
use serde::{Deserialize, Serialize};

use super::config::AbortPolicy;

/// Why a hardware trial could not start (pre-flight and set-up).
#[derive(Debug, thiserror::Error)]
pub enum HwRunError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] dmpc::config::ConfigError),
    /// The pad's serial port could not be opened or the pad did not answer.
    #[error("pre-flight: pad on {port}")]
    PadLink {
        /// The port.
        port: String,
        /// The driver's error.
        #[source]
        source: HwError,
    },
    /// The pad answered, but not as it must.
    #[error("pre-flight: pad on {port}: {reason}")]
    PadCheck {
        /// The port.
        port: String,
        /// What is wrong.
        reason: String,
    },
    /// No pose of a body within the wait.
    #[error("pre-flight: no pose of the {body} (rigid body {id}) within {wait_secs} s")]
    NoPose {
        /// Which body.
        body: &'static str,
        /// Its id.
        id: u8,
        /// How long pre-flight waited, s.
        wait_secs: f64,
    },
    /// A body outside the geofence.
    #[error(
        "pre-flight: the {body} is outside the geofence: {axis} = {value:.3} m, allowed {range:?} (hw.geofence.{axis})"
    )]
    OutsideGeofence {
        /// Which body.
        body: &'static str,
        /// The axis.
        axis: &'static str,
        /// Its coordinate, m.
        value: f64,
        /// The allowed range, m.
        range: [f64; 2],
    },
    /// The pose source failed.
    #[error("pre-flight: pose source")]
    PoseSource(#[source] HwError),
    /// The Crazyflie link is down, or the vehicle not ready.
    #[error("pre-flight: Crazyflie: {0}")]
    Crazyflie(String),
    /// The ground robot's link does not respond.
    #[error("pre-flight: ground robot")]
    Ground(#[source] HwError),
    /// The agents could not be set up.
    #[error(transparent)]
    Setup(#[from] SimError),
    /// The remote agents could not be reached (`world --hw`): the session failed, or an
    /// agent was not heard at start.
    #[error("remote agents")]
    Agents(#[source] Box<dyn std::error::Error + Send + Sync + 'static>),
}

/// A fault that sent the run down the abort path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Fault {
    /// Ctrl-C (the abort flag).
    #[error("abort requested (Ctrl-C)")]
    UserAbort,
    /// A body's newest pose is too old.
    #[error("poses of the {body} stale: newest {age_secs:.3} s old")]
    StalePose {
        /// Which body.
        body: String,
        /// Age of its newest pose (infinite if none came), s.
        #[serde(with = "inf_as_null")]
        age_secs: f64,
    },
    /// The pad did not acknowledge.
    #[error("pad link: {reason}")]
    PadLink {
        /// What happened.
        reason: String,
    },
    /// The Crazyflie link failed repeatedly.
    #[error("Crazyflie link: {reason}")]
    CrazyflieLink {
        /// The last error.
        reason: String,
    },
    /// The ground robot's link failed repeatedly.
    #[error("ground robot link: {reason}")]
    GroundLink {
        /// The last error.
        reason: String,
    },
    /// A body left the geofence.
    #[error("the {body} left the geofence: {axis} = {value:.3} m, allowed {range:?}")]
    Geofence {
        /// Which body.
        body: String,
        /// The axis.
        axis: String,
        /// Its coordinate, m.
        value: f64,
        /// The allowed range, m.
        range: [f64; 2],
    },
    /// An agent's solves failed in too many consecutive periods.
    #[error("{agent} MPC failed {periods} periods in a row")]
    SolverFailures {
        /// Which agent.
        agent: String,
        /// Consecutive failed periods.
        periods: u32,
    },
    /// The feet went below the deck outside the pad.
    #[error("feet below the deck outside the pad")]
    MissedPad,
    /// No touchdown within the trial's `time_limit_secs` (trial time).
    #[error("no touchdown within the trial's time limit of {secs} s")]
    TimeLimit {
        /// The limit, s.
        secs: f64,
    },
    /// The run lasted `max_duration_secs`.
    #[error("maximum duration of {secs} s reached")]
    MaxDuration {
        /// The limit, s.
        secs: f64,
    },
    /// A remote agent (`world --hw`) fell silent for longer than
    /// `distributed.peer_timeout_secs`, or left its loop.
    #[error("the {agent} agent is lost: silent for {silent_secs:.3} s")]
    AgentLost {
        /// Which agent (`multirotor` or `platform`).
        agent: String,
        /// Time since its last message (wall clock; infinite if never heard), s.
        #[serde(with = "inf_as_null")]
        silent_secs: f64,
    },
    /// The multirotor's remote agent sent no fresh command for longer than
    /// `hw.max_command_age_secs`.
    #[error("no fresh command from the {agent} agent for {age_secs:.3} s")]
    StaleCommand {
        /// Which agent.
        agent: String,
        /// Host time since its last fresh command arrived, s.
        age_secs: f64,
    },
    /// The link to the remote agents failed (a publication was refused).
    #[error("agent link: {reason}")]
    AgentLink {
        /// The transport's error.
        reason: String,
    },
}

/// Infinite ages serialise as `null` in JSON.
mod inf_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}

/// How a hardware run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RunEnd {
    /// Touchdown on the pad during the trial (see `touchdown.outcome`).
    Landed,
    /// A fault; the abort path landed the multirotor in place.
    AbortedLanded,
    /// A fault; the abort path ended in an emergency stop.
    AbortedStopped,
}

/// What pre-flight saw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Preflight {
    /// The pad's port.
    pub pad_port: String,
    /// The pad's protocol version.
    pub pad_protocol: u8,
    /// The pad's firmware version, `major.minor`.
    pub pad_firmware: String,
    /// The Crazyflie's battery, V (if the link reports it).
    pub battery_volts: Option<f64>,
    /// The multirotor's position, m.
    pub multirotor_m: [f64; 3],
    /// The carrier's position, m.
    pub platform_m: [f64; 3],
}

/// A touchdown.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Touchdown {
    /// The simulator's classification (MODEL.md §8).
    pub outcome: Outcome,
    /// Host time on the rig's clock, s (the clock of [`HwTrialResult::trial_start_secs`]).
    pub t_secs: f64,
    /// Trial time (since the agents started), s.
    pub trial_time_secs: f64,
    /// Pad tilt (the host's servo model), deg.
    pub tilt_deg: f64,
    /// Feet, world, m.
    pub world_m: [f64; 3],
    /// Feet in the pad's frame, m.
    pub pad_m: [f64; 2],
    /// Vertical speed relative to the pad (positive downward), m/s.
    pub speed_m_s: f64,
}

/// The abort.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AbortReport {
    /// The fault.
    pub reason: Fault,
    /// Host time of the fault, s.
    pub t_secs: f64,
    /// The policy applied.
    pub policy: AbortPolicy,
    /// Altitude the multirotor held (`hold`), m.
    pub holding_altitude_m: Option<f64>,
    /// Where it landed in place (feet), m.
    pub landed_at_m: Option<[f64; 3]>,
    /// Why the motors were stopped instead (an emergency stop), if they were.
    pub emergency_stop: Option<String>,
    /// Whether the pad acknowledged NEUTRAL.
    pub pad_level: bool,
}

/// Counts of what was sent.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Sent {
    /// Crazyflie setpoints.
    pub setpoints: u64,
    /// Ground commands.
    pub ground_commands: u64,
    /// Pad requests (SET_TILT and NEUTRAL).
    pub pad_commands: u64,
    /// Pad request attempts that timed out.
    pub pad_timeouts: u64,
    /// Pad reconnections.
    pub pad_reconnects: u64,
    /// Periods that started late by more than a whole period (the loop fell behind the
    /// clock: a slow solve or link; it then restarts from now instead of catching up).
    pub overruns: u64,
}

/// The result of a hardware run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HwTrialResult {
    /// Strategy.
    pub strategy: String,
    /// Seed.
    pub seed: u64,
    /// How it ended.
    pub end: RunEnd,
    /// Pre-flight.
    pub preflight: Preflight,
    /// Host time at which the agents started (after take-off), s.
    pub trial_start_secs: f64,
    /// The touchdown, if the trial landed.
    pub touchdown: Option<Touchdown>,
    /// The abort, if there was one.
    pub abort: Option<AbortReport>,
    /// Trial time at which landing was first allowed, s.
    pub landing_allowed_secs: Option<f64>,
    /// Descents abandoned by the landing logic (MODEL.md §6 step 5).
    pub descents_aborted: u64,
    /// Duration of the run, s.
    pub duration_secs: f64,
    /// Wave clock offset, s.
    pub wave_offset_secs: f64,
    /// What was sent.
    pub sent: Sent,
    /// Multirotor solves.
    pub multirotor_solves: SolveTimeSummary,
    /// Platform solves.
    pub platform_solves: SolveTimeSummary,
    /// Multirotor → platform messages.
    pub messages_to_platform: ChannelStats,
    /// Platform → multirotor messages.
    pub messages_to_multirotor: ChannelStats,
    /// What the ROS 2 devices did (`pose.source = "ros2"`, `ground = "ros2"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros2: Option<super::ros2_summary::Ros2Summary>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_infinite_age_is_null_in_json_and_infinite_again_when_read() {
        let f = Fault::StalePose {
            body: "carrier".into(),
            age_secs: f64::INFINITY,
        };
        let json = serde_json::to_string(&f).unwrap();
        assert_eq!(
            json,
            r#"{"kind":"stale-pose","body":"carrier","age_secs":null}"#
        );
        let back: Fault = serde_json::from_str(&json).unwrap();
        assert!(
            matches!(back, Fault::StalePose { age_secs, .. } if age_secs.is_infinite()),
            "{back:?}"
        );
        let lost = Fault::AgentLost {
            agent: "platform".into(),
            silent_secs: 0.25,
        };
        let json = serde_json::to_string(&lost).unwrap();
        assert_eq!(
            json,
            r#"{"kind":"agent-lost","agent":"platform","silent_secs":0.25}"#
        );
        assert_eq!(serde_json::from_str::<Fault>(&json).unwrap(), lost);
    }
}
