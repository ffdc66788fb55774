//! Batch-1 latency of a bundle's models (`diverlink bench`): median and 99th percentile after warm-up.

use std::collections::BTreeMap;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::runtime::{LstmRunner, MlpRunner, SttrRunner};
use super::weights::{Weights, WeightsError};
use super::{
    Bundle, FrameClassifier, LstmConfig, MlpConfig, ModelKind, RecogniserError, SequenceClassifier,
    SttrPreset, seeded_init,
};

/// Latency figures of one timed call, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Latency {
    pub median_us: f64,
    pub p99_us: f64,
    /// Calls timed (after warm-up).
    pub calls: usize,
}

/// How many calls to time.
#[derive(Debug, Clone, Copy)]
pub struct BenchOptions {
    pub warmup: usize,
    pub calls: usize,
    /// Run this many copies at once, one per thread, to see latency under load (1 = alone).
    pub threads: usize,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            warmup: 200,
            calls: 2000,
            threads: 1,
        }
    }
}

/// Time `f` (`warmup` untimed calls, then `calls` timed ones) and summarise. This is the hook for any
/// other per-call measurement (the engine's per-frame cost, say) so that all figures are comparable.
pub fn time_calls(warmup: usize, calls: usize, mut f: impl FnMut()) -> Latency {
    for _ in 0..warmup {
        f();
    }
    let mut us: Vec<f64> = Vec::with_capacity(calls);
    for _ in 0..calls {
        let t = Instant::now();
        f();
        us.push(t.elapsed().as_secs_f64() * 1e6);
    }
    summarise(us)
}

fn summarise(mut us: Vec<f64>) -> Latency {
    us.sort_by(f64::total_cmp);
    let at = |q: f64| {
        us.get(((us.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    Latency {
        median_us: at(0.5),
        p99_us: at(0.99),
        calls: us.len(),
    }
}

/// Run `make()`-built closures on `threads` threads at once and pool their timings.
pub fn time_parallel<F: FnMut() + Send>(opts: &BenchOptions, make: impl Fn() -> F + Sync) -> Latency {
    if opts.threads <= 1 {
        return time_calls(opts.warmup, opts.calls, make());
    }
    let all: Vec<Latency> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..opts.threads)
            .map(|_| {
                let f = make();
                s.spawn(move || time_calls(opts.warmup, opts.calls, f))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("bench thread"))
            .collect()
    });
    // The slowest thread's figures: what a deployment would have to plan for.
    all.into_iter()
        .max_by(|a, b| a.median_us.total_cmp(&b.median_us))
        .expect("threads >= 1")
}

fn random(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// Latency of every model in the bundle on random normalised input, keyed `sttr`, `mlp`, `lstm`.
///
/// Each model first runs once untimed, so that a model that cannot run (an ONNX graph whose session
/// fails to open, say) is an error here rather than a failure in the middle of the timing loop.
pub fn bench_bundle(
    bundle: &Bundle,
    opts: &BenchOptions,
) -> Result<BTreeMap<String, Latency>, RecogniserError> {
    let mut out = BTreeMap::new();
    let (t, f) = (bundle.window_len(), bundle.layout().len());
    for kind in [ModelKind::Sttr, ModelKind::Lstm] {
        let Some(mut probe) = bundle.sequence(kind) else {
            continue;
        };
        let window = random(t * f, 1);
        probe.logits_into(&window, &mut vec![0f32; probe.num_classes()])?;
        let lat = time_parallel(opts, || {
            let mut m = bundle.sequence(kind).expect("present: probed above");
            let mut logits = vec![0f32; m.num_classes()];
            let window = window.clone();
            move || {
                m.logits_into(std::hint::black_box(&window), &mut logits)
                    .expect("the same call succeeded on the probe")
            }
        });
        out.insert(kind.name().to_string(), lat);
    }
    if let Some(mut probe) = bundle.mlp() {
        let frame = random(f, 2);
        probe.logits_into(&frame, &mut vec![0f32; probe.num_classes()])?;
        let lat = time_parallel(opts, || {
            let mut m = bundle.mlp().expect("present: probed above");
            let mut logits = vec![0f32; m.num_classes()];
            let frame = frame.clone();
            move || {
                m.logits_into(std::hint::black_box(&frame), &mut logits)
                    .expect("the same call succeeded on the probe")
            }
        });
        out.insert("mlp".to_string(), lat);
    }
    Ok(out)
}

/// Random weights (seeded) for a parameter list, as a runner takes them.
fn random_weights(params: &[(String, Vec<usize>)], seed: u64) -> Result<Weights, WeightsError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dev = candle_core::Device::Cpu;
    let source = std::path::Path::new("random weights");
    let failed = |e: candle_core::Error| WeightsError::Format {
        path: source.to_path_buf(),
        reason: e.to_string(),
    };
    let map = seeded_init(params, &mut rng, &dev).map_err(failed)?;
    Weights::from_candle(source, map.iter()).map_err(failed)
}

fn time_sequence(
    opts: &BenchOptions,
    model: &(impl SequenceClassifier + Clone + Sync),
    input: &[f32],
) -> Latency {
    time_parallel(opts, || {
        let mut m = model.clone();
        let mut logits = vec![0f32; m.num_classes()];
        let input = input.to_vec();
        move || {
            m.logits_into(std::hint::black_box(&input), &mut logits)
                .expect("shape fixed")
        }
    })
}

/// Latency of the reference architectures with random weights, on one 60x225 window (one 225-value
/// frame for the MLP), under the keys the peer benchmark (`scripts/peer_bench.py --presets`) uses:
/// `sttr_paper`, `sttr_authors_demo`, `sttr_authors_4enc` (11 classes), `mlp_random` (225-128-64-12)
/// and `lstm_random` (2 x 128, 11 classes).
pub fn bench_presets(opts: &BenchOptions) -> Result<BTreeMap<String, Latency>, WeightsError> {
    let mut out = BTreeMap::new();
    let (t, f) = (60, 225);
    let window = random(t * f, 1);
    for preset in SttrPreset::ALL {
        let cfg = preset.config(f, t, 11);
        let m = SttrRunner::new(&cfg, &random_weights(&cfg.params(), 3)?)?;
        let key = format!("sttr_{}", preset.name().replace('-', "_"));
        out.insert(key, time_sequence(opts, &m, &window));
    }
    let cfg = LstmConfig::standard(f, t, 11);
    let m = LstmRunner::new(&cfg, &random_weights(&cfg.params(), 4)?)?;
    out.insert("lstm_random".to_string(), time_sequence(opts, &m, &window));
    let cfg = MlpConfig::standard(f, 12);
    let m = MlpRunner::new(&cfg, &random_weights(&cfg.params(), 5)?)?;
    let frame = random(f, 2);
    let lat = time_parallel(opts, || {
        let mut m = m.clone();
        let mut logits = vec![0f32; m.num_classes()];
        let frame = frame.clone();
        move || {
            m.logits_into(std::hint::black_box(&frame), &mut logits)
                .expect("shape fixed")
        }
    });
    out.insert("mlp_random".to_string(), lat);
    Ok(out)
}
