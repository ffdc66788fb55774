//! The fused ops against the same computation composed from candle ops: values and gradients.

use std::cell::RefCell;
use std::sync::Arc;

use candle_core::{D, Device, Result, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

const TOL: f32 = 1e-4;

fn random(shape: &[usize], seed: u64) -> Tensor {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
}

fn var(shape: &[usize], seed: u64) -> Var {
    Var::from_tensor(&random(shape, seed)).unwrap()
}

fn mask_tensor(m: &Mask, shape: &[usize]) -> Tensor {
    let v: Vec<f32> = m.bits.iter().map(|&b| f32::from(b) * m.keep).collect();
    Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
}

fn rng(seed: u64) -> TrainRng {
    RefCell::new(ChaCha8Rng::seed_from_u64(seed))
}

fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    assert_eq!(a.dims(), b.dims());
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// `sum(out * r)` for a fixed random `r`, so that every output element gets a distinct gradient.
fn probe(out: &Tensor) -> Tensor {
    (out * random(out.dims(), 99)).unwrap().sum_all().unwrap()
}

/// Values and the gradients of `vars` of `fused` and `composed` agree to `TOL`.
fn check(vars: &[&Var], fused: impl Fn() -> Result<Tensor>, composed: impl Fn() -> Result<Tensor>) {
    let (a, b) = (fused().unwrap(), composed().unwrap());
    assert!(max_diff(&a, &b) < TOL, "values differ by {}", max_diff(&a, &b));
    let (ga, gb) = (probe(&a).backward().unwrap(), probe(&b).backward().unwrap());
    for (i, v) in vars.iter().enumerate() {
        let (x, y) = (ga.get(v.as_tensor()).unwrap(), gb.get(v.as_tensor()).unwrap());
        let d = max_diff(x, y);
        assert!(d < TOL, "gradient {i} differs by {d}");
    }
}

fn composed_layer_norm(x: &Tensor, w: &Tensor, b: &Tensor) -> Result<Tensor> {
    let mean = x.mean_keepdim(D::Minus1)?;
    let xc = x.broadcast_sub(&mean)?;
    let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
    let xn = xc.broadcast_div(&(var + 1e-5)?.sqrt()?)?;
    xn.broadcast_mul(w)?.broadcast_add(b)
}

fn composed_softmax(x: &Tensor) -> Result<Tensor> {
    let max = x.max_keepdim(D::Minus1)?.detach();
    let e = x.broadcast_sub(&max)?.exp()?;
    e.broadcast_div(&e.sum_keepdim(D::Minus1)?)
}

#[test]
fn dense_matches_matmul_bias_relu_and_dropout() {
    let (x, w, b) = (var(&[3, 5, 7], 1), var(&[4, 7], 2), var(&[4], 3));
    let table = random(&[5, 4], 4);
    let rows: Vec<f32> = table.flatten_all().unwrap().to_vec1().unwrap();
    let mask = Arc::new(Mask::draw(&rng(5), 3 * 5 * 7, 0.3));
    let m = mask_tensor(&mask, &[3, 5, 7]);
    let fused = || {
        Dense::from_parts(w.as_tensor().clone(), b.as_tensor().clone()).forward_with(
            x.as_tensor(),
            DenseExtras {
                relu: true,
                input_mask: Some(mask.clone()),
                row_table: Some(Arc::new(rows.clone())),
            },
        )
    };
    let composed = || {
        let xd = (x.as_tensor() * &m)?;
        xd.broadcast_matmul(&w.as_tensor().t()?)?
            .broadcast_add(b.as_tensor())?
            .broadcast_add(&table)?
            .relu()
    };
    check(&[&x, &w, &b], fused, composed);
    // Plain, 2-D.
    let x2 = var(&[6, 7], 6);
    check(
        &[&x2, &w, &b],
        || Dense::from_parts(w.as_tensor().clone(), b.as_tensor().clone()).forward(x2.as_tensor()),
        || composed_linear(x2.as_tensor(), w.as_tensor(), b.as_tensor()),
    );
}

#[test]
fn layer_norms_match_the_composed_ones() {
    let (x, s, w, b) = (
        var(&[2, 5, 8], 7),
        var(&[2, 5, 8], 8),
        var(&[8], 9),
        var(&[8], 10),
    );
    check(
        &[&x, &w, &b],
        || layer_norm(x.as_tensor(), w.as_tensor(), b.as_tensor(), 1e-5),
        || composed_layer_norm(x.as_tensor(), w.as_tensor(), b.as_tensor()),
    );
    let mask = Arc::new(Mask::draw(&rng(11), 80, 0.25));
    let m = mask_tensor(&mask, &[2, 5, 8]);
    check(
        &[&x, &s, &w, &b],
        || {
            add_layer_norm(
                x.as_tensor(),
                s.as_tensor(),
                Some(mask.clone()),
                w.as_tensor(),
                b.as_tensor(),
                1e-5,
            )
        },
        || {
            let z = (x.as_tensor() + (s.as_tensor() * &m)?)?;
            composed_layer_norm(&z, w.as_tensor(), b.as_tensor())
        },
    );
    check(
        &[&x, &s, &w, &b],
        || {
            add_layer_norm(
                x.as_tensor(),
                s.as_tensor(),
                None,
                w.as_tensor(),
                b.as_tensor(),
                1e-5,
            )
        },
        || composed_layer_norm(&(x.as_tensor() + s.as_tensor())?, w.as_tensor(), b.as_tensor()),
    );
}

/// The attention core as it was composed from candle ops before the fused op.
fn composed_attention(qkv: &Tensor, heads: usize, mask: Option<&Tensor>) -> Result<Tensor> {
    let (b, t, d3) = qkv.dims3()?;
    let d = d3 / 3;
    let dk = d / heads;
    let split = |i: usize| -> Result<Tensor> {
        qkv.narrow(D::Minus1, i * d, d)?
            .reshape((b, t, heads, dk))?
            .transpose(1, 2)?
            .contiguous()
    };
    let (q, k, v) = (split(0)?, split(1)?, split(2)?);
    let q = (q * (1.0 / (dk as f64).sqrt()))?;
    let att = composed_softmax(&q.matmul(&k.t()?.contiguous()?)?)?;
    let att = match mask {
        Some(m) => (att * m)?,
        None => att,
    };
    att.matmul(&v)?.transpose(1, 2)?.reshape((b, t, d))
}

/// `x W^T + b` composed from candle ops.
fn composed_linear(x: &Tensor, w: &Tensor, b: &Tensor) -> Result<Tensor> {
    x.broadcast_matmul(&w.t()?)?.broadcast_add(b)
}

#[test]
fn attention_matches_the_composed_one() {
    let (b, t, d, heads) = (3, 7, 8, 2);
    let x = var(&[b, t, d], 12);
    let (w_in, b_in) = (var(&[3 * d, d], 14), var(&[3 * d], 15));
    let (w_out, b_out) = (var(&[d, d], 16), var(&[d], 17));
    let vars = [&x, &w_in, &b_in, &w_out, &b_out];
    let mask = Arc::new(Mask::draw(&rng(13), b * heads * t * t, 0.2));
    let m = mask_tensor(&mask, &[b, heads, t, t]);
    let fused = |mask: Option<Arc<Mask>>| {
        multi_head_attention(
            x.as_tensor(),
            (w_in.as_tensor(), b_in.as_tensor()),
            (w_out.as_tensor(), b_out.as_tensor()),
            heads,
            mask,
        )
    };
    let composed = |mask: Option<&Tensor>| {
        let qkv = composed_linear(x.as_tensor(), w_in.as_tensor(), b_in.as_tensor())?;
        let a = composed_attention(&qkv, heads, mask)?;
        composed_linear(&a, w_out.as_tensor(), b_out.as_tensor())
    };
    check(&vars, || fused(Some(mask.clone())), || composed(Some(&m)));
    check(&vars, || fused(None), || composed(None));
    // Without what the forward pass kept, the backward pass recomputes it.
    check(
        &vars,
        || {
            let params = attention::projections(d).flatten(
                (w_in.as_tensor(), b_in.as_tensor()),
                (w_out.as_tensor(), b_out.as_tensor()),
                "test",
            )?;
            attention::multi_head_attention_keeping(x.as_tensor(), &params, heads, Some(mask.clone()), false)
        },
        || composed(Some(&m)),
    );
    // Shapes that do not chain are an error, not a panic.
    assert!(
        multi_head_attention(
            x.as_tensor(),
            (w_out.as_tensor(), b_in.as_tensor()),
            (w_out.as_tensor(), b_out.as_tensor()),
            heads,
            None
        )
        .is_err()
    );
}

#[test]
fn feed_forward_matches_the_composed_one() {
    let (b, t, d, ff) = (3, 5, 8, 12);
    let x = var(&[b, t, d], 21);
    let (w1, b1) = (var(&[ff, d], 22), var(&[ff], 23));
    let (w2, b2) = (var(&[d, ff], 24), var(&[d], 25));
    let vars = [&x, &w1, &b1, &w2, &b2];
    let mask = Arc::new(Mask::draw(&rng(26), b * t * ff, 0.2));
    let m = mask_tensor(&mask, &[b, t, ff]);
    let fused = |mask: Option<Arc<Mask>>| {
        feed_forward(
            x.as_tensor(),
            (w1.as_tensor(), b1.as_tensor()),
            (w2.as_tensor(), b2.as_tensor()),
            mask,
        )
    };
    let composed = |mask: Option<&Tensor>| {
        let h = composed_linear(x.as_tensor(), w1.as_tensor(), b1.as_tensor())?.relu()?;
        let h = match mask {
            Some(m) => (h * m)?,
            None => h,
        };
        composed_linear(&h, w2.as_tensor(), b2.as_tensor())
    };
    check(&vars, || fused(Some(mask.clone())), || composed(Some(&m)));
    check(&vars, || fused(None), || composed(None));
    assert!(
        feed_forward(
            x.as_tensor(),
            (w2.as_tensor(), b1.as_tensor()),
            (w2.as_tensor(), b2.as_tensor()),
            None
        )
        .is_err()
    );
}

#[test]
fn dropout_masks_are_seeded_scaled_and_near_p() {
    let a = Mask::draw(&rng(1), 100_000, 0.1);
    let b = Mask::draw(&rng(1), 100_000, 0.1);
    assert_eq!(a.bits, b.bits);
    let dropped = a.bits.iter().filter(|&&v| v == 0).count() as f64 / 1e5;
    assert!((dropped - 0.1).abs() < 0.005, "dropped share {dropped}");
    assert!((a.keep - 1.0 / 0.9).abs() < 1e-6);
    let x = var(&[4, 25], 15);
    let mask = Arc::new(Mask::draw(&rng(2), 100, 0.5));
    let m = mask_tensor(&mask, &[4, 25]);
    check(
        &[&x],
        || apply_dropout(x.as_tensor(), Some(mask.clone())),
        || x.as_tensor() * &m,
    );
}

#[test]
fn the_softmax_exponential_is_within_a_few_ulp() {
    let mut worst = 0f32;
    for i in 0..=200_000 {
        let x = -87.0 * i as f32 / 200_000.0;
        let (a, b) = (cpu::exp_nonpositive(x), x.exp());
        worst = worst.max((a - b).abs() / b);
    }
    assert!(worst < 5e-7, "relative error {worst}");
    assert_eq!(cpu::exp_nonpositive(0.0), 1.0);
    assert!(cpu::exp_nonpositive(-1000.0) < 1e-37);
}

/// `a (m x k) b (k x n)` in f64, operands given by their strides.
#[allow(clippy::too_many_arguments)]
fn naive_product(m: usize, n: usize, k: usize, a: &matmul::Mat, b: &matmul::Mat) -> Vec<f64> {
    let mut c = vec![0f64; m * n];
    for i in 0..m {
        for j in 0..n {
            c[i * n + j] = (0..k)
                .map(|q| f64::from(a.data[i * a.rs + q * a.cs]) * f64::from(b.data[q * b.rs + j * b.cs]))
                .sum();
        }
    }
    c
}

fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

/// The products' every path (the `gemm` crate and the packed kernels of each ISA this CPU runs)
/// against an f64 reference: ragged shapes that hit every tile edge, inner dimensions past one block
/// (`KC`), more rows than one row block (`MC`), both operands read by rows and by columns, padded row
/// strides, accumulation and scaling.
#[test]
fn products_match_the_reference_on_every_path() {
    let shapes = [
        (1, 1, 1),
        (7, 5, 3),
        (13, 33, 17),
        (60, 60, 16),
        (60, 16, 60),
        (64, 225, 300),
        (100, 192, 64),
        (200, 64, 520),
    ];
    let mut paths = vec![None];
    paths.extend(crate::kernels::Isa::available().into_iter().map(Some));
    for path in paths {
        for &(m, n, k) in &shapes {
            for (a_cols, b_cols, accumulate, scale) in [
                (false, false, false, 1.0),
                (true, false, true, 1.0),
                (false, true, false, 0.25),
                (true, true, true, 0.5),
            ] {
                // Row strides one past the width, so that a read past a row's end would show.
                // B in place (a whole number of panels, unpadded) when accumulating, packed otherwise.
                let brs = if accumulate { n } else { n + 1 };
                let ars = if a_cols { m + 1 } else { k + 1 };
                let av = values(if a_cols { k * ars } else { m * ars }, 1);
                let bv = values(if b_cols { n * (k + 1) } else { k * brs }, 2);
                let a = if a_cols {
                    matmul::Mat::cols(&av, ars)
                } else {
                    matmul::Mat::rows(&av, ars)
                };
                let b = if b_cols {
                    matmul::Mat::cols(&bv, k + 1)
                } else {
                    matmul::Mat::rows(&bv, brs)
                };
                let ldc = n + 3;
                let before = values(m * ldc, 3);
                let mut c = before.clone();
                matmul::gemm_on(path, m, n, k, &mut c, ldc, accumulate, a, b, scale);
                let want = naive_product(m, n, k, &a, &b);
                for i in 0..m {
                    for j in 0..n {
                        let base = if accumulate {
                            f64::from(before[i * ldc + j])
                        } else {
                            0.0
                        };
                        let w = base + f64::from(scale) * want[i * n + j];
                        let g = f64::from(c[i * ldc + j]);
                        assert!(
                            (g - w).abs() < 1e-4 * (1.0 + w.abs()),
                            "{path:?} {m}x{n}x{k} a_cols {a_cols} b_cols {b_cols}: [{i},{j}] {g} vs {w}"
                        );
                    }
                    // The padding between destination rows is left alone.
                    assert_eq!(
                        c[i * ldc + n..(i * ldc + ldc).min(c.len())],
                        before[i * ldc + n..(i * ldc + ldc).min(c.len())]
                    );
                }
            }
        }
    }
}

/// Threads split a product's rows, never its sums: one thread and two give the same bits.
#[test]
fn products_give_the_same_bits_on_one_thread_and_two() {
    let (m, n, k) = (3840, 64, 192);
    let (av, bv) = (values(k * m, 4), values(k * n, 5));
    let mut paths = vec![None];
    paths.extend(crate::kernels::Isa::available().into_iter().map(Some));
    for path in paths {
        let run = |threads: usize, a_cols: bool| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let a = if a_cols {
                matmul::Mat::cols(&av, m)
            } else {
                matmul::Mat::rows(&av, k)
            };
            let mut c = vec![0f32; m * n];
            pool.install(|| {
                matmul::gemm_on(path, m, n, k, &mut c, n, false, a, matmul::Mat::rows(&bv, n), 1.0)
            });
            c
        };
        for a_cols in [false, true] {
            assert_eq!(run(1, a_cols), run(2, a_cols), "{path:?}, a by columns {a_cols}");
        }
    }
}

/// A dense layer whose input width and batch rows both pass a block of the packed products.
#[test]
fn a_training_sized_dense_layer_matches_the_matmul() {
    let (x, w, b) = (var(&[2, 150, 300], 21), var(&[70, 300], 22), var(&[70], 23));
    check(
        &[&x, &w, &b],
        || Dense::from_parts(w.as_tensor().clone(), b.as_tensor().clone()).forward(x.as_tensor()),
        || composed_linear(x.as_tensor(), w.as_tensor(), b.as_tensor()),
    );
}
