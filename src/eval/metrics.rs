//! Classification metrics with scikit-learn's semantics.
//!
//! Every figure here equals what `sklearn.metrics` returns for the same `y_true` / `y_pred` with default
//! labels (the sorted union of the labels that occur in either) and `zero_division=0`: a class that is
//! never predicted has precision 0, a class that never occurs has recall 0, and macro / weighted averages
//! run over the occurring labels only. `tests/library/eval_metrics.rs` checks this against numbers computed
//! once by scikit-learn (`scripts/make_metrics_fixture.py`).

use serde::{Deserialize, Serialize};

use crate::gesture::{Gesture, Kind};

/// A confusion matrix over [`Gesture::ALL`]: rows are true classes, columns predicted classes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Confusion {
    counts: Vec<Vec<u64>>,
}

/// Precision, recall, F1 and support of one class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClassScores {
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    pub support: u64,
}

impl Default for Confusion {
    fn default() -> Self {
        Confusion::new()
    }
}

impl Confusion {
    pub fn new() -> Confusion {
        Confusion {
            counts: vec![vec![0; Gesture::COUNT]; Gesture::COUNT],
        }
    }

    /// Count each `(true, predicted)` pair.
    pub fn from_pairs(pairs: impl IntoIterator<Item = (Gesture, Gesture)>) -> Confusion {
        let mut c = Confusion::new();
        for (t, p) in pairs {
            c.add(t, p);
        }
        c
    }

    pub fn add(&mut self, truth: Gesture, predicted: Gesture) {
        self.counts[truth.index()][predicted.index()] += 1;
    }

    /// Add every count of `other` (pooling runs or folds).
    pub fn merge(&mut self, other: &Confusion) {
        for (row, orow) in self.counts.iter_mut().zip(&other.counts) {
            for (c, o) in row.iter_mut().zip(orow) {
                *c += o;
            }
        }
    }

    pub fn count(&self, truth: Gesture, predicted: Gesture) -> u64 {
        self.counts[truth.index()][predicted.index()]
    }

    /// Rows (true class) by columns (predicted class), in [`Gesture::ALL`] order.
    pub fn rows(&self) -> &[Vec<u64>] {
        &self.counts
    }

    pub fn total(&self) -> u64 {
        self.counts.iter().flatten().sum()
    }

    /// Clips whose true class is `g`.
    pub fn support(&self, g: Gesture) -> u64 {
        self.counts[g.index()].iter().sum()
    }

    /// Clips predicted as `g`.
    pub fn predicted(&self, g: Gesture) -> u64 {
        self.counts.iter().map(|row| row[g.index()]).sum()
    }

    /// The labels scikit-learn would use by default: those occurring as truth or prediction, in class order.
    pub fn labels(&self) -> Vec<Gesture> {
        Gesture::ALL
            .into_iter()
            .filter(|g| self.support(*g) > 0 || self.predicted(*g) > 0)
            .collect()
    }

    /// Share of clips on the diagonal; 0 for an empty matrix.
    pub fn accuracy(&self) -> f64 {
        let total = self.total();
        let correct: u64 = (0..Gesture::COUNT).map(|i| self.counts[i][i]).sum();
        ratio(correct, total)
    }

    /// Scores of one class, `zero_division=0`.
    pub fn class_scores(&self, g: Gesture) -> ClassScores {
        let i = g.index();
        let tp = self.counts[i][i];
        let support = self.support(g);
        let predicted = self.predicted(g);
        let precision = ratio(tp, predicted);
        let recall = ratio(tp, support);
        // scikit-learn computes F1 as 2tp / (2tp + fp + fn), which is 0 (not NaN) when tp = 0.
        let f1 = ratio(2 * tp, predicted + support);
        ClassScores {
            precision,
            recall,
            f1,
            support,
        }
    }

    /// Unweighted mean of per-class F1 over [`Confusion::labels`].
    pub fn macro_f1(&self) -> f64 {
        let labels = self.labels();
        if labels.is_empty() {
            return 0.0;
        }
        labels.iter().map(|g| self.class_scores(*g).f1).sum::<f64>() / labels.len() as f64
    }

    /// Support-weighted mean of per-class F1 (the paper's Table III metric).
    pub fn weighted_f1(&self) -> f64 {
        let total: u64 = self.total();
        if total == 0 {
            return 0.0;
        }
        Gesture::ALL
            .iter()
            .map(|g| self.class_scores(*g).f1 * self.support(*g) as f64)
            .sum::<f64>()
            / total as f64
    }

    /// Accuracy over the clips whose true class has the given kind (static or dynamic).
    pub fn group_accuracy(&self, kind: Kind) -> f64 {
        let (mut correct, mut total) = (0, 0);
        for g in Gesture::SDG11.iter().filter(|g| g.default_kind() == kind) {
            correct += self.counts[g.index()][g.index()];
            total += self.support(*g);
        }
        ratio(correct, total)
    }

    /// Macro F1 restricted to one group: mean F1 of the group's classes that occur as truth.
    pub fn group_macro_f1(&self, kind: Kind) -> f64 {
        let scores: Vec<f64> = Gesture::SDG11
            .iter()
            .filter(|g| g.default_kind() == kind && self.support(**g) > 0)
            .map(|g| self.class_scores(*g).f1)
            .collect();
        if scores.is_empty() {
            0.0
        } else {
            scores.iter().sum::<f64>() / scores.len() as f64
        }
    }
}

fn ratio(num: u64, den: u64) -> f64 {
    if den == 0 { 0.0 } else { num as f64 / den as f64 }
}

/// Accuracy of paired labels.
pub fn accuracy(truth: &[Gesture], predicted: &[Gesture]) -> f64 {
    pairs(truth, predicted).accuracy()
}

/// Macro F1 of paired labels (scikit-learn `f1_score(average="macro")`).
pub fn macro_f1(truth: &[Gesture], predicted: &[Gesture]) -> f64 {
    pairs(truth, predicted).macro_f1()
}

/// Weighted F1 of paired labels (scikit-learn `f1_score(average="weighted")`).
pub fn weighted_f1(truth: &[Gesture], predicted: &[Gesture]) -> f64 {
    pairs(truth, predicted).weighted_f1()
}

/// Per-class scores over the occurring labels (scikit-learn `precision_recall_fscore_support`).
pub fn per_class(truth: &[Gesture], predicted: &[Gesture]) -> Vec<(Gesture, ClassScores)> {
    let c = pairs(truth, predicted);
    c.labels().into_iter().map(|g| (g, c.class_scores(g))).collect()
}

fn pairs(truth: &[Gesture], predicted: &[Gesture]) -> Confusion {
    assert_eq!(
        truth.len(),
        predicted.len(),
        "truth and prediction lists must pair up"
    );
    Confusion::from_pairs(truth.iter().copied().zip(predicted.iter().copied()))
}

/// Mean and standard deviation of a figure over runs.
///
/// The standard deviation is the sample one (n - 1 in the denominator, numpy `ddof=1`), 0 for one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    pub mean: f64,
    pub std: f64,
}

impl MeanStd {
    pub fn of(values: &[f64]) -> MeanStd {
        if values.is_empty() {
            return MeanStd { mean: 0.0, std: 0.0 };
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = if values.len() < 2 {
            0.0
        } else {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        };
        MeanStd { mean, std }
    }
}

/// Index of the largest value (first on ties); `None` for an empty or all-NaN slice.
pub fn argmax(values: &[f32]) -> Option<usize> {
    let mut best: Option<(usize, f32)> = None;
    for (i, &v) in values.iter().enumerate() {
        if v.is_nan() {
            continue;
        }
        if best.is_none_or(|(_, b)| v > b) {
            best = Some((i, v));
        }
    }
    best.map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use Gesture::*;

    #[test]
    fn never_predicted_class_has_zero_precision() {
        let t = [Ascend, Ascend, Stop, Stop];
        let p = [Ascend, Stop, Stop, Stop];
        let c = Confusion::from_pairs(t.into_iter().zip(p));
        assert_eq!(c.labels(), vec![Ascend, Stop]);
        let a = c.class_scores(Ascend);
        assert_eq!((a.precision, a.recall), (1.0, 0.5));
        let s = c.class_scores(Stop);
        assert!((s.precision - 2.0 / 3.0).abs() < 1e-12 && s.recall == 1.0);
        assert_eq!(c.class_scores(Me).precision, 0.0);
        assert_eq!(c.accuracy(), 0.75);
    }

    #[test]
    fn predicted_only_label_counts_in_macro_average() {
        // NONE never occurs as truth but is predicted: it joins the labels with F1 0, like scikit-learn.
        let c = Confusion::from_pairs([(Ascend, Ascend), (Stop, None)]);
        assert_eq!(c.labels(), vec![Ascend, Stop, None]);
        assert!((c.macro_f1() - 1.0 / 3.0).abs() < 1e-12);
        assert!((c.weighted_f1() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn mean_std_is_sample_std() {
        let m = MeanStd::of(&[1.0, 2.0, 3.0]);
        assert_eq!(m.mean, 2.0);
        assert!((m.std - 1.0).abs() < 1e-12);
        assert_eq!(MeanStd::of(&[0.7]).std, 0.0);
    }

    #[test]
    fn argmax_skips_nan() {
        assert_eq!(argmax(&[f32::NAN, 0.2, 0.5, 0.5]), Some(2));
        assert_eq!(argmax(&[]), Option::None);
    }
}
