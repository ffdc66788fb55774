//! The ST-TR for one window at a time.

use super::attention::Attention;
use super::{SeqShape, isa_choice, sequence_classifier};
use crate::config::{Pooling, SttrConfig, positional_encoding};
use crate::kernels::{Epilogue, Isa, Mat, PackedB, add_rows, gemm, layer_norm, layer_norm_into};
use crate::weights::{Weights, WeightsError};

#[derive(Debug, Clone)]
struct Layer {
    /// `in_proj_weight` packed as `x W^T`; its query rows (and bias) scaled by `1/sqrt(dk)`, which
    /// folds the attention scale into the projection.
    in_proj: PackedB,
    in_b: Vec<f32>,
    out_proj: PackedB,
    out_b: Vec<f32>,
    l1: PackedB,
    l1_b: Vec<f32>,
    l2: PackedB,
    l2_b: Vec<f32>,
    n1: (Vec<f32>, Vec<f32>),
    n2: (Vec<f32>, Vec<f32>),
}

fn linear(w: &Weights, name: &str) -> (PackedB, Vec<f32>) {
    let b = w.get(&format!("{name}.bias")).to_vec();
    let wt = w.get(&format!("{name}.weight"));
    let k = wt.len() / b.len();
    (PackedB::from_weight(wt, b.len(), k), b)
}

fn norm(w: &Weights, name: &str) -> (Vec<f32>, Vec<f32>) {
    (
        w.get(&format!("{name}.weight")).to_vec(),
        w.get(&format!("{name}.bias")).to_vec(),
    )
}

/// The ST-TR for one window at a time.
#[derive(Debug, Clone)]
pub struct SttrRunner {
    cfg: SttrConfig,
    shape: SeqShape,
    isa: Isa,
    input: (PackedB, Vec<f32>),
    /// What the tokens start from before the input projection is added: the positional encoding,
    /// plus the CLS token on row 0 when there is one.
    start: Vec<f32>,
    layers: Vec<Layer>,
    final_norm: Option<(Vec<f32>, Vec<f32>)>,
    fc: (PackedB, Vec<f32>),
    // Scratch, sized once.
    h: Vec<f32>,
    src: Vec<f32>,
    attention: Attention,
    ff: Vec<f32>,
    pooled: Vec<f32>,
}

impl SttrRunner {
    /// Build from checked weights (see [`SttrConfig::params`]).
    pub fn new(cfg: &SttrConfig, w: &Weights) -> Result<SttrRunner, WeightsError> {
        w.check(&cfg.params(), "ST-TR", |_| false)?;
        let (d, t) = (cfg.d_model, cfg.tokens());
        let scale = 1.0 / ((d / cfg.heads) as f32).sqrt();
        let layers = (0..cfg.layers)
            .map(|l| {
                let n = |s: &str| format!("transformer_encoder.layers.{l}.{s}");
                let mut in_w = w.get(&n("self_attn.in_proj_weight")).to_vec();
                let mut in_b = w.get(&n("self_attn.in_proj_bias")).to_vec();
                in_w[..d * d].iter_mut().for_each(|v| *v *= scale);
                in_b[..d].iter_mut().for_each(|v| *v *= scale);
                let (out_proj, out_b) = linear(w, &n("self_attn.out_proj"));
                let (l1, l1_b) = linear(w, &n("linear1"));
                let (l2, l2_b) = linear(w, &n("linear2"));
                Layer {
                    in_proj: PackedB::from_weight(&in_w, 3 * d, d),
                    in_b,
                    out_proj,
                    out_b,
                    l1,
                    l1_b,
                    l2,
                    l2_b,
                    n1: norm(w, &n("norm1")),
                    n2: norm(w, &n("norm2")),
                }
            })
            .collect();
        let mut start = positional_encoding(t, d);
        if cfg.pooling == Pooling::Cls {
            let cls = w.get("cls_token");
            start[..d].iter_mut().zip(cls).for_each(|(s, c)| *s += c);
        }
        Ok(SttrRunner {
            shape: SeqShape {
                features: cfg.features,
                window: cfg.window,
                classes: cfg.classes,
                window_what: "ST-TR window (frames x features)",
                logits_what: "ST-TR logits",
            },
            isa: Isa::best(),
            input: linear(w, "input_proj"),
            start,
            layers,
            final_norm: cfg.final_norm.then(|| norm(w, "transformer_encoder.norm")),
            fc: linear(w, "fc_out"),
            h: vec![0.0; t * d],
            src: vec![0.0; t * d],
            attention: Attention::new(t, d, cfg.heads),
            ff: vec![0.0; t * cfg.ff],
            pooled: vec![0.0; d],
            cfg: cfg.clone(),
        })
    }

    pub fn config(&self) -> &SttrConfig {
        &self.cfg
    }

    fn forward(&mut self, window: &[f32], out: &mut [f32]) {
        let isa = self.isa;
        let (d, ffw, eps) = (self.cfg.d_model, self.cfg.ff, self.cfg.layer_norm_eps);
        let cls = self.cfg.pooling == Pooling::Cls;
        let (t, off) = (self.cfg.tokens(), usize::from(cls));
        // Tokens: positional encoding (+ CLS), then += x W^T + b for the frame rows.
        self.h.copy_from_slice(&self.start);
        let residual = |b| Epilogue {
            bias: Some(b),
            accumulate: true,
            relu: false,
        };
        let x = Mat::new(window, self.cfg.window, self.cfg.features);
        gemm(
            isa,
            x,
            self.input.0.view(),
            &mut self.h[off * d..],
            d,
            residual(&self.input.1),
        );
        let last = self.layers.len().saturating_sub(1);
        for (l, lw) in self.layers.iter().enumerate() {
            // With CLS pooling only row 0 of the last layer's output is read, so that layer computes
            // the query, the output projection, the feed-forward and the norms for row 0 alone (the keys
            // and values still see every row): exactly the same result for the row that is used.
            let rows = if cls && l == last { 1 } else { t };
            let n = rows * d;
            if self.cfg.norm_first {
                layer_norm_into(isa, &self.h, &mut self.src, &lw.n1.0, &lw.n1.1, eps);
                self.attention.run(isa, &self.src, &lw.in_proj, &lw.in_b, rows);
            } else {
                self.attention.run(isa, &self.h, &lw.in_proj, &lw.in_b, rows);
            }
            let att = Mat::new(&self.attention.out[..n], rows, d);
            gemm(isa, att, lw.out_proj.view(), &mut self.h, d, residual(&lw.out_b));
            let ff_in = if self.cfg.norm_first {
                layer_norm_into(isa, &self.h[..n], &mut self.src[..n], &lw.n2.0, &lw.n2.1, eps);
                &self.src[..n]
            } else {
                layer_norm(isa, &mut self.h[..n], &lw.n1.0, &lw.n1.1, eps);
                &self.h[..n]
            };
            let relu = Epilogue {
                bias: Some(&lw.l1_b),
                accumulate: false,
                relu: true,
            };
            gemm(
                isa,
                Mat::new(ff_in, rows, d),
                lw.l1.view(),
                &mut self.ff,
                ffw,
                relu,
            );
            let ff = Mat::new(&self.ff[..rows * ffw], rows, ffw);
            gemm(isa, ff, lw.l2.view(), &mut self.h, d, residual(&lw.l2_b));
            if !self.cfg.norm_first {
                layer_norm(isa, &mut self.h[..n], &lw.n2.0, &lw.n2.1, eps);
            }
        }
        let used = if cls { d } else { t * d };
        if let Some((w, b)) = &self.final_norm {
            layer_norm(isa, &mut self.h[..used], w, b, eps);
        }
        if cls {
            self.pooled.copy_from_slice(&self.h[..d]);
        } else {
            add_rows(&self.h, &mut self.pooled);
            let inv = 1.0 / t as f32;
            self.pooled.iter_mut().for_each(|p| *p *= inv);
        }
        let pooled = Mat::new(&self.pooled, 1, d);
        gemm(
            isa,
            pooled,
            self.fc.0.view(),
            out,
            out.len(),
            Epilogue::bias(&self.fc.1),
        );
    }
}

sequence_classifier!(SttrRunner);
isa_choice!(SttrRunner);
