//! Late fusion of the two recognisers' calibrated distributions over `Gesture::ALL`.
//!
//! The kind-aware pool (docs/arbiter.md):
//!
//! ```text
//! r_s(c) = a_kind(c)       * conf_s^gamma        r_m(c) = (1 - a_kind(c)) * conf_m^gamma
//! w_s(c) = r_s / (r_s + r_m) * cov_s^beta         w_m(c) = r_m / (r_s + r_m) * cov_m^beta
//! log q(c) = w_s(c) log max(p_s(c), eps) + w_m(c) log max(p_m(c), eps) + const
//! ```
//!
//! With full coverage the weights of each class sum to 1 (a plain log-linear pool); missing keypoints
//! shrink them, which flattens `q` towards uniform, so that weak evidence ends as `None` in the policy.

use crate::config::{ConfidenceMeasure, FusionConfig, FusionMethod};
use crate::gesture::{Gesture, Kind};

use super::calibration::confidence;

const NONE: usize = Gesture::None as usize;

/// Probabilities are floored before the logarithm so that one model's near-zero cannot veto a class the
/// other model is sure of.
pub const PROB_FLOOR: f32 = 1e-3;

/// One step's inputs to the arbiter.
#[derive(Debug, Clone, Copy)]
pub struct Evidence<'a> {
    /// Calibrated ST-TR probabilities over `Gesture::ALL`, or `None` when the ST-TR has not run.
    pub sttr: Option<&'a [f32; Gesture::COUNT]>,
    /// False when the ST-TR has no `None` output (11 classes): its `None` entry is ignored and its
    /// gesture probabilities are read as conditional on "some gesture" (docs/arbiter.md).
    pub sttr_has_none: bool,
    /// Share of the window's frames with any keypoints (0..=1).
    pub sttr_coverage: f32,
    /// The MLP's pooled probabilities, or `None` when too few frames in the span had a hand.
    pub mlp: Option<&'a [f32; Gesture::COUNT]>,
    /// Share of the span's frames with a hand (0..=1).
    pub mlp_coverage: f32,
}

/// The weights given to each model for one class (for the decision's report).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Weights {
    pub sttr: f32,
    pub mlp: f32,
}

/// Fusion with its config and class kinds resolved.
#[derive(Debug, Clone)]
pub struct Fuser {
    method: FusionMethod,
    measure: ConfidenceMeasure,
    prior: [f32; Gesture::COUNT],
    gamma: f32,
    beta: f32,
    weights: [Weights; Gesture::COUNT],
}

impl Fuser {
    pub fn new(cfg: &FusionConfig, kinds: &[Kind; Gesture::COUNT]) -> Fuser {
        let prior = kinds.map(|k| match k {
            Kind::Static => cfg.sttr_weight_static,
            Kind::Dynamic => cfg.sttr_weight_dynamic,
        });
        Fuser {
            method: cfg.method,
            measure: cfg.confidence,
            prior,
            gamma: cfg.confidence_power,
            beta: cfg.coverage_power,
            weights: [Weights::default(); Gesture::COUNT],
        }
    }

    pub fn method(&self) -> FusionMethod {
        self.method
    }

    /// The weights used for class `c` by the last [`Fuser::fuse`].
    pub fn weights(&self, c: usize) -> Weights {
        self.weights[c]
    }

    /// Fuse one step's evidence into `out` (a distribution over `Gesture::ALL`).
    pub fn fuse(&mut self, ev: &Evidence, out: &mut [f32; Gesture::COUNT]) {
        // Put the ST-TR on the 12-class simplex: an 11-class ST-TR says which gesture, the MLP whether any.
        let sttr = ev.sttr.map(|p| {
            let mut s = *p;
            if !ev.sttr_has_none {
                let none = ev.mlp.map_or(0.0, |m| m[NONE]);
                let gestures: f32 = p[..NONE].iter().sum();
                let scale = if gestures > 0.0 {
                    (1.0 - none) / gestures
                } else {
                    0.0
                };
                for v in &mut s[..NONE] {
                    *v *= scale;
                }
                s[NONE] = none;
            }
            s
        });
        let (s, m) = match (&sttr, ev.mlp) {
            (Some(s), Some(m)) => (s, m),
            (Some(s), None) => return self.single(s, ev.sttr_coverage, true, out),
            (None, Some(m)) => return self.single(m, ev.mlp_coverage, false, out),
            (None, None) => {
                self.weights = [Weights::default(); Gesture::COUNT];
                out.fill(1.0 / Gesture::COUNT as f32);
                return;
            }
        };
        match self.method {
            FusionMethod::SttrOnly => self.single(s, 1.0, true, out),
            FusionMethod::MlpOnly => self.single(m, 1.0, false, out),
            FusionMethod::Average => {
                for c in 0..Gesture::COUNT {
                    out[c] = 0.5 * (s[c] + m[c]);
                }
                self.weights = [Weights { sttr: 0.5, mlp: 0.5 }; Gesture::COUNT];
            }
            FusionMethod::MaxConfidence => {
                let (cs, cm) = (confidence(s, self.measure), confidence(m, self.measure));
                if cs >= cm {
                    self.single(s, 1.0, true, out)
                } else {
                    self.single(m, 1.0, false, out)
                }
            }
            FusionMethod::KindAware => {
                let cs = confidence(s, self.measure).powf(self.gamma);
                let cm = confidence(m, self.measure).powf(self.gamma);
                let vs = ev.sttr_coverage.clamp(0.0, 1.0).powf(self.beta);
                let vm = ev.mlp_coverage.clamp(0.0, 1.0).powf(self.beta);
                let mut max = f32::NEG_INFINITY;
                for c in 0..Gesture::COUNT {
                    let (rs, rm) = (self.prior[c] * cs, (1.0 - self.prior[c]) * cm);
                    let total = rs + rm;
                    let (ws, wm) = if total > 0.0 {
                        (rs / total, rm / total)
                    } else {
                        (0.5, 0.5)
                    };
                    let mut w = Weights {
                        sttr: ws * vs,
                        mlp: wm * vm,
                    };
                    if c == NONE && !ev.sttr_has_none {
                        // The ST-TR's None entry is the MLP's; counting it twice would double its say.
                        w = Weights { sttr: 0.0, mlp: vm };
                    }
                    self.weights[c] = w;
                    out[c] = w.sttr * s[c].max(PROB_FLOOR).ln() + w.mlp * m[c].max(PROB_FLOOR).ln();
                    max = max.max(out[c]);
                }
                normalise_logs(out, max);
            }
        }
    }

    /// One model's distribution, tempered by its coverage in the kind-aware method.
    fn single(
        &mut self,
        p: &[f32; Gesture::COUNT],
        coverage: f32,
        is_sttr: bool,
        out: &mut [f32; Gesture::COUNT],
    ) {
        let w = if self.method == FusionMethod::KindAware {
            coverage.clamp(0.0, 1.0).powf(self.beta)
        } else {
            1.0
        };
        self.weights = [if is_sttr {
            Weights { sttr: w, mlp: 0.0 }
        } else {
            Weights { sttr: 0.0, mlp: w }
        }; Gesture::COUNT];
        if w >= 1.0 {
            *out = *p;
            return;
        }
        let mut max = f32::NEG_INFINITY;
        for c in 0..Gesture::COUNT {
            out[c] = w * p[c].max(PROB_FLOOR).ln();
            max = max.max(out[c]);
        }
        normalise_logs(out, max);
    }
}

fn normalise_logs(out: &mut [f32; Gesture::COUNT], max: f32) {
    let mut sum = 0.0;
    for v in out.iter_mut() {
        *v = (*v - max).exp();
        sum += *v;
    }
    for v in out.iter_mut() {
        *v /= sum;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arbiter::top2;
    use crate::config::Config;

    fn peaked(c: Gesture, p: f32) -> [f32; Gesture::COUNT] {
        let mut v = [(1.0 - p) / (Gesture::COUNT - 1) as f32; Gesture::COUNT];
        v[c.index()] = p;
        v
    }

    fn fuser(method: FusionMethod) -> Fuser {
        let mut cfg = Config::default();
        cfg.fusion.method = method;
        // Both experts with a real say and both powers on, whatever the built-in shares: these tests
        // are about the pool's arithmetic.
        cfg.fusion.sttr_weight_static = 0.35;
        cfg.fusion.sttr_weight_dynamic = 0.8;
        cfg.fusion.confidence_power = 1.0;
        cfg.fusion.coverage_power = 1.0;
        Fuser::new(&cfg.fusion, &cfg.resolve().unwrap().kinds)
    }

    fn ev<'a>(s: &'a [f32; Gesture::COUNT], m: &'a [f32; Gesture::COUNT]) -> Evidence<'a> {
        Evidence {
            sttr: Some(s),
            sttr_has_none: true,
            sttr_coverage: 1.0,
            mlp: Some(m),
            mlp_coverage: 1.0,
        }
    }

    #[test]
    fn kind_decides_which_model_wins_a_disagreement() {
        let mut f = fuser(FusionMethod::KindAware);
        let mut out = [0.0; Gesture::COUNT];
        // Equally confident models disagree between a static and a dynamic class.
        let s = peaked(Gesture::Left, 0.7);
        let mut m = peaked(Gesture::Okay, 0.7);
        f.fuse(&ev(&s, &m), &mut out);
        let (best, ..) = top2(&out);
        assert!((out.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        // The ST-TR is trusted on dynamic LEFT, the MLP on static OKAY; with equal confidence the class
        // whose expert is sure wins on its own ground: both scores beat every other class.
        assert!(best == Gesture::Left.index() || best == Gesture::Okay.index());
        let w_left = f.weights(Gesture::Left.index());
        let w_okay = f.weights(Gesture::Okay.index());
        assert!(w_left.sttr > w_left.mlp && w_okay.mlp > w_okay.sttr);
        // A much surer MLP wins the static class.
        m = peaked(Gesture::Okay, 0.95);
        f.fuse(&ev(&s, &m), &mut out);
        assert_eq!(top2(&out).0, Gesture::Okay.index());
    }

    #[test]
    fn agreement_sharpens_and_low_coverage_flattens() {
        let mut f = fuser(FusionMethod::KindAware);
        let s = peaked(Gesture::Stop, 0.6);
        let m = peaked(Gesture::Stop, 0.6);
        let mut out = [0.0; Gesture::COUNT];
        f.fuse(&ev(&s, &m), &mut out);
        let full = out[Gesture::Stop.index()];
        assert!(full >= 0.6 - 1e-4, "{full}");
        let mut e = ev(&s, &m);
        e.sttr_coverage = 0.2;
        e.mlp_coverage = 0.2;
        f.fuse(&e, &mut out);
        assert!(out[Gesture::Stop.index()] < 0.3, "{}", out[Gesture::Stop.index()]);
    }

    #[test]
    fn plain_alternatives() {
        let s = peaked(Gesture::Left, 0.9);
        let m = peaked(Gesture::Okay, 0.6);
        let mut out = [0.0; Gesture::COUNT];
        for (method, want) in [
            (FusionMethod::SttrOnly, Gesture::Left),
            (FusionMethod::MlpOnly, Gesture::Okay),
            (FusionMethod::MaxConfidence, Gesture::Left),
            (FusionMethod::Average, Gesture::Left),
        ] {
            let mut f = fuser(method);
            f.fuse(&ev(&s, &m), &mut out);
            assert_eq!(top2(&out).0, want.index(), "{method:?}");
        }
        let mut f = fuser(FusionMethod::Average);
        f.fuse(&ev(&s, &m), &mut out);
        assert!((out[Gesture::Okay.index()] - (0.6 + 0.1 / 11.0) / 2.0).abs() < 1e-5);
    }

    #[test]
    fn eleven_class_sttr_takes_none_from_the_mlp() {
        let mut f = fuser(FusionMethod::KindAware);
        let mut s = peaked(Gesture::Left, 0.9);
        s[NONE] = 0.0;
        let m = peaked(Gesture::None, 0.9);
        let mut e = ev(&s, &m);
        e.sttr_has_none = false;
        let mut out = [0.0; Gesture::COUNT];
        f.fuse(&e, &mut out);
        assert!(out.iter().all(|v| v.is_finite()));
        assert_eq!(f.weights(NONE).sttr, 0.0);
        // No MLP and no ST-TR: uniform, no evidence.
        e.sttr = None;
        e.mlp = None;
        f.fuse(&e, &mut out);
        assert!(out.iter().all(|v| (*v - 1.0 / 12.0).abs() < 1e-6));
    }
}
