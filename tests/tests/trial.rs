//! Whole trials in the simulator: reproducibility, the harsh-wave comparison of `proposed`
//! against `cooperative`, calm waves and a still deck, the firmware's servo frames, a lossy
//! link, the online GP's landing gate and approach clearance, the README's strategy table,
//! and no panic on malformed configurations or model files.

#![allow(clippy::unwrap_used, clippy::float_cmp)]

use dmpc::config::ConfigError;
use dmpc::sim::{NoObserver, Trace};
use dmpc::stats;
use dmpc::{MapChoice, Outcome, Strategy, TrialConfig, TrialResult, run_trial};
use proptest::prelude::*;
use proptest::test_runner::{RngAlgorithm, TestCaseError, TestRng, TestRunner};

fn trial(strategy: Strategy, seed: u64, amplitude_deg: f64) -> TrialResult {
    let mut c = TrialConfig {
        strategy,
        seed,
        ..TrialConfig::default()
    };
    c.wave.model.amplitude_deg = amplitude_deg;
    run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap()
}

/// The result without wall-clock measurements.
fn deterministic_part(r: &TrialResult) -> serde_json::Value {
    let mut v = serde_json::to_value(r).unwrap();
    for agent in ["multirotor_solves", "platform_solves"] {
        for key in ["median_us", "p95_us", "max_us"] {
            v[agent].as_object_mut().unwrap().remove(key);
        }
    }
    v
}

#[test]
fn a_seeded_trial_reproduces_bit_for_bit() {
    let mut c = TrialConfig {
        seed: 42,
        ..TrialConfig::default()
    };
    c.channel.drop_probability = 0.1;
    c.channel.jitter_secs = 0.01;
    let mut t1 = Trace::default();
    let mut t2 = Trace::default();
    let r1 = run_trial(&c, &MapChoice::Oracle, &mut t1).unwrap();
    let r2 = run_trial(&c, &MapChoice::Oracle, &mut t2).unwrap();
    assert_eq!(deterministic_part(&r1), deterministic_part(&r2));
    assert_eq!(t1.samples, t2.samples, "every sample, bit for bit");
    // Another seed is another trial (wave phase, noise, drops).
    c.seed = 43;
    let r3 = run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap();
    assert_ne!(r1.wave_offset_secs, r3.wave_offset_secs);
    assert_ne!(deterministic_part(&r1), deterministic_part(&r3));
}

#[test]
fn in_harsh_waves_proposed_lands_every_seed_far_flatter_than_cooperative() {
    let seeds = 0..5;
    let proposed: Vec<TrialResult> = seeds
        .clone()
        .map(|s| trial(Strategy::Proposed, s, 8.0))
        .collect();
    let cooperative: Vec<TrialResult> = seeds
        .map(|s| trial(Strategy::Cooperative, s, 8.0))
        .collect();
    for r in &proposed {
        assert_eq!(r.outcome, Outcome::Success, "seed {}: {r:?}", r.seed);
        // The landing logic ran in order: allowed, then touchdown.
        assert!(r.landing_allowed_secs < r.touchdown_time_secs);
        assert_eq!(r.multirotor_solves.failures + r.platform_solves.failures, 0);
    }
    let tilt = |rs: &[TrialResult]| stats::median(rs.iter().map(|r| r.touchdown_tilt_deg));
    let (p, c) = (tilt(&proposed), tilt(&cooperative));
    assert!(
        p <= 0.4 * c,
        "median touchdown tilt: proposed {p:.2}° vs cooperative {c:.2}°"
    );
}

#[test]
fn in_calm_waves_every_strategy_lands() {
    for strategy in [
        Strategy::Cooperative,
        Strategy::UavTilt,
        Strategy::UsvTilt,
        Strategy::Proposed,
    ] {
        for seed in 0..2 {
            let r = trial(strategy, seed, 2.3);
            assert_eq!(r.outcome, Outcome::Success, "{strategy} seed {seed}: {r:?}");
            assert!(r.touchdown_tilt_deg < 16.7);
        }
    }
}

#[test]
fn on_a_still_deck_every_strategy_lands_at_once() {
    // A = 0: the gate has no window to wait for (it never closes), so the tilt-timing
    // strategies must latch as soon as the vehicles meet, not hover until the time limit
    // (the floor on φ_open and the "gate never closes" rule).
    let reference = trial(Strategy::Cooperative, 0, 0.0);
    assert_eq!(reference.outcome, Outcome::Success);
    for strategy in [Strategy::UavTilt, Strategy::UsvTilt, Strategy::Proposed] {
        let r = trial(strategy, 0, 0.0);
        assert_eq!(r.outcome, Outcome::Success, "{strategy}: {r:?}");
        assert_eq!(r.touchdown_tilt_deg, 0.0, "{strategy}");
        // No waiting: within half a second of cooperative's touchdown.
        assert!(
            r.touchdown_time_secs < reference.touchdown_time_secs + 0.5,
            "{strategy}: {} s vs {} s",
            r.touchdown_time_secs,
            reference.touchdown_time_secs
        );
        assert!(r.platform_lambdas.iter().all(|l| l.is_finite()));
    }
}

#[test]
fn with_the_firmwares_servo_frames_the_pad_rests_on_its_grid_and_proposed_still_lands() {
    let mut c = TrialConfig {
        strategy: Strategy::Proposed,
        ..TrialConfig::default()
    };
    c.wave.model.amplitude_deg = 8.0;
    c.pad.servo_frames = true;
    let mut trace = Trace::default();
    let r = run_trial(&c, &MapChoice::Oracle, &mut trace).unwrap();
    assert_eq!(r.outcome, Outcome::Success, "{r:?}");
    // Every attitude is a whole number of centidegrees and changes only at 20 ms frames,
    // by at most 2.7°.
    let mut changes = 0;
    for w in trace.samples.windows(2) {
        for axis in 0..2 {
            let cdeg = w[1].pad[axis].to_degrees() * 100.0;
            assert!((cdeg - cdeg.round()).abs() < 1e-6, "{cdeg} cdeg");
            let step = (w[1].pad[axis] - w[0].pad[axis]).to_degrees();
            assert!(step.abs() <= 2.7 + 1e-9, "{step}°");
            changes += usize::from(step != 0.0);
        }
    }
    let duration = trace.samples.last().unwrap().t_secs - trace.samples[0].t_secs;
    assert!(changes > 0, "the wave moves the pad");
    assert!(
        (changes as f64) <= duration / 0.02 + 2.0,
        "{changes} changes in {duration} s: at most one per frame"
    );
}

#[test]
fn a_gp_strategy_without_a_gp_is_an_error_not_a_panic() {
    let c = TrialConfig {
        strategy: Strategy::GpMean,
        ..TrialConfig::default()
    };
    let e = run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap_err();
    assert!(e.to_string().contains("gp-mean"), "{e}");
}

/// Seeds of the lossy-link test, and how many of them must land (measured: all 30 of
/// seeds 0-29 land, at 1.0-1.5°, with at most one aborted descent).
const LOSSY_SEEDS: std::ops::Range<u64> = 0..10;

#[test]
fn a_lossy_link_is_survived_and_counted() {
    // Half the goal messages dropped, and none through the outage from 0.5 to 1.5 s.
    let limit_deg = TrialConfig::default()
        .touchdown
        .friction
        .atan()
        .to_degrees();
    for seed in LOSSY_SEEDS {
        let mut c = TrialConfig {
            seed,
            ..TrialConfig::default()
        };
        c.channel.drop_probability = 0.5;
        c.channel.outages = vec![[0.5, 1.5]];
        let r = run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap();
        let sent = r.messages_to_platform.sent + r.messages_to_multirotor.sent;
        let dropped = r.messages_to_platform.dropped + r.messages_to_multirotor.dropped;
        // Counted: at least the drops of p = 0.5 less a margin (measured 0.55-0.67 of
        // the sent, the outage's second adding to the half), never more than were sent.
        assert!(
            dropped as f64 > 0.5 * sent as f64 * 0.8 && dropped <= sent,
            "seed {seed}: {dropped} of {sent}"
        );
        // Survived: it lands, after landing was allowed, flatter than the friction limit.
        assert_eq!(r.outcome, Outcome::Success, "seed {seed}: {r:?}");
        assert!(
            r.landing_allowed_secs < r.touchdown_time_secs,
            "seed {seed}: {r:?}"
        );
        assert!(
            r.touchdown_tilt_deg < limit_deg,
            "seed {seed}: {:.1}°",
            r.touchdown_tilt_deg
        );
        assert!(r.aborts <= 1, "seed {seed}: {} aborts", r.aborts);
    }
}

/// The Experiment 3 GP exactly as `dmpc-cli run --strategy gp-*` trains it without a
/// model file (50 LHS points of the harsh wave, `gp.train_seed`, 4 restarts).
fn exp3_gp() -> MapChoice {
    let plan = dmpc::learn::SamplingPlan {
        seed: TrialConfig::default().gp.train_seed,
        ..Default::default()
    };
    let data = dmpc::learn::sample_wave(&dmpc::tilt::WaveModel::harsh(), &plan).unwrap();
    let fit = dmpc::learn::fit_tilt_gp(data, 2.0, 4, plan.seed, &mut |_| {}).unwrap();
    MapChoice::Gp(Box::new(fit.gp))
}

/// Of the 60 online trials below, at least this many must land (measured: see the test).
const MIN_ONLINE_LANDED: usize = 45;

#[test]
fn with_the_online_gp_no_touchdown_is_steeper_than_the_friction_limit() {
    // The online map must not let the multirotor land on a guess: the gate uses the map's
    // upper confidence bound `μ + κ σ` and waits for `min_samples` measurements near the
    // landing point and phase. Experiment 3's three starts × seeds 0-9, both GP strategies.
    let map = exp3_gp();
    let limit_deg = TrialConfig::default()
        .touchdown
        .friction
        .atan()
        .to_degrees();
    let mut landed = Vec::new();
    let mut steep = Vec::new();
    let mut approach_contacts = Vec::new();
    let mut other = Vec::new();
    for strategy in [Strategy::GpMean, Strategy::GpMeanVar] {
        for start in [[0.5, 0.5], [0.5, -0.5], [-0.5, 0.0]] {
            for seed in 0..10 {
                let mut c = TrialConfig {
                    strategy,
                    seed,
                    ..TrialConfig::default()
                };
                c.platform.start[..2].copy_from_slice(&start);
                c.gp.online = true;
                let r = run_trial(&c, &map, &mut NoObserver).unwrap();
                let id = format!("{strategy} {start:?} seed {seed}");
                match r.outcome {
                    // No contact: waited too long, or gave up after the bound on aborts.
                    Outcome::TimedOut | Outcome::GaveUp => {}
                    // Contact while landing was never allowed: the deck rose into the
                    // vehicle holding above it (`the_approach_keeps_clear_of_a_steep_deck`).
                    _ if r.landing_allowed_secs.is_nan() => {
                        approach_contacts.push(format!("{id}: {:.1}°", r.touchdown_tilt_deg));
                    }
                    _ if r.touchdown_tilt_deg > limit_deg || r.outcome == Outcome::TooSteep => {
                        steep.push(format!("{id}: {:.1}°", r.touchdown_tilt_deg));
                    }
                    Outcome::Success => landed.push(r.touchdown_tilt_deg),
                    _ => other.push(format!("{id}: {:?}", r.outcome)),
                }
            }
        }
    }
    assert!(
        steep.is_empty(),
        "touchdowns above {limit_deg:.1}° after landing was allowed: {steep:?}"
    );
    // While it holds, the multirotor keeps clear of a steep deck
    // (`the_approach_keeps_clear_of_a_steep_deck`): no contact before landing is allowed.
    assert!(
        approach_contacts.is_empty(),
        "contacts during the approach: {approach_contacts:?}"
    );
    // Waiting for evidence, not giving up: most trials still land, and flat.
    assert!(
        landed.len() >= MIN_ONLINE_LANDED,
        "{} of 60 landed (other contacts: {other:?})",
        landed.len()
    );
    let m = stats::median(landed);
    assert!(m < 5.0, "median touchdown tilt {m:.2}°");
}

fn default_toml() -> String {
    TrialConfig::default().to_toml().unwrap()
}

/// What a configuration text must do, edited or not: fail with an error naming its cause
/// (a TOML parse error with its line, or the field out of range), or parse into a
/// configuration that validates, writes back to itself, and runs a short trial (0.3 s, or
/// to the later MPC start offset) to its end. Returns whether it parsed.
fn parses_and_runs_or_names_the_cause(text: &str) -> Result<bool, TestCaseError> {
    match TrialConfig::from_toml(text) {
        Err(ConfigError::Parse(m)) => {
            prop_assert!(m.contains("line"), "{m}");
            Ok(false)
        }
        Err(ConfigError::Invalid { field, reason }) => {
            // The field's last name is a key of the text (`multirotor.mpc.horizon`,
            // `platform.weights.q[0]`), and the reason is said.
            let leaf = field.rsplit('.').next().unwrap();
            let leaf = leaf.split('[').next().unwrap();
            prop_assert!(
                text.contains(&format!("\n{leaf} = ")) && !reason.is_empty(),
                "`{field}`: {reason}"
            );
            Ok(false)
        }
        Ok(mut c) => {
            prop_assert!(c.validate().is_ok());
            let back = TrialConfig::from_toml(&c.to_toml().unwrap()).unwrap();
            prop_assert_eq!(&back, &c);
            // Short, but no shorter than an MPC's start offset (which it must cover).
            let offset = c.multirotor.mpc.start_offset_secs;
            let offset = offset.max(c.platform.mpc.start_offset_secs);
            c.time_limit_secs = c.time_limit_secs.min(0.3f64.max(offset));
            prop_assert!(c.validate().is_ok(), "{:?}", c.validate());
            let r = run_trial(&c, &MapChoice::Oracle, &mut NoObserver);
            let r = r.map_err(|e| TestCaseError::fail(format!("{e}")))?;
            prop_assert!(
                r.sim_duration_secs <= c.time_limit_secs + 1e-9,
                "{} s",
                r.sim_duration_secs
            );
            Ok(true)
        }
    }
}

/// A proptest runner of `cases` cases from a fixed seed, so the counts below are
/// reproducible.
fn seeded_runner(cases: u32) -> TestRunner {
    let config = ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    };
    TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
}

/// Random byte edits anywhere in a valid configuration: keys, numbers, punctuation. Almost
/// none parse (keys are checked, a stray byte breaks the syntax); every one that does runs.
#[test]
fn malformed_configurations_never_panic() {
    let text = default_toml();
    let edits = proptest::collection::vec((0usize..4000, any::<u8>()), 1..6);
    let mut runner = seeded_runner(64);
    runner
        .run(&edits, |edits| {
            let mut bytes = text.clone().into_bytes();
            for (pos, b) in edits {
                let i = pos % bytes.len();
                bytes[i] = b;
            }
            parses_and_runs_or_names_the_cause(&String::from_utf8_lossy(&bytes)).map(|_| ())
        })
        .unwrap();
}

/// Random digit edits of a valid configuration's numbers: values out of range or
/// inconsistent are refused naming the field, the rest run. Measured: 38 of the 64 cases
/// parse and run a trial.
#[test]
fn configurations_with_edited_numbers_run_or_name_the_field() {
    let text = default_toml();
    let digits: Vec<usize> = text
        .bytes()
        .enumerate()
        .filter(|(_, b)| b.is_ascii_digit())
        .map(|(i, _)| i)
        .collect();
    let edits = proptest::collection::vec((0..digits.len(), b'0'..=b'9'), 1..3);
    let mut runner = seeded_runner(64);
    let ran = std::cell::Cell::new(0);
    runner
        .run(&edits, |edits| {
            let mut bytes = text.clone().into_bytes();
            for (k, d) in edits {
                bytes[digits[k]] = d;
            }
            let text = String::from_utf8(bytes).unwrap();
            if parses_and_runs_or_names_the_cause(&text)? {
                ran.set(ran.get() + 1);
            }
            Ok(())
        })
        .unwrap();
    eprintln!("{} of 64 edited configurations ran", ran.get());
    assert!(ran.get() >= 30, "{} of 64 ran", ran.get());
}

proptest! {
    /// Random edits of a valid GP model file: loading returns a GP or an error.
    #[test]
    fn malformed_model_files_never_panic(
        edits in proptest::collection::vec((0usize..100_000, any::<u8>()), 1..6),
    ) {
        let mut bytes = model_json().into_bytes();
        for (pos, b) in edits {
            let i = pos % bytes.len();
            bytes[i] = b;
        }
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(file) = gp::ModelFile::from_json(&text)
            && let Ok(g) = file.into_gp()
        {
            // Whatever loads is a usable map or a clear error.
            let _ = dmpc::tilt::GpMap::new(g);
        }
    }
}

fn model_json() -> String {
    use std::sync::OnceLock;
    static JSON: OnceLock<String> = OnceLock::new();
    JSON.get_or_init(|| {
        let plan = dmpc::learn::SamplingPlan {
            n: 12,
            ..Default::default()
        };
        let data = dmpc::learn::sample_wave(&dmpc::tilt::WaveModel::harsh(), &plan).unwrap();
        let fit = dmpc::learn::fit_tilt_gp(data, 2.0, 0, 1, &mut |_| {}).unwrap();
        gp::ModelFile::from_gp(&fit.gp).to_json().unwrap()
    })
    .clone()
}

#[test]
fn hand_picked_bad_files_get_errors_naming_the_cause() {
    for (text, needle) in [
        (
            "[multirotor]\nholding_height_m = nan\n",
            "multirotor.holding_height_m",
        ),
        ("[wave.model]\namplitude = 8.0\n", "amplitude"),
        ("[platform.mpc]\nmode = \"fast\"\n", "fast"),
        ("[gp]\nwindow = 1\n", "gp.window"),
        (
            "[multirotor.gate]\nucb_kappa = nan\n",
            "multirotor.gate.ucb_kappa",
        ),
        (
            "[multirotor.gate]\nucb_kappa = -1.0\n",
            "multirotor.gate.ucb_kappa",
        ),
        (
            "[multirotor.gate]\nsample_radius_m = 0.0\n",
            "multirotor.gate.sample_radius_m",
        ),
        ("[multirotor.gate]\nmin_samples = -1\n", "min_samples"),
    ] {
        let e = TrialConfig::from_toml(text).unwrap_err().to_string();
        assert!(e.contains(needle), "{text}: {e}");
    }
    let e = gp::ModelFile::from_json("{\"version\": 1}")
        .unwrap_err()
        .to_string();
    assert!(e.contains("kernel"), "{e}");
}

/// The feet's least height above the deck below them while approaching (landing not yet
/// allowed), and the deck's tilt then.
#[derive(Default)]
struct ApproachClearance {
    least_m: Option<(f64, f64)>,
    steepest_deg: f64,
}

impl dmpc::sim::TrialObserver for ApproachClearance {
    fn sample(&mut self, s: &dmpc::sim::Sample) {
        if s.phase != dmpc::agent::LandingPhase::Approach {
            return;
        }
        self.steepest_deg = self.steepest_deg.max(s.tilt_deg);
        if self.least_m.is_none_or(|(h, _)| s.height_above_deck_m < h) {
            self.least_m = Some((s.height_above_deck_m, s.tilt_deg));
        }
    }
}

/// No touchdown above the friction limit, during the approach too: a deck of side `s`
/// tilted by φ rises `½ s sin φ` above its centre at its edge, so holding `h_d + 0.02`
/// above the centre would let a deck tilting 28° rise into the feet. The multirotor holds
/// `max(h_d + 0.02, l_f + ½ s sin φ̄ + c_d)` above the centre, φ̄ the map's largest tilt
/// over the horizon, so the feet keep clear of the deck while it is steep. The case: the
/// online GP, gp-mean from (0.5, −0.5), seed 8, where the deck reaches 32°.
#[test]
fn the_approach_keeps_clear_of_a_steep_deck() {
    let map = exp3_gp();
    let mut c = TrialConfig {
        strategy: Strategy::GpMean,
        seed: 8,
        ..TrialConfig::default()
    };
    c.platform.start[..2].copy_from_slice(&[0.5, -0.5]);
    c.gp.online = true;
    let mut clearance = ApproachClearance::default();
    let r = run_trial(&c, &map, &mut clearance).unwrap();
    assert!(
        !r.landing_allowed_secs.is_nan(),
        "landing never allowed: {:?} at {:.1}°",
        r.outcome,
        r.touchdown_tilt_deg
    );
    assert_eq!(r.outcome, Outcome::Success, "{r:?}");
    let (least_m, tilt_deg) = clearance.least_m.unwrap();
    eprintln!(
        "approach: feet at least {least_m:.3} m above the deck (then {tilt_deg:.1}°), deck up to {:.1}°",
        clearance.steepest_deg
    );
    // The deck was steep while the multirotor held...
    assert!(clearance.steepest_deg > 25.0, "{}", clearance.steepest_deg);
    // ...and the feet stayed clear of it: the clearance `c_d`
    // (0.1 m) less what the altitude tracking sags while chasing q* (measured: 0.052 m
    // left at 27.5°, the deck up to 32.0°).
    assert!(
        least_m > 0.03,
        "feet {least_m:.3} m above the deck at {tilt_deg:.1}°"
    );
}

/// The README's strategy table (harsh waves, default start, seeds 0-4, both presets) is
/// what the trials give, cell for cell.
#[test]
fn the_readme_strategy_table_is_what_the_trials_give() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
    let header =
        "| strategy | ideal: lands | ideal: median tilt | testbed: lands | testbed: median tilt |";
    let rows: Vec<&str> = readme
        .lines()
        .skip_while(|l| *l != header)
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .collect();
    assert_eq!(rows.len(), 4, "{rows:?}");
    for row in rows {
        let cols: Vec<&str> = row.trim_matches('|').split('|').map(str::trim).collect();
        let strategy: Strategy = cols[0].parse().unwrap();
        let mut cells = Vec::new();
        for preset in dmpc::realism::Preset::ALL {
            let rs: Vec<TrialResult> = (0..5)
                .map(|seed| {
                    let mut c = TrialConfig {
                        strategy,
                        seed,
                        ..TrialConfig::default()
                    };
                    c.realism = preset.config();
                    run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap()
                })
                .collect();
            let lands = rs.iter().filter(|r| r.success).count();
            let tilt = stats::median(rs.iter().map(|r| r.touchdown_tilt_deg));
            cells.push(format!("{lands}/5"));
            cells.push(format!("{tilt:.1}°"));
        }
        assert_eq!(cols[1..], cells[..], "{row}");
    }
}
