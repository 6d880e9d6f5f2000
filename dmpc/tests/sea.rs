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
    c.sea = Some(sea);
    c
}

#[test]
fn explore() {
    for hs in [0.15, 0.3, 0.6] {
        for s in [Strategy::Cooperative, Strategy::Proposed, Strategy::GpMean, Strategy::Predictor] {
            for seed in 0..3 {
                let t = std::time::Instant::now();
                let r = run_trial(&at_sea(s, hs, seed), &MapChoice::Oracle, &mut NoObserver).unwrap();
                println!(
                    "hs {hs} {:12} seed {seed}: {:?} tilt {:.1} speed {:.2} t {:.2} allowed {:.2} aborts {} ({:.0} ms)",
                    s.name(), r.outcome, r.touchdown_tilt_deg, r.touchdown_speed_m_s, r.touchdown_time_secs, r.landing_allowed_secs, r.aborts, t.elapsed().as_secs_f64()*1e3
                );
            }
        }
    }
}
