//! Differentiable building blocks shared by the candle models.
//!
//! candle-nn's fused `layer_norm` and `softmax_last_dim` have no backward pass, so training would silently
//! stop gradients there; these are composed from differentiable ops instead.

use std::cell::RefCell;
use std::collections::HashMap;

use candle_core::{D, Device, Module, Result, Tensor};
use candle_nn::{Init, VarBuilder};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::config::ParamSpec;

/// The training-time random source (dropout masks). candle's CPU generator cannot be seeded, so every
/// random draw of training goes through this one.
pub type TrainRng = RefCell<ChaCha8Rng>;

/// LayerNorm with weight and bias over the last dimension (PyTorch semantics, biased variance).
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
    eps: f64,
}

impl LayerNorm {
    pub fn new(d: usize, eps: f32, vb: VarBuilder) -> Result<LayerNorm> {
        let weight = vb.get_with_hints(d, "weight", Init::Const(1.0))?;
        let bias = vb.get_with_hints(d, "bias", Init::Const(0.0))?;
        Ok(LayerNorm {
            weight,
            bias,
            eps: eps as f64,
        })
    }
}

impl Module for LayerNorm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mean = x.mean_keepdim(D::Minus1)?;
        let xc = x.broadcast_sub(&mean)?;
        let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
        let xn = xc.broadcast_div(&(var + self.eps)?.sqrt()?)?;
        xn.broadcast_mul(&self.weight)?.broadcast_add(&self.bias)
    }
}

/// Softmax over the last dimension. The max is detached: it only guards against overflow and does not
/// change the value, so it needs no gradient.
pub fn softmax_last_dim(x: &Tensor) -> Result<Tensor> {
    let max = x.max_keepdim(D::Minus1)?.detach();
    let e = x.broadcast_sub(&max)?.exp()?;
    e.broadcast_div(&e.sum_keepdim(D::Minus1)?)
}

/// Inverted dropout when training (`rng` given), the identity otherwise.
pub fn dropout(x: &Tensor, p: f32, rng: Option<&TrainRng>) -> Result<Tensor> {
    let Some(rng) = rng else { return Ok(x.clone()) };
    if p <= 0.0 {
        return Ok(x.clone());
    }
    let keep = 1.0 / (1.0 - p);
    let mut rng = rng.borrow_mut();
    let mask: Vec<f32> = (0..x.elem_count())
        .map(|_| if rng.random::<f32>() < p { 0.0 } else { keep })
        .collect();
    x * Tensor::from_vec(mask, x.shape(), x.device())?
}

/// Seeded initial values for every parameter, following PyTorch's defaults by name: linear weights and
/// biases uniform in +-1/sqrt(fan_in), the packed attention projection Xavier-uniform with zero bias,
/// LayerNorm weight 1 and bias 0, the CLS token N(0, 0.02), LSTM tensors uniform in +-1/sqrt(hidden).
pub fn seeded_init(
    params: &[ParamSpec],
    rng: &mut ChaCha8Rng,
    device: &Device,
) -> Result<HashMap<String, Tensor>> {
    let mut out = HashMap::new();
    let fan_in_of = |name: &str| -> usize {
        let weight = name
            .rsplit_once('.')
            .map(|(stem, _)| format!("{stem}.weight"))
            .unwrap_or_default();
        params
            .iter()
            .find(|(n, _)| *n == weight)
            .and_then(|(_, s)| s.get(1).copied())
            .unwrap_or(1)
    };
    for (name, shape) in params {
        let n: usize = shape.iter().product();
        let uniform = |rng: &mut ChaCha8Rng, bound: f32| -> Vec<f32> {
            (0..n).map(|_| rng.random_range(-bound..=bound)).collect()
        };
        let values: Vec<f32> = if name.contains("norm") {
            vec![if name.ends_with("weight") { 1.0 } else { 0.0 }; n]
        } else if name.ends_with("in_proj_weight") {
            uniform(rng, (6.0 / (shape[0] + shape[1]) as f32).sqrt())
        } else if name.ends_with("in_proj_bias") || name.ends_with("out_proj.bias") {
            vec![0.0; n]
        } else if name == "cls_token" {
            let normal = rand_distr::Normal::new(0.0f32, 0.02).map_err(candle_core::Error::wrap)?;
            (0..n).map(|_| rng.sample(normal)).collect()
        } else if name.starts_with("lstm.") {
            let hidden = shape[0] / 4;
            uniform(rng, 1.0 / (hidden as f32).sqrt())
        } else if shape.len() == 2 {
            uniform(rng, 1.0 / (shape[1] as f32).sqrt())
        } else {
            uniform(rng, 1.0 / (fan_in_of(name) as f32).sqrt())
        };
        out.insert(name.clone(), Tensor::from_vec(values, shape.as_slice(), device)?);
    }
    Ok(out)
}
