//! The paper's LSTM baseline in candle (section IV-C): stacked LSTM layers over the window, the last
//! hidden state of the top layer, a linear head. Tensor names and gate order (i, f, g, o) are PyTorch's.

use candle_core::{D, Module, Result, Tensor};
use candle_nn::{Linear, VarBuilder};

use super::config::LstmConfig;
use super::nn::{Dense, TrainRng, dropout};

struct Layer {
    w_ih: Tensor,
    w_hh_t: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
}

pub struct Lstm {
    cfg: LstmConfig,
    layers: Vec<Layer>,
    fc: Linear,
}

impl Lstm {
    pub fn new(cfg: &LstmConfig, vb: VarBuilder) -> Result<Lstm> {
        cfg.validate().map_err(candle_core::Error::wrap)?;
        let h = cfg.hidden;
        let bound = 1.0 / (h as f64).sqrt();
        let init = candle_nn::Init::Uniform {
            lo: -bound,
            up: bound,
        };
        let lv = vb.pp("lstm");
        let mut layers = Vec::new();
        for l in 0..cfg.layers {
            let input = if l == 0 { cfg.features } else { h };
            let w_ih = lv.get_with_hints((4 * h, input), &format!("weight_ih_l{l}"), init)?;
            let w_hh = lv.get_with_hints((4 * h, h), &format!("weight_hh_l{l}"), init)?;
            let b_ih = lv.get_with_hints(4 * h, &format!("bias_ih_l{l}"), init)?;
            let b_hh = lv.get_with_hints(4 * h, &format!("bias_hh_l{l}"), init)?;
            layers.push(Layer {
                w_ih,
                w_hh_t: w_hh.t()?,
                b_ih,
                b_hh,
            });
        }
        let fc = candle_nn::linear(h, cfg.classes, vb.pp("fc"))?;
        Ok(Lstm {
            cfg: cfg.clone(),
            layers,
            fc,
        })
    }

    pub fn config(&self) -> &LstmConfig {
        &self.cfg
    }

    /// Logits (B, classes) for windows `x` (B, T, F); `rng` (training) enables dropout between layers.
    pub fn forward_t(&self, x: &Tensor, rng: Option<&TrainRng>) -> Result<Tensor> {
        let (b, t, f) = x.dims3()?;
        if f != self.cfg.features {
            candle_core::bail!("LSTM expects frames of {} values, got {f}", self.cfg.features);
        }
        let hd = self.cfg.hidden;
        // One (B, F) input per step. Each step's slice is taken once, here, and the layers hand each other
        // per-step tensors: narrowing a tracked (B, T, 4h) tensor inside the loop would make the backward
        // pass pad every step's gradient back to the full size (quadratic in T).
        let mut inputs = (0..t)
            .map(|s| x.narrow(1, s, 1)?.squeeze(1))
            .collect::<Result<Vec<_>>>()?;
        let mut last = None;
        for (l, layer) in self.layers.iter().enumerate() {
            // The summed bias is formed on every call: the variables change in place as training runs.
            let input_proj = Dense::from_parts(layer.w_ih.clone(), (&layer.b_ih + &layer.b_hh)?);
            let mut h = Tensor::zeros((b, hd), x.dtype(), x.device())?;
            let mut c = h.clone();
            let mut outs = Vec::with_capacity(t);
            for input in &inputs {
                let g = (input_proj.forward(input)? + h.matmul(&layer.w_hh_t)?)?;
                let i = candle_nn::ops::sigmoid(&g.narrow(D::Minus1, 0, hd)?)?;
                let fg = candle_nn::ops::sigmoid(&g.narrow(D::Minus1, hd, hd)?)?;
                let gg = g.narrow(D::Minus1, 2 * hd, hd)?.tanh()?;
                let o = candle_nn::ops::sigmoid(&g.narrow(D::Minus1, 3 * hd, hd)?)?;
                c = ((fg * &c)? + (i * gg)?)?;
                h = (o * c.tanh()?)?;
                outs.push(h.clone());
            }
            last = Some(h);
            if l + 1 < self.layers.len() {
                inputs = outs
                    .iter()
                    .map(|o| dropout(o, self.cfg.dropout, rng))
                    .collect::<Result<Vec<_>>>()?;
            }
        }
        let last = last.expect("at least one layer (validated)");
        self.fc.forward(&last)
    }
}
