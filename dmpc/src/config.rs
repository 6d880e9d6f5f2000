//! The trial configuration: every parameter of MODEL.md, with its defaults when absent.
//!
//! A configuration is TOML; every table rejects unknown keys, naming the key and the
//! valid ones. [`TrialConfig::validate`] checks ranges and consistency and names the
//! field (`multirotor.mpc.horizon`, ...).

use serde::{Deserialize, Serialize};

mod arrays;
mod ranges;

pub use arrays::{check_array_lengths, first_difference};

pub use crate::channel::ChannelConfig;
use crate::freshness::FreshnessLimits;
use crate::models::{Multirotor, TiltingPad, Unicycle, Usv};
use crate::mpc::{MultirotorWeights, PlatformWeights, UsvPlatformWeights};
use crate::strategy::Strategy;
use crate::tilt::WaveModel;

/// A configuration error, naming the field.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The TOML text does not parse, or names an unknown key (the message lists the valid
    /// ones).
    #[error("configuration: {0}")]
    Parse(String),
    /// A value is out of range or inconsistent with another.
    #[error("configuration field `{field}`: {reason}")]
    Invalid {
        /// Dotted path of the field.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

fn invalid(field: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// Horizons N an MPC accepts, in a configuration (`*.mpc.horizon`) and in an OCP
/// instance file (`horizon`, MODEL.md §10): one range for both readers.
pub const HORIZON_RANGE: std::ops::RangeInclusive<usize> = 2..=500;
/// Phases N_w per wave period of the platform's map term (`platform.n_w`), in both
/// readers.
pub const N_W_RANGE: std::ops::RangeInclusive<usize> = 1..=1000;

/// Checks a count against its range ([`HORIZON_RANGE`], [`N_W_RANGE`]); the error is the
/// reason, naming the range and the value, for the reader to attach its field name to.
///
/// ```
/// use dmpc::config::{N_W_RANGE, check_count};
/// assert!(check_count(10, &N_W_RANGE).is_ok());
/// assert_eq!(check_count(100_000_000, &N_W_RANGE).unwrap_err(), "must be in 1..=1000, got 100000000");
/// ```
///
/// # Errors
/// The reason, when `value` is outside `range`.
pub fn check_count(value: usize, range: &std::ops::RangeInclusive<usize>) -> Result<(), String> {
    if range.contains(&value) {
        Ok(())
    } else {
        Err(format!(
            "must be in {}..={}, got {value}",
            range.start(),
            range.end()
        ))
    }
}

/// How an agent's MPC is solved each period.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolveMode {
    /// One SQP iteration per period (real-time iteration).
    Rti,
    /// SQP to convergence (with the iteration and time limits).
    Converged,
}

/// The defaults of one agent's MPC loop (absent keys of its table take these).
pub trait MpcDefaults: std::fmt::Debug + Clone + PartialEq {
    /// The defaults.
    fn defaults() -> MpcConfig<Self>;
}

/// The multirotor's MPC defaults: N = 20, δ = 0.02 s, 50 Hz (paper).
#[derive(Debug, Clone, PartialEq)]
pub struct MultirotorMpc;

/// The platform's MPC defaults: N = 20, δ = 0.1 s, 10 Hz (paper).
#[derive(Debug, Clone, PartialEq)]
pub struct PlatformMpc;

impl MpcDefaults for MultirotorMpc {
    fn defaults() -> MpcConfig<Self> {
        MpcConfig {
            horizon: 20,
            dt_secs: 0.02,
            rate_hz: 50.0,
            mode: SolveMode::Rti,
            max_iter: 30,
            tol: 1e-6,
            start_offset_secs: 0.0,
            agent: std::marker::PhantomData,
        }
    }
}

impl MpcDefaults for PlatformMpc {
    fn defaults() -> MpcConfig<Self> {
        MpcConfig {
            horizon: 20,
            dt_secs: 0.1,
            rate_hz: 10.0,
            mode: SolveMode::Rti,
            max_iter: 30,
            tol: 1e-6,
            start_offset_secs: 0.005,
            agent: std::marker::PhantomData,
        }
    }
}

impl<D: MpcDefaults> Default for MpcConfig<D> {
    fn default() -> Self {
        D::defaults()
    }
}

/// The settings of one agent's MPC loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, bound = "D: MpcDefaults")]
pub struct MpcConfig<D: MpcDefaults> {
    /// Horizon N.
    pub horizon: usize,
    /// Step δ of the OCP, s.
    pub dt_secs: f64,
    /// Rate at which the MPC is solved, Hz.
    pub rate_hz: f64,
    /// RTI or converged.
    pub mode: SolveMode,
    /// SQP iteration limit in converged mode.
    pub max_iter: usize,
    /// KKT tolerance in converged mode.
    pub tol: f64,
    /// Offset of the first solve after the trial starts, s (agents run asynchronously).
    pub start_offset_secs: f64,
    #[serde(skip)]
    agent: std::marker::PhantomData<D>,
}

impl<D: MpcDefaults> MpcConfig<D> {
    fn validate(&self, path: &str) -> Result<(), ConfigError> {
        check_count(self.horizon, &HORIZON_RANGE)
            .map_err(|reason| invalid(&format!("{path}.horizon"), reason))?;
        positive(&format!("{path}.dt_secs"), self.dt_secs)?;
        positive(&format!("{path}.rate_hz"), self.rate_hz)?;
        positive(&format!("{path}.tol"), self.tol)?;
        if self.max_iter == 0 {
            return Err(invalid(&format!("{path}.max_iter"), "must be at least 1"));
        }
        nonnegative(&format!("{path}.start_offset_secs"), self.start_offset_secs)
    }
}

/// The multirotor agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MultirotorConfig {
    /// Vehicle model and limits (MODEL.md §2.1).
    pub model: Multirotor,
    /// MPC loop.
    pub mpc: MpcConfig<MultirotorMpc>,
    /// OCP weights (MODEL.md §5.4).
    pub weights: MultirotorWeights,
    /// Start position, m.
    pub start_m: [f64; 3],
    /// Holding height `h_d` above the deck, m.
    pub holding_height_m: f64,
    /// Landing is allowed when `|p − g^m| ≤ ε_q`, m.
    pub epsilon_q_m: f64,
    /// Feet below the reference point, `l_f`, m.
    pub feet_offset_m: f64,
    /// `c_d`, the least clearance between the feet and the deck's highest point under the
    /// pad's footprint while holding (approach), m: the holding altitude above the deck
    /// centre is `max(h_d + 0.02, l_f + ½ s sin φ̄ + c_d)` with `φ̄` the map's largest
    /// predicted tilt over the horizon (docs/DECISIONS.md, "Holding clear of a steep
    /// deck").
    pub deck_clearance_m: f64,
    /// Trust region of the goal altitude per solve, `Δz_g`, m.
    pub goal_step_m: f64,
    /// Relative gate threshold `ρ_open` (`φ_open = ρ_open φ_rms,period(q*)`).
    pub rho_open: f64,
    /// Absolute gate threshold φ_open, deg (overrides `rho_open` when set).
    pub phi_open_deg: Option<f64>,
    /// `λ_u` (overrides the derived λ_u* when set), 1/rad².
    pub lambda_u: Option<f64>,
    /// The silence limit: the other agent's goal is stale once nothing newer has arrived
    /// for this long, s (MODEL.md §6's 0.5 s; see [`crate::freshness`]).
    pub stale_after_secs: f64,
    /// The delay limit: a goal that was older than this when it arrived is stale, s (both
    /// agents; a steady latency below it is tolerated, see [`crate::freshness`]).
    pub max_goal_delay_secs: f64,
    /// After this many aborted descents the multirotor gives up: it holds at the holding
    /// height and the trial ends as `gave-up` (this bounds an abort livelock).
    pub max_aborted_descents: u64,
    /// Weight of the soft speed limit `|v_i| ≤ max_speed`, per (m/s)².
    pub speed_penalty: f64,
    /// The landing gate under map uncertainty.
    pub gate: GateConfig,
    /// Take the deck's height as motion capture measures it every period (the carrier's
    /// pose; at sea it heaves) instead of the fixed `platform.deck_height_m`: the vehicle
    /// holds and descends relative to where the deck is. Off: MODEL.md §5's fixed deck.
    pub track_deck_heave: bool,
}

/// The landing gate under map uncertainty (docs/DECISIONS.md, "Landing gate under map
/// uncertainty"), for a map that learns online (the online GP): the gate and the tilt
/// term use the upper confidence bound `μ + κ σ` of the squared tilt (σ the map's latent
/// standard deviation), and landing is allowed only once the map holds at least
/// `min_samples` of its own measurements within `sample_radius_m` of the landing point at
/// the horizon's wave phases. A fixed map (the oracle, an offline GP) is not affected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GateConfig {
    /// `κ`, standard deviations of `f_w` added to its mean (dimensionless).
    pub ucb_kappa: f64,
    /// `n_min`, the measurements needed near the landing point and phase.
    pub min_samples: usize,
    /// `r`, the radius around the landing point within which a measurement counts, m.
    pub sample_radius_m: f64,
    /// What of the horizon's predicted `f_w` the gate compares with `φ_open²` (and the tilt
    /// term's weight scales with): its mean (MODEL.md §7, the paper's), or its largest value,
    /// a quiescent-period test (every stage of the commit-to-contact window quiet).
    pub statistic: GateStatistic,
    /// During the descent, keep the goal at or below the holding altitude: a closed gate
    /// then holds the vehicle where the approach did, instead of lifting it as high as the
    /// predicted motion pushes (from where the descent, at `goal_step_m` per solve, builds
    /// up more speed than a heaving deck allows). Off: MODEL.md §6.
    pub cap_at_holding: bool,
    /// An absolute opening threshold, deg: the gate's `φ_open` is at least this, so a
    /// deck quieter than it by the prediction is landed on whatever its own rms (a glassy
    /// sea, where the relative threshold would sit inside the sensors' noise).
    /// Unset: MODEL.md §7's relative threshold alone.
    pub open_below_deg: Option<f64>,
}

/// The gate's statistic of the horizon's predicted `f_w` ([`GateConfig::statistic`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GateStatistic {
    /// `(1/N) Σ_k u_k` (MODEL.md §7).
    #[default]
    Mean,
    /// `max_k u_k`: the gate opens only if the whole horizon is predicted quiet.
    Max,
}

impl Default for GateConfig {
    fn default() -> Self {
        Self {
            ucb_kappa: 2.0,
            min_samples: 5,
            sample_radius_m: 0.1,
            statistic: GateStatistic::Mean,
            cap_at_holding: false,
            open_below_deg: None,
        }
    }
}

impl Default for MultirotorConfig {
    fn default() -> Self {
        Self {
            model: Multirotor::default(),
            mpc: MpcConfig::default(),
            weights: MultirotorWeights::default(),
            start_m: [0.0, 0.0, 1.3],
            holding_height_m: 0.16,
            epsilon_q_m: 0.05,
            feet_offset_m: 0.03,
            deck_clearance_m: 0.1,
            goal_step_m: 0.02,
            rho_open: 0.77,
            phi_open_deg: None,
            lambda_u: None,
            stale_after_secs: 0.5,
            max_goal_delay_secs: 1.5,
            max_aborted_descents: 5,
            speed_penalty: 1e3,
            gate: GateConfig::default(),
            track_deck_heave: false,
        }
    }
}

impl MultirotorConfig {
    /// The limits of a fresh goal both agents apply (`stale_after_secs`,
    /// `max_goal_delay_secs`).
    #[must_use]
    pub fn freshness_limits(&self) -> FreshnessLimits {
        FreshnessLimits {
            silence_secs: self.stale_after_secs,
            max_delay_secs: self.max_goal_delay_secs,
        }
    }
}

/// The platform agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlatformConfig {
    /// Which carrier the platform rides: the paper's unicycle (`model`, `weights`) or the
    /// surface vessel at sea (`usv`).
    pub carrier: CarrierKind,
    /// The unicycle carrier's model and limits (MODEL.md §2.2).
    pub model: Unicycle,
    /// MPC loop.
    pub mpc: MpcConfig<PlatformMpc>,
    /// The unicycle's OCP weights (MODEL.md §5.4).
    pub weights: PlatformWeights,
    /// The surface vessel, its OCP weights and its own velocity sensing (with
    /// `carrier = "usv"`).
    pub usv: UsvCarrierConfig,
    /// Start `[px, py, ψ]`, m and rad (the vessel starts at rest).
    pub start: [f64; 3],
    /// Deck height `z_d`, m.
    pub deck_height_m: f64,
    /// "Landing possible" when `|q − g^s| ≤ ε_p`, m.
    pub epsilon_p_m: f64,
    /// Once "landing possible", it is held while `|q − g^s| ≤` this, m (at least
    /// `epsilon_p_m`; equal to it, no hysteresis).
    pub epsilon_p_hold_m: f64,
    /// Phases per period in the map cost, `N_w`.
    pub n_w: usize,
    /// `λ_w` (overrides the derived λ_w* when set), 1/rad².
    pub lambda_w: Option<f64>,
    /// `λ_v` (overrides the derived λ_v* when set), 1/rad⁴.
    pub lambda_v: Option<f64>,
    /// `λ_h` of the heading term at sea on the vessel (overrides the derived λ_h*; 0
    /// switches the term off), 1/rad².
    pub lambda_h: Option<f64>,
    /// Keep the goal inside the GP's training box (MODEL.md §9); ignored with the oracle map.
    pub goal_in_data_box: bool,
}

impl Default for PlatformConfig {
    fn default() -> Self {
        Self {
            carrier: CarrierKind::Unicycle,
            model: Unicycle::default(),
            mpc: MpcConfig::default(),
            weights: PlatformWeights::default(),
            usv: UsvCarrierConfig::default(),
            start: [1.0, 1.0, 0.0],
            deck_height_m: 1.0,
            epsilon_p_m: 0.05,
            epsilon_p_hold_m: 0.1,
            n_w: 10,
            lambda_w: None,
            lambda_v: None,
            lambda_h: None,
            goal_in_data_box: true,
        }
    }
}

impl PlatformConfig {
    /// The carrier's arena half-width, m (`model.arena_half_width` or
    /// `usv.model.arena_half_width_m`).
    #[must_use]
    pub fn arena_half_width_m(&self) -> f64 {
        match self.carrier {
            CarrierKind::Unicycle => self.model.arena_half_width,
            CarrierKind::Usv => self.usv.model.arena_half_width_m,
        }
    }
}

/// The platform's carrier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CarrierKind {
    /// MODEL.md §2.2's unicycle, state `[p_x, p_y, ψ]`, input `[v, ω]`.
    #[default]
    Unicycle,
    /// Fossen's 3-DOF surface vessel ([`Usv`], the Otter by default), state
    /// `[x_n, y_n, ψ, u, v, r]`, input `[X, N]`.
    Usv,
}

/// The surface vessel as the carrier (`[platform.usv]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UsvCarrierConfig {
    /// The vessel's manoeuvring model and limits.
    pub model: Usv,
    /// Its OCP weights (their own defaults: forces, not speeds, are penalised).
    pub weights: UsvPlatformWeights,
    /// Noise (standard deviation) of the vessel's own surge and sway speed measurement
    /// (its navigation filter's), m/s.
    pub speed_noise_m_s: f64,
    /// Noise of its yaw-rate measurement (its gyro's), rad/s.
    pub yaw_rate_noise_rad_s: f64,
}

impl Default for UsvCarrierConfig {
    /// The Otter, its weights, and a GNSS-INS's 0.02 m/s and a MEMS gyro's 0.005 rad/s
    /// (docs/DECISIONS.md, "The vessel as the carrier").
    fn default() -> Self {
        Self {
            model: Usv::default(),
            weights: UsvPlatformWeights::default(),
            speed_noise_m_s: 0.02,
            yaw_rate_noise_rad_s: 0.005,
        }
    }
}

/// The wave driving the pad.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WaveConfig {
    /// The prescribed wave model (MODEL.md §3).
    pub model: WaveModel,
    /// Draw the wave clock's offset uniformly over one period from the seed (MODEL.md §8);
    /// otherwise use `phase_offset_secs`.
    pub random_phase: bool,
    /// Offset of the wave clock from the trial clock, s (when not random).
    pub phase_offset_secs: f64,
}

impl Default for WaveConfig {
    fn default() -> Self {
        Self {
            model: WaveModel::harsh(),
            random_phase: true,
            phase_offset_secs: 0.0,
        }
    }
}

/// Pose feedback (MODEL.md §8: 240 Hz, as the paper's Vicon).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensingConfig {
    /// Feedback rate, Hz.
    pub rate_hz: f64,
    /// Standard deviation of position noise, m.
    pub position_noise_m: f64,
    /// Standard deviation of the estimated velocity's noise, m/s.
    pub velocity_noise_m_s: f64,
    /// Standard deviation of attitude and heading noise, rad.
    pub attitude_noise_rad: f64,
    /// Standard deviation of the platform's own tilt measurement (online GP), deg.
    pub tilt_noise_deg: f64,
}

impl Default for SensingConfig {
    fn default() -> Self {
        Self {
            rate_hz: 240.0,
            position_noise_m: 1e-3,
            velocity_noise_m_s: 5e-3,
            attitude_noise_rad: 2e-3,
            tilt_noise_deg: 0.5,
        }
    }
}

/// What the multirotor does once the platform's agent is lost (`dmpc-cli agent`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LostPeerPolicy {
    /// Keep holding at the holding height (the MPC, which never descends on stale
    /// goals) until the platform is back or the trial ends.
    Hold,
    /// Hold for `lost_peer_hold_secs`, then land in place (on whatever is below).
    Land,
    /// Hold for `lost_peer_hold_secs`, then fly back over the start position at the
    /// holding height and hold there.
    Return,
}

/// The agents as separate processes: liveness and faults. Wall-clock times:
/// they judge the link, not the simulated world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DistributedConfig {
    /// A node silent for longer than this is lost, wall s.
    pub peer_timeout_secs: f64,
    /// Heartbeat period of every node, wall s.
    pub heartbeat_period_secs: f64,
    /// How long a node waits for the others at start (and an agent for a lost world
    /// before it gives up), wall s.
    pub startup_timeout_secs: f64,
    /// The multirotor's policy once the platform is lost.
    pub lost_peer: LostPeerPolicy,
    /// Trial time the multirotor holds before `land` or `return`, s.
    pub lost_peer_hold_secs: f64,
    /// Descent speed of `land`, m/s.
    pub land_speed_m_s: f64,
}

impl Default for DistributedConfig {
    fn default() -> Self {
        Self {
            peer_timeout_secs: 0.5,
            heartbeat_period_secs: 0.05,
            startup_timeout_secs: 30.0,
            lost_peer: LostPeerPolicy::Hold,
            lost_peer_hold_secs: 5.0,
            land_speed_m_s: 0.3,
        }
    }
}

/// The touchdown outcome (MODEL.md §8, our choice).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TouchdownConfig {
    /// Largest vertical speed relative to the pad at contact, m/s.
    pub max_speed_m_s: f64,
    /// Static friction `μ_s`: success needs `tan φ_tilt ≤ μ_s`.
    pub friction: f64,
}

impl Default for TouchdownConfig {
    fn default() -> Self {
        Self {
            max_speed_m_s: 0.5,
            friction: 0.30,
        }
    }
}

/// Where the GP map comes from, and online learning (MODEL.md §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GpConfig {
    /// A model file (JSON); without one the GP strategies train on the Experiment 3 data
    /// set of the configured wave (50 LHS points) with `train_seed`.
    pub model: Option<std::path::PathBuf>,
    /// Seed of the built-in training set when no model file is given.
    pub train_seed: u64,
    /// Learn online: the platform measures its tilt as it drives and updates the map.
    pub online: bool,
    /// Sliding-window size `N_d` in online mode.
    pub window: usize,
    /// Online mode starts from the model's hyperparameters and its first this many
    /// training points.
    pub initial_samples: usize,
    /// Tilt sampling period in online mode, s.
    pub sample_period_secs: f64,
    /// Re-conditioning period in online mode, s.
    pub recondition_period_secs: f64,
}

impl Default for GpConfig {
    fn default() -> Self {
        Self {
            model: None,
            train_seed: 3,
            online: false,
            window: 150,
            initial_samples: 5,
            sample_period_secs: 0.1,
            recondition_period_secs: 1.0,
        }
    }
}

/// One trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrialConfig {
    /// Seed of every random draw of the trial.
    pub seed: u64,
    /// The strategy (MODEL.md §7).
    pub strategy: Strategy,
    /// Time limit, s (a trial without touchdown by then is a time-out).
    pub time_limit_secs: f64,
    /// Simulator step, s.
    pub sim_dt_secs: f64,
    /// Multirotor agent.
    pub multirotor: MultirotorConfig,
    /// Platform agent.
    pub platform: PlatformConfig,
    /// Tilting pad.
    pub pad: TiltingPad,
    /// Wave.
    pub wave: WaveConfig,
    /// Pose feedback.
    pub sensing: SensingConfig,
    /// Goal-message link.
    pub channel: ChannelConfig,
    /// Touchdown outcome.
    pub touchdown: TouchdownConfig,
    /// GP map.
    pub gp: GpConfig,
    /// The agents as separate processes.
    pub distributed: DistributedConfig,
    /// How the simulated testbed departs from the models (every table left out,
    /// the ideal simulator of MODEL.md §8).
    pub realism: crate::realism::RealismConfig,
    /// The deck moves with a vessel in a sea, or replays a recorded motion;
    /// left out, the pad plays the prescribed wave of `[wave]` (MODEL.md §3).
    pub sea: Option<crate::sea::SeaConfig>,
}

impl Default for TrialConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            strategy: Strategy::Proposed,
            time_limit_secs: 30.0,
            sim_dt_secs: 1e-3,
            multirotor: MultirotorConfig::default(),
            platform: PlatformConfig::default(),
            pad: TiltingPad::default(),
            wave: WaveConfig::default(),
            sensing: SensingConfig::default(),
            channel: ChannelConfig::default(),
            touchdown: TouchdownConfig::default(),
            gp: GpConfig::default(),
            distributed: DistributedConfig::default(),
            realism: crate::realism::RealismConfig::default(),
            sea: None,
        }
    }
}

fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, format!("must be finite, got {v}")))
    }
}

fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be positive, got {v}")))
    }
}

fn nonnegative(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must not be negative, got {v}")))
    }
}

fn all_nonnegative(field: &str, v: &[f64]) -> Result<(), ConfigError> {
    for (i, &x) in v.iter().enumerate() {
        nonnegative(&format!("{field}[{i}]"), x)?;
    }
    Ok(())
}

impl TrialConfig {
    /// Parses TOML; absent keys take the defaults of MODEL.md.
    ///
    /// # Errors
    /// [`ConfigError::Parse`] for a syntax error, a wrong type or an unknown key (naming it
    /// and the valid keys) or an array shorter than its field, [`ConfigError::Invalid`] for
    /// an array longer than its field ([`check_array_lengths`]) and from
    /// [`TrialConfig::validate`].
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        let input: toml::Table =
            toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        check_array_lengths(&input, &config, "")?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as TOML (every key, with its value).
    ///
    /// # Errors
    /// [`ConfigError::Parse`] if a value cannot be written (a non-finite number).
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string(self).map_err(|e| ConfigError::Parse(e.to_string()))
    }

    /// Checks ranges and consistency.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the first bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_steps()?;
        validate_multirotor(&self.multirotor)?;
        validate_platform_vehicle(&self.platform)?;
        validate_starts(&self.multirotor, &self.platform)?;
        validate_platform_goals(&self.platform)?;
        validate_pad(&self.pad)?;
        self.validate_wave_and_sensing()?;
        validate_channel(&self.channel)?;
        self.validate_touchdown_gp_distributed()?;
        self.realism
            .validate()
            .map_err(|e| invalid(&e.field, e.reason))?;
        if let Some(sea) = &self.sea {
            sea.validate().map_err(|e| invalid("sea", e.to_string()))?;
            validate_sea_record(sea)?;
        }
        ranges::check(self)
    }

    /// The simulator's step and time limit.
    fn validate_steps(&self) -> Result<(), ConfigError> {
        positive("time_limit_secs", self.time_limit_secs)?;
        positive("sim_dt_secs", self.sim_dt_secs)?;
        if self.sim_dt_secs > 0.01 {
            return Err(invalid("sim_dt_secs", "must be at most 0.01 s"));
        }
        if self.time_limit_secs / self.sim_dt_secs > 1e8 {
            return Err(invalid("time_limit_secs", "more than 1e8 simulator steps"));
        }
        Ok(())
    }

    /// The wave and the sensors.
    fn validate_wave_and_sensing(&self) -> Result<(), ConfigError> {
        finite("wave.model.amplitude_deg", self.wave.model.amplitude_deg)?;
        finite("wave.model.offset_m", self.wave.model.offset_m)?;
        finite("wave.model.phase_secs", self.wave.model.phase_secs)?;
        finite("wave.phase_offset_secs", self.wave.phase_offset_secs)?;

        let s = &self.sensing;
        positive("sensing.rate_hz", s.rate_hz)?;
        nonnegative("sensing.position_noise_m", s.position_noise_m)?;
        nonnegative("sensing.velocity_noise_m_s", s.velocity_noise_m_s)?;
        nonnegative("sensing.attitude_noise_rad", s.attitude_noise_rad)?;
        nonnegative("sensing.tilt_noise_deg", s.tilt_noise_deg)?;
        Ok(())
    }

    /// The touchdown classification, the GP and the distributed system.
    fn validate_touchdown_gp_distributed(&self) -> Result<(), ConfigError> {
        positive("touchdown.max_speed_m_s", self.touchdown.max_speed_m_s)?;
        positive("touchdown.friction", self.touchdown.friction)?;
        let g = &self.gp;
        if g.initial_samples == 0 {
            return Err(invalid("gp.initial_samples", "must be at least 1"));
        }
        if g.window < 2 {
            return Err(invalid("gp.window", "must be at least 2"));
        }
        for (field, n) in [
            ("gp.window", g.window),
            ("gp.initial_samples", g.initial_samples),
        ] {
            gp::check_exact_size(field, n).map_err(|e| invalid(field, e.to_string()))?;
        }
        positive("gp.sample_period_secs", g.sample_period_secs)?;
        positive("gp.recondition_period_secs", g.recondition_period_secs)?;
        let d = &self.distributed;
        positive("distributed.peer_timeout_secs", d.peer_timeout_secs)?;
        positive("distributed.heartbeat_period_secs", d.heartbeat_period_secs)?;
        if d.heartbeat_period_secs >= d.peer_timeout_secs {
            return Err(invalid(
                "distributed.heartbeat_period_secs",
                "must be shorter than distributed.peer_timeout_secs",
            ));
        }
        positive("distributed.startup_timeout_secs", d.startup_timeout_secs)?;
        nonnegative("distributed.lost_peer_hold_secs", d.lost_peer_hold_secs)?;
        positive("distributed.land_speed_m_s", d.land_speed_m_s)?;
        Ok(())
    }
}

/// The multirotor agent's numbers (`[multirotor]`).
fn validate_multirotor(m: &MultirotorConfig) -> Result<(), ConfigError> {
    m.mpc.validate("multirotor.mpc")?;
    let mm = &m.model;
    positive("multirotor.model.gravity", mm.gravity)?;
    positive("multirotor.model.tau_roll_secs", mm.tau_roll_secs)?;
    positive("multirotor.model.tau_pitch_secs", mm.tau_pitch_secs)?;
    positive("multirotor.model.gain_roll", mm.gain_roll)?;
    positive("multirotor.model.gain_pitch", mm.gain_pitch)?;
    all_nonnegative("multirotor.model.drag", &mm.drag)?;
    positive("multirotor.model.max_tilt_cmd_rad", mm.max_tilt_cmd_rad)?;
    positive("multirotor.model.max_tilt_rad", mm.max_tilt_rad)?;
    positive("multirotor.model.max_speed", mm.max_speed)?;
    let [t_lo, t_hi] = mm.thrust_range;
    finite("multirotor.model.thrust_range[0]", t_lo)?;
    finite("multirotor.model.thrust_range[1]", t_hi)?;
    if !(t_lo < mm.gravity && mm.gravity < t_hi) {
        return Err(invalid(
            "multirotor.model.thrust_range",
            format!(
                "[{t_lo}, {t_hi}] must contain hover thrust g = {}",
                mm.gravity
            ),
        ));
    }
    all_nonnegative("multirotor.weights.q", &m.weights.q)?;
    all_nonnegative("multirotor.weights.r", &m.weights.r)?;
    all_nonnegative("multirotor.weights.w", &m.weights.w)?;
    if m.weights.r.contains(&0.0) {
        return Err(invalid(
            "multirotor.weights.r",
            "input weights must be positive",
        ));
    }
    for (i, &x) in m.start_m.iter().enumerate() {
        finite(&format!("multirotor.start_m[{i}]"), x)?;
    }
    positive("multirotor.holding_height_m", m.holding_height_m)?;
    positive("multirotor.epsilon_q_m", m.epsilon_q_m)?;
    nonnegative("multirotor.feet_offset_m", m.feet_offset_m)?;
    nonnegative("multirotor.deck_clearance_m", m.deck_clearance_m)?;
    positive("multirotor.goal_step_m", m.goal_step_m)?;
    positive("multirotor.rho_open", m.rho_open)?;
    if let Some(phi) = m.phi_open_deg {
        positive("multirotor.phi_open_deg", phi)?;
    }
    if let Some(phi) = m.gate.open_below_deg {
        positive("multirotor.gate.open_below_deg", phi)?;
        if phi > 30.0 {
            return Err(invalid(
                "multirotor.gate.open_below_deg",
                "must be at most 30°",
            ));
        }
    }
    if let Some(l) = m.lambda_u {
        nonnegative("multirotor.lambda_u", l)?;
    }
    positive("multirotor.stale_after_secs", m.stale_after_secs)?;
    positive("multirotor.max_goal_delay_secs", m.max_goal_delay_secs)?;
    if m.max_aborted_descents == 0 {
        return Err(invalid(
            "multirotor.max_aborted_descents",
            "must be at least 1",
        ));
    }
    nonnegative("multirotor.speed_penalty", m.speed_penalty)?;
    nonnegative("multirotor.gate.ucb_kappa", m.gate.ucb_kappa)?;
    positive("multirotor.gate.sample_radius_m", m.gate.sample_radius_m)?;
    Ok(())
}

/// The platform's loop, model and weights (`[platform]`, before its start).
fn validate_platform_vehicle(p: &PlatformConfig) -> Result<(), ConfigError> {
    p.mpc.validate("platform.mpc")?;
    // Both carriers' tables, whichever runs: a bad `[platform.usv]` is an error even when
    // the unicycle carries the pad (the file says something that cannot be).
    validate_usv_carrier(p)?;
    // A `[platform.usv]` setting under the unicycle would be ignored: refused by name.
    if p.carrier == CarrierKind::Unicycle
        && let Some(field) = first_difference(&p.usv, &UsvCarrierConfig::default(), "platform.usv")
    {
        return Err(invalid(
            &field,
            "is a setting of the vessel carrier, but platform.carrier is \"unicycle\", which does not use it: set platform.carrier = \"usv\", or remove the key",
        ));
    }
    positive("platform.model.max_speed", p.model.max_speed)?;
    positive("platform.model.max_turn_rate", p.model.max_turn_rate)?;
    positive("platform.model.arena_half_width", p.model.arena_half_width)?;
    positive("platform.model.mass_kg", p.model.mass_kg)?;
    all_nonnegative("platform.weights.q", &p.weights.q)?;
    all_nonnegative("platform.weights.r", &p.weights.r)?;
    all_nonnegative("platform.weights.w", &p.weights.w)?;
    if p.weights.r.contains(&0.0) {
        return Err(invalid(
            "platform.weights.r",
            "input weights must be positive",
        ));
    }
    Ok(())
}

/// A `[sea]` that replays a record uses neither its sea state (but for the peak period,
/// the period the learned maps assume) nor its vessel: a setting of either that differs
/// from its default would say the deck is something it is not, so it is refused by name.
fn validate_sea_record(sea: &crate::sea::SeaConfig) -> Result<(), ConfigError> {
    let Some(record) = &sea.record else {
        return Ok(());
    };
    let unused_state = crate::sea::SeaState {
        peak_period_secs: sea.state.peak_period_secs,
        ..crate::sea::SeaState::default()
    };
    let field = first_difference(&sea.state, &unused_state, "sea.state")
        .or_else(|| first_difference(&sea.vessel, &crate::sea::Vessel::default(), "sea.vessel"));
    match field {
        Some(field) => Err(invalid(
            &field,
            format!(
                "the deck replays sea.record ({}), which does not use it: a record is its own vessel's motion in its own sea (only sea.state.peak_period_secs, the period the learned maps assume, applies); remove the key, or the record",
                record.display()
            ),
        )),
        None => Ok(()),
    }
}

/// The vessel carrier (`[platform.usv]`): its model, weights and noise, through the OCP's
/// own checks ([`crate::mpc::UsvPlatformOcp::validate`]).
fn validate_usv_carrier(p: &PlatformConfig) -> Result<(), ConfigError> {
    let u = &p.usv;
    ranges::check_usv_model(&u.model)?;
    let ocp = crate::mpc::UsvPlatformOcp {
        model: u.model.clone(),
        weights: u.weights.clone().into(),
        horizon: p.mpc.horizon,
        dt_secs: p.mpc.dt_secs,
        ..Default::default()
    };
    ocp.validate().map_err(|e| {
        let field = match e {
            crate::mpc::usv_platform::UsvPlatformError::Model(m) => {
                format!("platform.usv.model.{}", m.field())
            }
            crate::mpc::usv_platform::UsvPlatformError::Invalid { field }
            | crate::mpc::usv_platform::UsvPlatformError::Empty { field } => {
                format!("platform.usv.{field}")
            }
            crate::mpc::usv_platform::UsvPlatformError::GoalBox => "platform.usv".into(),
        };
        invalid(&field, e.to_string())
    })?;
    if u.weights.r.contains(&0.0) {
        return Err(invalid(
            "platform.usv.weights.r",
            "input weights must be positive",
        ));
    }
    nonnegative("platform.usv.speed_noise_m_s", u.speed_noise_m_s)?;
    nonnegative("platform.usv.yaw_rate_noise_rad_s", u.yaw_rate_noise_rad_s)?;
    Ok(())
}

/// Both start positions: finite, inside the arena, the multirotor above the deck.
fn validate_starts(m: &MultirotorConfig, p: &PlatformConfig) -> Result<(), ConfigError> {
    let a = p.arena_half_width_m();
    for (i, &x) in p.start.iter().enumerate() {
        finite(&format!("platform.start[{i}]"), x)?;
    }
    if p.start[0].abs() > a || p.start[1].abs() > a {
        return Err(invalid(
            "platform.start",
            format!(
                "({}, {}) is outside the arena |x|, |y| ≤ {a}",
                p.start[0], p.start[1]
            ),
        ));
    }
    if m.start_m[0].abs() > a || m.start_m[1].abs() > a {
        return Err(invalid(
            "multirotor.start_m",
            format!("outside the arena ±{a}"),
        ));
    }
    finite("platform.deck_height_m", p.deck_height_m)?;
    if m.start_m[2] - m.feet_offset_m <= p.deck_height_m {
        return Err(invalid(
            "multirotor.start_m",
            "the multirotor must start above the deck",
        ));
    }
    Ok(())
}

/// The platform's goal tolerances, phases and tilt weights.
fn validate_platform_goals(p: &PlatformConfig) -> Result<(), ConfigError> {
    positive("platform.epsilon_p_m", p.epsilon_p_m)?;
    finite("platform.epsilon_p_hold_m", p.epsilon_p_hold_m)?;
    if p.epsilon_p_hold_m < p.epsilon_p_m {
        return Err(invalid(
            "platform.epsilon_p_hold_m",
            format!("must be at least platform.epsilon_p_m ({})", p.epsilon_p_m),
        ));
    }
    check_count(p.n_w, &N_W_RANGE).map_err(|reason| invalid("platform.n_w", reason))?;
    if let Some(l) = p.lambda_w {
        nonnegative("platform.lambda_w", l)?;
    }
    if let Some(l) = p.lambda_v {
        nonnegative("platform.lambda_v", l)?;
    }
    Ok(())
}

/// The tilting pad (`[pad]`), fixed by the firmware when `servo_frames` is set.
fn validate_pad(pad: &TiltingPad) -> Result<(), ConfigError> {
    positive("pad.range_rad", pad.range_rad)?;
    positive("pad.resolution_rad", pad.resolution_rad)?;
    positive("pad.max_rate_rad_s", pad.max_rate_rad_s)?;
    positive("pad.side_m", pad.side_m)?;
    positive("pad.inertia_kg_m2", pad.inertia_kg_m2)?;
    if pad.servo_frames {
        let firmware = TiltingPad::default();
        let fields = [
            ("pad.range_rad", pad.range_rad, firmware.range_rad),
            (
                "pad.resolution_rad",
                pad.resolution_rad,
                firmware.resolution_rad,
            ),
            (
                "pad.max_rate_rad_s",
                pad.max_rate_rad_s,
                firmware.max_rate_rad_s,
            ),
        ];
        for (field, value, fixed) in fields {
            if (value - fixed).abs() > 1e-12 {
                return Err(invalid(
                    field,
                    format!(
                        "is fixed by the firmware ({fixed}) when pad.servo_frames is set, got {value}"
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The goal link (`[channel]`).
fn validate_channel(c: &ChannelConfig) -> Result<(), ConfigError> {
    nonnegative("channel.latency_secs", c.latency_secs)?;
    nonnegative("channel.jitter_secs", c.jitter_secs)?;
    finite("channel.drop_probability", c.drop_probability)?;
    if !(0.0..=1.0).contains(&c.drop_probability) {
        return Err(invalid("channel.drop_probability", "must be in [0, 1]"));
    }
    for (i, w) in c.outages.iter().enumerate() {
        finite(&format!("channel.outages[{i}][0]"), w[0])?;
        finite(&format!("channel.outages[{i}][1]"), w[1])?;
        if w[1] < w[0] {
            return Err(invalid(
                &format!("channel.outages[{i}]"),
                "the end is before the start",
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact values by construction
mod tests {
    use super::*;

    #[test]
    fn empty_text_is_the_spec_default() {
        let c = TrialConfig::from_toml("").unwrap();
        assert_eq!(c, TrialConfig::default());
        assert_eq!(c.multirotor.mpc.horizon, 20);
        assert_eq!(c.platform.mpc.rate_hz, 10.0);
        assert_eq!(c.sensing.rate_hz, 240.0);
    }

    #[test]
    fn round_trips_through_toml() {
        let mut c = TrialConfig {
            seed: 7,
            strategy: Strategy::UavTilt,
            ..TrialConfig::default()
        };
        c.channel.outages = vec![[1.0, 2.0]];
        c.multirotor.lambda_u = Some(3.0);
        let text = c.to_toml().unwrap();
        assert_eq!(TrialConfig::from_toml(&text).unwrap(), c);
    }

    #[test]
    fn unknown_keys_are_named_with_the_valid_ones() {
        let e = TrialConfig::from_toml("[platform]\nstart_pos = [0.0, 0.0, 0.0]\n").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("start_pos") && msg.contains("deck_height_m"),
            "{msg}"
        );
        let e = TrialConfig::from_toml("sead = 3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sead") && e.contains("strategy"), "{e}");
        let e = TrialConfig::from_toml("strategy = \"bold\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bold") && e.contains("proposed"), "{e}");
    }

    #[test]
    fn malformed_values_name_their_field() {
        for (text, field) in [
            ("[multirotor.mpc]\nhorizon = 1\n", "multirotor.mpc.horizon"),
            ("[platform]\nstart = [3.0, 0.0, 0.0]\n", "platform.start"),
            (
                "[channel]\ndrop_probability = 1.5\n",
                "channel.drop_probability",
            ),
            ("[channel]\noutages = [[2.0, 1.0]]\n", "channel.outages[0]"),
            (
                "[multirotor.model]\nthrust_range = [10.0, 17.0]\n",
                "thrust_range",
            ),
            ("[sensing]\nrate_hz = 0.0\n", "sensing.rate_hz"),
            (
                "[multirotor]\nmax_goal_delay_secs = -1.0\n",
                "multirotor.max_goal_delay_secs",
            ),
            (
                "[multirotor]\nmax_aborted_descents = 0\n",
                "multirotor.max_aborted_descents",
            ),
            (
                "[pad]\nservo_frames = true\nmax_rate_rad_s = 3.0\n",
                "pad.max_rate_rad_s",
            ),
            ("time_limit_secs = -1.0\n", "time_limit_secs"),
            (
                "[multirotor]\nstart_m = [0.0, 0.0, 1.0]\n",
                "multirotor.start_m",
            ),
        ] {
            let e = TrialConfig::from_toml(text).unwrap_err().to_string();
            assert!(e.contains(field), "{text}: {e}");
        }
        assert!(TrialConfig::from_toml("[pad]\nservo_frames = true\n").is_ok());
        assert!(TrialConfig::from_toml("seed = \"x\"").is_err());
        assert!(TrialConfig::from_toml("[[[").is_err());
    }

    #[test]
    fn an_array_longer_than_its_field_is_refused_naming_it() {
        for (text, want) in [
            (
                "[multirotor.model]\nthrust_range = [2.0, 17.0, 99.0, \"junk\", [1, 2]]\n",
                "configuration field `multirotor.model.thrust_range`: a fixed-length array: expected 2 elements, found 5",
            ),
            // Too short is the reader's own error, naming the line.
            (
                "[platform]\nstart = [0.5, 0.5]\n",
                "invalid length 2, expected an array of length 3",
            ),
            (
                "[channel]\noutages = [[1.0, 2.0], [3.0, 4.0, 5.0]]\n",
                "configuration field `channel.outages[1]`: a fixed-length array: expected 2 elements, found 3",
            ),
        ] {
            let e = TrialConfig::from_toml(text).unwrap_err().to_string();
            assert!(e.contains(want), "{text}: {e}");
        }
        let ok =
            TrialConfig::from_toml("[multirotor.model]\nthrust_range = [2.0, 17.0]\n").unwrap();
        assert_eq!(ok.multirotor.model.thrust_range, [2.0, 17.0]);
    }

    #[test]
    fn a_vessel_setting_under_the_unicycle_is_refused_naming_it() {
        let e = TrialConfig::from_toml("[platform.usv.model]\nmass_kg = 70.0\n")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "configuration field `platform.usv.model.mass_kg`: is a setting of the vessel carrier, but platform.carrier is \"unicycle\", which does not use it: set platform.carrier = \"usv\", or remove the key"
        );
        let c = TrialConfig::from_toml(
            "[platform]\ncarrier = \"usv\"\n[platform.usv.model]\nmass_kg = 70.0\n",
        )
        .unwrap();
        assert_eq!(c.platform.usv.model.mass_kg, 70.0);
        // The full printed configuration (every key at its default) is accepted.
        let text = TrialConfig::default().to_toml().unwrap();
        assert!(TrialConfig::from_toml(&text).is_ok());
    }

    #[test]
    fn a_sea_state_or_vessel_beside_a_record_is_refused_naming_the_key() {
        let e = TrialConfig::from_toml(
            "[sea]\nrecord = \"deck.csv\"\n[sea.state]\nsignificant_height_m = 0.3\n",
        )
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            "configuration field `sea.state.significant_height_m`: the deck replays sea.record (deck.csv), which does not use it: a record is its own vessel's motion in its own sea (only sea.state.peak_period_secs, the period the learned maps assume, applies); remove the key, or the record"
        );
        let e = TrialConfig::from_toml(
            "[sea]\nrecord = \"deck.csv\"\n[sea.vessel]\ndamping_ratios = [0.2, 0.2, 0.2]\n",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("`sea.vessel.damping_ratios`"), "{e}");
        // The period the maps assume applies to a record.
        let c = TrialConfig::from_toml(
            "[sea]\nrecord = \"deck.csv\"\n[sea.state]\npeak_period_secs = 3.0\n",
        )
        .unwrap();
        assert_eq!(c.sea.unwrap().state.peak_period_secs, 3.0);
    }
}
