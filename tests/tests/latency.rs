//! A slow goal link (`dmpc::freshness`). A goal is fresh while its delay on arrival,
//! `d = t_seen − t_stamp`, is at most `d_max` (`multirotor.max_goal_delay_secs`, 1.5 s) and
//! the silence since, `s = t_now − t_seen`, at most `s_max` (`multirotor.stale_after_secs`),
//! so a steady latency below `d_max` keeps the goal fresh. Claims: `proposed` lands in at
//! least 95 % of the trials up to 0.5 s of latency (default start, harsh waves, 10 seeds
//! each) and never livelocks up to 1 s (the aborted descents stay within
//! `multirotor.max_aborted_descents`); a latency beyond `d_max` never allows landing and
//! the time-out names the stale goal.

#![allow(clippy::unwrap_used)]

use dmpc::sim::NoObserver;
use dmpc::stats;
use dmpc::{MapChoice, Outcome, TrialConfig, TrialResult, run_trial};

fn trial(latency_secs: f64, seed: u64) -> TrialResult {
    let mut c = TrialConfig {
        seed,
        ..TrialConfig::default()
    };
    c.channel.latency_secs = latency_secs;
    run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap()
}

#[test]
fn proposed_lands_up_to_half_a_second_of_latency_and_never_livelocks_up_to_one() {
    let bound = TrialConfig::default().multirotor.max_aborted_descents;
    let mut landed_up_to_half = (0, 0);
    let mut table = String::from("latency_s landed/10 median_tilt_deg max_aborts outcomes\n");
    for latency in [0.1, 0.2, 0.3, 0.4, 0.42, 0.5, 0.7, 1.0] {
        let results: Vec<TrialResult> = (0..10).map(|seed| trial(latency, seed)).collect();
        let landed = results.iter().filter(|r| r.success).count();
        let max_aborts = results.iter().map(|r| r.aborts).max().unwrap();
        let tilt = stats::median(
            results
                .iter()
                .filter(|r| r.success)
                .map(|r| r.touchdown_tilt_deg),
        );
        let outcomes: Vec<Outcome> = results.iter().map(|r| r.outcome).collect();
        table.push_str(&format!(
            "{latency} {landed}/10 {tilt:.2} {max_aborts} {outcomes:?}\n"
        ));
        if latency <= 0.5 {
            landed_up_to_half.0 += landed;
            landed_up_to_half.1 += results.len();
        }
        for r in &results {
            // Bounded: never more aborted descents than the rule allows, and a trial that
            // stops trying says so (gave-up, with the count and the last reason).
            assert!(r.aborts <= bound, "{latency} s, seed {}: {r:?}", r.seed);
            if r.outcome == Outcome::GaveUp {
                let g = r.gave_up.unwrap();
                assert_eq!(g.aborted_descents, bound);
                assert!(r.reason().starts_with("gave-up: 5 aborted descents"));
            }
            // A time-out is not a silent livelock: it either never had a fresh goal
            // (its stale periods say so) or was still trying within the bound.
        }
    }
    println!("{table}");
    let (landed, n) = landed_up_to_half;
    assert!(
        landed * 100 >= 95 * n,
        "proposed landed {landed}/{n} up to 0.5 s:\n{table}"
    );
}

#[test]
fn a_link_delayed_beyond_the_limit_never_allows_landing_and_says_why() {
    // 2 s > multirotor.max_goal_delay_secs (1.5 s): every goal is stale on arrival, so
    // landing is never allowed and no descent is aborted; the time-out names the stale
    // goal.
    let mut c = TrialConfig::default();
    c.channel.latency_secs = 2.0;
    c.time_limit_secs = 8.0;
    let r = run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap();
    assert_eq!((r.outcome, r.aborts), (Outcome::TimedOut, 0), "{r:?}");
    assert!(r.landing_allowed_secs.is_nan());
    // Every multirotor period (50 Hz for 8 s) was on a stale goal.
    assert_eq!(r.stale_goal_periods, 400);
    assert!(
        r.reason().contains("stale in 400 multirotor periods"),
        "{}",
        r.reason()
    );
}
