//! Trials at sea (issue 21): the deck heaves, rolls and pitches with the Otter in a
//! JONSWAP sea; every strategy runs, and the touchdown is on the moving deck.

use dmpc::sea::SeaConfig;
use dmpc::sim::NoObserver;
use dmpc::{MapChoice, Strategy, TrialConfig, run_trial};

fn at_sea(strategy: Strategy, hs: f64, seed: u64) -> TrialConfig {
    let mut c = TrialConfig::default();
    c.strategy = strategy;
    c.seed = seed;
    let mut sea = SeaConfig::default();
    sea.state.significant_height_m = hs;
    sea.state.peak_period_secs = 2.0;
    sea.state.direction_rad = 2.4;
    c.sea = Some(sea);
    if std::env::var("GATE_MAX").is_ok() {
        c.multirotor.gate.statistic = dmpc::config::GateStatistic::Max;
    }
    if std::env::var("GATE_CAP").is_ok() {
        c.multirotor.gate.cap_at_holding = true;
    }
    c
}

#[test]
fn explore() {
    for hs in [0.1, 0.2, 0.3] {
        let c = at_sea(Strategy::Proposed, hs, 0);
        let deck = dmpc::sea::Deck::build(c.sea.as_ref().unwrap(), 1).unwrap();
        let pose = dmpc::sea::VesselPose::default();
        println!(
            "hs {hs}: rms tilt {:.2} deg, rms heave rate {:.3} m/s",
            deck.mean_tilt_sq(&pose).sqrt().to_degrees(),
            deck.mean_heave_rate_sq(&pose).sqrt()
        );
        for s in [
            Strategy::Cooperative,
            Strategy::Proposed,
            Strategy::GpMean,
            Strategy::Predictor,
        ] {
            for seed in 0..6 {
                let t = std::time::Instant::now();
                let r =
                    run_trial(&at_sea(s, hs, seed), &MapChoice::Oracle, &mut NoObserver).unwrap();
                println!(
                    "hs {hs} {:12} seed {seed}: {:?} tilt {:.1} speed {:.2} t {:.2} allowed {:.2} aborts {} ({:.0} ms)",
                    s.name(),
                    r.outcome,
                    r.touchdown_tilt_deg,
                    r.touchdown_speed_m_s,
                    r.touchdown_time_secs,
                    r.landing_allowed_secs,
                    r.aborts,
                    t.elapsed().as_secs_f64() * 1e3
                );
            }
        }
    }
}

#[test]
fn debug_oracle() {
    use dmpc::sim::{Trace, TrialSeeds};
    let mut c = at_sea(Strategy::Proposed, 0.3, 0);
    c.multirotor.gate.statistic = dmpc::config::GateStatistic::Max;
    let mut tr = Trace::default();
    let r = run_trial(&c, &MapChoice::Oracle, &mut tr).unwrap();
    let seeds = TrialSeeds::of(&c);
    let deck = dmpc::sea::Deck::build(c.sea.as_ref().unwrap(), seeds.sea).unwrap();
    println!(
        "{:?} t {} speed {}",
        r.outcome, r.touchdown_time_secs, r.touchdown_speed_m_s
    );
    for s in tr
        .samples
        .iter()
        .rev()
        .take(40)
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
    {
        let pose = dmpc::sea::VesselPose {
            position_m: [s.platform[0], s.platform[1]],
            heading_rad: s.platform[2],
            velocity_m_s: [0.0, 0.0],
        };
        let m = deck.motion(&pose, s.t_secs + seeds.wave_offset_secs);
        println!(
            "t {:.3} h {:.3} vz {:.3} deck ż {:.3} tilt {:.2} phase {:?} goal z {:.3}",
            s.t_secs,
            s.height_above_deck_m,
            s.multirotor[5],
            m.heave_rate_m_s,
            s.tilt_deg,
            s.phase,
            s.multirotor_goal[2]
        );
    }
}
