//! `diverlink bench`: batch-1 latency of a bundle's models on this machine.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use diverlink::config::Config;
use diverlink::default_bundle_dir;
use diverlink::engine;
use diverlink::recognisers::bench::{self, BenchOptions, Latency};
use diverlink::recognisers::kernels::Isa;
use diverlink::recognisers::{Bundle, ModelKind};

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
    /// Run on this instruction-set path (portable, avx2, avx512; lowered to what the CPU has) instead
    /// of the best one. The environment variable DIVERLINK_ISA does the same for any command.
    #[arg(long)]
    isa: Option<String>,
    /// Also time ONNX Runtime (one thread) against the runtime on the same weights, interleaved, for
    /// the graphs in this directory (`python scripts/peer_onnx.py --out DIR` writes them); keys
    /// `peer.<model>`. Needs the `onnx` feature and ORT_DYLIB_PATH.
    #[arg(long)]
    peer: Option<PathBuf>,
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

#[cfg(feature = "onnx")]
fn peer_entries(
    graphs: &std::path::Path,
    opts: &BenchOptions,
) -> anyhow::Result<BTreeMap<String, bench::PeerLatency>> {
    let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/torch");
    Ok(bench::bench_peer(graphs, &fixtures, opts)?)
}

#[cfg(not(feature = "onnx"))]
fn peer_entries(
    _: &std::path::Path,
    _: &BenchOptions,
) -> anyhow::Result<BTreeMap<String, bench::PeerLatency>> {
    anyhow::bail!("--peer needs a build with the onnx feature (cargo build --release --features onnx)")
}

/// The CPU's model name, for the figures (Linux; "unknown CPU" elsewhere).
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".to_string())
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.threads >= 1 && args.calls >= 10,
        "--threads must be >= 1 and --calls >= 10"
    );
    let isa = match &args.isa {
        Some(name) => Isa::limit(
            Isa::parse(name)
                .ok_or_else(|| anyhow::anyhow!("--isa {name}: expected portable, avx2 or avx512"))?,
        ),
        None => Isa::best(),
    };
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
    let peer = match &args.peer {
        Some(graphs) => peer_entries(graphs, &opts)?,
        None => BTreeMap::new(),
    };
    let cpu = cpu_model();
    if args.json {
        let mut all = serde_json::to_value(&results)?;
        all["isa"] = isa.name().into();
        all["cpu"] = cpu.into();
        if args.peer.is_some() {
            all["peer"] = serde_json::to_value(&peer)?;
        }
        println!("{all}");
    } else {
        println!(
            "bundle {} (sha256 {}), {} thread(s), {cpu}, kernels {}",
            dir.display(),
            &bundle.hash()[..16],
            args.threads,
            isa.name()
        );
        for (k, v) in &results {
            println!(
                "{k:<18} median {:>9.1} us   p99 {:>9.1} us   ({} calls)",
                v.median_us, v.p99_us, v.calls
            );
        }
        for (k, v) in &peer {
            println!(
                "peer {k:<18} diverlink {:>9.1} us   onnxruntime {:>9.1} us   ratio {:.2}",
                v.diverlink.median_us, v.onnxruntime.median_us, v.ratio
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
