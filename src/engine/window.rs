//! Fixed-capacity rings the engine keeps between frames: the normalised frames of the ST-TR window and
//! the MLP's per-frame logits. Allocated once; pushing never allocates.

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

/// The MLP's most recent per-frame logits; `None` entries are frames without a usable hand.
#[derive(Debug, Clone)]
pub struct LogitRing {
    classes: usize,
    cap: usize,
    data: Vec<f32>,
    usable: Vec<bool>,
    head: usize,
    filled: usize,
}

impl LogitRing {
    pub fn new(cap: usize, classes: usize) -> LogitRing {
        LogitRing {
            classes,
            cap,
            data: vec![0.0; cap * classes],
            usable: vec![false; cap],
            head: 0,
            filled: 0,
        }
    }

    pub fn capacity(&self) -> usize {
        self.cap
    }

    pub fn clear(&mut self) {
        self.head = 0;
        self.filled = 0;
    }

    pub fn push(&mut self, logits: Option<&[f32]>) {
        let at = self.head * self.classes;
        match logits {
            Some(l) => {
                self.data[at..at + self.classes].copy_from_slice(l);
                self.usable[self.head] = true;
            }
            None => self.usable[self.head] = false,
        }
        self.head = (self.head + 1) % self.cap;
        self.filled = (self.filled + 1).min(self.cap);
    }

    /// The usable logits among the most recent `span` frames, newest first.
    pub fn recent(&self, span: usize) -> impl Iterator<Item = &[f32]> {
        let n = span.min(self.filled);
        (0..n).filter_map(move |i| {
            let slot = (self.head + self.cap - 1 - i) % self.cap;
            self.usable[slot].then(|| &self.data[slot * self.classes..(slot + 1) * self.classes])
        })
    }

    /// A ring of a new capacity keeping the most recent entries.
    pub fn resized(&self, cap: usize) -> LogitRing {
        let mut out = LogitRing::new(cap, self.classes);
        let n = self.filled.min(cap);
        for i in (0..n).rev() {
            let slot = (self.head + self.cap - 1 - i) % self.cap;
            let l = &self.data[slot * self.classes..(slot + 1) * self.classes];
            out.push(self.usable[slot].then_some(l));
        }
        out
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

    #[test]
    fn logit_ring_keeps_recent_usable_frames() {
        let mut r = LogitRing::new(3, 1);
        for v in [1.0f32, 2.0, 3.0, 4.0] {
            r.push((v != 3.0).then_some(&[v][..]));
        }
        let got: Vec<f32> = r.recent(3).map(|l| l[0]).collect();
        assert_eq!(got, [4.0, 2.0]);
        assert_eq!(r.recent(1).count(), 1);
        let bigger = r.resized(5);
        assert_eq!(bigger.recent(5).map(|l| l[0]).collect::<Vec<_>>(), [4.0, 2.0]);
        assert_eq!(r.resized(1).recent(5).count(), 1);
    }
}
