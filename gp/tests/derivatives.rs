//! Finite-difference checks of the GP's analytic derivatives for every kernel:
//! the log marginal likelihood in the log-hyperparameters (every prior mean), and the
//! posterior mean and latent variance in the inputs (gradient and Hessian).
#![deny(clippy::float_cmp)]
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns

use dmpc_gp::{
    BatchDerivatives, Dataset, GaussianProcess, GpError, Kernel, PriorMean, latin_hypercube,
    log_marginal_likelihood_at,
};

fn kernels() -> Vec<(&'static str, Kernel)> {
    vec![
        ("se", Kernel::se_ard(0.7, &[0.4, 0.9, 0.6])),
        ("matern32", Kernel::matern32_ard(1.3, &[0.5, 0.8, 1.1])),
        ("matern52", Kernel::matern52_ard(0.9, &[0.6, 0.7, 0.5])),
        (
            "periodic_se",
            Kernel::periodic_se(0.5, 0.8, 2.0, 2, &[0.5, 0.7], &[0, 1]),
        ),
        (
            "sum_se_matern32",
            Kernel::se_ard(0.5, &[0.4, 0.9, 0.6])
                + Kernel::Constant { value: 0.2 }
                    * Kernel::Matern32 {
                        length_scales: vec![0.7, 0.3],
                        dims: Some(vec![2, 0]),
                    },
        ),
        (
            "product_of_sums",
            (Kernel::Constant { value: 0.3 }
                + Kernel::Periodic {
                    length_scale: 1.1,
                    period: 1.3,
                    dim: 1,
                })
                * Kernel::Matern52 {
                    length_scales: vec![0.9, 0.4],
                    dims: Some(vec![0, 2]),
                },
        ),
    ]
}

fn data(n: usize) -> Dataset {
    let x = latin_hypercube(n, &[-0.5, -0.5, 0.0], &[0.5, 0.5, 2.0], 11).unwrap();
    let y: Vec<f64> = x
        .chunks_exact(3)
        .map(|a| (3.0 * a[0]).sin() + a[1] * a[2] + 0.3)
        .collect();
    Dataset::from_flat(3, x, y).unwrap()
}

#[test]
fn lml_gradient_matches_finite_differences() {
    let data = data(25);
    let jitter = dmpc_gp::JitterSettings::default();
    let h = 1e-6;
    for (name, kernel) in kernels() {
        for prior in [
            PriorMean::Zero,
            PriorMean::DataMean,
            PriorMean::Constant { value: 0.1 },
            PriorMean::FittedConstant,
        ] {
            let noise = 0.01;
            let (lml, grad) =
                log_marginal_likelihood_at(&kernel, noise, prior, &data, &jitter).unwrap();
            let mut theta = kernel.hyperparameters();
            theta.push(noise);
            for i in 0..theta.len() {
                let eval = |dl: f64| {
                    let mut t = theta.clone();
                    t[i] *= dl.exp();
                    let mut k = kernel.clone();
                    k.set_hyperparameters(&t[..t.len() - 1]).unwrap();
                    log_marginal_likelihood_at(&k, t[t.len() - 1], prior, &data, &jitter)
                        .unwrap()
                        .0
                };
                let fd = (eval(h) - eval(-h)) / (2.0 * h);
                assert!(
                    (grad[i] - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                    "{name} {prior:?}: dlml/dlog theta[{i}] = {} vs fd {fd} (lml {lml})",
                    grad[i]
                );
            }
        }
    }
}

#[test]
fn fitted_constant_mean_maximises_the_likelihood_over_the_mean() {
    let data = data(25);
    let jitter = dmpc_gp::JitterSettings::default();
    let kernel = Kernel::se_ard(0.7, &[0.4, 0.9, 0.6]);
    let gp = GaussianProcess::builder(kernel.clone(), data.clone())
        .noise_variance(0.01)
        .prior_mean(PriorMean::FittedConstant)
        .build()
        .unwrap();
    let m = gp.prior_mean_value();
    let at = |c: f64| {
        log_marginal_likelihood_at(
            &kernel,
            0.01,
            PriorMean::Constant { value: c },
            &data,
            &jitter,
        )
        .unwrap()
        .0
    };
    assert!((at(m) - gp.log_marginal_likelihood()).abs() < 1e-10);
    assert!(at(m) > at(m + 1e-3) && at(m) > at(m - 1e-3));
}

#[test]
fn posterior_derivatives_match_finite_differences() {
    let data = data(30);
    let queries = [[0.13, -0.27, 0.61], [-0.41, 0.35, 1.77], [0.02, 0.01, 1.02]];
    let h = 1e-5;
    for (name, kernel) in kernels() {
        let gp = GaussianProcess::builder(kernel, data.clone())
            .noise_variance(1e-3)
            .build()
            .unwrap();
        for dims in [vec![0, 1, 2], vec![0, 1]] {
            let m = dims.len();
            let mut ws = gp.workspace(&dims).unwrap();
            let mut ws2 = gp.workspace(&dims).unwrap();
            for q in &queries {
                let p = gp.posterior_derivatives(q, &mut ws).unwrap();
                let md = {
                    let d = gp.mean_derivatives(q, &mut ws2).unwrap();
                    (d.value, d.gradient.to_vec(), d.hessian.to_vec())
                };
                assert!((md.0 - p.mean.value).abs() < 1e-13);
                for k in 0..m {
                    assert!((md.1[k] - p.mean.gradient[k]).abs() < 1e-12);
                }
                for k in 0..m * m {
                    assert!((md.2[k] - p.mean.hessian[k]).abs() < 1e-12);
                }
                let scale_mu = 1.0 + p.mean.value.abs();
                for (a, &ja) in dims.iter().enumerate() {
                    let mut qp = *q;
                    let mut qm = *q;
                    qp[ja] += h;
                    qm[ja] -= h;
                    let (mup, varp) = gp.mean_and_variance(&qp, &mut ws2).unwrap();
                    let (mum, varm) = gp.mean_and_variance(&qm, &mut ws2).unwrap();
                    let fd_mu = (mup - mum) / (2.0 * h);
                    let fd_var = (varp - varm) / (2.0 * h);
                    assert!(
                        (p.mean.gradient[a] - fd_mu).abs() < 1e-7 * scale_mu,
                        "{name} dims {dims:?}: dmu/da{ja} {} vs {fd_mu}",
                        p.mean.gradient[a]
                    );
                    assert!(
                        (p.variance.gradient[a] - fd_var).abs() < 1e-7,
                        "{name} dims {dims:?}: dvar/da{ja} {} vs {fd_var}",
                        p.variance.gradient[a]
                    );
                    // Hessian rows from differences of the analytic gradients.
                    let gp_plus = {
                        let d = gp.posterior_derivatives(&qp, &mut ws2).unwrap();
                        (d.mean.gradient.to_vec(), d.variance.gradient.to_vec())
                    };
                    let gp_minus = {
                        let d = gp.posterior_derivatives(&qm, &mut ws2).unwrap();
                        (d.mean.gradient.to_vec(), d.variance.gradient.to_vec())
                    };
                    for b in 0..m {
                        let fd_h_mu = (gp_plus.0[b] - gp_minus.0[b]) / (2.0 * h);
                        let fd_h_var = (gp_plus.1[b] - gp_minus.1[b]) / (2.0 * h);
                        let an_mu = p.mean.hessian[a * m + b];
                        let an_var = p.variance.hessian[a * m + b];
                        assert!(
                            (an_mu - fd_h_mu).abs() < 1e-6 * (1.0 + fd_h_mu.abs()),
                            "{name}: d2mu/da{a}da{b} {an_mu} vs {fd_h_mu}"
                        );
                        assert!(
                            (an_var - fd_h_var).abs() < 1e-6 * (1.0 + fd_h_var.abs()),
                            "{name}: d2var/da{a}da{b} {an_var} vs {fd_h_var}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn batch_derivatives_equal_single_queries() {
    let data = data(20);
    let gp = GaussianProcess::builder(Kernel::matern52_ard(0.9, &[0.6, 0.7, 0.5]), data)
        .noise_variance(1e-3)
        .build()
        .unwrap();
    let pts = [0.1, 0.2, 0.3, -0.3, 0.1, 1.5];
    let mut ws = gp.workspace(&[0, 1]).unwrap();
    let (mut mu, mut mg, mut mh) = (vec![0.0; 2], vec![0.0; 4], vec![0.0; 8]);
    let (mut va, mut vg, mut vh) = (vec![0.0; 2], vec![0.0; 4], vec![0.0; 8]);
    gp.posterior_derivatives_batch(
        &pts,
        &mut ws,
        BatchDerivatives {
            mean: &mut mu,
            mean_gradient: &mut mg,
            mean_hessian: &mut mh,
            variance: &mut va,
            variance_gradient: &mut vg,
            variance_hessian: &mut vh,
        },
    )
    .unwrap();
    for i in 0..2 {
        let p = gp
            .posterior_derivatives(&pts[i * 3..i * 3 + 3], &mut ws)
            .unwrap();
        assert!((p.mean.value - mu[i]).abs() < 1e-15);
        assert!((p.variance.value - va[i]).abs() < 1e-15);
        assert!((p.variance.hessian[3] - vh[i * 4 + 3]).abs() < 1e-15);
        assert!((p.mean.gradient[1] - mg[i * 2 + 1]).abs() < 1e-15);
    }
    // wrong output length is an error naming the slice
    let mut short = vec![0.0; 3];
    let e = gp
        .posterior_derivatives_batch(
            &pts,
            &mut ws,
            BatchDerivatives {
                mean: &mut mu,
                mean_gradient: &mut short,
                mean_hessian: &mut mh,
                variance: &mut va,
                variance_gradient: &mut vg,
                variance_hessian: &mut vh,
            },
        )
        .unwrap_err();
    assert!(e.to_string().contains("mean_gradient"), "{e}");
}

#[test]
fn bad_queries_are_errors_not_panics() {
    let gp = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0, 1.0, 1.0]), data(5))
        .build()
        .unwrap();
    let mut ws = gp.workspace(&[0]).unwrap();
    // A 2-long query of a 3-dimensional GP, and a NaN in the query.
    let e = gp.mean(&[0.0, 0.0], &mut ws).unwrap_err();
    assert!(
        matches!(&e, GpError::Dimension { field, expected: 3, got: 2 } if field == "query"),
        "{e:?}"
    );
    let e = gp.mean(&[0.0, f64::NAN, 0.0], &mut ws).unwrap_err();
    assert!(
        matches!(&e, GpError::NonFinite { field, value } if field == "query[1]" && value.is_nan()),
        "{e:?}"
    );
    // Derivative dimensions out of range (3 of 0..3) or repeated.
    for (dims, field) in [(&[3][..], "dims[0]"), (&[1, 1][..], "dims[1]")] {
        let e = gp.workspace(dims).unwrap_err();
        assert!(
            matches!(&e, GpError::Invalid { field: f, reason } if f == field && reason.contains("out of range or repeated")),
            "{dims:?}: {e:?}"
        );
    }
    // Four numbers are no whole number of 3-dimensional points; two points into one mean.
    let mut out = vec![0.0; 1];
    let e = gp
        .predict_batch(&[0.0; 4], &mut out, None, &mut ws)
        .unwrap_err();
    assert!(
        matches!(&e, GpError::Dimension { field, got: 4, .. } if field == "points"),
        "{e:?}"
    );
    let e = gp
        .predict_batch(&[0.0; 6], &mut out, None, &mut ws)
        .unwrap_err();
    assert!(
        matches!(&e, GpError::Dimension { field, expected: 2, got: 1 } if field == "means"),
        "{e:?}"
    );
}

#[test]
fn with_no_derivative_dimensions_the_posterior_is_the_mean_and_variance() {
    // workspace(&[]) asks for μ and σ² alone (it panicked in the radial kernels' Hessian
    // loop, chunks of length 0): every kernel, against mean_and_variance.
    for (name, kernel) in kernels() {
        let gp = GaussianProcess::builder(kernel, data(12))
            .noise_variance(1e-3)
            .build()
            .unwrap();
        let q = [0.3, -0.2, 0.45];
        let mut none = gp.workspace(&[]).unwrap();
        let p = gp.posterior_derivatives(&q, &mut none).unwrap();
        assert!(
            p.mean.gradient.is_empty() && p.mean.hessian.is_empty(),
            "{name}"
        );
        assert!(
            p.variance.gradient.is_empty() && p.variance.hessian.is_empty(),
            "{name}"
        );
        let (mean, variance) = (p.mean.value, p.variance.value);
        let (mu, var) = gp.mean_and_variance(&q, &mut none).unwrap();
        assert!((mean - mu).abs() < 1e-12, "{name}: {mean} vs {mu}");
        assert!(
            (variance - var).abs() < 1e-12,
            "{name}: {variance} vs {var}"
        );
        assert!(variance > 0.0, "{name}");
    }
}

#[test]
fn a_workspace_can_be_shared_between_gps() {
    // A workspace made for a shallow kernel, used with a deeper one and more points.
    let small = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0, 1.0, 1.0]), data(5))
        .build()
        .unwrap();
    let big = GaussianProcess::builder(kernels().pop().unwrap().1, data(30))
        .build()
        .unwrap();
    let mut ws = small.workspace(&[0, 2]).unwrap();
    let mut own = big.workspace(&[0, 2]).unwrap();
    let q = [0.1, 0.2, 0.3];
    let a = big
        .posterior_derivatives(&q, &mut ws)
        .unwrap()
        .variance
        .hessian[1];
    let b = big
        .posterior_derivatives(&q, &mut own)
        .unwrap()
        .variance
        .hessian[1];
    assert!((a - b).abs() < 1e-15);
}

#[test]
fn high_dimensional_inputs_use_the_generic_paths_consistently() {
    // 5-D inputs: beyond the monomorphised fast path.
    let x = latin_hypercube(20, &[0.0; 5], &[1.0; 5], 4).unwrap();
    let y = x
        .chunks_exact(5)
        .map(|a| a.iter().sum::<f64>().sin())
        .collect();
    let gp = GaussianProcess::builder(
        Kernel::matern52_ard(0.8, &[0.5, 0.6, 0.7, 0.8, 0.9]),
        Dataset::from_flat(5, x, y).unwrap(),
    )
    .noise_variance(1e-3)
    .build()
    .unwrap();
    let q = [0.2, 0.4, 0.6, 0.1, 0.9];
    let mut w1 = gp.workspace(&[4, 0, 2]).unwrap();
    let mut w2 = gp.workspace(&[4, 0, 2]).unwrap();
    let a = gp.mean_derivatives(&q, &mut w1).unwrap();
    let b = gp.posterior_derivatives(&q, &mut w2).unwrap();
    assert!((a.value - b.mean.value).abs() < 1e-13);
    let mut w3 = gp.workspace(&[]).unwrap();
    assert!((a.value - gp.mean_and_variance(&q, &mut w3).unwrap().0).abs() < 1e-13);
    assert!((a.value - gp.mean(&q, &mut w3).unwrap()).abs() < 1e-13);
    for (u, v) in a.gradient.iter().zip(b.mean.gradient) {
        assert!((u - v).abs() < 1e-12);
    }
    for (u, v) in a.hessian.iter().zip(b.mean.hessian) {
        assert!((u - v).abs() < 1e-12);
    }
}
