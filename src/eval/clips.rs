//! The clip protocol: every model of a bundle and the fused engine classify each test clip once.
//!
//! The ST-TR, the pooled MLP and the fusion come from [`Engine::classify_clip`], so that "ST-TR alone"
//! and "MLP alone" are exactly the inputs the arbiter sees. The LSTM baseline is not part of the engine;
//! it runs here on the clip's last window, normalised with the bundle's statistics.

use std::collections::BTreeMap;

use serde::Serialize;

use super::EvalError;
use super::metrics::{Confusion, argmax};
use super::report::Model;
use crate::config::Config;
use crate::engine::Engine;
use crate::gesture::Gesture;
use crate::keypoints::{Frame, Layout, Normaliser};
use crate::recognisers::{Bundle, ModelKind, SequenceClassifier};
use crate::sdg11::Clip;

/// The LSTM with what it needs to run on its own.
struct LstmPart {
    model: Box<dyn SequenceClassifier>,
    normaliser: Normaliser,
    classes: Vec<Gesture>,
    window: usize,
    buf: Vec<f32>,
    logits: Vec<f32>,
}

/// Classifies clips with every model a bundle has, plus the fused engine.
pub struct ClipEvaluator {
    engine: Engine,
    lstm: Option<LstmPart>,
    models: Vec<Model>,
    layout: Layout,
}

/// One clip's truth and each model's answer (a line of `--predictions`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClipOutcome {
    pub run: usize,
    pub clip: String,
    pub truth: Gesture,
    pub predicted: BTreeMap<Model, Gesture>,
}

/// The class a probability vector over [`Gesture::ALL`] votes for; `None` when it holds no evidence
/// (the engine gives all zeros for a model that could not run, e.g. an MLP with no hand in any frame).
pub fn decide(probs: &[f32]) -> Gesture {
    if probs.iter().all(|p| *p <= 0.0 || p.is_nan()) {
        return Gesture::None;
    }
    argmax(probs)
        .and_then(Gesture::from_index)
        .unwrap_or(Gesture::None)
}

impl ClipEvaluator {
    pub fn new(bundle: &Bundle, config: Config) -> Result<ClipEvaluator, EvalError> {
        let engine = Engine::new(bundle, config)?;
        let mut models = Vec::new();
        let (sttr, mlp) = (bundle.has(ModelKind::Sttr), bundle.has(ModelKind::Mlp));
        if sttr {
            models.push(Model::Sttr);
        }
        if mlp {
            models.push(Model::Mlp);
        }
        let lstm = match bundle.lstm() {
            Some(model) => {
                models.push(Model::Lstm);
                let classes = bundle
                    .model_classes(ModelKind::Lstm)
                    .map(<[Gesture]>::to_vec)
                    .unwrap_or_default();
                let normaliser = bundle
                    .normaliser()
                    .cloned()
                    .unwrap_or_else(|| Normaliser::identity(bundle.layout()));
                let window = model.window_len();
                let n = model.num_classes();
                Some(LstmPart {
                    buf: vec![0.0; window * bundle.layout().len()],
                    logits: vec![0.0; n],
                    model,
                    normaliser,
                    classes,
                    window,
                })
            }
            None => None,
        };
        if sttr && mlp {
            models.push(Model::Fused);
        }
        if models.is_empty() {
            return Err(EvalError::NoModels(bundle.dir.display().to_string()));
        }
        Ok(ClipEvaluator {
            engine,
            lstm,
            models,
            layout: bundle.layout(),
        })
    }

    /// The models this evaluator answers for, in report order.
    pub fn models(&self) -> &[Model] {
        &self.models
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Each model's answer for one clip.
    pub fn classify(&mut self, clip: &str, frames: &[Frame]) -> Result<BTreeMap<Model, Gesture>, EvalError> {
        let converted;
        let frames = match frames.first().map(Frame::layout) {
            Some(l) if l == self.layout => frames,
            Some(Layout::Holistic) if self.layout == Layout::Hands => {
                converted = frames.iter().map(Frame::to_hands).collect::<Vec<_>>();
                &converted[..]
            }
            Some(l) => {
                return Err(EvalError::Layout {
                    clip: clip.to_string(),
                    found: l.name(),
                    expected: self.layout.name(),
                });
            }
            None => return Err(EvalError::EmptyClip(clip.to_string())),
        };
        let scores = self.engine.classify_clip(frames)?;
        let mut out = BTreeMap::new();
        for m in &self.models {
            let g = match m {
                Model::Sttr => decide(&scores.sttr),
                Model::Mlp => decide(&scores.mlp),
                Model::Fused => decide(&scores.fused),
                Model::Lstm => match &mut self.lstm {
                    Some(l) => l.classify(frames).map_err(|e| EvalError::Lstm(e.to_string()))?,
                    None => continue,
                },
            };
            out.insert(*m, g);
        }
        Ok(out)
    }
}

impl LstmPart {
    /// The clip's last `window` frames (front-padded with zeros, like the engine does for the ST-TR).
    fn classify(&mut self, frames: &[Frame]) -> Result<Gesture, crate::recognisers::RecogniserError> {
        let f = self.normaliser.layout.len();
        self.buf.fill(0.0);
        let tail = &frames[frames.len().saturating_sub(self.window)..];
        let pad = self.window - tail.len();
        for (i, frame) in tail.iter().enumerate() {
            self.normaliser
                .apply_into(frame, &mut self.buf[(pad + i) * f..(pad + i + 1) * f]);
        }
        self.model.logits_into(&self.buf, &mut self.logits)?;
        Ok(argmax(&self.logits)
            .and_then(|i| self.classes.get(i).copied())
            .unwrap_or(Gesture::None))
    }
}

/// Confusion matrices per model over a set of clips, and every clip's outcome.
pub struct ClipResults {
    pub confusion: BTreeMap<Model, Confusion>,
    pub outcomes: Vec<ClipOutcome>,
}

/// Classify `clips` with every model; `tick` is called once per clip (progress).
pub fn evaluate(
    eval: &mut ClipEvaluator,
    clips: &[&Clip],
    run: usize,
    mut tick: impl FnMut(),
) -> Result<ClipResults, EvalError> {
    let mut confusion: BTreeMap<Model, Confusion> =
        eval.models().iter().map(|m| (*m, Confusion::new())).collect();
    let mut outcomes = Vec::with_capacity(clips.len());
    for clip in clips {
        let predicted = eval.classify(&clip.path, &clip.frames)?;
        for (m, g) in &predicted {
            if let Some(c) = confusion.get_mut(m) {
                c.add(clip.label, *g);
            }
        }
        outcomes.push(ClipOutcome {
            run,
            clip: clip.path.clone(),
            truth: clip.label,
            predicted,
        });
        tick();
    }
    Ok(ClipResults { confusion, outcomes })
}

/// [`evaluate`] split over the rayon threads, one evaluator (engine and models) per chunk of clips.
/// The result is identical to the sequential one, in the same clip order.
pub fn evaluate_parallel(
    bundle: &Bundle,
    config: &Config,
    clips: &[&Clip],
    run: usize,
    tick: &(dyn Fn() + Sync),
) -> Result<ClipResults, EvalError> {
    use rayon::prelude::*;
    let threads = rayon::current_num_threads().max(1);
    let chunk = clips.len().div_ceil(threads).max(1);
    let parts: Vec<ClipResults> = clips
        .par_chunks(chunk)
        .map(|part| {
            let mut eval = ClipEvaluator::new(bundle, config.clone())?;
            evaluate(&mut eval, part, run, tick)
        })
        .collect::<Result<_, _>>()?;
    let mut out = ClipResults {
        confusion: BTreeMap::new(),
        outcomes: Vec::with_capacity(clips.len()),
    };
    for part in parts {
        for (m, c) in part.confusion {
            out.confusion.entry(m).or_default().merge(&c);
        }
        out.outcomes.extend(part.outcomes);
    }
    if out.confusion.is_empty() {
        // No clips: still name the models, with empty matrices.
        let eval = ClipEvaluator::new(bundle, config.clone())?;
        out.confusion = eval.models().iter().map(|m| (*m, Confusion::new())).collect();
    }
    Ok(out)
}
