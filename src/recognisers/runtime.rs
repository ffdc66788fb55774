//! Batch-1 inference without candle: the same arithmetic as the candle models, written out over
//! preallocated buffers, so that a call allocates nothing and pays no per-op dispatch. candle stays the
//! reference; tests check that both agree.

use super::config::{LstmConfig, MlpConfig, Pooling, SttrConfig, positional_encoding};
use super::kernels::{self, Mat, layer_norm, linear, matmul, relu, softmax_rows};
use super::weights::{Weights, WeightsError};
use super::{FrameClassifier, RecogniserError, SequenceClassifier};
use crate::keypoints::Layout;

fn check_len(found: usize, expected: usize, what: &'static str) -> Result<(), RecogniserError> {
    if found != expected {
        return Err(RecogniserError::InputShape {
            expected,
            found,
            what,
        });
    }
    Ok(())
}

fn layout_of(features: usize) -> Layout {
    // Bundles are validated to have 225 or 126 features before a runner is built.
    Layout::from_len(features).unwrap_or(Layout::Holistic)
}

#[derive(Clone)]
struct LayerW {
    in_wt: Vec<f32>,
    in_b: Vec<f32>,
    out_wt: Vec<f32>,
    out_b: Vec<f32>,
    l1_wt: Vec<f32>,
    l1_b: Vec<f32>,
    l2_wt: Vec<f32>,
    l2_b: Vec<f32>,
    n1: (Vec<f32>, Vec<f32>),
    n2: (Vec<f32>, Vec<f32>),
}

/// The ST-TR for one window at a time.
#[derive(Clone)]
pub struct SttrRunner {
    cfg: SttrConfig,
    input_wt: Vec<f32>,
    input_b: Vec<f32>,
    cls: Option<Vec<f32>>,
    pe: Vec<f32>,
    layers: Vec<LayerW>,
    final_norm: Option<(Vec<f32>, Vec<f32>)>,
    fc_wt: Vec<f32>,
    fc_b: Vec<f32>,
    // Scratch, sized once.
    h: Vec<f32>,
    src: Vec<f32>,
    qkv: Vec<f32>,
    kt: Vec<f32>,
    scores: Vec<f32>,
    att: Vec<f32>,
    proj: Vec<f32>,
    ff: Vec<f32>,
    pooled: Vec<f32>,
}

impl SttrRunner {
    /// Build from checked weights (see [`SttrConfig::params`]).
    pub fn new(cfg: &SttrConfig, w: &Weights) -> Result<SttrRunner, WeightsError> {
        w.check(&cfg.params(), "ST-TR", |_| false)?;
        let (d, t) = (cfg.d_model, cfg.tokens());
        let layers = (0..cfg.layers)
            .map(|l| {
                let n = |s: &str| format!("transformer_encoder.layers.{l}.{s}");
                LayerW {
                    in_wt: w.get_t(&n("self_attn.in_proj_weight")),
                    in_b: w.get(&n("self_attn.in_proj_bias")).to_vec(),
                    out_wt: w.get_t(&n("self_attn.out_proj.weight")),
                    out_b: w.get(&n("self_attn.out_proj.bias")).to_vec(),
                    l1_wt: w.get_t(&n("linear1.weight")),
                    l1_b: w.get(&n("linear1.bias")).to_vec(),
                    l2_wt: w.get_t(&n("linear2.weight")),
                    l2_b: w.get(&n("linear2.bias")).to_vec(),
                    n1: (
                        w.get(&n("norm1.weight")).to_vec(),
                        w.get(&n("norm1.bias")).to_vec(),
                    ),
                    n2: (
                        w.get(&n("norm2.weight")).to_vec(),
                        w.get(&n("norm2.bias")).to_vec(),
                    ),
                }
            })
            .collect();
        Ok(SttrRunner {
            input_wt: w.get_t("input_proj.weight"),
            input_b: w.get("input_proj.bias").to_vec(),
            cls: (cfg.pooling == Pooling::Cls).then(|| w.get("cls_token").to_vec()),
            pe: positional_encoding(t, d),
            layers,
            final_norm: cfg.final_norm.then(|| {
                (
                    w.get("transformer_encoder.norm.weight").to_vec(),
                    w.get("transformer_encoder.norm.bias").to_vec(),
                )
            }),
            fc_wt: w.get_t("fc_out.weight"),
            fc_b: w.get("fc_out.bias").to_vec(),
            h: vec![0.0; t * d],
            src: vec![0.0; t * d],
            qkv: vec![0.0; t * 3 * d],
            kt: vec![0.0; d * t],
            scores: vec![0.0; t * t],
            att: vec![0.0; t * d],
            proj: vec![0.0; t * d],
            ff: vec![0.0; t * cfg.ff],
            pooled: vec![0.0; d],
            cfg: cfg.clone(),
        })
    }

    pub fn config(&self) -> &SttrConfig {
        &self.cfg
    }

    /// Self-attention of `self.src` into `self.proj` (after the output projection).
    fn attention(&mut self, l: usize) {
        let (d, t, heads) = (self.cfg.d_model, self.cfg.tokens(), self.cfg.heads);
        let dk = d / heads;
        let lw = &self.layers[l];
        linear(&self.src, t, &lw.in_wt, &lw.in_b, &mut self.qkv);
        let scale = 1.0 / (dk as f32).sqrt();
        for hh in 0..heads {
            let (q0, k0, v0) = (hh * dk, d + hh * dk, 2 * d + hh * dk);
            for r in 0..t {
                for c in 0..dk {
                    self.kt[c * t + r] = self.qkv[r * 3 * d + k0 + c];
                }
            }
            let q = Mat {
                data: &self.qkv[q0..],
                rows: t,
                cols: dk,
                stride: 3 * d,
            };
            matmul(
                q,
                Mat::new(&self.kt[..dk * t], dk, t),
                None,
                &mut self.scores,
                t,
                false,
            );
            self.scores.iter_mut().for_each(|s| *s *= scale);
            softmax_rows(&mut self.scores, t);
            let v = Mat {
                data: &self.qkv[v0..],
                rows: t,
                cols: dk,
                stride: 3 * d,
            };
            matmul(
                Mat::new(&self.scores, t, t),
                v,
                None,
                &mut self.att[hh * dk..],
                d,
                false,
            );
        }
        linear(&self.att, t, &lw.out_wt, &lw.out_b, &mut self.proj);
    }

    fn feed_forward_add(&mut self, l: usize, input_is_src: bool) {
        let t = self.cfg.tokens();
        let lw = &self.layers[l];
        let input = if input_is_src { &self.src } else { &self.h };
        linear(input, t, &lw.l1_wt, &lw.l1_b, &mut self.ff);
        relu(&mut self.ff);
        let k = self.cfg.ff;
        matmul(
            Mat::new(&self.ff, t, k),
            Mat::new(&lw.l2_wt, k, self.cfg.d_model),
            Some(&lw.l2_b),
            &mut self.h,
            self.cfg.d_model,
            true,
        );
    }

    fn forward(&mut self, window: &[f32], out: &mut [f32]) {
        let (d, eps) = (self.cfg.d_model, self.cfg.layer_norm_eps);
        let off = usize::from(self.cls.is_some());
        let t = self.cfg.tokens();
        if let Some(cls) = &self.cls {
            self.h[..d].copy_from_slice(cls);
        }
        linear(
            window,
            self.cfg.window,
            &self.input_wt,
            &self.input_b,
            &mut self.h[off * d..],
        );
        for (h, p) in self.h.iter_mut().zip(&self.pe) {
            *h += p;
        }
        for l in 0..self.layers.len() {
            if self.cfg.norm_first {
                self.src.copy_from_slice(&self.h);
                let (w, b) = &self.layers[l].n1;
                layer_norm(&mut self.src, w, b, eps);
                self.attention(l);
                self.h.iter_mut().zip(&self.proj).for_each(|(h, p)| *h += p);
                self.src.copy_from_slice(&self.h);
                let (w, b) = &self.layers[l].n2;
                layer_norm(&mut self.src, w, b, eps);
                self.feed_forward_add(l, true);
            } else {
                self.src.copy_from_slice(&self.h);
                self.attention(l);
                self.h.iter_mut().zip(&self.proj).for_each(|(h, p)| *h += p);
                let (w, b) = &self.layers[l].n1;
                layer_norm(&mut self.h, w, b, eps);
                self.feed_forward_add(l, false);
                let (w, b) = &self.layers[l].n2;
                layer_norm(&mut self.h, w, b, eps);
            }
        }
        if let Some((w, b)) = &self.final_norm {
            layer_norm(&mut self.h, w, b, eps);
        }
        match self.cfg.pooling {
            Pooling::Mean => {
                self.pooled.fill(0.0);
                for row in self.h[off * d..].chunks_exact(d) {
                    self.pooled.iter_mut().zip(row).for_each(|(p, v)| *p += v);
                }
                let inv = 1.0 / (t - off) as f32;
                self.pooled.iter_mut().for_each(|p| *p *= inv);
            }
            Pooling::Cls => self.pooled.copy_from_slice(&self.h[..d]),
        }
        linear(&self.pooled, 1, &self.fc_wt, &self.fc_b, out);
    }
}

impl SequenceClassifier for SttrRunner {
    fn layout(&self) -> Layout {
        layout_of(self.cfg.features)
    }
    fn window_len(&self) -> usize {
        self.cfg.window
    }
    fn num_classes(&self) -> usize {
        self.cfg.classes
    }
    fn logits_into(&mut self, window: &[f32], out: &mut [f32]) -> Result<(), RecogniserError> {
        check_len(
            window.len(),
            self.cfg.window * self.cfg.features,
            "ST-TR window (frames x features)",
        )?;
        check_len(out.len(), self.cfg.classes, "ST-TR logits")?;
        self.forward(window, out);
        Ok(())
    }
}

/// The per-frame MLP for one frame at a time.
#[derive(Clone)]
pub struct MlpRunner {
    cfg: MlpConfig,
    widths: Vec<usize>,
    layers: Vec<(Vec<f32>, Vec<f32>)>,
    a: Vec<f32>,
    b: Vec<f32>,
}

impl MlpRunner {
    pub fn new(cfg: &MlpConfig, w: &Weights) -> Result<MlpRunner, WeightsError> {
        w.check(&cfg.params(), "MLP", |_| false)?;
        let n = cfg.widths().len() - 1;
        let layers = (0..n)
            .map(|i| {
                (
                    w.get_t(&format!("layers.{i}.weight")),
                    w.get(&format!("layers.{i}.bias")).to_vec(),
                )
            })
            .collect();
        let widest = cfg.widths().into_iter().max().unwrap_or(1);
        Ok(MlpRunner {
            cfg: cfg.clone(),
            widths: cfg.widths(),
            layers,
            a: vec![0.0; widest],
            b: vec![0.0; widest],
        })
    }
}

impl FrameClassifier for MlpRunner {
    fn layout(&self) -> Layout {
        layout_of(self.cfg.features)
    }
    fn num_classes(&self) -> usize {
        self.cfg.classes
    }
    fn logits_into(&mut self, frame: &[f32], out: &mut [f32]) -> Result<(), RecogniserError> {
        check_len(frame.len(), self.cfg.features, "MLP frame")?;
        check_len(out.len(), self.cfg.classes, "MLP logits")?;
        let widths = &self.widths;
        let last = self.layers.len() - 1;
        self.a[..frame.len()].copy_from_slice(frame);
        for (i, (wt, b)) in self.layers.iter().enumerate() {
            let (k, n) = (widths[i], widths[i + 1]);
            if i == last {
                linear(&self.a[..k], 1, wt, b, out);
            } else {
                linear(&self.a[..k], 1, wt, b, &mut self.b[..n]);
                relu(&mut self.b[..n]);
                std::mem::swap(&mut self.a, &mut self.b);
            }
        }
        Ok(())
    }
}

/// The LSTM baseline for one window at a time.
#[derive(Clone)]
pub struct LstmRunner {
    cfg: LstmConfig,
    /// Per layer: W_ih^T, W_hh^T, b_ih + b_hh.
    layers: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)>,
    fc_wt: Vec<f32>,
    fc_b: Vec<f32>,
    input: Vec<f32>,
    gates: Vec<f32>,
    seq: Vec<f32>,
    h: Vec<f32>,
    c: Vec<f32>,
}

impl LstmRunner {
    pub fn new(cfg: &LstmConfig, w: &Weights) -> Result<LstmRunner, WeightsError> {
        w.check(&cfg.params(), "LSTM", |_| false)?;
        let layers = (0..cfg.layers)
            .map(|l| {
                let bias: Vec<f32> = w
                    .get(&format!("lstm.bias_ih_l{l}"))
                    .iter()
                    .zip(w.get(&format!("lstm.bias_hh_l{l}")))
                    .map(|(a, b)| a + b)
                    .collect();
                (
                    w.get_t(&format!("lstm.weight_ih_l{l}")),
                    w.get_t(&format!("lstm.weight_hh_l{l}")),
                    bias,
                )
            })
            .collect();
        let (t, h) = (cfg.window, cfg.hidden);
        Ok(LstmRunner {
            layers,
            fc_wt: w.get_t("fc.weight"),
            fc_b: w.get("fc.bias").to_vec(),
            input: vec![0.0; t * cfg.features.max(h)],
            gates: vec![0.0; t * 4 * h],
            seq: vec![0.0; t * h],
            h: vec![0.0; h],
            c: vec![0.0; h],
            cfg: cfg.clone(),
        })
    }
}

impl SequenceClassifier for LstmRunner {
    fn layout(&self) -> Layout {
        layout_of(self.cfg.features)
    }
    fn window_len(&self) -> usize {
        self.cfg.window
    }
    fn num_classes(&self) -> usize {
        self.cfg.classes
    }
    fn logits_into(&mut self, window: &[f32], out: &mut [f32]) -> Result<(), RecogniserError> {
        let (t, f, hd) = (self.cfg.window, self.cfg.features, self.cfg.hidden);
        check_len(window.len(), t * f, "LSTM window (frames x features)")?;
        check_len(out.len(), self.cfg.classes, "LSTM logits")?;
        self.input[..t * f].copy_from_slice(window);
        let mut width = f;
        for (wih, whh, b) in &self.layers {
            linear(&self.input[..t * width], t, wih, b, &mut self.gates);
            self.h.fill(0.0);
            self.c.fill(0.0);
            for step in 0..t {
                let g = &mut self.gates[step * 4 * hd..][..4 * hd];
                matmul(
                    Mat::new(&self.h, 1, hd),
                    Mat::new(whh, hd, 4 * hd),
                    None,
                    g,
                    4 * hd,
                    true,
                );
                for j in 0..hd {
                    let i = kernels::sigmoid(g[j]);
                    let fg = kernels::sigmoid(g[hd + j]);
                    let gg = kernels::tanh(g[2 * hd + j]);
                    let o = kernels::sigmoid(g[3 * hd + j]);
                    self.c[j] = fg * self.c[j] + i * gg;
                    self.h[j] = o * kernels::tanh(self.c[j]);
                }
                self.seq[step * hd..][..hd].copy_from_slice(&self.h);
            }
            self.input[..t * hd].copy_from_slice(&self.seq);
            width = hd;
        }
        linear(&self.h, 1, &self.fc_wt, &self.fc_b, out);
        Ok(())
    }
}
