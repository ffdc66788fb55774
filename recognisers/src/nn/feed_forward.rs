//! A transformer layer's feed-forward block as one op: `y = dropout(relu(x W1^T + b1)) W2^T + b2`.
//!
//! As two dense ops, the hidden activations (B, T, ff), the widest tensor of the block, were a tensor of
//! their own: candle's backward pass gave their gradient a zero-filled buffer and added into it, and the
//! ReLU's gradient mask was one more copy. Here the hidden layer lives inside the op (kept from the
//! forward pass for the backward one) and its gradient never leaves it. The four parameters travel as
//! one flat tensor (`w1 | b1 | w2 | b2`; a candle op takes at most three inputs), concatenated on each
//! call: about 17,000 values against the activations' half a million.

use std::sync::{Arc, OnceLock};

use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};

use super::cpu::{Mask, slice, tensor, with_values};
use super::dense::{TwoLinears, linear, linear_backward, linear_input_grad};

struct FeedForwardOp {
    /// Input width (d) and hidden width (ff).
    d: usize,
    ff: usize,
    /// Dropout on the hidden activations.
    mask: Option<Arc<Mask>>,
    /// The hidden activations the second product saw (after the ReLU and the dropout), kept when a
    /// backward pass may follow.
    hidden: OnceLock<Vec<f32>>,
    keep_hidden: bool,
}

impl FeedForwardOp {
    fn params(&self) -> TwoLinears {
        TwoLinears {
            first: (self.ff, self.d),
            second: (self.d, self.ff),
        }
    }

    /// `dropout(relu(x W1^T + b1))` (m x ff), the ReLU and the dropout in one pass over the product.
    fn hidden(&self, x: &[f32], w1: &[f32], b1: &[f32], m: usize) -> Vec<f32> {
        let mut h = linear(x, w1, b1, m, self.d);
        match &self.mask {
            Some(mask) => {
                let keep = mask.keep;
                for (v, &bit) in h.iter_mut().zip(&mask.bits) {
                    *v = v.max(0.0) * (f32::from(bit) * keep);
                }
            }
            None => {
                for v in &mut h {
                    *v = v.max(0.0);
                }
            }
        }
        h
    }
}

impl CustomOp2 for FeedForwardOp {
    fn name(&self) -> &'static str {
        "feed-forward"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        ps: &CpuStorage,
        pl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (d, ff) = (self.d, self.ff);
        let x = slice(xs, xl, "feed-forward input")?;
        let p = slice(ps, pl, "feed-forward parameters")?;
        let xd = xl.shape().dims().last().copied().unwrap_or(0);
        if xd != d || p.len() != self.params().len() {
            candle_core::bail!(
                "feed-forward: input width {xd} and {} parameters, expected {d} and {}",
                p.len(),
                self.params().len()
            );
        }
        let m = x.len() / d.max(1);
        if let Some(mask) = &self.mask
            && mask.bits.len() != m * ff
        {
            candle_core::bail!(
                "feed-forward: dropout mask of {} values for {} hidden values",
                mask.bits.len(),
                m * ff
            );
        }
        let (w1, b1, w2, b2) = self.params().split(p);
        let h = self.hidden(x, w1, b1, m);
        let y = linear(&h, w2, b2, m, ff);
        if self.keep_hidden {
            let _ = self.hidden.set(h);
        }
        Ok((CpuStorage::F32(y), xl.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        p: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (d, ff) = (self.d, self.ff);
        let m = x.elem_count() / d.max(1);
        let (dx, dp) = with_values(x, |xv| {
            with_values(p, |pv| {
                with_values(grad, |g| {
                    let (w1, b1, w2, _) = self.params().split(pv);
                    let recomputed;
                    let h: &[f32] = match self.hidden.get() {
                        Some(h) => h,
                        None => {
                            recomputed = self.hidden(xv, w1, b1, m);
                            &recomputed
                        }
                    };
                    let mut dp = vec![0f32; self.params().len()];
                    let (dw1, db1, dw2, db2) = self.params().split_mut(&mut dp);
                    // The second layer, then back through the dropout and the ReLU in one pass:
                    // dH = (G W2) * mask * [relu > 0]. A kept hidden value is positive exactly where
                    // both let the gradient through, and there the mask's factor is `keep`.
                    linear_backward(h, w2, g, (m, ff), (dw2, db2), false);
                    let mut dh = linear_input_grad(g, w2, m, ff);
                    let keep = self.mask.as_ref().map_or(1.0, |mask| mask.keep);
                    for (gv, &hv) in dh.iter_mut().zip(h) {
                        *gv = if hv > 0.0 { *gv * keep } else { 0.0 };
                    }
                    let dx = linear_backward(xv, w1, &dh, (m, d), (dw1, db1), x.track_op());
                    Ok((dx, dp))
                })
            })
        })?;
        let dx = dx.map(|v| tensor(v, x.dims())).transpose()?;
        Ok((dx, Some(tensor(dp, p.dims())?)))
    }
}

/// `dropout(relu(x W1^T + b1)) W2^T + b2` over the last dimension of `x` (PyTorch `Linear` layouts:
/// `w1` (ff, d), `w2` (d, ff)), with dropout `mask` on the hidden activations when training.
pub fn feed_forward(
    x: &Tensor,
    (w1, b1): (&Tensor, &Tensor),
    (w2, b2): (&Tensor, &Tensor),
    mask: Option<Arc<Mask>>,
) -> Result<Tensor> {
    let (ff, d) = w1.dims2()?;
    let layout = TwoLinears {
        first: (ff, d),
        second: (d, ff),
    };
    let params = layout.flatten((w1, b1), (w2, b2), "feed-forward")?;
    let keep_hidden = x.track_op() || params.track_op();
    x.contiguous()?.apply_op2(
        &params,
        FeedForwardOp {
            d,
            ff,
            mask,
            hidden: OnceLock::new(),
            keep_hidden,
        },
    )
}
