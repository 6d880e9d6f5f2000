//! The sliding-window online GP agrees with a GP built from scratch on the same window.
#![deny(clippy::float_cmp)]
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns

use dmpc_gp::{Dataset, GaussianProcess, GpError, InputPeriod, Kernel, OnlineGp, PriorMean};

fn stream(i: usize) -> ([f64; 3], f64) {
    // A platform driving a loop and sampling every 0.1 s.
    let t = 0.1 * i as f64;
    let x = [0.4 * (0.3 * t).cos(), 0.4 * (0.2 * t).sin(), t];
    let y = (x[0] + 3.5).powi(2) * (std::f64::consts::PI * (5.0 + t + x[0])).sin().powi(2) * 0.02;
    (x, y)
}

fn fresh(
    kernel: &Kernel,
    prior: PriorMean,
    period: Option<InputPeriod>,
    range: std::ops::Range<usize>,
) -> GaussianProcess {
    let (xs, ys): (Vec<Vec<f64>>, Vec<f64>) = range
        .map(|i| {
            let (x, y) = stream(i);
            (x.to_vec(), y)
        })
        .unzip();
    GaussianProcess::builder(kernel.clone(), Dataset::new(&xs, &ys).unwrap())
        .noise_variance(1e-3)
        .prior_mean(prior)
        .input_period(period)
        .build()
        .unwrap()
}

#[test]
fn window_matches_refactored_gp() {
    let window = 40;
    let cases = [
        (
            Kernel::se_ard(0.1, &[0.3, 0.3, 0.4]),
            PriorMean::DataMean,
            Some(InputPeriod {
                dim: 2,
                period: 2.0,
            }),
        ),
        (
            Kernel::periodic_se(0.1, 1.0, 2.0, 2, &[0.3, 0.3], &[0, 1]),
            PriorMean::FittedConstant,
            None,
        ),
        (
            Kernel::matern52_ard(0.1, &[0.3, 0.3, 0.4]),
            PriorMean::Zero,
            None,
        ),
    ];
    for (kernel, prior, period) in cases {
        let mut online = OnlineGp::new(fresh(&kernel, prior, period, 0..25), window).unwrap();
        for i in 25..160 {
            let (x, y) = stream(i);
            online.push(&x, y).unwrap();
            let lo = (i + 1).saturating_sub(window);
            if i % 9 == 0 || i == 159 {
                let reference = fresh(&kernel, prior, period, lo..i + 1);
                let gp = online.gp();
                assert_eq!(gp.len(), reference.len());
                assert!(
                    (gp.log_marginal_likelihood() - reference.log_marginal_likelihood()).abs()
                        < 1e-8 * reference.log_marginal_likelihood().abs().max(1.0),
                    "{kernel:?} at {i}"
                );
                let mut w1 = gp.workspace(&[0, 1]).unwrap();
                let mut w2 = reference.workspace(&[0, 1]).unwrap();
                for q in [[0.1, -0.2, 0.1 * i as f64], [0.3, 0.3, 1.0]] {
                    let a = gp.posterior_derivatives(&q, &mut w1).unwrap();
                    let b = reference.posterior_derivatives(&q, &mut w2).unwrap();
                    assert!((a.mean.value - b.mean.value).abs() < 1e-9, "{i}");
                    assert!((a.variance.value - b.variance.value).abs() < 1e-9, "{i}");
                    assert!(
                        (a.mean.gradient[0] - b.mean.gradient[0]).abs() < 1e-8,
                        "{i}"
                    );
                }
            }
        }
        assert_eq!(online.refactorisations(), 0);
        assert_eq!(online.gp().len(), window);
    }
}

#[test]
fn repeated_input_without_noise_falls_back_to_refactorisation() {
    let data = Dataset::new(&[vec![0.0], vec![0.5]], &[0.0, 0.5]).unwrap();
    let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0]), data)
        .noise_variance(1e-300)
        .build()
        .unwrap();
    let mut online = OnlineGp::new(gp, 5).unwrap();
    online.push(&[0.5], 0.5).unwrap();
    assert_eq!(online.refactorisations(), 1);
    assert!(online.gp().jitter() > 0.0);
    // Bad samples are refused naming the input or the target, and leave the window alone.
    let before = online.gp().len();
    let e = online.push(&[f64::NAN], 0.0).unwrap_err();
    assert!(
        matches!(&e, GpError::NonFinite { field, value } if field == "x[0]" && value.is_nan()),
        "{e:?}"
    );
    let e = online.push(&[0.1, 0.2], 0.0).unwrap_err();
    assert!(
        matches!(&e, GpError::Dimension { field, expected: 1, got: 2 } if field == "x"),
        "{e:?}"
    );
    let e = online.push(&[0.1], f64::INFINITY).unwrap_err();
    assert!(
        matches!(&e, GpError::NonFinite { field, value } if field.starts_with('y') && *value == f64::INFINITY),
        "{e:?}"
    );
    assert_eq!(online.gp().len(), before);
    let e = OnlineGp::new(online.into_gp(), 0).unwrap_err();
    assert!(
        matches!(&e, GpError::Invalid { field, reason } if field == "window" && reason.contains("at least 1")),
        "{e:?}"
    );
}
