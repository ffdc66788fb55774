//! ST-TR in candle (paper section III): the training and reference implementation.
//!
//! Layer for layer the same as the authors' PyTorch `ActionTransformer`: `input_proj` (F -> d), the
//! sinusoidal positional encoding, `nn.TransformerEncoderLayer`s (post-norm unless `norm_first`, ReLU,
//! dropout), mean or CLS pooling and `fc_out`. Parameter names are PyTorch's, so a state dict saved as
//! safetensors loads through [`candle_nn::VarBuilder`] unchanged.

use std::sync::Arc;

use candle_core::{DType, Device, Module, Result, Tensor};
use candle_nn::{Init, VarBuilder};

use super::config::{Pooling, SttrConfig, positional_encoding};
use super::nn::{
    Dense, DenseExtras, LayerNorm, TrainRng, apply_dropout, dropout, dropout_mask, feed_forward,
    multi_head_attention,
};

/// PyTorch's `nn.MultiheadAttention` with a packed input projection, self-attention only.
struct SelfAttention {
    in_proj: Dense,
    out_proj: Dense,
    heads: usize,
}

impl SelfAttention {
    fn new(d: usize, heads: usize, vb: VarBuilder) -> Result<Self> {
        let bound = (6.0 / (4.0 * d as f64)).sqrt(); // xavier uniform over (3d, d), as PyTorch
        let w = vb.get_with_hints(
            (3 * d, d),
            "in_proj_weight",
            Init::Uniform {
                lo: -bound,
                up: bound,
            },
        )?;
        let b = vb.get_with_hints(3 * d, "in_proj_bias", Init::Const(0.0))?;
        let out_proj = Dense::new(d, d, vb.pp("out_proj"))?;
        Ok(Self {
            in_proj: Dense::from_parts(w, b),
            out_proj,
            heads,
        })
    }

    /// `x`: (B, T, d).
    fn forward(&self, x: &Tensor, drop: f32, rng: Option<&TrainRng>) -> Result<Tensor> {
        let (b, t, _) = x.dims3()?;
        let mask = dropout_mask(&[b, self.heads, t, t], drop, rng);
        multi_head_attention(x, self.in_proj.parts(), self.out_proj.parts(), self.heads, mask)
    }
}

/// PyTorch's `nn.TransformerEncoderLayer` (ReLU activation, batch first).
struct EncoderLayer {
    self_attn: SelfAttention,
    linear1: Dense,
    linear2: Dense,
    norm1: LayerNorm,
    norm2: LayerNorm,
    norm_first: bool,
    dropout: f32,
}

impl EncoderLayer {
    fn new(cfg: &SttrConfig, vb: VarBuilder) -> Result<Self> {
        let d = cfg.d_model;
        Ok(Self {
            self_attn: SelfAttention::new(d, cfg.heads, vb.pp("self_attn"))?,
            linear1: Dense::new(d, cfg.ff, vb.pp("linear1"))?,
            linear2: Dense::new(cfg.ff, d, vb.pp("linear2"))?,
            norm1: LayerNorm::new(d, cfg.layer_norm_eps, vb.pp("norm1"))?,
            norm2: LayerNorm::new(d, cfg.layer_norm_eps, vb.pp("norm2"))?,
            norm_first: cfg.norm_first,
            dropout: cfg.dropout,
        })
    }

    /// `linear2(dropout(relu(linear1(x))))`, before the block's own output dropout.
    fn feed_forward(&self, x: &Tensor, rng: Option<&TrainRng>) -> Result<Tensor> {
        let (ff, _) = self.linear1.parts().0.dims2()?;
        let mut hidden = x.dims().to_vec();
        if let Some(last) = hidden.last_mut() {
            *last = ff;
        }
        let mask = dropout_mask(&hidden, self.dropout, rng);
        feed_forward(x, self.linear1.parts(), self.linear2.parts(), mask)
    }

    fn forward(&self, x: &Tensor, rng: Option<&TrainRng>) -> Result<Tensor> {
        let p = self.dropout;
        if self.norm_first {
            let x = (x + dropout(&self.self_attn.forward(&self.norm1.forward(x)?, p, rng)?, p, rng)?)?;
            let y = dropout(&self.feed_forward(&self.norm2.forward(&x)?, rng)?, p, rng)?;
            x + y
        } else {
            let sa = self.self_attn.forward(x, p, rng)?;
            let mask = dropout_mask(sa.dims(), p, rng);
            let x = self.norm1.forward_residual(x, &sa, mask)?;
            let y = self.feed_forward(&x, rng)?;
            let mask = dropout_mask(y.dims(), p, rng);
            self.norm2.forward_residual(&x, &y, mask)
        }
    }
}

/// The ST-TR classifier.
pub struct Sttr {
    cfg: SttrConfig,
    input_proj: Dense,
    cls_token: Option<Tensor>,
    layers: Vec<EncoderLayer>,
    final_norm: Option<LayerNorm>,
    fc_out: Dense,
    /// (1, tokens, d)
    pe: Tensor,
    /// The same table as `pe`, row-major, for the fused input projection.
    pe_rows: Arc<Vec<f32>>,
}

impl Sttr {
    /// Build from (or, with a `VarMap`-backed builder, initialise) the weights under `vb`.
    pub fn new(cfg: &SttrConfig, vb: VarBuilder) -> Result<Sttr> {
        cfg.validate().map_err(candle_core::Error::wrap)?;
        let d = cfg.d_model;
        let input_proj = Dense::new(cfg.features, d, vb.pp("input_proj"))?;
        let cls_token = match cfg.pooling {
            Pooling::Cls => Some(vb.get_with_hints(
                (1, 1, d),
                "cls_token",
                Init::Randn {
                    mean: 0.0,
                    stdev: 0.02,
                },
            )?),
            Pooling::Mean => None,
        };
        let enc = vb.pp("transformer_encoder");
        let layers = (0..cfg.layers)
            .map(|l| EncoderLayer::new(cfg, enc.pp("layers").pp(l.to_string())))
            .collect::<Result<Vec<_>>>()?;
        let final_norm = if cfg.final_norm {
            Some(LayerNorm::new(d, cfg.layer_norm_eps, enc.pp("norm"))?)
        } else {
            None
        };
        let fc_out = Dense::new(d, cfg.classes, vb.pp("fc_out"))?;
        let tokens = cfg.tokens();
        let pe_rows = positional_encoding(tokens, d);
        let pe = Tensor::from_slice(&pe_rows, (1, tokens, d), vb.device())?;
        Ok(Sttr {
            cfg: cfg.clone(),
            input_proj,
            cls_token,
            layers,
            final_norm,
            fc_out,
            pe,
            pe_rows: Arc::new(pe_rows),
        })
    }

    pub fn config(&self) -> &SttrConfig {
        &self.cfg
    }

    /// Logits (B, classes) for windows `x` (B, T, F); `rng` (training) enables dropout.
    pub fn forward_t(&self, x: &Tensor, rng: Option<&TrainRng>) -> Result<Tensor> {
        let (b, t, f) = x.dims3()?;
        if t != self.cfg.window || f != self.cfg.features {
            candle_core::bail!(
                "ST-TR expects windows of {}x{}, got {t}x{f}",
                self.cfg.window,
                self.cfg.features
            );
        }
        let mut h = match &self.cls_token {
            Some(cls) => {
                let h = self.input_proj.forward(x)?;
                let h = Tensor::cat(&[&cls.broadcast_as((b, 1, self.cfg.d_model))?, &h], 1)?;
                h.broadcast_add(&self.pe)?
            }
            // Without a CLS token every row is a frame: the positional encoding joins the bias.
            None => self.input_proj.forward_with(
                x,
                DenseExtras {
                    row_table: Some(self.pe_rows.clone()),
                    ..DenseExtras::default()
                },
            )?,
        };
        h = apply_dropout(&h, dropout_mask(h.dims(), self.cfg.dropout, rng))?;
        for layer in &self.layers {
            h = layer.forward(&h, rng)?;
        }
        if let Some(n) = &self.final_norm {
            h = n.forward(&h)?;
        }
        let pooled = match self.cfg.pooling {
            Pooling::Mean => h.mean(1)?,
            Pooling::Cls => h.narrow(1, 0, 1)?.squeeze(1)?,
        };
        self.fc_out.forward(&pooled)
    }
}

/// Logits for a batch of row-major windows, in inference mode.
pub fn logits(model: &Sttr, windows: &[f32], n: usize, device: &Device) -> Result<Vec<f32>> {
    let c = model.config();
    let x = Tensor::from_slice(windows, (n, c.window, c.features), device)?;
    model
        .forward_t(&x.to_dtype(DType::F32)?, None)?
        .flatten_all()?
        .to_vec1()
}
