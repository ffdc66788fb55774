//! `diverlink import-onnx`: an exported ONNX classifier (e.g. `torch.onnx.export`) into a bundle, run
//! by ONNX Runtime wherever a built-in model would run (needs the `onnx` feature).

use super::choice::named;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use diverlink::recognisers::torch_import::{self, OnnxImportOptions};
use diverlink::recognisers::{Bundle, ModelKind};

#[derive(clap::Args)]
#[command(
    after_help = "The graph must take one float32 input, (N, WINDOW, FEATURES) for a sequence model or \
                  (N, FEATURES) for the MLP, and give (N, classes) logits as its first output. The bundle \
                  holds a copy of it as <model>.onnx; loading checks the shapes and runs it once."
)]
pub struct Args {
    /// The ONNX graph.
    #[arg(long)]
    model: PathBuf,
    /// Which model of the bundle it is: a sequence model (sttr, lstm) or the per-frame mlp.
    #[arg(long, value_parser = named::<ModelKind>(), default_value = "sttr")]
    kind: ModelKind,
    /// Values per frame: 225 (holistic) or 126 (hands).
    #[arg(long)]
    features: usize,
    /// Frames per window (sequence models).
    #[arg(long, default_value_t = 60)]
    window: usize,
    /// Output classes, 11 or 12 (the first of the gesture order, None last); default: the graph's output
    /// width.
    #[arg(long)]
    classes: Option<usize>,
    /// Normalisation statistics (.npz with arrays `mu` and `std`).
    #[arg(long)]
    norm: Option<PathBuf>,
    /// Calibration temperature to record, when fitted elsewhere (`diverlink tune` can also fit one into
    /// the engine config).
    #[arg(long, default_value_t = 1.0)]
    temperature: f32,
    /// Bundle directory to write.
    #[arg(long)]
    out: PathBuf,
    /// Add the model to the existing bundle OUT (replacing that model, of either format) instead of
    /// writing a new bundle: e.g. an ONNX MLP next to an ONNX ST-TR. Layout and window must agree; the
    /// bundle keeps its normalisation statistics.
    #[arg(long, conflicts_with = "norm")]
    add: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (layout, norm) = super::import_torch::layout_and_norm(args.features, args.norm.as_deref())?;
    let opts = OnnxImportOptions {
        kind: args.kind,
        features: args.features,
        window: args.window,
        classes: args.classes,
        temperature: args.temperature,
    };
    let mut meta = torch_import::import_onnx(&args.model, &opts, norm)?;
    let mut weights = BTreeMap::new();
    if args.add {
        let existing = Bundle::load(&args.out)?;
        meta = torch_import::merge_onnx(&args.out, &existing.meta, meta)?;
        for kind in ModelKind::ALL {
            if let (Some(w), Some(_)) = (existing.weights(kind), meta.entry(kind)) {
                weights.insert(kind, w.clone());
            }
        }
    }
    Bundle::write_with_onnx(
        &args.out,
        &meta,
        &weights,
        &torch_import::onnx_graphs(args.kind, &args.model),
    )?;
    let bundle = Bundle::load(&args.out)?;
    let what = format!("ONNX, as the {}", args.kind.name());
    let classes = bundle.model_classes(args.kind).map_or(0, <[_]>::len);
    super::import_torch::report_import(&args.model, &what, classes, layout, &bundle);
    Ok(ExitCode::SUCCESS)
}
