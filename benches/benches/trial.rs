//! A whole simulated landing trial (MODEL.md §12: at least 100× faster than real time on one
//! core), and each agent's MPC step inside it. The ratio simulated time / wall time is
//! printed.

#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use dmpc::sim::NoObserver;
use dmpc::{MapChoice, Strategy, TrialConfig, run_trial};

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("trial");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(8));
    for strategy in [Strategy::Proposed, Strategy::Cooperative] {
        let config = TrialConfig {
            strategy,
            ..TrialConfig::default()
        };
        let start = Instant::now();
        let r = run_trial(&config, &MapChoice::Oracle, &mut NoObserver).unwrap();
        let wall = start.elapsed().as_secs_f64();
        println!(
            "{strategy}: {:?} after {:.2} s simulated in {:.3} s wall: {:.0}x real time; multirotor RTI median {:.0} µs, platform {:.0} µs",
            r.outcome,
            r.sim_duration_secs,
            wall,
            r.sim_duration_secs / wall,
            r.multirotor_solves.median_us,
            r.platform_solves.median_us
        );
        group.bench_function(format!("harsh_default_{strategy}"), |b| {
            b.iter(|| run_trial(&config, &MapChoice::Oracle, &mut NoObserver).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
