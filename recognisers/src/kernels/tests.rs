//! Every path against a naive reference, on ragged shapes that hit each tile size and edge mask.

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

fn values(n: usize, mul: usize, modulo: usize) -> Vec<f32> {
    (0..n)
        .map(|i| ((i * mul % modulo) as f32 - (modulo / 2) as f32) / modulo as f32)
        .collect()
}

fn close(got: &[f32], want: &[f32], what: &str) {
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() < 1e-4, "{what} [{i}]: {g} vs {w}");
    }
}

const SHAPES: [(usize, usize, usize); 10] = [
    (1, 1, 1),
    (1, 128, 512),
    (1, 64, 12),
    (5, 7, 17),
    (60, 225, 64),
    (61, 16, 61),
    (13, 16, 16),
    (3, 33, 12),
    (25, 60, 48),
    (7, 3, 130),
];

#[test]
fn every_path_matches_naive_with_every_epilogue() {
    assert!(Isa::available().contains(&Isa::Portable));
    for isa in Isa::available() {
        for (m, k, n) in SHAPES {
            let a = values(m * k, 37, 11);
            let b = values(k * n, 13, 17);
            let bias = values(n, 7, 5);
            let want = naive(&a, &b, m, k, n);
            let packed = PackedB::from_rows(&b, k, n);
            let what = format!("{} {m}x{k}x{n}", isa.name());
            let mut got = vec![7f32; m * n];
            gemm(
                isa,
                Mat::new(&a, m, k),
                packed.view(),
                &mut got,
                n,
                Epilogue::default(),
            );
            close(&got, &want, &what);
            // Residual + bias, then ReLU on top of it.
            let epi = Epilogue {
                bias: Some(&bias),
                accumulate: true,
                relu: true,
            };
            gemm(isa, Mat::new(&a, m, k), packed.view(), &mut got, n, epi);
            let fused: Vec<f32> = want
                .iter()
                .enumerate()
                .map(|(i, w)| (2.0 * w + bias[i % n]).max(0.0))
                .collect();
            close(&got, &fused, &format!("{what} fused"));
            // Summing k backwards (the LSTM's odd steps) gives the same product.
            gemm_ordered(
                isa,
                Mat::new(&a, m, k),
                packed.view(),
                &mut got,
                n,
                Epilogue::default(),
                true,
            );
            close(&got, &want, &format!("{what} reversed"));
        }
    }
}

#[test]
fn views_strides_and_column_ranges() {
    for isa in Isa::available() {
        // A strided inside a wider buffer, B row-major with padded rows, C with a wider stride.
        let (m, k, n) = (14, 20, 40);
        let a_wide = values(m * 25, 3, 7);
        let a: Vec<f32> = (0..m * k).map(|i| a_wide[(i / k) * 25 + i % k]).collect();
        let b_wide = values(k * 48, 5, 13);
        let b: Vec<f32> = (0..k * n).map(|i| b_wide[(i / n) * 48 + i % n]).collect();
        let want = naive(&a, &b, m, k, n);
        let mut c = vec![0f32; m * 50];
        let view = Panels::row_major(&b_wide, k, n, 48);
        gemm(
            isa,
            Mat::strided(&a_wide, m, k, 25),
            view,
            &mut c,
            50,
            Epilogue::default(),
        );
        let got: Vec<f32> = (0..m * n).map(|i| c[(i / n) * 50 + i % n]).collect();
        close(&got, &want, isa.name());
        // Columns 16..40 of a packed B, and of the transposed packing of B^T.
        let bt: Vec<f32> = (0..n * k).map(|i| b[(i % k) * n + i / k]).collect();
        for packed in [PackedB::from_rows(&b, k, n), PackedB::from_weight(&bt, n, k)] {
            let mut c = vec![0f32; m * 24];
            gemm(
                isa,
                Mat::new(&a, m, k),
                packed.view().columns(16, 40),
                &mut c,
                24,
                Epilogue::default(),
            );
            let sub: Vec<f32> = (0..m * 24).map(|i| want[(i / 24) * n + 16 + i % 24]).collect();
            close(&c, &sub, "columns");
        }
    }
}

#[test]
#[should_panic(expected = "panels")]
fn unpadded_ragged_rows_are_refused() {
    let b = vec![0f32; 3 * 10];
    let _ = Panels::row_major(&b, 3, 10, 10);
}

#[test]
fn softmax_and_norm_on_every_path() {
    for isa in Isa::available() {
        let mut x = vec![1.0, 2.0, 3.0, 1000.0, 1000.0, 1000.0];
        softmax_rows(isa, &mut x, 2, 3, 3);
        assert!((x[0..3].iter().sum::<f32>() - 1.0).abs() < 1e-6 && x[2] > x[1]);
        assert!((x[3] - 1.0 / 3.0).abs() < 1e-6);
        // 61 columns at stride 64: seven full lanes and a ragged end; the padding stays untouched.
        // Six rows: a block of four and two single rows on the AVX2 path.
        let mut y: Vec<f32> = (0..6 * 64).map(|i| ((i * 7 % 23) as f32 - 11.0) / 3.0).collect();
        let orig = y.clone();
        softmax_rows(isa, &mut y, 6, 61, 64);
        for r in 0..6 {
            let row = &orig[r * 64..][..61];
            let max = row.iter().copied().fold(f32::MIN, f32::max);
            let sum: f32 = row.iter().map(|v| (v - max).exp()).sum();
            for c in 0..61 {
                let want = (row[c] - max).exp() / sum;
                assert!((y[r * 64 + c] - want).abs() < 1e-6, "{} softmax", isa.name());
            }
            assert_eq!(&y[r * 64 + 61..][..3], &orig[r * 64 + 61..][..3]);
        }
        let mut z = vec![1.0, 3.0];
        layer_norm(isa, &mut z, &[1.0, 1.0], &[0.0, 0.5], 0.0);
        assert!((z[0] + 1.0).abs() < 1e-6 && (z[1] - 1.5).abs() < 1e-6);
        // 40 columns: five full lanes, and 43: a ragged end, on six rows (blocks of four and single rows).
        for d in [40, 43] {
            let src: Vec<f32> = (0..6 * d).map(|i| (i * 11 % 17) as f32).collect();
            let (w, b) = (values(d, 3, 7), values(d, 5, 9));
            let mut inplace = src.clone();
            layer_norm(isa, &mut inplace, &w, &b, 1e-5);
            let mut into = vec![0f32; src.len()];
            layer_norm_into(isa, &src, &mut into, &w, &b, 1e-5);
            for (r, row) in src.chunks(d).enumerate() {
                let mean = row.iter().sum::<f32>() / d as f32;
                let var = row.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / d as f32;
                for c in 0..d {
                    let want = (row[c] - mean) / (var + 1e-5).sqrt() * w[c] + b[c];
                    assert!(
                        (inplace[r * d + c] - want).abs() < 1e-4,
                        "{} layer norm",
                        isa.name()
                    );
                    assert!((into[r * d + c] - want).abs() < 1e-4, "{} layer norm", isa.name());
                }
            }
        }
    }
}

#[test]
fn lstm_cell_on_every_path() {
    let hd = 19;
    let gates = values(4 * hd, 7, 13).iter().map(|v| v * 6.0).collect::<Vec<_>>();
    let c0 = values(hd, 3, 5);
    let sig = |x: f32| 1.0 / (1.0 + (-x).exp());
    for isa in Isa::available() {
        let (mut c, mut h) = (c0.clone(), vec![0f32; hd]);
        lstm_cell(isa, &gates, &mut c, &mut h);
        for j in 0..hd {
            let cj = sig(gates[hd + j]) * c0[j] + sig(gates[j]) * gates[2 * hd + j].tanh();
            let hj = sig(gates[3 * hd + j]) * cj.tanh();
            assert!(
                (c[j] - cj).abs() < 1e-6 && (h[j] - hj).abs() < 1e-6,
                "{}",
                isa.name()
            );
        }
    }
}

#[test]
fn isa_names_round_trip_and_unknown_names_are_refused() {
    for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
        assert_eq!(Isa::parse(isa.name()), Some(isa));
    }
    assert_eq!(Isa::parse("avx2"), Some(Isa::Avx2));
    assert_eq!(Isa::parse("sse4"), None);
    // Capping at the detected path changes nothing, whenever it runs.
    assert_eq!(Isa::limit(Isa::best()), Isa::best());
    assert!(Isa::available().iter().all(|i| *i <= Isa::best()));
}
