//! A linear layer as one op with a hand-written backward: `y = act(dropout(x) W^T + b [+ table])`.
//!
//! candle's `Linear` is a matmul, a broadcast bias add (whose backward reduces over the batch with a
//! generic strided sum) and separate activation and dropout ops, each allocating and each adding a
//! gradient buffer in the backward pass. Here the bias seeds the product's destination, the activation and
//! the input dropout are applied in the same pass, and the backward pass is three matrix products and one
//! fixed-order column sum.

use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp3, Layout, Module, Result, Shape, Tensor};
use candle_nn::VarBuilder;

use super::cpu::{Mask, column_sums, slice, tensor, with_values};
use super::matmul::{Mat, gemm};

/// What the dense op does besides the product.
#[derive(Debug, Clone, Default)]
pub struct DenseExtras {
    /// ReLU on the output.
    pub relu: bool,
    /// Dropout on the input (the mask of the input's shape).
    pub input_mask: Option<Arc<Mask>>,
    /// Added to output row `r`: row `r % period` of a `(period, out)` table (the positional encoding).
    pub row_table: Option<Arc<Vec<f32>>>,
}

struct DenseOp {
    extras: DenseExtras,
}

impl DenseOp {
    /// The input the product sees (after dropout).
    fn input<'a>(&self, x: &'a [f32], scratch: &'a mut Vec<f32>) -> &'a [f32] {
        match &self.extras.input_mask {
            Some(m) => {
                *scratch = m.applied(x);
                scratch
            }
            None => x,
        }
    }
}

fn dims(x: &Layout, w: &Layout) -> Result<(usize, usize, usize)> {
    let (n, k) = w.shape().dims2()?;
    let xk = x.shape().dims().last().copied().unwrap_or(0);
    if xk != k {
        candle_core::bail!("dense: input width {xk} does not match the weight's {k}");
    }
    Ok((x.shape().elem_count() / k.max(1), n, k))
}

impl CustomOp3 for DenseOp {
    fn name(&self) -> &'static str {
        "dense"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        ws: &CpuStorage,
        wl: &Layout,
        bs: &CpuStorage,
        bl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (m, n, k) = dims(xl, wl)?;
        let x = slice(xs, xl, "dense input")?;
        let w = slice(ws, wl, "dense weight")?;
        let b = slice(bs, bl, "dense bias")?;
        if b.len() != n {
            candle_core::bail!("dense: bias of {} values for {n} outputs", b.len());
        }
        if let Some(mask) = &self.extras.input_mask
            && mask.bits.len() != x.len()
        {
            candle_core::bail!(
                "dense: dropout mask of {} values for {} inputs",
                mask.bits.len(),
                x.len()
            );
        }
        let mut scratch = Vec::new();
        let xin = self.input(x, &mut scratch);
        let mut out = match &self.extras.row_table {
            Some(table) => {
                let period = table.len() / n.max(1);
                if period == 0 || table.len() != period * n {
                    candle_core::bail!("dense: row table of {} values for {n} outputs", table.len());
                }
                // As in `linear`, with each row's table row added to the bias that seeds it.
                let mut out = Vec::with_capacity(m * n);
                for r in 0..m {
                    let t = &table[(r % period) * n..(r % period + 1) * n];
                    out.extend(b.iter().zip(t).map(|(&bv, &tv)| bv + tv));
                }
                add_product(&mut out, xin, w, m, k);
                out
            }
            None => linear(xin, w, b, m, k),
        };
        if self.extras.relu {
            for v in &mut out {
                *v = v.max(0.0);
            }
        }
        let mut shape = xl.shape().dims().to_vec();
        if let Some(last) = shape.last_mut() {
            *last = n;
        }
        Ok((CpuStorage::F32(out), Shape::from(shape)))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (n, k) = w.dims2()?;
        let m = x.elem_count() / k.max(1);
        let (dx, dw, db) = with_values(grad, |gv| {
            // Through the ReLU: no gradient where the output was clamped.
            let masked = if self.extras.relu {
                Some(with_values(res, |r| {
                    Ok(gv
                        .iter()
                        .zip(r)
                        .map(|(&g, &y)| if y > 0.0 { g } else { 0.0 })
                        .collect::<Vec<f32>>())
                })?)
            } else {
                None
            };
            let g: &[f32] = masked.as_deref().unwrap_or(gv);
            let (mut dw, mut db) = (vec![0f32; n * k], vec![0f32; n]);
            let dx = with_values(x, |xv| {
                with_values(w, |wv| {
                    let mut scratch = Vec::new();
                    let xin = self.input(xv, &mut scratch);
                    let mut dx = linear_backward(xin, wv, g, (m, k), (&mut dw, &mut db), x.track_op());
                    if let (Some(dx), Some(mask)) = (&mut dx, &self.extras.input_mask) {
                        mask.apply_in_place(dx);
                    }
                    Ok(dx)
                })
            })?;
            Ok((dx, dw, db))
        })?;
        let dx = dx.map(|v| tensor(v, x.dims())).transpose()?;
        Ok((dx, Some(tensor(dw, &[n, k])?), Some(tensor(db, &[n])?)))
    }
}

/// The parameters of two linear layers laid end to end as one flat vector, `w1 | b1 | w2 | b2`
/// (PyTorch layouts, `w` (out, in)): how the fused blocks take them, a candle op having at most three
/// inputs.
#[derive(Debug, Clone, Copy)]
pub(super) struct TwoLinears {
    /// (out, in) of the first and of the second layer.
    pub first: (usize, usize),
    pub second: (usize, usize),
}

impl TwoLinears {
    /// The flat tensor of the two layers' `(weight, bias)`, checked against this layout.
    pub fn flatten(
        &self,
        (w1, b1): (&Tensor, &Tensor),
        (w2, b2): (&Tensor, &Tensor),
        what: &str,
    ) -> Result<Tensor> {
        let ((n1, k1), (n2, k2)) = (self.first, self.second);
        if w1.dims() != [n1, k1] || b1.dims() != [n1] || w2.dims() != [n2, k2] || b2.dims() != [n2] {
            candle_core::bail!(
                "{what}: weights {:?} / {:?} and biases {:?} / {:?}, expected [{n1}, {k1}] / [{n2}, {k2}] and [{n1}] / [{n2}]",
                w1.dims(),
                w2.dims(),
                b1.dims(),
                b2.dims()
            );
        }
        Tensor::cat(&[&w1.flatten_all()?, b1, &w2.flatten_all()?, b2], 0)
    }

    pub fn len(&self) -> usize {
        let ((n1, k1), (n2, k2)) = (self.first, self.second);
        n1 * k1 + n1 + n2 * k2 + n2
    }

    /// The starts of `b1`, `w2` and `b2`.
    fn cuts(&self) -> [usize; 3] {
        let ((n1, k1), (n2, k2)) = (self.first, self.second);
        let b1 = n1 * k1;
        [b1, b1 + n1, b1 + n1 + n2 * k2]
    }

    /// `(w1, b1, w2, b2)` of a flat vector of [`TwoLinears::len`] values.
    pub fn split<'a>(&self, p: &'a [f32]) -> (&'a [f32], &'a [f32], &'a [f32], &'a [f32]) {
        let [c1, c2, c3] = self.cuts();
        let (w1, rest) = p.split_at(c1);
        let (b1, rest) = rest.split_at(c2 - c1);
        let (w2, b2) = rest.split_at(c3 - c2);
        (w1, b1, w2, b2)
    }

    /// [`TwoLinears::split`] for writing (the parameters' gradients).
    pub fn split_mut<'a>(
        &self,
        p: &'a mut [f32],
    ) -> (&'a mut [f32], &'a mut [f32], &'a mut [f32], &'a mut [f32]) {
        let [c1, c2, c3] = self.cuts();
        let (w1, rest) = p.split_at_mut(c1);
        let (b1, rest) = rest.split_at_mut(c2 - c1);
        let (w2, b2) = rest.split_at_mut(c3 - c2);
        (w1, b1, w2, b2)
    }
}

/// `x W^T + b` for `x` (m, k) and a PyTorch-layout `w` (n, k).
pub(super) fn linear(x: &[f32], w: &[f32], b: &[f32], m: usize, k: usize) -> Vec<f32> {
    // The bias rows seed the product's destination, written once rather than zeroed first.
    let mut y = Vec::with_capacity(m * b.len());
    for _ in 0..m {
        y.extend_from_slice(b);
    }
    add_product(&mut y, x, w, m, k);
    y
}

/// `y += x W^T` for `x` (m, k), a PyTorch-layout `w` (n, k) and `y` (m, n).
fn add_product(y: &mut [f32], x: &[f32], w: &[f32], m: usize, k: usize) {
    let n = w.len() / k.max(1);
    gemm(m, n, k, y, n, true, Mat::rows(x, k), Mat::cols(w, k), 1.0);
}

/// The gradients of a linear layer `y = x W^T + b` (`x` (m, k)) from `g` (m, n): `(dW, db)` written into
/// the given slices, and `dx = G W` when asked for.
pub(super) fn linear_backward(
    x: &[f32],
    w: &[f32],
    g: &[f32],
    (m, k): (usize, usize),
    (dw, db): (&mut [f32], &mut [f32]),
    want_dx: bool,
) -> Option<Vec<f32>> {
    let n = db.len();
    db.copy_from_slice(&column_sums(m, n, |r, acc| {
        for (a, &v) in acc.iter_mut().zip(&g[r * n..(r + 1) * n]) {
            *a += v;
        }
    }));
    gemm(n, k, m, dw, k, false, Mat::cols(g, n), Mat::rows(x, k), 1.0);
    want_dx.then(|| linear_input_grad(g, w, m, k))
}

/// `dx = G W` (m, k) for a linear layer with a PyTorch-layout weight `w` (n, k) and output gradient `g` (m, n).
pub(super) fn linear_input_grad(g: &[f32], w: &[f32], m: usize, k: usize) -> Vec<f32> {
    let n = w.len() / k.max(1);
    let mut dx = vec![0f32; m * k];
    gemm(m, k, n, &mut dx, k, false, Mat::rows(g, n), Mat::rows(w, k), 1.0);
    dx
}

/// A linear layer with PyTorch's parameter names (`weight` (out, in), `bias` (out)), run as one fused op.
pub struct Dense {
    weight: Tensor,
    bias: Tensor,
}

impl Dense {
    /// Weights from (or, with a `VarMap`, initialised into) `vb`, as `candle_nn::linear`.
    pub fn new(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Dense> {
        let l = candle_nn::linear(in_dim, out_dim, vb)?;
        let bias = match l.bias() {
            Some(b) => b.clone(),
            None => candle_core::bail!("dense layer without a bias"),
        };
        Ok(Dense {
            weight: l.weight().clone(),
            bias,
        })
    }

    pub fn from_parts(weight: Tensor, bias: Tensor) -> Dense {
        Dense { weight, bias }
    }

    /// The weight (out, in) and the bias (out).
    pub fn parts(&self) -> (&Tensor, &Tensor) {
        (&self.weight, &self.bias)
    }

    /// `act(dropout(x) W^T + b [+ table])` over the last dimension of `x`.
    pub fn forward_with(&self, x: &Tensor, extras: DenseExtras) -> Result<Tensor> {
        x.contiguous()?
            .apply_op3(&self.weight, &self.bias, DenseOp { extras })
    }
}

impl Module for Dense {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_with(x, DenseExtras::default())
    }
}
