//! Small dense f32 kernels for batch-1 inference: no allocation, no threads, vectorised by the compiler
//! for AVX2+FMA when the CPU has it (checked once at run time) and portable otherwise.
//!
//! The matrices of one ST-TR window are tiny (60 x 64 ...): a general BLAS spends more time packing and
//! allocating than computing there, so the kernel below works straight on row-major operands.

use std::sync::OnceLock;

/// Register block: rows of A and columns of B per micro-tile.
const MR: usize = 4;
const NR: usize = 16;

/// A row-major matrix view: `rows x cols` with `stride` values between row starts.
#[derive(Clone, Copy)]
pub struct Mat<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub stride: usize,
}

impl<'a> Mat<'a> {
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Mat<'a> {
        Mat {
            data,
            rows,
            cols,
            stride: cols,
        }
    }
}

fn has_fma() -> bool {
    static FMA: OnceLock<bool> = OnceLock::new();
    *FMA.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    })
}

/// `c[i][j] = beta * c[i][j] + sum_k a[i][k] * b[k][j]` (+ `bias[j]` when given), with `c` row-major of
/// stride `ldc`. `beta` is 0 (overwrite) or 1 (accumulate).
pub fn matmul(a: Mat, b: Mat, bias: Option<&[f32]>, c: &mut [f32], ldc: usize, accumulate: bool) {
    assert_eq!(a.cols, b.rows, "inner dimensions");
    assert!(
        a.rows == 0 || a.data.len() >= (a.rows - 1) * a.stride + a.cols,
        "A bounds"
    );
    assert!(
        b.rows == 0 || b.data.len() >= (b.rows - 1) * b.stride + b.cols,
        "B bounds"
    );
    assert!(a.rows == 0 || c.len() >= (a.rows - 1) * ldc + b.cols, "C bounds");
    if let Some(bias) = bias {
        assert_eq!(bias.len(), b.cols, "bias length");
    }
    #[cfg(target_arch = "x86_64")]
    if has_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above); bounds were asserted.
        unsafe { matmul_fma(a, b, bias, c, ldc, accumulate) };
        return;
    }
    matmul_body::<false>(a, b, bias, c, ldc, accumulate);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn matmul_fma(a: Mat, b: Mat, bias: Option<&[f32]>, c: &mut [f32], ldc: usize, accumulate: bool) {
    matmul_body::<true>(a, b, bias, c, ldc, accumulate);
}

/// `R` rows of A times a 16-column panel of B, accumulated in 2R AVX registers.
///
/// # Safety
/// AVX2 and FMA must be available; `a` must hold `R` rows of `k` values at stride `lda`, `b` `k` rows of
/// 16 values at stride `ldb`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn panel_fma<const R: usize>(
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    k: usize,
    acc: &mut [[f32; NR]; MR],
) {
    use std::arch::x86_64::*;
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    // SAFETY (whole body): the caller guarantees the bounds above; loads and stores are unaligned.
    unsafe {
        let mut c = [[_mm256_setzero_ps(); 2]; R];
        for kk in 0..k {
            let b0 = _mm256_loadu_ps(pb.add(kk * ldb));
            let b1 = _mm256_loadu_ps(pb.add(kk * ldb + 8));
            for (r, cr) in c.iter_mut().enumerate() {
                let av = _mm256_broadcast_ss(&*pa.add(r * lda + kk));
                cr[0] = _mm256_fmadd_ps(av, b0, cr[0]);
                cr[1] = _mm256_fmadd_ps(av, b1, cr[1]);
            }
        }
        for (r, cr) in c.iter().enumerate() {
            _mm256_storeu_ps(acc[r].as_mut_ptr(), cr[0]);
            _mm256_storeu_ps(acc[r].as_mut_ptr().add(8), cr[1]);
        }
    }
}

/// One row of A times a 64-column block of B: eight independent accumulators, so the FMA latency chain
/// of a single row (the LSTM's recurrent step, a linear head) does not serialise the loop.
///
/// # Safety
/// As [`panel_fma`], with 64 columns of B in bounds.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn row64_fma(a: &[f32], b: &[f32], ldb: usize, k: usize, out: &mut [f32; 64]) {
    use std::arch::x86_64::*;
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    // SAFETY (whole body): the caller guarantees the bounds; loads and stores are unaligned.
    unsafe {
        let mut c = [_mm256_setzero_ps(); 8];
        for kk in 0..k {
            let av = _mm256_broadcast_ss(&*pa.add(kk));
            let row = pb.add(kk * ldb);
            for (q, cq) in c.iter_mut().enumerate() {
                *cq = _mm256_fmadd_ps(av, _mm256_loadu_ps(row.add(8 * q)), *cq);
            }
        }
        for (q, cq) in c.iter().enumerate() {
            _mm256_storeu_ps(out.as_mut_ptr().add(8 * q), *cq);
        }
    }
}

#[inline(always)]
fn madd<const FMA: bool>(x: f32, y: f32, acc: f32) -> f32 {
    if FMA { x.mul_add(y, acc) } else { acc + x * y }
}

#[inline(always)]
fn matmul_body<const FMA: bool>(
    a: Mat,
    b: Mat,
    bias: Option<&[f32]>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    let (m, n, k) = (a.rows, b.cols, a.cols);
    // Columns done by the single-row fast path; the panel loop below takes the rest.
    let mut j = 0;
    #[cfg(target_arch = "x86_64")]
    if FMA && m == 1 && k > 0 {
        let mut block = [0f32; 64];
        while j + 64 <= n {
            // SAFETY: FMA implies AVX2+FMA (see `matmul`); row 0 of A has k values and B's k rows have
            // columns j..j+64 (bounds asserted in `matmul`).
            unsafe { row64_fma(a.data, &b.data[j..], b.stride, k, &mut block) };
            for (q, (dst, v)) in c[j..j + 64].iter_mut().zip(&block).enumerate() {
                let v = v + bias.map_or(0.0, |b| b[j + q]);
                *dst = if accumulate { *dst + v } else { v };
            }
            j += 64;
        }
    }
    // Column panels outside, row blocks inside: one k x 16 panel of B stays in L1 while every row block
    // of A passes over it.
    while j < n {
        let nr = NR.min(n - j);
        let mut i = 0;
        while i < m {
            let mr = MR.min(m - i);
            let mut acc = [[0f32; NR]; MR];
            let a_rows = &a.data[i * a.stride..];
            let b_panel = &b.data[j..];
            #[cfg(target_arch = "x86_64")]
            let done = if FMA && nr == NR && k > 0 {
                // SAFETY: FMA is only true when the CPU has AVX2+FMA (see `matmul`); `mr` rows of `k`
                // values and `k` rows of 16 values lie inside the operands (asserted in `matmul`).
                unsafe {
                    match mr {
                        4 => panel_fma::<4>(a_rows, a.stride, b_panel, b.stride, k, &mut acc),
                        3 => panel_fma::<3>(a_rows, a.stride, b_panel, b.stride, k, &mut acc),
                        2 => panel_fma::<2>(a_rows, a.stride, b_panel, b.stride, k, &mut acc),
                        _ => panel_fma::<1>(a_rows, a.stride, b_panel, b.stride, k, &mut acc),
                    }
                }
                true
            } else {
                false
            };
            #[cfg(not(target_arch = "x86_64"))]
            let done = false;
            if !done {
                for kk in 0..k {
                    let brow = &b_panel[kk * b.stride..][..nr];
                    for (r, accr) in acc.iter_mut().enumerate().take(mr) {
                        let av = a_rows[r * a.stride + kk];
                        for (x, bv) in accr.iter_mut().zip(brow) {
                            *x = madd::<FMA>(av, *bv, *x);
                        }
                    }
                }
            }
            for (r, accr) in acc.iter().enumerate().take(mr) {
                let row = &mut c[(i + r) * ldc + j..][..nr];
                for (q, (dst, v)) in row.iter_mut().zip(accr).enumerate() {
                    let mut v = *v;
                    if let Some(bias) = bias {
                        v += bias[j + q];
                    }
                    *dst = if accumulate { *dst + v } else { v };
                }
            }
            i += mr;
        }
        j += nr;
    }
}

/// `y = x W^T + b` for `x` (m, k) and a weight already transposed to (k, n).
pub fn linear(x: &[f32], m: usize, wt: &[f32], bias: &[f32], y: &mut [f32]) {
    let n = bias.len();
    let k = wt.len() / n;
    matmul(Mat::new(x, m, k), Mat::new(wt, k, n), Some(bias), y, n, false);
}

/// LayerNorm over each row of `x` (rows of `w.len()` values), in place.
pub fn layer_norm(x: &mut [f32], w: &[f32], b: &[f32], eps: f32) {
    let d = w.len();
    for row in x.chunks_exact_mut(d) {
        let mean = row.iter().sum::<f32>() / d as f32;
        let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d as f32;
        let inv = 1.0 / (var + eps).sqrt();
        for ((v, w), b) in row.iter_mut().zip(w).zip(b) {
            *v = (*v - mean) * inv * w + b;
        }
    }
}

/// Softmax of each row (`cols` values), in place.
pub fn softmax_rows(x: &mut [f32], cols: usize) {
    for row in x.chunks_exact_mut(cols) {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let mut sum = 0.0;
        for v in row.iter_mut() {
            *v = (*v - max).exp();
            sum += *v;
        }
        let inv = 1.0 / sum;
        row.iter_mut().for_each(|v| *v *= inv);
    }
}

pub fn relu(x: &mut [f32]) {
    x.iter_mut().for_each(|v| *v = v.max(0.0));
}

pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// tanh through `exp` (libm's `tanhf` goes through the much slower `expm1f`); within 1e-6 of `tanh`.
pub fn tanh(x: f32) -> f32 {
    // Clamp so that exp cannot overflow; tanh(+-15) is +-1 in f32.
    let x = x.clamp(-15.0, 15.0);
    2.0 / (1.0 + (-2.0 * x).exp()) - 1.0
}

/// Transpose a row-major (rows, cols) matrix into `out` (cols, rows).
pub fn transpose(x: &[f32], rows: usize, cols: usize, out: &mut [f32]) {
    for r in 0..rows {
        for c in 0..cols {
            out[c * rows + r] = x[r * cols + c];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut c = vec![0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|q| a[i * k + q] * b[q * n + j]).sum();
            }
        }
        c
    }

    #[test]
    fn matmul_matches_naive_on_ragged_shapes() {
        for (m, k, n) in [
            (1, 1, 1),
            (5, 7, 17),
            (60, 225, 64),
            (61, 16, 61),
            (4, 16, 16),
            (3, 33, 12),
        ] {
            let a: Vec<f32> = (0..m * k).map(|i| ((i * 37 % 11) as f32 - 5.0) / 7.0).collect();
            let b: Vec<f32> = (0..k * n).map(|i| ((i * 13 % 17) as f32 - 8.0) / 9.0).collect();
            let want = naive(&a, &b, m, k, n);
            let mut got = vec![1f32; m * n];
            matmul(Mat::new(&a, m, k), Mat::new(&b, k, n), None, &mut got, n, false);
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-4, "{m}x{k}x{n}: {g} vs {w}");
            }
            let bias: Vec<f32> = (0..n).map(|j| j as f32).collect();
            let mut acc = want.clone();
            matmul(
                Mat::new(&a, m, k),
                Mat::new(&b, k, n),
                Some(&bias),
                &mut acc,
                n,
                true,
            );
            for (idx, (g, w)) in acc.iter().zip(&want).enumerate() {
                assert!((g - (2.0 * w + bias[idx % n])).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn softmax_and_norm() {
        let mut x = vec![1.0, 2.0, 3.0, 1000.0, 1000.0, 1000.0];
        softmax_rows(&mut x, 3);
        assert!((x[0..3].iter().sum::<f32>() - 1.0).abs() < 1e-6 && x[2] > x[1]);
        assert!((x[3] - 1.0 / 3.0).abs() < 1e-6);
        let mut y = vec![1.0, 3.0];
        layer_norm(&mut y, &[1.0, 1.0], &[0.0, 0.5], 0.0);
        assert!((y[0] + 1.0).abs() < 1e-6 && (y[1] - 1.5).abs() < 1e-6);
        for i in -400..=400 {
            let x = i as f32 / 20.0;
            assert!((tanh(x) - x.tanh()).abs() < 1e-6, "tanh({x})");
        }
    }
}
