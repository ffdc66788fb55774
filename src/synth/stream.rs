//! Continuous recordings: a diver idling, swimming about, handling gear and signalling now and then,
//! with the ground-truth segments of each sign and an account of what the diver does in between.

use rand::Rng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::Degrade;
use super::activity::Activity;
use super::body::{self, Diver};
use super::camera::{self, View};
use super::degrade::{self, Profile};
use super::families::{CameraFamily, Families};
use super::gestures::Style;
use super::hand::V3;
use super::timeline::{Action, Span, Timeline};
use super::variants::Performance;
use super::{FPS, SynthOptions, rng_for, tag};
use crate::gesture::{Gesture, Kind};
use crate::keypoints::{Frame, Layout};
use crate::sdg11::Segment;

/// Key of recordings' family and activity streams (clips use the class index there).
const RECORDING_KEY: u64 = 1 << 32;

/// What the diver does over a run of frames of a recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ActionSpan {
    pub start: usize,
    /// Exclusive.
    pub end: usize,
    /// `hover`, `swim`, `activity` or `sign`.
    pub kind: &'static str,
    /// The activity (`mask-clear`), the sign and its form (`LEFT:thumb`), or the kind again.
    pub name: String,
    /// The activity's or the performance's family, where it has one.
    pub family: Option<&'static str>,
}

/// One synthetic recording in both extractor variants.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthRecording {
    /// File stem under `streams/` (`stream_001`).
    pub name: String,
    pub diver: usize,
    pub holistic: Vec<Frame>,
    pub hands: Vec<Frame>,
    /// Every frame covered, in order; idle, swimming and non-command activity are `NONE`.
    pub segments: Vec<Segment>,
    pub fps15: bool,
    /// The camera and noise families (the performance family is drawn per sign, see `actions`).
    pub camera: CameraFamily,
    pub noise: Degrade,
    /// What happens in every span of the recording, idle ones included.
    pub actions: Vec<ActionSpan>,
}

impl SynthRecording {
    pub fn frames(&self, layout: Layout) -> &[Frame] {
        match layout {
            Layout::Holistic => &self.holistic,
            Layout::Hands => &self.hands,
        }
    }
}

/// Where the families' choices come from: their own random streams, untouched (and so the
/// recording identical to the original generator's) when every axis has one family and there is no
/// activity.
struct Variety<'a> {
    families: &'a Families,
    perf: ChaCha8Rng,
    activities: Vec<Activity>,
    act: ChaCha8Rng,
}

/// Lay out the actions of a recording lasting `secs`.
fn plan<R: Rng>(diver: &Diver, classes: &[Gesture], secs: f64, rng: &mut R, v: &mut Variety) -> Timeline {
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
            let mut sign = span(Action::Sign(g), t, rng);
            let fam = v.families.draw_performance(&mut v.perf);
            sign.style = sign
                .style
                .with_performance(Performance::sample(fam, g, &mut v.perf));
            spans.push(sign);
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
        if !v.activities.is_empty() && t < secs - 4.0 && v.act.random_bool(0.65) {
            let act = v.activities[v.act.random_range(0..v.activities.len())];
            spans.push(Span {
                action: Action::Activity(act),
                start: t,
                style: Style::sample(diver, &mut v.act),
            });
            t += act.duration(&mut v.act);
            spans.push(Span {
                action: Action::Idle,
                start: t,
                style: Style::sample(diver, &mut v.act),
            });
            t += v.act.random_range(0.8..2.0);
        }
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

/// What every span of the timeline is, in frames (the same rounding as the segments).
fn actions(tl: &Timeline, frames: usize) -> Vec<ActionSpan> {
    let mut out = Vec::new();
    for (k, span) in tl.spans.iter().enumerate() {
        let start = ((span.start * FPS).round() as usize).min(frames);
        let end = tl
            .spans
            .get(k + 1)
            .map_or(frames, |n| ((n.start * FPS).round() as usize).min(frames));
        if end <= start {
            continue;
        }
        let (kind, name, family) = match span.action {
            Action::Idle => ("hover", "hover".to_string(), None),
            Action::Swim { .. } => ("swim", "swim".to_string(), None),
            Action::Activity(a) => ("activity", a.name().to_string(), Some(a.family().name())),
            Action::Sign(g) => (
                "sign",
                span.style.form(g).id(g),
                Some(span.style.perf.map_or("classic", |p| p.form.family().name())),
            ),
        };
        out.push(ActionSpan {
            start,
            end,
            kind,
            name,
            family,
        });
    }
    out
}

/// Recording number `index` (0-based) of the options' set.
pub fn recording(opts: &SynthOptions, divers: &[Diver], index: usize) -> SynthRecording {
    let mut rng = rng_for(opts.seed, tag::STREAM, 0, index as u64);
    let diver = &divers[index % divers.len()];
    let (lo, hi) = opts.stream_secs;
    let secs = if hi > lo { rng.random_range(lo..hi) } else { lo };
    let fam = &opts.families;
    let drawn = fam.draw(
        opts.degrade,
        &mut rng_for(opts.seed, tag::FAMILY, RECORDING_KEY, index as u64),
    );
    let mut variety = Variety {
        families: fam,
        perf: rng_for(opts.seed, tag::PERFORMANCE, RECORDING_KEY, index as u64),
        activities: Activity::pool(&fam.activities),
        act: rng_for(opts.seed, tag::ACTIVITY, RECORDING_KEY, index as u64),
    };
    let tl = plan(diver, &opts.classes, secs, &mut rng, &mut variety);
    let frames = (secs * FPS).round() as usize;
    let ranges = drawn.camera.recording_ranges();
    let chest = V3::new(0.0, -0.75 * diver.torso, 0.0);
    let view = View::sample(&mut rng, &ranges, chest);
    let rendered: Vec<camera::Rendered> = (0..frames)
        .map(|k| {
            let t = k as f64 / FPS;
            camera::render(&view, &body::skeleton(diver, &tl.state_at(diver, t)), t)
        })
        .collect();

    let mut footage = rng_for(opts.seed, tag::STREAM_FOOTAGE, 0, index as u64);
    let p = Profile::new(drawn.noise, Layout::Holistic);
    let fps15 = footage.random_bool(p.fps15).then(|| footage.random_range(0..2));
    let extract = |layout: Layout, t: u64| {
        let mut r = rng_for(opts.seed, t, 0, index as u64);
        degrade::extract(
            &rendered,
            layout,
            &Profile::new(drawn.noise, layout),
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
        camera: drawn.camera,
        noise: drawn.noise,
        actions: actions(&tl, frames),
    }
}
