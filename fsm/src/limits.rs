//! Output shaping: every wrench the mission issues passes through saturation, the speed cap and the rate
//! limit, whatever state produced it.

use crate::command::{Command, Wrench};
use crate::config::LimitsConfig;

/// Saturates and rate-limits wrench commands.
///
/// The rate limit only slows growth away from zero. Shrinking towards zero (and crossing it, which goes
/// through zero first) is immediate: stopping must never wait on a ramp.
#[derive(Debug, Clone)]
pub struct Shaper {
    max: Wrench,
    rate: Wrench,
    last: Wrench,
}

impl Shaper {
    pub fn new(cfg: &LimitsConfig) -> Shaper {
        let max = cfg.max.to_wrench().map(|m| m.min(cfg.speed_cap));
        Shaper {
            max,
            rate: cfg.rate.to_wrench(),
            last: Wrench::zeros(),
        }
    }

    /// The per-axis magnitude limit (the smaller of `limits.max.<axis>` and `limits.speed_cap`).
    pub fn max(&self) -> &Wrench {
        &self.max
    }

    /// Shape a raw command; `dt` is the time since the previous shaping (0 between ticks, so a non-tick
    /// event can reduce thrust at once but never increase it).
    pub fn shape(&mut self, raw: Command, dt: f64) -> Command {
        let target = match raw {
            Command::Neutral | Command::Hold => {
                self.last = Wrench::zeros();
                return raw;
            }
            Command::Wrench { .. } => raw.wrench(),
        };
        let dt = if dt.is_finite() { dt.max(0.0) } else { 0.0 };
        let mut out = Wrench::zeros();
        for i in 0..6 {
            // A non-finite request is no request at all.
            let want = if target[i].is_finite() {
                target[i].clamp(-self.max[i], self.max[i])
            } else {
                0.0
            };
            let prev = self.last[i];
            out[i] = if prev * want < 0.0 {
                0.0
            } else if want.abs() <= prev.abs() {
                want
            } else {
                let step = self.rate[i] * dt;
                if (want - prev).abs() <= step {
                    want
                } else {
                    prev + step * want.signum()
                }
            };
        }
        self.last = out;
        Command::from_wrench(&out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn w(v: [f64; 6]) -> Command {
        Command::Wrench { wrench: v }
    }

    #[test]
    fn saturates_to_the_speed_cap() {
        let mut s = Shaper::new(&LimitsConfig::default());
        let mut out = Wrench::zeros();
        for _ in 0..100 {
            out = s.shape(w([1.0, -1.0, 1.0, 1.0, 1.0, -1.0]), 0.1).wrench();
        }
        assert_eq!(out.as_slice(), &[0.5, -0.5, 0.5, 0.0, 0.0, -0.5]);
    }

    #[test]
    fn ramps_up_but_drops_at_once() {
        let mut s = Shaper::new(&LimitsConfig::default());
        let a = s.shape(w([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.1).wrench();
        assert!((a[0] - 0.05).abs() < 1e-12, "{a}");
        // Between ticks (dt 0) nothing grows.
        let b = s.shape(w([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.0).wrench();
        assert_eq!(b[0], a[0]);
        let c = s.shape(w([0.0; 6]), 0.0).wrench();
        assert_eq!(c[0], 0.0);
        // Reversal goes through zero first.
        s.shape(w([0.3, 0.0, 0.0, 0.0, 0.0, 0.0]), 10.0);
        let d = s.shape(w([-0.3, 0.0, 0.0, 0.0, 0.0, 0.0]), 10.0).wrench();
        assert_eq!(d[0], 0.0);
    }

    #[test]
    fn non_finite_requests_are_zero() {
        let mut s = Shaper::new(&LimitsConfig::default());
        let out = s
            .shape(w([f64::NAN, f64::INFINITY, 0.0, 0.0, 0.0, 0.0]), 1.0)
            .wrench();
        assert_eq!(out, Wrench::zeros());
    }
}
