//! Multi-head scaled dot-product self-attention as one op with a hand-written backward.
//!
//! Input: the packed projection `qkv` (B, T, 3d) of `nn.MultiheadAttention` (queries, keys, values, each
//! split into `heads` blocks of d / heads columns); output: the heads' results side by side (B, T, d), ready
//! for the output projection. Per batch item and head: `P = softmax(Q K^T / sqrt(dk))`, dropout on `P`,
//! `Y = P V`. Composed in candle this is two transposed copies, a 4-D batched matmul that issues one small
//! product per (item, head), a softmax of five ops and a dropout, with gradient buffers for each; here the
//! products read the heads in place through strides, and the probabilities are kept for the backward pass.

use std::sync::{Arc, OnceLock};

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::cpu::{Mask, slice, softmax_rows, tensor, with_values};
use super::matmul::{Mat, gemm};

struct AttentionOp {
    heads: usize,
    /// Dropout on the attention probabilities, (B, heads, T, T).
    mask: Option<Arc<Mask>>,
    /// Softmax probabilities of the forward pass (before dropout), kept when a backward pass may follow.
    probs: OnceLock<Vec<f32>>,
    keep_probs: bool,
}

struct Dims {
    b: usize,
    t: usize,
    d: usize,
    dk: usize,
    heads: usize,
    scale: f32,
}

impl Dims {
    fn of(shape: &Shape, heads: usize) -> Result<Dims> {
        let (b, t, d3) = shape.dims3()?;
        let d = d3 / 3;
        if d3 != 3 * d || heads == 0 || !d.is_multiple_of(heads) {
            candle_core::bail!("attention: packed width {d3} does not split into 3 x {heads} heads");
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
            let bits = &m.bits[at..at + p.len()];
            for ((o, &v), &bit) in out.iter_mut().zip(p).zip(bits) {
                *o = v * (f32::from(bit) * m.keep);
            }
            out
        }
        None => p,
    }
}

impl CustomOp1 for AttentionOp {
    fn name(&self) -> &'static str {
        "self-attention"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let dm = Dims::of(l.shape(), self.heads)?;
        let qkv = slice(s, l, "attention input")?;
        let (t, d, heads) = (dm.t, dm.d, dm.heads);
        let tt = t * t;
        if let Some(m) = &self.mask
            && m.bits.len() != dm.b * heads * tt
        {
            candle_core::bail!("attention: dropout mask does not match (B, heads, T, T)");
        }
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
                            head_probs(xb, &dm, h, p);
                            let a = dropped(p, self.mask.as_deref(), (bi * heads + h) * tt, scratch);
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
        if self.keep_probs {
            let _ = self.probs.set(probs);
        }
        Ok((CpuStorage::F32(y), Shape::from((dm.b, t, d))))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let dm = Dims::of(arg.shape(), self.heads)?;
        let (t, d, dk, heads) = (dm.t, dm.d, dm.dk, dm.heads);
        let tt = t * t;
        let mut dqkv = vec![0f32; dm.b * t * 3 * d];
        with_values(arg, |qkv| {
            with_values(grad, |dy| {
                let kept = self.probs.get();
                dqkv.par_chunks_mut(t * 3 * d).enumerate().for_each_init(
                    || (vec![0f32; tt], vec![0f32; tt], vec![0f32; tt]),
                    |(pbuf, abuf, da), (bi, gb)| {
                        let xb = &qkv[bi * t * 3 * d..(bi + 1) * t * 3 * d];
                        let dyb = &dy[bi * t * d..(bi + 1) * t * d];
                        for h in 0..heads {
                            let at = (bi * heads + h) * tt;
                            let p: &[f32] = match kept {
                                Some(all) => &all[at..at + tt],
                                None => {
                                    head_probs(xb, &dm, h, pbuf);
                                    pbuf
                                }
                            };
                            let a = dropped(p, self.mask.as_deref(), at, abuf);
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
                            if let Some(m) = &self.mask {
                                let bits = &m.bits[at..at + tt];
                                for (g, &bit) in da.iter_mut().zip(bits) {
                                    *g *= f32::from(bit) * m.keep;
                                }
                            }
                            // dS = P * (dP - rowsum(dP * P))
                            for (gr, pr) in da.chunks_exact_mut(t).zip(p.chunks_exact(t)) {
                                let dot: f32 = gr.iter().zip(pr).map(|(g, p)| g * p).sum();
                                for (g, &pv) in gr.iter_mut().zip(pr) {
                                    *g = pv * (*g - dot);
                                }
                            }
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
                Ok(())
            })
        })?;
        Ok(Some(tensor(dqkv, arg.dims())?))
    }
}

/// Self-attention of the packed projection `qkv` (B, T, 3d) with `heads` heads, dropout `mask` on the
/// attention probabilities (B, heads, T, T) when training. Returns (B, T, d).
pub fn attention(qkv: &Tensor, heads: usize, mask: Option<Arc<Mask>>) -> Result<Tensor> {
    attention_keeping(qkv, heads, mask, qkv.track_op())
}

/// [`attention`], keeping the probabilities for the backward pass or not (then it recomputes them).
pub(super) fn attention_keeping(
    qkv: &Tensor,
    heads: usize,
    mask: Option<Arc<Mask>>,
    keep_probs: bool,
) -> Result<Tensor> {
    qkv.contiguous()?.apply_op1(AttentionOp {
        heads,
        mask,
        probs: OnceLock::new(),
        keep_probs,
    })
}
