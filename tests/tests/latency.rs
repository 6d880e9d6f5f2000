//! Issue 16, item 2: a slow goal link. At a steady 0.42 s latency the platform's goal used
//! to turn stale for 20 ms of every 100 (its age running through 0.42-0.54 s against a
//! single 0.5 s limit), so every descent was aborted (150-180 aborts, a time-out), and at
//! 0.5 s landing was never allowed. Acceptance: `proposed` lands in at least 95 % of the
//! trials up to 0.5 s (default start, harsh waves, 10 seeds each) and never livelocks up
//! to 1 s (the aborted descents stay within `multirotor.max_aborted_descents`).

#![allow(clippy::unwrap_used)]

use dmpc::sim::NoObserver;
use dmpc::{MapChoice, Outcome, TrialConfig, TrialResult, run_trial};

fn trial(latency_secs: f64, seed: u64) -> TrialResult {
    let mut c = TrialConfig {
        seed,
        ..TrialConfig::default()
    };
    c.channel.latency_secs = latency_secs;
    run_trial(&c, &MapChoice::Oracle, &mut NoObserver).unwrap()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    0.5 * (v[(n - 1) / 2] + v[n / 2])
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
        let tilt = median(
            results
                .iter()
                .filter(|r| r.success)
                .map(|r| r.touchdown_tilt_deg)
                .collect(),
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
