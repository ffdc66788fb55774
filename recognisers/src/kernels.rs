//! Small dense f32 kernels for batch-1 inference: no allocation, no threads.
//!
//! The matrices of one ST-TR window are tiny (60 x 64 ...), so a general BLAS would spend more time
//! dispatching and packing than computing. Here the right-hand operand `B` of every product is read as
//! 16-column *panels* ([`Panels`]): model weights are packed once, when a runner is built, into contiguous
//! zero-padded panels ([`PackedB`]), so the micro-kernels stream them with full-width loads and never
//! test a column edge inside the inner loop. Bias, residual accumulation and ReLU are applied in the
//! micro-kernel's epilogue while the tile is still in registers ([`Epilogue`]).
//!
//! Three instruction-set paths compute the same thing ([`Isa`]): AVX-512 (12x32 register tiles, 24 of
//! the 32 zmm registers as accumulators), AVX2+FMA (6x16 tiles in 12 of the 16 ymm registers) and a
//! portable scalar path. The best one the CPU has is detected once at run time; every entry point takes
//! the path to use, clamped to what the CPU supports, so tests can run each path on the same machine.

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
mod elementwise;
mod pack;
mod portable;

use std::sync::OnceLock;

pub use elementwise::{add_rows, layer_norm, layer_norm_into, lstm_cell, softmax_rows};
pub use pack::{PackedB, Panels, RowBlocks, pack_rows_into, pack_transposed_into, packed_len, panels_len};

/// Columns per panel of `B`: one zmm register, two ymm registers.
pub const PANEL: usize = 16;

/// An instruction-set path. Ordered from the most portable to the fastest; [`Isa::clamp`] lowers a
/// request to what the CPU can run, so no entry point can run an instruction the CPU lacks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Isa {
    /// Scalar Rust, any CPU.
    Portable,
    /// x86-64 AVX2 + FMA.
    Avx2,
    /// x86-64 AVX-512 (F, BW, DQ, VL) + FMA.
    Avx512,
}

impl Isa {
    /// The fastest path this CPU runs (detected once), lowered to what `DIVERLINK_ISA` (`portable`,
    /// `avx2`, `avx512`) or an earlier [`Isa::limit`] allows.
    pub fn best() -> Isa {
        *BEST.get_or_init(|| {
            let env = std::env::var("DIVERLINK_ISA").ok().and_then(|v| Isa::parse(&v));
            env.map_or(detect(), |e| e.min(detect()))
        })
    }

    /// Cap every path of this process at `isa` (what `diverlink bench --isa` does). Only possible before
    /// the first kernel runs; returns the path now in force.
    pub fn limit(isa: Isa) -> Isa {
        *BEST.get_or_init(|| isa.min(detect()))
    }

    /// `portable`, `avx2` (or `avx2+fma`) or `avx512`.
    pub fn parse(name: &str) -> Option<Isa> {
        match name.trim() {
            "portable" => Some(Isa::Portable),
            "avx2" | "avx2+fma" => Some(Isa::Avx2),
            "avx512" => Some(Isa::Avx512),
            _ => None,
        }
    }

    /// Every path this CPU runs, most portable first (for tests and benchmarks).
    pub fn available() -> Vec<Isa> {
        [Isa::Portable, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|i| *i <= Isa::best())
            .collect()
    }

    /// `self`, or the best path the CPU has if `self` needs more.
    pub fn clamp(self) -> Isa {
        self.min(Isa::best())
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "avx2+fma",
            Isa::Avx512 => "avx512",
        }
    }
}

static BEST: OnceLock<Isa> = OnceLock::new();

fn detect() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        let avx2 = has!("avx2") && has!("fma");
        if avx2 && has!("avx512f") && has!("avx512bw") && has!("avx512dq") && has!("avx512vl") {
            return Isa::Avx512;
        }
        if avx2 {
            return Isa::Avx2;
        }
    }
    Isa::Portable
}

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

    pub fn strided(data: &'a [f32], rows: usize, cols: usize, stride: usize) -> Mat<'a> {
        Mat {
            data,
            rows,
            cols,
            stride,
        }
    }
}

/// What the micro-kernel does with a finished tile `t = A B`:
/// `c = relu?((accumulate ? c : 0) + (t + bias))`.
#[derive(Clone, Copy, Default)]
pub struct Epilogue<'a> {
    /// One value per column of the product.
    pub bias: Option<&'a [f32]>,
    /// Add to what `c` holds (a residual connection) instead of overwriting it.
    pub accumulate: bool,
    /// Clamp negatives to zero after everything else.
    pub relu: bool,
}

impl<'a> Epilogue<'a> {
    pub fn bias(bias: &'a [f32]) -> Epilogue<'a> {
        Epilogue {
            bias: Some(bias),
            ..Epilogue::default()
        }
    }
}

/// `c = epilogue(A B)` for `A` (m, k) row-major and `B` (k, n) as panels; `c` row-major with stride `ldc`.
///
/// Panics if an operand is too short for the shapes given (the bounds every path relies on).
pub fn gemm(isa: Isa, a: Mat, b: Panels, c: &mut [f32], ldc: usize, epi: Epilogue) {
    gemm_ordered(isa, a, b, c, ldc, epi, false);
}

/// [`gemm`], summing over k from the last row of `B` to the first when `reverse_k` (AVX-512 path only;
/// the others ignore it). A recurrent step that alternates the direction finds the part of `B` it read
/// last still in L1 when it starts: the sums differ only by rounding order.
pub fn gemm_ordered(isa: Isa, a: Mat, b: Panels, c: &mut [f32], ldc: usize, epi: Epilogue, reverse_k: bool) {
    let (m, n, k) = (a.rows, b.n(), a.cols);
    assert_eq!(k, b.k(), "inner dimensions");
    if m == 0 || n == 0 {
        return;
    }
    assert!(k == 0 || a.data.len() >= (m - 1) * a.stride + k, "A bounds");
    check_output(c, ldc, m, n, &epi);
    if k == 0 {
        // An empty sum: the tile is zero, only the epilogue remains.
        return portable::gemm(a, b, c, ldc, epi);
    }
    match isa.clamp() {
        // SAFETY: `clamp` only returns a path whose features the CPU has; the bounds of A and C were
        // asserted above and `Panels` guarantees every panel row it describes is readable in full.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { avx512::gemm(a, b, c, ldc, epi, reverse_k) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { avx2::gemm(a, b, c, ldc, epi) },
        _ => portable::gemm(a, b, c, ldc, epi),
    }
}

/// The bounds every path relies on for the (m, n) output `c` and the epilogue's bias.
fn check_output(c: &[f32], ldc: usize, m: usize, n: usize, epi: &Epilogue) {
    assert!(ldc >= n && c.len() >= (m - 1) * ldc + n, "C bounds");
    if let Some(bias) = epi.bias {
        assert_eq!(bias.len(), n, "bias length");
    }
}

/// `c = epilogue(A B)` for `A` (m, k) given transposed: `at` is (k, m) row-major (a weight gradient's
/// `G^T X` reads the output gradient `G` this way, without a transposed copy). AVX-512 CPUs run the
/// AVX2 tiles here; the portable path is scalar.
///
/// Panics if an operand is too short for the shapes given.
pub fn gemm_transposed_a(isa: Isa, at: Mat, b: Panels, c: &mut [f32], ldc: usize, epi: Epilogue) {
    let (m, n, k) = (at.cols, b.n(), at.rows);
    assert_eq!(k, b.k(), "inner dimensions");
    if m == 0 || n == 0 {
        return;
    }
    assert!(k == 0 || at.data.len() >= (k - 1) * at.stride + m, "A bounds");
    check_output(c, ldc, m, n, &epi);
    if k == 0 {
        return portable::gemm_transposed_a(at, b, c, ldc, epi);
    }
    match isa.clamp() {
        // SAFETY: `clamp` only returns a path whose features the CPU has (AVX-512 implies AVX2 and
        // FMA here, see `detect`); the bounds of A and C were asserted above and `Panels` guarantees
        // every panel row it describes is readable in full.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 | Isa::Avx512 => unsafe { avx2::gemm_transposed_a(at, b, c, ldc, epi) },
        _ => portable::gemm_transposed_a(at, b, c, ldc, epi),
    }
}

/// How many columns of panel `p` lie inside `n` columns (1..=16).
#[inline(always)]
fn live_cols(n: usize, p: usize) -> usize {
    (n - p * PANEL).min(PANEL)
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
mod tests;
