//! Criterion benchmarks of the GP crate against its targets:
//! fit at 50 and 500 points; mean with gradient and Hessian at 50 points (≤ 2 µs);
//! mean and variance with derivatives; the online window update at N_d = 200 (≤ 100 µs).
#![allow(clippy::unwrap_used)] // benchmark set-up
#![allow(missing_docs)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use dmpc_gp::{
    Dataset, FitSettings, GaussianProcess, InputPeriod, Kernel, OnlineGp, PriorMean, fit,
    latin_hypercube,
};

/// The harsh wave map f_w = θ² in rad² (MODEL.md §3).
fn f_w(qx: f64, t: f64) -> f64 {
    (8.0 * (qx + 3.5) * (std::f64::consts::PI * (5.0 + t + qx)).sin())
        .to_radians()
        .powi(2)
}

fn data(n: usize, seed: u64) -> Dataset {
    let x = latin_hypercube(n, &[-0.5, -0.5, 0.0], &[0.5, 0.5, 2.0], seed).unwrap();
    let y = x.chunks_exact(3).map(|a| f_w(a[0], a[2])).collect();
    Dataset::from_flat(3, x, y).unwrap()
}

fn builder(n: usize) -> dmpc_gp::GpBuilder {
    GaussianProcess::builder(Kernel::se_ard(0.02, &[0.3, 0.3, 0.3]), data(n, 1))
        .noise_variance(1e-4)
        .prior_mean(PriorMean::DataMean)
        .input_period(Some(InputPeriod {
            dim: 2,
            period: 2.0,
        }))
}

fn fitted(n: usize) -> GaussianProcess {
    fit(
        builder(n),
        &FitSettings {
            restarts: 2,
            ..FitSettings::default()
        },
    )
    .unwrap()
    .gp
}

fn bench_fit(c: &mut Criterion) {
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(5));
    let settings = FitSettings {
        restarts: 2,
        ..FitSettings::default()
    };
    for n in [50, 500] {
        g.bench_function(format!("se_ard_{n}_points_3_starts"), |b| {
            b.iter(|| fit(black_box(builder(n)), &settings).unwrap())
        });
    }
    for n in [50, 500] {
        let gp = builder(n).build().unwrap();
        g.bench_function(format!("lml_gradient_{n}_points"), |b| {
            b.iter(|| black_box(&gp).log_marginal_likelihood_gradient().unwrap())
        });
    }
    g.finish();
}

fn bench_predict(c: &mut Criterion) {
    let gp = fitted(50);
    let mut g = c.benchmark_group("predict_50_points");
    g.measurement_time(Duration::from_secs(2));
    g.warm_up_time(Duration::from_millis(500));
    let q = [0.12, -0.31, 1.37];
    let mut ws0 = gp.workspace(&[]).unwrap();
    g.bench_function("mean", |b| {
        b.iter(|| gp.mean(black_box(&q), &mut ws0).unwrap())
    });
    g.bench_function("mean_variance", |b| {
        b.iter(|| gp.mean_and_variance(black_box(&q), &mut ws0).unwrap())
    });
    for (label, dims) in [("q", vec![0, 1]), ("all", vec![0, 1, 2])] {
        let mut ws = gp.workspace(&dims).unwrap();
        g.bench_function(format!("mean_grad_hess_{label}"), |b| {
            b.iter(|| {
                let d = gp.mean_derivatives(black_box(&q), &mut ws).unwrap();
                d.value + d.hessian[0]
            })
        });
        g.bench_function(format!("mean_variance_grad_hess_{label}"), |b| {
            b.iter(|| {
                let d = gp.posterior_derivatives(black_box(&q), &mut ws).unwrap();
                d.mean.value + d.variance.hessian[0]
            })
        });
    }
    g.finish();
}

fn bench_online(c: &mut Criterion) {
    let window = 200;
    let base = builder(window).build().unwrap();
    let mut online = OnlineGp::new(base, window).unwrap();
    let stream = latin_hypercube(4096, &[-0.5, -0.5, 0.0], &[0.5, 0.5, 2.0], 9).unwrap();
    let mut i = 0;
    let mut g = c.benchmark_group("online");
    g.measurement_time(Duration::from_secs(3));
    g.bench_function("window_update_nd_200", |b| {
        b.iter(|| {
            let x = &stream[(i % 4096) * 3..(i % 4096) * 3 + 3];
            i += 1;
            online.push(black_box(x), f_w(x[0], x[2])).unwrap();
        })
    });
    g.finish();
    assert_eq!(online.refactorisations(), 0);
}

criterion_group!(benches, bench_predict, bench_online, bench_fit);
criterion_main!(benches);
