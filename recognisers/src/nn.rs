//! Differentiable building blocks shared by the candle models.
//!
//! Training speed on the CPU comes from doing each layer's work in few passes: the linear layers, the
//! feed-forward block, the LayerNorms (with the residual and dropout of a post-norm layer) and multi-head
//! attention are fused ops
//! with hand-written backward passes (candle-nn's fused `layer_norm` and `softmax_last_dim` have none),
//! tested against the composed candle ops in `nn/tests.rs`.

mod attention;
mod cpu;
mod dense;
mod feed_forward;
mod matmul;
mod norm;
#[cfg(test)]
mod tests;

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp1, Device, Layout, Module, Result, Shape, Tensor};
use candle_nn::{Init, VarBuilder};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::config::ParamSpec;
pub use attention::multi_head_attention;
pub use cpu::Mask;
pub use dense::{Dense, DenseExtras};
pub use feed_forward::feed_forward;
pub use norm::{add_layer_norm, layer_norm};

/// The training-time random source (dropout masks). candle's CPU generator cannot be seeded, so every
/// random draw of training goes through this one.
pub type TrainRng = RefCell<ChaCha8Rng>;

/// LayerNorm with weight and bias over the last dimension (PyTorch semantics, biased variance).
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
    eps: f32,
}

impl LayerNorm {
    pub fn new(d: usize, eps: f32, vb: VarBuilder) -> Result<LayerNorm> {
        let weight = vb.get_with_hints(d, "weight", Init::Const(1.0))?;
        let bias = vb.get_with_hints(d, "bias", Init::Const(0.0))?;
        Ok(LayerNorm { weight, bias, eps })
    }

    /// `LayerNorm(x + dropout(s))` in one pass (PyTorch's post-norm residual).
    pub fn forward_residual(&self, x: &Tensor, s: &Tensor, mask: Option<Arc<Mask>>) -> Result<Tensor> {
        add_layer_norm(x, s, mask, &self.weight, &self.bias, self.eps)
    }
}

impl Module for LayerNorm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        layer_norm(x, &self.weight, &self.bias, self.eps)
    }
}

/// A dropout mask of `shape` with drop probability `p` when training (`rng` given and `p > 0`).
pub fn dropout_mask(shape: &[usize], p: f32, rng: Option<&TrainRng>) -> Option<Arc<Mask>> {
    match rng {
        Some(rng) if p > 0.0 => Some(Arc::new(Mask::draw(rng, shape.iter().product(), p))),
        _ => None,
    }
}

struct DropoutOp(Arc<Mask>);

impl CustomOp1 for DropoutOp {
    fn name(&self) -> &'static str {
        "dropout"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = cpu::slice(s, l, "dropout input")?;
        if self.0.bits.len() != x.len() {
            candle_core::bail!(
                "dropout: mask of {} values for {} inputs",
                self.0.bits.len(),
                x.len()
            );
        }
        Ok((CpuStorage::F32(self.0.applied(x)), l.shape().clone()))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let g = cpu::with_values(grad, |g| Ok(self.0.applied(g)))?;
        Ok(Some(cpu::tensor(g, grad.dims())?))
    }
}

/// `x` through a drawn dropout mask (the identity for `None`).
pub fn apply_dropout(x: &Tensor, mask: Option<Arc<Mask>>) -> Result<Tensor> {
    match mask {
        Some(m) => x.contiguous()?.apply_op1(DropoutOp(m)),
        None => Ok(x.clone()),
    }
}

/// Inverted dropout when training (`rng` given), the identity otherwise.
pub fn dropout(x: &Tensor, p: f32, rng: Option<&TrainRng>) -> Result<Tensor> {
    apply_dropout(x, dropout_mask(x.dims(), p, rng))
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
