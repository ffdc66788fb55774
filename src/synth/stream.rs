//! Continuous recordings: a diver idling, swimming about and signalling now and then, with the
//! ground-truth segments of each sign.

use rand::Rng;
use rand::seq::IndexedRandom;

use super::body::{self, Diver};
use super::camera::{self, View, ViewRanges};
use super::degrade::{self, Profile};
use super::gestures::Style;
use super::hand::V3;
use super::timeline::{Action, Span, Timeline};
use super::{FPS, SynthOptions, rng_for, tag};
use crate::gesture::{Gesture, Kind};
use crate::keypoints::{Frame, Layout};
use crate::sdg11::Segment;

/// One synthetic recording in both extractor variants.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthRecording {
    /// File stem under `streams/` (`stream_001`).
    pub name: String,
    pub diver: usize,
    pub holistic: Vec<Frame>,
    pub hands: Vec<Frame>,
    /// Every frame covered, in order; idle and swimming are `NONE`.
    pub segments: Vec<Segment>,
    pub fps15: bool,
}

impl SynthRecording {
    pub fn frames(&self, layout: Layout) -> &[Frame] {
        match layout {
            Layout::Holistic => &self.holistic,
            Layout::Hands => &self.hands,
        }
    }
}

/// Lay out the actions of a recording lasting `secs`.
fn plan<R: Rng>(diver: &Diver, classes: &[Gesture], secs: f64, rng: &mut R) -> Timeline {
    let mut spans = Vec::new();
    let mut t = 0.0;
    let span = |action: Action, start: f64, rng: &mut R| Span {
        action,
        start,
        style: Style::sample(diver, rng),
    };
    spans.push(span(Action::Idle, 0.0, rng));
    t += rng.random_range(1.5..4.0);
    let mut home = V3::zeros();
    while t < secs - 3.0 {
        if rng.random_bool(0.22) {
            let to = V3::new(
                rng.random_range(-0.45..0.45),
                rng.random_range(-0.12..0.12),
                rng.random_range(-0.3..0.4),
            );
            let heading = if to.x >= home.x { -1.0 } else { 1.0 };
            home = to;
            spans.push(span(Action::Swim { to, heading }, t, rng));
            t += rng.random_range(3.0..7.0);
        } else {
            let g = *classes.choose(rng).unwrap_or(&Gesture::Okay);
            spans.push(span(Action::Sign(g), t, rng));
            t += match g.default_kind() {
                Kind::Static => rng.random_range(1.5..3.0),
                Kind::Dynamic => rng.random_range(2.0..3.2),
            };
        }
        if t >= secs - 1.0 {
            break;
        }
        spans.push(span(Action::Idle, t, rng));
        t += rng.random_range(1.0..3.5);
    }
    Timeline {
        spans,
        phase: std::array::from_fn(|_| rng.random_range(0.0..std::f64::consts::TAU)),
    }
}

/// Ground truth: sign spans keep their label, everything else is `NONE`, adjacent `NONE`s merged.
fn segments(tl: &Timeline, frames: usize) -> Vec<Segment> {
    let mut out: Vec<Segment> = Vec::new();
    for (k, span) in tl.spans.iter().enumerate() {
        let start = ((span.start * FPS).round() as usize).min(frames);
        let end = tl
            .spans
            .get(k + 1)
            .map_or(frames, |n| ((n.start * FPS).round() as usize).min(frames));
        if end <= start {
            continue;
        }
        let label = match span.action {
            Action::Sign(g) => g,
            _ => Gesture::None,
        };
        match out.last_mut() {
            Some(last) if last.label == Gesture::None && label == Gesture::None => last.end = end,
            _ => out.push(Segment { start, end, label }),
        }
    }
    out
}

/// Recording number `index` (0-based) of the options' set.
pub fn recording(opts: &SynthOptions, divers: &[Diver], index: usize) -> SynthRecording {
    let mut rng = rng_for(opts.seed, tag::STREAM, 0, index as u64);
    let diver = &divers[index % divers.len()];
    let (lo, hi) = opts.stream_secs;
    let secs = if hi > lo { rng.random_range(lo..hi) } else { lo };
    let tl = plan(diver, &opts.classes, secs, &mut rng);
    let frames = (secs * FPS).round() as usize;
    let ranges = ViewRanges {
        distance: (1.8, 3.2),
        ..ViewRanges::default()
    };
    let chest = V3::new(0.0, -0.75 * diver.torso, 0.0);
    let view = View::sample(&mut rng, &ranges, chest);
    let rendered: Vec<camera::Rendered> = (0..frames)
        .map(|k| {
            let t = k as f64 / FPS;
            camera::render(&view, &body::skeleton(diver, &tl.state_at(diver, t)), t)
        })
        .collect();

    let mut footage = rng_for(opts.seed, tag::STREAM_FOOTAGE, 0, index as u64);
    let p = Profile::new(opts.degrade, Layout::Holistic);
    let fps15 = footage.random_bool(p.fps15).then(|| footage.random_range(0..2));
    let extract = |layout: Layout, t: u64| {
        let mut r = rng_for(opts.seed, t, 0, index as u64);
        degrade::extract(
            &rendered,
            layout,
            &Profile::new(opts.degrade, layout),
            fps15,
            &mut r,
        )
    };
    SynthRecording {
        name: format!("stream_{:03}", index + 1),
        diver: diver.id,
        holistic: extract(Layout::Holistic, tag::STREAM_HOLISTIC),
        hands: extract(Layout::Hands, tag::STREAM_HANDS),
        segments: segments(&tl, frames),
        fps15: fps15.is_some(),
    }
}
