//! Temperature scaling (Guo et al. 2017): one scalar per model dividing its logits, fitted by minimising
//! the negative log-likelihood on validation data, so that the two models' probabilities are comparable.

use crate::config::ConfidenceMeasure;

/// Softmax of `logits / t` into `out` (same length), numerically stable. Non-finite logits give a uniform
/// distribution rather than NaN, so one bad output cannot poison the fused score.
pub fn softmax_into(logits: &[f32], t: f32, out: &mut [f32]) {
    debug_assert_eq!(logits.len(), out.len());
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    if !max.is_finite() || logits.iter().any(|v| !v.is_finite()) {
        let u = 1.0 / out.len().max(1) as f32;
        out.fill(u);
        return;
    }
    let mut sum = 0.0;
    for (o, &l) in out.iter_mut().zip(logits) {
        *o = ((l - max) / t).exp();
        sum += *o;
    }
    for o in out.iter_mut() {
        *o /= sum;
    }
}

/// A model's confidence in `p`, in 0..=1.
pub fn confidence(p: &[f32], measure: ConfidenceMeasure) -> f32 {
    match measure {
        ConfidenceMeasure::MaxProb => p.iter().copied().fold(0.0, f32::max),
        ConfidenceMeasure::Entropy => {
            let k = p.len();
            if k < 2 {
                return 1.0;
            }
            let h: f32 = p.iter().filter(|v| **v > 0.0).map(|v| -v * v.ln()).sum();
            (1.0 - h / (k as f32).ln()).clamp(0.0, 1.0)
        }
    }
}

/// Mean negative log-likelihood of `labels` under `softmax(logits / t)`; `logits` is row-major
/// `labels.len() x k`.
pub fn nll(logits: &[f32], k: usize, labels: &[usize], t: f32) -> f64 {
    let mut total = 0.0f64;
    for (row, &y) in logits.chunks_exact(k).zip(labels) {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
        let lse: f64 = row
            .iter()
            .map(|&l| ((l as f64 - max) / t as f64).exp())
            .sum::<f64>()
            .ln();
        total += lse - (row[y] as f64 - max) / t as f64;
    }
    total / labels.len().max(1) as f64
}

/// The temperature in 0.05..=20 minimising [`nll`], by golden-section search on ln t (the NLL is convex
/// in 1/t). Returns 1.0 when there is nothing to fit on.
pub fn fit_temperature(logits: &[f32], k: usize, labels: &[usize]) -> f32 {
    if labels.is_empty() || k == 0 || logits.len() != labels.len() * k || labels.iter().any(|&y| y >= k) {
        return 1.0;
    }
    let f = |u: f64| nll(logits, k, labels, u.exp() as f32);
    let (mut a, mut b) = (0.05f64.ln(), 20f64.ln());
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..60 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    ((a + b) / 2.0).exp() as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softmax_is_a_distribution_and_temperature_flattens() {
        let mut p = [0.0; 3];
        softmax_into(&[2.0, 1.0, 0.0], 1.0, &mut p);
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        let mut q = [0.0; 3];
        softmax_into(&[2.0, 1.0, 0.0], 4.0, &mut q);
        assert!(q[0] < p[0] && q[2] > p[2]);
        softmax_into(&[f32::NAN, 1.0, 0.0], 1.0, &mut q);
        assert_eq!(q, [1.0 / 3.0; 3]);
    }

    #[test]
    fn confidence_measures() {
        assert_eq!(confidence(&[0.25; 4], ConfidenceMeasure::MaxProb), 0.25);
        assert!(confidence(&[0.25; 4], ConfidenceMeasure::Entropy) < 1e-6);
        assert!((confidence(&[1.0, 0.0, 0.0], ConfidenceMeasure::Entropy) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn fitted_temperature_undoes_overconfidence() {
        // Logits that are right 70% of the time but scaled as if always right: the fit must find t > 1,
        // and dividing by it must lower the NLL.
        let (k, n) = (4, 400);
        let mut logits = Vec::new();
        let mut labels = Vec::new();
        for i in 0..n {
            let y = i % k;
            let predicted = if i % 10 < 7 { y } else { (y + 1) % k };
            for c in 0..k {
                logits.push(if c == predicted { 8.0 } else { 0.0 });
            }
            labels.push(y);
        }
        let t = fit_temperature(&logits, k, &labels);
        assert!(t > 2.0, "t = {t}");
        assert!(nll(&logits, k, &labels, t) < nll(&logits, k, &labels, 1.0) - 0.5);
        // Optimum: softmax at t gives 0.7 to the predicted class.
        let mut p = [0.0; 4];
        softmax_into(&logits[..4], t, &mut p);
        assert!((p[0] - 0.7).abs() < 0.01, "{p:?}");
    }
}
