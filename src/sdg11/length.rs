//! Clip length handling (resample, pad, crop) and time interpolation that keeps missing parts missing.

use serde::{Deserialize, Serialize};

use crate::keypoints::Frame;

/// What to do with clips whose length differs from the target (the authors also have 30-frame sets).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LengthPolicy {
    /// Linear interpolation in time to exactly the target length (default).
    #[default]
    Resample,
    /// Shorter clips get empty (all parts missing) frames at the end, as the authors' zero padding;
    /// longer clips keep their first `target_len` frames.
    Pad,
    /// Longer clips keep their first `target_len` frames; shorter clips are a defect.
    Crop,
    /// Keep every clip at its own length.
    Keep,
}

/// The frame at fractional time `t` (in source frames, clamped to the clip).
///
/// A part is present iff it is present in the nearest source frame; its value is interpolated when both
/// neighbours have it and copied from the nearest otherwise, so interpolation never invents a detection.
///
/// # Panics
/// If `frames` is empty.
pub fn sample_at(frames: &[Frame], t: f64) -> Frame {
    assert!(!frames.is_empty(), "sample_at needs at least one frame");
    let last = frames.len() - 1;
    let t = t.clamp(0.0, last as f64);
    let i0 = t.floor() as usize;
    let i1 = (i0 + 1).min(last);
    let w = (t - i0 as f64) as f32;
    if i0 == i1 || w == 0.0 {
        return frames[i0].clone();
    }
    let (a, b) = (&frames[i0], &frames[i1]);
    let nearest = if w < 0.5 { a } else { b };
    let mut out = Frame::empty(a.layout());
    for &part in a.layout().parts() {
        match (a.part(part), b.part(part), nearest.part(part)) {
            (Some(pa), Some(pb), _) => {
                let v: Vec<f32> = pa.iter().zip(pb).map(|(x, y)| x + (y - x) * w).collect();
                out.set_part(part, &v);
            }
            (_, _, Some(pn)) => out.set_part(part, pn),
            _ => {}
        }
    }
    out
}

/// Linear resampling of a clip to `len` frames (first and last frames kept in place).
pub fn resample(frames: &[Frame], len: usize) -> Vec<Frame> {
    if frames.is_empty() || len == 0 {
        return Vec::new();
    }
    if frames.len() == len {
        return frames.to_vec();
    }
    if len == 1 {
        return vec![frames[0].clone()];
    }
    let step = (frames.len() - 1) as f64 / (len - 1) as f64;
    (0..len).map(|i| sample_at(frames, i as f64 * step)).collect()
}

/// Apply a length policy (`target == 0` keeps the clip). `Err(found)` when the policy cannot make the clip
/// `target` long.
pub fn fit_length(frames: Vec<Frame>, target: usize, policy: LengthPolicy) -> Result<Vec<Frame>, usize> {
    let n = frames.len();
    // A target of 0 frames would leave nothing to learn from: it means keep the clip as it is.
    if n == target || policy == LengthPolicy::Keep || n == 0 || target == 0 {
        return Ok(frames);
    }
    match policy {
        LengthPolicy::Resample => Ok(resample(&frames, target)),
        LengthPolicy::Pad | LengthPolicy::Crop if n > target => {
            let mut f = frames;
            f.truncate(target);
            Ok(f)
        }
        LengthPolicy::Pad => {
            let layout = frames[0].layout();
            let mut f = frames;
            f.resize(target, Frame::empty(layout));
            Ok(f)
        }
        LengthPolicy::Crop | LengthPolicy::Keep => Err(n),
    }
}

/// Fill missing frames (`None`) by carrying the previous frame forward; leading gaps take the first
/// frame that exists. Returns the frames and the number filled, or `None` when every frame is missing.
pub fn fill_gaps(slots: Vec<Option<Frame>>) -> Option<(Vec<Frame>, usize)> {
    let first = slots.iter().flatten().next()?.clone();
    let mut filled = 0;
    let mut prev = first;
    let mut out = Vec::with_capacity(slots.len());
    for slot in slots {
        match slot {
            Some(f) => {
                prev = f.clone();
                out.push(f);
            }
            None => {
                filled += 1;
                out.push(prev.clone());
            }
        }
    }
    Some((out, filled))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::{Layout, Part};

    fn frame(pose: f32, right: Option<f32>) -> Frame {
        let mut f = Frame::empty(Layout::Holistic);
        f.set_part(Part::Pose, &[pose; 99]);
        if let Some(r) = right {
            f.set_part(Part::RightHand, &[r; 63]);
        }
        f
    }

    #[test]
    fn interpolation_keeps_missing_parts_missing() {
        let clip = [frame(0.0, Some(1.0)), frame(1.0, None)];
        let near_a = sample_at(&clip, 0.25);
        assert!((near_a.part(Part::Pose).unwrap()[0] - 0.25).abs() < 1e-6);
        assert_eq!(near_a.part(Part::RightHand).unwrap()[0], 1.0);
        let near_b = sample_at(&clip, 0.75);
        assert!(!near_b.is_present(Part::RightHand));
        assert!(!near_b.is_present(Part::LeftHand));
    }

    #[test]
    fn resample_30_to_60_keeps_ends() {
        let clip: Vec<Frame> = (0..30).map(|i| frame(i as f32, Some(0.5))).collect();
        let r = resample(&clip, 60);
        assert_eq!(r.len(), 60);
        assert_eq!(r[0].part(Part::Pose).unwrap()[0], 0.0);
        assert_eq!(r[59].part(Part::Pose).unwrap()[0], 29.0);
        let v: Vec<f32> = r.iter().map(|f| f.part(Part::Pose).unwrap()[0]).collect();
        assert!(v.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn policies() {
        let clip: Vec<Frame> = (0..30).map(|i| frame(i as f32, None)).collect();
        let padded = fit_length(clip.clone(), 60, LengthPolicy::Pad).unwrap();
        assert_eq!(padded.len(), 60);
        assert!(padded[29].is_present(Part::Pose) && padded[30].is_empty());
        assert_eq!(fit_length(clip.clone(), 60, LengthPolicy::Crop), Err(30));
        assert_eq!(
            fit_length(clip.clone(), 20, LengthPolicy::Crop).unwrap(),
            clip[..20].to_vec()
        );
        assert_eq!(
            fit_length(clip.clone(), 60, LengthPolicy::Keep).unwrap().len(),
            30
        );
    }

    #[test]
    fn gaps_carry_forward_and_back() {
        let (a, b) = (frame(1.0, None), frame(2.0, None));
        let (out, n) = fill_gaps(vec![None, Some(a.clone()), None, None, Some(b.clone())]).unwrap();
        assert_eq!(n, 3);
        assert_eq!(out, vec![a.clone(), a.clone(), a.clone(), a, b]);
        assert!(fill_gaps(vec![None, None]).is_none());
    }
}
