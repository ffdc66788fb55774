//! The MLP's per-frame logits over the last frames, which the decider pools (`fusion.mlp_span`).
//! Allocated once; pushing never allocates.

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
