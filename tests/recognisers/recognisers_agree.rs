//! The hand-written batch-1 runtime computes what the candle reference computes, for every preset and
//! on every instruction-set path this CPU runs (AVX-512, AVX2+FMA, portable).

use candle_core::Device;
use candle_nn::VarBuilder;
use diverlink::recognisers::lstm::Lstm;
use diverlink::recognisers::mlp::Mlp;
use diverlink::recognisers::runtime::{Isa, LstmRunner, MlpRunner, SttrRunner};
use diverlink::recognisers::sttr::{self, Sttr};
use diverlink::recognisers::weights::Weights;
use diverlink::recognisers::{
    FrameClassifier, LstmConfig, MlpConfig, Pooling, SequenceClassifier, SttrConfig, SttrPreset, seeded_init,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_input(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-2.0..2.0)).collect()
}

fn weights_for(params: &[(String, Vec<usize>)], seed: u64) -> (Weights, VarBuilder<'static>) {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut map = seeded_init(params, &mut rng, &dev).unwrap();
    // Non-trivial norms and biases, so that a swapped tensor shows.
    for (name, t) in map.iter_mut() {
        if name.contains("norm") || name.ends_with("bias") {
            let noise = random_input(t.elem_count(), name.len() as u64);
            *t = (t.clone() + candle_core::Tensor::from_vec(noise, t.shape(), &dev).unwrap() * 0.3).unwrap();
        }
    }
    let w = Weights::from_candle(std::path::Path::new("test"), map.iter()).unwrap();
    (w, VarBuilder::from_tensors(map, candle_core::DType::F32, &dev))
}

fn assert_close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len());
    let worst = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
    assert!(worst < tol, "{what}: max abs difference {worst} >= {tol}");
}

fn sttr_matches(cfg: &SttrConfig, seed: u64, what: &str) {
    let (f, c) = (cfg.features, cfg.classes);
    let (w, vb) = weights_for(&cfg.params(), seed);
    let model = Sttr::new(cfg, vb).unwrap();
    let x = random_input(3 * 60 * f, 99);
    let want = sttr::logits(&model, &x, 3, &Device::Cpu).unwrap();
    let base = SttrRunner::new(cfg, &w).unwrap();
    assert_eq!(
        base.isa(),
        *Isa::available().last().unwrap(),
        "the best path is the default"
    );
    for isa in Isa::available() {
        let mut runner = base.clone().with_isa(isa);
        let mut got = vec![0f32; c];
        for s in 0..3 {
            runner.logits_into(&x[s * 60 * f..][..60 * f], &mut got).unwrap();
            assert_close(
                &got,
                &want[s * c..][..c],
                1e-4,
                &format!("{what} on {}", isa.name()),
            );
        }
    }
}

#[test]
fn sttr_runtime_matches_candle_for_every_preset() {
    for (i, preset) in SttrPreset::ALL.into_iter().enumerate() {
        for features in [225, 126] {
            sttr_matches(&preset.config(features, 60, 12), 10 + i as u64, preset.name());
        }
    }
}

#[test]
fn sttr_runtime_matches_candle_off_the_presets() {
    // CLS pooling with post-norm (the last layer computes row 0 only), mean pooling with pre-norm and a
    // final norm, and a head width that is not a whole number of 16-column panels (d 40, 4 heads: the
    // query/key/value split and the value panels take their general paths).
    let paper = SttrPreset::Paper.config(225, 60, 12);
    let enc4 = SttrPreset::Authors4enc.config(126, 60, 11);
    let cases = [
        (
            SttrConfig {
                pooling: Pooling::Cls,
                ..paper.clone()
            },
            "paper + CLS",
        ),
        (
            SttrConfig {
                pooling: Pooling::Mean,
                ..enc4.clone()
            },
            "4enc + mean",
        ),
        (
            SttrConfig {
                d_model: 40,
                ff: 72,
                layers: 2,
                classes: 5,
                ..enc4
            },
            "d 40, CLS, pre-norm",
        ),
        (
            SttrConfig {
                d_model: 40,
                ff: 72,
                layers: 2,
                ..paper
            },
            "d 40, mean, post-norm",
        ),
    ];
    for (i, (cfg, what)) in cases.iter().enumerate() {
        sttr_matches(cfg, 30 + i as u64, what);
    }
}

#[test]
fn mlp_and_lstm_runtime_match_candle() {
    let dev = Device::Cpu;
    let cfg = MlpConfig::standard(225, 12);
    let (w, vb) = weights_for(&cfg.params(), 3);
    let model = Mlp::new(&cfg, vb).unwrap();
    let x = random_input(4 * 225, 5);
    let want: Vec<f32> = model
        .forward_t(
            &candle_core::Tensor::from_slice(&x, (4, 225), &dev).unwrap(),
            None,
        )
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    for isa in Isa::available() {
        let mut runner = MlpRunner::new(&cfg, &w).unwrap().with_isa(isa);
        let mut got = vec![0f32; 12];
        for s in 0..4 {
            runner.logits_into(&x[s * 225..][..225], &mut got).unwrap();
            assert_close(
                &got,
                &want[s * 12..][..12],
                1e-4,
                &format!("MLP on {}", isa.name()),
            );
        }
    }

    let cfg = LstmConfig::standard(126, 60, 11);
    let (w, vb) = weights_for(&cfg.params(), 4);
    let model = Lstm::new(&cfg, vb).unwrap();
    let x = random_input(2 * 60 * 126, 6);
    let want: Vec<f32> = model
        .forward_t(
            &candle_core::Tensor::from_slice(&x, (2, 60, 126), &dev).unwrap(),
            None,
        )
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap();
    let mut got = vec![0f32; 11];
    let mut runner = LstmRunner::new(&cfg, &w).unwrap();
    for isa in Isa::available() {
        runner = runner.with_isa(isa);
        for s in 0..2 {
            runner
                .logits_into(&x[s * 60 * 126..][..60 * 126], &mut got)
                .unwrap();
            assert_close(
                &got,
                &want[s * 11..][..11],
                1e-4,
                &format!("LSTM on {}", isa.name()),
            );
        }
    }
    assert!(
        runner.logits_into(&x[..10], &mut got).is_err(),
        "short window is an error"
    );
}
