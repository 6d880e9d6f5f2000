//! The JSON model file: round trip and validation errors that name the field.
#![deny(clippy::float_cmp)]
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns

use dmpc_gp::{
    Dataset, GaussianProcess, GpError, InputPeriod, Kernel, ModelFile, PriorMean, latin_hypercube,
};

fn gp() -> GaussianProcess {
    let x = latin_hypercube(30, &[-0.5, -0.5, 0.0], &[0.5, 0.5, 2.0], 5).unwrap();
    let y: Vec<f64> = x
        .chunks_exact(3)
        .map(|a| (a[0] + a[2]).sin().powi(2))
        .collect();
    GaussianProcess::builder(
        Kernel::se_ard(0.3, &[0.4, 0.8, 0.5]) + Kernel::matern32_ard(0.01, &[1.0, 1.0, 1.0]),
        Dataset::from_flat(3, x, y).unwrap(),
    )
    .noise_variance(1e-4)
    .prior_mean(PriorMean::FittedConstant)
    .input_period(Some(InputPeriod {
        dim: 2,
        period: 2.0,
    }))
    .build()
    .unwrap()
}

fn json_of(gp: &GaussianProcess) -> serde_json::Value {
    serde_json::from_str(&ModelFile::from_gp(gp).to_json().unwrap()).unwrap()
}

fn load(v: &serde_json::Value) -> dmpc_gp::Result<GaussianProcess> {
    ModelFile::from_json(&v.to_string())?.into_gp()
}

#[test]
fn save_and_load_round_trip() {
    let gp = gp();
    let path = std::env::temp_dir().join(format!("dmpc-gp-model-{}.json", std::process::id()));
    gp.save_json(&path).unwrap();
    let back = GaussianProcess::load_json(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert_eq!(back.kernel(), gp.kernel());
    assert_eq!(back.prior_mean(), gp.prior_mean());
    assert_eq!(back.input_period(), gp.input_period());
    assert!((back.log_marginal_likelihood() - gp.log_marginal_likelihood()).abs() < 1e-12);
    assert!((back.prior_mean_value() - gp.prior_mean_value()).abs() < 1e-14);
    let mut w1 = gp.workspace(&[0, 1]).unwrap();
    let mut w2 = back.workspace(&[0, 1]).unwrap();
    for q in [[0.1, 0.2, 0.3], [-0.4, 0.1, 5.7]] {
        let (a, b) = (
            gp.mean_and_variance(&q, &mut w1).unwrap(),
            back.mean_and_variance(&q, &mut w2).unwrap(),
        );
        assert!((a.0 - b.0).abs() < 1e-14 && (a.1 - b.1).abs() < 1e-14);
    }
    // The file names the kernel parts and the data.
    let v = json_of(&gp);
    assert_eq!(v["version"], 1);
    assert_eq!(v["kernel"]["type"], "sum");
    assert_eq!(v["prior_mean"]["type"], "fitted_constant");
    assert_eq!(v["input_period"]["period"], 2.0);
    assert_eq!(v["inputs"].as_array().unwrap().len(), 30);
}

fn expect_err(v: &serde_json::Value, needle: &str) {
    match load(v) {
        Ok(_) => panic!("expected an error mentioning {needle}"),
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.contains(needle),
                "error `{msg}` does not mention `{needle}`"
            );
        }
    }
}

#[test]
fn loading_names_the_bad_field() {
    let good = json_of(&gp());

    let mut v = good.clone();
    v["kernel"]["terms"][0]["factors"][1]["length_scales"][1] = (-0.5).into();
    expect_err(&v, "kernel.terms[0].factors[1].length_scales[1]");

    let mut v = good.clone();
    v["kernel"]["terms"][1]["factors"][0]["value"] = 0.0.into();
    expect_err(&v, "kernel.terms[1].factors[0].value");

    let mut v = good.clone();
    v["kernel"]["terms"][0]["factors"][1]["length_scales"] = serde_json::json!([1.0, 1.0]);
    expect_err(&v, "kernel.terms[0].factors[1].length_scales");

    let mut v = good.clone();
    v["noise_variance"] = (-1e-3).into();
    expect_err(&v, "noise_variance");

    let mut v = good.clone();
    v["inputs"][4] = serde_json::json!([0.1, 0.2]);
    expect_err(&v, "inputs[4]");

    let mut v = good.clone();
    v["targets"].as_array_mut().unwrap().pop();
    expect_err(&v, "targets");

    let mut v = good.clone();
    v["input_period"]["dim"] = 3.into();
    expect_err(&v, "input_period.dim");

    let mut v = good.clone();
    v["input_period"]["period"] = 0.0.into();
    expect_err(&v, "input_period.period");

    let mut v = good.clone();
    v["version"] = 2.into();
    expect_err(&v, "version");

    let mut v = good.clone();
    v["inputs"] = serde_json::json!([]);
    v["targets"] = serde_json::json!([]);
    assert!(matches!(load(&v), Err(GpError::EmptyData)));

    // Not representable as a finite f64: a JSON error, not a panic.
    let text =
        good.to_string()
            .replacen("\"noise_variance\":0.0001", "\"noise_variance\":1e999", 1);
    assert!(matches!(ModelFile::from_json(&text), Err(GpError::Json(_))));
    let mut v = good.clone();
    v["targets"][3] = serde_json::Value::Null;
    expect_err(&v, "null");

    // Unknown fields are rejected.
    let mut v = good;
    v["mystery"] = 1.into();
    expect_err(&v, "mystery");
}
