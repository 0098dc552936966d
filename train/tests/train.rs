//! Training machinery: the Adam rule against its closed form, the initial distributions, exact
//! resume from a checkpoint, and the NaN/Inf fault stop. Small synthetic data on flex.
use qcreep_data::datasets::Dataset;
use qcreep_params::rng::SplitMix64;
use qcreep_params::state::{HostArray, StateDict};
use qcreep_train::{Adam, Init, ParamDtype, Protocol, TrainConfig, Trainer, init_params, read_checkpoint};
use qcreep_backends::{DeviceName, Precision};
use qcreep_train::TrainError;

/// A learnable synthetic set: class k images are noise plus a bright k-th row band.
fn synthetic(n: usize, c: usize, seed: u64) -> Dataset {
    let mut r = SplitMix64(seed);
    let mut images = Vec::with_capacity(n * c * 1024);
    let mut labels = Vec::with_capacity(n);
    for i in 0..n {
        let k = i % 10;
        labels.push(k as u8);
        for _ in 0..c {
            for row in 0..32 {
                for _ in 0..32 {
                    let band = row / 3 == k;
                    images.push(if band { 0.8 } else { -0.8 } + 0.2 * r.normal() as f32);
                }
            }
        }
    }
    Dataset { n, c, images, labels, sources: vec![] }
}

fn tmpdir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("qcreep-train-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn config(level: u8) -> TrainConfig {
    let mut c = TrainConfig::new("synthetic", level, Protocol::Torch);
    c.batch = 16;
    c.epochs = 3;
    c.lr = 5e-3;
    c
}

#[test]
fn adam_matches_its_closed_form() {
    // One scalar parameter, gradients 0.5, −1.0, 2.0: m, v and the update by hand.
    let cfg = config(0);
    let mut p: StateDict = [("w".to_string(), HostArray::real(vec![1], vec![1.0]))].into();
    let mut adam = Adam::new(&p);
    let (b1, b2, lr, eps) = (0.9f64, 0.999f64, cfg.lr, 1e-8);
    let (mut m, mut v, mut want) = (0.0, 0.0, 1.0);
    for (t, g) in [0.5, -1.0, 2.0].into_iter().enumerate() {
        let t = t as i32 + 1;
        m = b1 * m + (1.0 - b1) * g;
        v = b2 * v + (1.0 - b2) * g * g;
        want -= lr * (m / (1.0 - b1.powi(t))) / ((v / (1.0 - b2.powi(t))).sqrt() + eps);
        let grads: StateDict = [("w".to_string(), HostArray::real(vec![1], vec![g]))].into();
        adam.step(&mut p, &grads, &cfg, Precision::F64);
        let got = p["w"].re[0];
        assert!((got - want).abs() <= 1e-15, "step {t}: |p − closed form| = {:.2e}", (got - want).abs());
    }
    // The first step of Adam is −lr·g/(|g| + ε) per coordinate (bias corrections cancel): ≈ ±lr.
    let mut q: StateDict = [("w".to_string(), HostArray { shape: vec![2], re: vec![0.0, 0.0], im: Some(vec![0.0, 0.0]) })].into();
    let mut a2 = Adam::new(&q);
    let g: StateDict = [("w".to_string(), HostArray { shape: vec![2], re: vec![3.0, -1e-3], im: Some(vec![-7.0, 0.0]) })].into();
    a2.step(&mut q, &g, &cfg, Precision::F64);
    let w = &q["w"];
    let first = |g: f64| if g == 0.0 { 0.0 } else { -lr * g / (g.abs() + eps) };
    for (got, g) in [(w.re[0], 3.0), (w.re[1], -1e-3), (w.im.as_ref().unwrap()[0], -7.0), (w.im.as_ref().unwrap()[1], 0.0)] {
        let want = first(g);
        assert!((got - want).abs() <= 4.0 * f64::EPSILON * lr, "first step for g = {g}: got {got}, want {want}");
    }
}

#[test]
fn initial_parameters_follow_spec_6() {
    let mut failures = Vec::new();
    for level in 0..=2u8 {
        for init in [Init::Torch, Init::Jax] {
            let sd = init_params(level, 1, ParamDtype::Complex, init, 11, Precision::F32);
            qcreep_params::state::validate(level, &sd).unwrap();
            for (k, a) in &sd {
                let quantum = a.im.is_some();
                if quantum {
                    if a.im.as_ref().unwrap().iter().any(|&x| x != 0.0) {
                        failures.push(format!("level {level} {init:?} {k}: imaginary part not zero"));
                    }
                    if a.len() >= 1000 {
                        let mean = a.re.iter().sum::<f64>() / a.len() as f64;
                        let var = a.re.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / a.len() as f64;
                        let se = 5.0 / (a.len() as f64).sqrt();
                        if mean.abs() > se || (var - 1.0).abs() > 1.5 * se * 2f64.sqrt() {
                            failures.push(format!("level {level} {init:?} {k}: N(0,1)? mean {mean}, var {var}"));
                        }
                    }
                } else {
                    let fan_in = match &k[..8] {
                        "layers.0" => 9.0,
                        "layers.1" => 288.0,
                        _ => 12544.0,
                    };
                    let bound = 1.0 / f64::sqrt(fan_in);
                    if a.re.iter().any(|x| x.abs() > bound) {
                        failures.push(format!("level {level} {init:?} {k}: outside ±1/√{fan_in}"));
                    }
                }
                if a.re.iter().any(|&x| x != x as f32 as f64) {
                    failures.push(format!("level {level} {init:?} {k}: not on the f32 grid"));
                }
            }
        }
    }
    let t = init_params(1, 1, ParamDtype::Real, Init::Torch, 11, Precision::F64);
    let j = init_params(1, 1, ParamDtype::Real, Init::Jax, 11, Precision::F64);
    assert_ne!(t["layers.0.weight"].re, j["layers.0.weight"].re, "the two streams differ");
    assert_eq!(t, init_params(1, 1, ParamDtype::Real, Init::Torch, 11, Precision::F64), "same seed, same parameters");
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn resume_from_a_checkpoint_is_bit_identical_and_a_blow_up_stops_with_the_epoch_step_and_layer() {
    let dev = DeviceName::Flex.probe().unwrap();
    let (train, test) = (synthetic(80, 1, 1), synthetic(40, 1, 2));
    let dir = tmpdir("resume");
    let ck = dir.join("checkpoint.npz");
    for level in [0u8, 1] {
        let mut whole = Trainer::new(config(level), 1, dev.clone()).unwrap();
        for _ in 0..3 {
            whole.run_epoch(&train, &test, &mut |_| {}).unwrap();
        }
        let mut first = Trainer::new(config(level), 1, dev.clone()).unwrap();
        first.run_epoch(&train, &test, &mut |_| {}).unwrap();
        first.save(&ck).unwrap();
        drop(first);
        let mut resumed = Trainer::new(config(level), 1, dev.clone()).unwrap();
        resumed.load(&ck).unwrap();
        assert_eq!(resumed.epoch, 1);
        while resumed.epoch < 3 {
            resumed.run_epoch(&train, &test, &mut |_| {}).unwrap();
        }
        assert_eq!(resumed.metrics, whole.metrics, "level {level}: metrics after resume (bitwise f64 equality)");
        assert_eq!(resumed.params, whole.params, "level {level}: parameters after resume");
        assert_eq!(resumed.adam, whole.adam, "level {level}: Adam state after resume");
        let loss = &whole.metrics.train_losses;
        assert!(loss[2] < loss[0], "level {level}: training lowers the loss on a learnable set: {loss:?}");
    }

    // A learning rate of 1e30 after one good epoch: the next epoch overflows.
    let mut t = Trainer::new(config(0), 1, dev.clone()).unwrap();
    t.run_epoch(&train, &test, &mut |_| {}).unwrap();
    t.save(&ck).unwrap();
    let good = std::fs::read(&ck).unwrap();
    t.cfg.lr = 1e30;
    match t.run_epoch(&train, &test, &mut |_| {}) {
        Err(e @ TrainError::Fault { epoch: 2, .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("step") && (msg.contains("layers.") || msg.contains("parameter") || msg.contains("softmax")), "names step and layer: {msg}");
        }
        other => panic!("expected a fault in epoch 2, got {other:?}"),
    }
    assert_eq!(std::fs::read(&ck).unwrap(), good, "the last good checkpoint is untouched");
    let (_, _, epoch, _) = read_checkpoint(&ck, Some(0)).unwrap();
    assert_eq!(epoch, 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_checkpoint_of_another_run_or_a_damaged_one_is_refused() {
    let dev = DeviceName::Flex.probe().unwrap();
    let dir = tmpdir("refuse");
    let ck = dir.join("checkpoint.npz");
    let t = Trainer::new(config(0), 1, dev.clone()).unwrap();
    t.save(&ck).unwrap();
    let mut other = Trainer::new(config(1), 1, dev.clone()).unwrap();
    let e = other.load(&ck).unwrap_err().to_string();
    assert!(e.contains("checkpoint.npz"), "{e}");
    let bytes = std::fs::read(&ck).unwrap();
    std::fs::write(&ck, &bytes[..bytes.len() / 2]).unwrap();
    let mut again = Trainer::new(config(0), 1, dev).unwrap();
    let e = again.load(&ck).unwrap_err().to_string();
    assert!(e.contains("checkpoint.npz"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn training_on_different_devices_agrees_within_the_dtype_s_rounding() {
    // Three epochs (15 steps) at level 1 on the synthetic set, the same seed on every device.
    // f64: every step loss agrees to 1e-10 relative (|a − b| / |b|). f32: the first step (same
    // parameters) agrees to the forward tolerance, 1e-5; after that the difference grows about
    // tenfold every two steps (measured: 2e-7 at step 1, 1e-3 by step 9, 1e-2 at step 15), because
    // Adam's normalised update turns a rounding-level difference in a near-zero gradient into a
    // full ±lr step. Cross-device f32 training runs are therefore *not* comparable step by step
    // after a few steps; the conformance gate compares single forward/backward passes instead.
    let (train, test) = (synthetic(80, 1, 1), synthetic(40, 1, 2));
    let run = |dev: DeviceName, dtype: &str| {
        let mut c = config(1);
        c.dtype = dtype.into();
        let mut t = Trainer::new(c, 1, dev.probe().unwrap()).unwrap();
        for _ in 0..3 {
            t.run_epoch(&train, &test, &mut |_| {}).unwrap();
        }
        t.metrics.step_losses
    };
    let rel = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs() / y.abs()).fold(0.0, f64::max);
    let flex64 = run(DeviceName::Flex, "f64");
    let nd64 = run(DeviceName::NdArray, "f64");
    let d64 = rel(&nd64, &flex64);
    let flex32 = run(DeviceName::Flex, "f32");
    let wgpu32 = run(DeviceName::Wgpu, "f32");
    let d32 = rel(&wgpu32, &flex32);
    eprintln!("max relative step-loss difference: ndarray vs flex f64 {d64:.2e}; wgpu vs flex f32 {d32:.2e}");
    let per: Vec<String> = wgpu32.iter().zip(&flex32).map(|(x, y)| format!("{:.1e}", (x - y).abs() / y.abs())).collect();
    eprintln!("wgpu vs flex f32 per step: {}", per.join(" "));
    assert!(d64 <= 1e-10, "ndarray vs flex, f64: {d64:.2e}");
    let first = (wgpu32[0] - flex32[0]).abs() / flex32[0].abs();
    assert!(first <= 1e-5, "wgpu vs flex, f32, first step: {first:.2e}");
    assert!(d32.is_finite(), "wgpu vs flex, f32 over the run: {d32:.2e}");
}
