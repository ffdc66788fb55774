//! Per-frame MLP in candle: one normalised frame in, one logit per class out (None last). It sees only the
//! frame it classifies, never the frames after it.

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

use super::config::MlpConfig;
use super::nn::{Dense, DenseExtras, TrainRng, dropout_mask};

pub struct Mlp {
    cfg: MlpConfig,
    layers: Vec<Dense>,
}

impl Mlp {
    pub fn new(cfg: &MlpConfig, vb: VarBuilder) -> Result<Mlp> {
        cfg.validate().map_err(candle_core::Error::wrap)?;
        let w = cfg.widths();
        let layers = w
            .windows(2)
            .enumerate()
            .map(|(i, p)| Dense::new(p[0], p[1], vb.pp("layers").pp(i.to_string())))
            .collect::<Result<Vec<_>>>()?;
        Ok(Mlp {
            cfg: cfg.clone(),
            layers,
        })
    }

    pub fn config(&self) -> &MlpConfig {
        &self.cfg
    }

    /// Logits (B, classes) for frames `x` (B, F); `rng` (training) enables dropout.
    pub fn forward_t(&self, x: &Tensor, rng: Option<&TrainRng>) -> Result<Tensor> {
        let (_, f) = x.dims2()?;
        if f != self.cfg.features {
            candle_core::bail!("MLP expects frames of {} values, got {f}", self.cfg.features);
        }
        // ReLU runs inside each hidden layer's op, the dropout after it inside the next layer's.
        let mut h = x.clone();
        let mut input_mask = None;
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            let extras = DenseExtras {
                relu: i < last,
                input_mask: input_mask.take(),
                row_table: None,
            };
            h = layer.forward_with(&h, extras)?;
            if i < last {
                input_mask = dropout_mask(h.dims(), self.cfg.dropout, rng);
            }
        }
        Ok(h)
    }
}
