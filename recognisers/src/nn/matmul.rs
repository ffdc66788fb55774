//! The matrix products of training: `dst = [dst +] scale * A B` on strided operands.
//!
//! On AVX2+FMA CPUs the products run on the project's own packed kernels (`kernels`, 6 x 16 FMA tiles)
//! instead of the `gemm` crate (the shapes: a batch of 64 windows of 60 tokens, (3840 x 64) by
//! (64 x 192), the weight gradients' (192 x 3840) by (3840 x 64), and per-head products of 60 x 16 x 60;
//! docs/performance.md has what each path measured). The right operand is packed into contiguous
//! 16-column panels, the left one is read in place, by rows or, for a transposed operand, by columns;
//! the inner dimension is cut into blocks of [`KC`] so that a panel's block stays in L1. Other CPUs (AVX-512, whose path could not be
//! tested here, and CPUs without AVX2) keep the `gemm` crate.
//!
//! Bits do not depend on the number of threads: threads split the rows of the destination, and every
//! element is the same chain of multiply-adds over the same blocks whichever rows a thread holds.

use std::cell::Cell;

use crate::kernels::{self, Epilogue, Isa, Panels, pack_rows_into, pack_transposed_into, packed_len};

/// Products smaller than this many multiply-adds run on the calling thread.
const PAR_GEMM_MIN: usize = 1 << 20;

/// Inner-dimension block: 256 rows of a 16-column panel are 16 KiB, half of L1.
const KC: usize = 256;

/// Destination rows per block: a (96 x 256) block of the left operand (96 KiB) stays in L2 while it
/// meets every panel.
const MC: usize = 96;

/// A matrix operand: element (i, j) is `data[i * rs + j * cs]`.
#[derive(Clone, Copy)]
pub struct Mat<'a> {
    pub data: &'a [f32],
    pub rs: usize,
    pub cs: usize,
}

impl<'a> Mat<'a> {
    /// A row-major matrix with row stride `rs`.
    pub fn rows(data: &'a [f32], rs: usize) -> Mat<'a> {
        Mat { data, rs, cs: 1 }
    }
    /// The transpose of a row-major matrix with row stride `rs`.
    pub fn cols(data: &'a [f32], rs: usize) -> Mat<'a> {
        Mat { data, rs: 1, cs: rs }
    }
    fn check(&self, rows: usize, cols: usize) {
        if rows > 0 && cols > 0 {
            let last = (rows - 1) * self.rs + (cols - 1) * self.cs;
            assert!(last < self.data.len(), "matrix operand out of bounds");
        }
    }
}

/// The products' path on this CPU: the packed kernels on AVX2, the `gemm` crate otherwise.
fn packed_path() -> Option<Isa> {
    (Isa::best() == Isa::Avx2).then_some(Isa::Avx2)
}

/// `dst (m x n, row stride dst_rs) = [dst +] scale * a (m x k) * b (k x n)`.
#[allow(clippy::too_many_arguments)]
pub fn gemm(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    dst_rs: usize,
    accumulate: bool,
    a: Mat,
    b: Mat,
    scale: f32,
) {
    gemm_on(packed_path(), m, n, k, dst, dst_rs, accumulate, a, b, scale);
}

/// [`gemm`] on the packed kernels of `isa`, or on the `gemm` crate for `None` (tests run both).
#[allow(clippy::too_many_arguments)]
pub(super) fn gemm_on(
    isa: Option<Isa>,
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    dst_rs: usize,
    accumulate: bool,
    a: Mat,
    b: Mat,
    scale: f32,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(
        dst_rs >= n && (m - 1) * dst_rs + n <= dst.len(),
        "matrix product destination out of bounds"
    );
    a.check(m, k);
    b.check(k, n);
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                dst[r * dst_rs..r * dst_rs + n].fill(0.0);
            }
        }
        return;
    }
    match isa {
        Some(isa) => packed(isa, m, n, k, dst, dst_rs, accumulate, a, b, scale),
        None => crate_gemm(m, n, k, dst, dst_rs, accumulate, a, b, scale),
    }
}

thread_local! {
    /// Packing space, taken out while in use (a product may start another one on the same thread
    /// while it waits for rayon) and put back after.
    static SCRATCH: Cell<(Vec<f32>, Vec<f32>)> = const { Cell::new((Vec::new(), Vec::new())) };
}

/// The left operand as the kernels read it.
#[derive(Clone, Copy)]
enum Left<'a> {
    /// Row-major, row stride.
    Rows(&'a [f32], usize),
    /// Column-major (a transposed row-major matrix), column stride.
    Cols(&'a [f32], usize),
}

#[allow(clippy::too_many_arguments)]
fn packed(
    isa: Isa,
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    dst_rs: usize,
    accumulate: bool,
    a: Mat,
    b: Mat,
    scale: f32,
) {
    if scale != 1.0 && accumulate {
        // Scale the product alone, then add it: no caller needs this often enough to fuse it.
        let mut t = vec![0f32; m * n];
        packed(isa, m, n, k, &mut t, n, false, a, b, scale);
        for (r, row) in t.chunks_exact(n).enumerate() {
            for (d, v) in dst[r * dst_rs..r * dst_rs + n].iter_mut().zip(row) {
                *d += v;
            }
        }
        return;
    }
    let (mut bbuf, mut abuf) = SCRATCH.with(|s| s.take());
    let left = if a.cs == 1 {
        Left::Rows(a.data, a.rs)
    } else if a.rs == 1 {
        Left::Cols(a.data, a.cs)
    } else {
        abuf.clear();
        abuf.extend((0..m).flat_map(|i| (0..k).map(move |j| a.data[i * a.rs + j * a.cs])));
        Left::Rows(&abuf, k)
    };
    let right = right_panels(b, k, n, &mut bbuf);
    let threads = rayon::current_num_threads();
    if threads > 1 && m * n * k >= PAR_GEMM_MIN && m > 6 {
        use rayon::prelude::*;
        // Whole tiles of rows per thread; rounding up to 6 keeps every tile full but the last.
        let rows = m.div_ceil(threads).div_ceil(6) * 6;
        dst[..(m - 1) * dst_rs + n]
            .par_chunks_mut(rows * dst_rs)
            .enumerate()
            .for_each(|(c, block)| {
                let i0 = c * rows;
                let i1 = (i0 + rows).min(m);
                product(isa, left, right, i0, i1, k, block, dst_rs, accumulate);
            });
    } else {
        product(isa, left, right, 0, m, k, dst, dst_rs, accumulate);
    }
    if scale != 1.0 {
        for r in 0..m {
            for d in &mut dst[r * dst_rs..r * dst_rs + n] {
                *d *= scale;
            }
        }
    }
    SCRATCH.with(|s| s.set((bbuf, abuf)));
}

/// `b` packed into contiguous panels in `buf`: read in place, a panel's rows lie a row stride apart,
/// and strides of 256 or 512 bytes (64 or 128 columns, the training shapes) map a block's rows onto a
/// few L1 sets that evict each other. Packing costs one pass over `b` against `m` multiply-adds per
/// value.
fn right_panels<'a>(b: Mat<'a>, k: usize, n: usize, buf: &'a mut Vec<f32>) -> Panels<'a> {
    // Packing writes every value of the panels, padding included: the buffer only has to be long enough.
    let len = packed_len(k, n);
    if buf.len() < len {
        buf.resize(len, 0.0);
    }
    if b.cs == 1 {
        pack_rows_into(b.data, k, n, b.rs, buf)
    } else if b.rs == 1 {
        pack_transposed_into(b.data, k, n, b.cs, buf)
    } else {
        let rows: Vec<f32> = (0..k)
            .flat_map(|i| (0..n).map(move |j| b.data[i * b.rs + j * b.cs]))
            .collect();
        pack_rows_into(&rows, k, n, n, buf)
    }
}

/// Rows `i0..i1` of the product into `c` (whose first row is row `i0`), in blocks of [`MC`] rows and
/// [`KC`] inner steps; blocks after the first inner one add to what the earlier ones left.
#[allow(clippy::too_many_arguments)]
fn product(
    isa: Isa,
    a: Left,
    b: Panels,
    i0: usize,
    i1: usize,
    k: usize,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
) {
    let mut r0 = i0;
    while r0 < i1 {
        let r1 = (r0 + MC).min(i1);
        let cr = &mut c[(r0 - i0) * ldc..];
        let mut k0 = 0;
        while k0 < k {
            let k1 = (k0 + KC).min(k);
            let epi = Epilogue {
                accumulate: accumulate || k0 > 0,
                ..Epilogue::default()
            };
            let bk = b.rows(k0, k1);
            match a {
                Left::Rows(data, rs) => {
                    let av = kernels::Mat::strided(&data[r0 * rs + k0..], r1 - r0, k1 - k0, rs);
                    kernels::gemm(isa, av, bk, cr, ldc, epi);
                }
                Left::Cols(data, cs) => {
                    let at = kernels::Mat::strided(&data[k0 * cs + r0..], k1 - k0, r1 - r0, cs);
                    kernels::gemm_transposed_a(isa, at, bk, cr, ldc, epi);
                }
            }
            k0 = k1;
        }
        r0 = r1;
    }
}

/// The `gemm` crate's product (its own AVX-512, AVX2 or scalar kernels, chosen at run time).
#[allow(clippy::too_many_arguments)]
fn crate_gemm(
    m: usize,
    n: usize,
    k: usize,
    dst: &mut [f32],
    dst_rs: usize,
    accumulate: bool,
    a: Mat,
    b: Mat,
    scale: f32,
) {
    let threads = rayon::current_num_threads();
    let parallelism = if threads > 1 && m * n * k >= PAR_GEMM_MIN {
        gemm::Parallelism::Rayon(threads)
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: the bounds of all three operands were checked by `gemm_on` for the strides given, and
    // `dst` is borrowed mutably, so it aliases neither operand.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            dst_rs as isize,
            accumulate,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            if accumulate { 1.0 } else { 0.0 },
            scale,
            false,
            false,
            false,
            parallelism,
        )
    }
}
