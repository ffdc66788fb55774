//! The optimisation loop shared by the three models: mini-batches, label-smoothed cross-entropy, Adam or
//! AdamW with an optional cosine schedule and warm-up, gradient clipping, model selection on the
//! validation split, temperature calibration.

use std::cell::RefCell;
use std::time::Instant;

use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::{ParamsAdamW, VarMap};

use super::adam::AdamW;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::Samples;
use crate::progress::Progress;
use crate::recognisers::TrainRng;

/// Optimiser choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimiserKind {
    /// Adam (the paper's), no weight decay.
    Adam,
    /// AdamW with decoupled weight decay.
    Adamw,
}

impl OptimiserKind {
    pub const ALL: [OptimiserKind; 2] = [OptimiserKind::Adam, OptimiserKind::Adamw];

    /// The name in bundle.json and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            OptimiserKind::Adam => "adam",
            OptimiserKind::Adamw => "adamw",
        }
    }
}

/// Learning-rate schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Schedule {
    /// The same rate throughout (the paper's).
    Constant,
    /// Linear warm-up, then cosine decay to zero.
    Cosine,
}

impl Schedule {
    pub const ALL: [Schedule; 2] = [Schedule::Constant, Schedule::Cosine];

    /// The name in bundle.json and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Schedule::Constant => "constant",
            Schedule::Cosine => "cosine",
        }
    }
}

/// Hyperparameters of one optimisation run.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub optimiser: OptimiserKind,
    pub weight_decay: f64,
    pub schedule: Schedule,
    pub warmup_epochs: usize,
    pub label_smoothing: f64,
    /// Stop when validation accuracy has not improved for this many epochs.
    pub patience: Option<usize>,
    /// Clip the global gradient norm to this value.
    pub grad_clip: Option<f64>,
    /// Keep an exponential moving average of the weights over about this many epochs of steps, and
    /// validate, select and return the average instead of the raw weights (`None`: the raw weights).
    pub ema_epochs: Option<f64>,
    pub seed: u64,
    /// Where the epochs are reported (one task per model, named after it).
    pub progress: Progress,
}

/// One line of the training log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    pub epoch: usize,
    /// Training samples of the epoch (clips and idle windows, or frames).
    pub samples: usize,
    pub lr: f64,
    pub train_loss: f64,
    pub train_accuracy: f64,
    pub val_loss: f64,
    pub val_accuracy: f64,
    /// Wall time of the whole epoch, and of its three parts: the epoch's (augmented) samples, the
    /// optimisation steps (forward, backward, optimiser; what a PyTorch epoch loop times) and validation.
    pub seconds: f64,
    pub data_seconds: f64,
    pub step_seconds: f64,
    pub val_seconds: f64,
}

/// What a run produced. The model's variables hold the selected (best-validation) weights afterwards.
#[derive(Debug, Clone)]
pub struct FitResult {
    pub log: Vec<EpochLog>,
    pub best_epoch: usize,
    pub best_val_accuracy: f64,
    pub seconds: f64,
}

/// Anything trainable: logits (B, C) from a batch tensor, dropout when `rng` is given.
pub trait Trainable {
    fn logits(&self, x: &Tensor, rng: Option<&TrainRng>) -> candle_core::Result<Tensor>;
    /// Per-sample tensor shape (without the batch dimension).
    fn sample_shape(&self) -> Vec<usize>;
}

/// `log_softmax` with a detached max (see `nn::softmax_last_dim`).
fn log_softmax(x: &Tensor) -> candle_core::Result<Tensor> {
    let max = x.max_keepdim(D::Minus1)?.detach();
    let s = x.broadcast_sub(&max)?;
    s.broadcast_sub(&s.exp()?.sum_keepdim(D::Minus1)?.log()?)
}

/// Mean label-smoothed cross-entropy (PyTorch semantics: the smoothing mass spread over all classes).
pub fn cross_entropy(logits: &Tensor, y: &Tensor, smoothing: f64) -> candle_core::Result<Tensor> {
    let lp = log_softmax(logits)?;
    let nll = lp.gather(&y.unsqueeze(1)?, 1)?.squeeze(1)?.neg()?.mean_all()?;
    if smoothing <= 0.0 {
        return Ok(nll);
    }
    let uniform = (lp.mean(D::Minus1)?.neg()?.mean_all()? * smoothing)?;
    (nll * (1.0 - smoothing))? + uniform
}

fn batch_tensor(
    s: &Samples,
    idx: &[usize],
    shape: &[usize],
    dev: &Device,
) -> candle_core::Result<(Tensor, Tensor)> {
    let mut x = Vec::with_capacity(idx.len() * s.len);
    let mut y = Vec::with_capacity(idx.len());
    for &i in idx {
        x.extend_from_slice(&s.x[i * s.len..(i + 1) * s.len]);
        y.push(s.y[i]);
    }
    let mut dims = vec![idx.len()];
    dims.extend_from_slice(shape);
    Ok((
        Tensor::from_vec(x, dims, dev)?,
        Tensor::from_vec(y, idx.len(), dev)?,
    ))
}

/// Logits of every sample, in inference mode, in batches. Row-major (n, classes).
pub fn predict_all(
    model: &dyn Trainable,
    s: &Samples,
    batch: usize,
    dev: &Device,
) -> candle_core::Result<Vec<f32>> {
    let shape = model.sample_shape();
    let mut out = Vec::new();
    let idx: Vec<usize> = (0..s.n()).collect();
    for chunk in idx.chunks(batch.max(1)) {
        let (x, _) = batch_tensor(s, chunk, &shape, dev)?;
        out.extend(model.logits(&x, None)?.flatten_all()?.to_vec1::<f32>()?);
    }
    Ok(out)
}

/// Accuracy and mean NLL of logits (divided by `temperature`) against labels.
pub fn score(logits: &[f32], y: &[u32], temperature: f32) -> (f64, f64) {
    if y.is_empty() {
        return (0.0, 0.0);
    }
    let c = logits.len() / y.len();
    let (mut correct, mut nll) = (0usize, 0f64);
    for (row, &label) in logits.chunks_exact(c).zip(y) {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let arg = row.iter().position(|v| *v == max).unwrap_or(0);
        correct += usize::from(arg == label as usize);
        let lse: f64 = row
            .iter()
            .map(|v| (((v - max) / temperature) as f64).exp())
            .sum::<f64>()
            .ln();
        nll += lse - ((row[label as usize] - max) / temperature) as f64;
    }
    (correct as f64 / y.len() as f64, nll / y.len() as f64)
}

/// The temperature minimising validation NLL (golden-section search on log T in [-3, 3]); 1.0 without
/// validation data.
pub fn fit_temperature(logits: &[f32], y: &[u32]) -> f32 {
    if y.is_empty() {
        return 1.0;
    }
    let f = |log_t: f64| score(logits, y, log_t.exp() as f32).1;
    let (mut a, mut b) = (-3.0f64, 3.0f64);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..60 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if f(c) < f(d) { b = d } else { a = c }
    }
    ((a + b) / 2.0).exp() as f32
}

fn lr_at(opts: &FitOptions, step: usize, steps_per_epoch: usize) -> f64 {
    match opts.schedule {
        Schedule::Constant => opts.lr,
        Schedule::Cosine => {
            let warm = opts.warmup_epochs * steps_per_epoch;
            let total = (opts.epochs * steps_per_epoch).max(1);
            if step < warm {
                opts.lr * (step + 1) as f64 / warm as f64
            } else {
                let p = (step - warm) as f64 / (total - warm).max(1) as f64;
                opts.lr * 0.5 * (1.0 + (std::f64::consts::PI * p.min(1.0)).cos())
            }
        }
    }
}

fn snapshot(vars: &[(String, Var)]) -> candle_core::Result<Vec<Tensor>> {
    vars.iter().map(|(_, v)| v.as_tensor().copy()).collect()
}

fn restore(vars: &[(String, Var)], values: &[Tensor]) -> candle_core::Result<()> {
    for ((_, v), t) in vars.iter().zip(values) {
        v.set(t)?;
    }
    Ok(())
}

/// Decay of the weight average at optimiser step `step` (0-based) for a horizon of `epochs` epochs of
/// `steps_per_epoch` steps. Early steps average over fewer steps (`(1 + t) / (10 + t)`), so that the
/// average forgets the random initialisation within its first few dozen steps instead of dragging it
/// through the whole horizon.
pub fn ema_decay(epochs: f64, steps_per_epoch: usize, step: usize) -> f64 {
    let horizon = (epochs * steps_per_epoch as f64).max(1.0);
    let warm = (1.0 + step as f64) / (10.0 + step as f64);
    (1.0 - 1.0 / horizon).min(warm).max(0.0)
}

/// `avg <- d * avg + (1 - d) * v`, detached: the average is no part of any gradient graph.
fn ema_update(avg: &mut [Tensor], vars: &[(String, Var)], d: f64) -> candle_core::Result<()> {
    for (a, (_, v)) in avg.iter_mut().zip(vars) {
        *a = (a.affine(d, 0.0)? + v.as_tensor().detach().affine(1.0 - d, 0.0)?)?.detach();
    }
    Ok(())
}

/// Train `model` (whose variables live in `varmap`) for up to `opts.epochs` epochs. `train` is called
/// once per epoch to produce that epoch's (augmented) samples.
pub fn fit(
    model: &dyn Trainable,
    varmap: &VarMap,
    mut train: impl FnMut(usize) -> Samples,
    val: &Samples,
    opts: &FitOptions,
    label: &str,
) -> candle_core::Result<FitResult> {
    let dev = Device::Cpu;
    let mut vars: Vec<(String, Var)> = varmap
        .data()
        .lock()
        .expect("varmap lock")
        .clone()
        .into_iter()
        .collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    let params = ParamsAdamW {
        lr: opts.lr,
        weight_decay: if opts.optimiser == OptimiserKind::Adamw {
            opts.weight_decay
        } else {
            0.0
        },
        ..ParamsAdamW::default()
    };
    let mut opt = AdamW::new(vars.iter().map(|(_, v)| v.clone()).collect(), params);
    let rng = RefCell::new(ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5eed));
    let mut shuffle_rng = ChaCha8Rng::seed_from_u64(opts.seed.wrapping_mul(31).wrapping_add(7));
    let shape = model.sample_shape();
    let pb = opts.progress.start(label, opts.epochs as u64);
    let start = Instant::now();
    let (mut best_acc, mut best_loss, mut best_epoch) = (-1.0f64, f64::INFINITY, 0usize);
    let mut best = snapshot(&vars)?;
    let mut avg = opts.ema_epochs.map(|_| snapshot(&vars)).transpose()?;
    let mut log = Vec::new();
    let mut step = 0usize;
    for epoch in 1..=opts.epochs {
        let t0 = Instant::now();
        let samples = train(epoch);
        let data_seconds = t0.elapsed().as_secs_f64();
        let t_steps = Instant::now();
        let mut idx: Vec<usize> = (0..samples.n()).collect();
        idx.shuffle(&mut shuffle_rng);
        let steps = samples.n().div_ceil(opts.batch.max(1));
        let (mut loss_sum, mut correct, mut seen) = (0f64, 0usize, 0usize);
        let mut lr = opts.lr;
        for chunk in idx.chunks(opts.batch.max(1)) {
            lr = lr_at(opts, step, steps);
            opt.set_learning_rate(lr);
            let (x, y) = batch_tensor(&samples, chunk, &shape, &dev)?;
            let logits = model.logits(&x, Some(&rng))?;
            let loss = cross_entropy(&logits, &y, opts.label_smoothing)?;
            let mut grads = loss.backward()?;
            if let Some(max_norm) = opts.grad_clip {
                let mut sq = 0f64;
                for (_, v) in &vars {
                    if let Some(g) = grads.get(v.as_tensor()) {
                        sq += g.sqr()?.sum_all()?.to_dtype(DType::F64)?.to_scalar::<f64>()?;
                    }
                }
                let norm = sq.sqrt();
                if norm > max_norm {
                    for (_, v) in &vars {
                        if let Some(g) = grads.remove(v.as_tensor()) {
                            grads.insert(v.as_tensor(), (g * (max_norm / norm))?);
                        }
                    }
                }
            }
            opt.step(&grads)?;
            if let (Some(avg), Some(epochs)) = (avg.as_mut(), opts.ema_epochs) {
                ema_update(avg, &vars, ema_decay(epochs, steps, step))?;
            }
            loss_sum += loss.to_scalar::<f32>()? as f64 * chunk.len() as f64;
            let pred = logits.argmax(D::Minus1)?.to_vec1::<u32>()?;
            correct += pred
                .iter()
                .zip(y.to_vec1::<u32>()?)
                .filter(|(p, t)| **p == *t)
                .count();
            seen += chunk.len();
            step += 1;
        }
        let step_seconds = t_steps.elapsed().as_secs_f64();
        let t_val = Instant::now();
        // The average is what is validated and kept; the raw weights go on training.
        let raw = avg
            .as_ref()
            .map(|a| {
                let raw = snapshot(&vars)?;
                restore(&vars, a)?;
                Ok::<_, candle_core::Error>(raw)
            })
            .transpose()?;
        let (val_acc, val_loss) = if val.n() > 0 {
            let logits = predict_all(model, val, 256, &dev)?;
            score(&logits, &val.y, 1.0)
        } else {
            (correct as f64 / seen.max(1) as f64, loss_sum / seen.max(1) as f64)
        };
        let entry = EpochLog {
            epoch,
            samples: seen,
            lr,
            train_loss: loss_sum / seen.max(1) as f64,
            train_accuracy: correct as f64 / seen.max(1) as f64,
            val_loss,
            val_accuracy: val_acc,
            seconds: t0.elapsed().as_secs_f64(),
            data_seconds,
            step_seconds,
            val_seconds: t_val.elapsed().as_secs_f64(),
        };
        if val_acc > best_acc || (val_acc == best_acc && val_loss < best_loss) {
            best_acc = val_acc;
            best_loss = val_loss;
            best_epoch = epoch;
            best = snapshot(&vars)?;
        }
        if let Some(raw) = raw {
            restore(&vars, &raw)?;
        }
        pb.message(&format!(
            "loss {:.3} val acc {:.3} (best {:.3} @{})",
            entry.train_loss, val_acc, best_acc, best_epoch
        ));
        pb.advance(1);
        log.push(entry);
        if let Some(p) = opts.patience
            && epoch - best_epoch >= p
        {
            break;
        }
    }
    drop(pb);
    restore(&vars, &best)?;
    Ok(FitResult {
        log,
        best_epoch,
        best_val_accuracy: best_acc.max(0.0),
        seconds: start.elapsed().as_secs_f64(),
    })
}
