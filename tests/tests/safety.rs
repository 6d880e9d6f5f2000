//! No touchdown the vehicle cannot survive, under the ideal simulator: every touchdown of
//! every strategy is within the touchdown's speed limit, and every touchdown of a strategy
//! that times its descent with a map (uav-tilt, proposed, gp-mean, gp-mean-var, predictor)
//! is within the friction limit. A trial that cannot land safely gives up or times out.
//! The tilt-blind baselines (cooperative, usv-tilt) may touch down steep: that is the
//! paper's comparison.

#![allow(clippy::unwrap_used, clippy::float_cmp)] // amplitudes compared as drawn

use dmpc::agent::AbortReason;
use dmpc::experiment::Condition;
use dmpc::sim::{NoObserver, TrialObserver};
use dmpc::{MapChoice, Outcome, Strategy, TrialConfig, TrialResult, run_trial};
use rayon::prelude::*;
use test_support::SplitMix64;

/// The GP of `--gp online` and the offline GP strategies on the harsh wave.
fn exp3_gp() -> MapChoice {
    gp_of_wave(dmpc::tilt::WaveModel::harsh().amplitude_deg)
}

/// The GP the run trains without `--gp FILE`: Experiment 3's data set of the harsh wave
/// with amplitude `amplitude_deg` (deg/m).
fn gp_of_wave(amplitude_deg: f64) -> MapChoice {
    let plan = dmpc::learn::SamplingPlan {
        seed: TrialConfig::default().gp.train_seed,
        ..Default::default()
    };
    let mut wave = dmpc::tilt::WaveModel::harsh();
    wave.amplitude_deg = amplitude_deg;
    let data = dmpc::learn::sample_wave(&wave, &plan).unwrap();
    let fit = dmpc::learn::fit_tilt_gp(data, 2.0, 4, plan.seed, &mut |_| {}).unwrap();
    MapChoice::Gp(Box::new(fit.gp))
}

/// What of the invariant a touchdown breaks (`None`: none, or no touchdown).
fn violation(c: &TrialConfig, r: &TrialResult) -> Option<String> {
    if r.touchdown_time_secs.is_nan() {
        return None;
    }
    let limit_deg = c.touchdown.friction.atan().to_degrees();
    if r.touchdown_speed_m_s > c.touchdown.max_speed_m_s || r.outcome == Outcome::TooFast {
        return Some(format!("too fast: {:.3} m/s", r.touchdown_speed_m_s));
    }
    if r.outcome == Outcome::MissedPad {
        return Some(format!(
            "missed the pad at {:.3} m/s",
            r.touchdown_speed_m_s
        ));
    }
    if c.strategy.multirotor_uses_map()
        && (r.touchdown_tilt_deg > limit_deg || r.outcome == Outcome::TooSteep)
    {
        return Some(format!("too steep: {:.2}°", r.touchdown_tilt_deg));
    }
    None
}

/// Runs `trials` in parallel; returns the results in order.
fn run_all(trials: &[(String, TrialConfig)], gp: &MapChoice) -> Vec<TrialResult> {
    trials
        .par_iter()
        .map(|(_, c)| {
            let map = if c.strategy.uses_gp() && c.sea.is_none() {
                gp
            } else {
                &MapChoice::Oracle
            };
            run_trial(c, map, &mut NoObserver).unwrap()
        })
        .collect()
}

/// Tallies outcomes and violations over `trials`, printing each violation.
fn tally(trials: &[(String, TrialConfig)], results: &[TrialResult]) -> (usize, String) {
    let mut bad = 0;
    let mut counts = std::collections::BTreeMap::new();
    for ((id, c), r) in trials.iter().zip(results) {
        *counts.entry(format!("{:?}", r.outcome)).or_insert(0) += 1;
        if let Some(v) = violation(c, r) {
            bad += 1;
            println!("VIOLATION {id}: {v} ({:?}, aborts {})", r.outcome, r.aborts);
        }
    }
    (bad, format!("{counts:?}"))
}

/// The abort reasons of a trial, in order.
#[derive(Default)]
struct Aborts(Vec<(f64, AbortReason)>);
impl TrialObserver for Aborts {
    fn abort(&mut self, t_secs: f64, reason: AbortReason) {
        self.0.push((t_secs, reason));
    }
}

#[test]
fn gp_mean_var_online_from_the_far_corner_touches_down_within_the_friction_limit() {
    // `run --strategy gp-mean-var --gp online --platform-start -1 -1 --seed 0` touched down
    // at 18.5° (too steep): after an abort at 6.70 s the vehicle, still sinking, latched
    // again 6 cm above the deck, where the tilt term cannot hold it off the rising deck.
    // Now it latches only from the holding altitude, and lands.
    let mut c = base(Strategy::GpMeanVar, 0, [-1.0, -1.0]);
    c.gp.online = true;
    let mut aborts = Aborts::default();
    let r = run_trial(&c, &exp3_gp(), &mut aborts).unwrap();
    let limit_deg = c.touchdown.friction.atan().to_degrees();
    assert_eq!(r.outcome, Outcome::Success, "{r:?}");
    assert!(
        r.touchdown_tilt_deg <= limit_deg,
        "{}",
        r.touchdown_tilt_deg
    );
    assert!(
        (r.landing_allowed_secs - 5.8).abs() < 1e-9,
        "{}",
        r.landing_allowed_secs
    );
    assert!(r.touchdown_speed_m_s <= c.touchdown.max_speed_m_s);
    // Measured: 6.5° at 9.924 s, 0.341 m/s, after 3 aborted descents.
    assert_eq!(r.aborts, aborts.0.len() as u64);
    assert!(r.aborts <= 4, "{:?}", aborts.0);
}

#[test]
fn a_one_second_goal_link_gives_up_instead_of_touching_down_too_fast() {
    // At 1.0 s latency, seed 0, `proposed` touched down at 0.67 m/s (limit 0.5): it chased a
    // platform goal 1 s old and met a tilting pad 0.16 m off its centre. The touchdown guard
    // aborts a descent whose plan would meet the deck too fast, too far off the pad's
    // centre as the goal's age and motion place it, or too steep; placed by the goal's
    // largest speed over its age, the centre is never close enough to latch at all.
    let mut c = TrialConfig::default();
    c.channel.latency_secs = 1.0;
    let mut aborts = Aborts::default();
    let r = run_trial(&c, &MapChoice::Oracle, &mut aborts).unwrap();
    assert!(
        r.touchdown_time_secs.is_nan() || r.touchdown_speed_m_s <= c.touchdown.max_speed_m_s,
        "{r:?}"
    );
    assert_eq!(r.outcome, Outcome::TimedOut, "{r:?}");
    assert!(r.landing_allowed_secs.is_nan(), "{r:?}");
    assert_eq!(r.aborts, 0, "{:?}", aborts.0);
}

/// The wave amplitudes of the GP strategies' trials (one GP fitted per amplitude), deg/m.
const GP_AMPLITUDES: [f64; 3] = [4.0, 8.0, 12.0];

/// The `i`-th random configuration: strategy, wave, start, goal link (latency, jitter,
/// drops, an outage), online or offline map, or the sea.
fn random_trial(rng: &mut SplitMix64, i: usize) -> (String, TrialConfig) {
    let strategy = rng.pick(&Strategy::ALL);
    let seed = rng.next_u64() % 1000;
    let start = [rng.range(-1.2, 1.2), rng.range(-1.2, 1.2)];
    let mut c = base(strategy, seed, start);
    c.time_limit_secs = 20.0;
    let mut id = format!(
        "#{i} {strategy} seed {seed} start [{:.2}, {:.2}]",
        start[0], start[1]
    );
    if strategy.uses_predictor() || rng.chance(0.15) {
        let hs = rng.range(0.05, 0.4);
        Condition::SignificantHeightM(hs).apply(&mut c);
        id.push_str(&format!(" sea H_s {hs:.2} m"));
    } else {
        c.wave.model.amplitude_deg = if strategy.uses_gp() {
            rng.pick(&GP_AMPLITUDES)
        } else {
            rng.range(0.0, 12.0)
        };
        id.push_str(&format!(" A {:.1}°/m", c.wave.model.amplitude_deg));
        if strategy.uses_gp() && rng.chance(0.5) {
            c.gp.online = true;
            id.push_str(" online");
        }
    }
    if rng.chance(0.4) {
        c.channel.latency_secs = rng.range(0.0, 1.2);
        c.channel.jitter_secs = rng.range(0.0, 0.05);
        id.push_str(&format!(" latency {:.2} s", c.channel.latency_secs));
    }
    if rng.chance(0.3) {
        c.channel.drop_probability = rng.range(0.0, 0.5);
        id.push_str(&format!(" drop {:.2}", c.channel.drop_probability));
    }
    if rng.chance(0.3) {
        let (t0, d) = (rng.range(0.5, 6.0), rng.range(0.2, 3.0));
        c.channel.outages = vec![[t0, t0 + d]];
        id.push_str(&format!(" outage [{t0:.2}, {:.2}]", t0 + d));
    }
    (id, c)
}

/// Trials of the property test (each a few hundred ms to a few s on one core).
const RANDOM_TRIALS: usize = 200;

#[test]
fn no_random_configuration_touches_down_beyond_the_limits() {
    let mut rng = SplitMix64(0x5afe_7d0c);
    let trials: Vec<(String, TrialConfig)> = (0..RANDOM_TRIALS)
        .map(|i| random_trial(&mut rng, i))
        .collect();
    let gps: Vec<(f64, MapChoice)> = GP_AMPLITUDES
        .par_iter()
        .map(|&a| (a, gp_of_wave(a)))
        .collect();
    let results: Vec<TrialResult> = trials
        .par_iter()
        .map(|(_, c)| {
            let map = match gps.iter().find(|(a, _)| *a == c.wave.model.amplitude_deg) {
                Some((_, gp)) if c.strategy.uses_gp() && c.sea.is_none() => gp,
                _ => &MapChoice::Oracle,
            };
            run_trial(c, map, &mut NoObserver).unwrap()
        })
        .collect();
    let mut violations = Vec::new();
    let mut outcomes = std::collections::BTreeMap::new();
    for ((id, c), r) in trials.iter().zip(&results) {
        *outcomes.entry(format!("{:?}", r.outcome)).or_insert(0) += 1;
        if let Some(v) = violation(c, r) {
            violations.push(format!("{id}: {v}"));
        }
    }
    println!("{RANDOM_TRIALS} random trials: {outcomes:?}");
    assert!(violations.is_empty(), "{violations:#?}");
    // Not vacuous: most trials touch down.
    let landed = outcomes.get("Success").copied().unwrap_or(0);
    assert!(landed * 2 > RANDOM_TRIALS, "{outcomes:?}");
}

fn base(strategy: Strategy, seed: u64, start: [f64; 2]) -> TrialConfig {
    let mut c = TrialConfig {
        strategy,
        seed,
        ..TrialConfig::default()
    };
    c.platform.start[..2].copy_from_slice(&start);
    c
}

const STARTS: [[f64; 2]; 9] = [
    [-1.0, -1.0],
    [-1.0, 0.0],
    [-1.0, 1.0],
    [0.0, -1.0],
    [0.0, 0.0],
    [0.0, 1.0],
    [1.0, -1.0],
    [1.0, 0.0],
    [1.0, 1.0],
];

/// The survey behind docs/reliability.md's counts (`--ignored --nocapture`; minutes).
#[test]
#[ignore = "a survey of a few thousand trials, run by hand"]
fn survey() {
    let gp = exp3_gp();
    let which = std::env::var("SURVEY").unwrap_or_default();
    let mut groups: Vec<(String, Vec<(String, TrialConfig)>)> = Vec::new();
    if which.is_empty() || which.contains("online") {
        for strategy in [Strategy::GpMean, Strategy::GpMeanVar] {
            let mut v = Vec::new();
            for start in STARTS {
                for seed in 0..12 {
                    let mut c = base(strategy, seed, start);
                    c.gp.online = true;
                    v.push((format!("{strategy} online {start:?} seed {seed}"), c));
                }
            }
            groups.push((format!("{strategy} online 9x12"), v));
        }
    }
    if which.contains("exp3") {
        for strategy in [Strategy::GpMean, Strategy::GpMeanVar] {
            let mut v = Vec::new();
            for start in [[0.5, 0.5], [0.5, -0.5], [-0.5, 0.0]] {
                for seed in 0..10 {
                    let mut c = base(strategy, seed, start);
                    c.gp.online = true;
                    v.push((format!("{strategy} online {start:?} seed {seed}"), c));
                }
            }
            groups.push((format!("{strategy} online exp3 3x10"), v));
        }
    }
    if which.is_empty() || which.contains("comms") {
        for strategy in [Strategy::Proposed, Strategy::Cooperative, Strategy::UavTilt] {
            let conds: Vec<Condition> = [0.4, 0.5, 0.7, 1.0, 1.2]
                .map(Condition::LatencySecs)
                .into_iter()
                .chain([0.2, 0.5].map(Condition::DropProbability))
                .chain([0.5, 1.0, 2.0, 3.0].map(Condition::OutageSecs))
                .collect();
            let mut v = Vec::new();
            for cond in conds {
                for start in [[0.0, 0.0], [1.0, 1.0], [-1.0, 0.5]] {
                    for seed in 0..6 {
                        let mut c = base(strategy, seed, start);
                        cond.apply(&mut c);
                        v.push((
                            format!("{strategy} {} {start:?} seed {seed}", cond.label()),
                            c,
                        ));
                    }
                }
            }
            groups.push((format!("{strategy} comms"), v));
        }
    }
    if which.is_empty() || which.contains("starts") {
        for strategy in Strategy::ALL.into_iter().filter(|s| !s.uses_predictor()) {
            let mut v = Vec::new();
            for start in STARTS {
                for seed in 0..6 {
                    let c = base(strategy, seed, start);
                    v.push((format!("{strategy} {start:?} seed {seed}"), c));
                }
            }
            groups.push((format!("{strategy} 9 starts x 6"), v));
        }
    }
    if which.is_empty() || which.contains("sea") {
        for strategy in Strategy::ALL {
            let mut v = Vec::new();
            for hs in [0.1, 0.25, 0.4] {
                for seed in 0..8 {
                    let mut c = base(strategy, seed, [0.0, 0.0]);
                    Condition::SignificantHeightM(hs).apply(&mut c);
                    v.push((format!("{strategy} sea {hs} seed {seed}"), c));
                }
            }
            groups.push((format!("{strategy} sea"), v));
        }
    }
    if which.contains("testbed") {
        for strategy in Strategy::ALL.into_iter().filter(|s| !s.uses_predictor()) {
            let mut v = Vec::new();
            for start in STARTS {
                for seed in 0..4 {
                    let mut c = base(strategy, seed, start);
                    c.realism = dmpc::realism::RealismConfig::testbed();
                    v.push((format!("{strategy} testbed {start:?} seed {seed}"), c));
                }
            }
            groups.push((format!("{strategy} testbed"), v));
        }
    }
    let mut summary = String::new();
    for (name, trials) in &groups {
        let results = run_all(trials, &gp);
        let (bad, counts) = tally(trials, &results);
        summary.push_str(&format!(
            "{name}: {bad}/{} violations; {counts}\n",
            trials.len()
        ));
    }
    println!("SUMMARY\n{summary}");
}

/// Which testbed effects the testbed's violations need (`--ignored --nocapture`): each
/// violating trial of 9 starts × 4 seeds rerun with one effect switched off at a time; an
/// effect whose removal makes the touchdown safe is named.
#[test]
#[ignore = "a survey of a few hundred trials, run by hand"]
fn testbed_attribution() {
    use dmpc::realism::{Effect, RealismConfig};
    let gp = exp3_gp();
    let mut trials = Vec::new();
    for strategy in Strategy::ALL.into_iter().filter(|s| !s.uses_predictor()) {
        for start in STARTS {
            for seed in 0..4 {
                let mut c = base(strategy, seed, start);
                c.realism = RealismConfig::testbed();
                trials.push((format!("{strategy} {start:?} seed {seed}"), c));
            }
        }
    }
    let results = run_all(&trials, &gp);
    let bad: Vec<(String, TrialConfig)> = trials
        .into_iter()
        .zip(&results)
        .filter(|((_, c), r)| violation(c, r).is_some())
        .map(|(t, _)| t)
        .collect();
    let mut needed = std::collections::BTreeMap::new();
    for effect in Effect::ALL {
        let off: Vec<(String, TrialConfig)> = bad
            .iter()
            .map(|(id, c)| {
                let mut c = c.clone();
                c.realism.switch_off(effect);
                (id.clone(), c)
            })
            .collect();
        for ((id, c), r) in off.iter().zip(run_all(&off, &gp)) {
            if violation(c, &r).is_none() {
                needed
                    .entry(id.clone())
                    .or_insert_with(Vec::new)
                    .push(effect.table());
            }
        }
    }
    println!(
        "{} testbed violations; safe with one effect off: {needed:#?}",
        bad.len()
    );
}

#[test]
fn cooperative_at_a_one_second_goal_link_from_the_corner_touches_down_within_the_speed_limit() {
    // `cooperative` at 1.0 s latency from (1, 1), seed 5, touched down at 0.658 m/s, 0.19 m
    // off the pad's centre: the delayed consensus swung the platform's goal back and forth
    // (up to 0.43 m/s, period about 1.5 s), and the vehicle latched at a turn, where the
    // last two goals (1.1 s old) moved at 6 mm/s, so the guard placed the centre within
    // 0.12 m. The guard now takes the goal's largest speed over the age before the newest.
    let mut c = base(Strategy::Cooperative, 5, [1.0, 1.0]);
    Condition::LatencySecs(1.0).apply(&mut c);
    let mut aborts = Aborts::default();
    let r = run_trial(&c, &MapChoice::Oracle, &mut aborts).unwrap();
    assert_eq!(violation(&c, &r), None, "{r:?}");
    assert!(r.touchdown_time_secs.is_nan(), "{r:?}");
    assert_eq!(r.outcome, Outcome::TimedOut, "{r:?}");
    // It never latches on a goal it cannot place.
    assert!(r.landing_allowed_secs.is_nan(), "{r:?}");
    assert_eq!(aborts.0.len(), 0, "{:?}", aborts.0);
}

#[test]
fn gp_mean_at_sea_touches_down_within_the_friction_limit() {
    // `gp-mean` at sea, H_s 0.4 m, seed 7, touched down at 21.2° after two guard aborts:
    // the sea's map bounded the tilt at 7.4° where the deck rolled through 12° at 1 rad/s,
    // and after each abort the vehicle, holding above the heave of the moment, followed the
    // deck into a trough and was caught by it rising. The guard now also carries the
    // measured tilt to the contact, a map so contradicted does not latch again, and the
    // approach holds above the crest of the last 3 s of heave: the trial times out.
    let mut c = base(Strategy::GpMean, 7, [0.0, 0.0]);
    Condition::SignificantHeightM(0.4).apply(&mut c);
    let mut aborts = Aborts::default();
    let r = run_trial(&c, &MapChoice::Oracle, &mut aborts).unwrap();
    assert_eq!(violation(&c, &r), None, "{r:?}");
    assert!(r.touchdown_time_secs.is_nan(), "{r:?}");
    assert_eq!(r.outcome, Outcome::TimedOut, "{r:?}");
    assert_eq!(aborts.0.len(), 1, "{:?}", aborts.0);
    let (t, why) = aborts.0[0];
    assert_eq!(why, AbortReason::UnsafeTouchdown);
    assert!((t - 20.94).abs() < 1e-6, "{t}");
}
