//! `diverlink predict`: windows or frames from .npy to raw logits .npy.

use super::choice::named;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use candle_core::{DType, Device, Tensor};
use diverlink::recognisers::{Bundle, ModelKind, batch};

#[derive(clap::Args)]
pub struct Args {
    /// Bundle directory (default: the committed default bundle).
    #[arg(long)]
    bundle: Option<PathBuf>,
    /// (N, 60, F) windows for a sequence model or (N, F) frames for the MLP, any float dtype.
    #[arg(long)]
    input: PathBuf,
    /// Where to write the raw logits, float32 (N, classes).
    #[arg(long)]
    out: PathBuf,
    /// Model to run (default: the MLP for 2-D input; for 3-D input the ST-TR, or the LSTM when the bundle
    /// has no ST-TR). Safetensors and ONNX models run alike.
    #[arg(long, value_parser = named::<ModelKind>())]
    model: Option<ModelKind>,
    /// Standardise the input with the bundle's statistics first (otherwise it must be normalised already).
    #[arg(long)]
    normalise: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let dir = args.bundle.clone().unwrap_or_else(diverlink::default_bundle_dir);
    let bundle = Bundle::load(&dir)?;
    let x = Tensor::read_npy(&args.input)
        .with_context(|| format!("reading {} (expected a float .npy array)", args.input.display()))?;
    let shape = x.dims().to_vec();
    let model = args.model.unwrap_or(if shape.len() == 2 {
        ModelKind::Mlp
    } else if !bundle.has(ModelKind::Sttr) && bundle.has(ModelKind::Lstm) {
        ModelKind::Lstm
    } else {
        ModelKind::Sttr
    });
    let values = x
        .to_dtype(DType::F32)
        .and_then(|t| t.flatten_all())
        .and_then(|t| t.to_vec1::<f32>())
        .with_context(|| format!("{}: cannot convert to float32", args.input.display()))?;
    let (logits, classes) = batch::logits(&bundle, model, &values, &shape, args.normalise)
        .with_context(|| format!("{} with {}", args.input.display(), dir.display()))?;
    let n = logits.len() / classes.max(1);
    Tensor::from_vec(logits, (n, classes), &Device::Cpu)?
        .write_npy(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!(
        "predict: {n} x {classes} logits ({model}, {}) -> {}",
        bundle.format(model).map_or("absent", |f| f.name()),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
