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

/// # Safety
/// AVX2 and FMA must be available; pointer bounds as for the AVX-512 tile: `R` rows of A, `H / 2` panels
/// (`H` = 2 per panel) of B with `k` readable rows of 16, the tile's live columns of C and of the bias (when not null).
#[target_feature(enable = "avx2,fma")]
unsafe fn tile<const R: usize, const H: usize>(t: Tile) {
    // SAFETY (whole body): the caller's contract above; stores past the live columns are masked off.
    unsafe {
        let mut acc = [[_mm256_setzero_ps(); H]; R];
        for kk in 0..t.k {
            let mut bv = [_mm256_setzero_ps(); H];
            for (h, b) in bv.iter_mut().enumerate() {
                *b = _mm256_loadu_ps(t.b.add((h / 2) * t.b_panel + kk * t.b_row + (h % 2) * 8));
            }
            for (r, accr) in acc.iter_mut().enumerate() {
                let av = _mm256_broadcast_ss(&*t.a.add(r * t.lda + kk));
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
            let live = if h / 2 + 1 == halves / 2 { t.last_cols } else { PANEL };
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
    ($r:expr, $t:expr) => {
        match $r {
            1 => tile::<1, 2>($t),
            2 => tile::<2, 2>($t),
            3 => tile::<3, 2>($t),
            4 => tile::<4, 2>($t),
            5 => tile::<5, 2>($t),
            _ => tile::<6, 2>($t),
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
                    1 => tile::<1, 2>(t),
                    2 => tile::<1, 4>(t),
                    3 => tile::<1, 6>(t),
                    _ => tile::<1, 8>(t),
                }
                p += np;
            }
            return;
        }
        for p in 0..panels {
            let mut i = 0;
            while i < m {
                let r = MR.min(m - i);
                rows!(r, at(p, 1, i));
                i += r;
            }
        }
    }
}
