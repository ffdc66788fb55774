//! PyTorch's `nn.MultiheadAttention` (self-attention) as one op with a hand-written backward.
//!
//! The packed input projection gives `qkv` (B, T, 3d): queries, keys and values, each split into `heads`
//! blocks of d / heads columns. Per batch item and head: `P = softmax(Q K^T / sqrt(dk))`, dropout on `P`,
//! `Y = P V`; the heads' results side by side (B, T, d) go through the output projection. Composed in
//! candle the core alone is two transposed copies, a 4-D batched matmul that issues one small product per
//! (item, head), a softmax of five ops and a dropout, with gradient buffers for each; here the products
//! read the heads in place through strides, the probabilities are kept for the backward pass, and the
//! projection and the heads' results never become tensors of their own.

use std::sync::{Arc, OnceLock};

use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::cpu::{Mask, slice, softmax_backward_rows, softmax_rows, tensor, with_values};
use super::dense::{TwoLinears, linear, linear_backward, linear_input_grad};
use super::matmul::{Mat, gemm};

struct Dims {
    b: usize,
    t: usize,
    d: usize,
    dk: usize,
    heads: usize,
    scale: f32,
}

impl Dims {
    fn new(b: usize, t: usize, d: usize, heads: usize) -> Result<Dims> {
        if heads == 0 || !d.is_multiple_of(heads) {
            candle_core::bail!("attention: width {d} does not split into {heads} heads");
        }
        let dk = d / heads;
        Ok(Dims {
            b,
            t,
            d,
            dk,
            heads,
            scale: 1.0 / (dk as f32).sqrt(),
        })
    }
}

/// Softmax of `Q K^T * scale` for head `h` of one batch item into `p` (T x T).
fn head_probs(qkv: &[f32], dm: &Dims, h: usize, p: &mut [f32]) {
    let (t, d, dk) = (dm.t, dm.d, dm.dk);
    let q = Mat::rows(&qkv[h * dk..], 3 * d);
    let kt = Mat::cols(&qkv[d + h * dk..], 3 * d);
    gemm(t, t, dk, p, t, false, q, kt, dm.scale);
    softmax_rows(p, t);
}

/// `p` with the dropout of (item `bi`, head `h`) applied, into `out`; `p` itself without dropout.
fn dropped<'a>(p: &'a [f32], mask: Option<&Mask>, at: usize, out: &'a mut [f32]) -> &'a [f32] {
    match mask {
        Some(m) => {
            m.apply_from(at, p, out);
            out
        }
        None => p,
    }
}

/// The heads' results (B, T, d) and the softmax probabilities (B, heads, T, T) of the packed projection
/// `qkv` (B, T, 3d), with `mask` on the probabilities.
fn forward(qkv: &[f32], dm: &Dims, mask: Option<&Mask>) -> (Vec<f32>, Vec<f32>) {
    let (t, d, heads) = (dm.t, dm.d, dm.heads);
    let tt = t * t;
    let mut y = vec![0f32; dm.b * t * d];
    let mut probs = vec![0f32; dm.b * heads * tt];
    if !y.is_empty() {
        y.par_chunks_mut(t * d)
            .zip(probs.par_chunks_mut(heads * tt))
            .enumerate()
            .for_each_init(
                || vec![0f32; tt],
                |scratch, (bi, (yb, pb))| {
                    let xb = &qkv[bi * t * 3 * d..(bi + 1) * t * 3 * d];
                    for h in 0..heads {
                        let p = &mut pb[h * tt..(h + 1) * tt];
                        head_probs(xb, dm, h, p);
                        let a = dropped(p, mask, (bi * heads + h) * tt, scratch);
                        let v = Mat::rows(&xb[2 * d + h * dm.dk..], 3 * d);
                        gemm(
                            t,
                            dm.dk,
                            t,
                            &mut yb[h * dm.dk..],
                            d,
                            false,
                            Mat::rows(a, t),
                            v,
                            1.0,
                        );
                    }
                },
            );
    }
    (y, probs)
}

/// The gradient of the packed projection (B, T, 3d) from that of the heads' results `dy` (B, T, d), given
/// the forward pass's probabilities.
fn backward(qkv: &[f32], dy: &[f32], probs: &[f32], dm: &Dims, mask: Option<&Mask>) -> Vec<f32> {
    let (t, d, dk, heads) = (dm.t, dm.d, dm.dk, dm.heads);
    let tt = t * t;
    let mut dqkv = vec![0f32; dm.b * t * 3 * d];
    dqkv.par_chunks_mut(t * 3 * d).enumerate().for_each_init(
        || (vec![0f32; tt], vec![0f32; tt]),
        |(abuf, da), (bi, gb)| {
            let xb = &qkv[bi * t * 3 * d..(bi + 1) * t * 3 * d];
            let dyb = &dy[bi * t * d..(bi + 1) * t * d];
            for h in 0..heads {
                let at = (bi * heads + h) * tt;
                let p = &probs[at..at + tt];
                let a = dropped(p, mask, at, abuf);
                let dyh = Mat::rows(&dyb[h * dk..], d);
                // dV = A^T dY
                gemm(
                    t,
                    dk,
                    t,
                    &mut gb[2 * d + h * dk..],
                    3 * d,
                    false,
                    Mat::cols(a, t),
                    dyh,
                    1.0,
                );
                // dA = dY V^T, then through the dropout: dP = dA * mask
                let vt = Mat::cols(&xb[2 * d + h * dk..], 3 * d);
                gemm(t, t, dk, da, t, false, dyh, vt, 1.0);
                if let Some(m) = &mask {
                    m.apply_in_place_from(at, da);
                }
                // dS = P * (dP - rowsum(dP * P))
                softmax_backward_rows(da, p, t);
                // dQ = scale dS K, dK = scale dS^T Q
                let k = Mat::rows(&xb[d + h * dk..], 3 * d);
                gemm(
                    t,
                    dk,
                    t,
                    &mut gb[h * dk..],
                    3 * d,
                    false,
                    Mat::rows(da, t),
                    k,
                    dm.scale,
                );
                let q = Mat::rows(&xb[h * dk..], 3 * d);
                gemm(
                    t,
                    dk,
                    t,
                    &mut gb[d + h * dk..],
                    3 * d,
                    false,
                    Mat::cols(da, t),
                    q,
                    dm.scale,
                );
            }
        },
    );
    dqkv
}

/// `nn.MultiheadAttention` whole: the packed input projection, the heads and the output projection as
/// one op, so that the projection (B, T, 3d) and the heads' results (B, T, d) stay inside it and their
/// gradients never become candle tensors (each was a zero-filled buffer and an addition in candle's
/// backward pass). The four parameters travel as one flat tensor, `w_in | b_in | w_out | b_out`.
struct SelfAttentionOp {
    heads: usize,
    mask: Option<Arc<Mask>>,
    /// What the backward pass needs: the projection, the probabilities and the heads' results.
    kept: OnceLock<(Vec<f32>, Vec<f32>, Vec<f32>)>,
    keep: bool,
}

/// The layout of the flat parameters of width `d`: `in_proj` (3d, d), then `out_proj` (d, d).
pub(super) fn projections(d: usize) -> TwoLinears {
    TwoLinears {
        first: (3 * d, d),
        second: (d, d),
    }
}

impl SelfAttentionOp {
    fn dims(&self, x: &Layout) -> Result<Dims> {
        let (b, t, d) = x.shape().dims3()?;
        Dims::new(b, t, d, self.heads)
    }

    /// The projection, the probabilities, the heads' results and the output.
    fn run(&self, x: &[f32], p: &[f32], dm: &Dims) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let (w_in, b_in, w_out, b_out) = projections(dm.d).split(p);
        let m = dm.b * dm.t;
        let qkv = linear(x, w_in, b_in, m, dm.d);
        let (a, probs) = forward(&qkv, dm, self.mask.as_deref());
        let y = linear(&a, w_out, b_out, m, dm.d);
        (qkv, probs, a, y)
    }
}

impl CustomOp2 for SelfAttentionOp {
    fn name(&self) -> &'static str {
        "multi-head-attention"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        ps: &CpuStorage,
        pl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let dm = self.dims(xl)?;
        let x = slice(xs, xl, "attention input")?;
        let p = slice(ps, pl, "attention parameters")?;
        let d = dm.d;
        if p.len() != projections(d).len() {
            candle_core::bail!(
                "attention: {} parameters for width {d}, expected {}",
                p.len(),
                projections(d).len()
            );
        }
        if let Some(m) = &self.mask
            && m.bits.len() != dm.b * dm.heads * dm.t * dm.t
        {
            candle_core::bail!("attention: dropout mask does not match (B, heads, T, T)");
        }
        let (qkv, probs, a, y) = self.run(x, p, &dm);
        if self.keep {
            let _ = self.kept.set((qkv, probs, a));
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
        let (b, t, d) = x.dims3()?;
        let dm = Dims::new(b, t, d, self.heads)?;
        let m = b * t;
        let (dx, dp) = with_values(x, |xv| {
            with_values(p, |pv| {
                with_values(grad, |g| {
                    let recomputed;
                    let (qkv, probs, a) = match self.kept.get() {
                        Some((qkv, probs, a)) => (qkv.as_slice(), probs.as_slice(), a.as_slice()),
                        None => {
                            recomputed = self.run(xv, pv, &dm);
                            (
                                recomputed.0.as_slice(),
                                recomputed.1.as_slice(),
                                recomputed.2.as_slice(),
                            )
                        }
                    };
                    let (w_in, _, w_out, _) = projections(d).split(pv);
                    let mut dp = vec![0f32; pv.len()];
                    let (dw_in, db_in, dw_out, db_out) = projections(d).split_mut(&mut dp);
                    linear_backward(a, w_out, g, (m, d), (dw_out, db_out), false);
                    let da = linear_input_grad(g, w_out, m, d);
                    let dqkv = backward(qkv, &da, probs, &dm, self.mask.as_deref());
                    let dx = linear_backward(xv, w_in, &dqkv, (m, d), (dw_in, db_in), x.track_op());
                    Ok((dx, dp))
                })
            })
        })?;
        let dx = dx.map(|v| tensor(v, x.dims())).transpose()?;
        Ok((dx, Some(tensor(dp, p.dims())?)))
    }
}

/// PyTorch's `nn.MultiheadAttention` (self-attention, packed input projection) of `x` (B, T, d) as one
/// op: `in_proj` (weight (3d, d), bias (3d)), `heads` heads with dropout `mask` on the probabilities
/// (B, heads, T, T), `out_proj` (weight (d, d), bias (d)).
pub fn multi_head_attention(
    x: &Tensor,
    (w_in, b_in): (&Tensor, &Tensor),
    (w_out, b_out): (&Tensor, &Tensor),
    heads: usize,
    mask: Option<Arc<Mask>>,
) -> Result<Tensor> {
    let (_, _, d) = x.dims3()?;
    let params = projections(d).flatten((w_in, b_in), (w_out, b_out), "attention")?;
    let keep = x.track_op() || params.track_op();
    multi_head_attention_keeping(x, &params, heads, mask, keep)
}

/// [`multi_head_attention`] on the flat parameters, keeping what the backward pass needs or not (then
/// it recomputes it).
pub(super) fn multi_head_attention_keeping(
    x: &Tensor,
    params: &Tensor,
    heads: usize,
    mask: Option<Arc<Mask>>,
    keep: bool,
) -> Result<Tensor> {
    x.contiguous()?.apply_op2(
        params,
        SelfAttentionOp {
            heads,
            mask,
            kept: OnceLock::new(),
            keep,
        },
    )
}
