//! The realism model: how the testbed departs from the models the MPCs plan
//! with, so a simulated experiment fails the way the testbed fails.
//!
//! Each effect is one optional table of `[realism]`; a table left out is an effect
//! switched off, and with every table left out ([`RealismConfig::ideal`], the default)
//! the simulator is bit for bit the ideal one of MODEL.md §8. [`RealismConfig::testbed`] holds
//! the realistic values, and a key left out of a table that is present takes its testbed
//! value (`[realism.servo]` with `backlash_deg = 2` alone is the testbed's servo lag with
//! a 2° backlash); every parameter's source is in docs/DECISIONS.md ("The realism
//! model: parameters and sources").
//!
//! | effect | table | what it does |
//! | --- | --- | --- |
//! | actuator lag | `actuator_lag` | `u̇_a = (u − u_a)/τ_a` between the command and the plant |
//! | thrust error | `thrust_error` | `T = k (1 − s t) T_c`, `k ~ U[1 − e, 1 + e]` per trial |
//! | command latency | `command_latency` | a command reaches the vehicle `L + U[0, J]` later, in order |
//! | gust | `gust` | wind `w` (Ornstein-Uhlenbeck), acceleration `d (w − v)` |
//! | ground effect | `ground_effect` | `T_IGE/T = 1/(1 − (R/4z)²)` (Cheeseman-Bennett) |
//! | motion capture | `mocap` | poses `L + U[0, J]` old, frames dropped in bursts |
//! | servo | `servo` | the pad lags its rate-limited command by `τ_s`, with backlash `b` |
//! | deck contact | `contact` | normal speed on a moving deck, then settle: slip or tip-over |
//!
//! The randomness of every effect comes from its own stream of the trial's seed, so
//! switching an effect on or off leaves the draws of the others (and of MODEL.md §8's sensor
//! noise, wave phase and links) unchanged.

use std::collections::VecDeque;

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::channel::standard_normal;

/// The command's lag behind the radio: the Crazyflie's motors and inner attitude-rate loop
/// as one first-order lag `u̇_a = (u − u_a)/τ_a` on the roll, pitch and thrust commands.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActuatorLag {
    /// Time constant `τ_a`, s.
    pub time_constant_secs: f64,
}

/// The thrust map's error: the collective thrust the vehicle makes is
/// `T = k (1 − s t / 60) T_c` for the commanded `T_c`, with `k` drawn per trial uniformly
/// in `[1 − e, 1 + e]` and the battery's sag `s` per minute of flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThrustError {
    /// Half-width `e` of the per-trial thrust coefficient's range (0.03 = ±3 %).
    pub max_gain_error: f64,
    /// Thrust lost per minute of flight by the battery's sag, fraction.
    pub sag_per_min: f64,
}

/// The radio's delay: a command reaches the vehicle `L + U[0, J]` after it was sent, and
/// never before the one sent before it (the link is in order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CommandLatency {
    /// Fixed latency `L`, s.
    pub latency_secs: f64,
    /// Jitter `J` (uniform, added), s.
    pub jitter_secs: f64,
}

/// Air moving in the room: a wind `w` per axis as an Ornstein-Uhlenbeck process of
/// standard deviation `σ` (horizontal; `σ_z` vertical) and correlation time `τ_w`, acting
/// on the vehicle through the rotors' linear drag, `a = d (w − v)`. The MPC's model has
/// no drag (MODEL.md §2.1), so the `−d v` part is a model error even in still air.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Gust {
    /// Horizontal wind standard deviation `σ`, m/s.
    pub sd_m_s: f64,
    /// Vertical wind standard deviation `σ_z`, m/s.
    pub vertical_sd_m_s: f64,
    /// Correlation time `τ_w`, s.
    pub time_constant_secs: f64,
    /// Linear drag `d` of the vehicle, 1/s.
    pub drag_per_sec: f64,
}

/// The deck pushing the rotors' wake back: the thrust near a surface is
/// `T_IGE = T / (1 − (R / 4z)²)` (Cheeseman and Bennett) for rotor radius `R` and rotor
/// height `z` above the deck under the vehicle (the deck moves, so the boost does too);
/// `z` is kept at `R/2` or more, so the boost is at most 4/3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroundEffect {
    /// Rotor radius `R`, m.
    pub rotor_radius_m: f64,
}

/// Motion capture as it is: every pose `L + U[0, J]` old when it arrives, and frames lost
/// in bursts (occlusion), per body: a two-state chain in which a fraction `p` of frames is
/// lost in gaps of `n` frames on average.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Mocap {
    /// Latency `L` from the cameras to the controller, s.
    pub latency_secs: f64,
    /// Jitter `J` (uniform, added), s.
    pub jitter_secs: f64,
    /// Fraction `p` of frames lost.
    pub drop_fraction: f64,
    /// Mean length `n` of a gap, frames.
    pub mean_gap_frames: f64,
}

/// The pad's servos and linkages: the pad follows its rate-limited command through a
/// first-order lag `τ_s` and a backlash (dead band) of total width `b`: the output moves
/// only when the lagged input is more than `b/2` away from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Servo {
    /// Lag time constant `τ_s`, s.
    pub time_constant_secs: f64,
    /// Backlash width `b`, deg.
    pub backlash_deg: f64,
}

/// Touching down on a moving deck. At first contact the relative speed along the pad's
/// normal `v_n = (v_deck − v) · n`, with `v_deck` the velocity of the contact point (the
/// pad's tilt rate times the lever arm, and the carrier's motion), must be at most
/// `touchdown.max_speed_m_s`, or the vehicle bounces off. It then sits on the deck with
/// its motors off for `settle_secs`, carried by the contact point: the deck must supply
/// the specific force `f = a_c − g`, and the vehicle slips when `|f_t| > μ_s f_n`
/// (`touchdown.friction`), tips over when `|f_t| / f_n` exceeds its footprint's
/// `w / h`, and leaves the deck when `f_n ≤ 0`. The contact point's acceleration `a_c` is
/// low-passed with the feet's compliance `τ_c` (a rigid contact would feel every 1 ms kink
/// of a rate-limited servo). Success is on the pad and settled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeckContact {
    /// Time on the deck before the landing counts as settled, s.
    pub settle_secs: f64,
    /// Half-width `w` of the footprint (centre to the feet), m.
    pub footprint_half_width_m: f64,
    /// Height `h` of the centre of mass above the feet, m.
    pub com_height_m: f64,
    /// Compliance time constant `τ_c` of the feet on the deck, s.
    pub compliance_secs: f64,
}

// The testbed's values (docs/DECISIONS.md, "The realism model: parameters and
// sources"): every key of an effect's table left out takes its value here.

impl Default for ActuatorLag {
    fn default() -> Self {
        Self {
            time_constant_secs: 0.03,
        }
    }
}

impl Default for ThrustError {
    fn default() -> Self {
        Self {
            max_gain_error: 0.03,
            sag_per_min: 0.02,
        }
    }
}

impl Default for CommandLatency {
    fn default() -> Self {
        Self {
            latency_secs: 0.004,
            jitter_secs: 0.004,
        }
    }
}

impl Default for Gust {
    fn default() -> Self {
        Self {
            sd_m_s: 0.1,
            vertical_sd_m_s: 0.05,
            time_constant_secs: 2.0,
            drag_per_sec: 0.2,
        }
    }
}

impl Default for GroundEffect {
    fn default() -> Self {
        Self {
            rotor_radius_m: 0.0231,
        }
    }
}

impl Default for Mocap {
    fn default() -> Self {
        Self {
            latency_secs: 0.007,
            jitter_secs: 0.002,
            drop_fraction: 0.01,
            mean_gap_frames: 3.0,
        }
    }
}

impl Default for Servo {
    fn default() -> Self {
        Self {
            time_constant_secs: 0.05,
            backlash_deg: 1.0,
        }
    }
}

impl Default for DeckContact {
    fn default() -> Self {
        Self {
            settle_secs: 0.5,
            footprint_half_width_m: 0.046,
            com_height_m: 0.03,
            compliance_secs: 0.02,
        }
    }
}

/// A realism parameter out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("configuration field `{field}`: {reason}")]
pub struct RealismError {
    /// Dotted path of the field (`realism.<table>.<field>`).
    pub field: String,
    /// What is wrong.
    pub reason: String,
}

/// The realism model's tables (each optional: left out, the effect is off).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RealismConfig {
    /// The multirotor's actuator lag.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actuator_lag: Option<ActuatorLag>,
    /// The thrust map's error and the battery's sag.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thrust_error: Option<ThrustError>,
    /// The radio's latency and jitter.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub command_latency: Option<CommandLatency>,
    /// Wind gusts and the rotors' drag.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gust: Option<Gust>,
    /// Ground effect over the deck.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ground_effect: Option<GroundEffect>,
    /// Motion capture's latency, jitter and dropped frames.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mocap: Option<Mocap>,
    /// The pad's servo lag and backlash.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub servo: Option<Servo>,
    /// Contact with the moving deck.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact: Option<DeckContact>,
}

/// One effect of the realism model, by its table's name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Effect {
    /// `actuator_lag`.
    ActuatorLag,
    /// `thrust_error`.
    ThrustError,
    /// `command_latency`.
    CommandLatency,
    /// `gust`.
    Gust,
    /// `ground_effect`.
    GroundEffect,
    /// `mocap`.
    Mocap,
    /// `servo`.
    Servo,
    /// `contact`.
    Contact,
}

impl Effect {
    /// Every effect, in the order of [`RealismConfig`]'s tables.
    pub const ALL: [Effect; 8] = [
        Effect::ActuatorLag,
        Effect::ThrustError,
        Effect::CommandLatency,
        Effect::Gust,
        Effect::GroundEffect,
        Effect::Mocap,
        Effect::Servo,
        Effect::Contact,
    ];

    /// The table's name in `[realism]`.
    #[must_use]
    pub fn table(self) -> &'static str {
        match self {
            Effect::ActuatorLag => "actuator_lag",
            Effect::ThrustError => "thrust_error",
            Effect::CommandLatency => "command_latency",
            Effect::Gust => "gust",
            Effect::GroundEffect => "ground_effect",
            Effect::Mocap => "mocap",
            Effect::Servo => "servo",
            Effect::Contact => "contact",
        }
    }
}

impl std::str::FromStr for Effect {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.replace('-', "_");
        Effect::ALL
            .into_iter()
            .find(|e| e.table() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Effect::ALL.iter().map(|e| e.table()).collect();
                format!("unknown realism effect `{s}` (one of {})", names.join(", "))
            })
    }
}

/// The named presets of `--realism`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, Default,
)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// Every effect off: MODEL.md §8's simulator, bit for bit.
    #[default]
    Ideal,
    /// Every effect on with the testbed's values.
    Testbed,
}

impl Preset {
    /// Both presets, ideal first.
    pub const ALL: [Preset; 2] = [Preset::Ideal, Preset::Testbed];

    /// The preset's name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Preset::Ideal => "ideal",
            Preset::Testbed => "testbed",
        }
    }

    /// The preset's tables.
    #[must_use]
    pub fn config(self) -> RealismConfig {
        match self {
            Preset::Ideal => RealismConfig::ideal(),
            Preset::Testbed => RealismConfig::testbed(),
        }
    }
}

impl std::str::FromStr for Preset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "ideal" => Ok(Preset::Ideal),
            "testbed" => Ok(Preset::Testbed),
            other => Err(format!(
                "unknown realism preset `{other}` (expected `ideal` or `testbed`)"
            )),
        }
    }
}

impl RealismConfig {
    /// Every effect off (MODEL.md §8's simulator).
    #[must_use]
    pub fn ideal() -> Self {
        Self::default()
    }

    /// The testbed's values (docs/DECISIONS.md, "The realism model: parameters and
    /// sources").
    #[must_use]
    pub fn testbed() -> Self {
        Self {
            actuator_lag: Some(ActuatorLag::default()),
            thrust_error: Some(ThrustError::default()),
            command_latency: Some(CommandLatency::default()),
            gust: Some(Gust::default()),
            ground_effect: Some(GroundEffect::default()),
            mocap: Some(Mocap::default()),
            servo: Some(Servo::default()),
            contact: Some(DeckContact::default()),
        }
    }

    /// `true` when every effect is off.
    #[must_use]
    pub fn is_ideal(&self) -> bool {
        *self == Self::ideal()
    }

    /// The effects that are on, in [`Effect::ALL`]'s order.
    #[must_use]
    pub fn effects(&self) -> Vec<Effect> {
        Effect::ALL.into_iter().filter(|&e| self.has(e)).collect()
    }

    /// Whether `effect` is on.
    #[must_use]
    pub fn has(&self, effect: Effect) -> bool {
        match effect {
            Effect::ActuatorLag => self.actuator_lag.is_some(),
            Effect::ThrustError => self.thrust_error.is_some(),
            Effect::CommandLatency => self.command_latency.is_some(),
            Effect::Gust => self.gust.is_some(),
            Effect::GroundEffect => self.ground_effect.is_some(),
            Effect::Mocap => self.mocap.is_some(),
            Effect::Servo => self.servo.is_some(),
            Effect::Contact => self.contact.is_some(),
        }
    }

    /// Switches `effect` off.
    pub fn switch_off(&mut self, effect: Effect) {
        match effect {
            Effect::ActuatorLag => self.actuator_lag = None,
            Effect::ThrustError => self.thrust_error = None,
            Effect::CommandLatency => self.command_latency = None,
            Effect::Gust => self.gust = None,
            Effect::GroundEffect => self.ground_effect = None,
            Effect::Mocap => self.mocap = None,
            Effect::Servo => self.servo = None,
            Effect::Contact => self.contact = None,
        }
    }

    /// A short label: `ideal`, `testbed`, or `testbed without gust, mocap` (or `custom`).
    #[must_use]
    pub fn label(&self) -> String {
        if self.is_ideal() {
            return "ideal".into();
        }
        let testbed = Self::testbed();
        if *self == testbed {
            return "testbed".into();
        }
        let mut reduced = testbed;
        let off: Vec<Effect> = Effect::ALL.into_iter().filter(|&e| !self.has(e)).collect();
        for &e in &off {
            reduced.switch_off(e);
        }
        if reduced == *self {
            let names: Vec<&str> = off.iter().map(|e| e.table()).collect();
            format!("testbed without {}", names.join(", "))
        } else {
            "custom".into()
        }
    }

    /// Checks every parameter (finite, in its physical range), naming the field.
    ///
    /// # Errors
    /// The first parameter out of range, as `realism.<table>.<field>`.
    pub fn validate(&self) -> Result<(), RealismError> {
        let check = |field: &str, v: f64, lo: f64, hi: f64, unit: &str| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(RealismError {
                    field: format!("realism.{field}"),
                    reason: format!("must be in [{lo}, {hi}] {unit}, got {v}"),
                })
            }
        };
        if let Some(a) = &self.actuator_lag {
            check(
                "actuator_lag.time_constant_secs",
                a.time_constant_secs,
                0.0,
                1.0,
                "s",
            )?;
        }
        if let Some(t) = &self.thrust_error {
            check(
                "thrust_error.max_gain_error",
                t.max_gain_error,
                0.0,
                0.5,
                "",
            )?;
            check(
                "thrust_error.sag_per_min",
                t.sag_per_min,
                0.0,
                0.5,
                "per minute",
            )?;
        }
        if let Some(c) = &self.command_latency {
            check(
                "command_latency.latency_secs",
                c.latency_secs,
                0.0,
                1.0,
                "s",
            )?;
            check("command_latency.jitter_secs", c.jitter_secs, 0.0, 1.0, "s")?;
        }
        if let Some(g) = &self.gust {
            check("gust.sd_m_s", g.sd_m_s, 0.0, 10.0, "m/s")?;
            check("gust.vertical_sd_m_s", g.vertical_sd_m_s, 0.0, 10.0, "m/s")?;
            check(
                "gust.time_constant_secs",
                g.time_constant_secs,
                1e-3,
                600.0,
                "s",
            )?;
            check("gust.drag_per_sec", g.drag_per_sec, 0.0, 10.0, "1/s")?;
        }
        if let Some(g) = &self.ground_effect {
            check(
                "ground_effect.rotor_radius_m",
                g.rotor_radius_m,
                0.0,
                0.5,
                "m",
            )?;
        }
        if let Some(m) = &self.mocap {
            check("mocap.latency_secs", m.latency_secs, 0.0, 1.0, "s")?;
            check("mocap.jitter_secs", m.jitter_secs, 0.0, 1.0, "s")?;
            check("mocap.drop_fraction", m.drop_fraction, 0.0, 0.9, "")?;
            check(
                "mocap.mean_gap_frames",
                m.mean_gap_frames,
                1.0,
                1e4,
                "frames",
            )?;
        }
        if let Some(s) = &self.servo {
            check(
                "servo.time_constant_secs",
                s.time_constant_secs,
                0.0,
                1.0,
                "s",
            )?;
            check("servo.backlash_deg", s.backlash_deg, 0.0, 10.0, "deg")?;
        }
        if let Some(c) = &self.contact {
            check("contact.settle_secs", c.settle_secs, 0.0, 10.0, "s")?;
            check(
                "contact.footprint_half_width_m",
                c.footprint_half_width_m,
                1e-3,
                1.0,
                "m",
            )?;
            check("contact.com_height_m", c.com_height_m, 1e-3, 1.0, "m")?;
            check("contact.compliance_secs", c.compliance_secs, 0.0, 1.0, "s")?;
        }
        Ok(())
    }
}

/// Stream tags of the effects' seeds (mixed with the trial's realism seed).
const STREAM_THRUST: u64 = 1;
const STREAM_COMMAND: u64 = 2;
const STREAM_GUST: u64 = 3;
const STREAM_MOCAP: u64 = 4;

fn stream(seed: u64, tag: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ tag.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// `1 − exp(−dt/τ)`: the exact step of a first-order lag (1 for `τ = 0`).
#[must_use]
pub fn lag_gain(dt_secs: f64, tau_secs: f64) -> f64 {
    if tau_secs <= 0.0 {
        1.0
    } else {
        -(-dt_secs / tau_secs).exp_m1()
    }
}

/// The Cheeseman-Bennett thrust ratio `1 / (1 − (R/4z)²)` at rotor height `z` (kept at
/// `R/2` or more).
#[must_use]
pub fn ground_effect_ratio(rotor_radius_m: f64, height_m: f64) -> f64 {
    if rotor_radius_m <= 0.0 {
        return 1.0;
    }
    let z = height_m.max(0.5 * rotor_radius_m);
    1.0 / (1.0 - (rotor_radius_m / (4.0 * z)).powi(2))
}

/// Backlash of total width `b` between an input and its output: the output follows only
/// when the input is more than `b/2` away, `y ← clamp(y, x − b/2, x + b/2)`.
#[must_use]
pub fn backlash(output: f64, input: f64, width: f64) -> f64 {
    output.clamp(input - 0.5 * width, input + 0.5 * width)
}

/// The multirotor's side of the realism model while it flies: what becomes of a command
/// between the host and the plant.
#[derive(Debug)]
pub struct Actuation {
    lag: Option<f64>,
    latency: Option<CommandLatency>,
    gust: Option<Gust>,
    ground_effect: Option<f64>,
    thrust: Option<(f64, f64)>,
    command_rng: ChaCha8Rng,
    gust_rng: ChaCha8Rng,
    /// Commands in flight `(arrival time, command)`, oldest first.
    in_flight: VecDeque<(f64, [f64; 3])>,
    last_sent: Option<[f64; 3]>,
    last_arrival_secs: f64,
    arrived: Option<[f64; 3]>,
    lagged: Option<[f64; 3]>,
    /// The wind, m/s.
    pub wind_m_s: [f64; 3],
}

/// Most commands in flight at once (a bound on the queue; at 50 Hz with a second of
/// latency there are 50).
const MAX_IN_FLIGHT: usize = 4096;

impl Actuation {
    /// The actuation of `config` for the trial's realism seed `seed`.
    #[must_use]
    pub fn new(config: &RealismConfig, seed: u64) -> Self {
        let mut thrust_rng = stream(seed, STREAM_THRUST);
        let thrust = config.thrust_error.as_ref().map(|t| {
            let k = 1.0 + t.max_gain_error * (2.0 * thrust_rng.random::<f64>() - 1.0);
            (k, t.sag_per_min)
        });
        Self {
            lag: config.actuator_lag.as_ref().map(|a| a.time_constant_secs),
            latency: config.command_latency.clone(),
            gust: config.gust.clone(),
            ground_effect: config.ground_effect.as_ref().map(|g| g.rotor_radius_m),
            thrust,
            command_rng: stream(seed, STREAM_COMMAND),
            gust_rng: stream(seed, STREAM_GUST),
            in_flight: VecDeque::new(),
            last_sent: None,
            last_arrival_secs: f64::NEG_INFINITY,
            arrived: None,
            lagged: None,
            wind_m_s: [0.0; 3],
        }
    }

    /// The per-trial thrust coefficient `k` (1 without the thrust error).
    #[must_use]
    pub fn thrust_gain(&self) -> f64 {
        self.thrust.map_or(1.0, |(k, _)| k)
    }

    /// The input the plant gets on the step from `t_secs` for the host's held command
    /// `u` (`[φ_c, θ_c, T_c]`): after the radio's delay and the actuators' lag, with the
    /// thrust's error and the ground effect at rotor height `rotor_height_m` above the
    /// deck.
    pub fn input(
        &mut self,
        t_secs: f64,
        dt_secs: f64,
        u: &[f64; 3],
        rotor_height_m: f64,
    ) -> [f64; 3] {
        let arrived = match &self.latency {
            None => *u,
            Some(l) => {
                if self.last_sent != Some(*u) {
                    self.last_sent = Some(*u);
                    let delay = l.latency_secs + l.jitter_secs * self.command_rng.random::<f64>();
                    let arrival = (t_secs + delay).max(self.last_arrival_secs);
                    self.last_arrival_secs = arrival;
                    if self.in_flight.len() >= MAX_IN_FLIGHT {
                        self.in_flight.pop_front();
                    }
                    self.in_flight.push_back((arrival, *u));
                }
                while let Some(&(at, c)) = self.in_flight.front() {
                    if at > t_secs + 1e-12 {
                        break;
                    }
                    self.arrived = Some(c);
                    self.in_flight.pop_front();
                }
                // Until the first command arrives the vehicle holds the first one sent
                // (it hovers on its own before the MPC takes over).
                *self.arrived.get_or_insert(*u)
            }
        };
        let mut applied = match self.lag {
            None => arrived,
            Some(tau) => {
                let y = self.lagged.get_or_insert(arrived);
                let g = lag_gain(dt_secs, tau);
                for i in 0..3 {
                    y[i] += g * (arrived[i] - y[i]);
                }
                *y
            }
        };
        if let Some((k, sag)) = self.thrust {
            applied[2] *= k * (1.0 - sag * t_secs / 60.0);
        }
        if let Some(r) = self.ground_effect {
            applied[2] *= ground_effect_ratio(r, rotor_height_m);
        }
        applied
    }

    /// The air's acceleration on a vehicle of velocity `v` over the step (and the wind's
    /// step of the Ornstein-Uhlenbeck process, exact in `dt`), m/s².
    pub fn air_acceleration(&mut self, dt_secs: f64, v: &[f64]) -> [f64; 3] {
        let Some(g) = &self.gust else {
            return [0.0; 3];
        };
        let a = (-dt_secs / g.time_constant_secs).exp();
        let spread = (1.0 - a * a).sqrt();
        for (i, w) in self.wind_m_s.iter_mut().enumerate() {
            let sd = if i == 2 { g.vertical_sd_m_s } else { g.sd_m_s };
            *w = a * *w + sd * spread * standard_normal(&mut self.gust_rng);
        }
        [0, 1, 2].map(|i| g.drag_per_sec * (self.wind_m_s[i] - v[i]))
    }

    /// Whether any effect acts on the vehicle (else the plant gets the command as sent).
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.lag.is_some()
            || self.latency.is_some()
            || self.gust.is_some()
            || self.ground_effect.is_some()
            || self.thrust.is_some()
    }

    /// Whether the gust acts.
    #[must_use]
    pub fn has_air(&self) -> bool {
        self.gust.is_some()
    }
}

/// Motion capture's delivery of one body's frames: which frames arrive and how old.
#[derive(Debug)]
pub struct MocapLink {
    config: Option<Mocap>,
    rng: ChaCha8Rng,
    /// Per body: in a gap.
    in_gap: [bool; 2],
    /// Frames lost so far, per body.
    pub dropped: [u64; 2],
}

impl MocapLink {
    /// The link of `config` for the trial's realism seed.
    #[must_use]
    pub fn new(config: &RealismConfig, seed: u64) -> Self {
        Self {
            config: config.mocap.clone(),
            rng: stream(seed, STREAM_MOCAP),
            in_gap: [false; 2],
            dropped: [0; 2],
        }
    }

    /// Whether the link is modelled.
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.config.is_some()
    }

    /// The age of this frame, s (0 without the effect).
    pub fn age_secs(&mut self) -> f64 {
        match &self.config {
            None => 0.0,
            Some(m) => m.latency_secs + m.jitter_secs * self.rng.random::<f64>(),
        }
    }

    /// The longest age a frame can have, s.
    #[must_use]
    pub fn max_age_secs(&self) -> f64 {
        self.config
            .as_ref()
            .map_or(0.0, |m| m.latency_secs + m.jitter_secs)
    }

    /// Whether body `body`'s frame arrives (the two-state chain: a gap ends with
    /// probability `r = 1/n` per frame and starts with `q = p r / (1 − p)`, so a fraction
    /// `p` is lost in gaps of mean length `n`).
    pub fn arrives(&mut self, body: usize) -> bool {
        let Some(m) = &self.config else {
            return true;
        };
        let r = 1.0 / m.mean_gap_frames;
        let q = (m.drop_fraction * r / (1.0 - m.drop_fraction)).min(1.0);
        let u = self.rng.random::<f64>();
        self.in_gap[body] = if self.in_gap[body] { u >= r } else { u < q };
        if self.in_gap[body] {
            self.dropped[body] += 1;
        }
        !self.in_gap[body]
    }
}

/// The pad's servos after the controller's rate-limited position: lag, then backlash.
#[derive(Debug, Clone)]
pub struct ServoLink {
    config: Option<Servo>,
    lagged: [f64; 2],
    output: [f64; 2],
}

impl ServoLink {
    /// The servos of `config`, at rest at level.
    #[must_use]
    pub fn new(config: &RealismConfig) -> Self {
        Self {
            config: config.servo.clone(),
            lagged: [0.0; 2],
            output: [0.0; 2],
        }
    }

    /// Whether the servos are modelled.
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.config.is_some()
    }

    /// The pad's attitude after a step of `dt_secs` toward the controller's position
    /// `commanded` (rad).
    pub fn step(&mut self, commanded: [f64; 2], dt_secs: f64) -> [f64; 2] {
        let Some(s) = &self.config else {
            return commanded;
        };
        let g = lag_gain(dt_secs, s.time_constant_secs);
        let b = s.backlash_deg.to_radians();
        for i in 0..2 {
            self.lagged[i] += g * (commanded[i] - self.lagged[i]);
            self.output[i] = backlash(self.output[i], self.lagged[i], b);
        }
        self.output
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact values by construction
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_label() {
        RealismConfig::ideal().validate().unwrap();
        RealismConfig::testbed().validate().unwrap();
        assert_eq!(RealismConfig::ideal().label(), "ideal");
        assert_eq!(RealismConfig::testbed().label(), "testbed");
        let mut c = RealismConfig::testbed();
        c.switch_off(Effect::Gust);
        c.switch_off(Effect::Mocap);
        assert_eq!(c.label(), "testbed without gust, mocap");
        c.servo.as_mut().unwrap().backlash_deg = 2.0;
        assert_eq!(c.label(), "custom");
        assert_eq!(RealismConfig::testbed().effects(), Effect::ALL.to_vec());
    }

    #[test]
    fn bad_parameters_are_named() {
        let mut c = RealismConfig::testbed();
        c.mocap.as_mut().unwrap().drop_fraction = f64::NAN;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("realism.mocap.drop_fraction"), "{e}");
        let mut c = RealismConfig::testbed();
        c.gust.as_mut().unwrap().time_constant_secs = 0.0;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("realism.gust.time_constant_secs"), "{e}");
    }

    #[test]
    fn toml_round_trips_and_an_absent_table_is_off() {
        let c = RealismConfig::testbed();
        let text = toml::to_string(&c).unwrap();
        let back: RealismConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
        let only: RealismConfig =
            toml::from_str("[servo]\ntime_constant_secs = 0.1\nbacklash_deg = 0.0\n").unwrap();
        assert_eq!(only.effects(), vec![Effect::Servo]);
        assert!(toml::from_str::<RealismConfig>("[wind]\nx = 1\n").is_err());
    }

    #[test]
    fn a_key_left_out_of_an_effect_s_table_takes_the_testbed_value() {
        let testbed = RealismConfig::testbed();
        let one: RealismConfig = toml::from_str("[servo]\nbacklash_deg = 2.0\n").unwrap();
        assert_eq!(
            one.servo,
            Some(Servo {
                backlash_deg: 2.0,
                ..testbed.servo.clone().unwrap()
            })
        );
        assert_eq!(one.effects(), vec![Effect::Servo]);
        // An empty table is the effect on with every testbed value.
        let text = Effect::ALL
            .iter()
            .map(|e| format!("[{}]\n", e.table()))
            .collect::<String>();
        let all: RealismConfig = toml::from_str(&text).unwrap();
        assert_eq!(all, testbed);
        assert!(toml::from_str::<RealismConfig>("[servo]\nbacklash = 2.0\n").is_err());
    }

    #[test]
    fn lag_and_ground_effect_formulas() {
        // After τ of a unit step a first-order lag is at 1 − 1/e.
        let (tau, dt) = (0.05, 1e-3);
        let mut y = 0.0;
        for _ in 0..50 {
            y += lag_gain(dt, tau) * (1.0 - y);
        }
        assert!((y - (1.0 - (-1.0f64).exp())).abs() < 1e-12, "{y}");
        // Cheeseman-Bennett at z = R: 1/(1 − 1/16) = 16/15; far away 1; capped at z = R/2.
        assert!((ground_effect_ratio(0.02, 0.02) - 16.0 / 15.0).abs() < 1e-12);
        assert!((ground_effect_ratio(0.02, 10.0) - 1.0).abs() < 1e-6);
        assert!((ground_effect_ratio(0.02, 0.0) - 4.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn backlash_holds_the_output_inside_its_band() {
        let b = 1.0;
        // Input reverses: the output stays until the input has moved b.
        let mut y = 0.0;
        for x in [0.2, 0.4, 0.6, 1.0] {
            y = backlash(y, x, b);
        }
        assert!((y - 0.5).abs() < 1e-12);
        y = backlash(y, 0.5, b);
        assert!((y - 0.5).abs() < 1e-12, "inside the band on the way back");
        y = backlash(y, -0.5, b);
        assert!((y - 0.0).abs() < 1e-12);
    }

    #[test]
    fn mocap_drops_the_configured_fraction_in_gaps_of_the_configured_length() {
        let mut c = RealismConfig::ideal();
        c.mocap = Some(Mocap {
            latency_secs: 0.0,
            jitter_secs: 0.0,
            drop_fraction: 0.05,
            mean_gap_frames: 4.0,
        });
        let mut link = MocapLink::new(&c, 7);
        let n = 400_000;
        let (mut lost, mut gaps, mut prev) = (0u64, 0u64, true);
        for _ in 0..n {
            let ok = link.arrives(0);
            if !ok {
                lost += 1;
                if prev {
                    gaps += 1;
                }
            }
            prev = ok;
        }
        let fraction = lost as f64 / n as f64;
        let mean_gap = lost as f64 / gaps as f64;
        assert!((fraction - 0.05).abs() < 0.004, "{fraction}");
        assert!((mean_gap - 4.0).abs() < 0.2, "{mean_gap}");
    }

    #[test]
    fn the_gust_gives_the_analytic_velocity_variance() {
        // v̇ = d (w − v), w Ornstein-Uhlenbeck (σ, τ): stationary Var v = σ² d τ / (1 + d τ).
        let mut c = RealismConfig::ideal();
        let (sd, tau, d) = (0.5, 0.5, 2.0);
        c.gust = Some(Gust {
            sd_m_s: sd,
            vertical_sd_m_s: 0.0,
            time_constant_secs: tau,
            drag_per_sec: d,
        });
        let mut act = Actuation::new(&c, 3);
        let dt = 1e-3;
        let mut v = [0.0; 3];
        let (mut sum, mut sum_sq, mut n) = (0.0, 0.0, 0.0);
        for k in 0..2_000_000 {
            let a = act.air_acceleration(dt, &v);
            for i in 0..3 {
                v[i] += a[i] * dt;
            }
            if k > 10_000 {
                sum += v[0];
                sum_sq += v[0] * v[0];
                n += 1.0;
            }
        }
        let var = sum_sq / n - (sum / n).powi(2);
        let expected = sd * sd * d * tau / (1.0 + d * tau);
        assert!(
            (var - expected).abs() < 0.1 * expected,
            "{var} vs {expected}"
        );
        assert!(v[2].abs() < 1e-12, "no vertical wind");
    }

    #[test]
    fn a_command_arrives_after_its_latency_and_in_order() {
        let mut c = RealismConfig::ideal();
        c.command_latency = Some(CommandLatency {
            latency_secs: 0.01,
            jitter_secs: 0.0,
        });
        let mut act = Actuation::new(&c, 1);
        let dt = 1e-3;
        let (a, b) = ([0.0, 0.0, 9.81], [0.1, 0.0, 9.81]);
        let mut seen = Vec::new();
        for i in 0..30 {
            let t = f64::from(i) * dt;
            let u = if i < 5 { a } else { b };
            seen.push(act.input(t, dt, &u, 1.0)[0]);
        }
        // Sent at step 5 (t = 5 ms), it acts from step 15 (t = 15 ms).
        assert_eq!(seen[14], 0.0);
        assert_eq!(seen[15], 0.1);
    }
}
