//! Per-feature standardisation (zero mean, unit variance) as in the paper, fitted on training frames
//! only and ignoring missing parts.

use serde::{Deserialize, Serialize};

use super::frame::Frame;
use super::layout::Layout;

/// Smallest standard deviation used, so that constant features do not blow up.
const MIN_STD: f32 = 1e-6;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NormaliseError {
    #[error(
        "normalisation statistics have {mean} means and {std} deviations; both must equal the frame length {expected}"
    )]
    Shape {
        mean: usize,
        std: usize,
        expected: usize,
    },
    #[error("normalisation statistic {index} is not finite or not positive (std {std})")]
    BadStd { index: usize, std: f32 },
    #[error("no frame with {0} present to fit normalisation on")]
    NoData(&'static str),
}

/// Per-feature mean and standard deviation for one layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normaliser {
    pub layout: Layout,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Normaliser {
    /// Mean 0, deviation 1: the identity.
    pub fn identity(layout: Layout) -> Normaliser {
        Normaliser {
            layout,
            mean: vec![0.0; layout.len()],
            std: vec![1.0; layout.len()],
        }
    }

    /// Fit on frames, counting each feature only over frames where its part is present.
    /// A part never seen present keeps mean 0 and deviation 1.
    pub fn fit<'a>(
        layout: Layout,
        frames: impl IntoIterator<Item = &'a Frame>,
    ) -> Result<Normaliser, NormaliseError> {
        let n = layout.len();
        let (mut sum, mut sq, mut count) = (vec![0f64; n], vec![0f64; n], vec![0u64; n]);
        for f in frames {
            for &part in layout.parts() {
                if !f.is_present(part) {
                    continue;
                }
                let range = layout.range(part).expect("layout part");
                for i in range {
                    let v = f.values()[i] as f64;
                    sum[i] += v;
                    sq[i] += v * v;
                    count[i] += 1;
                }
            }
        }
        if count.iter().all(|c| *c == 0) {
            return Err(NormaliseError::NoData("any part"));
        }
        let mut mean = vec![0f32; n];
        let mut std = vec![1f32; n];
        for i in 0..n {
            if count[i] == 0 {
                continue;
            }
            let m = sum[i] / count[i] as f64;
            let var = (sq[i] / count[i] as f64 - m * m).max(0.0);
            mean[i] = m as f32;
            std[i] = (var.sqrt() as f32).max(MIN_STD);
        }
        Ok(Normaliser { layout, mean, std })
    }

    /// Check shapes and values (after deserialising from a bundle, say).
    pub fn validate(&self) -> Result<(), NormaliseError> {
        let expected = self.layout.len();
        if self.mean.len() != expected || self.std.len() != expected {
            return Err(NormaliseError::Shape {
                mean: self.mean.len(),
                std: self.std.len(),
                expected,
            });
        }
        for (index, &std) in self.std.iter().enumerate() {
            if !(std.is_finite() && std > 0.0 && self.mean[index].is_finite()) {
                return Err(NormaliseError::BadStd { index, std });
            }
        }
        Ok(())
    }

    /// Write the normalised frame into `out` (length = layout length). Missing parts become 0, which is
    /// the training mean: they carry no evidence, and the frame's presence flags still say they are missing.
    pub fn apply_into(&self, frame: &Frame, out: &mut [f32]) {
        let values = frame.values();
        debug_assert_eq!(out.len(), values.len());
        out.fill(0.0);
        for &part in self.layout.parts() {
            if !frame.is_present(part) {
                continue;
            }
            for i in self.layout.range(part).expect("layout part") {
                out[i] = (values[i] - self.mean[i]) / self.std[i];
            }
        }
    }

    /// The normalised values of a frame.
    pub fn apply(&self, frame: &Frame) -> Vec<f32> {
        let mut out = vec![0.0; self.layout.len()];
        self.apply_into(frame, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::Part;

    #[test]
    fn fit_ignores_missing_parts() {
        let mut a = Frame::empty(Layout::Hands);
        a.set_part(Part::LeftHand, &[1.0; 63]);
        let mut b = Frame::empty(Layout::Hands);
        b.set_part(Part::LeftHand, &[3.0; 63]);
        b.set_part(Part::RightHand, &[5.0; 63]);
        let n = Normaliser::fit(Layout::Hands, [&a, &b]).unwrap();
        assert!((n.mean[0] - 2.0).abs() < 1e-6 && (n.std[0] - 1.0).abs() < 1e-6);
        // The right hand was seen once: mean 5, the deviation floor.
        assert!((n.mean[70] - 5.0).abs() < 1e-6);
        n.validate().unwrap();
        let out = n.apply(&a);
        assert!((out[0] + 1.0).abs() < 1e-6);
        assert!(out[63..].iter().all(|v| *v == 0.0), "missing part stays at zero");
    }

    #[test]
    fn validate_rejects_bad_stats() {
        let mut n = Normaliser::identity(Layout::Hands);
        n.std[3] = 0.0;
        assert!(matches!(
            n.validate(),
            Err(NormaliseError::BadStd { index: 3, .. })
        ));
        n.std.pop();
        assert!(matches!(n.validate(), Err(NormaliseError::Shape { .. })));
    }
}
