//! LayerNorm as one op with a hand-written backward, optionally fused with the residual connection and
//! the dropout before it (`LayerNorm(x + dropout(s))`, PyTorch's post-norm encoder layer).
//!
//! Composed from candle ops, a LayerNorm is nine elementwise and reduction ops each way; candle-nn's fused
//! `layer_norm` has no backward pass.

use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};

use super::cpu::{Mask, rows_with_sums, slice, tensor, with_values};

/// Lanes of the row sums: independent partial sums, so that the adds of a 64-value row do not wait on
/// each other (one running sum made the LayerNorm passes latency-bound).
const LANES: usize = 8;

/// `sum f(i)` for `i < n` in [`LANES`] partial sums, added in a fixed order (the same bits on any
/// thread).
#[inline(always)]
fn lane_sum(n: usize, f: impl Fn(usize) -> f32) -> f32 {
    let mut acc = [0f32; LANES];
    let full = n / LANES * LANES;
    for c in (0..full).step_by(LANES) {
        for (l, a) in acc.iter_mut().enumerate() {
            *a += f(c + l);
        }
    }
    for (a, i) in acc.iter_mut().zip(full..n) {
        *a += f(i);
    }
    ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]))
}

/// Mean and 1/std of one row (biased variance, PyTorch's).
#[inline(always)]
fn moments(z: &[f32], eps: f32) -> (f32, f32) {
    let d = z.len();
    let mean = lane_sum(d, |i| z[i]) / d as f32;
    let var = lane_sum(d, |i| (z[i] - mean) * (z[i] - mean)) / d as f32;
    (mean, 1.0 / (var + eps).sqrt())
}

#[inline(always)]
fn normalise_row(z: &[f32], w: &[f32], b: &[f32], eps: f32, out: &mut [f32]) {
    let (mean, rstd) = moments(z, eps);
    for (((o, &v), &wv), &bv) in out.iter_mut().zip(z).zip(w).zip(b) {
        *o = (v - mean) * rstd * wv + bv;
    }
}

/// The gradient of one row: `dz` from `dy`, and the row's share of (dw, db) added into `acc` (2d).
#[inline(always)]
fn backward_row(z: &[f32], w: &[f32], dy: &[f32], eps: f32, dz: &mut [f32], acc: &mut [f32]) {
    let d = z.len();
    let (w, dy, dz) = (&w[..d], &dy[..d], &mut dz[..d]);
    let (mean, rstd) = moments(z, eps);
    // `dz` holds the normalised row until the last pass.
    for (x, &v) in dz.iter_mut().zip(z) {
        *x = (v - mean) * rstd;
    }
    let (dw, db) = acc.split_at_mut(d);
    for (((a, b), &xhat), &g) in dw.iter_mut().zip(db.iter_mut()).zip(dz.iter()).zip(dy) {
        *a += g * xhat;
        *b += g;
    }
    let a = lane_sum(d, |i| dy[i] * w[i]) / d as f32;
    let bsum = lane_sum(d, |i| dy[i] * w[i] * dz[i]) / d as f32;
    for ((x, &g), &wv) in dz.iter_mut().zip(dy).zip(w) {
        *x = rstd * (g * wv - a - *x * bsum);
    }
}

/// `LayerNorm(x [+ dropout(s)])` with weight and bias packed as one (2d) tensor `wb`.
struct NormOp {
    eps: f32,
    /// With a residual: the dropout mask on `s` (none when not training).
    residual: Option<Option<Arc<Mask>>>,
}

impl NormOp {
    /// Row `r` of the output, compiled for AVX2 where the CPU has it (no FMA, so AVX2 and SSE2 builds
    /// give the same bits).
    #[allow(clippy::too_many_arguments)]
    fn forward_row(
        &self,
        x: &[f32],
        s: &[f32],
        r: usize,
        w: &[f32],
        b: &[f32],
        buf: &mut [f32],
        o: &mut [f32],
    ) {
        #[cfg(target_arch = "x86_64")]
        if crate::kernels::Isa::best() >= crate::kernels::Isa::Avx2 {
            // SAFETY: `Isa::best()` is at most what the CPU runs, so the CPU has AVX2.
            return unsafe { self.forward_row_avx2(x, s, r, w, b, buf, o) };
        }
        self.forward_row_body(x, s, r, w, b, buf, o);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn forward_row_avx2(
        &self,
        x: &[f32],
        s: &[f32],
        r: usize,
        w: &[f32],
        b: &[f32],
        buf: &mut [f32],
        o: &mut [f32],
    ) {
        self.forward_row_body(x, s, r, w, b, buf, o);
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn forward_row_body(
        &self,
        x: &[f32],
        s: &[f32],
        r: usize,
        w: &[f32],
        b: &[f32],
        buf: &mut [f32],
        o: &mut [f32],
    ) {
        self.input(x, s, r, w.len(), buf);
        normalise_row(buf, w, b, self.eps, o);
    }

    /// Row `r` of the backward pass (its `dz` and its share of the parameter gradients into `acc`),
    /// compiled for AVX2 where the CPU has it, as [`NormOp::forward_row`].
    #[allow(clippy::too_many_arguments)]
    fn backward_row(
        &self,
        x: &[f32],
        s: &[f32],
        r: usize,
        w: &[f32],
        dy: &[f32],
        buf: &mut [f32],
        dz: &mut [f32],
        acc: &mut [f32],
    ) {
        #[cfg(target_arch = "x86_64")]
        if crate::kernels::Isa::best() >= crate::kernels::Isa::Avx2 {
            // SAFETY: `Isa::best()` is at most what the CPU runs, so the CPU has AVX2.
            return unsafe { self.backward_row_avx2(x, s, r, w, dy, buf, dz, acc) };
        }
        self.backward_row_body(x, s, r, w, dy, buf, dz, acc);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    fn backward_row_avx2(
        &self,
        x: &[f32],
        s: &[f32],
        r: usize,
        w: &[f32],
        dy: &[f32],
        buf: &mut [f32],
        dz: &mut [f32],
        acc: &mut [f32],
    ) {
        self.backward_row_body(x, s, r, w, dy, buf, dz, acc);
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn backward_row_body(
        &self,
        x: &[f32],
        s: &[f32],
        r: usize,
        w: &[f32],
        dy: &[f32],
        buf: &mut [f32],
        dz: &mut [f32],
        acc: &mut [f32],
    ) {
        self.input(x, s, r, w.len(), buf);
        backward_row(buf, w, dy, self.eps, dz, acc);
    }

    /// The row that is normalised: `x` or `x + dropout(s)`.
    #[inline(always)]
    fn input(&self, x: &[f32], s: &[f32], r: usize, d: usize, buf: &mut [f32]) {
        let xr = &x[r * d..(r + 1) * d];
        match &self.residual {
            None => buf.copy_from_slice(xr),
            Some(mask) => {
                let sr = &s[r * d..(r + 1) * d];
                match mask {
                    Some(m) => {
                        let bits = &m.bits[r * d..(r + 1) * d];
                        for (((o, &xv), &sv), &bit) in buf.iter_mut().zip(xr).zip(sr).zip(bits) {
                            *o = xv + sv * (f32::from(bit) * m.keep);
                        }
                    }
                    None => {
                        for ((o, &xv), &sv) in buf.iter_mut().zip(xr).zip(sr) {
                            *o = xv + sv;
                        }
                    }
                }
            }
        }
    }
}

impl CustomOp3 for NormOp {
    fn name(&self) -> &'static str {
        "layer-norm"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        ss: &CpuStorage,
        sl: &Layout,
        ws: &CpuStorage,
        wl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        use rayon::prelude::*;
        let x = slice(xs, xl, "layer norm input")?;
        let s = slice(ss, sl, "layer norm residual")?;
        let wb = slice(ws, wl, "layer norm parameters")?;
        let d = wb.len() / 2;
        if d == 0 || !x.len().is_multiple_of(d) || (self.residual.is_some() && s.len() != x.len()) {
            candle_core::bail!("layer norm: {} inputs do not fit rows of {d}", x.len());
        }
        if let Some(Some(m)) = &self.residual
            && m.bits.len() != x.len()
        {
            candle_core::bail!("layer norm: dropout mask does not match the input");
        }
        let (w, b) = wb.split_at(d);
        let mut out = vec![0f32; x.len()];
        out.par_chunks_mut(d).with_min_len(64).enumerate().for_each_init(
            || vec![0f32; d],
            |buf, (r, o)| self.forward_row(x, s, r, w, b, buf, o),
        );
        Ok((CpuStorage::F32(out), xl.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        s: &Tensor,
        wb: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let d = wb.elem_count() / 2;
        let rows = x.elem_count() / d;
        let mut dz = vec![0f32; x.elem_count()];
        let mut run = |xv: &[f32], sv: &[f32]| {
            with_values(wb, |wbv| {
                with_values(grad, |gv| {
                    let w = &wbv[..d];
                    Ok(rows_with_sums(rows, d, &mut dz, 2 * d, |r, dzr, acc, buf| {
                        self.backward_row(xv, sv, r, w, &gv[r * d..(r + 1) * d], buf, dzr, acc)
                    }))
                })
            })
        };
        let dwb = with_values(x, |xv| match self.residual {
            Some(_) => with_values(s, |sv| run(xv, sv)),
            None => run(xv, &[]),
        })?;
        let ds = match &self.residual {
            None => None,
            // The residual's gradient through its dropout, written in one pass.
            Some(Some(m)) => Some(tensor(m.applied(&dz), s.dims())?),
            Some(None) => Some(tensor(dz.clone(), s.dims())?),
        };
        Ok((Some(tensor(dz, x.dims())?), ds, Some(tensor(dwb, &[2 * d])?)))
    }
}

/// LayerNorm over the last dimension with PyTorch's `weight` and `bias` (biased variance).
pub fn layer_norm(x: &Tensor, w: &Tensor, b: &Tensor, eps: f32) -> Result<Tensor> {
    let wb = Tensor::cat(&[w, b], 0)?;
    let x = x.contiguous()?;
    // The second operand is unused without a residual; `x` stands in for it.
    x.apply_op3(&x, &wb, NormOp { eps, residual: None })
}

/// `LayerNorm(x + dropout(s))`, `mask` the dropout on `s` (none in inference).
pub fn add_layer_norm(
    x: &Tensor,
    s: &Tensor,
    mask: Option<Arc<Mask>>,
    w: &Tensor,
    b: &Tensor,
    eps: f32,
) -> Result<Tensor> {
    let wb = Tensor::cat(&[w, b], 0)?;
    x.contiguous()?.apply_op3(
        &s.contiguous()?,
        &wb,
        NormOp {
            eps,
            residual: Some(mask),
        },
    )
}
