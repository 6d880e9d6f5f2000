//! Instance files of standard OCPs from the literature (format version 2,
//! `docs/instance-format.md`, "Standard problems"): the hanging chain of masses and the
//! pendulum on a cart of [`solver::standard`], so that `dmpc-cli solve` and `dmpc-cli peer`
//! measure the solver on problems nobody tuned it for.

use serde::{Deserialize, Serialize};
use solver::standard::{HangingChain, PendulumOnCart};
use solver::{AutoDiff, Bounds, OcpModel, Settings, Solution, Solver, WarmStart};

use super::{
    INSTANCE_FORMAT, InstanceError, InstanceSource, compact_number_arrays, finite, finite1,
    invalid, nonnegative, objective, positive,
};
use crate::config::{HORIZON_RANGE, SolveMode, check_count};

/// The version of a standard-problem file.
pub const STANDARD_VERSION: u32 = 2;

/// Free masses of the hanging chain this build solves (`M`; each width is compiled).
pub const CHAIN_MASSES: std::ops::RangeInclusive<usize> = 3..=6;

/// RK4 steps per shooting interval a file may ask for.
pub const RK4_STEPS: std::ops::RangeInclusive<usize> = 1..=20;

/// The hanging chain's data (`type = "hanging-chain"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainSpec {
    /// Free masses `M` (the anchor not counted; acados's `n_mass` is `M + 1`).
    pub masses: usize,
    /// Mass of each, kg.
    pub mass_kg: f64,
    /// Spring constant `D`, N/m.
    pub spring_constant: f64,
    /// Rest length `L`, m.
    pub rest_length_m: f64,
    /// Gravity, m/s².
    pub gravity: f64,
    /// The wall's `y`, m.
    pub wall_y_m: f64,
    /// `|u_i| ≤ max_input`, m/s.
    pub max_input: f64,
    /// Reference state (`nx = 6(M−1) + 3`).
    pub x_ref: Vec<f64>,
    /// State weights.
    pub q: Vec<f64>,
    /// Input weights (3).
    pub r: Vec<f64>,
}

/// The pendulum on a cart's data (`type = "pendulum-on-cart"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PendulumSpec {
    /// Cart mass, kg.
    pub cart_mass_kg: f64,
    /// Pole mass, kg.
    pub pole_mass_kg: f64,
    /// Pole length, m.
    pub length_m: f64,
    /// Gravity, m/s².
    pub gravity: f64,
    /// `|F| ≤ max_force_n`, N.
    pub max_force_n: f64,
    /// Reference state (4).
    pub x_ref: Vec<f64>,
    /// State weights (4).
    pub q: Vec<f64>,
    /// Input weight (1).
    pub r: Vec<f64>,
}

/// Which standard problem, tagged by `type`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum StandardProblem {
    /// The hanging chain of masses.
    HangingChain(ChainSpec),
    /// The pendulum on a cart.
    PendulumOnCart(PendulumSpec),
}

/// A primal initial guess of a standard problem (no global variables).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StandardGuess {
    /// `N + 1` states of `nx` entries.
    pub states: Vec<Vec<f64>>,
    /// `N` inputs of `nu` entries.
    pub inputs: Vec<Vec<f64>>,
}

/// One standard OCP (format version 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StandardInstance {
    /// Always [`INSTANCE_FORMAT`].
    pub format: String,
    /// [`STANDARD_VERSION`].
    pub version: u32,
    /// The problem and its data.
    pub problem: StandardProblem,
    /// Provenance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<InstanceSource>,
    /// Horizon N.
    pub horizon: usize,
    /// Shooting interval δ, s.
    pub dt_secs: f64,
    /// RK4 steps per interval.
    pub rk4_steps: usize,
    /// The initial state (fixed).
    pub x0: Vec<f64>,
    /// The primal initial guess (absent: `x_k = x_0`, `u_k = 0`, clamped).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_guess: Option<StandardGuess>,
}

fn check_len(field: &str, expected: usize, got: usize) -> Result<(), InstanceError> {
    if expected == got {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("expected {expected} entries, got {got}"),
        ))
    }
}

impl StandardInstance {
    /// Parses and validates JSON text.
    ///
    /// # Errors
    /// [`InstanceError::Parse`] with the JSON path, or a validation error naming the field.
    pub fn from_json(text: &str) -> Result<Self, InstanceError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let inst: Self =
            serde_path_to_error::deserialize(de).map_err(|e| InstanceError::Parse {
                path: e.path().to_string(),
                message: e.inner().to_string(),
            })?;
        inst.validate()?;
        Ok(inst)
    }

    /// Pretty JSON text.
    ///
    /// # Errors
    /// A validation error, or [`InstanceError::Json`].
    pub fn to_json(&self) -> Result<String, InstanceError> {
        self.validate()?;
        Ok(compact_number_arrays(&serde_json::to_string_pretty(self)?))
    }

    /// `(nx, nu)`.
    #[must_use]
    pub fn sizes(&self) -> (usize, usize) {
        match &self.problem {
            StandardProblem::HangingChain(c) => (6 * c.masses.saturating_sub(1) + 3, 3),
            StandardProblem::PendulumOnCart(_) => (4, 1),
        }
    }

    /// Decision variables `(N+1) nx + N nu` (with `x_0`).
    #[must_use]
    pub fn n_variables(&self) -> usize {
        let (nx, nu) = self.sizes();
        (self.horizon + 1) * nx + self.horizon * nu
    }

    /// A short name: `hanging chain M = 4`, `pendulum on a cart`.
    #[must_use]
    pub fn name(&self) -> String {
        match &self.problem {
            StandardProblem::HangingChain(c) => format!("hanging chain M = {}", c.masses),
            StandardProblem::PendulumOnCart(_) => "pendulum on a cart".into(),
        }
    }

    /// Checks every field: format, version, sizes (the chain's `M` in `CHAIN_MASSES`),
    /// finite values, positive physical constants, weights ≥ 0, the guess's shape.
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
        if self.version != STANDARD_VERSION {
            return Err(invalid(
                "version",
                format!(
                    "a file with `problem` is version {STANDARD_VERSION}, got {}",
                    self.version
                ),
            ));
        }
        check_count(self.horizon, &HORIZON_RANGE).map_err(|reason| invalid("horizon", reason))?;
        positive("dt_secs", self.dt_secs)?;
        check_count(self.rk4_steps, &RK4_STEPS).map_err(|reason| invalid("rk4_steps", reason))?;
        if let StandardProblem::HangingChain(c) = &self.problem {
            check_count(c.masses, &CHAIN_MASSES)
                .map_err(|reason| invalid("problem.masses", reason))?;
        }
        let (nx, nu) = self.sizes();
        match &self.problem {
            StandardProblem::HangingChain(c) => {
                for (field, v) in [
                    ("problem.mass_kg", c.mass_kg),
                    ("problem.spring_constant", c.spring_constant),
                    ("problem.rest_length_m", c.rest_length_m),
                    ("problem.max_input", c.max_input),
                ] {
                    positive(field, v)?;
                }
                finite1("problem.gravity", c.gravity)?;
                finite1("problem.wall_y_m", c.wall_y_m)?;
                self.check_reference(nx, nu, &c.x_ref, &c.q, &c.r)?;
            }
            StandardProblem::PendulumOnCart(p) => {
                for (field, v) in [
                    ("problem.cart_mass_kg", p.cart_mass_kg),
                    ("problem.pole_mass_kg", p.pole_mass_kg),
                    ("problem.length_m", p.length_m),
                    ("problem.max_force_n", p.max_force_n),
                ] {
                    positive(field, v)?;
                }
                finite1("problem.gravity", p.gravity)?;
                self.check_reference(nx, nu, &p.x_ref, &p.q, &p.r)?;
            }
        }
        check_len("x0", nx, self.x0.len())?;
        finite("x0", &self.x0)?;
        if let Some(g) = &self.initial_guess {
            check_len("initial_guess.states", self.horizon + 1, g.states.len())?;
            check_len("initial_guess.inputs", self.horizon, g.inputs.len())?;
            for (k, s) in g.states.iter().enumerate() {
                let f = format!("initial_guess.states[{k}]");
                check_len(&f, nx, s.len())?;
                finite(&f, s)?;
            }
            for (k, u) in g.inputs.iter().enumerate() {
                let f = format!("initial_guess.inputs[{k}]");
                check_len(&f, nu, u.len())?;
                finite(&f, u)?;
            }
        }
        Ok(())
    }

    fn check_reference(
        &self,
        nx: usize,
        nu: usize,
        x_ref: &[f64],
        q: &[f64],
        r: &[f64],
    ) -> Result<(), InstanceError> {
        check_len("problem.x_ref", nx, x_ref.len())?;
        finite("problem.x_ref", x_ref)?;
        check_len("problem.q", nx, q.len())?;
        nonnegative("problem.q", q)?;
        check_len("problem.r", nu, r.len())?;
        nonnegative("problem.r", r)
    }

    /// Flat initial guess `(x, u)`, if any.
    #[must_use]
    pub fn flat_guess(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.initial_guess
            .as_ref()
            .map(|g| (g.states.concat(), g.inputs.concat()))
    }
}

/// A solver of one width, boxed (each is a few kB of buffers).
type Boxed<M, const NZ: usize> = Box<Solver<AutoDiff<M, NZ>>>;

/// The solver, per compiled width.
enum Inner {
    Chain3(Boxed<HangingChain<15>, 18>),
    Chain4(Boxed<HangingChain<21>, 24>),
    Chain5(Boxed<HangingChain<27>, 30>),
    Chain6(Boxed<HangingChain<33>, 36>),
    Pendulum(Boxed<PendulumOnCart, 5>),
}

impl std::fmt::Debug for Inner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Inner::Chain3(..) => "Chain3(Solver)",
            Inner::Chain4(..) => "Chain4(Solver)",
            Inner::Chain5(..) => "Chain5(Solver)",
            Inner::Chain6(..) => "Chain6(Solver)",
            Inner::Pendulum(..) => "Pendulum(Solver)",
        })
    }
}

/// A solver for one standard instance: every [`StandardSolver::solve`] starts from the
/// instance's initial guess (or the cold start), so repeated solves are identical.
#[derive(Debug)]
pub struct StandardSolver {
    inner: Inner,
    x0: Vec<f64>,
    guess: Option<(Vec<f64>, Vec<f64>)>,
}

fn array<const N: usize>(v: &[f64]) -> [f64; N] {
    let mut a = [0.0; N];
    for (d, s) in a.iter_mut().zip(v) {
        *d = *s;
    }
    a
}

fn chain<const NX: usize>(inst: &StandardInstance, c: &ChainSpec) -> HangingChain<NX> {
    HangingChain {
        horizon: inst.horizon,
        dt_secs: inst.dt_secs,
        rk4_steps: inst.rk4_steps,
        mass_kg: c.mass_kg,
        spring_constant: c.spring_constant,
        rest_length_m: c.rest_length_m,
        gravity: c.gravity,
        wall_y_m: c.wall_y_m,
        max_input: c.max_input,
        x_ref: array(&c.x_ref),
        q: array(&c.q),
        r: array(&c.r),
    }
}

/// `x0` inside `bounds`' stage-0 box, naming the entry otherwise.
fn check_x0(x0: &[f64], bounds: &Bounds) -> Result<(), InstanceError> {
    for (i, v) in x0.iter().enumerate() {
        let (l, u) = (bounds.x_lb[0][i], bounds.x_ub[0][i]);
        if *v < l || *v > u {
            return Err(invalid(
                format!("x0[{i}]"),
                format!("{v} outside the state bounds [{l}, {u}] (the wall)"),
            ));
        }
    }
    Ok(())
}

impl StandardSolver {
    /// The default settings: KKT tolerance 1e-8, 100 SQP iterations; Gauss-Newton for the
    /// chain (it converges in 7-9 SQP iterations, and the exact Hessian of 18-36 stage
    /// variables by second-order duals costs 8-15× more per iteration), the hybrid Hessian
    /// for the pendulum (Gauss-Newton needs 36-51 SQP iterations there, the exact Hessian of
    /// 5 variables is cheap: `docs/DECISIONS.md`).
    #[must_use]
    pub fn default_settings(inst: &StandardInstance) -> Settings {
        Settings {
            hessian: match inst.problem {
                StandardProblem::HangingChain(_) => solver::HessianMode::GaussNewton,
                StandardProblem::PendulumOnCart(_) => solver::HessianMode::Hybrid,
            },
            tol: 1e-8,
            max_iter: 100,
            ..Settings::default()
        }
    }

    /// Builds the solver of `inst` with `settings` (warm start [`WarmStart::Keep`]).
    ///
    /// # Errors
    /// An invalid instance, `x0` outside the bounds, or a solver set-up error.
    pub fn new(inst: &StandardInstance, settings: Settings) -> Result<Self, InstanceError> {
        inst.validate()?;
        let settings = Settings {
            warm_start: WarmStart::Keep,
            ..settings
        };
        macro_rules! build {
            ($variant:ident, $model:expr) => {{
                let model = $model;
                let bounds = model.bounds();
                check_x0(&inst.x0, &bounds)?;
                let ad = AutoDiff::new(model).map_err(solver::SolveError::from)?;
                Inner::$variant(Box::new(Solver::new(ad, &bounds, settings)?))
            }};
        }
        let inner = match &inst.problem {
            StandardProblem::HangingChain(c) => match c.masses {
                3 => build!(Chain3, chain::<15>(inst, c)),
                4 => build!(Chain4, chain::<21>(inst, c)),
                5 => build!(Chain5, chain::<27>(inst, c)),
                6 => build!(Chain6, chain::<33>(inst, c)),
                m => {
                    return Err(invalid(
                        "problem.masses",
                        format!(
                            "{m}: this build solves M in {}..={}",
                            CHAIN_MASSES.start(),
                            CHAIN_MASSES.end()
                        ),
                    ));
                }
            },
            StandardProblem::PendulumOnCart(p) => build!(
                Pendulum,
                PendulumOnCart {
                    horizon: inst.horizon,
                    dt_secs: inst.dt_secs,
                    rk4_steps: inst.rk4_steps,
                    cart_mass_kg: p.cart_mass_kg,
                    pole_mass_kg: p.pole_mass_kg,
                    length_m: p.length_m,
                    gravity: p.gravity,
                    max_force_n: p.max_force_n,
                    x_ref: array(&p.x_ref),
                    q: array(&p.q),
                    r: array(&p.r),
                }
            ),
        };
        Ok(Self {
            inner,
            x0: inst.x0.clone(),
            guess: inst.flat_guess(),
        })
    }

    /// Solves from the initial guess: to convergence, or one real-time iteration.
    ///
    /// # Errors
    /// Input errors of the solver (a bad initial guess).
    pub fn solve(&mut self, mode: SolveMode) -> Result<&Solution, InstanceError> {
        macro_rules! go {
            ($s:expr) => {{
                match &self.guess {
                    Some((x, u)) => $s.set_initial_guess(x, u, &[])?,
                    None => $s.reset(),
                }
                Ok(match mode {
                    SolveMode::Converged => $s.solve(&self.x0, &[])?,
                    SolveMode::Rti => $s.solve_rti(&self.x0, &[])?,
                })
            }};
        }
        match &mut self.inner {
            Inner::Chain3(s) => go!(s),
            Inner::Chain4(s) => go!(s),
            Inner::Chain5(s) => go!(s),
            Inner::Chain6(s) => go!(s),
            Inner::Pendulum(s) => go!(s),
        }
    }

    /// The objective at `(x, u)`, evaluated with the model's own functions.
    #[must_use]
    pub fn objective_at(&self, x: &[f64], u: &[f64]) -> f64 {
        fn of<M: OcpModel, const NZ: usize>(s: &Boxed<M, NZ>, x: &[f64], u: &[f64]) -> f64 {
            objective(s.functions().model(), x, u, &[], &[])
        }
        match &self.inner {
            Inner::Chain3(s) => of(s, x, u),
            Inner::Chain4(s) => of(s, x, u),
            Inner::Chain5(s) => of(s, x, u),
            Inner::Chain6(s) => of(s, x, u),
            Inner::Pendulum(s) => of(s, x, u),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The range the format document gives a field in its table row `| `name` | ... (a..=b)`.
    fn documented_range(doc: &str, row: &str) -> Vec<String> {
        doc.lines()
            .filter(|l| l.starts_with(row))
            .map(|l| {
                let start = l.find('(').expect("a range in parentheses") + 1;
                let end = start + l[start..].find(')').expect("a closing parenthesis");
                l[start..end].to_owned()
            })
            .collect()
    }

    #[test]
    fn the_format_document_gives_the_ranges_the_code_accepts() {
        let doc = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../docs/instance-format.md"
        ))
        .unwrap();
        let range = |r: &std::ops::RangeInclusive<usize>| format!("{}..={}", r.start(), r.end());
        // The agent OCP's and the standard problem's tables both have a `horizon` row.
        assert_eq!(
            documented_range(&doc, "| `horizon` |"),
            vec![range(&HORIZON_RANGE), range(&HORIZON_RANGE)]
        );
        assert_eq!(
            documented_range(&doc, "| `masses` |"),
            vec![range(&CHAIN_MASSES)]
        );
        assert_eq!(
            documented_range(&doc, "| `rk4_steps` |"),
            vec![range(&RK4_STEPS)]
        );
    }
}
