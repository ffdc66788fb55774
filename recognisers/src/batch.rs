//! Batch inference over arrays of windows or frames (`diverlink predict`, evaluation scripts).

use super::{Bundle, ModelKind, RecogniserError};
use diverlink_keypoints::Frame;

/// Why a batch could not be run.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error("the bundle has no {0}")]
    NoModel(ModelKind),
    #[error("input shape {shape:?} does not fit the {model}: expected {expected}")]
    Shape {
        shape: Vec<usize>,
        model: ModelKind,
        expected: String,
    },
    #[error("--normalise was asked for but the bundle carries no normalisation statistics")]
    NoNormaliser,
    #[error("sample {sample}, frame {frame}: {reason}")]
    Frame {
        sample: usize,
        frame: usize,
        reason: String,
    },
    #[error(transparent)]
    Recogniser(#[from] RecogniserError),
}

/// Raw logits (N x classes, row-major) of `model` for `x` of shape `shape`: (N, T, F) windows for a
/// sequence model, (N, F) frames for the MLP. With `normalise`, each frame is first standardised with the
/// bundle's statistics (missing parts, all zeros, stay zero).
pub fn logits(
    bundle: &Bundle,
    model: ModelKind,
    x: &[f32],
    shape: &[usize],
    normalise: bool,
) -> Result<(Vec<f32>, usize), BatchError> {
    let f = bundle.layout().len();
    let t = bundle.window_len();
    let (n, per) = match (model, shape) {
        (ModelKind::Mlp, [n, ff]) if *ff == f => (*n, f),
        (ModelKind::Sttr | ModelKind::Lstm, [n, tt, ff]) if *tt == t && *ff == f => (*n, t * f),
        _ => {
            let expected = if model == ModelKind::Mlp {
                format!("(N, {f})")
            } else {
                format!("(N, {t}, {f})")
            };
            return Err(BatchError::Shape {
                shape: shape.to_vec(),
                model,
                expected,
            });
        }
    };
    let mut input = x.to_vec();
    if normalise {
        let norm = bundle.normaliser().ok_or(BatchError::NoNormaliser)?;
        for (i, chunk) in input.chunks_exact_mut(f).enumerate() {
            let frame = Frame::from_f32(chunk).map_err(|e| BatchError::Frame {
                sample: i * f / per,
                frame: (i * f % per) / f,
                reason: e.to_string(),
            })?;
            norm.apply_into(&frame, chunk);
        }
    }
    let classes;
    let mut out;
    if model == ModelKind::Mlp {
        let mut m = bundle.mlp().ok_or(BatchError::NoModel(model))?;
        classes = m.num_classes();
        out = vec![0f32; n * classes];
        for (xi, oi) in input.chunks_exact(per).zip(out.chunks_exact_mut(classes)) {
            m.logits_into(xi, oi)?;
        }
    } else {
        let mut m = bundle.sequence(model).ok_or(BatchError::NoModel(model))?;
        classes = m.num_classes();
        out = vec![0f32; n * classes];
        for (xi, oi) in input.chunks_exact(per).zip(out.chunks_exact_mut(classes)) {
            m.logits_into(xi, oi)?;
        }
    }
    Ok((out, classes))
}
