//! Batch-1 latency of a bundle's models (`diverlink bench`): median and 99th percentile after warm-up.

use std::collections::BTreeMap;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{Bundle, ModelKind};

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
                let mut f = make();
                s.spawn(move || {
                    for _ in 0..opts.warmup {
                        f();
                    }
                    let mut us = Vec::with_capacity(opts.calls);
                    for _ in 0..opts.calls {
                        let t = Instant::now();
                        f();
                        us.push(t.elapsed().as_secs_f64() * 1e6);
                    }
                    summarise(us)
                })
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
pub fn bench_bundle(bundle: &Bundle, opts: &BenchOptions) -> BTreeMap<String, Latency> {
    let mut out = BTreeMap::new();
    let (t, f) = (bundle.window_len(), bundle.layout().len());
    for kind in [ModelKind::Sttr, ModelKind::Lstm] {
        if bundle.sequence(kind).is_none() {
            continue;
        }
        let window = random(t * f, 1);
        let lat = time_parallel(opts, || {
            let mut m = bundle.sequence(kind).expect("checked above");
            let mut logits = vec![0f32; m.num_classes()];
            let window = window.clone();
            move || {
                m.logits_into(std::hint::black_box(&window), &mut logits)
                    .expect("shape fixed")
            }
        });
        out.insert(kind.name().to_string(), lat);
    }
    if bundle.mlp().is_some() {
        let frame = random(f, 2);
        let lat = time_parallel(opts, || {
            let mut m = bundle.mlp().expect("checked above");
            let mut logits = vec![0f32; m.num_classes()];
            let frame = frame.clone();
            move || {
                m.logits_into(std::hint::black_box(&frame), &mut logits)
                    .expect("shape fixed")
            }
        });
        out.insert("mlp".to_string(), lat);
    }
    out
}
