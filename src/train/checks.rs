//! Is the data enough to train on? Refusals for data no model can be selected on, warnings for data
//! that trains a model whose figures will not say much.

use std::collections::{BTreeMap, BTreeSet};

use super::TrainError;
use crate::gesture::Gesture;
use crate::sdg11::Clip;

/// Fewest clips of a class `train` accepts: one for the held-out test side, one for validation and a
/// few to learn from.
pub const MIN_CLIPS_PER_CLASS: usize = 5;

/// Below this many clips of a class, training warns (the paper has 60 per class).
pub const FEW_CLIPS_PER_CLASS: usize = 20;

/// Refuse data with a class of fewer than [`MIN_CLIPS_PER_CLASS`] clips (naming every such class and
/// its count); otherwise the warnings a user should read before trusting the model: few clips per
/// class, one diver, no manifest.
pub fn check(clips: &[Clip]) -> Result<Vec<String>, TrainError> {
    let mut per_class: BTreeMap<usize, usize> = Gesture::SDG11.iter().map(|g| (g.index(), 0)).collect();
    for c in clips {
        *per_class.entry(c.label.index()).or_insert(0) += 1;
    }
    let count = |g: Gesture| per_class.get(&g.index()).copied().unwrap_or(0);
    let named = |pred: &dyn Fn(usize) -> bool| -> Vec<String> {
        Gesture::SDG11
            .iter()
            .filter(|g| pred(count(**g)))
            .map(|g| format!("{} {}", g.name(), count(*g)))
            .collect()
    };
    let short = named(&|n| n < MIN_CLIPS_PER_CLASS);
    if !short.is_empty() {
        return Err(TrainError::TooFewClips {
            classes: short.join(", "),
            min: MIN_CLIPS_PER_CLASS,
        });
    }
    let mut warnings = Vec::new();
    let few = named(&|n| n < FEW_CLIPS_PER_CLASS);
    if !few.is_empty() {
        warnings.push(format!(
            "few clips per class ({}; fewer than {FEW_CLIPS_PER_CLASS}): the models may not generalise and the \
             validation and test figures move by several points per clip",
            few.join(", ")
        ));
    }
    let groups: BTreeSet<&str> = clips.iter().filter_map(|c| c.group.as_deref()).collect();
    if clips.iter().all(|c| c.group.is_none()) {
        warnings.push(
            "no manifest.csv: the data does not say who the divers are, so validation cannot be grouped by diver \
             and its figures describe the divers trained on"
                .into(),
        );
    } else if groups.len() == 1 {
        warnings.push(format!(
            "every clip is from one diver ({}): the models will not learn how other divers sign, and no \
             figure here says how they will do on another diver",
            groups.iter().next().copied().unwrap_or_default()
        ));
    }
    Ok(warnings)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::{Frame, Layout};

    fn clips(per_class: &[(Gesture, usize)], group: impl Fn(usize) -> Option<String>) -> Vec<Clip> {
        per_class
            .iter()
            .flat_map(|&(g, n)| (0..n).map(move |i| (g, i)))
            .map(|(g, i)| Clip {
                label: g,
                frames: vec![Frame::empty(Layout::Hands)],
                path: format!("{}/{i}", g.name()),
                group: group(i),
            })
            .collect()
    }

    fn all(n: usize) -> Vec<(Gesture, usize)> {
        Gesture::SDG11.iter().map(|g| (*g, n)).collect()
    }

    #[test]
    fn a_class_with_too_few_clips_is_refused_by_name_and_count() {
        let mut counts = all(30);
        counts[8].1 = 3; // LEFT
        counts.retain(|(g, _)| *g != Gesture::You);
        let err = check(&clips(&counts, |i| Some(format!("d{}", i % 4)))).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("LEFT 3") && text.contains("YOU 0"), "{text}");
        assert!(text.contains("at least 5"), "{text}");
        assert!(!text.contains("ASCEND"), "{text}");
        // Five of each is enough.
        assert!(check(&clips(&all(5), |i| Some(format!("d{}", i % 4)))).is_ok());
    }

    #[test]
    fn small_single_diver_or_unlabelled_data_warns() {
        let grouped = |i: usize| Some(format!("d{}", i % 8));
        assert!(check(&clips(&all(60), grouped)).unwrap().is_empty());
        let w = check(&clips(&all(12), grouped)).unwrap();
        assert!(
            w.len() == 1 && w[0].contains("ASCEND 12") && w[0].contains("fewer than 20"),
            "{w:?}"
        );
        let w = check(&clips(&all(60), |_| Some("alice".into()))).unwrap();
        assert!(w.len() == 1 && w[0].contains("one diver (alice)"), "{w:?}");
        let w = check(&clips(&all(60), |_| None)).unwrap();
        assert!(w.len() == 1 && w[0].starts_with("no manifest.csv"), "{w:?}");
    }
}
