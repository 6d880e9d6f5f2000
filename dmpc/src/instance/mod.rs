//! OCP instance files (MODEL.md §10): one JSON file that fully defines one agent's OCP at one
//! instant, so that any other solver can rebuild and solve exactly the same problem. The
//! schema is documented in `docs/instance-format.md`; [`INSTANCE_VERSION`] is its version.
//!
//! The multirotor's OCP (module [`crate::mpc::multirotor`]) is
//!
//! ```text
//! min Σ_{k=1..N} ‖x_k − x_g‖²_Q + ρ_v Σ_i max(0, |v_{k,i}| − v_max)² + Σ_{k<N} ‖u_k − u_hover‖²_R
//!     + ‖g − [g^s, z_c]‖²_W + c_tilt · h(g_z − z_d)
//! ```
//!
//! with `c_tilt = λ_u max(0, Σ_{k=1..N} μ([g^s, t_wave + δ k]))` once landing is allowed,
//! the platform's
//!
//! ```text
//! min Σ_{k=1..N} ‖q_k − g‖²_Q + Σ_{k<N} ‖u_k‖²_R + ‖g − g^m_xy‖²_W
//!     + λ_w Σ_{j<N_w} μ([g, T_w j/N_w]) + λ_v Σ_{j<N_w} σ²([g, T_w j/N_w])
//! ```
//!
//! both subject to RK4 multiple-shooting dynamics, `x_0` fixed and the boxes of MODEL.md §2.
//! An instance is built with [`OcpInstance::build`] into the same [`MultirotorOcp`] /
//! [`PlatformOcp`] the agents solve, and solved with [`InstanceSolver`].

use std::rc::Rc;

use serde::{Deserialize, Serialize};
use solver::{AutoDiff, Bounds, HessianMode, OcpModel, Settings, Solution, Solver, WarmStart};

use crate::channel::AgentKind;
use crate::config::{HORIZON_RANGE, N_W_RANGE, SolveMode, check_count};
use crate::models::{Multirotor, Unicycle};
use crate::mpc::multirotor::{self, MultirotorOcp, MultirotorWeights, Param};
use crate::mpc::platform::{self, PlatformOcp, PlatformWeights};
pub use crate::tilt::MapSpec;
use crate::tilt::{GpMap, TiltMap, WaveModel};

/// The value of [`OcpInstance::format`].
pub const INSTANCE_FORMAT: &str = "dmpc-ocp-instance";
/// Schema version written to agent files ([`OcpInstance::version`]); they may carry
/// [`STANDARD_VERSION`] too (version 2 changed nothing for them).
pub const INSTANCE_VERSION: u32 = 1;

mod any;
mod standard;
pub use any::{AnyInstance, AnySolver};
pub use standard::{
    ChainSpec, PendulumSpec, STANDARD_VERSION, StandardGuess, StandardInstance, StandardProblem,
};

/// Why an instance file could not be read, checked or built. Every variant names the
/// field (a JSON path such as `multirotor.weights.q[3]`) or the cause.
#[derive(Debug, thiserror::Error)]
pub enum InstanceError {
    /// Not JSON, or not of the schema (a missing field, a wrong type, `null` for a number).
    #[error("instance file: at `{path}`: {message}")]
    Parse {
        /// JSON path of the offending value (`.` for the top level).
        path: String,
        /// What serde reported.
        message: String,
    },
    /// A field holds a value outside its domain.
    #[error("instance field `{field}`: {reason}")]
    Invalid {
        /// The field.
        field: String,
        /// Why it is invalid.
        reason: String,
    },
    /// The GP of the map could not be rebuilt.
    #[error("instance field `map.model`: {0}")]
    Gp(gp::GpError),
    /// The solver rejected the rebuilt problem.
    #[error("solver: {0}")]
    Solve(solver::SolveError),
    /// Writing JSON failed.
    #[error("instance JSON: {0}")]
    Json(serde_json::Error),
    /// The file could not be read, or is larger than [`MAX_INSTANCE_FILE_BYTES`] (the
    /// message names the file and the cause).
    #[error("{0}")]
    Read(gp::ReadError),
}

/// The largest instance file read, bytes: 64 MB. The largest legitimate instance, the
/// multirotor's OCP at horizon 500 with a GP map of 2000 points, is under 0.4 MB
/// (`export-ocp` wrote 128 kB at horizon 500 with a 200-point map, and 2000 more points
/// are 0.24 MB); a stream such as `/dev/zero` is refused after 64 MB.
pub const MAX_INSTANCE_FILE_BYTES: u64 = 64_000_000;

/// Reads an instance file (at most [`MAX_INSTANCE_FILE_BYTES`]).
fn read_instance_file(path: &std::path::Path) -> Result<String, InstanceError> {
    gp::read_text_bounded(path, MAX_INSTANCE_FILE_BYTES, "instance file")
        .map_err(InstanceError::Read)
}

// The wrapped errors are part of the message, not a source (so an error chain does not
// print them twice).
impl From<gp::GpError> for InstanceError {
    fn from(e: gp::GpError) -> Self {
        InstanceError::Gp(e)
    }
}

impl From<solver::SolveError> for InstanceError {
    fn from(e: solver::SolveError) -> Self {
        InstanceError::Solve(e)
    }
}

impl From<serde_json::Error> for InstanceError {
    fn from(e: serde_json::Error) -> Self {
        InstanceError::Json(e)
    }
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> InstanceError {
    InstanceError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

fn finite(field: &str, values: &[f64]) -> Result<(), InstanceError> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(invalid(format!("{field}[{i}]"), format!("not finite: {v}")));
        }
    }
    Ok(())
}

fn finite1(field: &str, v: f64) -> Result<(), InstanceError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, format!("not finite: {v}")))
    }
}

fn positive(field: &str, v: f64) -> Result<(), InstanceError> {
    finite1(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("must be positive, got {v}")))
    }
}

fn nonnegative1(field: &str, v: f64) -> Result<(), InstanceError> {
    finite1(field, v)?;
    if v < 0.0 {
        return Err(invalid(field, format!("must be ≥ 0, got {v}")));
    }
    Ok(())
}

fn nonnegative(field: &str, values: &[f64]) -> Result<(), InstanceError> {
    finite(field, values)?;
    for (i, v) in values.iter().enumerate() {
        if *v < 0.0 {
            return Err(invalid(
                format!("{field}[{i}]"),
                format!("must be ≥ 0, got {v}"),
            ));
        }
    }
    Ok(())
}

fn ordered(lb_field: &str, lb: &[f64], ub_field: &str, ub: &[f64]) -> Result<(), InstanceError> {
    finite(lb_field, lb)?;
    finite(ub_field, ub)?;
    for i in 0..lb.len().min(ub.len()) {
        if lb[i] > ub[i] {
            return Err(invalid(
                format!("{lb_field}[{i}]"),
                format!(
                    "lower bound {} above upper bound {ub_field}[{i}] = {}",
                    lb[i], ub[i]
                ),
            ));
        }
    }
    Ok(())
}

/// Where an instance came from (informational; not part of the problem).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstanceSource {
    /// Strategy of the trial (MODEL.md §7).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strategy: Option<String>,
    /// Seed of the trial.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Landing phase of the multirotor at the solve (`approach` or `descent`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase: Option<String>,
    /// Free text (e.g. the command that made the file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// The multirotor model of MODEL.md §2.1 with its limits (every field required).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MultirotorModelSpec {
    /// Gravity g, m/s².
    pub gravity: f64,
    /// Roll time constant τφ, s.
    pub tau_roll_secs: f64,
    /// Roll gain kφ.
    pub gain_roll: f64,
    /// Pitch time constant τθ, s.
    pub tau_pitch_secs: f64,
    /// Pitch gain kθ.
    pub gain_pitch: f64,
    /// Linear drag (dx, dy, dz), 1/s.
    pub drag: [f64; 3],
    /// |φ_c|, |θ_c| ≤ this, rad.
    pub max_tilt_cmd_rad: f64,
    /// T ∈ [T_min, T_max], m/s².
    pub thrust_range: [f64; 2],
    /// |φ|, |θ| ≤ this, rad.
    pub max_tilt_rad: f64,
    /// v_max of the soft speed limit, m/s.
    pub max_speed: f64,
}

impl From<&Multirotor> for MultirotorModelSpec {
    fn from(m: &Multirotor) -> Self {
        Self {
            gravity: m.gravity,
            tau_roll_secs: m.tau_roll_secs,
            gain_roll: m.gain_roll,
            tau_pitch_secs: m.tau_pitch_secs,
            gain_pitch: m.gain_pitch,
            drag: m.drag,
            max_tilt_cmd_rad: m.max_tilt_cmd_rad,
            thrust_range: m.thrust_range,
            max_tilt_rad: m.max_tilt_rad,
            max_speed: m.max_speed,
        }
    }
}

impl MultirotorModelSpec {
    fn to_model(&self) -> Multirotor {
        Multirotor {
            gravity: self.gravity,
            tau_roll_secs: self.tau_roll_secs,
            gain_roll: self.gain_roll,
            tau_pitch_secs: self.tau_pitch_secs,
            gain_pitch: self.gain_pitch,
            drag: self.drag,
            max_tilt_cmd_rad: self.max_tilt_cmd_rad,
            thrust_range: self.thrust_range,
            max_tilt_rad: self.max_tilt_rad,
            max_speed: self.max_speed,
        }
    }

    fn validate(&self, path: &str) -> Result<(), InstanceError> {
        positive(&format!("{path}.gravity"), self.gravity)?;
        positive(&format!("{path}.tau_roll_secs"), self.tau_roll_secs)?;
        finite1(&format!("{path}.gain_roll"), self.gain_roll)?;
        positive(&format!("{path}.tau_pitch_secs"), self.tau_pitch_secs)?;
        finite1(&format!("{path}.gain_pitch"), self.gain_pitch)?;
        finite(&format!("{path}.drag"), &self.drag)?;
        positive(&format!("{path}.max_tilt_cmd_rad"), self.max_tilt_cmd_rad)?;
        ordered(
            &format!("{path}.thrust_range"),
            &self.thrust_range[..1],
            &format!("{path}.thrust_range"),
            &self.thrust_range[1..],
        )
        .map_err(|_| {
            invalid(
                format!("{path}.thrust_range"),
                format!(
                    "need finite T_min ≤ T_max, got {:?} (lower bound above upper bound)",
                    self.thrust_range
                ),
            )
        })?;
        positive(&format!("{path}.max_tilt_rad"), self.max_tilt_rad)?;
        positive(&format!("{path}.max_speed"), self.max_speed)
    }
}

/// Diagonal weights of the multirotor OCP (every field required).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MultirotorWeightsSpec {
    /// diag Q_m on `x − x_g`.
    pub q: [f64; 8],
    /// diag R_m on `u − u_hover`.
    pub r: [f64; 3],
    /// diag W_m on `g^m − [g^s, z_c]`.
    pub w: [f64; 3],
}

/// The multirotor's part of an instance: model, weights, goal box, landing state and
/// the parameter vector θ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MultirotorSpec {
    /// Model parameters and limits.
    pub model: MultirotorModelSpec,
    /// Weights.
    pub weights: MultirotorWeightsSpec,
    /// Holding height h_d of the landing function, m.
    pub holding_height_m: f64,
    /// ρ_v of the soft speed limit, per (m/s)².
    pub speed_penalty: f64,
    /// Lower bound of the goal `g^m` (the arena, the deck, the trust region in z), m.
    pub goal_lb: [f64; 3],
    /// Upper bound of the goal, m.
    pub goal_ub: [f64; 3],
    /// Landing allowed (latched) at this solve: `z_c = z_d` and the tilt term active.
    pub landing: bool,
    /// λ_u of the tilt term, rad⁻² (0 when the strategy does not use it).
    pub lambda_u: f64,
    /// The platform's last goal `g^s`, m (θ[0..2]).
    pub platform_goal: [f64; 2],
    /// Coupling altitude z_c, m (`θ[2]`).
    pub coupling_altitude_m: f64,
    /// `c_tilt = λ_u max(0, Σ_{k=1..N} μ([g^s, t_wave + δ k]))` (`θ[3]`; 0 unless landing).
    pub tilt_weight: f64,
    /// Deck height z_d, m (`θ[4]`).
    pub deck_height_m: f64,
}

/// The platform carrier of MODEL.md §2.2 (every field required).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformModelSpec {
    /// |v| ≤ this, m/s.
    pub max_speed: f64,
    /// |ω| ≤ this, rad/s.
    pub max_turn_rate: f64,
    /// |px|, |py| ≤ this, m.
    pub arena_half_width: f64,
    /// Mass, kg (kinetic energy only; not in the OCP).
    pub mass_kg: f64,
}

/// Diagonal weights of the platform OCP (every field required).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformWeightsSpec {
    /// diag Q_s on `q_k − g^s`.
    pub q: [f64; 2],
    /// diag R_s on `[v, ω]`.
    pub r: [f64; 2],
    /// diag W_s on `g^s − g^m_xy`.
    pub w: [f64; 2],
}

/// The platform's part of an instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformSpec {
    /// Model parameters and limits.
    pub model: PlatformModelSpec,
    /// Weights.
    pub weights: PlatformWeightsSpec,
    /// λ_w of the mean tilt term, rad⁻².
    pub lambda_w: f64,
    /// λ_v of the variance term, rad⁻⁴.
    pub lambda_v: f64,
    /// N_w, phases sampled per period.
    pub n_w: usize,
    /// Lower bound of the goal `g^s` (arena, or the GP's data box), m.
    pub goal_lb: [f64; 2],
    /// Upper bound of the goal, m.
    pub goal_ub: [f64; 2],
    /// The multirotor's last goal `g^m_xy`, m (θ).
    pub multirotor_goal: [f64; 2],
}

impl MapSpec {
    /// Rebuilds the map.
    ///
    /// # Errors
    /// An invalid wave or GP.
    pub fn to_map(&self) -> Result<Rc<dyn TiltMap>, InstanceError> {
        match self {
            MapSpec::Oracle {
                amplitude_deg,
                offset_m,
                phase_secs,
                period_secs,
            } => {
                finite1("map.amplitude_deg", *amplitude_deg)?;
                finite1("map.offset_m", *offset_m)?;
                finite1("map.phase_secs", *phase_secs)?;
                let wave = WaveModel {
                    amplitude_deg: *amplitude_deg,
                    offset_m: *offset_m,
                    phase_secs: *phase_secs,
                };
                #[allow(clippy::float_cmp)] // the wave's period is exactly 2 s
                if *period_secs != wave.period_secs() {
                    return Err(invalid(
                        "map.period_secs",
                        format!("the wave's period is {} s", wave.period_secs()),
                    ));
                }
                Ok(Rc::new(wave))
            }
            MapSpec::Gp {
                model, period_secs, ..
            } => {
                let map = GpMap::new(model.clone().into_gp()?)?;
                if (map.period_secs() - period_secs).abs() > 1e-12 {
                    return Err(invalid(
                        "map.period_secs",
                        format!("the GP's period is {} s", map.period_secs()),
                    ));
                }
                Ok(Rc::new(map))
            }
        }
    }
}

/// A primal initial guess: states `x_0..x_N`, inputs `u_0..u_{N−1}`, goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialGuess {
    /// `N + 1` states of `nx` entries.
    pub states: Vec<Vec<f64>>,
    /// `N` inputs of `nu` entries.
    pub inputs: Vec<Vec<f64>>,
    /// The goal (`np` entries).
    pub goal: Vec<f64>,
}

/// The Hessian approximation on an instance's solver section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HessianSpec {
    /// Gauss-Newton on the least-squares terms, exact on the rest.
    GaussNewton,
    /// Exact Hessian of the Lagrangian.
    Exact,
    /// Gauss-Newton until it converges slowly, then exact ([`HessianMode::Hybrid`]).
    Hybrid,
}

impl From<HessianSpec> for HessianMode {
    fn from(h: HessianSpec) -> Self {
        match h {
            HessianSpec::GaussNewton => HessianMode::GaussNewton,
            HessianSpec::Exact => HessianMode::Exact,
            HessianSpec::Hybrid => HessianMode::Hybrid,
        }
    }
}

impl From<HessianMode> for HessianSpec {
    fn from(h: HessianMode) -> Self {
        match h {
            HessianMode::GaussNewton => HessianSpec::GaussNewton,
            HessianMode::Exact => HessianSpec::Exact,
            HessianMode::Hybrid => HessianSpec::Hybrid,
        }
    }
}

/// How the agent solved this instance in its trial (informational: the problem is the
/// same whatever solves it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// Hessian of the agent's SQP.
    pub hessian: HessianSpec,
    /// RTI or converged.
    pub mode: SolveMode,
    /// KKT tolerance in converged mode.
    pub tol: f64,
    /// SQP iteration limit in converged mode.
    pub max_iter: usize,
}

/// One agent's OCP at one instant (MODEL.md §10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OcpInstance {
    /// Always [`INSTANCE_FORMAT`].
    pub format: String,
    /// [`INSTANCE_VERSION`].
    pub version: u32,
    /// Which agent's OCP.
    pub agent: AgentKind,
    /// Provenance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<InstanceSource>,
    /// Trial time of the solve t0, s.
    pub t0_secs: f64,
    /// The wave clock at t0, s (the map's time input; MODEL.md §4).
    pub t_wave_secs: f64,
    /// Horizon N.
    pub horizon: usize,
    /// Step δ, s.
    pub dt_secs: f64,
    /// The initial state `x_0` (8 for the multirotor, 3 for the platform).
    pub x0: Vec<f64>,
    /// The multirotor's OCP data (required iff `agent` is `multirotor`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub multirotor: Option<MultirotorSpec>,
    /// The platform's OCP data (required iff `agent` is `platform`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub platform: Option<PlatformSpec>,
    /// The tilt map (absent: the strategy uses none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map: Option<MapSpec>,
    /// The primal initial guess (absent: the solver's cold start).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_guess: Option<InitialGuess>,
    /// How the agent solved it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverSpec>,
}

/// An instance rebuilt into the agent's OCP, its bounds and its parameter vector θ.
#[derive(Debug, Clone)]
pub enum BuiltOcp {
    /// The multirotor's.
    Multirotor {
        /// The OCP.
        ocp: MultirotorOcp,
        /// Its bounds (goal box as in the instance).
        bounds: Bounds,
        /// θ.
        param: Vec<f64>,
    },
    /// The platform's.
    Platform {
        /// The OCP.
        ocp: PlatformOcp,
        /// Its bounds.
        bounds: Bounds,
        /// θ.
        param: Vec<f64>,
    },
}

impl OcpInstance {
    /// Parses and validates JSON text.
    ///
    /// # Errors
    /// [`InstanceError::Parse`] with the JSON path, or a validation error naming the field.
    pub fn from_json(text: &str) -> Result<Self, InstanceError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let inst: OcpInstance =
            serde_path_to_error::deserialize(de).map_err(|e| InstanceError::Parse {
                path: e.path().to_string(),
                message: e.inner().to_string(),
            })?;
        inst.validate()?;
        Ok(inst)
    }

    /// Reads, parses and validates a file.
    ///
    /// # Errors
    /// As [`Self::from_json`], or [`InstanceError::Read`].
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, InstanceError> {
        Self::from_json(&read_instance_file(path.as_ref())?)
    }

    /// Pretty JSON text.
    ///
    /// # Errors
    /// [`InstanceError::Json`] (a non-finite number cannot be written).
    pub fn to_json(&self) -> Result<String, InstanceError> {
        self.validate()?;
        Ok(compact_number_arrays(&serde_json::to_string_pretty(self)?))
    }

    /// State and input dimensions and the goal's `(nx, nu, np)` of the agent.
    #[must_use]
    pub fn sizes(&self) -> (usize, usize, usize) {
        match self.agent {
            AgentKind::Multirotor => (8, 3, 3),
            AgentKind::Platform => (3, 2, 2),
        }
    }

    /// Number of decision variables `(N+1) nx + N nu + np` (with `x_0`).
    #[must_use]
    pub fn n_variables(&self) -> usize {
        let (nx, nu, np) = self.sizes();
        (self.horizon + 1) * nx + self.horizon * nu + np
    }

    /// Checks every field: format, version, sizes, finite values, positive steps and
    /// weights ≥ 0, `lb ≤ ub`, the agent's section present.
    ///
    /// # Errors
    /// [`InstanceError::Invalid`] naming the field.
    pub fn validate(&self) -> Result<(), InstanceError> {
        if self.format != INSTANCE_FORMAT {
            return Err(invalid(
                "format",
                format!("expected \"{INSTANCE_FORMAT}\", got \"{}\"", self.format),
            ));
        }
        if !(INSTANCE_VERSION..=STANDARD_VERSION).contains(&self.version) {
            return Err(invalid(
                "version",
                format!(
                    "unsupported instance version {} (this build reads \
                     {INSTANCE_VERSION}..={STANDARD_VERSION})",
                    self.version
                ),
            ));
        }
        finite1("t0_secs", self.t0_secs)?;
        finite1("t_wave_secs", self.t_wave_secs)?;
        check_count(self.horizon, &HORIZON_RANGE).map_err(|reason| invalid("horizon", reason))?;
        positive("dt_secs", self.dt_secs)?;
        match self.agent {
            AgentKind::Multirotor => {
                let m = self
                    .multirotor
                    .as_ref()
                    .ok_or_else(|| invalid("multirotor", "missing (agent is multirotor)"))?;
                if self.platform.is_some() {
                    return Err(invalid("platform", "present but agent is multirotor"));
                }
                m.model.validate("multirotor.model")?;
                nonnegative("multirotor.weights.q", &m.weights.q)?;
                nonnegative("multirotor.weights.r", &m.weights.r)?;
                nonnegative("multirotor.weights.w", &m.weights.w)?;
                positive("multirotor.holding_height_m", m.holding_height_m)?;
                nonnegative1("multirotor.speed_penalty", m.speed_penalty)?;
                ordered(
                    "multirotor.goal_lb",
                    &m.goal_lb,
                    "multirotor.goal_ub",
                    &m.goal_ub,
                )?;
                nonnegative1("multirotor.lambda_u", m.lambda_u)?;
                finite("multirotor.platform_goal", &m.platform_goal)?;
                finite1("multirotor.coupling_altitude_m", m.coupling_altitude_m)?;
                nonnegative1("multirotor.tilt_weight", m.tilt_weight)?;
                finite1("multirotor.deck_height_m", m.deck_height_m)?;
                if !m.landing && m.tilt_weight != 0.0 {
                    return Err(invalid(
                        "multirotor.tilt_weight",
                        "must be 0 while landing is not allowed",
                    ));
                }
            }
            AgentKind::Platform => {
                let p = self
                    .platform
                    .as_ref()
                    .ok_or_else(|| invalid("platform", "missing (agent is platform)"))?;
                if self.multirotor.is_some() {
                    return Err(invalid("multirotor", "present but agent is platform"));
                }
                positive("platform.model.max_speed", p.model.max_speed)?;
                positive("platform.model.max_turn_rate", p.model.max_turn_rate)?;
                positive("platform.model.arena_half_width", p.model.arena_half_width)?;
                positive("platform.model.mass_kg", p.model.mass_kg)?;
                nonnegative("platform.weights.q", &p.weights.q)?;
                nonnegative("platform.weights.r", &p.weights.r)?;
                nonnegative("platform.weights.w", &p.weights.w)?;
                nonnegative1("platform.lambda_w", p.lambda_w)?;
                nonnegative1("platform.lambda_v", p.lambda_v)?;
                check_count(p.n_w, &N_W_RANGE).map_err(|reason| invalid("platform.n_w", reason))?;
                ordered(
                    "platform.goal_lb",
                    &p.goal_lb,
                    "platform.goal_ub",
                    &p.goal_ub,
                )?;
                finite("platform.multirotor_goal", &p.multirotor_goal)?;
                if (p.lambda_w > 0.0 || p.lambda_v > 0.0) && self.map.is_none() {
                    return Err(invalid("map", "missing although λ_w or λ_v is positive"));
                }
            }
        }
        let (nx, nu, np) = self.sizes();
        if self.x0.len() != nx {
            return Err(invalid(
                "x0",
                format!("expected {nx} entries, got {}", self.x0.len()),
            ));
        }
        finite("x0", &self.x0)?;
        if let Some(MapSpec::Gp { jitter, .. }) = &self.map {
            nonnegative1("map.jitter", *jitter)?;
        }
        if let Some(g) = &self.initial_guess {
            if g.states.len() != self.horizon + 1 {
                return Err(invalid(
                    "initial_guess.states",
                    format!(
                        "expected {} states, got {}",
                        self.horizon + 1,
                        g.states.len()
                    ),
                ));
            }
            for (k, x) in g.states.iter().enumerate() {
                let f = format!("initial_guess.states[{k}]");
                if x.len() != nx {
                    return Err(invalid(
                        f,
                        format!("expected {nx} entries, got {}", x.len()),
                    ));
                }
                finite(&f, x)?;
            }
            if g.inputs.len() != self.horizon {
                return Err(invalid(
                    "initial_guess.inputs",
                    format!("expected {} inputs, got {}", self.horizon, g.inputs.len()),
                ));
            }
            for (k, u) in g.inputs.iter().enumerate() {
                let f = format!("initial_guess.inputs[{k}]");
                if u.len() != nu {
                    return Err(invalid(
                        f,
                        format!("expected {nu} entries, got {}", u.len()),
                    ));
                }
                finite(&f, u)?;
            }
            if g.goal.len() != np {
                return Err(invalid(
                    "initial_guess.goal",
                    format!("expected {np} entries, got {}", g.goal.len()),
                ));
            }
            finite("initial_guess.goal", &g.goal)?;
        }
        if let Some(s) = &self.solver {
            positive("solver.tol", s.tol)?;
        }
        Ok(())
    }

    /// Rebuilds the agent's OCP (the same [`MultirotorOcp`] / [`PlatformOcp`] the agent
    /// solves), its bounds and θ.
    ///
    /// # Errors
    /// A validation error, or a map that cannot be rebuilt.
    pub fn build(&self) -> Result<BuiltOcp, InstanceError> {
        self.validate()?;
        let built = self.build_unchecked()?;
        let bounds = match &built {
            BuiltOcp::Multirotor { bounds, .. } | BuiltOcp::Platform { bounds, .. } => bounds,
        };
        for (i, v) in self.x0.iter().enumerate() {
            let (l, u) = (bounds.x_lb[0][i], bounds.x_ub[0][i]);
            if *v < l || *v > u {
                return Err(invalid(
                    format!("x0[{i}]"),
                    format!("{v} outside the state bounds [{l}, {u}] the model implies"),
                ));
            }
        }
        Ok(built)
    }

    fn build_unchecked(&self) -> Result<BuiltOcp, InstanceError> {
        let map = self.map.as_ref().map(MapSpec::to_map).transpose()?;
        match self.agent {
            AgentKind::Multirotor => {
                let m = self
                    .multirotor
                    .as_ref()
                    .ok_or_else(|| invalid("multirotor", "missing"))?;
                let ocp = MultirotorOcp {
                    model: m.model.to_model(),
                    horizon: self.horizon,
                    dt_secs: self.dt_secs,
                    weights: MultirotorWeights {
                        q: m.weights.q,
                        r: m.weights.r,
                        w: m.weights.w,
                    },
                    goal_lb: m.goal_lb,
                    goal_ub: m.goal_ub,
                    holding_height_m: m.holding_height_m,
                    speed_penalty: m.speed_penalty,
                };
                if m.landing
                    && m.lambda_u > 0.0
                    && let Some(map) = &map
                {
                    let c = self.multirotor_tilt_weight(map.as_ref(), m);
                    if (c - m.tilt_weight).abs() > 1e-6 * (1.0 + c.abs()) {
                        return Err(invalid(
                            "multirotor.tilt_weight",
                            format!(
                                "{} disagrees with λ_u max(0, Σ_k μ) = {c} from the map",
                                m.tilt_weight
                            ),
                        ));
                    }
                }
                let bounds = ocp.bounds();
                let param = Param {
                    platform_goal: m.platform_goal,
                    coupling_altitude_m: m.coupling_altitude_m,
                    tilt_weight: m.tilt_weight,
                    deck_height_m: m.deck_height_m,
                }
                .to_array()
                .to_vec();
                Ok(BuiltOcp::Multirotor { ocp, bounds, param })
            }
            AgentKind::Platform => {
                let p = self
                    .platform
                    .as_ref()
                    .ok_or_else(|| invalid("platform", "missing"))?;
                let ocp = PlatformOcp {
                    model: Unicycle {
                        max_speed: p.model.max_speed,
                        max_turn_rate: p.model.max_turn_rate,
                        arena_half_width: p.model.arena_half_width,
                        mass_kg: p.model.mass_kg,
                    },
                    horizon: self.horizon,
                    dt_secs: self.dt_secs,
                    weights: PlatformWeights {
                        q: p.weights.q,
                        r: p.weights.r,
                        w: p.weights.w,
                    },
                    map,
                    lambda_w: p.lambda_w,
                    lambda_v: p.lambda_v,
                    n_w: p.n_w,
                    goal_lb: p.goal_lb,
                    goal_ub: p.goal_ub,
                    heading: None,
                };
                let bounds = ocp.bounds();
                Ok(BuiltOcp::Platform {
                    ocp,
                    bounds,
                    param: p.multirotor_goal.to_vec(),
                })
            }
        }
    }

    /// `λ_u max(0, Σ_{k=1..N} μ([g^s, t_wave + δ k]))`, as the multirotor agent computes it.
    fn multirotor_tilt_weight(&self, map: &dyn TiltMap, m: &MultirotorSpec) -> f64 {
        let sum: f64 = (1..=self.horizon)
            .map(|k| {
                map.eval(m.platform_goal, self.t_wave_secs + self.dt_secs * k as f64)
                    .value
            })
            .sum();
        m.lambda_u * sum.max(0.0)
    }

    /// Flat initial guess `(x, u, p)`, if any.
    #[must_use]
    pub fn flat_guess(&self) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        self.initial_guess
            .as_ref()
            .map(|g| (g.states.concat(), g.inputs.concat(), g.goal.clone()))
    }
}

/// Pretty JSON with every array that holds no array or object on one line (a state, a
/// weight vector, a GP input), so that files stay short and readable.
fn compact_number_arrays(pretty: &str) -> String {
    let b = pretty.as_bytes();
    let mut out = String::with_capacity(pretty.len());
    let (mut i, mut start, mut in_string) = (0, 0, false);
    while i < b.len() {
        let c = b[i];
        if in_string {
            if c == b'\\' {
                i += 1;
            } else if c == b'"' {
                in_string = false;
            }
        } else if c == b'"' {
            in_string = true;
        } else if c == b'['
            && let Some(len) = b[i + 1..]
                .iter()
                .position(|&d| matches!(d, b']' | b'[' | b'{' | b'"'))
            && b[i + 1 + len] == b']'
        {
            // Only numbers up to the closing bracket: one line.
            out.push_str(&pretty[start..i]);
            let items: Vec<&str> = pretty[i + 1..i + 1 + len]
                .split(',')
                .map(str::trim)
                .filter(|t| !t.is_empty())
                .collect();
            out.push('[');
            out.push_str(&items.join(", "));
            out.push(']');
            i += len + 2;
            start = i;
            continue;
        }
        i += 1;
    }
    out.push_str(&pretty[start..]);
    out
}

/// The objective `J(w) = Σ_k ½‖r_k‖² + l_k` of `ocp` at `(x, u, p)` (flat, `x` with
/// `N + 1` states), evaluated in `f64` with the OCP's own functions.
pub fn objective<M: OcpModel>(ocp: &M, x: &[f64], u: &[f64], p: &[f64], param: &[f64]) -> f64 {
    let d = ocp.dims();
    let (nx, nu, n) = (d.nx, d.nu, d.horizon);
    let half_sq = |r: &[f64]| 0.5 * r.iter().map(|v| v * v).sum::<f64>();
    let mut total = 0.0;
    let mut r = vec![0.0; d.nr.max(d.nr_terminal).max(d.nr_global)];
    for k in 0..n {
        let (xk, uk) = (&x[k * nx..(k + 1) * nx], &u[k * nu..(k + 1) * nu]);
        r.fill(0.0);
        ocp.stage_residual(k, xk, uk, p, param, &mut r[..d.nr]);
        total += half_sq(&r[..d.nr]) + ocp.stage_cost(k, xk, uk, p, param);
    }
    let xn = &x[n * nx..(n + 1) * nx];
    r.fill(0.0);
    ocp.terminal_residual(xn, p, param, &mut r[..d.nr_terminal]);
    total += half_sq(&r[..d.nr_terminal]) + ocp.terminal_cost(xn, p, param);
    r.fill(0.0);
    ocp.global_residual(p, param, &mut r[..d.nr_global]);
    total + half_sq(&r[..d.nr_global]) + ocp.global_cost(p, param)
}

enum Inner {
    Multirotor(Box<Solver<AutoDiff<MultirotorOcp, { multirotor::NZ }>>>),
    Platform(Box<Solver<AutoDiff<PlatformOcp, { platform::NZ }>>>),
}

impl std::fmt::Debug for Inner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Inner::Multirotor(_) => f.write_str("Multirotor(Solver)"),
            Inner::Platform(_) => f.write_str("Platform(Solver)"),
        }
    }
}

/// A solver for one instance: every [`InstanceSolver::solve`] starts from the instance's
/// initial guess (or cold), so repeated solves are identical (for timing).
#[derive(Debug)]
pub struct InstanceSolver {
    inner: Inner,
    built: BuiltOcp,
    x0: Vec<f64>,
    param: Vec<f64>,
    guess: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

impl InstanceSolver {
    /// Builds the solver of `instance` with `settings` (its warm start is set to
    /// [`WarmStart::Keep`], so the initial guess is used as it is, not shifted).
    ///
    /// # Errors
    /// An invalid instance or a solver set-up error.
    pub fn new(instance: &OcpInstance, settings: Settings) -> Result<Self, InstanceError> {
        let settings = Settings {
            warm_start: WarmStart::Keep,
            ..settings
        };
        let built = instance.build()?;
        let (inner, param) = match built.clone() {
            BuiltOcp::Multirotor { ocp, bounds, param } => (
                Inner::Multirotor(Box::new(Solver::new(
                    AutoDiff::new(ocp).map_err(solver::SolveError::from)?,
                    &bounds,
                    settings,
                )?)),
                param,
            ),
            BuiltOcp::Platform { ocp, bounds, param } => (
                Inner::Platform(Box::new(Solver::new(
                    AutoDiff::new(ocp).map_err(solver::SolveError::from)?,
                    &bounds,
                    settings,
                )?)),
                param,
            ),
        };
        Ok(Self {
            inner,
            built,
            x0: instance.x0.clone(),
            param,
            guess: instance.flat_guess(),
        })
    }

    /// The default settings for an instance: the agent's Hessian (Gauss-Newton for the
    /// multirotor, exact for the platform, or the instance's `solver.hessian`), KKT
    /// tolerance 1e-8, 100 SQP iterations.
    #[must_use]
    pub fn default_settings(instance: &OcpInstance) -> Settings {
        let hessian = instance.solver.map_or(
            match instance.agent {
                AgentKind::Multirotor => HessianMode::GaussNewton,
                AgentKind::Platform => HessianMode::Exact,
            },
            |s| s.hessian.into(),
        );
        Settings {
            hessian,
            tol: 1e-8,
            max_iter: 100,
            ..Settings::default()
        }
    }

    /// Solves from the initial guess: to convergence, or one real-time iteration.
    ///
    /// # Errors
    /// Input errors of the solver (a bad initial guess, `x_0` outside its bounds).
    pub fn solve(&mut self, mode: SolveMode) -> Result<&Solution, InstanceError> {
        macro_rules! go {
            ($s:expr) => {{
                match &self.guess {
                    Some((x, u, p)) => $s.set_initial_guess(x, u, p)?,
                    None => $s.reset(),
                }
                Ok(match mode {
                    SolveMode::Converged => $s.solve(&self.x0, &self.param)?,
                    SolveMode::Rti => $s.solve_rti(&self.x0, &self.param)?,
                })
            }};
        }
        match &mut self.inner {
            Inner::Multirotor(s) => go!(s),
            Inner::Platform(s) => go!(s),
        }
    }

    /// The objective of the OCP at `(x, u, p)`, evaluated with the OCP's own functions.
    #[must_use]
    pub fn objective_at(&self, x: &[f64], u: &[f64], p: &[f64]) -> f64 {
        match &self.built {
            BuiltOcp::Multirotor { ocp, .. } => objective(ocp, x, u, p, &self.param),
            BuiltOcp::Platform { ocp, .. } => objective(ocp, x, u, p, &self.param),
        }
    }

    /// KKT matrix size `(n, nnz)`.
    #[must_use]
    pub fn kkt_size(&self) -> (usize, usize) {
        match &self.inner {
            Inner::Multirotor(s) => s.kkt_size(),
            Inner::Platform(s) => s.kkt_size(),
        }
    }
}

/// The primal point the solver starts its next call from, as [`Solver`] computes it:
/// after a usable previous solve `prev` (`x`, `u`, `p`) the trajectory shifted by one stage
/// (the last stage repeated; [`WarmStart::Shift`]), else the cold start (`x_k = x_0`,
/// `u_k = 0`, `p = 0`); then `x_0` set and every other entry clamped into `bounds`.
#[must_use]
pub fn solver_start(
    prev: Option<(&[f64], &[f64], &[f64])>,
    x0: &[f64],
    bounds: &Bounds,
    horizon: usize,
) -> InitialGuess {
    let (nx, nu) = (x0.len(), bounds.u_lb.first().map_or(0, Vec::len));
    let n = horizon;
    let np = bounds.p_lb.len();
    let (mut states, mut inputs, mut goal): (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<f64>) = match prev {
        Some((x, u, p)) => {
            let st = |k: usize| x[k * nx..(k + 1) * nx].to_vec();
            let inp = |k: usize| u[k * nu..(k + 1) * nu].to_vec();
            (
                (0..=n).map(|k| st((k + 1).min(n))).collect(),
                (0..n).map(|k| inp((k + 1).min(n - 1))).collect(),
                p.to_vec(),
            )
        }
        None => (
            vec![x0.to_vec(); n + 1],
            vec![vec![0.0; nu]; n],
            vec![0.0; np],
        ),
    };
    states[0] = x0.to_vec();
    for k in 1..=n {
        for i in 0..nx {
            states[k][i] = states[k][i].clamp(bounds.x_lb[k][i], bounds.x_ub[k][i]);
        }
    }
    for k in 0..n {
        for i in 0..nu {
            inputs[k][i] = inputs[k][i].clamp(bounds.u_lb[k][i], bounds.u_ub[k][i]);
        }
    }
    for i in 0..np {
        goal[i] = goal[i].clamp(bounds.p_lb[i], bounds.p_ub[i]);
    }
    InitialGuess {
        states,
        inputs,
        goal,
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact copies by construction
mod tests {
    use super::*;

    #[test]
    fn a_missing_or_endless_file_is_a_read_error_naming_the_file_not_a_field() {
        let e = AnyInstance::load("/nonexistent/i.json").unwrap_err();
        assert_eq!(
            e.to_string(),
            "cannot read the instance file /nonexistent/i.json: No such file or directory (os error 2)"
        );
        let e = OcpInstance::load("/dev/zero").unwrap_err();
        assert_eq!(
            e.to_string(),
            "the instance file /dev/zero is larger than the limit of 64.0 MB (64000000 bytes) for this kind of file; reading stopped there (is it the right file?)"
        );
    }

    #[test]
    fn a_file_naming_neither_problem_nor_agent_says_so() {
        let text = r#"{"format": "dmpc-ocp-instance", "version": 2, "horizon": 10,
            "dt_secs": 0.1, "rk4_steps": 2, "x0": [0.0]}"#;
        let e = AnyInstance::from_json(text).unwrap_err();
        assert_eq!(
            e.to_string(),
            "instance file: at `.`: missing field `problem` (a standard problem) or `agent` (an agent's OCP): the file names neither"
        );
    }

    #[test]
    fn number_arrays_go_on_one_line_and_strings_are_untouched() {
        let v =
            serde_json::json!({"a": [1.0, -2.5], "b": [[1, 2], [3]], "s": "x [1, 2]\n", "e": []});
        let text = compact_number_arrays(&serde_json::to_string_pretty(&v).unwrap());
        assert!(text.contains("\"a\": [1.0, -2.5]"), "{text}");
        assert!(text.contains("[1, 2]") && text.contains("[3]"), "{text}");
        assert!(text.contains("\"e\": []"), "{text}");
        let back: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(back, v);
    }

    #[test]
    fn the_solver_start_is_the_shifted_solution_clamped_or_the_cold_start() {
        let ocp = PlatformOcp {
            horizon: 3,
            ..PlatformOcp::default()
        };
        let b = ocp.bounds().with_global_bounds(&[-1.0, -1.0], &[1.0, 1.0]);
        let x: Vec<f64> = (0..12).map(|v| f64::from(v) / 10.0).collect();
        let u = [0.1, 0.2, 0.3, 0.4, 0.5, 3.0];
        let p = [0.5, 2.0];
        let x0 = [0.05, 0.0, 0.0];
        let g = solver_start(Some((&x, &u, &p)), &x0, &b, 3);
        assert_eq!(g.states[0], x0.to_vec());
        // x_1 ← x_2, x_2 ← x_3, x_3 ← x_3 (inside the arena).
        assert_eq!(g.states[1], vec![0.6, 0.7, 0.8]);
        assert_eq!(g.states[2], vec![0.9, 1.0, 1.1]);
        assert_eq!(g.states[3], vec![0.9, 1.0, 1.1]);
        // u_0 ← u_1, u_1 ← u_2, u_2 ← u_2; ω clamped at 2 rad/s.
        assert_eq!(
            g.inputs,
            vec![vec![0.3, 0.4], vec![0.5, 2.0], vec![0.5, 2.0]]
        );
        assert_eq!(g.goal, vec![0.5, 1.0]);
        let cold = solver_start(None, &x0, &b, 3);
        assert!(cold.states.iter().all(|s| s == &x0.to_vec()));
        assert!(cold.inputs.iter().all(|u| u == &vec![0.0, 0.0]));
        assert_eq!(cold.goal, vec![0.0, 0.0]);
    }
}
