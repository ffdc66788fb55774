//! The AVX2+FMA path: register tiles of up to 6 rows x 1 panel (12 ymm accumulators, 2 for the panel
//! row of `B`, 1 for the broadcast of `A`: 15 of the 16 registers), or 1 row x 4 panels for
//! single-row products.

use std::arch::x86_64::*;

use super::{Epilogue, Mat, PANEL, Panels, live_cols};

const MR: usize = 6;
const ROW_PANELS: usize = 4;

#[derive(Clone, Copy)]
struct Tile {
    a: *const f32,
    lda: usize,
    b: *const f32,
    b_row: usize,
    b_panel: usize,
    k: usize,
    c: *mut f32,
    ldc: usize,
    bias: *const f32,
    last_cols: usize,
    accumulate: bool,
    relu: bool,
}

/// Lanes `0..live` of an 8-lane mask (live may exceed 8).
#[inline(always)]
fn lane_mask(live: usize) -> __m256i {
    // SAFETY: these integer intrinsics only need AVX/AVX2, which every caller enables.
    unsafe {
        _mm256_cmpgt_epi32(
            _mm256_set1_epi32(live.min(8) as i32),
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        )
    }
}

/// `AT`: A is read transposed, element `(r, kk)` at `a[kk * lda + r]` (the tile's rows of one step
/// contiguous) instead of `a[r * lda + kk]`.
///
/// # Safety
/// AVX2 and FMA must be available; pointer bounds as for the AVX-512 tile: `R` rows of A, `H / 2` panels
/// (`H` = 2 per panel) of B with `k` readable rows of 16, the tile's live columns of C and of the bias (when not null).
#[target_feature(enable = "avx2,fma")]
unsafe fn tile<const R: usize, const H: usize, const AT: bool>(t: Tile) {
    // SAFETY (whole body): the caller's contract above; stores past the live columns are masked off.
    unsafe {
        let mut acc = [[_mm256_setzero_ps(); H]; R];
        for kk in 0..t.k {
            let mut bv = [_mm256_setzero_ps(); H];
            for (h, b) in bv.iter_mut().enumerate() {
                *b = _mm256_loadu_ps(t.b.add((h / 2) * t.b_panel + kk * t.b_row + (h % 2) * 8));
            }
            for (r, accr) in acc.iter_mut().enumerate() {
                let at = if AT { kk * t.lda + r } else { r * t.lda + kk };
                let av = _mm256_broadcast_ss(&*t.a.add(at));
                for (x, b) in accr.iter_mut().zip(&bv) {
                    *x = _mm256_fmadd_ps(av, *b, *x);
                }
            }
        }
        // The epilogue reads the tile from memory: indexing the accumulator array by a loop
        // variable there made the compiler keep the whole array on the stack and store every
        // accumulator on every k step (12 stores per 12 FMAs), a third of the kernel's throughput.
        let mut tile = [[0f32; 8]; 16];
        for (r, accr) in acc.iter().enumerate() {
            for (h, x) in accr.iter().enumerate() {
                _mm256_storeu_ps(tile[r * H + h].as_mut_ptr(), *x);
            }
        }
        epilogue(&t, &tile, R, H);
    }
}

/// Bias, residual and ReLU of a finished tile (`rows x halves` groups of 8 values) into C.
///
/// # Safety
/// As for [`tile`].
#[target_feature(enable = "avx2,fma")]
unsafe fn epilogue(t: &Tile, tile: &[[f32; 8]; 16], rows: usize, halves: usize) {
    // SAFETY (whole body): the caller's contract; stores past the live columns are masked off.
    unsafe {
        let zero = _mm256_setzero_ps();
        for h in 0..halves {
            let live = if h / 2 + 1 == halves / 2 {
                t.last_cols
            } else {
                PANEL
            };
            let live = live.saturating_sub((h % 2) * 8);
            if live == 0 {
                continue;
            }
            let mask = lane_mask(live);
            let bias = if t.bias.is_null() {
                zero
            } else {
                _mm256_maskload_ps(t.bias.add(h * 8), mask)
            };
            for r in 0..rows {
                let dst = t.c.add(r * t.ldc + h * 8);
                let mut x = _mm256_add_ps(_mm256_loadu_ps(tile[r * halves + h].as_ptr()), bias);
                if t.accumulate {
                    x = _mm256_add_ps(x, _mm256_maskload_ps(dst, mask));
                }
                if t.relu {
                    x = _mm256_max_ps(x, zero);
                }
                if live >= 8 {
                    _mm256_storeu_ps(dst, x);
                } else {
                    _mm256_maskstore_ps(dst, mask, x);
                }
            }
        }
    }
}

macro_rules! rows {
    ($r:expr, $t:expr, $at:expr) => {
        match $r {
            1 => tile::<1, 2, $at>($t),
            2 => tile::<2, 2, $at>($t),
            3 => tile::<3, 2, $at>($t),
            4 => tile::<4, 2, $at>($t),
            5 => tile::<5, 2, $at>($t),
            _ => tile::<6, 2, $at>($t),
        }
    };
}

/// # Safety
/// AVX2 and FMA must be available and the operands in bounds as [`super::gemm`] asserts.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn gemm(a: Mat, b: Panels, c: &mut [f32], ldc: usize, epi: Epilogue) {
    let (m, n, k) = (a.rows, b.n(), a.cols);
    let panels = n.div_ceil(PANEL);
    let base = Tile {
        a: a.data.as_ptr(),
        lda: a.stride,
        b: b.data().as_ptr(),
        b_row: b.row_stride(),
        b_panel: b.panel_stride(),
        k,
        c: c.as_mut_ptr(),
        ldc,
        bias: std::ptr::null(),
        last_cols: PANEL,
        accumulate: epi.accumulate,
        relu: epi.relu,
    };
    let at = |p: usize, np: usize, i: usize| {
        // SAFETY: p < panels and i < m, so the offsets stay inside B, C, A and the bias, whose
        // bounds `super::gemm` asserted.
        unsafe {
            Tile {
                a: base.a.add(i * a.stride),
                b: base.b.add(p * base.b_panel),
                c: base.c.add(i * ldc + p * PANEL),
                bias: epi
                    .bias
                    .map_or(std::ptr::null(), |bias| bias.as_ptr().add(p * PANEL)),
                last_cols: live_cols(n, p + np - 1),
                ..base
            }
        }
    };
    // SAFETY (the tile calls below): every tile covers rows i..i+r < m and panels p..p+np <= panels.
    unsafe {
        if m == 1 {
            let mut p = 0;
            while p < panels {
                let np = ROW_PANELS.min(panels - p);
                let t = at(p, np, 0);
                match np {
                    1 => tile::<1, 2, false>(t),
                    2 => tile::<1, 4, false>(t),
                    3 => tile::<1, 6, false>(t),
                    _ => tile::<1, 8, false>(t),
                }
                p += np;
            }
            return;
        }
        for p in 0..panels {
            let mut i = 0;
            while i < m {
                let r = MR.min(m - i);
                rows!(r, at(p, 1, i), false);
                i += r;
            }
        }
    }
}

/// `c = epilogue(A B)` with A given transposed: `at` is (k, m) row-major, so A's rows are its columns
/// (the left operand of a weight gradient, `dW = G^T X`, read without a transposed copy).
///
/// # Safety
/// AVX2 and FMA must be available and the operands in bounds as [`super::gemm_transposed_a`] asserts.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn gemm_transposed_a(at: Mat, b: Panels, c: &mut [f32], ldc: usize, epi: Epilogue) {
    let (m, n, k) = (at.cols, b.n(), at.rows);
    let panels = n.div_ceil(PANEL);
    // SAFETY (the tile calls below): every tile covers A's columns i..i+r < m, panel p < panels, and C's
    // rows i..i+r; `super::gemm_transposed_a` asserted the bounds of A, C and the bias.
    unsafe {
        for p in 0..panels {
            let mut i = 0;
            while i < m {
                let r = MR.min(m - i);
                let t = Tile {
                    a: at.data.as_ptr().add(i),
                    lda: at.stride,
                    b: b.data().as_ptr().add(p * b.panel_stride()),
                    b_row: b.row_stride(),
                    b_panel: b.panel_stride(),
                    k,
                    c: c.as_mut_ptr().add(i * ldc + p * PANEL),
                    ldc,
                    bias: epi
                        .bias
                        .map_or(std::ptr::null(), |bias| bias.as_ptr().add(p * PANEL)),
                    last_cols: live_cols(n, p),
                    accumulate: epi.accumulate,
                    relu: epi.relu,
                };
                rows!(r, t, true);
                i += r;
            }
        }
    }
}

/// `e^x` on 8 lanes: the same Cephes polynomial and bit arithmetic as `elementwise::exp`, so the
/// paths agree to the last bit or so; 0 below -87 (and for -inf).
#[inline(always)]
unsafe fn exp8(x: __m256) -> __m256 {
    // SAFETY: register-only AVX2/FMA intrinsics; every caller enables both.
    unsafe {
        let xc = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(-87.0)), _mm256_set1_ps(88.0));
        let round = _mm256_set1_ps(12_582_912.0);
        let n = _mm256_sub_ps(
            _mm256_add_ps(_mm256_mul_ps(xc, _mm256_set1_ps(std::f32::consts::LOG2_E)), round),
            round,
        );
        let r = _mm256_fmadd_ps(n, _mm256_set1_ps(-0.693_359_4), xc);
        let r = _mm256_fmadd_ps(n, _mm256_set1_ps(2.121_944_4e-4), r);
        let mut p = _mm256_set1_ps(1.987_569_1e-4);
        for c in [1.398_199_9e-3, 8.333_452e-3, 4.166_579_6e-2, 1.666_666_5e-1, 0.5] {
            p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(c));
        }
        let er = _mm256_add_ps(_mm256_fmadd_ps(p, _mm256_mul_ps(r, r), r), _mm256_set1_ps(1.0));
        let bits = _mm256_castps_si256(_mm256_add_ps(n, _mm256_set1_ps(8_388_735.0)));
        let scale = _mm256_castsi256_ps(_mm256_slli_epi32::<23>(bits));
        let live = _mm256_cmp_ps::<_CMP_GE_OQ>(x, _mm256_set1_ps(-87.0));
        _mm256_and_ps(_mm256_mul_ps(er, scale), live)
    }
}

/// Softmax of `rows` rows of `cols` values (`stride` apart), in place: the row's maximum, `e^(x - max)`
/// and its sum, then the scaling; the ragged end of each row through masked lanes (-inf for the
/// maximum, 0 in the sum).
///
/// # Safety
/// AVX2 and FMA must be available (the bounds are checked here).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn softmax_rows(x: &mut [f32], rows: usize, cols: usize, stride: usize) {
    assert!(
        rows == 0 || x.len() >= (rows - 1) * stride + cols,
        "softmax bounds"
    );
    let p = x.as_mut_ptr();
    // Four rows at a time: one row is a chain of dependent steps (maximum, exponentials, sum,
    // division) too short for the out-of-order window to overlap with the next row, so four
    // interleaved rows keep four times as many exponentials in flight.
    let mut r = 0;
    // SAFETY: rows r..r+R lie inside `x` (asserted above).
    unsafe {
        while r + 4 <= rows {
            softmax_block::<4>(p.add(r * stride), cols, stride);
            r += 4;
        }
        while r < rows {
            softmax_block::<1>(p.add(r * stride), cols, stride);
            r += 1;
        }
    }
}

/// # Safety
/// AVX2 and FMA; `R` rows of `cols` values `stride` apart at `x`.
#[inline(always)]
unsafe fn softmax_block<const R: usize>(x: *mut f32, cols: usize, stride: usize) {
    let (full, tail) = (cols / 8 * 8, cols % 8);
    // SAFETY (whole body): every access is inside a row's `cols` values, the ragged end masked.
    unsafe {
        let mask = lane_mask(tail);
        let ninf = _mm256_set1_ps(f32::NEG_INFINITY);
        let row = |i: usize| x.add(i * stride);
        let mut m = [ninf; R];
        let mut j = 0;
        while j < full {
            for (i, m) in m.iter_mut().enumerate() {
                *m = _mm256_max_ps(*m, _mm256_loadu_ps(row(i).add(j)));
            }
            j += 8;
        }
        let mut last = [ninf; R];
        if tail > 0 {
            for (i, l) in last.iter_mut().enumerate() {
                let v = _mm256_maskload_ps(row(i).add(full), mask);
                *l = _mm256_blendv_ps(ninf, v, _mm256_castsi256_ps(mask));
            }
        }
        for (m, l) in m.iter_mut().zip(&last) {
            let v = _mm256_max_ps(*m, *l);
            let v = _mm256_max_ps(v, _mm256_permute2f128_ps::<1>(v, v));
            let v = _mm256_max_ps(v, _mm256_shuffle_ps::<0b01_00_11_10>(v, v));
            *m = _mm256_max_ps(v, _mm256_shuffle_ps::<0b10_11_00_01>(v, v));
        }
        let mut s = [_mm256_setzero_ps(); R];
        let mut j = 0;
        while j < full {
            for i in 0..R {
                let e = exp8(_mm256_sub_ps(_mm256_loadu_ps(row(i).add(j)), m[i]));
                _mm256_storeu_ps(row(i).add(j), e);
                s[i] = _mm256_add_ps(s[i], e);
            }
            j += 8;
        }
        if tail > 0 {
            for i in 0..R {
                // Masked lanes hold -inf, whose exponential is 0.
                last[i] = exp8(_mm256_sub_ps(last[i], m[i]));
                s[i] = _mm256_add_ps(s[i], last[i]);
            }
        }
        let mut inv = [_mm256_setzero_ps(); R];
        for (v, s) in inv.iter_mut().zip(&s) {
            *v = _mm256_set1_ps(1.0 / hsum(*s));
        }
        let mut j = 0;
        while j < full {
            for (i, inv) in inv.iter().enumerate() {
                let d = row(i).add(j);
                _mm256_storeu_ps(d, _mm256_mul_ps(_mm256_loadu_ps(d), *inv));
            }
            j += 8;
        }
        if tail > 0 {
            for (i, inv) in inv.iter().enumerate() {
                _mm256_maskstore_ps(row(i).add(full), mask, _mm256_mul_ps(last[i], *inv));
            }
        }
    }
}

#[inline(always)]
unsafe fn hsum(v: __m256) -> f32 {
    // SAFETY: register-only intrinsics; callers enable AVX.
    unsafe {
        let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        let s = _mm_add_ss(s, _mm_movehdup_ps(s));
        _mm_cvtss_f32(s)
    }
}

/// LayerNorm of each row of `src` (rows of `w.len()` values) into `dst`, which may be `src` itself
/// (in place): the mean, then the variance about it (two passes, as the portable path), then the affine
/// map; four rows at a time, for the same reason as the softmax.
///
/// # Safety
/// AVX2 and FMA must be available; `rows * w.len()` values readable at `src` and writable at `dst`.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn layer_norm(src: *const f32, dst: *mut f32, rows: usize, w: &[f32], b: &[f32], eps: f32) {
    assert_eq!(b.len(), w.len(), "layer norm bias");
    let d = w.len();
    let mut r = 0;
    // SAFETY: rows r..r+R lie inside both buffers (the caller's contract).
    unsafe {
        while r + 4 <= rows {
            norm_block::<4>(src.add(r * d), dst.add(r * d), w, b, eps);
            r += 4;
        }
        while r < rows {
            norm_block::<1>(src.add(r * d), dst.add(r * d), w, b, eps);
            r += 1;
        }
    }
}

/// # Safety
/// AVX2 and FMA; `R` rows of `w.len()` values at `src` and `dst`.
#[inline(always)]
unsafe fn norm_block<const R: usize>(src: *const f32, dst: *mut f32, w: &[f32], b: &[f32], eps: f32) {
    let d = w.len();
    let (full, tail) = (d / 8 * 8, d % 8);
    let inv_d = 1.0 / d as f32;
    // SAFETY (whole body): inside the rows given; the ragged end of each row is masked.
    unsafe {
        let mask = lane_mask(tail);
        let fmask = _mm256_castsi256_ps(mask);
        let x = |i: usize, j: usize| src.add(i * d + j);
        let mut s = [_mm256_setzero_ps(); R];
        let mut j = 0;
        while j < full {
            for (i, s) in s.iter_mut().enumerate() {
                *s = _mm256_add_ps(*s, _mm256_loadu_ps(x(i, j)));
            }
            j += 8;
        }
        if tail > 0 {
            for (i, s) in s.iter_mut().enumerate() {
                *s = _mm256_add_ps(*s, _mm256_maskload_ps(x(i, full), mask));
            }
        }
        let mut mean = [_mm256_setzero_ps(); R];
        for (m, s) in mean.iter_mut().zip(&s) {
            *m = _mm256_set1_ps(hsum(*s) * inv_d);
        }
        let mut q = [_mm256_setzero_ps(); R];
        let mut j = 0;
        while j < full {
            for i in 0..R {
                let c = _mm256_sub_ps(_mm256_loadu_ps(x(i, j)), mean[i]);
                q[i] = _mm256_fmadd_ps(c, c, q[i]);
            }
            j += 8;
        }
        if tail > 0 {
            for i in 0..R {
                let c = _mm256_and_ps(
                    _mm256_sub_ps(_mm256_maskload_ps(x(i, full), mask), mean[i]),
                    fmask,
                );
                q[i] = _mm256_fmadd_ps(c, c, q[i]);
            }
        }
        let mut inv = [_mm256_setzero_ps(); R];
        for (v, q) in inv.iter_mut().zip(&q) {
            *v = _mm256_set1_ps(1.0 / (hsum(*q) * inv_d + eps).sqrt());
        }
        let mut j = 0;
        while j < full {
            let (wv, bv) = (
                _mm256_loadu_ps(w.as_ptr().add(j)),
                _mm256_loadu_ps(b.as_ptr().add(j)),
            );
            for i in 0..R {
                let c = _mm256_mul_ps(_mm256_sub_ps(_mm256_loadu_ps(x(i, j)), mean[i]), inv[i]);
                _mm256_storeu_ps(dst.add(i * d + j), _mm256_fmadd_ps(c, wv, bv));
            }
            j += 8;
        }
        if tail > 0 {
            let wv = _mm256_maskload_ps(w.as_ptr().add(full), mask);
            let bv = _mm256_maskload_ps(b.as_ptr().add(full), mask);
            for i in 0..R {
                let c = _mm256_mul_ps(
                    _mm256_sub_ps(_mm256_maskload_ps(x(i, full), mask), mean[i]),
                    inv[i],
                );
                _mm256_maskstore_ps(dst.add(i * d + full), mask, _mm256_fmadd_ps(c, wv, bv));
            }
        }
    }
}
