//! The LSTM baseline for one window at a time.

use super::{SeqShape, isa_choice, sequence_classifier};
use crate::config::LstmConfig;
use crate::kernels::{Epilogue, Isa, Mat, PackedB, RowBlocks, gemm, gemm_ordered, lstm_cell};
use crate::weights::{Weights, WeightsError};

#[derive(Debug, Clone)]
struct Layer {
    /// `W_ih` as `x W^T`, for every timestep's input projection in one product.
    w_ih: PackedB,
    /// `W_hh` as `h W^T`, in row-major column blocks that the recurrent step streams front to back.
    w_hh: RowBlocks,
    /// `b_ih + b_hh`.
    bias: Vec<f32>,
}

/// The LSTM baseline for one window at a time.
#[derive(Debug, Clone)]
pub struct LstmRunner {
    cfg: LstmConfig,
    shape: SeqShape,
    isa: Isa,
    layers: Vec<Layer>,
    fc: (PackedB, Vec<f32>),
    /// Gate pre-activations of every timestep: `window` rows of `4 hidden`.
    gates: Vec<f32>,
    /// Hidden states of every timestep: the next layer's input.
    seq: Vec<f32>,
    h: Vec<f32>,
    c: Vec<f32>,
}

impl LstmRunner {
    pub fn new(cfg: &LstmConfig, w: &Weights) -> Result<LstmRunner, WeightsError> {
        w.check(&cfg.params(), "LSTM", |_| false)?;
        let (t, h) = (cfg.window, cfg.hidden);
        let layers = (0..cfg.layers)
            .map(|l| {
                let bias = w
                    .get(&format!("lstm.bias_ih_l{l}"))
                    .iter()
                    .zip(w.get(&format!("lstm.bias_hh_l{l}")))
                    .map(|(a, b)| a + b)
                    .collect();
                let input = if l == 0 { cfg.features } else { h };
                Layer {
                    w_ih: PackedB::from_weight(w.get(&format!("lstm.weight_ih_l{l}")), 4 * h, input),
                    w_hh: RowBlocks::from_weight(w.get(&format!("lstm.weight_hh_l{l}")), 4 * h, h),
                    bias,
                }
            })
            .collect();
        let fc_b = w.get("fc.bias").to_vec();
        Ok(LstmRunner {
            shape: SeqShape {
                features: cfg.features,
                window: t,
                classes: cfg.classes,
                window_what: "LSTM window (frames x features)",
                logits_what: "LSTM logits",
            },
            isa: Isa::best(),
            layers,
            fc: (PackedB::from_weight(w.get("fc.weight"), fc_b.len(), h), fc_b),
            gates: vec![0.0; t * 4 * h],
            seq: vec![0.0; t * h],
            h: vec![0.0; h],
            c: vec![0.0; h],
            cfg: cfg.clone(),
        })
    }

    fn forward(&mut self, window: &[f32], out: &mut [f32]) {
        let isa = self.isa;
        let (t, f, hd) = (self.cfg.window, self.cfg.features, self.cfg.hidden);
        let g4 = 4 * hd;
        for (l, lw) in self.layers.iter().enumerate() {
            // Every timestep's input projection at once (one product with t rows); then only the
            // recurrent h W_hh^T is left per step.
            let x = if l == 0 {
                Mat::new(window, t, f)
            } else {
                Mat::new(&self.seq, t, hd)
            };
            gemm(
                isa,
                x,
                lw.w_ih.view(),
                &mut self.gates,
                g4,
                Epilogue::bias(&lw.bias),
            );
            self.h.fill(0.0);
            self.c.fill(0.0);
            let add = Epilogue {
                bias: None,
                accumulate: true,
                relu: false,
            };
            for step in 0..t {
                let g = &mut self.gates[step * g4..][..g4];
                // h is zero before the first step, and so is its product.
                // W_hh (256 kB for 128 units) does not fit in L1: odd steps walk it backwards (blocks
                // and rows), so each step starts on the part the previous one left in L1.
                let odd = step % 2 == 1;
                let h = Mat::new(&self.h, 1, hd);
                let mut product = |(j0, block)| gemm_ordered(isa, h, block, &mut g[j0..], g4 - j0, add, odd);
                if odd {
                    lw.w_hh.views().rev().for_each(&mut product);
                } else if step > 0 {
                    lw.w_hh.views().for_each(&mut product);
                }
                lstm_cell(isa, g, &mut self.c, &mut self.h);
                self.seq[step * hd..][..hd].copy_from_slice(&self.h);
            }
        }
        let h = Mat::new(&self.h, 1, hd);
        gemm(
            isa,
            h,
            self.fc.0.view(),
            out,
            out.len(),
            Epilogue::bias(&self.fc.1),
        );
    }
}

sequence_classifier!(LstmRunner);
isa_choice!(LstmRunner);
