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

/// One model timed against ONNX Runtime in the same process: each side's figures and
/// `onnxruntime median / diverlink median` (above 1: DiverLink is faster).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PeerLatency {
    pub diverlink: Latency,
    pub onnxruntime: Latency,
    pub ratio: f64,
}

/// Time `a` and `b` interleaved: `rounds` rounds of `calls / rounds` calls each, the side that goes
/// first alternating, so that both see the same load on a shared machine.
pub fn time_interleaved(
    opts: &BenchOptions,
    rounds: usize,
    mut a: impl FnMut(),
    mut b: impl FnMut(),
) -> (Latency, Latency) {
    let per = (opts.calls / rounds.max(1)).max(1);
    let (mut ta, mut tb) = (Vec::with_capacity(opts.calls), Vec::with_capacity(opts.calls));
    let once = |f: &mut dyn FnMut(), into: &mut Vec<f64>, timed: bool| {
        for _ in 0..per {
            let t = Instant::now();
            f();
            if timed {
                into.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
    };
    for _ in 0..opts.warmup.div_ceil(per).max(1) {
        once(&mut a, &mut ta, false);
        once(&mut b, &mut tb, false);
    }
    for r in 0..rounds.max(1) {
        if r % 2 == 0 {
            once(&mut a, &mut ta, true);
            once(&mut b, &mut tb, true);
        } else {
            once(&mut b, &mut tb, true);
            once(&mut a, &mut ta, true);
        }
    }
    (summarise(ta), summarise(tb))
}

/// Why the side-by-side run with ONNX Runtime could not run.
#[cfg(feature = "onnx")]
#[derive(Debug, thiserror::Error)]
pub enum PeerError {
    #[error(transparent)]
    Weights(#[from] WeightsError),
    #[error(transparent)]
    Onnx(#[from] super::onnx::OnnxError),
    #[error(transparent)]
    Run(#[from] RecogniserError),
}

/// DiverLink's runtime against ONNX Runtime (one intra-op thread) on the same weights, interleaved
/// ([`time_interleaved`]), for every model whose graph `dir` holds (as `scripts/peer_onnx.py --out dir`
/// writes them): `sttr_paper`, `sttr_authors_demo`, `sttr_authors_4enc`, `mlp` (the fixtures'
/// weights in tests/fixtures/torch, `fixtures`) and `lstm_random` (its weights in `dir`).
#[cfg(feature = "onnx")]
pub fn bench_peer(
    dir: &std::path::Path,
    fixtures: &std::path::Path,
    opts: &BenchOptions,
) -> Result<BTreeMap<String, PeerLatency>, PeerError> {
    use super::onnx::{OnnxFrame, OnnxSequence};
    use diverlink_keypoints::Layout;
    let mut out = BTreeMap::new();
    let rounds = 20;
    let peer = |d: Latency, o: Latency| PeerLatency {
        diverlink: d,
        onnxruntime: o,
        ratio: o.median_us / d.median_us,
    };
    let sequence = |native: &mut dyn SequenceClassifier, graph: &std::path::Path| {
        let (t, f, c) = (native.window_len(), native.layout().len(), native.num_classes());
        let mut ort = OnnxSequence::open(graph, native.layout(), t, c, 1)?;
        let window = random(t * f, 1);
        let (mut l1, mut l2) = (vec![0f32; c], vec![0f32; c]);
        native.logits_into(&window, &mut l1)?;
        ort.logits_into(&window, &mut l2)?;
        let (d, o) = time_interleaved(
            opts,
            rounds,
            || {
                native
                    .logits_into(std::hint::black_box(&window), &mut l1)
                    .expect("ran above")
            },
            || {
                ort.logits_into(std::hint::black_box(&window), &mut l2)
                    .expect("ran above")
            },
        );
        Ok::<_, PeerError>(peer(d, o))
    };
    let presets = [
        ("sttr_paper", SttrPreset::Paper, "paper", 225, 11),
        (
            "sttr_authors_demo",
            SttrPreset::AuthorsDemo,
            "authors-demo",
            126,
            12,
        ),
        (
            "sttr_authors_4enc",
            SttrPreset::Authors4enc,
            "authors-4enc",
            225,
            12,
        ),
    ];
    for (key, preset, name, features, classes) in presets {
        let graph = dir.join(format!("{name}.onnx"));
        if !graph.exists() {
            continue;
        }
        let cfg = preset.config(features, 60, classes);
        let w = Weights::read(&fixtures.join(format!("{name}.safetensors")))?;
        let mut native = SttrRunner::new(&cfg, &w)?;
        out.insert(key.to_string(), sequence(&mut native, &graph)?);
    }
    let graph = dir.join("lstm_random.onnx");
    if graph.exists() {
        let cfg = LstmConfig::standard(225, 60, 11);
        let w = Weights::read(&dir.join("lstm_random.safetensors"))?;
        let mut native = LstmRunner::new(&cfg, &w)?;
        out.insert("lstm_random".to_string(), sequence(&mut native, &graph)?);
    }
    let graph = dir.join("mlp.onnx");
    if graph.exists() {
        let cfg = MlpConfig::standard(225, 12);
        let mut native = MlpRunner::new(&cfg, &Weights::read(&fixtures.join("mlp.safetensors"))?)?;
        let mut ort = OnnxFrame::open(&graph, Layout::Holistic, 12, 1)?;
        let frame = random(225, 2);
        let (mut l1, mut l2) = ([0f32; 12], [0f32; 12]);
        native.logits_into(&frame, &mut l1)?;
        ort.logits_into(&frame, &mut l2)?;
        let (d, o) = time_interleaved(
            opts,
            rounds,
            || {
                native
                    .logits_into(std::hint::black_box(&frame), &mut l1)
                    .expect("ran above")
            },
            || {
                ort.logits_into(std::hint::black_box(&frame), &mut l2)
                    .expect("ran above")
            },
        );
        out.insert("mlp".to_string(), peer(d, o));
    }
    Ok(out)
}
