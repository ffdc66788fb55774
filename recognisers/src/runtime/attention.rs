//! Multi-head self-attention for one window, up to (not including) the output projection.

use crate::kernels::{
    Epilogue, Isa, Mat, PANEL, PackedB, Panels, gemm, pack_rows_into, pack_transposed_into, panels_len,
    softmax_rows,
};

/// Scratch for one layer's attention, sized once for `t` tokens of width `d` and `heads` heads.
#[derive(Debug, Clone)]
pub(super) struct Attention {
    t: usize,
    d: usize,
    heads: usize,
    /// Row stride of `scores`: `t` rounded up to whole panels.
    tpad: usize,
    /// Q, K, V side by side: `t` rows of `3d`.
    qkv: Vec<f32>,
    /// One head's keys, transposed and packed as the right operand of `Q K^T`.
    kt: Vec<f32>,
    /// One head's values, packed when the head width is not a whole number of panels.
    vp: Vec<f32>,
    scores: Vec<f32>,
    /// The heads' outputs side by side: `t` rows of `d` (only the query rows asked for are written).
    pub(super) out: Vec<f32>,
}

impl Attention {
    pub(super) fn new(t: usize, d: usize, heads: usize) -> Attention {
        let dk = d / heads;
        let tpad = panels_len(t) * PANEL;
        Attention {
            t,
            d,
            heads,
            tpad,
            qkv: vec![0.0; t * 3 * d],
            kt: vec![0.0; tpad * dk],
            vp: vec![0.0; panels_len(dk) * PANEL * t],
            scores: vec![0.0; t * tpad],
            out: vec![0.0; t * d],
        }
    }

    /// Attention of `x` (`t` rows of `d`) with itself, for query rows `0..q_rows` only (the keys and
    /// values always cover every row), into `self.out`. `in_proj` is PyTorch's packed `in_proj_weight`
    /// as `x W^T`, with the query part already scaled by `1/sqrt(dk)`.
    pub(super) fn run(&mut self, isa: Isa, x: &[f32], in_proj: &PackedB, in_b: &[f32], q_rows: usize) {
        let (t, d) = (self.t, self.d);
        let dk = d / self.heads;
        let ld = 3 * d;
        let w = in_proj.view();
        if q_rows < t && d.is_multiple_of(PANEL) {
            // Only the query rows that will be read: Q for those rows, K and V for all.
            let q = Mat::new(&x[..q_rows * d], q_rows, d);
            gemm(
                isa,
                q,
                w.columns(0, d),
                &mut self.qkv,
                ld,
                Epilogue::bias(&in_b[..d]),
            );
            let kv = Epilogue::bias(&in_b[d..]);
            gemm(
                isa,
                Mat::new(x, t, d),
                w.columns(d, ld),
                &mut self.qkv[d..],
                ld,
                kv,
            );
        } else {
            gemm(isa, Mat::new(x, t, d), w, &mut self.qkv, ld, Epilogue::bias(in_b));
        }
        for h in 0..self.heads {
            let (q0, k0, v0) = (h * dk, d + h * dk, 2 * d + h * dk);
            let keys = pack_transposed_into(&self.qkv[k0..], dk, t, ld, &mut self.kt);
            let q = Mat::strided(&self.qkv[q0..], q_rows, dk, ld);
            gemm(isa, q, keys, &mut self.scores, self.tpad, Epilogue::default());
            softmax_rows(isa, &mut self.scores, q_rows, t, self.tpad);
            let values = if dk.is_multiple_of(PANEL) {
                Panels::row_major(&self.qkv[v0..], t, dk, ld)
            } else {
                pack_rows_into(&self.qkv[v0..], t, dk, ld, &mut self.vp)
            };
            let p = Mat::strided(&self.scores, q_rows, t, self.tpad);
            gemm(isa, p, values, &mut self.out[q0..], d, Epilogue::default());
        }
    }
}
