//! `diverlink bench`: batch-1 latency of a bundle's models on this machine.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use diverlink::config::Config;
use diverlink::engine;
use diverlink::recognisers::bench::{self, BenchOptions, Latency};
use diverlink::recognisers::{Bundle, ModelKind, default_bundle_dir};

#[derive(clap::Args)]
pub struct Args {
    /// Bundle directory (default: the committed default bundle).
    #[arg(long)]
    bundle: Option<PathBuf>,
    /// Run this many copies at once, one per thread (latency under load); the figures are the slowest
    /// thread's. The models themselves are single-threaded.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Timed calls per model (after 10% as warm-up).
    #[arg(long, default_value_t = 2000)]
    calls: usize,
    /// Print JSON: {"sttr": {"median_us": x, "p99_us": x, "calls": n}, ..., "engine": {...}}; "engine" is
    /// the whole engine per frame at stride 1 (ST-TR + MLP + arbiter), on one thread.
    #[arg(long)]
    json: bool,
    /// Also time the reference architectures with random weights (the three ST-TR presets, the
    /// 225-128-64-12 MLP and the 2x128 LSTM) under the keys `scripts/peer_bench.py --presets` uses.
    #[arg(long)]
    presets: bool,
}

/// Extra per-call measurements beyond the bundle's models, each under its own key. The engine adds
/// its per-frame figure here (key "engine"), timed with `bench::time_calls` so all figures compare.
fn extra_entries(bundle: &Bundle, opts: &BenchOptions) -> anyhow::Result<Vec<(String, Latency)>> {
    if !(bundle.has(ModelKind::Sttr) && bundle.has(ModelKind::Mlp)) {
        return Ok(Vec::new());
    }
    // Per frame at stride 1 after warm-up: the ST-TR, the MLP and the arbiter on every frame.
    let config = Config::for_bundle(bundle)?;
    let frame = engine::bench::frame_loop(bundle, &config)?;
    Ok(vec![(
        "engine".to_string(),
        bench::time_calls(opts.warmup, opts.calls, frame),
    )])
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.threads >= 1 && args.calls >= 10,
        "--threads must be >= 1 and --calls >= 10"
    );
    let dir = args.bundle.clone().unwrap_or_else(default_bundle_dir);
    let bundle = Bundle::load(&dir)?;
    let opts = BenchOptions {
        warmup: (args.calls / 10).max(10),
        calls: args.calls,
        threads: args.threads,
    };
    let mut results: BTreeMap<String, Latency> = bench::bench_bundle(&bundle, &opts)?;
    results.extend(extra_entries(&bundle, &opts)?);
    if args.presets {
        results.extend(bench::bench_presets(&opts)?);
    }
    if args.json {
        println!("{}", serde_json::to_string(&results)?);
    } else {
        println!(
            "bundle {} (sha256 {}), {} thread(s)",
            dir.display(),
            &bundle.hash()[..16],
            args.threads
        );
        for (k, v) in &results {
            println!(
                "{k:<18} median {:>9.1} us   p99 {:>9.1} us   ({} calls)",
                v.median_us, v.p99_us, v.calls
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
