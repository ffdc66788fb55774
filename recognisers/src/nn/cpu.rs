//! Plumbing for the fused CPU ops: reading a tensor's values, fixed-order row reductions and the dropout
//! masks.
//!
//! Every parallel loop here splits work into pieces whose arithmetic does not depend on the number of
//! threads (rows, batch items, fixed blocks of rows reduced in block order), so a seeded run gives the same
//! bits on one thread and on many.

use candle_core::{CpuStorage, Layout, Result, Storage, Tensor};
use rand::Rng;

use super::TrainRng;
use crate::kernels::{self, Isa};

/// Rows per block of the column reductions; fixed so that the summation order never depends on threads.
const REDUCE_BLOCK: usize = 256;

/// The contiguous f32 values of a CPU storage seen through `layout`.
pub fn slice<'a>(s: &'a CpuStorage, layout: &Layout, what: &str) -> Result<&'a [f32]> {
    let all = s.as_slice::<f32>()?;
    match layout.contiguous_offsets() {
        Some((a, b)) => Ok(&all[a..b]),
        None => candle_core::bail!("{what}: expected a contiguous f32 tensor"),
    }
}

/// Run `f` on the contiguous f32 values of `t` (copied first if `t` is strided).
pub fn with_values<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> Result<R>) -> Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    match &*storage {
        Storage::Cpu(s) => f(slice(s, layout, "fused op")?),
        _ => candle_core::bail!("the fused training ops run on the CPU only"),
    }
}

/// A tensor on the CPU holding `values` in `shape`.
pub fn tensor(values: Vec<f32>, shape: &[usize]) -> Result<Tensor> {
    Tensor::from_vec(values, shape, &candle_core::Device::Cpu)
}

/// A pass over `rows` rows that writes `row_len` values per row into `out` and sums `width` values per
/// row into one total. Rows run in fixed blocks (in parallel); block totals are added in block order, so
/// the total does not depend on the number of threads. `f(r, out_row, acc, scratch)` handles row `r`;
/// `scratch` holds `row_len` values for its own use.
pub fn rows_with_sums(
    rows: usize,
    row_len: usize,
    out: &mut [f32],
    width: usize,
    f: impl Fn(usize, &mut [f32], &mut [f32], &mut [f32]) + Sync,
) -> Vec<f32> {
    use rayon::prelude::*;
    assert!(
        row_len > 0 && out.len() >= rows * row_len,
        "row pass output too small"
    );
    let partial: Vec<Vec<f32>> = out[..rows * row_len]
        .par_chunks_mut(REDUCE_BLOCK * row_len)
        .enumerate()
        .map(|(blk, block)| {
            let mut acc = vec![0f32; width];
            let mut scratch = vec![0f32; row_len];
            for (i, row) in block.chunks_exact_mut(row_len).enumerate() {
                f(blk * REDUCE_BLOCK + i, row, &mut acc, &mut scratch);
            }
            acc
        })
        .collect();
    let mut total = vec![0f32; width];
    for p in partial {
        for (o, v) in total.iter_mut().zip(p) {
            *o += v;
        }
    }
    total
}

/// Column sums over `rows` rows: `f(r, acc)` adds row `r` into `acc` (`width` values). Fixed-order blocks.
pub fn column_sums(rows: usize, width: usize, f: impl Fn(usize, &mut [f32]) + Sync) -> Vec<f32> {
    use rayon::prelude::*;
    let blocks = rows.div_ceil(REDUCE_BLOCK);
    let partial: Vec<Vec<f32>> = (0..blocks)
        .into_par_iter()
        .map(|blk| {
            let mut acc = vec![0f32; width];
            for r in blk * REDUCE_BLOCK..rows.min((blk + 1) * REDUCE_BLOCK) {
                f(r, &mut acc);
            }
            acc
        })
        .collect();
    let mut out = vec![0f32; width];
    for p in partial {
        for (o, v) in out.iter_mut().zip(p) {
            *o += v;
        }
    }
    out
}

/// Keep (1) / drop (0) decisions of the seeded hash stream into `bits`.
fn fill_mask(bits: &mut [u8], lo: u32, hi: u32, threshold: u32) {
    #[cfg(target_arch = "x86_64")]
    if Isa::best() >= Isa::Avx2 {
        // SAFETY: `Isa::best()` is at most what the CPU runs, so the CPU has AVX2.
        return unsafe { fill_mask_avx2(bits, lo, hi, threshold) };
    }
    fill_mask_body(bits, lo, hi, threshold);
}

/// The same loop compiled for AVX2 (eight hashes at a time; integer arithmetic, so the same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fill_mask_avx2(bits: &mut [u8], lo: u32, hi: u32, threshold: u32) {
    fill_mask_body(bits, lo, hi, threshold);
}

#[inline(always)]
fn fill_mask_body(bits: &mut [u8], lo: u32, hi: u32, threshold: u32) {
    for (i, b) in bits.iter_mut().enumerate() {
        let z = triple32((i as u32).wrapping_add(lo)) ^ hi;
        *b = u8::from(triple32(z) >= threshold);
    }
}

/// Softmax of each `t`-value row of `p` in place.
pub fn softmax_rows(p: &mut [f32], t: usize) {
    // On AVX2 the inference kernels' softmax (FMA exponentials, four rows interleaved); the AVX-512
    // path keeps the loop below, which is what was measured there.
    if Isa::best() == Isa::Avx2 {
        return kernels::softmax_rows(Isa::Avx2, p, p.len() / t.max(1), t, t);
    }
    #[cfg(target_arch = "x86_64")]
    if Isa::best() >= Isa::Avx2 {
        // SAFETY: `Isa::best()` is at most what the CPU runs, so the CPU has AVX2.
        return unsafe { softmax_rows_avx2(p, t) };
    }
    softmax_rows_body(p, t);
}

/// The same loops compiled for AVX2. No FMA and no reordered sums, so the bits do not change.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn softmax_rows_avx2(p: &mut [f32], t: usize) {
    softmax_rows_body(p, t);
}

#[inline(always)]
fn softmax_rows_body(p: &mut [f32], t: usize) {
    for row in p.chunks_exact_mut(t) {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        for v in row.iter_mut() {
            *v = exp_nonpositive(*v - max);
        }
        let sum: f32 = row.iter().sum();
        let inv = 1.0 / sum;
        for v in row.iter_mut() {
            *v *= inv;
        }
    }
}

/// The softmax's backward pass on each `t`-value row, in place: `g = p * (g - sum(g * p))`, where `g`
/// enters as the gradient of the probabilities `p`.
pub fn softmax_backward_rows(g: &mut [f32], p: &[f32], t: usize) {
    #[cfg(target_arch = "x86_64")]
    if Isa::best() >= Isa::Avx2 {
        // SAFETY: `Isa::best()` is at most what the CPU runs, so the CPU has AVX2.
        return unsafe { softmax_backward_rows_avx2(g, p, t) };
    }
    softmax_backward_rows_body(g, p, t);
}

/// The same loops compiled for AVX2 (no FMA, the same order of sums: the same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn softmax_backward_rows_avx2(g: &mut [f32], p: &[f32], t: usize) {
    softmax_backward_rows_body(g, p, t);
}

#[inline(always)]
fn softmax_backward_rows_body(g: &mut [f32], p: &[f32], t: usize) {
    for (gr, pr) in g.chunks_exact_mut(t).zip(p.chunks_exact(t)) {
        // Eight running sums in a fixed order: one sum down the row is a chain of dependent adds that
        // no compiler may reorder, and it was most of the attention backward's own time.
        let mut lanes = [0f32; 8];
        let (gh, gt) = gr.split_at(t - t % 8);
        let (ph, pt) = pr.split_at(t - t % 8);
        for (gc, pc) in gh.chunks_exact(8).zip(ph.chunks_exact(8)) {
            for i in 0..8 {
                lanes[i] += gc[i] * pc[i];
            }
        }
        let mut dot =
            ((lanes[0] + lanes[4]) + (lanes[1] + lanes[5])) + ((lanes[2] + lanes[6]) + (lanes[3] + lanes[7]));
        for (gv, pv) in gt.iter().zip(pt) {
            dot += gv * pv;
        }
        for (gv, &pv) in gr.iter_mut().zip(pr) {
            *gv = pv * (*gv - dot);
        }
    }
}

/// Chris Wellons' `triple32` integer hash: a bijection on u32 with near-ideal avalanche.
#[inline(always)]
fn triple32(mut x: u32) -> u32 {
    x ^= x >> 17;
    x = x.wrapping_mul(0xed5a_d4bb);
    x ^= x >> 11;
    x = x.wrapping_mul(0xac4c_1b51);
    x ^= x >> 15;
    x = x.wrapping_mul(0x3184_8bab);
    x ^= x >> 14;
    x
}

/// `e^x` for `x <= 0` (softmax after subtracting the row maximum), Cephes' `expf` polynomial: within
/// a few ulp of `f32::exp` on [-87, 0], and `e^-87` below. Written without calls so that loops vectorise.
#[inline(always)]
pub fn exp_nonpositive(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const C1: f32 = 0.693_359_4;
    const C2: f32 = -2.121_944_4e-4;
    let x = x.max(-87.0);
    // Round to nearest through the 1.5 * 2^23 trick (|x * log2 e| < 2^22 here): the sum's low mantissa
    // bits hold the integer, so 2^n comes from bit arithmetic rather than a (saturating, scalar) cast.
    let shifted = x * LOG2E + 12_582_912.0;
    let n = shifted - 12_582_912.0;
    let r = x - n * C1 - n * C2;
    let mut y = 1.987_569_1e-4;
    y = y * r + 1.398_199_9e-3;
    y = y * r + 8.333_452e-3;
    y = y * r + 4.166_579_6e-2;
    y = y * r + 1.666_666_5e-1;
    y = y * r + 0.5;
    let y = y * r * r + r + 1.0;
    let n_int = shifted.to_bits().wrapping_sub(0x4b40_0000);
    let pow2n = f32::from_bits(n_int.wrapping_add(127) << 23);
    y * pow2n
}

/// A dropout mask: `keep` where the element survives, 0 where it is dropped (probability `p`).
#[derive(Debug, Clone)]
pub struct Mask {
    /// 1 keeps the element, 0 drops it.
    pub bits: Vec<u8>,
    /// The scale of a surviving element, 1 / (1 - p).
    pub keep: f32,
}

impl Mask {
    /// `n` independent draws: one 64-bit seed from `rng`, then a counter-based stream (Wellons' `triple32`
    /// integer hash of the seeded counter), so a mask costs one draw of the training generator and a loop
    /// the compiler vectorises.
    pub fn draw(rng: &TrainRng, n: usize, p: f32) -> Mask {
        // An element is dropped when its 32-bit draw falls below p * 2^32.
        let threshold = (f64::from(p) * 4_294_967_296.0).round().min(u32::MAX as f64) as u32;
        let seed = rng.borrow_mut().random::<u64>();
        let (lo, hi) = (seed as u32, (seed >> 32) as u32);
        let mut bits = vec![0u8; n];
        fill_mask(&mut bits, lo, hi, threshold);
        Mask {
            bits,
            keep: 1.0 / (1.0 - p),
        }
    }

    /// `x * mask`, written in one pass (no zero-filled buffer first: these are the widest
    /// activations of a step).
    pub fn applied(&self, x: &[f32]) -> Vec<f32> {
        let keep = self.keep;
        x.iter()
            .zip(&self.bits)
            .map(|(&v, &b)| v * (f32::from(b) * keep))
            .collect()
    }

    /// `x *= mask`.
    pub fn apply_in_place(&self, x: &mut [f32]) {
        self.apply_in_place_from(0, x);
    }

    /// `x *= mask` for the part of the mask from element `at` on (one attention head's block).
    pub fn apply_in_place_from(&self, at: usize, x: &mut [f32]) {
        let keep = self.keep;
        for (v, &b) in x.iter_mut().zip(&self.bits[at..]) {
            *v *= f32::from(b) * keep;
        }
    }

    /// `x * mask` into `out`, for the part of the mask from element `at` on.
    pub fn apply_from(&self, at: usize, x: &[f32], out: &mut [f32]) {
        let keep = self.keep;
        for ((o, &v), &b) in out.iter_mut().zip(x).zip(&self.bits[at..]) {
            *o = v * (f32::from(b) * keep);
        }
    }
}
