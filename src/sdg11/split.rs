//! Train/test splits over clip indices: stratified (the paper's 80/20 protocol), stratified k-fold, and
//! grouped (no diver or recording day on both sides). All seeded and deterministic.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::Clip;
use crate::gesture::Gesture;

/// Indices into the clip list, each side sorted ascending.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Split {
    pub train: Vec<usize>,
    pub test: Vec<usize>,
}

impl Split {
    fn sorted(mut train: Vec<usize>, mut test: Vec<usize>) -> Split {
        train.sort_unstable();
        test.sort_unstable();
        Split { train, test }
    }
}

fn by_class(clips: &[Clip]) -> BTreeMap<Gesture, Vec<usize>> {
    let mut m: BTreeMap<Gesture, Vec<usize>> = BTreeMap::new();
    for (i, c) in clips.iter().enumerate() {
        m.entry(c.label).or_default().push(i);
    }
    m
}

/// How many of `n` go to test: rounded, but a class with two or more clips keeps at least one on each
/// side when `test_frac` is strictly between 0 and 1.
fn test_count(n: usize, test_frac: f64) -> usize {
    let frac = test_frac.clamp(0.0, 1.0);
    let k = (n as f64 * frac).round() as usize;
    if n >= 2 && frac > 0.0 && frac < 1.0 {
        k.clamp(1, n - 1)
    } else {
        k.min(n)
    }
}

/// Stratified split: each class contributes `test_frac` of its clips to test.
pub fn stratified(clips: &[Clip], test_frac: f64, seed: u64) -> Split {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for (_, mut idx) in by_class(clips) {
        idx.shuffle(&mut rng);
        let k = test_count(idx.len(), test_frac);
        test.extend_from_slice(&idx[..k]);
        train.extend_from_slice(&idx[k..]);
    }
    Split::sorted(train, test)
}

/// Stratified k-fold: fold `i` is the test side of split `i`; every clip is tested exactly once.
///
/// # Panics
/// If `k < 2`.
pub fn kfold(clips: &[Clip], k: usize, seed: u64) -> Vec<Split> {
    assert!(k >= 2, "k-fold needs k >= 2, got {k}");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut fold_of = vec![0usize; clips.len()];
    // Classes continue the round-robin where the previous one stopped, so folds stay balanced in size.
    let mut next = 0;
    for (_, mut idx) in by_class(clips) {
        idx.shuffle(&mut rng);
        for i in idx {
            fold_of[i] = next % k;
            next += 1;
        }
    }
    (0..k)
        .map(|f| {
            let (test, train): (Vec<usize>, Vec<usize>) = (0..clips.len()).partition(|i| fold_of[*i] == f);
            Split::sorted(train, test)
        })
        .collect()
}

/// The group a clip belongs to: the manifest's, or the clip itself when it has none (so an ungrouped
/// clip can never leak either).
fn group_of(c: &Clip) -> &str {
    c.group.as_deref().unwrap_or(&c.path)
}

/// Grouped split: whole groups (divers, recording days) go to one side. Groups are shuffled and moved to
/// test until test holds about `test_frac` of the clips; with two or more groups each side gets one.
pub fn grouped(clips: &[Clip], test_frac: f64, seed: u64) -> Split {
    let mut groups: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, c) in clips.iter().enumerate() {
        groups.entry(group_of(c)).or_default().push(i);
    }
    let mut order: Vec<Vec<usize>> = groups.into_values().collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    order.shuffle(&mut rng);
    let target = clips.len() as f64 * test_frac.clamp(0.0, 1.0);
    let (mut train, mut test) = (Vec::new(), Vec::new());
    let n_groups = order.len();
    for (gi, members) in order.into_iter().enumerate() {
        let remaining_groups = n_groups - gi;
        let need_test = test.is_empty() && test_frac > 0.0 && n_groups >= 2;
        let must_train = train.is_empty() && remaining_groups == 1 && test_frac < 1.0 && n_groups >= 2;
        // Take the group when that brings test closer to the target than leaving it.
        let with = (test.len() + members.len()) as f64;
        let closer = (with - target).abs() <= (test.len() as f64 - target).abs();
        if !must_train && (need_test || closer) {
            test.extend(members);
        } else {
            train.extend(members);
        }
    }
    Split::sorted(train, test)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::{Frame, Layout};

    fn clips(per_class: usize, groups: usize) -> Vec<Clip> {
        let mut out = Vec::new();
        for g in Gesture::SDG11 {
            for i in 0..per_class {
                out.push(Clip {
                    label: g,
                    frames: vec![Frame::empty(Layout::Hands)],
                    path: format!("{}/{i}", g.name()),
                    group: (groups > 0).then(|| format!("diver{}", i % groups)),
                });
            }
        }
        out
    }

    #[test]
    fn stratified_is_80_20_per_class_and_seeded() {
        let c = clips(80, 0);
        let s = stratified(&c, 0.2, 42);
        assert_eq!(s.test.len(), 11 * 16);
        assert_eq!(s.train.len(), 11 * 64);
        for g in Gesture::SDG11 {
            assert_eq!(s.test.iter().filter(|i| c[**i].label == g).count(), 16);
        }
        let mut all: Vec<usize> = s.train.iter().chain(&s.test).copied().collect();
        all.sort_unstable();
        assert_eq!(all, (0..c.len()).collect::<Vec<_>>());
        assert_eq!(s, stratified(&c, 0.2, 42));
        assert_ne!(s, stratified(&c, 0.2, 43));
    }

    #[test]
    fn kfold_tests_every_clip_once() {
        let c = clips(10, 0);
        let folds = kfold(&c, 5, 7);
        assert_eq!(folds.len(), 5);
        let mut seen = vec![0; c.len()];
        for f in &folds {
            assert_eq!(f.train.len() + f.test.len(), c.len());
            assert!(f.test.len() == 22, "fold sizes {}", f.test.len());
            for i in &f.test {
                seen[*i] += 1;
            }
            assert!(f.train.iter().all(|i| !f.test.contains(i)));
        }
        assert!(seen.iter().all(|n| *n == 1));
    }

    #[test]
    fn grouped_never_shares_a_group() {
        let c = clips(20, 5);
        for seed in 0..20 {
            let s = grouped(&c, 0.2, seed);
            assert!(!s.test.is_empty() && !s.train.is_empty());
            let test_groups: std::collections::HashSet<_> =
                s.test.iter().map(|i| c[*i].group.clone()).collect();
            assert!(s.train.iter().all(|i| !test_groups.contains(&c[*i].group)));
            assert_eq!(s.train.len() + s.test.len(), c.len());
            // 5 equal groups, 20% -> exactly one group in test.
            assert_eq!(test_groups.len(), 1, "seed {seed}");
        }
        let one = clips(3, 1);
        let s = grouped(&one, 0.2, 1);
        assert_eq!(s.test.len() + s.train.len(), one.len());
    }
}
