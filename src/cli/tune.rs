//! `diverlink tune`: fit temperatures, fusion weights and thresholds on a validation split.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use diverlink::config::Config;
use diverlink::default_bundle_dir;
use diverlink::engine::Engine;
use diverlink::eval::tune::{TuneOptions, tune};
use diverlink::fsm::MissionConfig;
use diverlink::recognisers::Bundle;
use diverlink::sdg11::partition::{SplitPolicy, partition};
use diverlink::sdg11::{self, LoadOptions};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(clap::Args)]
pub struct Args {
    /// SDG11-layout data root (with streams/ for the false-command cap); repeat it to tune on several
    /// sets at once (e.g. tank and murky divers), each split the same way
    #[arg(long, required = true)]
    data: Vec<PathBuf>,
    /// Bundle to tune for (default: the committed default bundle)
    #[arg(long)]
    bundle: Option<PathBuf>,
    /// Where to write the tuned config
    #[arg(long)]
    out: PathBuf,
    /// Start from this config instead of the built-in default
    #[arg(long)]
    base: Option<PathBuf>,
    /// Held-out test share, never looked at (match the bundle's training split)
    #[arg(long, default_value_t = 0.2)]
    holdout: f64,
    /// Validation share of the rest: tuning uses only this part
    #[arg(long, default_value_t = 0.15)]
    val_frac: f64,
    /// Split seed (the bundle's training seed keeps its validation split)
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Most false idle commands per 10 minutes of idle time allowed on the validation recordings
    #[arg(long, default_value_t = 1.0)]
    max_false_per_10min: f64,
    /// Longest median latency from gesture onset to command allowed on the validation recordings (s)
    #[arg(long, default_value_t = 1.0)]
    max_median_latency_s: f64,
    /// The mission config the tuned engine will run with: STOP's `enter` is kept at or above its
    /// `stop.min_confidence`, so that `diverlink run` accepts the pair [default: the built-in mission]
    #[arg(long)]
    mission_config: Option<PathBuf>,
}

/// Paths inside the crate are written relative to it, so that the shipped file does not name the
/// machine it was tuned on.
fn shown(p: &std::path::Path) -> String {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    p.strip_prefix(root).unwrap_or(p).display().to_string()
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        (0.0..1.0).contains(&args.holdout) && args.val_frac > 0.0 && args.val_frac < 1.0,
        "--holdout must be in 0..1 and --val-frac strictly between 0 and 1"
    );
    let dir = args.bundle.clone().unwrap_or_else(default_bundle_dir);
    let bundle = Bundle::load(&dir)?;
    let base = match &args.base {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    let lo = LoadOptions {
        layout: Some(bundle.layout()),
        ..LoadOptions::default()
    };
    let mut sets = Vec::new();
    for path in &args.data {
        let ds = sdg11::load(path, &lo).with_context(|| format!("loading {}", path.display()))?;
        anyhow::ensure!(!ds.clips.is_empty(), "{} holds no clips", path.display());
        // Stratified, as the shipped bundle was trained and its config tuned; a bundle trained with the
        // diver-grouped default of `train` had other validation clips (docs/models.md).
        let part = partition(
            &ds,
            args.holdout,
            args.val_frac,
            args.seed,
            SplitPolicy::Stratified,
        );
        sets.push((ds, part));
    }
    let clips: Vec<_> = sets
        .iter()
        .flat_map(|(ds, part)| part.val.iter().map(|&i| &ds.clips[i]))
        .collect();
    let recordings: Vec<_> = sets
        .iter()
        .flat_map(|(ds, part)| part.rec_val.iter().map(|&i| &ds.recordings[i]))
        .collect();
    let data_desc = sets
        .iter()
        .map(|(ds, _)| {
            format!(
                "{} ({} clips, {} recordings)",
                ds.root.display(),
                ds.clips.len(),
                ds.recordings.len()
            )
        })
        .collect::<Vec<_>>()
        .join(" + ");

    let pb = ProgressBar::new_spinner();
    pb.set_style(ProgressStyle::with_template("{spinner} {elapsed} {msg}").expect("static template"));
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    let mut engine = Engine::new(&bundle, base.clone())?;
    let mission = match &args.mission_config {
        Some(p) => MissionConfig::from_file(p)?,
        None => MissionConfig::default(),
    };
    let opts = TuneOptions {
        max_false_per_10min: args.max_false_per_10min,
        max_median_latency_s: args.max_median_latency_s,
        mission,
        ..TuneOptions::default()
    };
    let outcome = tune(&mut engine, &base, &clips, &recordings, &opts, |m| {
        pb.set_message(m.to_string())
    })?;
    pb.finish_and_clear();

    let s = &outcome.streams;
    let idle_min = s.idle_s / 60.0;
    let mut header = format!(
        "# Engine config tuned by `diverlink tune`.\n\
         # bundle: {} (sha256 {})\n\
         # data: {}\n\
         # split: stratified, test {:.0}% held out and unused (seed {}), validation {:.0}% of the rest (seed {});\n\
         #        recordings shuffled (seed {}) and cut in the same shares (as `diverlink train --split stratified`)\n\
         # tuned on: {} validation clips, {} validation recordings ({:.1} min idle)\n\
         # temperatures fitted by NLL; weights by clip macro F1 (within one clip of the best counts as a tie,\n\
         # and the most even split between the models wins); thresholds by events detected with at most\n\
         # {} false idle commands per 10 min (cap {}) and a median latency under {} s ({}); {} candidates\n\
         # STOP's enter kept at or above stop.min_confidence = {} of the mission config {}\n",
        shown(&dir),
        &bundle.hash()[..16],
        data_desc,
        args.holdout * 100.0,
        args.seed,
        args.val_frac * 100.0,
        args.seed.wrapping_add(1),
        args.seed.wrapping_add(2),
        clips.len(),
        recordings.len(),
        idle_min,
        args.max_false_per_10min,
        if outcome.cap_met {
            "met"
        } else {
            "NOT met: the safest thresholds tried are kept"
        },
        args.max_median_latency_s,
        if outcome.latency_met { "met" } else { "NOT met" },
        outcome.candidates_tried,
        opts.mission.stop.min_confidence,
        args.mission_config
            .as_deref()
            .map_or("(built-in)".to_string(), shown),
    );
    header.push_str("# validation clips (accuracy / macro F1 / static acc / dynamic acc):\n");
    for f in &outcome.clips {
        header.push_str(&format!(
            "#   {:<15} {:.3} / {:.3} / {:.3} / {:.3}\n",
            f.method.name(),
            f.accuracy,
            f.macro_f1,
            f.static_accuracy,
            f.dynamic_accuracy
        ));
    }
    header.push_str(&format!(
        "# validation streams: {} events, {} detected, {} commands ({} wrong, {} false idle), median latency {}\n\n",
        s.events,
        s.detected,
        s.commands,
        s.wrong_commands,
        s.false_idle_commands,
        s.median_latency_s().map_or("n/a".to_string(), |l| format!("{l:.2} s")),
    ));
    let text = format!("{header}{}", outcome.config.to_toml_string());
    // What we write must load back.
    Config::from_toml_str(&text).context("the tuned config does not validate (a bug)")?;
    std::fs::write(&args.out, &text).with_context(|| format!("writing {}", args.out.display()))?;
    print!("{header}");
    println!("wrote {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
