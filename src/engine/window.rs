//! The fixed-capacity ring of normalised frames the engine keeps for the ST-TR window (the MLP's logit
//! history is the arbiter's, `arbiter::history`). Allocated once; pushing never allocates.

use crate::keypoints::Coverage;

/// Which parts a window frame had (pose, left hand, right hand).
pub type Presence = [bool; 3];

/// The rolling window of normalised frames, oldest first when copied out.
#[derive(Debug, Clone)]
pub struct FrameRing {
    len: usize,
    features: usize,
    data: Vec<f32>,
    present: Vec<Presence>,
    /// Next slot to write.
    head: usize,
    filled: usize,
}

impl FrameRing {
    pub fn new(len: usize, features: usize) -> FrameRing {
        FrameRing {
            len,
            features,
            data: vec![0.0; len * features],
            present: vec![[false; 3]; len],
            head: 0,
            filled: 0,
        }
    }

    pub fn clear(&mut self) {
        self.head = 0;
        self.filled = 0;
    }

    pub fn filled(&self) -> usize {
        self.filled
    }

    /// The slot the next frame goes into; the caller writes `features` values, then calls `commit`.
    pub fn next_slot(&mut self) -> &mut [f32] {
        let at = self.head * self.features;
        &mut self.data[at..at + self.features]
    }

    pub fn commit(&mut self, present: Presence) {
        self.present[self.head] = present;
        self.head = (self.head + 1) % self.len;
        self.filled = (self.filled + 1).min(self.len);
    }

    /// Copy the window oldest-first into `out` (`len * features`), padding the front with empty frames
    /// (zeros: the normalised value of a missing part) while the window is not yet full.
    pub fn copy_into(&self, out: &mut [f32]) {
        let f = self.features;
        let pad = self.len - self.filled;
        out[..pad * f].fill(0.0);
        let start = (self.head + self.len - self.filled) % self.len;
        // At most two contiguous runs: start..end of buffer, then 0..head.
        let first = (self.len - start).min(self.filled);
        out[pad * f..(pad + first) * f].copy_from_slice(&self.data[start * f..(start + first) * f]);
        let rest = self.filled - first;
        out[(pad + first) * f..(pad + first + rest) * f].copy_from_slice(&self.data[..rest * f]);
    }

    fn presences(&self) -> impl Iterator<Item = &Presence> {
        let start = (self.head + self.len - self.filled) % self.len;
        (0..self.filled).map(move |i| &self.present[(start + i) % self.len])
    }

    /// Per-part detection share over the frames received (not the padding).
    pub fn coverage(&self) -> Coverage {
        let mut c = [0usize; 3];
        for p in self.presences() {
            for k in 0..3 {
                c[k] += p[k] as usize;
            }
        }
        let n = self.filled.max(1) as f64;
        Coverage {
            pose: c[0] as f64 / n,
            left_hand: c[1] as f64 / n,
            right_hand: c[2] as f64 / n,
        }
    }

    /// Frames of the window with any part detected: the real frames, not padding or detection gaps.
    pub fn real_frames(&self) -> usize {
        self.presences().filter(|p| p.iter().any(|x| *x)).count()
    }

    /// Share of the whole window (padding counts as empty) with any part detected.
    pub fn any_share(&self) -> f32 {
        self.real_frames() as f32 / self.len as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_copies_oldest_first_with_padding() {
        let mut r = FrameRing::new(4, 2);
        let mut out = vec![9.0; 8];
        for v in 1..=2 {
            r.next_slot().fill(v as f32);
            r.commit([v == 1, false, false]);
        }
        r.copy_into(&mut out);
        assert_eq!(out, [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 2.0, 2.0]);
        assert_eq!((r.any_share(), r.real_frames()), (0.25, 1));
        for v in 3..=6 {
            r.next_slot().fill(v as f32);
            r.commit([true, false, true]);
        }
        r.copy_into(&mut out);
        assert_eq!(out, [3.0, 3.0, 4.0, 4.0, 5.0, 5.0, 6.0, 6.0]);
        let c = r.coverage();
        assert_eq!((c.pose, c.left_hand, c.right_hand), (1.0, 0.0, 1.0));
    }
}
