//! The AVX-512 path: register tiles of up to 12 rows x 2 panels (24 zmm accumulators, 2 for the panel
//! rows of `B`, 1 for the broadcast of `A`), or 1 row x 8 panels for single-row products (the LSTM's
//! recurrent step, the heads), where 8 independent accumulators hide the FMA latency.

use std::arch::x86_64::*;

use super::{Epilogue, Mat, PANEL, Panels, live_cols};

const MR: usize = 12;
const ROW_PANELS: usize = 8;
/// Rows of B ahead that the single-row tile prefetches.
const PREFETCH: usize = 6;

/// The operands of one tile, as raw pointers into slices the caller has bounds-checked.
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
    /// Bias of the tile's first column, or null.
    bias: *const f32,
    /// Live columns of the tile's last panel (1..=16); earlier panels are full.
    last_cols: usize,
    accumulate: bool,
    relu: bool,
    /// Sum over k from the last row of B to the first (single-row tiles only).
    reverse_k: bool,
}

/// # Safety
/// AVX-512F must be available. `a` points at `R` rows of `k` values (row stride `lda`); `b` at `NV`
/// panels of `k` readable rows of 16 values; `c` at `R` rows holding the tile's columns (row stride
/// `ldc`); `bias`, when not null, at the tile's columns.
#[target_feature(enable = "avx512f")]
unsafe fn tile<const R: usize, const NV: usize>(t: Tile) {
    // SAFETY (whole body): the pointer bounds are the caller's contract above; every load and store
    // past the tile's live columns is masked off.
    unsafe {
        let mut acc = [[_mm512_setzero_ps(); NV]; R];
        // One k step; the loops below stay free of direction tests, which cost a third of the
        // throughput of the multi-row tiles when they were inside.
        let step = |acc: &mut [[__m512; NV]; R], kk: usize, ahead: usize| {
            if R == 1 {
                // A single row reuses nothing of B: ask for its rows ahead of use (a prefetch of an
                // address past the end is harmless, and `wrapping_add` keeps the pointer arithmetic
                // defined).
                for v in 0..NV {
                    let p =
                        t.b.wrapping_add(v * t.b_panel)
                            .wrapping_add(ahead.wrapping_mul(t.b_row));
                    _mm_prefetch::<_MM_HINT_T0>(p as *const i8);
                }
            }
            let mut bv = [_mm512_setzero_ps(); NV];
            for (v, b) in bv.iter_mut().enumerate() {
                *b = _mm512_loadu_ps(t.b.add(v * t.b_panel + kk * t.b_row));
            }
            for (r, accr) in acc.iter_mut().enumerate() {
                let av = _mm512_set1_ps(*t.a.add(r * t.lda + kk));
                for (x, b) in accr.iter_mut().zip(&bv) {
                    *x = _mm512_fmadd_ps(av, *b, *x);
                }
            }
        };
        if R == 1 && t.reverse_k {
            for kk in (0..t.k).rev() {
                step(&mut acc, kk, kk.wrapping_sub(PREFETCH));
            }
        } else {
            for kk in 0..t.k {
                step(&mut acc, kk, kk + PREFETCH);
            }
        }
        let zero = _mm512_setzero_ps();
        for v in 0..NV {
            let mask: __mmask16 = if v + 1 == NV {
                ((1u32 << t.last_cols) - 1) as __mmask16
            } else {
                0xFFFF
            };
            let bias = if t.bias.is_null() {
                zero
            } else {
                _mm512_maskz_loadu_ps(mask, t.bias.add(v * PANEL))
            };
            for (r, accr) in acc.iter().enumerate() {
                let dst = t.c.add(r * t.ldc + v * PANEL);
                let mut x = _mm512_add_ps(accr[v], bias);
                if t.accumulate {
                    x = _mm512_add_ps(x, _mm512_maskz_loadu_ps(mask, dst));
                }
                if t.relu {
                    x = _mm512_max_ps(x, zero);
                }
                _mm512_mask_storeu_ps(dst, mask, x);
            }
        }
    }
}

macro_rules! rows {
    ($r:expr, $nv:literal, $t:expr) => {
        match $r {
            1 => tile::<1, $nv>($t),
            2 => tile::<2, $nv>($t),
            3 => tile::<3, $nv>($t),
            4 => tile::<4, $nv>($t),
            5 => tile::<5, $nv>($t),
            6 => tile::<6, $nv>($t),
            7 => tile::<7, $nv>($t),
            8 => tile::<8, $nv>($t),
            9 => tile::<9, $nv>($t),
            10 => tile::<10, $nv>($t),
            11 => tile::<11, $nv>($t),
            _ => tile::<12, $nv>($t),
        }
    };
}

/// # Safety
/// AVX-512F must be available and the operands in bounds as [`super::gemm`] asserts.
#[target_feature(enable = "avx512f")]
pub(super) unsafe fn gemm(a: Mat, b: Panels, c: &mut [f32], ldc: usize, epi: Epilogue, reverse_k: bool) {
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
        reverse_k,
    };
    let at = |p: usize, nv: usize, i: usize| {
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
                last_cols: live_cols(n, p + nv - 1),
                ..base
            }
        }
    };
    // SAFETY (the tile calls below): every tile covers rows i..i+r < m and panels p..p+nv <= panels.
    unsafe {
        if m == 1 {
            let mut p = 0;
            while p < panels {
                let nv = ROW_PANELS.min(panels - p);
                let t = at(p, nv, 0);
                match nv {
                    1 => tile::<1, 1>(t),
                    2 => tile::<1, 2>(t),
                    3 => tile::<1, 3>(t),
                    4 => tile::<1, 4>(t),
                    5 => tile::<1, 5>(t),
                    6 => tile::<1, 6>(t),
                    7 => tile::<1, 7>(t),
                    _ => tile::<1, 8>(t),
                }
                p += nv;
            }
            return;
        }
        // Panel pairs outside, row tiles inside: a pair of B panels (k x 32 values) stays in L1 while
        // every row tile of A passes over it.
        let mut p = 0;
        while p < panels {
            let nv = 2.min(panels - p);
            let mut i = 0;
            while i < m {
                let r = MR.min(m - i);
                let t = at(p, nv, i);
                if nv == 2 {
                    rows!(r, 2, t)
                } else {
                    rows!(r, 1, t)
                }
                i += r;
            }
            p += nv;
        }
    }
}
