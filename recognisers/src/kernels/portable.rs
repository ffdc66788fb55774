//! The portable path: scalar Rust over the same panel layout, for CPUs without AVX2 (and as the
//! reference the vector paths are tested against).

use super::{Epilogue, Mat, PANEL, Panels, live_cols};

/// Rows of A per tile: enough independent sums for the compiler to keep in registers.
const MR: usize = 4;

pub(super) fn gemm(a: Mat, b: Panels, c: &mut [f32], ldc: usize, epi: Epilogue) {
    product::<false>(a, b, c, ldc, epi);
}

/// [`gemm`] with A given transposed: `at` (k, m) row-major.
pub(super) fn gemm_transposed_a(at: Mat, b: Panels, c: &mut [f32], ldc: usize, epi: Epilogue) {
    product::<true>(at, b, c, ldc, epi);
}

/// `AT`: element `(i, kk)` of A at `a.data[kk * a.stride + i]`, A being (a.cols, a.rows).
fn product<const AT: bool>(a: Mat, b: Panels, c: &mut [f32], ldc: usize, epi: Epilogue) {
    let (m, k) = if AT { (a.cols, a.rows) } else { (a.rows, a.cols) };
    let n = b.n();
    for p in 0..n.div_ceil(PANEL) {
        let (j0, w) = (p * PANEL, live_cols(n, p));
        let mut i = 0;
        while i < m {
            let mr = MR.min(m - i);
            let mut acc = [[0f32; PANEL]; MR];
            for kk in 0..k {
                let mut brow = [0f32; PANEL];
                for (jj, v) in brow.iter_mut().enumerate().take(w) {
                    *v = b.at(kk, j0 + jj);
                }
                for (r, accr) in acc.iter_mut().enumerate().take(mr) {
                    let av = if AT {
                        a.data[kk * a.stride + i + r]
                    } else {
                        a.data[(i + r) * a.stride + kk]
                    };
                    for (x, bv) in accr.iter_mut().zip(&brow) {
                        *x += av * bv;
                    }
                }
            }
            for (r, accr) in acc.iter().enumerate().take(mr) {
                let row = &mut c[(i + r) * ldc + j0..][..w];
                for (jj, (dst, v)) in row.iter_mut().zip(accr).enumerate() {
                    let mut v = *v + epi.bias.map_or(0.0, |b| b[j0 + jj]);
                    if epi.accumulate {
                        v += *dst;
                    }
                    *dst = if epi.relu { v.max(0.0) } else { v };
                }
            }
            i += mr;
        }
    }
}
