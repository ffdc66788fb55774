//! One-Euro landmark smoothing (as MediaPipe's LandmarksSmoothingCalculator, one_euro_filter).
//!
//! Jitter vs lag: a low `min_cutoff` removes the frame-to-frame jitter of a still hand but, alone, would
//! make moving landmarks lag; `beta` raises the cutoff with speed, so fast gestures follow with little lag
//! while still poses are steady. Values are scaled by the landmark set's size, so the same parameters work
//! for a diver near or far. MediaPipe's pose defaults are min_cutoff 0.05, beta 80, derivative cutoff 1.

/// Filter parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OneEuroParams {
    pub min_cutoff: f32,
    pub beta: f32,
    pub derivate_cutoff: f32,
}

impl OneEuroParams {
    /// MediaPipe Pose's landmark smoothing.
    pub const MEDIAPIPE_POSE: OneEuroParams = OneEuroParams {
        min_cutoff: 0.05,
        beta: 80.0,
        derivate_cutoff: 1.0,
    };
}

#[derive(Debug, Clone, Copy, Default)]
struct LowPass {
    last: Option<f32>,
}

impl LowPass {
    fn apply(&mut self, value: f32, alpha: f32) -> f32 {
        let out = match self.last {
            Some(prev) => alpha * value + (1.0 - alpha) * prev,
            None => value,
        };
        self.last = Some(out);
        out
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct OneEuro {
    x: LowPass,
    dx: LowPass,
    last_raw: Option<f32>,
}

fn alpha(cutoff: f32, dt: f32) -> f32 {
    let tau = 1.0 / (2.0 * std::f32::consts::PI * cutoff);
    1.0 / (1.0 + tau / dt)
}

impl OneEuro {
    fn apply(&mut self, value: f32, dt: f32, value_scale: f32, p: &OneEuroParams) -> f32 {
        let dvalue = match self.last_raw {
            Some(prev) => (value - prev) * value_scale / dt,
            None => 0.0,
        };
        self.last_raw = Some(value);
        let edvalue = self.dx.apply(dvalue, alpha(p.derivate_cutoff, dt));
        let cutoff = p.min_cutoff + p.beta * edvalue.abs();
        self.x.apply(value, alpha(cutoff, dt))
    }
}

/// Smooths one landmark set (e.g. the pose, or one hand) over time.
#[derive(Debug, Clone)]
pub struct LandmarkSmoother {
    params: OneEuroParams,
    filters: Vec<[OneEuro; 3]>,
    last_t: Option<f64>,
}

impl LandmarkSmoother {
    pub fn new(params: OneEuroParams) -> LandmarkSmoother {
        LandmarkSmoother {
            params,
            filters: Vec::new(),
            last_t: None,
        }
    }

    /// Forget the history (the part was lost; the next detection starts fresh).
    pub fn reset(&mut self) {
        self.filters.clear();
        self.last_t = None;
    }

    /// Smooth `points` (x, y, z) observed at time `t` seconds, in place.
    pub fn apply(&mut self, points: &mut [[f32; 3]], t: f64) {
        let dt = match self.last_t {
            Some(prev) if t > prev => (t - prev) as f32,
            Some(_) => return, // same or older timestamp: nothing to filter against
            None => 1.0 / 30.0,
        };
        self.last_t = Some(t);
        if self.filters.len() != points.len() {
            self.filters = vec![[OneEuro::default(); 3]; points.len()];
        }
        // Object scale: the mean of the set's width and height, so speeds are relative to its size.
        let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
        for p in points.iter() {
            x0 = x0.min(p[0]);
            y0 = y0.min(p[1]);
            x1 = x1.max(p[0]);
            y1 = y1.max(p[1]);
        }
        let scale = ((x1 - x0) + (y1 - y0)) / 2.0;
        let value_scale = if scale > 1e-6 { 1.0 / scale } else { 1.0 };
        for (p, f) in points.iter_mut().zip(&mut self.filters) {
            for d in 0..3 {
                p[d] = f[d].apply(p[d], dt, value_scale, &self.params);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn still_points_keep_their_value_and_jitter_shrinks() {
        let mut s = LandmarkSmoother::new(OneEuroParams::MEDIAPIPE_POSE);
        let mut raw_dev = 0.0f32;
        let mut out_dev = 0.0f32;
        for i in 0..60 {
            let jitter = if i % 2 == 0 { 0.002 } else { -0.002 };
            let mut pts = [[0.5 + jitter, 0.5, 0.0], [0.6, 0.7, 0.0]];
            s.apply(&mut pts, i as f64 / 30.0);
            if i > 10 {
                raw_dev += jitter.abs();
                out_dev += (pts[0][0] - 0.5).abs();
            }
        }
        assert!(
            out_dev < raw_dev * 0.5,
            "smoothed deviation {out_dev} vs raw {raw_dev}"
        );
    }

    #[test]
    fn fast_motion_follows_with_small_lag() {
        let mut s = LandmarkSmoother::new(OneEuroParams::MEDIAPIPE_POSE);
        let mut last = [[0.0f32; 3]; 2];
        for i in 0..30 {
            let x = 0.1 + 0.02 * i as f32;
            let mut pts = [[x, 0.5, 0.0], [x + 0.1, 0.7, 0.0]];
            s.apply(&mut pts, i as f64 / 30.0);
            last = pts;
        }
        let truth = 0.1 + 0.02 * 29.0;
        assert!((last[0][0] - truth).abs() < 0.02, "lag {}", truth - last[0][0]);
    }
}
