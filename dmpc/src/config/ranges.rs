//! Physical ranges of the configuration's numbers.
//!
//! [`TrialConfig::validate`](super::TrialConfig::validate) first checks what each field
//! must be to make sense at all (finite, positive, consistent with another field); this
//! table then bounds every number by what is physically plausible for this testbed, so a
//! typo such as `rate_hz = 5e3` or `epsilon_q_m = 1e3` is an error naming the field
//! instead of a trial that runs and silently means something else (a 5 kHz MPC runs at the
//! simulator's 1 kHz; a 1 km landing gate opens anywhere). Each bound is generous: an order
//! of magnitude or more beyond any value MODEL.md, the paper or the testbed uses
//! (docs/DECISIONS.md, "Plausible ranges of the configuration").

use std::f64::consts::FRAC_PI_2;

use super::{
    ConfigError, MpcConfig, MpcDefaults, MultirotorConfig, PlatformConfig, TrialConfig, invalid,
};

/// Whether the range's lower end is part of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lower {
    /// `lo ≤ v`.
    Closed,
    /// `lo < v`.
    Open,
}

/// One bounded field: its dotted path, value, range `[lo, hi]` (or `(lo, hi]`) and unit.
struct Bound<'a> {
    field: String,
    value: f64,
    lo: f64,
    lower: Lower,
    hi: f64,
    unit: &'a str,
}

impl Bound<'_> {
    fn check(&self) -> Result<(), ConfigError> {
        let above_lo = match self.lower {
            Lower::Closed => self.value >= self.lo,
            Lower::Open => self.value > self.lo,
        };
        if above_lo && self.value <= self.hi {
            return Ok(());
        }
        let open = if self.lower == Lower::Open { "(" } else { "[" };
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        Err(invalid(
            &self.field,
            format!(
                "must be in {open}{}, {}]{unit} (a plausible range for this testbed), got {}",
                self.lo, self.hi, self.value
            ),
        ))
    }
}

fn b<'a>(field: impl Into<String>, value: f64, lo: f64, hi: f64, unit: &'a str) -> Bound<'a> {
    Bound {
        field: field.into(),
        value,
        lo,
        lower: Lower::Closed,
        hi,
        unit,
    }
}

fn open<'a>(field: impl Into<String>, value: f64, lo: f64, hi: f64, unit: &'a str) -> Bound<'a> {
    Bound {
        lower: Lower::Open,
        ..b(field, value, lo, hi, unit)
    }
}

/// Weights and tilt-term multipliers: large ratios are the solver's business up to this.
const MAX_WEIGHT: f64 = 1e12;

/// Checks every number of `config` against its plausible range (after the basic checks of
/// [`TrialConfig::validate`], so every value here is finite).
///
/// # Errors
/// [`ConfigError::Invalid`] naming the first field outside its range, with the range.
pub(super) fn check(config: &TrialConfig) -> Result<(), ConfigError> {
    for bound in bounds(config) {
        bound.check()?;
    }
    let m = &config.multirotor;
    for (path, count, max) in [
        (
            "multirotor.mpc.max_iter",
            m.mpc.max_iter as u64,
            MAX_SQP_ITERATIONS,
        ),
        (
            "platform.mpc.max_iter",
            config.platform.mpc.max_iter as u64,
            MAX_SQP_ITERATIONS,
        ),
        // More aborted descents than this is the livelock the limit exists to stop.
        (
            "multirotor.max_aborted_descents",
            m.max_aborted_descents,
            1000,
        ),
        // Measurements near the landing point: the online GP holds at most its window.
        (
            "multirotor.gate.min_samples",
            m.gate.min_samples as u64,
            gp::MAX_EXACT_POINTS as u64,
        ),
    ] {
        if count > max {
            return Err(invalid(path, format!("must be at most {max}, got {count}")));
        }
    }
    Ok(())
}

fn bounds(c: &TrialConfig) -> Vec<Bound<'static>> {
    let sim_rate_hz = 1.0 / c.sim_dt_secs;
    let t_end = c.time_limit_secs;
    let mut v = vec![
        open("time_limit_secs", c.time_limit_secs, 0.0, 3600.0, "s"),
        b("sim_dt_secs", c.sim_dt_secs, 1e-5, 0.01, "s"),
    ];
    mpc_bounds(
        &mut v,
        "multirotor.mpc",
        &c.multirotor.mpc,
        sim_rate_hz,
        t_end,
    );
    mpc_bounds(&mut v, "platform.mpc", &c.platform.mpc, sim_rate_hz, t_end);
    multirotor_bounds(&mut v, &c.multirotor);
    platform_bounds(&mut v, &c.platform);
    pad_wave_sensing_bounds(&mut v, c);
    link_bounds(&mut v, c);
    v
}

/// The multirotor's model, loop numbers and weights.
fn multirotor_bounds(v: &mut Vec<Bound<'static>>, m: &MultirotorConfig) {
    let mm = &m.model;
    v.extend([
        open("multirotor.model.gravity", mm.gravity, 0.0, 50.0, "m/s²"),
        open(
            "multirotor.model.tau_roll_secs",
            mm.tau_roll_secs,
            0.0,
            10.0,
            "s",
        ),
        open(
            "multirotor.model.tau_pitch_secs",
            mm.tau_pitch_secs,
            0.0,
            10.0,
            "s",
        ),
        open("multirotor.model.gain_roll", mm.gain_roll, 0.0, 10.0, ""),
        open("multirotor.model.gain_pitch", mm.gain_pitch, 0.0, 10.0, ""),
        open(
            "multirotor.model.max_tilt_cmd_rad",
            mm.max_tilt_cmd_rad,
            0.0,
            FRAC_PI_2,
            "rad",
        ),
        open(
            "multirotor.model.max_tilt_rad",
            mm.max_tilt_rad,
            0.0,
            FRAC_PI_2,
            "rad",
        ),
        open("multirotor.model.max_speed", mm.max_speed, 0.0, 50.0, "m/s"),
        b(
            "multirotor.model.thrust_range[0]",
            mm.thrust_range[0],
            0.0,
            500.0,
            "m/s²",
        ),
        b(
            "multirotor.model.thrust_range[1]",
            mm.thrust_range[1],
            0.0,
            500.0,
            "m/s²",
        ),
        b("multirotor.start_m[2]", m.start_m[2], -100.0, 100.0, "m"),
        open(
            "multirotor.holding_height_m",
            m.holding_height_m,
            0.0,
            5.0,
            "m",
        ),
        open("multirotor.epsilon_q_m", m.epsilon_q_m, 0.0, 1.0, "m"),
        b("multirotor.feet_offset_m", m.feet_offset_m, 0.0, 1.0, "m"),
        b(
            "multirotor.deck_clearance_m",
            m.deck_clearance_m,
            0.0,
            1.0,
            "m",
        ),
        open("multirotor.goal_step_m", m.goal_step_m, 0.0, 1.0, "m"),
        open("multirotor.rho_open", m.rho_open, 0.0, 10.0, ""),
        open(
            "multirotor.stale_after_secs",
            m.stale_after_secs,
            0.0,
            60.0,
            "s",
        ),
        b(
            "multirotor.speed_penalty",
            m.speed_penalty,
            0.0,
            MAX_WEIGHT,
            "",
        ),
        open(
            "multirotor.max_goal_delay_secs",
            m.max_goal_delay_secs,
            0.0,
            60.0,
            "s",
        ),
        b(
            "multirotor.gate.ucb_kappa",
            m.gate.ucb_kappa,
            0.0,
            100.0,
            "standard deviations",
        ),
        open(
            "multirotor.gate.sample_radius_m",
            m.gate.sample_radius_m,
            0.0,
            10.0,
            "m",
        ),
    ]);
    for (i, &d) in mm.drag.iter().enumerate() {
        v.push(b(
            format!("multirotor.model.drag[{i}]"),
            d,
            0.0,
            100.0,
            "1/s",
        ));
    }
    if let Some(phi) = m.phi_open_deg {
        v.push(open("multirotor.phi_open_deg", phi, 0.0, 90.0, "°"));
    }
    if let Some(l) = m.lambda_u {
        v.push(b("multirotor.lambda_u", l, 0.0, MAX_WEIGHT, ""));
    }
    weights(v, "multirotor.weights.q", &m.weights.q);
    weights(v, "multirotor.weights.r", &m.weights.r);
    weights(v, "multirotor.weights.w", &m.weights.w);
}

/// The platform's model, goals and weights.
fn platform_bounds(v: &mut Vec<Bound<'static>>, p: &PlatformConfig) {
    v.extend([
        open(
            "platform.model.max_speed",
            p.model.max_speed,
            0.0,
            20.0,
            "m/s",
        ),
        open(
            "platform.model.max_turn_rate",
            p.model.max_turn_rate,
            0.0,
            50.0,
            "rad/s",
        ),
        open(
            "platform.model.arena_half_width",
            p.model.arena_half_width,
            0.0,
            1000.0,
            "m",
        ),
        open("platform.model.mass_kg", p.model.mass_kg, 0.0, 1e5, "kg"),
        b(
            "platform.deck_height_m",
            p.deck_height_m,
            -100.0,
            100.0,
            "m",
        ),
        open("platform.epsilon_p_m", p.epsilon_p_m, 0.0, 1.0, "m"),
        open(
            "platform.epsilon_p_hold_m",
            p.epsilon_p_hold_m,
            0.0,
            1.0,
            "m",
        ),
    ]);
    if let Some(l) = p.lambda_w {
        v.push(b("platform.lambda_w", l, 0.0, MAX_WEIGHT, ""));
    }
    if let Some(l) = p.lambda_v {
        v.push(b("platform.lambda_v", l, 0.0, MAX_WEIGHT, ""));
    }
    if let Some(l) = p.lambda_h {
        v.push(b("platform.lambda_h", l, 0.0, MAX_WEIGHT, ""));
    }
    weights(v, "platform.weights.q", &p.weights.q);
    weights(v, "platform.weights.r", &p.weights.r);
    weights(v, "platform.weights.w", &p.weights.w);
    let u = &p.usv;
    usv_model_bounds(v, &u.model);
    v.extend([
        b(
            "platform.usv.speed_noise_m_s",
            u.speed_noise_m_s,
            0.0,
            1.0,
            "m/s",
        ),
        b(
            "platform.usv.yaw_rate_noise_rad_s",
            u.yaw_rate_noise_rad_s,
            0.0,
            1.0,
            "rad/s",
        ),
    ]);
    weights(v, "platform.usv.weights.q", &u.weights.q);
    weights(v, "platform.usv.weights.r", &u.weights.r);
    weights(v, "platform.usv.weights.w", &u.weights.w);
}

/// The vessel's parameters' ranges alone, checked before the model's own consistency
/// ([`crate::models::Usv::validate`]), so an absurd value is named itself and not as the
/// mass matrix it breaks.
///
/// # Errors
/// The first field out of its range.
pub(super) fn check_usv_model(m: &crate::models::Usv) -> Result<(), ConfigError> {
    let mut v = Vec::new();
    usv_model_bounds(&mut v, m);
    v.iter().try_for_each(Bound::check)
}

/// The vessel's parameters (`[platform.usv.model]`) within an order of magnitude and more
/// of a small USV's (the Otter: 80 kg, 2 m, forces of 150 N): a 1000 t, 100 m vessel at most.
fn usv_model_bounds(v: &mut Vec<Bound<'static>>, m: &crate::models::Usv) {
    const KG: f64 = 1e6;
    const KG_M2: f64 = 1e9;
    let sym = |field: &'static str, value: f64, max: f64, unit: &'static str| {
        b(field, value, -max, max, unit)
    };
    v.extend([
        open(
            "platform.usv.model.arena_half_width_m",
            m.arena_half_width_m,
            0.0,
            1000.0,
            "m",
        ),
        open("platform.usv.model.mass_kg", m.mass_kg, 0.0, KG, "kg"),
        open(
            "platform.usv.model.max_surge_speed_mps",
            m.max_surge_speed_mps,
            0.0,
            30.0,
            "m/s",
        ),
        sym("platform.usv.model.x_g_m", m.x_g_m, 100.0, "m"),
        open(
            "platform.usv.model.iz_kg_m2",
            m.iz_kg_m2,
            0.0,
            KG_M2,
            "kg·m²",
        ),
        sym("platform.usv.model.x_udot_kg", m.x_udot_kg, KG, "kg"),
        sym("platform.usv.model.y_vdot_kg", m.y_vdot_kg, KG, "kg"),
        sym(
            "platform.usv.model.y_rdot_kg_m",
            m.y_rdot_kg_m,
            KG * 100.0,
            "kg·m",
        ),
        sym(
            "platform.usv.model.n_vdot_kg_m",
            m.n_vdot_kg_m,
            KG * 100.0,
            "kg·m",
        ),
        sym(
            "platform.usv.model.n_rdot_kg_m2",
            m.n_rdot_kg_m2,
            KG_M2,
            "kg·m²",
        ),
        sym(
            "platform.usv.model.x_u_kg_per_s",
            m.x_u_kg_per_s,
            KG,
            "kg/s",
        ),
        sym(
            "platform.usv.model.x_uu_kg_per_m",
            m.x_uu_kg_per_m,
            KG,
            "kg/m",
        ),
        sym(
            "platform.usv.model.y_v_kg_per_s",
            m.y_v_kg_per_s,
            KG,
            "kg/s",
        ),
        sym(
            "platform.usv.model.y_r_kg_m_per_s",
            m.y_r_kg_m_per_s,
            KG * 100.0,
            "kg·m/s",
        ),
        sym(
            "platform.usv.model.n_v_kg_m_per_s",
            m.n_v_kg_m_per_s,
            KG * 100.0,
            "kg·m/s",
        ),
        sym(
            "platform.usv.model.n_r_kg_m2_per_s",
            m.n_r_kg_m2_per_s,
            KG_M2,
            "kg·m²/s",
        ),
        sym(
            "platform.usv.model.n_rr_kg_m2",
            m.n_rr_kg_m2,
            KG_M2,
            "kg·m²",
        ),
        sym(
            "platform.usv.model.max_surge_force_n",
            m.max_surge_force_n,
            1e7,
            "N",
        ),
        sym(
            "platform.usv.model.min_surge_force_n",
            m.min_surge_force_n,
            1e7,
            "N",
        ),
        sym(
            "platform.usv.model.max_yaw_moment_nm",
            m.max_yaw_moment_nm,
            1e9,
            "N·m",
        ),
        open(
            "platform.usv.model.max_sway_speed_mps",
            m.max_sway_speed_mps,
            0.0,
            30.0,
            "m/s",
        ),
        open(
            "platform.usv.model.max_yaw_rate_radps",
            m.max_yaw_rate_radps,
            0.0,
            20.0,
            "rad/s",
        ),
    ]);
}

/// The pad, the wave and the sensors.
fn pad_wave_sensing_bounds(v: &mut Vec<Bound<'static>>, c: &TrialConfig) {
    let sim_rate_hz = 1.0 / c.sim_dt_secs;
    let pad = &c.pad;
    v.extend([
        open("pad.range_rad", pad.range_rad, 0.0, FRAC_PI_2, "rad"),
        open(
            "pad.resolution_rad",
            pad.resolution_rad,
            0.0,
            pad.range_rad,
            "rad (at most pad.range_rad)",
        ),
        open(
            "pad.max_rate_rad_s",
            pad.max_rate_rad_s,
            0.0,
            100.0,
            "rad/s",
        ),
        open("pad.side_m", pad.side_m, 0.0, 10.0, "m"),
        open("pad.inertia_kg_m2", pad.inertia_kg_m2, 0.0, 1e3, "kg·m²"),
    ]);

    let w = &c.wave;
    v.extend([
        b(
            "wave.model.amplitude_deg",
            w.model.amplitude_deg,
            -1000.0,
            1000.0,
            "°/m",
        ),
        b(
            "wave.model.offset_m",
            w.model.offset_m,
            -1000.0,
            1000.0,
            "m",
        ),
        // sin(π t) keeps 1e-10 of its precision up to |t| = 1e6 s.
        b("wave.model.phase_secs", w.model.phase_secs, -1e6, 1e6, "s"),
        b(
            "wave.phase_offset_secs",
            w.phase_offset_secs,
            -1e6,
            1e6,
            "s",
        ),
    ]);

    let s = &c.sensing;
    v.extend([
        // Faster than the simulator's step, poses would silently come at the step's rate.
        open(
            "sensing.rate_hz",
            s.rate_hz,
            0.0,
            sim_rate_hz,
            "Hz (at most the simulator's rate 1/sim_dt_secs)",
        ),
        b(
            "sensing.position_noise_m",
            s.position_noise_m,
            0.0,
            1.0,
            "m",
        ),
        b(
            "sensing.velocity_noise_m_s",
            s.velocity_noise_m_s,
            0.0,
            10.0,
            "m/s",
        ),
        b(
            "sensing.attitude_noise_rad",
            s.attitude_noise_rad,
            0.0,
            1.0,
            "rad",
        ),
        b("sensing.tilt_noise_deg", s.tilt_noise_deg, 0.0, 90.0, "°"),
    ]);
}

/// The goal link, the touchdown classification, the GP and the distributed system.
fn link_bounds(v: &mut Vec<Bound<'static>>, c: &TrialConfig) {
    let ch = &c.channel;
    v.extend([
        b("channel.latency_secs", ch.latency_secs, 0.0, 60.0, "s"),
        b("channel.jitter_secs", ch.jitter_secs, 0.0, 60.0, "s"),
    ]);
    for (i, o) in ch.outages.iter().enumerate() {
        v.push(b(format!("channel.outages[{i}][0]"), o[0], -1e6, 1e6, "s"));
        v.push(b(format!("channel.outages[{i}][1]"), o[1], -1e6, 1e6, "s"));
    }
    v.extend([
        open(
            "touchdown.max_speed_m_s",
            c.touchdown.max_speed_m_s,
            0.0,
            100.0,
            "m/s",
        ),
        open("touchdown.friction", c.touchdown.friction, 0.0, 10.0, ""),
        open(
            "gp.sample_period_secs",
            c.gp.sample_period_secs,
            0.0,
            60.0,
            "s",
        ),
        open(
            "gp.recondition_period_secs",
            c.gp.recondition_period_secs,
            0.0,
            600.0,
            "s",
        ),
    ]);
    let d = &c.distributed;
    v.extend([
        open(
            "distributed.peer_timeout_secs",
            d.peer_timeout_secs,
            0.0,
            60.0,
            "s",
        ),
        open(
            "distributed.heartbeat_period_secs",
            d.heartbeat_period_secs,
            0.0,
            60.0,
            "s",
        ),
        open(
            "distributed.startup_timeout_secs",
            d.startup_timeout_secs,
            0.0,
            3600.0,
            "s",
        ),
        b(
            "distributed.lost_peer_hold_secs",
            d.lost_peer_hold_secs,
            0.0,
            600.0,
            "s",
        ),
        open(
            "distributed.land_speed_m_s",
            d.land_speed_m_s,
            0.0,
            5.0,
            "m/s",
        ),
    ]);
}

/// The most SQP iterations a converged solve may take per period.
const MAX_SQP_ITERATIONS: u64 = 10_000;

fn mpc_bounds<D: MpcDefaults>(
    v: &mut Vec<Bound<'static>>,
    path: &str,
    mpc: &MpcConfig<D>,
    sim_rate_hz: f64,
    t_end: f64,
) {
    v.extend([
        open(format!("{path}.dt_secs"), mpc.dt_secs, 0.0, 10.0, "s"),
        // Faster than the simulator's step, an MPC would silently run at the step's rate.
        open(
            format!("{path}.rate_hz"),
            mpc.rate_hz,
            0.0,
            sim_rate_hz,
            "Hz (at most the simulator's rate 1/sim_dt_secs)",
        ),
        open(format!("{path}.tol"), mpc.tol, 0.0, 1.0, ""),
        b(
            format!("{path}.start_offset_secs"),
            mpc.start_offset_secs,
            0.0,
            t_end,
            "s (at most time_limit_secs)",
        ),
    ]);
}

fn weights(v: &mut Vec<Bound<'static>>, field: &str, w: &[f64]) {
    for (i, &x) in w.iter().enumerate() {
        v.push(b(format!("{field}[{i}]"), x, 0.0, MAX_WEIGHT, ""));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error_of(toml: &str) -> String {
        match TrialConfig::from_toml(toml) {
            Ok(_) => panic!("accepted:\n{toml}"),
            Err(e) => e.to_string(),
        }
    }

    /// Every shipped configuration, `configs/*.toml`, by file name; a hardware
    /// configuration's `[hw]` table (the CLI's, not a trial's) is left out.
    fn shipped_configurations() -> Vec<(String, TrialConfig)> {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let mut out = Vec::new();
        for entry in std::fs::read_dir(&dir).expect("configs/") {
            let path = entry.expect("configs/ entry").path();
            if path.extension().is_none_or(|e| e != "toml") {
                continue;
            }
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            let text = std::fs::read_to_string(&path).expect("readable");
            let mut table: toml::Table = toml::from_str(&text).expect("TOML");
            table.remove("hw");
            let config = TrialConfig::from_toml(&table.to_string())
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            out.push((name, config));
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    #[test]
    fn the_defaults_and_the_shipped_presets_are_inside_every_range() {
        use crate::experiment::{Experiment, trial_keys_under};
        use crate::realism::Preset;
        let in_range = |what: &str, c: &TrialConfig| {
            c.validate().unwrap_or_else(|e| panic!("{what}: {e}"));
            check(c).unwrap_or_else(|e| panic!("{what}: {e}"));
        };
        in_range("defaults", &TrialConfig::default());
        let files = shipped_configurations();
        let names: Vec<&str> = files.iter().map(|(n, _)| n.as_str()).collect();
        for expected in [
            "default.toml",
            "hw-dry-run.toml",
            "lossy-link.toml",
            "sea.toml",
        ] {
            assert!(names.contains(&expected), "{expected} not among {names:?}");
        }
        // Each file as shipped, under each realism preset, and as the base of every trial
        // of every experiment and sweep (their waves, strategies, conditions such as the
        // sea states of `experiment sea`, and starts).
        let mut checked = 0;
        for (name, base) in &files {
            for preset in Preset::ALL {
                let mut c = base.clone();
                c.realism = preset.config();
                in_range(&format!("{name} under {}", preset.name()), &c);
                for experiment in Experiment::ALL.into_iter().chain(Experiment::SWEEPS) {
                    for key in trial_keys_under(experiment, 1, preset) {
                        in_range(&format!("{name}: {}", key.id()), &key.config(base));
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 1000, "{checked} configurations");
    }

    #[test]
    fn absurd_but_finite_values_are_named_with_their_range() {
        for (toml, field, range) in [
            (
                "[multirotor.mpc]\nrate_hz = 5000.0\n",
                "multirotor.mpc.rate_hz",
                "1000]",
            ),
            (
                "[multirotor]\nepsilon_q_m = 1000.0\n",
                "multirotor.epsilon_q_m",
                "(0, 1] m",
            ),
            (
                "[platform]\ndeck_height_m = -1e300\n",
                "platform.deck_height_m",
                "[-100, 100] m",
            ),
            (
                "[wave]\nphase_offset_secs = 1e300\n",
                "wave.phase_offset_secs",
                "[-1000000, 1000000] s",
            ),
            (
                "[wave.model]\namplitude_deg = -1e300\n",
                "wave.model.amplitude_deg",
                "°/m",
            ),
            ("[pad]\nrange_rad = 3.0\n", "pad.range_rad", "rad"),
            ("[sensing]\nrate_hz = 2000.0\n", "sensing.rate_hz", "1000]"),
            (
                "[platform.weights]\nq = [1e300, 10.0]\n",
                "platform.weights.q[0]",
                "1000000000000]",
            ),
        ] {
            let e = error_of(toml);
            assert!(
                e.contains(&format!("`{field}`")) && e.contains(range),
                "{toml}: {e}"
            );
        }
    }

    #[test]
    fn the_simulator_step_sets_the_fastest_rate() {
        // At a 0.1 ms step a 5 kHz MPC is fine.
        let toml =
            "sim_dt_secs = 0.0001\ntime_limit_secs = 5.0\n[multirotor.mpc]\nrate_hz = 5000.0\n";
        TrialConfig::from_toml(toml).expect("5 kHz at 10 kHz");
    }
}
