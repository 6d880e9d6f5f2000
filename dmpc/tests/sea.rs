//! Trials at sea: the deck heaves, rolls and pitches with the Otter in a
//! JONSWAP sea; the world plays it, the maps see it, the touchdown is on the moving deck.

#![allow(
    clippy::unwrap_used,
    clippy::field_reassign_with_default,
    clippy::float_cmp
)]

use dmpc::models::TiltingPad;
use dmpc::sea::maps::DeckOracle;
use dmpc::sea::{Deck, SeaConfig, VesselPose};
use dmpc::sim::{NoObserver, TrialSeeds, World};
use dmpc::tilt::TiltMap;
use dmpc::{MapChoice, Outcome, Strategy, TrialConfig, run_trial};

fn at_sea(strategy: Strategy, hs: f64, seed: u64) -> TrialConfig {
    let mut c = TrialConfig::default();
    c.strategy = strategy;
    c.seed = seed;
    let mut sea = SeaConfig::default();
    sea.state.significant_height_m = hs;
    c.sea = Some(sea);
    c.multirotor.gate.statistic = dmpc::config::GateStatistic::Max;
    c.multirotor.gate.cap_at_holding = true;
    c.multirotor.gate.open_below_deg = Some(2.0);
    c.multirotor.track_deck_heave = true;
    c
}

/// The deck the world would play for `c` (the same seed), with the vessel at its start.
fn deck_of(c: &TrialConfig) -> (Deck, VesselPose, f64) {
    let seeds = TrialSeeds::of(c);
    let deck = Deck::build(c.sea.as_ref().unwrap(), seeds.sea).unwrap();
    let pose = VesselPose::at_rest(c.platform.start);
    (deck, pose, seeds.wave_offset_secs)
}

#[test]
fn the_world_plays_the_deck_and_the_oracle_knows_it_in_advance() {
    let c = at_sea(Strategy::Proposed, 0.3, 4);
    let (deck, pose, offset) = deck_of(&c);
    let mut world = World::new(&c, &TrialSeeds::of(&c)).unwrap();
    let oracle = DeckOracle::new(deck.clone(), pose, 0.0, 2.0);
    // The oracle's forecast for 1.5 s, made now, against what the world plays then.
    let forecast = oracle.eval([0.0, 0.0], offset + 1.5).value;
    let hover = c.multirotor.model.hover_input();
    let dt = c.sim_dt_secs;
    let mut t = 0.0;
    for _ in 0..1500 {
        assert!(world.advance(t, &hover, &[0.0, 0.0]).is_none());
        t += dt;
    }
    let m = deck.motion(&pose, offset + t);
    let played = world.deck_motion();
    assert!((played.heave_m - m.heave_m).abs() < 1e-12);
    assert!(
        (world.pad[0] - m.pitch_rad).abs() < 1e-12 && (world.pad[1] - m.roll_rad).abs() < 1e-12
    );
    let plane = world.plane();
    assert!((plane.centre[2] - (c.platform.deck_height_m + m.heave_m)).abs() < 1e-12);
    let tilt_sq = TiltingPad::tilt_rad(world.pad).powi(2);
    assert!(
        (forecast - tilt_sq).abs() < 1e-9 * (1.0 + tilt_sq),
        "{forecast} vs {tilt_sq}"
    );
    // The sea moves the deck: over 1.5 s the heave is not constant.
    assert!(played.heave_rate_m_s.abs() > 0.0 && played.heave_m.abs() < 0.5);
}

#[test]
fn a_touchdown_s_speed_is_relative_to_the_heaving_deck() {
    // A vehicle hovering just above the deck: the rising deck meets it, and the speed at
    // contact is the deck's rise (the vehicle barely moves).
    let mut c = at_sea(Strategy::Cooperative, 0.3, 9);
    let z_d = c.platform.deck_height_m;
    let mut world = None;
    let mut trial_c = c.clone();
    // Find a start height the deck reaches within 10 s.
    for h in [0.05, 0.08, 0.12, 0.16] {
        c.multirotor.start_m = [
            c.platform.start[0],
            c.platform.start[1],
            z_d + c.multirotor.feet_offset_m + h,
        ];
        trial_c = c.clone();
        world = Some(World::new(&c, &TrialSeeds::of(&c)).unwrap());
        let w = world.as_mut().unwrap();
        let hover = c.multirotor.model.hover_input();
        let mut t = 0.0;
        let mut hit = None;
        for _ in 0..10_000 {
            if let Some(td) = w.advance(t, &hover, &[0.0, 0.0]) {
                hit = Some(td);
                break;
            }
            t += c.sim_dt_secs;
        }
        if let Some(td) = hit {
            let deck_rise = w.deck_motion().heave_rate_m_s;
            let vehicle_vz = w.x_m[5];
            assert!(deck_rise > 0.0, "the deck came up to the vehicle");
            // Relative speed ≈ the deck's rate at the contact point minus the vehicle's
            // (the contact point is near the pad's centre: the lever arm adds little).
            assert!(
                (td.speed_m_s - (deck_rise - vehicle_vz)).abs() < 0.03,
                "{} vs {deck_rise} − {vehicle_vz}",
                td.speed_m_s
            );
            return;
        }
    }
    let _ = (world, trial_c);
    panic!("the deck never reached a hovering vehicle within 16 cm");
}

/// What each strategy does at sea, on the vessel (the carrier of `experiment sea` and
/// `configs/sea.toml`) in its roughest sea, H_s 0.3 m, on seeds 1-6. Measured: cooperative,
/// proposed and predictor land every trial, the fastest touchdown 0.36 m/s relative to the
/// deck (the limit is 0.5) and the most tilted 5.7° (cooperative; the friction limit is
/// 16.7°); cooperative descends at once (touchdowns at 1.5-2.8 s, mean tilt 3.08°), the
/// timing strategies wait for a quiet deck (touchdowns at 4.9-11.6 s) and meet it flatter
/// (mean tilt 2.20° proposed, 1.83° predictor: 0.71 and 0.59 of cooperative's); gp-mean's
/// periodic GP, learned from an aperiodic deck, sees no quiet moment and holds above the
/// deck until the time limit in every trial.
#[test]
fn each_strategy_does_its_job_at_sea() {
    let seeds = 1..=6;
    let trials = |s: Strategy, seeds: std::ops::RangeInclusive<u64>| -> Vec<_> {
        seeds
            .map(|seed| {
                let mut c = at_sea(s, 0.3, seed);
                c.platform.carrier = dmpc::config::CarrierKind::Usv;
                run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap()
            })
            .collect()
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let mut mean_tilt_deg = Vec::new();
    let mut mean_touchdown_secs = Vec::new();
    for s in [
        Strategy::Cooperative,
        Strategy::Proposed,
        Strategy::Predictor,
    ] {
        let rs = trials(s, seeds.clone());
        for r in &rs {
            assert_eq!(
                r.outcome,
                Outcome::Success,
                "{s}, seed {}: {}",
                r.seed,
                r.reason()
            );
            assert!(
                r.touchdown_speed_m_s < 0.42 && r.touchdown_tilt_deg < 7.0,
                "{s}, seed {}: {} m/s, {}°",
                r.seed,
                r.touchdown_speed_m_s,
                r.touchdown_tilt_deg
            );
            if s != Strategy::Cooperative {
                // A deck's tilt does not depend on where the vessel is: the platform's map
                // term is flat, so its λ_w* is zero.
                assert_eq!(r.platform_lambdas[0], 0.0, "{s}");
            }
        }
        let tilts: Vec<f64> = rs.iter().map(|r| r.touchdown_tilt_deg).collect();
        let times: Vec<f64> = rs.iter().map(|r| r.touchdown_time_secs).collect();
        mean_tilt_deg.push(mean(&tilts));
        mean_touchdown_secs.push(mean(&times));
    }
    let [cooperative, proposed, predictor] = mean_tilt_deg[..] else {
        unreachable!()
    };
    // The timing strategies' margins: measured 0.71 and 0.59 of cooperative's tilt.
    assert!(
        proposed < 0.85 * cooperative && predictor < 0.75 * cooperative,
        "mean touchdown tilt: cooperative {cooperative}°, proposed {proposed}°, predictor {predictor}°"
    );
    // They wait for the quiet deck: measured 2.1 s (cooperative), 8.0 s and 6.4 s.
    assert!(
        mean_touchdown_secs[1] > mean_touchdown_secs[0] + 2.0
            && mean_touchdown_secs[2] > mean_touchdown_secs[0] + 2.0,
        "mean touchdown times {mean_touchdown_secs:?}"
    );
    for r in trials(Strategy::GpMean, 1..=3) {
        assert_eq!(
            r.outcome,
            Outcome::TimedOut,
            "seed {}: {}",
            r.seed,
            r.reason()
        );
        assert!(r.touchdown_time_secs.is_nan());
    }
}

#[test]
fn on_a_glassy_sea_everyone_lands_and_the_predictor_needs_one() {
    for s in [
        Strategy::Cooperative,
        Strategy::Proposed,
        Strategy::GpMean,
        Strategy::Predictor,
    ] {
        let r = run_trial(&at_sea(s, 0.02, 2), &MapChoice::Oracle, &mut NoObserver).unwrap();
        assert_eq!(r.outcome, Outcome::Success, "{s}: {}", r.reason());
    }
    let mut c = TrialConfig::default();
    c.strategy = Strategy::Predictor;
    let e = run_trial(&c, &MapChoice::Oracle, &mut NoObserver)
        .unwrap_err()
        .to_string();
    assert!(e.contains("predictor") && e.contains("[sea]"), "{e}");
}

#[test]
fn the_predictor_forecasts_the_deck_it_measures() {
    use dmpc::sea::maps::DeckForecastMap;
    let c = at_sea(Strategy::Predictor, 0.3, 3);
    let sea = c.sea.as_ref().unwrap();
    let (deck, pose, _) = deck_of(&c);
    let map = DeckForecastMap::new(&sea.predictor, 0.0, 2.0).unwrap();
    let dt = sea.predictor.dt_secs();
    // 40 s of measurements (0.5° and 2 cm/s noise), then forecasts 0.1-0.5 s ahead.
    let (mut err, mut var, mut n) = (0.0, 0.0, 0);
    for i in 0..800 {
        let t = dt * f64::from(i);
        let m = deck.motion(&pose, t);
        map.observe(t, [m.roll_rad, m.pitch_rad, m.heave_m, m.heave_rate_m_s]);
        if i >= 400 && i % 10 == 0 {
            for k in 1..=5 {
                let ahead = t + dt * f64::from(k);
                let truth = TiltingPad::tilt_rad(deck.motion(&pose, ahead).attitude()).powi(2);
                let f = map.forecast(ahead).unwrap();
                let mean_sq = f.roll_rad.mean.powi(2) + f.pitch_rad.mean.powi(2);
                err += (mean_sq - truth).powi(2);
                var += truth.powi(2);
                n += 1;
            }
        }
    }
    // The forecast's mean squared tilt tracks the truth: its error is a small part of
    // the signal (relative rms error under 25 %).
    let rel = (err / var).sqrt();
    assert!(
        n > 100 && rel < 0.25,
        "relative rms error {rel} over {n} forecasts"
    );
}

#[test]
fn a_bad_sea_names_the_field() {
    let text = "[sea.state]\npeak_period_secs = 0.0\n";
    let e = TrialConfig::from_toml(text).unwrap_err().to_string();
    assert!(e.contains("sea.state.peak_period_secs"), "{e}");
    let text = "[sea.vessel]\ndamping_ratios = [0.3, -1.0, 0.4]\n";
    let e = TrialConfig::from_toml(text).unwrap_err().to_string();
    assert!(e.contains("sea.vessel.damping_ratios[1]"), "{e}");
    let text = "[sea]\nrecord = \"/nonexistent/deck.csv\"\n";
    let c = TrialConfig::from_toml(text).unwrap();
    let e = run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap_err();
    assert!(format!("{e:#}").contains("sea"), "{e}");
    let text = "[sea.predictor]\norder = 0\n";
    let e = TrialConfig::from_toml(text).unwrap_err().to_string();
    assert!(e.contains("order"), "{e}");
}

#[test]
fn the_deck_stays_inside_its_heave_envelope_and_the_platform_takes_goals_down_to_it() {
    let c = at_sea(Strategy::Predictor, 0.3, 4);
    let (deck, pose, _) = deck_of(&c);
    let envelope = deck.heave_envelope_m(&pose);
    let rec = deck.sample(&pose, 0.05, 600.0).unwrap();
    let csv = rec.to_csv();
    let heave: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).unwrap().parse().unwrap())
        .collect();
    let n = heave.len() as f64;
    let mean = heave.iter().sum::<f64>() / n;
    let sd = (heave.iter().map(|h| (h - mean).powi(2)).sum::<f64>() / n).sqrt();
    let max = heave.iter().fold(0.0_f64, |m, h| m.max(h.abs()));
    // Six standard deviations (the sum of amplitudes is larger with 240 components).
    assert!(
        (envelope / (6.0 * sd) - 1.0).abs() < 0.1,
        "{envelope} vs 6 × {sd}"
    );
    assert!(max < envelope, "{max} ≥ {envelope}");
    // In a trial the multirotor's goal follows the deck below its nominal height; the
    // platform's inbox takes it: its floor is the deck's height less the heave envelope,
    // so no goal is rejected as below the deck.
    for seed in 1..4 {
        let mut c = at_sea(Strategy::Predictor, 0.3, seed);
        c.platform.carrier = dmpc::config::CarrierKind::Usv;
        let r = run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap();
        assert_eq!(r.messages_rejected, 0, "seed {seed}");
    }
}

/// `deck_record_of_trial` (`run --deck-csv`): the deck a moving vessel met, written as a
/// record and replayed in simulation (`[sea] record`, the trial `history_secs` into it,
/// the wave clock at zero), is the same deck at every sample, and its history rows are
/// the deck at rest before the trial as the learned maps see it.
#[test]
fn a_trial_s_deck_record_replays_the_same_deck() {
    let mut c = at_sea(Strategy::Predictor, 0.3, 4);
    c.platform.carrier = dmpc::config::CarrierKind::Usv;
    let map = MapChoice::Oracle;
    let mut trace = dmpc::sim::Trace::default();
    let first = run_trial(&c, &map, &mut trace).unwrap();
    let record = dmpc::sim::deck_record_of_trial(&c, &trace.samples)
        .unwrap()
        .unwrap();
    let sea = c.sea.clone().unwrap();
    let h = sea.history_secs;
    // 50 Hz of history, then every sample (the last one's repeated time once).
    let rows_before = (h * 50.0).round() as usize;
    assert!(
        record.len() == rows_before + trace.samples.len()
            || record.len() + 1 == rows_before + trace.samples.len(),
        "{} rows for {} samples",
        record.len(),
        trace.samples.len()
    );
    let [t0, t1] = record.span_secs();
    assert!(t0 == 0.0 && (t1 - h - first.sim_duration_secs).abs() < 1e-9);
    // The history: the deck at rest at the start, up to the trial's first instant.
    let (deck, pose, offset) = deck_of(&c);
    for t in [0.0, 12.34, h - 0.5] {
        let (a, b) = (record.motion_at(t), deck.motion(&pose, offset - h + t));
        assert!((a.heave_m - b.heave_m).abs() < 2e-3, "t = {t}: {a:?} {b:?}");
        assert!(
            (a.roll_rad - b.roll_rad).abs() < 2e-3,
            "t = {t}: {a:?} {b:?}"
        );
    }
    // The vessel turned during the trial, to the heading where its deck moves least (the
    // record is not the deck at rest).
    let last = trace.samples.last().unwrap();
    assert!(
        (last.platform[2] - c.platform.start[2]).abs() > 0.2,
        "{:?} from {:?}",
        last.platform,
        c.platform.start
    );

    let dir = std::env::temp_dir().join(format!("dmpc-deck-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("deck.csv");
    std::fs::write(&path, record.to_csv()).unwrap();
    let mut replay = c.clone();
    // A record is its own sea: of the sea state only the period the maps assume applies.
    let mut replay_sea = sea;
    replay_sea.state = dmpc::sea::SeaState {
        peak_period_secs: replay_sea.state.peak_period_secs,
        ..dmpc::sea::SeaState::default()
    };
    replay_sea.record = Some(path);
    replay_sea.record_start_secs = h;
    replay.sea = Some(replay_sea);
    replay.wave.random_phase = false;
    replay.wave.phase_offset_secs = 0.0;
    // The record ends where the first trial did: a replay may run no longer.
    replay.time_limit_secs = first.sim_duration_secs;
    let mut again = dmpc::sim::Trace::default();
    let second = run_trial(&replay, &map, &mut again).unwrap();
    let n = trace.samples.len().min(again.samples.len()) - 1;
    assert!(n > 100, "{n} samples in common");
    for (a, b) in trace.samples.iter().zip(&again.samples).take(n) {
        assert_eq!(a.t_secs, b.t_secs);
        assert!(
            (a.deck_heave_m - b.deck_heave_m).abs() < 1e-12,
            "{a:?} {b:?}"
        );
        for i in 0..2 {
            assert!((a.pad[i] - b.pad[i]).abs() < 1e-12, "{a:?} {b:?}");
        }
    }
    eprintln!(
        "sea trial {:?} at {:.3} s; its replay {:?} at {:.3} s",
        first.outcome, first.touchdown_time_secs, second.outcome, second.touchdown_time_secs
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// A deck record that does not cover the trial is refused before it starts, with the
/// numbers that would make it fit (a record that ran out held its last row: a still deck
/// nobody recorded); one that covers it exactly is played.
#[test]
fn a_record_that_would_run_out_is_refused_before_the_trial() {
    let dir = std::env::temp_dir().join(format!("dmpc-short-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("deck.csv");
    // 10 s of a 2 s roll at 50 Hz: 501 rows.
    let mut text = String::from("time_s,roll_deg,pitch_deg,heave_m\n");
    for k in 0..=500 {
        let t = f64::from(k) * 0.02;
        text.push_str(&format!(
            "{t},{},0,0\n",
            3.0 * (std::f64::consts::PI * t).sin()
        ));
    }
    std::fs::write(&path, &text).unwrap();
    let config = |strategy: Strategy, start: f64, limit: f64| {
        let mut c = TrialConfig::default();
        c.strategy = strategy;
        c.wave.random_phase = false;
        c.time_limit_secs = limit;
        c.sea = Some(SeaConfig {
            record: Some(path.clone()),
            record_start_secs: start,
            ..SeaConfig::default()
        });
        c
    };
    let err = |c: &TrialConfig| {
        let e = World::new(c, &TrialSeeds::of(c)).err().unwrap();
        format!("{:#}", anyhow_like(&e))
    };
    let name = path.display();
    assert_eq!(
        err(&config(Strategy::Proposed, 2.0, 30.0)),
        format!(
            "sea: sea.record {name}: the record is 10.000 s long (501 rows), but the trial plays it from 2.000 s (sea.record_start_secs 2 + the wave clock's offset 0.000 s) for time_limit_secs 30 s, to 32.000 s: it would hold its last row for the trial's last 22.000 s. Set time_limit_secs to at most 8.000, or give a longer record"
        )
    );
    assert_eq!(
        err(&config(Strategy::Proposed, 10.0, 1.0)),
        format!(
            "sea: sea.record {name}: the trial starts 10.000 s after its first row (sea.record_start_secs 10 + the wave clock's offset 0.000 s), at or after its end: the record is 10.000 s long (501 rows)"
        )
    );
    // The periodic GP learns from the 60 s before the trial (sea.history_secs).
    assert_eq!(
        err(&config(Strategy::GpMean, 2.0, 8.0)),
        format!(
            "sea: sea.record {name}: strategy gp-mean reads the 60.000 s of deck before the trial, but the trial starts 2.000 s after the record's first row (sea.record_start_secs 2 + the wave clock's offset 0.000 s): set sea.record_start_secs to at least 60.000"
        )
    );
    // Exactly covered: played.
    let c = config(Strategy::Proposed, 2.0, 8.0);
    assert!(World::new(&c, &TrialSeeds::of(&c)).is_ok());
    let _ = std::fs::remove_dir_all(dir);
}

/// The error and its sources, as `{:#}` of an anyhow error prints them.
fn anyhow_like(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut source = e.source();
    while let Some(inner) = source {
        s.push_str(&format!(": {inner}"));
        source = inner.source();
    }
    s
}
