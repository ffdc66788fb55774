//! Training is reproducible: the same seed gives the same log and the same weights, bit for bit, on one
//! thread and on several (every parallel step of the fused ops splits its work independently of threads).

use candle_core::{DType, Device};
use candle_nn::VarBuilder;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::recognisers::config::Pooling;

const WINDOW: usize = 5;
const FEATURES: usize = 6;

/// Three classes told apart by the sign pattern of the first two features, plus noise.
fn samples(n: usize, seq: bool, seed: u64) -> Samples {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let len = if seq { WINDOW * FEATURES } else { FEATURES };
    let mut s = Samples::new(len);
    for i in 0..n {
        let label = (i % 3) as u32;
        let values: Vec<f32> = (0..len)
            .map(|j| {
                let signal = match (j % FEATURES, label) {
                    (0, 1) | (1, 2) => 1.0,
                    (0, 2) | (1, 1) => -1.0,
                    _ => 0.0,
                };
                signal + rng.random_range(-0.5..0.5)
            })
            .collect();
        s.push(&values, label);
    }
    s
}

fn options() -> FitOptions {
    FitOptions {
        epochs: 4,
        batch: 64,
        lr: 3e-3,
        optimiser: OptimiserKind::Adam,
        weight_decay: 0.0,
        schedule: Schedule::Constant,
        warmup_epochs: 0,
        label_smoothing: 0.0,
        patience: None,
        grad_clip: None,
        seed: 11,
        progress: false,
    }
}

/// Builds the model under test on a variable store.
type Build = Box<dyn Fn(VarBuilder) -> Box<dyn Trainable>>;

/// The log without its timings, and every weight's bits.
type Outcome = (Vec<(f64, f64, f64, f64)>, Vec<(String, Vec<u32>)>);

fn run(kind: ModelKind, threads: usize) -> Outcome {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let dev = Device::Cpu;
        let seq = kind != ModelKind::Mlp;
        let (train, val) = (samples(150, seq, 1), samples(30, seq, 2));
        let (params, model): (Vec<_>, Build) = match kind {
            ModelKind::Sttr => {
                let cfg = SttrConfig {
                    features: FEATURES,
                    window: WINDOW,
                    d_model: 8,
                    heads: 2,
                    layers: 2,
                    ff: 16,
                    dropout: 0.1,
                    classes: 3,
                    pooling: Pooling::Mean,
                    norm_first: false,
                    final_norm: false,
                    layer_norm_eps: 1e-5,
                };
                (
                    cfg.params(),
                    Box::new(move |vb| Box::new(SttrT(Sttr::new(&cfg, vb).unwrap())) as Box<dyn Trainable>),
                )
            }
            ModelKind::Mlp => {
                let cfg = MlpConfig::standard(FEATURES, 3);
                (
                    cfg.params(),
                    Box::new(move |vb| Box::new(MlpT(Mlp::new(&cfg, vb).unwrap())) as Box<dyn Trainable>),
                )
            }
            ModelKind::Lstm => {
                let cfg = LstmConfig::standard(FEATURES, WINDOW, 3);
                (
                    cfg.params(),
                    Box::new(move |vb| Box::new(LstmT(Lstm::new(&cfg, vb).unwrap())) as Box<dyn Trainable>),
                )
            }
        };
        let varmap = seeded_varmap(&params, 5).unwrap();
        let m = model(VarBuilder::from_varmap(&varmap, DType::F32, &dev));
        let result = fit::fit(m.as_ref(), &varmap, |_| train.clone(), &val, &options(), "test").unwrap();
        let log = result
            .log
            .iter()
            .map(|e| (e.train_loss, e.train_accuracy, e.val_loss, e.val_accuracy))
            .collect();
        let data = varmap.data().lock().unwrap();
        let mut weights: Vec<(String, Vec<u32>)> = data
            .iter()
            .map(|(n, v)| {
                let values = v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
                (n.clone(), values.iter().map(|x| x.to_bits()).collect())
            })
            .collect();
        weights.sort();
        (log, weights)
    })
}

#[test]
fn training_is_bitwise_reproducible_across_runs_and_thread_counts() {
    for kind in [ModelKind::Sttr, ModelKind::Mlp, ModelKind::Lstm] {
        let a = run(kind, 1);
        let b = run(kind, 1);
        let c = run(kind, 2);
        assert_eq!(a, b, "{kind}: two runs on one thread differ");
        assert_eq!(a, c, "{kind}: one and two threads differ");
        let first = a.0.first().unwrap().0;
        let last = a.0.last().unwrap().0;
        assert!(
            last < first,
            "{kind}: training loss did not fall ({first} -> {last})"
        );
    }
}
