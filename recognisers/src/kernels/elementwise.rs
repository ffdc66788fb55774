//! Row-wise and element-wise kernels (softmax, LayerNorm, the LSTM cell), written once in plain Rust and
//! compiled three times: with AVX-512, with AVX2+FMA (`#[target_feature]`) and portable. Sums run over 16
//! independent lanes and `exp` is a branch-free polynomial, so the compiler can vectorise every loop;
//! libm's scalar `expf` was 14 % of an ST-TR window before. On the AVX2 path the softmax and the
//! LayerNorms go to hand-written kernels in `avx2.rs` (the same formulas, four rows interleaved).

use super::Isa;

/// Lanes of the reductions: one zmm register (two ymm).
const L: usize = 16;

/// Generates `pub fn $name(isa, args...)` that runs `$body::<FMA>(args...)` compiled for the path asked
/// (clamped to the CPU's).
macro_rules! multiversion {
    ($(#[$doc:meta])* $vis:vis fn $name:ident($($a:ident: $t:ty),* $(,)?) => $body:ident) => {
        $(#[$doc])*
        $vis fn $name(isa: Isa, $($a: $t),*) {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl,avx2,fma")]
            fn v512($($a: $t),*) {
                $body::<true>($($a),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            fn v256($($a: $t),*) {
                $body::<true>($($a),*)
            }
            match isa.clamp() {
                // SAFETY: `clamp` only returns a path whose features the CPU has.
                #[cfg(target_arch = "x86_64")]
                Isa::Avx512 => unsafe { v512($($a),*) },
                // SAFETY: as above.
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2 => unsafe { v256($($a),*) },
                _ => $body::<false>($($a),*),
            }
        }
    };
}

#[inline(always)]
fn madd<const F: bool>(a: f32, b: f32, c: f32) -> f32 {
    if F { a.mul_add(b, c) } else { a * b + c }
}

/// `e^x` within about 2 ulp (Cephes' `expf`: `x = n ln 2 + r`, a degree-5 polynomial for `e^r`, the
/// exponent put in by bit arithmetic). Below -87 it returns 0, so `exp(-inf)` is 0.
#[inline(always)]
pub(super) fn exp<const F: bool>(x: f32) -> f32 {
    // Round to nearest even by the 1.5 * 2^23 trick: vectorises on every SIMD level.
    const ROUND: f32 = 12_582_912.0;
    let xc = x.clamp(-87.0, 88.0);
    let n = (xc * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = madd::<F>(n, -0.693_359_4, xc);
    let r = madd::<F>(n, 2.121_944_4e-4, r);
    let mut p = 1.987_569_1e-4;
    p = madd::<F>(p, r, 1.398_199_9e-3);
    p = madd::<F>(p, r, 8.333_452e-3);
    p = madd::<F>(p, r, 4.166_579_6e-2);
    p = madd::<F>(p, r, 1.666_666_5e-1);
    p = madd::<F>(p, r, 0.5);
    let er = madd::<F>(p, r * r, r) + 1.0;
    // 2^n from the bits of n + 127 + 2^23, whose low mantissa bits hold n + 127 (1..=254): shifted into
    // the exponent field. (An `as i32` cast would be scalarised for its saturation rules.)
    let scale = f32::from_bits((n + 8_388_735.0).to_bits() << 23);
    if x < -87.0 { 0.0 } else { er * scale }
}

#[inline(always)]
fn sigmoid<const F: bool>(x: f32) -> f32 {
    1.0 / (1.0 + exp::<F>(-x))
}

/// `tanh(x) = 2 sigmoid(2x) - 1`: within 1e-6 of libm's `tanhf`, which goes through the slow `expm1f`.
#[inline(always)]
fn tanh<const F: bool>(x: f32) -> f32 {
    2.0 * sigmoid::<F>(2.0 * x) - 1.0
}

#[inline(always)]
fn lane_sum(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut acc = [0f32; L];
    let chunks = x.chunks_exact(L);
    let tail = chunks.remainder();
    for c in chunks {
        for (a, v) in acc.iter_mut().zip(c) {
            *a += f(*v);
        }
    }
    acc.iter().sum::<f32>() + tail.iter().map(|v| f(*v)).sum::<f32>()
}

#[inline(always)]
fn softmax_body<const F: bool>(x: &mut [f32], rows: usize, cols: usize, stride: usize) {
    for r in 0..rows {
        let row = &mut x[r * stride..][..cols];
        let mut mx = [f32::NEG_INFINITY; L];
        let mut chunks = row.chunks_exact_mut(L);
        for c in chunks.by_ref() {
            for (m, v) in mx.iter_mut().zip(c.iter()) {
                *m = m.max(*v);
            }
        }
        let tail = chunks.into_remainder();
        // The ragged end goes through the same lanes, padded with -inf (whose exp is 0).
        let mut last = [f32::NEG_INFINITY; L];
        last[..tail.len()].copy_from_slice(tail);
        for (m, v) in mx.iter_mut().zip(&last) {
            *m = m.max(*v);
        }
        let max = mx.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let mut sum = [0f32; L];
        let mut chunks = row.chunks_exact_mut(L);
        for c in chunks.by_ref() {
            for (s, v) in sum.iter_mut().zip(c.iter_mut()) {
                *v = exp::<F>(*v - max);
                *s += *v;
            }
        }
        for (s, v) in sum.iter_mut().zip(last.iter_mut()) {
            *v = exp::<F>(*v - max);
            *s += *v;
        }
        let tail = chunks.into_remainder();
        let n = tail.len();
        tail.copy_from_slice(&last[..n]);
        let inv = 1.0 / sum.iter().sum::<f32>();
        row.iter_mut().for_each(|v| *v *= inv);
    }
}

multiversion! {
    fn softmax_rows_generic(x: &mut [f32], rows: usize, cols: usize, stride: usize) => softmax_body
}

/// Softmax of `rows` rows of `cols` values (`stride` apart), in place.
pub fn softmax_rows(isa: Isa, x: &mut [f32], rows: usize, cols: usize, stride: usize) {
    #[cfg(target_arch = "x86_64")]
    if isa.clamp() == Isa::Avx2 {
        // SAFETY: `clamp` returned AVX2, so the CPU has AVX2 and FMA; the bounds are checked inside.
        return unsafe { super::avx2::softmax_rows(x, rows, cols, stride) };
    }
    softmax_rows_generic(isa, x, rows, cols, stride)
}

/// Mean and `1 / sqrt(var + eps)` of one row.
#[inline(always)]
fn moments(row: &[f32], eps: f32) -> (f32, f32) {
    let d = row.len() as f32;
    let mean = lane_sum(row, |v| v) / d;
    let var = lane_sum(row, |v| (v - mean) * (v - mean)) / d;
    (mean, 1.0 / (var + eps).sqrt())
}

#[inline(always)]
fn layer_norm_body<const F: bool>(x: &mut [f32], w: &[f32], b: &[f32], eps: f32) {
    for row in x.chunks_exact_mut(w.len()) {
        let (mean, inv) = moments(row, eps);
        for ((v, w), b) in row.iter_mut().zip(w).zip(b) {
            *v = (*v - mean) * inv * w + b;
        }
    }
}

multiversion! {
    fn layer_norm_generic(x: &mut [f32], w: &[f32], b: &[f32], eps: f32) => layer_norm_body
}

/// LayerNorm over each row of `x` (rows of `w.len()` values), in place.
pub fn layer_norm(isa: Isa, x: &mut [f32], w: &[f32], b: &[f32], eps: f32) {
    #[cfg(target_arch = "x86_64")]
    if isa.clamp() == Isa::Avx2 && !w.is_empty() {
        let rows = x.len() / w.len();
        let p = x.as_mut_ptr();
        // SAFETY: AVX2 and FMA as above; `rows * w.len()` values of `x`, read and written in place.
        return unsafe { super::avx2::layer_norm(p, p, rows, w, b, eps) };
    }
    layer_norm_generic(isa, x, w, b, eps)
}

#[inline(always)]
fn layer_norm_into_body<const F: bool>(src: &[f32], dst: &mut [f32], w: &[f32], b: &[f32], eps: f32) {
    for (row, out) in src.chunks_exact(w.len()).zip(dst.chunks_exact_mut(w.len())) {
        let (mean, inv) = moments(row, eps);
        for (((o, v), w), b) in out.iter_mut().zip(row).zip(w).zip(b) {
            *o = (*v - mean) * inv * w + b;
        }
    }
}

multiversion! {
    fn layer_norm_into_generic(src: &[f32], dst: &mut [f32], w: &[f32], b: &[f32], eps: f32) => layer_norm_into_body
}

/// LayerNorm of each row of `src` into `dst` (rows of `w.len()` values; as many rows as both hold).
pub fn layer_norm_into(isa: Isa, src: &[f32], dst: &mut [f32], w: &[f32], b: &[f32], eps: f32) {
    #[cfg(target_arch = "x86_64")]
    if isa.clamp() == Isa::Avx2 && !w.is_empty() {
        let rows = (src.len() / w.len()).min(dst.len() / w.len());
        // SAFETY: AVX2 and FMA as above; `rows * w.len()` values of each slice.
        return unsafe { super::avx2::layer_norm(src.as_ptr(), dst.as_mut_ptr(), rows, w, b, eps) };
    }
    layer_norm_into_generic(isa, src, dst, w, b, eps)
}

#[inline(always)]
fn lstm_cell_body<const F: bool>(gates: &[f32], c: &mut [f32], h: &mut [f32]) {
    let hd = c.len();
    let (gi, rest) = gates.split_at(hd);
    let (gf, rest) = rest.split_at(hd);
    let (gg, go) = rest.split_at(hd);
    let go = &go[..hd];
    let h = &mut h[..hd];
    for (((((c, h), i), f), g), o) in c.iter_mut().zip(h).zip(gi).zip(gf).zip(gg).zip(go) {
        let (i, f, g, o) = (
            sigmoid::<F>(*i),
            sigmoid::<F>(*f),
            tanh::<F>(*g),
            sigmoid::<F>(*o),
        );
        *c = f * *c + i * g;
        *h = o * tanh::<F>(*c);
    }
}

multiversion! {
    /// One LSTM step after the gate pre-activations `gates` (i, f, g, o blocks of `c.len()` values, as
    /// PyTorch orders them): updates the cell state `c` and writes the hidden state `h`.
    pub fn lstm_cell(gates: &[f32], c: &mut [f32], h: &mut [f32]) => lstm_cell_body
}

/// Rows of `x` (of `out.len()` values) summed into `out`.
pub fn add_rows(x: &[f32], out: &mut [f32]) {
    out.fill(0.0);
    for row in x.chunks_exact(out.len()) {
        out.iter_mut().zip(row).for_each(|(p, v)| *p += v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_and_tanh_match_libm() {
        for i in -2000..=2000 {
            let x = i as f32 / 20.0;
            for f in [exp::<true>(x), exp::<false>(x)] {
                // Above 88 it saturates at e^88 (finite) by design.
                let want = x.min(88.0).exp();
                assert!(
                    (f - want).abs() <= 4e-7 * want.max(1e-30),
                    "exp({x}) {f} vs {want}"
                );
            }
            assert!((tanh::<true>(x) - x.tanh()).abs() < 1e-6, "tanh({x})");
            assert!((sigmoid::<false>(x) - 1.0 / (1.0 + (-x).exp())).abs() < 1e-6);
        }
        assert_eq!(exp::<true>(f32::NEG_INFINITY), 0.0);
    }
}
