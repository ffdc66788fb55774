//! The right-hand operand of a product as 16-column panels, and packing into that layout.
//!
//! Element `(kk, j)` of a `Panels` view lies at `(j / 16) * panel_stride + kk * row_stride + j % 16`.
//! A packed matrix has `row_stride = 16` and `panel_stride = 16 k` (each panel one contiguous block); a
//! row-major matrix whose rows can be read 16 values at a time is the same view with `panel_stride = 16`
//! and `row_stride` its row length, so it needs no copy.

use super::PANEL;

/// A read-only (k, n) view of panels. Constructors check that every panel row can be read in full
/// (16 values, including the padding of the last panel), which is what lets the micro-kernels use
/// full-width loads without bounds tests.
#[derive(Clone, Copy)]
pub struct Panels<'a> {
    data: &'a [f32],
    k: usize,
    n: usize,
    row_stride: usize,
    panel_stride: usize,
}

/// Panels needed for `n` columns.
pub fn panels_len(n: usize) -> usize {
    n.div_ceil(PANEL)
}

impl<'a> Panels<'a> {
    fn checked(data: &'a [f32], k: usize, n: usize, row_stride: usize, panel_stride: usize) -> Panels<'a> {
        if k > 0 && n > 0 {
            let last = (panels_len(n) - 1) * panel_stride + (k - 1) * row_stride + PANEL;
            assert!(data.len() >= last, "panels: {} values, {last} needed", data.len());
        }
        Panels {
            data,
            k,
            n,
            row_stride,
            panel_stride,
        }
    }

    /// A row-major (k, n) matrix with `stride` values per row. Every row must be readable up to the next
    /// multiple of 16 columns (panics otherwise): true when `n` is a multiple of 16, or when the rows are
    /// padded.
    pub fn row_major(data: &'a [f32], k: usize, n: usize, stride: usize) -> Panels<'a> {
        Panels::checked(data, k, n, stride, PANEL)
    }

    /// Columns `from..to` of this view; `from` must be a multiple of 16.
    pub fn columns(self, from: usize, to: usize) -> Panels<'a> {
        assert!(
            from.is_multiple_of(PANEL) && from <= to && to <= self.n,
            "column range"
        );
        let start = from / PANEL * self.panel_stride;
        Panels::checked(
            &self.data[start.min(self.data.len())..],
            self.k,
            to - from,
            self.row_stride,
            self.panel_stride,
        )
    }

    /// Rows `from..to` of this view (a block of the inner dimension).
    pub fn rows(self, from: usize, to: usize) -> Panels<'a> {
        assert!(from <= to && to <= self.k, "row range");
        let start = from * self.row_stride;
        Panels::checked(
            &self.data[start.min(self.data.len())..],
            to - from,
            self.n,
            self.row_stride,
            self.panel_stride,
        )
    }

    pub fn k(&self) -> usize {
        self.k
    }
    pub fn n(&self) -> usize {
        self.n
    }
    pub(super) fn data(&self) -> &'a [f32] {
        self.data
    }
    pub(super) fn row_stride(&self) -> usize {
        self.row_stride
    }
    pub(super) fn panel_stride(&self) -> usize {
        self.panel_stride
    }

    /// Element `(kk, j)` (for the portable path and tests).
    #[inline(always)]
    pub(super) fn at(&self, kk: usize, j: usize) -> f32 {
        self.data[(j / PANEL) * self.panel_stride + kk * self.row_stride + j % PANEL]
    }
}

/// Values a packed (k, n) matrix occupies.
pub fn packed_len(k: usize, n: usize) -> usize {
    panels_len(n) * PANEL * k
}

/// Pack `B = src` (row-major (k, n), row stride `stride`) into `out`, zero-padding the last panel.
/// Returns the view. `out` must hold at least `panels_len(n) * 16 * k` values.
pub fn pack_rows_into<'o>(src: &[f32], k: usize, n: usize, stride: usize, out: &'o mut [f32]) -> Panels<'o> {
    let len = packed_len(k, n);
    assert!(out.len() >= len, "pack: output too short");
    assert!(
        k == 0 || n == 0 || src.len() >= (k - 1) * stride + n,
        "pack: source bounds"
    );
    for p in 0..panels_len(n) {
        let (j0, w) = (p * PANEL, super::live_cols(n, p));
        let block = &mut out[p * k * PANEL..][..k * PANEL];
        if w == PANEL {
            // A whole panel row as one fixed-size copy: a slice copy of run-time length is a call to
            // memmove per 64 bytes, which was 4 % of a training step (packing the activations of a
            // weight gradient).
            for (kk, dst) in block.chunks_exact_mut(PANEL).enumerate() {
                let row: &[f32; PANEL] = src[kk * stride + j0..][..PANEL]
                    .try_into()
                    .expect("a panel row is 16 values");
                let dst: &mut [f32; PANEL] = dst.try_into().expect("a panel row is 16 values");
                *dst = *row;
            }
        } else {
            for (kk, dst) in block.chunks_exact_mut(PANEL).enumerate() {
                dst[..w].copy_from_slice(&src[kk * stride + j0..][..w]);
                dst[w..].fill(0.0);
            }
        }
    }
    Panels::checked(&out[..len], k, n, PANEL, PANEL * k)
}

/// Pack `B = src^T` into `out`, where `src` is row-major (n, k) with row stride `stride`: the layout of a
/// PyTorch `Linear` weight (out, in) for `x W^T`, or of the keys for `Q K^T`.
pub fn pack_transposed_into<'o>(
    src: &[f32],
    k: usize,
    n: usize,
    stride: usize,
    out: &'o mut [f32],
) -> Panels<'o> {
    let len = packed_len(k, n);
    assert!(out.len() >= len, "pack: output too short");
    assert!(
        k == 0 || n == 0 || src.len() >= (n - 1) * stride + k,
        "pack: source bounds"
    );
    for p in 0..panels_len(n) {
        let (j0, w) = (p * PANEL, super::live_cols(n, p));
        let block = &mut out[p * k * PANEL..][..k * PANEL];
        if w < PANEL {
            block.fill(0.0);
        }
        // One source row into one column of the panel: iterating the panel's rows as chunks keeps the
        // stores free of bounds tests (attention packs a head's keys this way for every window).
        for jj in 0..w {
            let row = &src[(j0 + jj) * stride..][..k];
            for (dst, v) in block.chunks_exact_mut(PANEL).zip(row) {
                dst[jj] = *v;
            }
        }
    }
    Panels::checked(&out[..len], k, n, PANEL, PANEL * k)
}

/// An owned packed matrix: model weights, packed once when a runner is built.
#[derive(Debug, Clone)]
pub struct PackedB {
    data: Vec<f32>,
    k: usize,
    n: usize,
}

impl PackedB {
    /// `B` given row-major (k, n).
    pub fn from_rows(b: &[f32], k: usize, n: usize) -> PackedB {
        let mut data = vec![0.0; packed_len(k, n)];
        pack_rows_into(b, k, n, n, &mut data);
        PackedB { data, k, n }
    }

    /// `B = W^T` for a PyTorch-layout weight `w` (n outputs, k inputs), so that `x B = x W^T`.
    pub fn from_weight(w: &[f32], n: usize, k: usize) -> PackedB {
        assert_eq!(w.len(), n * k, "weight shape");
        let mut data = vec![0.0; packed_len(k, n)];
        pack_transposed_into(w, k, n, k, &mut data);
        PackedB { data, k, n }
    }

    pub fn view(&self) -> Panels<'_> {
        Panels::checked(&self.data, self.k, self.n, PANEL, PANEL * self.k)
    }

    pub fn k(&self) -> usize {
        self.k
    }
    pub fn n(&self) -> usize {
        self.n
    }
}

/// A matrix for single-row products (`h W^T` of a recurrent step), stored as blocks of up to
/// [`RowBlocks::WIDTH`] columns, each row-major: a single-row product reads each block front to back
/// as one sequential stream, which is what the hardware prefetcher serves best from L2.
#[derive(Debug, Clone)]
pub struct RowBlocks {
    /// (first column, live columns, row stride, values).
    blocks: Vec<(usize, usize, usize, Vec<f32>)>,
    k: usize,
    n: usize,
}

impl RowBlocks {
    /// Columns per block: what the AVX-512 single-row tile covers (8 panels).
    pub const WIDTH: usize = 8 * PANEL;

    /// `B = W^T` for a PyTorch-layout weight `w` (n outputs, k inputs).
    pub fn from_weight(w: &[f32], n: usize, k: usize) -> RowBlocks {
        assert_eq!(w.len(), n * k, "weight shape");
        let blocks = (0..n.div_ceil(Self::WIDTH))
            .map(|q| {
                let j0 = q * Self::WIDTH;
                let live = (n - j0).min(Self::WIDTH);
                let stride = panels_len(live) * PANEL;
                let mut data = vec![0.0; k * stride];
                for jj in 0..live {
                    for kk in 0..k {
                        data[kk * stride + jj] = w[(j0 + jj) * k + kk];
                    }
                }
                (j0, live, stride, data)
            })
            .collect();
        RowBlocks { blocks, k, n }
    }

    /// Each block's first column and view.
    pub fn views(&self) -> impl DoubleEndedIterator<Item = (usize, Panels<'_>)> {
        self.blocks
            .iter()
            .map(|(j0, live, stride, data)| (*j0, Panels::row_major(data, self.k, *live, *stride)))
    }

    pub fn k(&self) -> usize {
        self.k
    }
    pub fn n(&self) -> usize {
        self.n
    }
}
