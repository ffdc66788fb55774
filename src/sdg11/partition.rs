//! Which clips train, which select the model (validation) and which are held out, and whether that
//! separation follows the divers.
//!
//! A model selected and calibrated on clips of the divers it trained on flatters itself: the figures
//! say how it does on those divers. When the data's manifest says whose each clip is, the held-out and
//! validation sides therefore take whole manifest groups (divers or sessions), so validation measures
//! what a new diver will see. Without a manifest the split is stratified per class and the training
//! summary says that its figures may be optimistic.

use std::collections::BTreeSet;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::gesture::Gesture;
use crate::sdg11::{Clip, Dataset, split};

/// How `train` separates its sides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SplitPolicy {
    /// By manifest group (diver or session) when every clip has one and there are enough groups for
    /// every side; stratified per class otherwise.
    #[default]
    Auto,
    /// Stratified per class whatever the manifest says (how bundles were trained before grouping).
    Stratified,
}

/// How the sides were in fact separated.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Grouping {
    /// Whole manifest groups on each side: `groups` in all, so many on each side.
    ByGroup {
        groups: usize,
        train: usize,
        val: usize,
        test: usize,
    },
    /// Stratified per class, for the reason given.
    Stratified { reason: String },
}

impl Grouping {
    pub fn is_grouped(&self) -> bool {
        matches!(self, Grouping::ByGroup { .. })
    }

    /// One line for the training summary and the bundle.
    pub fn describe(&self) -> String {
        match self {
            Grouping::ByGroup {
                groups,
                train,
                val,
                test,
            } => format!(
                "validation grouped by diver ({groups} divers in manifest.csv: {train} train, {val} validation, \
                 {test} held-out test)"
            ),
            Grouping::Stratified { reason } => {
                format!("validation not grouped: {reason}; figures may be optimistic")
            }
        }
    }
}

/// Clip and recording indices of each side. Validation is carved from the training side only.
#[derive(Debug, Clone, PartialEq)]
pub struct Partition {
    pub train: Vec<usize>,
    pub val: Vec<usize>,
    pub test: Vec<usize>,
    pub rec_train: Vec<usize>,
    pub rec_val: Vec<usize>,
    pub rec_test: Vec<usize>,
    pub grouping: Grouping,
}

/// A held-out test split first (`holdout`, may be 0), then a validation split of what remains
/// (`val_frac`), both by manifest group or both stratified (see [`SplitPolicy`]). Recordings are
/// shuffled and cut in the same proportions.
pub fn partition(ds: &Dataset, holdout: f64, val_frac: f64, seed: u64, policy: SplitPolicy) -> Partition {
    let grouped = match policy {
        SplitPolicy::Stratified => Err("stratified split asked for".to_string()),
        SplitPolicy::Auto => grouped_sides(&ds.clips, holdout, val_frac, seed),
    };
    let (train, val, test, grouping) = match grouped {
        Ok(((train, val, test), grouping)) => (train, val, test, grouping),
        Err(reason) => {
            let (train, val, test) = stratified_sides(&ds.clips, holdout, val_frac, seed);
            (train, val, test, Grouping::Stratified { reason })
        }
    };

    let mut recs: Vec<usize> = (0..ds.recordings.len()).collect();
    recs.shuffle(&mut ChaCha8Rng::seed_from_u64(seed.wrapping_add(2)));
    let n = recs.len();
    let n_test = if holdout > 0.0 && n >= 3 {
        ((n as f64 * holdout).round() as usize).max(1)
    } else {
        0
    };
    let n_val = if n - n_test >= 2 {
        ((n as f64 * val_frac).round() as usize).max(1)
    } else {
        0
    };
    Partition {
        train,
        val,
        test,
        rec_test: recs[..n_test].to_vec(),
        rec_val: recs[n_test..n_test + n_val].to_vec(),
        rec_train: recs[n_test + n_val..].to_vec(),
        grouping,
    }
}

type Sides = (Vec<usize>, Vec<usize>, Vec<usize>);

/// The split `train` always made before grouping: stratified test, then stratified validation.
fn stratified_sides(clips: &[Clip], holdout: f64, val_frac: f64, seed: u64) -> Sides {
    let all: Vec<usize> = (0..clips.len()).collect();
    let (rest, test) = if holdout > 0.0 {
        let s = split::stratified(clips, holdout, seed);
        (s.train, s.test)
    } else {
        (all, Vec::new())
    };
    let rest_clips: Vec<Clip> = rest.iter().map(|&i| clips[i].clone()).collect();
    let inner = split::stratified(&rest_clips, val_frac, seed.wrapping_add(1));
    let train = inner.train.iter().map(|&i| rest[i]).collect();
    let val = inner.test.iter().map(|&i| rest[i]).collect();
    (train, val, test)
}

fn groups_of<'a>(clips: &'a [Clip], idx: &[usize]) -> BTreeSet<&'a str> {
    idx.iter().filter_map(|&i| clips[i].group.as_deref()).collect()
}

/// Both sides by manifest group, or why not.
fn grouped_sides(
    clips: &[Clip],
    holdout: f64,
    val_frac: f64,
    seed: u64,
) -> Result<(Sides, Grouping), String> {
    let ungrouped = clips.iter().filter(|c| c.group.is_none()).count();
    if ungrouped == clips.len() {
        return Err("no manifest.csv (the data does not say whose each clip is)".into());
    }
    if ungrouped > 0 {
        return Err(format!(
            "manifest.csv gives no diver for {ungrouped} of {} clips",
            clips.len()
        ));
    }
    let all: Vec<usize> = (0..clips.len()).collect();
    let groups = groups_of(clips, &all).len();
    let needed = 1 + usize::from(holdout > 0.0) + usize::from(val_frac > 0.0);
    if groups < needed {
        return Err(format!(
            "manifest.csv names {groups} diver(s); grouping train, validation{} needs at least {needed}",
            if holdout > 0.0 { " and held-out test" } else { "" }
        ));
    }
    let (rest, test) = if holdout > 0.0 {
        let s = split::grouped(clips, holdout, seed);
        (s.train, s.test)
    } else {
        (all, Vec::new())
    };
    let (train, val) = if val_frac > 0.0 {
        if groups_of(clips, &rest).len() < 2 {
            return Err("the held-out test side took all divers but one".into());
        }
        let rest_clips: Vec<Clip> = rest.iter().map(|&i| clips[i].clone()).collect();
        let inner = split::grouped(&rest_clips, val_frac, seed.wrapping_add(1));
        (
            inner.train.iter().map(|&i| rest[i]).collect::<Vec<_>>(),
            inner.test.iter().map(|&i| rest[i]).collect::<Vec<_>>(),
        )
    } else {
        (rest, Vec::new())
    };
    // Grouping ignores classes: a diver who never made a sign can leave it without training clips.
    for g in Gesture::SDG11 {
        if clips.iter().any(|c| c.label == g) && !train.iter().any(|&i| clips[i].label == g) {
            return Err(format!(
                "grouping by diver would leave no {} clip to train on",
                g.name()
            ));
        }
    }
    let grouping = Grouping::ByGroup {
        groups,
        train: groups_of(clips, &train).len(),
        val: groups_of(clips, &val).len(),
        test: groups_of(clips, &test).len(),
    };
    Ok(((train, val, test), grouping))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::{Frame, Layout};
    use std::path::PathBuf;

    fn dataset(per_class: usize, divers: usize) -> Dataset {
        let mut clips = Vec::new();
        for g in Gesture::SDG11 {
            for i in 0..per_class {
                clips.push(Clip {
                    label: g,
                    frames: vec![Frame::empty(Layout::Hands)],
                    path: format!("{}/{i}", g.name()),
                    group: (divers > 0).then(|| format!("diver{:02}", i % divers)),
                });
            }
        }
        Dataset {
            root: PathBuf::from("mem"),
            layout: Layout::Hands,
            clips,
            recordings: Vec::new(),
            report: Default::default(),
        }
    }

    fn groups(ds: &Dataset, idx: &[usize]) -> BTreeSet<String> {
        idx.iter().map(|&i| ds.clips[i].group.clone().unwrap()).collect()
    }

    #[test]
    fn a_manifest_keeps_every_diver_on_one_side() {
        let ds = dataset(16, 8);
        for seed in 0..10 {
            let p = partition(&ds, 0.2, 0.15, seed, SplitPolicy::Auto);
            let (tr, va, te) = (groups(&ds, &p.train), groups(&ds, &p.val), groups(&ds, &p.test));
            assert!(
                tr.is_disjoint(&va) && tr.is_disjoint(&te) && va.is_disjoint(&te),
                "seed {seed}"
            );
            assert!(!va.is_empty() && !te.is_empty());
            assert_eq!(tr.len() + va.len() + te.len(), 8);
            assert_eq!(p.train.len() + p.val.len() + p.test.len(), ds.clips.len());
            assert_eq!(
                p.grouping,
                Grouping::ByGroup {
                    groups: 8,
                    train: tr.len(),
                    val: va.len(),
                    test: te.len()
                }
            );
            assert!(
                p.grouping
                    .describe()
                    .starts_with("validation grouped by diver (8 divers")
            );
        }
        // Without a held-out side, validation alone is grouped.
        let p = partition(&ds, 0.0, 0.15, 3, SplitPolicy::Auto);
        assert!(p.test.is_empty() && groups(&ds, &p.train).is_disjoint(&groups(&ds, &p.val)));
    }

    #[test]
    fn without_a_manifest_or_with_too_few_divers_the_split_is_stratified_and_says_so() {
        let plain = dataset(16, 0);
        let p = partition(&plain, 0.2, 0.15, 0, SplitPolicy::Auto);
        // Exactly the split `train` made before grouping existed.
        let (train, val, test) = stratified_sides(&plain.clips, 0.2, 0.15, 0);
        assert_eq!(
            (p.train.clone(), p.val.clone(), p.test.clone()),
            (train, val, test)
        );
        let line = p.grouping.describe();
        assert!(
            line.starts_with("validation not grouped: no manifest")
                && line.ends_with("figures may be optimistic"),
            "{line}"
        );
        let two = dataset(16, 2);
        let p = partition(&two, 0.2, 0.15, 0, SplitPolicy::Auto);
        assert!(!p.grouping.is_grouped());
        assert!(
            p.grouping.describe().contains("names 2 diver(s)"),
            "{}",
            p.grouping.describe()
        );
        // Two divers are enough when there is no held-out side.
        assert!(
            partition(&two, 0.0, 0.15, 0, SplitPolicy::Auto)
                .grouping
                .is_grouped()
        );
        // Asked for, stratified it is, manifest or not.
        let eight = dataset(16, 8);
        let p = partition(&eight, 0.2, 0.15, 0, SplitPolicy::Stratified);
        assert!(!p.grouping.is_grouped());
        assert_eq!(p.train, stratified_sides(&eight.clips, 0.2, 0.15, 0).0);
    }

    #[test]
    fn partly_grouped_data_is_not_grouped() {
        let mut ds = dataset(16, 8);
        ds.clips[3].group = None;
        let p = partition(&ds, 0.2, 0.15, 0, SplitPolicy::Auto);
        assert!(
            p.grouping.describe().contains("no diver for 1 of 176 clips"),
            "{}",
            p.grouping.describe()
        );
    }
}
