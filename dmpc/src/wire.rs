//! The messages between processes: one definition per message, a compact
//! versioned binary encoding, and their key expressions.
//!
//! When each agent runs in its own process (or machine), everything they exchange is one
//! of these messages: goals (with the platform's "landing possible" flag), poses, vehicle
//! commands, the pad's state, heartbeats and the simulation clock. The transport (zenoh)
//! only moves the bytes; this module says what they mean. Poses and carrier commands can
//! also be read and written as ROS 2 messages ([`crate::ros2::cdr`]: `geometry_msgs/PoseStamped` and
//! `Twist` in CDR), so a ROS 2 system bridged through zenoh can feed poses and drive the
//! carrier.
//!
//! ## Encoding (version 2)
//!
//! Little endian, fixed length per kind: a 32-byte header, then the payload.
//!
//! | bytes | field | |
//! | --- | --- | --- |
//! | 0..2 | magic `b"DM"` | |
//! | 2 | version = 2 | |
//! | 3 | kind: 1 goal, 2 pose, 3 command, 4 pad state, 5 heartbeat, 6 clock, 7 tilt sample | |
//! | 4..8 | sender id, u32 (configured per node) | |
//! | 8..16 | session, u64: a random number drawn once per run of the sending node | |
//! | 16..24 | sequence number, u64, +1 per message of this kind and sender in one session | |
//! | 24..32 | stamp, f64, the sender's clock | s |
//!
//! Version 2 added the session: a receiver tells a restarted sender (a new
//! session, whose numbers start again) from a late or forged number in the running one
//! ([`crate::seq`]), instead of guessing from the numbers alone. Version 1 messages are
//! refused ([`WireError::Version`]); their keys (`…/v1/…`) are not even subscribed.
//!
//! Payloads (offsets from byte 32; f64 unless stated):
//!
//! | kind | bytes | fields |
//! | --- | --- | --- |
//! | goal | 26 | agent u8 (0 multirotor, 1 platform), landing possible u8 (0/1), goal x, y, z (m) |
//! | pose | 81 | body u8 (0 multirotor, 1 carrier), position x, y, z (m), orientation w, x, y, z (unit quaternion, world from body), velocity x, y, z (m/s) |
//! | command | 33 | vehicle u8; multirotor: roll (rad), pitch (rad), yaw rate (rad/s), thrust (m/s²); carrier: v (m/s), ω (rad/s), 0, 0 |
//! | pad state | 17 | α (pitch, rad), β (roll, rad), link ok u8 (0/1) |
//! | heartbeat | 2 | role u8 (0 multirotor, 1 platform, 2 world), state u8 (0 starting, 1 running, 2 holding, 3 aborted, 4 finished) |
//! | clock | 24 | step u64, time (s), step length (s) |
//! | tilt sample | 32 | the pad's position x, y (m), wave clock (s), measured squared tilt φ² (rad², ≥ 0) |
//!
//! [`Message::decode`] rejects a wrong size, magic, version or kind, a non-finite number,
//! an unknown enumeration byte, a flag other than 0 or 1, and a quaternion whose norm is
//! off by more than 1 % (one within 1 % is normalised), each with a [`WireError`] that
//! names the field. Ranges that depend on the configuration (a goal outside the arena)
//! are the receiver's to check ([`crate::channel::GoalInbox`]).

use crate::channel::{AgentKind, GoalMessage};
use crate::rotation::quaternion_norm;

/// Version of the encoding written by [`Message::encode`].
pub const WIRE_VERSION: u8 = 2;
/// First two bytes of every message.
pub const MAGIC: [u8; 2] = *b"DM";
/// Size of the header.
pub const HEADER_LEN: usize = 32;

/// A message that could not be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Shorter than a header, or not the size of its kind.
    #[error("a {kind} message has {expected} bytes, got {got}")]
    Length {
        /// The kind (or "any" before the header is read).
        kind: &'static str,
        /// Its size.
        expected: usize,
        /// The size received.
        got: usize,
    },
    /// Not a dmpc message.
    #[error("bad magic {0:02x?} (expected \"DM\")")]
    Magic([u8; 2]),
    /// Another version of the encoding.
    #[error("encoding version {0}, this build reads version {WIRE_VERSION}")]
    Version(u8),
    /// An unknown kind byte.
    #[error("unknown message kind {0}")]
    Kind(u8),
    /// A field outside its set of values.
    #[error("{field}: {value} is not a valid value")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What it held.
        value: f64,
    },
}

/// Which vehicle a pose or command is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Vehicle {
    /// The multirotor.
    Multirotor,
    /// The ground robot carrying the pad.
    Carrier,
}

impl Vehicle {
    /// The name used in key expressions.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Vehicle::Multirotor => "multirotor",
            Vehicle::Carrier => "carrier",
        }
    }
}

/// A rigid body's pose and velocity (motion capture or the simulator).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// The body.
    pub vehicle: Vehicle,
    /// Position in the world frame (x forward, y left, z up), m.
    pub position_m: [f64; 3],
    /// World-from-body unit quaternion `[w, x, y, z]`.
    pub orientation_wxyz: [f64; 4],
    /// Linear velocity in the world frame, m/s.
    pub velocity_mps: [f64; 3],
}

impl Pose {
    /// The pose as a receiver decodes it ([`Message::decode`]): the orientation divided by
    /// its norm. The in-process simulator measures through this, so that its trials and
    /// the distributed system's are the same bit for bit.
    #[must_use]
    pub fn as_received(self) -> Self {
        let norm = quaternion_norm(&self.orientation_wxyz);
        Pose {
            orientation_wxyz: self.orientation_wxyz.map(|v| v / norm),
            ..self
        }
    }
}

/// The Euler angles and quaternion of a pose's orientation, in the crate's one rotation
/// convention ([`crate::rotation`]: Hamilton, `[w, x, y, z]`, `R = R_z(ψ) R_y(θ) R_x(φ)`).
pub use crate::rotation::{quaternion_from_rpy, roll_pitch_yaw_of};

/// A command to one vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Attitude, yaw-rate and thrust setpoint of the multirotor (MODEL.md §2.1 inputs).
    Multirotor {
        /// Roll φ, rad.
        roll_rad: f64,
        /// Pitch θ, rad.
        pitch_rad: f64,
        /// Yaw rate, rad/s.
        yaw_rate_rad_s: f64,
        /// Collective thrust per unit mass, m/s².
        thrust_mps2: f64,
    },
    /// Forward speed and turn rate of the carrier (MODEL.md §2.2 inputs).
    Carrier {
        /// v, m/s.
        v_mps: f64,
        /// ω, rad/s.
        omega_rad_s: f64,
    },
}

/// The pad's applied attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PadState {
    /// Pitch α about y, rad.
    pub alpha_rad: f64,
    /// Roll β about x, rad.
    pub beta_rad: f64,
    /// The serial link to the pad answered the last request.
    pub link_ok: bool,
}

/// A node's role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// The multirotor's agent.
    Multirotor,
    /// The platform's agent.
    Platform,
    /// The simulator (or the hardware bridge).
    World,
}

impl Role {
    /// The name used in key expressions.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Role::Multirotor => "multirotor",
            Role::Platform => "platform",
            Role::World => "world",
        }
    }
}

/// What a node is doing, as its heartbeat says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeState {
    /// Set up, not yet in the loop.
    Starting,
    /// In the loop.
    Running,
    /// Holding safe (the multirotor at the holding height, the carrier stopped).
    Holding,
    /// Aborted; will not resume by itself.
    Aborted,
    /// Done: the trial is over (the world after a touchdown or the time limit).
    Finished,
}

/// A lockstep clock tick of the simulator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock {
    /// Step number.
    pub step: u64,
    /// Simulated time, s.
    pub t_secs: f64,
    /// Step length, s.
    pub dt_secs: f64,
}

/// One measurement of the pad's own tilt for online learning (MODEL.md §4): where and when
/// (on the wave clock) it was taken, and the squared tilt the GP learns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltSample {
    /// The pad's position `[x, y]`, m.
    pub position_m: [f64; 2],
    /// Wave clock, s.
    pub t_wave_secs: f64,
    /// Measured `φ_tilt²`, rad².
    pub tilt_sq_rad2: f64,
}

/// What a message carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Payload {
    /// A goal (MODEL.md §5): `g^m` from the multirotor, `[g^s_x, g^s_y, z_d]` from the platform.
    Goal {
        /// The agent whose goal it is.
        agent: AgentKind,
        /// The goal, m.
        goal_m: [f64; 3],
        /// Platform only: "landing possible" (MODEL.md §6).
        landing_possible: bool,
    },
    /// A pose.
    Pose(Pose),
    /// A vehicle command.
    Command(Command),
    /// The pad's state.
    PadState(PadState),
    /// A heartbeat.
    Heartbeat {
        /// The sender's role.
        role: Role,
        /// Its state.
        state: NodeState,
    },
    /// A clock tick.
    Clock(Clock),
    /// A tilt measurement for online learning.
    TiltSample(TiltSample),
}

impl Payload {
    /// The kind byte and name.
    #[must_use]
    pub fn kind(&self) -> (u8, &'static str) {
        let k: u8 = match self {
            Payload::Goal { .. } => 1,
            Payload::Pose(_) => 2,
            Payload::Command(_) => 3,
            Payload::PadState(_) => 4,
            Payload::Heartbeat { .. } => 5,
            Payload::Clock(_) => 6,
            Payload::TiltSample(_) => 7,
        };
        (k, KIND_NAME[usize::from(k)])
    }
}

/// Payload size of each kind (index = kind byte).
const PAYLOAD_LEN: [usize; 8] = [0, 26, 81, 33, 17, 2, 24, 32];
const KIND_NAME: [&str; 8] = [
    "",
    "goal",
    "pose",
    "command",
    "pad state",
    "heartbeat",
    "clock",
    "tilt sample",
];

/// One message: who sent it, when, its sequence number, and what it carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Message {
    /// The sender's configured id (receivers drop ids they do not know).
    pub sender_id: u32,
    /// The sender's session: drawn at random once per run of the sending node.
    pub session: u64,
    /// Sequence number, +1 per message of this kind from this sender in this session.
    pub seq: u64,
    /// The sender's clock, s.
    pub stamp_secs: f64,
    /// The content.
    pub payload: Payload,
}

impl Message {
    /// The message of a goal from `sender_id` in `session`.
    #[must_use]
    pub fn goal(sender_id: u32, session: u64, g: &GoalMessage) -> Self {
        Message {
            sender_id,
            session,
            seq: g.seq,
            stamp_secs: g.stamp_secs,
            payload: Payload::Goal {
                agent: g.sender,
                goal_m: g.goal,
                landing_possible: g.landing_possible,
            },
        }
    }

    /// The goal this message carries, if it is one.
    #[must_use]
    pub fn to_goal(&self) -> Option<GoalMessage> {
        match self.payload {
            Payload::Goal {
                agent,
                goal_m,
                landing_possible,
            } => Some(GoalMessage {
                sender: agent,
                seq: self.seq,
                stamp_secs: self.stamp_secs,
                goal: goal_m,
                landing_possible,
            }),
            _ => None,
        }
    }

    /// The encoded size of this message.
    #[must_use]
    pub fn len(&self) -> usize {
        HEADER_LEN + PAYLOAD_LEN[usize::from(self.payload.kind().0)]
    }

    /// Always false: a message has at least its header.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Appends the version-2 encoding to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.reserve(self.len());
        out.extend_from_slice(&MAGIC);
        out.push(WIRE_VERSION);
        out.push(self.payload.kind().0);
        out.extend_from_slice(&self.sender_id.to_le_bytes());
        out.extend_from_slice(&self.session.to_le_bytes());
        out.extend_from_slice(&self.seq.to_le_bytes());
        put(out, &[self.stamp_secs]);
        match self.payload {
            Payload::Goal {
                agent,
                goal_m,
                landing_possible,
            } => {
                out.push(match agent {
                    AgentKind::Multirotor => 0,
                    AgentKind::Platform => 1,
                });
                out.push(u8::from(landing_possible));
                put(out, &goal_m);
            }
            Payload::Pose(p) => {
                out.push(vehicle_byte(p.vehicle));
                put(out, &p.position_m);
                put(out, &p.orientation_wxyz);
                put(out, &p.velocity_mps);
            }
            Payload::Command(c) => match c {
                Command::Multirotor {
                    roll_rad,
                    pitch_rad,
                    yaw_rate_rad_s,
                    thrust_mps2,
                } => {
                    out.push(0);
                    put(out, &[roll_rad, pitch_rad, yaw_rate_rad_s, thrust_mps2]);
                }
                Command::Carrier { v_mps, omega_rad_s } => {
                    out.push(1);
                    put(out, &[v_mps, omega_rad_s, 0.0, 0.0]);
                }
            },
            Payload::PadState(s) => {
                put(out, &[s.alpha_rad, s.beta_rad]);
                out.push(u8::from(s.link_ok));
            }
            Payload::Heartbeat { role, state } => {
                out.push(match role {
                    Role::Multirotor => 0,
                    Role::Platform => 1,
                    Role::World => 2,
                });
                out.push(match state {
                    NodeState::Starting => 0,
                    NodeState::Running => 1,
                    NodeState::Holding => 2,
                    NodeState::Aborted => 3,
                    NodeState::Finished => 4,
                });
            }
            Payload::Clock(c) => {
                out.extend_from_slice(&c.step.to_le_bytes());
                put(out, &[c.t_secs, c.dt_secs]);
            }
            Payload::TiltSample(t) => {
                put(
                    out,
                    &[
                        t.position_m[0],
                        t.position_m[1],
                        t.t_wave_secs,
                        t.tilt_sq_rad2,
                    ],
                );
            }
        }
    }

    /// The version-2 encoding.
    #[must_use]
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(self.len());
        self.encode(&mut v);
        v
    }

    /// Decodes and checks one message (see the module documentation).
    ///
    /// # Errors
    /// A [`WireError`] naming what is wrong.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        if bytes.len() < HEADER_LEN {
            return Err(WireError::Length {
                kind: "any",
                expected: HEADER_LEN,
                got: bytes.len(),
            });
        }
        let magic = [bytes[0], bytes[1]];
        if magic != MAGIC {
            return Err(WireError::Magic(magic));
        }
        if bytes[2] != WIRE_VERSION {
            return Err(WireError::Version(bytes[2]));
        }
        let kind = bytes[3];
        let k = usize::from(kind);
        if k == 0 || k >= PAYLOAD_LEN.len() {
            return Err(WireError::Kind(kind));
        }
        let expected = HEADER_LEN + PAYLOAD_LEN[k];
        if bytes.len() != expected {
            return Err(WireError::Length {
                kind: KIND_NAME[k],
                expected,
                got: bytes.len(),
            });
        }
        let mut r = Reader { bytes, at: 4 };
        let sender_id = r.u32();
        let session = r.u64();
        let seq = r.u64();
        let stamp_secs = r.f64("stamp")?;
        let payload = match kind {
            1 => {
                let agent = match r.u8() {
                    0 => AgentKind::Multirotor,
                    1 => AgentKind::Platform,
                    v => return Err(invalid("goal.agent", v)),
                };
                let landing_possible = r.flag("goal.landing_possible")?;
                Payload::Goal {
                    agent,
                    goal_m: r.f64s("goal.goal")?,
                    landing_possible,
                }
            }
            2 => {
                let vehicle = r.vehicle("pose.vehicle")?;
                let position_m = r.f64s("pose.position")?;
                let q: [f64; 4] = r.f64s("pose.orientation")?;
                let norm = quaternion_norm(&q);
                if (norm - 1.0).abs() > 0.01 {
                    return Err(WireError::Invalid {
                        field: "pose.orientation (norm)",
                        value: norm,
                    });
                }
                Payload::Pose(
                    Pose {
                        vehicle,
                        position_m,
                        orientation_wxyz: q,
                        velocity_mps: r.f64s("pose.velocity")?,
                    }
                    .as_received(),
                )
            }
            3 => {
                let vehicle = r.vehicle("command.vehicle")?;
                let v: [f64; 4] = r.f64s("command.values")?;
                Payload::Command(match vehicle {
                    Vehicle::Multirotor => Command::Multirotor {
                        roll_rad: v[0],
                        pitch_rad: v[1],
                        yaw_rate_rad_s: v[2],
                        thrust_mps2: v[3],
                    },
                    Vehicle::Carrier => Command::Carrier {
                        v_mps: v[0],
                        omega_rad_s: v[1],
                    },
                })
            }
            4 => {
                let [alpha_rad, beta_rad] = r.f64s("pad_state.attitude")?;
                Payload::PadState(PadState {
                    alpha_rad,
                    beta_rad,
                    link_ok: r.flag("pad_state.link_ok")?,
                })
            }
            5 => {
                let role = match r.u8() {
                    0 => Role::Multirotor,
                    1 => Role::Platform,
                    2 => Role::World,
                    v => return Err(invalid("heartbeat.role", v)),
                };
                let state = match r.u8() {
                    0 => NodeState::Starting,
                    1 => NodeState::Running,
                    2 => NodeState::Holding,
                    3 => NodeState::Aborted,
                    4 => NodeState::Finished,
                    v => return Err(invalid("heartbeat.state", v)),
                };
                Payload::Heartbeat { role, state }
            }
            7 => {
                let [x, y, t_wave_secs, tilt_sq_rad2] = r.f64s("tilt_sample")?;
                if tilt_sq_rad2 < 0.0 {
                    return Err(WireError::Invalid {
                        field: "tilt_sample.tilt_sq",
                        value: tilt_sq_rad2,
                    });
                }
                Payload::TiltSample(TiltSample {
                    position_m: [x, y],
                    t_wave_secs,
                    tilt_sq_rad2,
                })
            }
            _ => {
                let step = r.u64();
                let [t_secs, dt_secs] = r.f64s("clock")?;
                if dt_secs <= 0.0 {
                    return Err(WireError::Invalid {
                        field: "clock.dt",
                        value: dt_secs,
                    });
                }
                Payload::Clock(Clock {
                    step,
                    t_secs,
                    dt_secs,
                })
            }
        };
        Ok(Message {
            sender_id,
            session,
            seq,
            stamp_secs,
            payload,
        })
    }
}

fn put(out: &mut Vec<u8>, values: &[f64]) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

fn vehicle_byte(v: Vehicle) -> u8 {
    match v {
        Vehicle::Multirotor => 0,
        Vehicle::Carrier => 1,
    }
}

fn invalid(field: &'static str, v: u8) -> WireError {
    WireError::Invalid {
        field,
        value: f64::from(v),
    }
}

/// Reads fields of a message whose length has been checked.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut b = [0u8; N];
        // The length was checked against the kind before any field is read.
        if let Some(s) = self.bytes.get(self.at..self.at + N) {
            b.copy_from_slice(s);
        }
        self.at += N;
        b
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64(&mut self, field: &'static str) -> Result<f64, WireError> {
        let v = f64::from_le_bytes(self.take());
        if v.is_finite() {
            Ok(v)
        } else {
            Err(WireError::Invalid { field, value: v })
        }
    }
    fn f64s<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], WireError> {
        let mut v = [0.0; N];
        for x in &mut v {
            *x = self.f64(field)?;
        }
        Ok(v)
    }
    fn flag(&mut self, field: &'static str) -> Result<bool, WireError> {
        match self.u8() {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(invalid(field, v)),
        }
    }
    fn vehicle(&mut self, field: &'static str) -> Result<Vehicle, WireError> {
        match self.u8() {
            0 => Ok(Vehicle::Multirotor),
            1 => Ok(Vehicle::Carrier),
            v => Err(invalid(field, v)),
        }
    }
}

/// A name given for a key expression (a `--prefix`, a ROS 2 namespace or topic) that
/// cannot be one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} `{given}` is not a valid key name: {reason}")]
pub struct KeyNameError {
    /// Which name (the flag or field).
    pub what: &'static str,
    /// What was given.
    pub given: String,
    /// Why it is refused.
    pub reason: String,
}

/// The zenoh key of a name given for a prefix, namespace or topic (`what` names the flag
/// in the error): one leading `/` is a ROS absolute name and is stripped (ROS 2 topic
/// `/lab/cmd_vel` is the key `lab/cmd_vel`, as `zenoh-bridge-ros2dds` maps it); the rest
/// must be non-empty `/`-separated segments without the wildcard and reserved characters
/// `*`, `$`, `#`, `?` and without whitespace or control characters, so it names exactly
/// one key (no pattern) and the keys built under it are valid.
///
/// # Errors
/// A [`KeyNameError`] naming the flag and the first rule broken.
pub fn key_name(what: &'static str, given: &str) -> Result<String, KeyNameError> {
    let fail = |reason: String| KeyNameError {
        what,
        given: given.to_owned(),
        reason,
    };
    let name = given.strip_prefix('/').unwrap_or(given);
    if name.is_empty() {
        return Err(fail("it is empty".into()));
    }
    if name.split('/').any(str::is_empty) {
        return Err(fail(
            "it has an empty segment (`//`, or a `/` at the end)".into(),
        ));
    }
    if let Some(c) = name
        .chars()
        .find(|c| matches!(c, '*' | '$' | '#' | '?') || c.is_whitespace() || c.is_control())
    {
        return Err(fail(format!(
            "{c:?} is not allowed (wildcards `*`, `$`, reserved `#`, `?`, whitespace)"
        )));
    }
    Ok(name.to_owned())
}

/// The key expression of each stream, under a configurable prefix (one per testbed or
/// trial, e.g. `dmpc/lab1`): `{prefix}/v2/goal/{agent}`, `{prefix}/v2/pose/{vehicle}`,
/// `{prefix}/v2/cmd/{vehicle}`, `{prefix}/v2/pad/state`, `{prefix}/v2/heartbeat/{role}`,
/// `{prefix}/v2/clock`, `{prefix}/v2/pad/tilt_sample`. The version in the key lets two
/// encodings share a network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// An agent's goals.
    Goal(AgentKind),
    /// A vehicle's poses.
    Pose(Vehicle),
    /// Commands to a vehicle.
    Command(Vehicle),
    /// The pad's state.
    PadState,
    /// A node's heartbeats.
    Heartbeat(Role),
    /// The lockstep clock.
    Clock,
    /// The pad's tilt measurements (online learning).
    TiltSample,
}

impl Topic {
    /// The key expression under `prefix`.
    #[must_use]
    pub fn key(self, prefix: &str) -> String {
        let agent = |a: AgentKind| match a {
            AgentKind::Multirotor => "multirotor",
            AgentKind::Platform => "platform",
        };
        let tail = match self {
            Topic::Goal(a) => format!("goal/{}", agent(a)),
            Topic::Pose(v) => format!("pose/{}", v.name()),
            Topic::Command(v) => format!("cmd/{}", v.name()),
            Topic::PadState => "pad/state".into(),
            Topic::Heartbeat(r) => format!("heartbeat/{}", r.name()),
            Topic::Clock => "clock".into(),
            Topic::TiltSample => "pad/tilt_sample".into(),
        };
        format!("{prefix}/v{WIRE_VERSION}/{tail}")
    }

    /// The topic a message of this payload is published on.
    #[must_use]
    pub fn of(payload: &Payload) -> Topic {
        match *payload {
            Payload::Goal { agent, .. } => Topic::Goal(agent),
            Payload::Pose(p) => Topic::Pose(p.vehicle),
            Payload::Command(Command::Multirotor { .. }) => Topic::Command(Vehicle::Multirotor),
            Payload::Command(Command::Carrier { .. }) => Topic::Command(Vehicle::Carrier),
            Payload::PadState(_) => Topic::PadState,
            Payload::Heartbeat { role, .. } => Topic::Heartbeat(role),
            Payload::Clock(_) => Topic::Clock,
            Payload::TiltSample(_) => Topic::TiltSample,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::float_cmp)]
mod tests {
    use super::*;

    fn examples() -> Vec<Message> {
        let m = |seq, payload| Message {
            sender_id: 7,
            session: 0x1122_3344_5566_7788,
            seq,
            stamp_secs: 12.5,
            payload,
        };
        vec![
            m(
                1,
                Payload::Goal {
                    agent: AgentKind::Platform,
                    goal_m: [0.5, -0.25, 0.3],
                    landing_possible: true,
                },
            ),
            m(
                2,
                Payload::Pose(Pose {
                    vehicle: Vehicle::Carrier,
                    position_m: [1.0, 2.0, 0.1],
                    orientation_wxyz: [0.6, 0.0, 0.0, 0.8],
                    velocity_mps: [0.1, -0.2, 0.0],
                }),
            ),
            m(
                3,
                Payload::Command(Command::Multirotor {
                    roll_rad: 0.1,
                    pitch_rad: -0.2,
                    yaw_rate_rad_s: 0.0,
                    thrust_mps2: 9.81,
                }),
            ),
            m(
                4,
                Payload::Command(Command::Carrier {
                    v_mps: 0.4,
                    omega_rad_s: -0.3,
                }),
            ),
            m(
                5,
                Payload::PadState(PadState {
                    alpha_rad: 0.2,
                    beta_rad: -0.1,
                    link_ok: true,
                }),
            ),
            m(
                6,
                Payload::Heartbeat {
                    role: Role::World,
                    state: NodeState::Holding,
                },
            ),
            m(
                u64::MAX,
                Payload::Clock(Clock {
                    step: 240,
                    t_secs: 1.0,
                    dt_secs: 1.0 / 240.0,
                }),
            ),
            m(
                7,
                Payload::TiltSample(TiltSample {
                    position_m: [-1.5, 0.25],
                    t_wave_secs: 3.5,
                    tilt_sq_rad2: 0.0012,
                }),
            ),
        ]
    }

    #[test]
    fn every_kind_round_trips_at_its_documented_size() {
        for m in examples() {
            let b = m.to_bytes();
            assert_eq!(b.len(), m.len());
            let (kind, name) = m.payload.kind();
            assert_eq!(
                b.len(),
                HEADER_LEN + PAYLOAD_LEN[usize::from(kind)],
                "{name}"
            );
            assert_eq!(Message::decode(&b).unwrap(), m, "{name}");
        }
    }

    #[test]
    fn the_goal_layout_is_the_documented_one() {
        let g = GoalMessage {
            sender: AgentKind::Multirotor,
            seq: 0x0102,
            stamp_secs: 1.5,
            goal: [1.0, -2.0, 0.5],
            landing_possible: false,
        };
        let b = Message::goal(0xA0B0_C0D0, 0x0807_0605_0403_0201, &g).to_bytes();
        let mut expected = vec![b'D', b'M', 2, 1, 0xD0, 0xC0, 0xB0, 0xA0];
        expected.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8]);
        expected.extend_from_slice(&[0x02, 0x01, 0, 0, 0, 0, 0, 0]);
        expected.extend_from_slice(&1.5f64.to_le_bytes());
        expected.extend_from_slice(&[0, 0]);
        for v in [1.0f64, -2.0, 0.5] {
            expected.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(b, expected);
        assert_eq!(Message::decode(&b).unwrap().to_goal(), Some(g));
    }

    #[test]
    fn bad_messages_are_rejected_naming_the_cause() {
        let good = examples()[1].to_bytes();
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (good[..10].to_vec(), "any message has 32 bytes, got 10"),
            (
                good[..good.len() - 1].to_vec(),
                "a pose message has 113 bytes, got 112",
            ),
            ([b"XX", &good[2..]].concat(), "bad magic"),
            // Version 1 (no session) is refused, not misread.
            (
                [&good[..2], &[1], &good[3..]].concat(),
                "encoding version 1, this build reads version 2",
            ),
            (
                [&good[..3], &[9], &good[4..]].concat(),
                "unknown message kind 9",
            ),
            ([&good[..32], &[5], &good[33..]].concat(), "pose.vehicle: 5"),
            (
                [&good[..33], &f64::NAN.to_le_bytes(), &good[41..]].concat(),
                "pose.position: NaN",
            ),
            (
                [&good[..57], &2.0f64.to_le_bytes(), &good[65..]].concat(),
                "pose.orientation (norm)",
            ),
        ];
        for (bytes, needle) in cases {
            let e = Message::decode(&bytes).unwrap_err().to_string();
            assert!(e.contains(needle), "{e} should contain {needle}");
        }
        let goal = examples()[0].to_bytes();
        let bad_flag = [&goal[..33], &[2], &goal[34..]].concat();
        let e = Message::decode(&bad_flag).unwrap_err().to_string();
        assert!(e.contains("goal.landing_possible: 2"), "{e}");
        let clock = examples()[6].to_bytes();
        let bad_dt = [&clock[..48], &(-1.0f64).to_le_bytes()].concat();
        let e = Message::decode(&bad_dt).unwrap_err().to_string();
        assert!(e.contains("clock.dt: -1"), "{e}");
    }

    #[test]
    fn a_quaternion_within_one_percent_is_normalised() {
        let mut m = examples()[1];
        if let Payload::Pose(p) = &mut m.payload {
            p.orientation_wxyz = [0.0, 0.0, 0.0, 1.005];
        }
        let back = Message::decode(&m.to_bytes()).unwrap();
        let Payload::Pose(p) = back.payload else {
            unreachable!("a pose decodes as a pose")
        };
        assert_eq!(p.orientation_wxyz, [0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn keys_name_the_stream_under_the_prefix() {
        assert_eq!(
            Topic::Goal(AgentKind::Platform).key("dmpc/lab"),
            "dmpc/lab/v2/goal/platform"
        );
        assert_eq!(
            Topic::of(&examples()[3].payload).key("x"),
            "x/v2/cmd/carrier"
        );
        assert_eq!(
            Topic::of(&examples()[5].payload).key("x"),
            "x/v2/heartbeat/world"
        );
        assert_eq!(Topic::Clock.key("x"), "x/v2/clock");
    }

    #[test]
    fn key_names_strip_a_ros_leading_slash_and_refuse_patterns() {
        assert_eq!(key_name("--prefix", "dmpc/lab1").unwrap(), "dmpc/lab1");
        assert_eq!(key_name("--ros2-poses", "/lab").unwrap(), "lab");
        assert_eq!(key_name("--ros2-poses", "/a/b_c-1").unwrap(), "a/b_c-1");
        for (bad, needle) in [
            ("", "empty"),
            ("/", "empty"),
            ("//lab", "empty segment"),
            ("lab//x", "empty segment"),
            ("lab/", "empty segment"),
            ("lab/*", "'*'"),
            ("lab/**", "'*'"),
            ("$lab", "'$'"),
            ("lab#1", "'#'"),
            ("lab?x", "'?'"),
            ("my lab", "' '"),
            ("lab\t", "'\\t'"),
        ] {
            let e = key_name("--prefix", bad).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--prefix `{bad}`")), "{e}");
            assert!(e.contains(needle), "{bad:?}: {e} should contain {needle}");
        }
    }

    mod round_trip {
        //! Round-trip properties. The encoding is canonical (every field a fixed-width
        //! copy of the value) except in two places: a pose's orientation is divided by its
        //! norm on decoding, and a carrier command's last 16 bytes are padding that
        //! decoding ignores and encoding writes as zeros.
        use super::*;
        use proptest::prelude::*;

        /// Any finite f64: every bit pattern alike, and the edge values a random pattern
        /// almost never is (±0, the smallest subnormal and normal, ±MAX).
        pub(super) fn finite() -> impl Strategy<Value = f64> {
            prop_oneof![
                4 => any::<u64>()
                    .prop_map(f64::from_bits)
                    .prop_filter("finite", |v| v.is_finite()),
                1 => proptest::sample::select(vec![
                    0.0,
                    -0.0,
                    f64::from_bits(1),
                    f64::MIN_POSITIVE,
                    f64::MAX,
                    -f64::MAX,
                ]),
            ]
        }

        fn finite_n<const N: usize>() -> impl Strategy<Value = [f64; N]> {
            proptest::collection::vec(finite(), N).prop_map(|v| {
                let mut a = [0.0; N];
                a.copy_from_slice(&v);
                a
            })
        }

        /// A quaternion whose norm is within the accepted 1 % of one.
        pub(super) fn near_unit_quaternion() -> impl Strategy<Value = [f64; 4]> {
            (proptest::array::uniform4(-1.0f64..1.0), 0.9905f64..1.0095)
                .prop_filter("not near zero", |(q, _)| quaternion_norm(q) > 0.1)
                .prop_map(|(q, s)| {
                    let n = quaternion_norm(&q);
                    q.map(|v| v * s / n)
                })
        }

        fn payload() -> impl Strategy<Value = Payload> {
            let agent = prop_oneof![Just(AgentKind::Multirotor), Just(AgentKind::Platform)];
            let vehicle = prop_oneof![Just(Vehicle::Multirotor), Just(Vehicle::Carrier)];
            let role = prop_oneof![
                Just(Role::Multirotor),
                Just(Role::Platform),
                Just(Role::World)
            ];
            let state = prop_oneof![
                Just(NodeState::Starting),
                Just(NodeState::Running),
                Just(NodeState::Holding),
                Just(NodeState::Aborted),
                Just(NodeState::Finished)
            ];
            prop_oneof![
                (agent, finite_n::<3>(), any::<bool>()).prop_map(|(agent, goal_m, l)| {
                    Payload::Goal {
                        agent,
                        goal_m,
                        landing_possible: l,
                    }
                }),
                (
                    vehicle,
                    finite_n::<3>(),
                    near_unit_quaternion(),
                    finite_n::<3>()
                )
                    .prop_map(
                        |(vehicle, position_m, orientation_wxyz, velocity_mps)| {
                            Payload::Pose(Pose {
                                vehicle,
                                position_m,
                                orientation_wxyz,
                                velocity_mps,
                            })
                        }
                    ),
                finite_n::<4>().prop_map(|v| Payload::Command(Command::Multirotor {
                    roll_rad: v[0],
                    pitch_rad: v[1],
                    yaw_rate_rad_s: v[2],
                    thrust_mps2: v[3],
                })),
                finite_n::<2>().prop_map(|v| Payload::Command(Command::Carrier {
                    v_mps: v[0],
                    omega_rad_s: v[1],
                })),
                (finite_n::<2>(), any::<bool>()).prop_map(|(a, link_ok)| {
                    Payload::PadState(PadState {
                        alpha_rad: a[0],
                        beta_rad: a[1],
                        link_ok,
                    })
                }),
                (role, state).prop_map(|(role, state)| Payload::Heartbeat { role, state }),
                (
                    any::<u64>(),
                    finite(),
                    finite().prop_filter("dt > 0", |d| *d > 0.0)
                )
                    .prop_map(|(step, t_secs, dt_secs)| Payload::Clock(Clock {
                        step,
                        t_secs,
                        dt_secs,
                    })),
                (finite_n::<3>(), finite().prop_map(f64::abs)).prop_map(|(v, tilt_sq_rad2)| {
                    Payload::TiltSample(TiltSample {
                        position_m: [v[0], v[1]],
                        t_wave_secs: v[2],
                        tilt_sq_rad2,
                    })
                }),
            ]
        }

        pub(super) fn message() -> impl Strategy<Value = Message> {
            (
                any::<u32>(),
                any::<u64>(),
                any::<u64>(),
                finite(),
                payload(),
            )
                .prop_map(|(sender_id, session, seq, stamp_secs, payload)| Message {
                    sender_id,
                    session,
                    seq,
                    stamp_secs,
                    payload,
                })
        }

        /// The message as a receiver sees it: the pose's orientation normalised.
        fn as_received(m: Message) -> Message {
            match m.payload {
                Payload::Pose(p) => Message {
                    payload: Payload::Pose(p.as_received()),
                    ..m
                },
                _ => m,
            }
        }

        /// The byte range decoding does not copy verbatim: a pose's orientation, a carrier
        /// command's padding; empty otherwise.
        fn non_canonical_bytes(m: &Message) -> std::ops::Range<usize> {
            match m.payload {
                Payload::Pose(_) => 57..89,
                Payload::Command(Command::Carrier { .. }) => 49..65,
                _ => 0..0,
            }
        }

        /// `a` and `b` are the same message bit for bit (`==` would take −0.0 for 0.0;
        /// `Debug` prints each f64 so that it parses back to the same bits), a pose's
        /// orientation within 4 ulp.
        fn same(a: &Message, b: &Message) -> bool {
            let (mut a, b) = (*a, *b);
            if let (Payload::Pose(p), Payload::Pose(q)) = (&mut a.payload, b.payload) {
                let close = (0..4).all(|i| {
                    (p.orientation_wxyz[i] - q.orientation_wxyz[i]).abs() <= 4.0 * f64::EPSILON
                });
                if !close {
                    return false;
                }
                p.orientation_wxyz = q.orientation_wxyz;
            }
            format!("{a:?}") == format!("{b:?}")
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(2048))]

            #[test]
            fn every_valid_message_decodes_to_itself(m in message()) {
                let bytes = m.to_bytes();
                prop_assert_eq!(bytes.len(), m.len());
                let back = Message::decode(&bytes).unwrap();
                prop_assert_eq!(format!("{back:?}"), format!("{:?}", as_received(m)));
                // Normalised orientations: re-normalising moves them by rounding only.
                let again = Message::decode(&as_received(m).to_bytes()).unwrap();
                prop_assert!(same(&again, &as_received(m)), "{:?} vs {:?}", again, m);
            }

            #[test]
            fn bytes_that_decode_re_encode_to_themselves_outside_the_non_canonical_fields(
                m in message(),
                edits in proptest::collection::vec((4usize..113, any::<u8>()), 0..4),
            ) {
                let mut bytes = m.to_bytes();
                for (i, v) in edits {
                    let i = i % bytes.len();
                    bytes[i] = v;
                }
                if let Ok(d) = Message::decode(&bytes) {
                    let e = d.to_bytes();
                    prop_assert_eq!(e.len(), bytes.len());
                    let skip = non_canonical_bytes(&d);
                    for (i, (a, b)) in e.iter().zip(&bytes).enumerate() {
                        prop_assert!(a == b || skip.contains(&i), "byte {} of {:?}", i, d);
                    }
                    let again = Message::decode(&e).unwrap();
                    prop_assert!(same(&again, &d), "{:?} vs {:?}", again, d);
                }
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..140)) {
            let _ = Message::decode(&bytes);
        }

        #[test]
        fn flipped_bits_never_panic(i in 0usize..113, bit in 0u8..8) {
            let mut b = examples()[1].to_bytes();
            b[i] ^= 1 << bit;
            let _ = Message::decode(&b);
        }
    }
}
