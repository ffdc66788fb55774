//! Synthetic divers: a kinematic upper body and two articulated hands performing the SDG11 gestures, projected through a pinhole camera and degraded like underwater footage, written in the authors' layout.
//!
//! The data is synthetic. It models the geometry of the signs, body and camera variation and the failure
//! modes of MediaPipe underwater (see docs/synthetic-divers.md for what it does and does not model).
//!
//! Every clip and recording is a pure function of the options' seed and its own index, so the set is
//! the same however many threads generate it, and the kinematics of a clip do not depend on the
//! degradation level (clean and murky sets show the same movements).
//!
//! The variety is split into families (performances, cameras, noise models, non-command activity;
//! `families`) that a set can be restricted to, so that whole families can be held out of training.

pub mod activity;
pub mod body;
pub mod camera;
pub mod degrade;
pub mod families;
mod generate;
pub mod gestures;
pub mod hand;
pub mod stream;
pub mod timeline;
pub mod variants;

use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::gesture::Gesture;
use crate::keypoints::{Frame, Layout};
use crate::sdg11::{Clip, Recording};

pub use degrade::{Degrade, Profile};
pub use families::{Families, SpecError};
pub use generate::{FAMILIES_FILE, SynthSummary, generate, generate_with_progress, work_units};
pub use stream::SynthRecording;

use activity::Activity;
use body::Diver;
use camera::View;
use families::Drawn;
use gestures::Style;
use hand::V3;
use timeline::{Action, Span, Timeline};
use variants::Performance;

/// Frame rate of every clip and recording.
pub const FPS: f64 = 30.0;

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    pub seed: u64,
    pub clips_per_class: usize,
    /// Distinct divers; clips are dealt to them in turn (the manifest's groups).
    pub divers: usize,
    pub degrade: Degrade,
    /// Continuous recordings per variant.
    pub streams: usize,
    /// Length range of a recording (s).
    pub stream_secs: (f64, f64),
    /// Frames per clip (the authors' 60 = 2 s at 30 FPS).
    pub clip_len: usize,
    /// Classes to generate, in folder order.
    pub classes: Vec<Gesture>,
    /// Latest onset of the sign within a clip (s); frames before it are idle.
    pub max_onset: f64,
    /// Replace existing `holistic/` and `hands/` folders under the output directory.
    pub overwrite: bool,
    /// The families clips and recordings are drawn from (default: the original generator's).
    pub families: Families,
    /// Negative clips (class `NONE`): hovering, then non-command activity instead of a sign.
    pub negatives: usize,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            seed: 42,
            clips_per_class: 60,
            divers: 12,
            degrade: Degrade::Tank,
            streams: 4,
            stream_secs: (60.0, 120.0),
            clip_len: 60,
            classes: Gesture::SDG11.to_vec(),
            max_onset: 0.9,
            overwrite: false,
            families: Families::default(),
            negatives: 0,
        }
    }
}

impl SynthOptions {
    pub fn validate(&self) -> Result<(), SynthError> {
        let bad = |field: &'static str, expected: &str, found: String| {
            Err(SynthError::Invalid {
                field,
                expected: expected.to_string(),
                found,
            })
        };
        if self.clips_per_class == 0 {
            return bad("clips_per_class", "at least 1", "0".into());
        }
        if self.divers == 0 {
            return bad("divers", "at least 1", "0".into());
        }
        if self.clip_len < 2 || self.clip_len > 10_000 {
            return bad("clip_len", "2..=10000 frames", self.clip_len.to_string());
        }
        let (lo, hi) = self.stream_secs;
        if !(lo.is_finite() && hi.is_finite() && (10.0..=3600.0).contains(&lo) && lo <= hi && hi <= 3600.0) {
            return bad(
                "stream_secs",
                "10 <= min <= max <= 3600 seconds",
                format!("{lo}..{hi}"),
            );
        }
        if self.classes.is_empty() || self.classes.contains(&Gesture::None) {
            return bad(
                "classes",
                "one or more SDG11 classes (not NONE)",
                format!("{:?}", self.classes),
            );
        }
        if let Err(reason) = self.families.validate() {
            return bad(
                "families",
                "a family on every axis but noise and activity",
                reason,
            );
        }
        if !(0.0..=self.clip_len as f64 / FPS).contains(&self.max_onset) {
            return bad(
                "max_onset",
                "0 up to the clip duration (s)",
                self.max_onset.to_string(),
            );
        }
        Ok(())
    }

    /// The diver performing clip `seq` (1-based) of class number `class`: dealt in turn, offset per class
    /// so every diver signs every class.
    pub fn diver_for(&self, class: usize, seq: usize) -> usize {
        (seq - 1 + class) % self.divers
    }
}

/// Why generation failed.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("invalid option {field}: expected {expected}, found {found}")]
    Invalid {
        field: &'static str,
        expected: String,
        found: String,
    },
    #[error("{}: already holds generated data; choose an empty folder or pass --force to replace it", .0.display())]
    NotEmpty(PathBuf),
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// A file could not be written (the message names it).
    #[error("{0}")]
    Write(std::io::Error),
}

/// Independent random streams, one per purpose and item.
pub(crate) mod tag {
    pub const DIVER: u64 = 1;
    pub const CLIP: u64 = 2;
    pub const FOOTAGE: u64 = 3;
    pub const HOLISTIC: u64 = 4;
    pub const HANDS: u64 = 5;
    pub const STREAM: u64 = 6;
    pub const STREAM_FOOTAGE: u64 = 7;
    pub const STREAM_HOLISTIC: u64 = 8;
    pub const STREAM_HANDS: u64 = 9;
    pub const FILES: u64 = 10;
    pub const FAMILY: u64 = 11;
    pub const PERFORMANCE: u64 = 12;
    pub const ACTIVITY: u64 = 13;
}

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

pub(crate) fn rng_for(seed: u64, tag: u64, a: u64, b: u64) -> ChaCha8Rng {
    let s = splitmix(splitmix(splitmix(seed ^ splitmix(tag)) ^ a) ^ b.wrapping_mul(0x2545_F491_4F6C_DD1D));
    ChaCha8Rng::seed_from_u64(s)
}

/// The divers of a set (the same for every degradation level).
pub fn divers(opts: &SynthOptions) -> Vec<Diver> {
    (0..opts.divers)
        .map(|id| Diver::sample(id, &mut rng_for(opts.seed, tag::DIVER, 0, id as u64)))
        .collect()
}

/// One generated clip in both extractor variants.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthClip {
    pub gesture: Gesture,
    /// Sequence number within the class, from 1 like the authors.
    pub seq: usize,
    pub diver: usize,
    pub holistic: Vec<Frame>,
    pub hands: Vec<Frame>,
    /// Frame files left out when written: `[holistic, hands]`.
    pub missing: [Vec<usize>; 2],
    /// First frame of the sign (frames before are idle).
    pub onset: usize,
    pub fps15: bool,
    /// The families the clip was drawn from.
    pub families: Drawn,
    /// The form and modifiers of the sign (`None`: the classic performance, see `form`).
    pub performance: Option<Performance>,
    /// The form the sign was performed in (`None` for a negative clip).
    pub form: Option<variants::Form>,
    /// What a negative clip does after its onset (`None`: hovers throughout).
    pub activity: Option<Activity>,
}

impl SynthClip {
    /// The frames in one layout, exactly as they are written.
    pub fn frames(&self, layout: Layout) -> &[Frame] {
        match layout {
            Layout::Holistic => &self.holistic,
            Layout::Hands => &self.hands,
        }
    }

    pub fn missing(&self, layout: Layout) -> &[usize] {
        &self.missing[(layout == Layout::Hands) as usize]
    }

    /// The frames as a reader sees them: a missing frame file carries the previous frame forward.
    pub fn frames_as_loaded(&self, layout: Layout) -> Vec<Frame> {
        let mut out = self.frames(layout).to_vec();
        for &k in self.missing(layout) {
            if k > 0 && k < out.len() {
                out[k] = out[k - 1].clone();
            }
        }
        out
    }

    /// Path relative to a variant root (`ASCEND/12`).
    pub fn rel_path(&self) -> String {
        format!("{}/{}", self.gesture.name(), self.seq)
    }
}

/// Diver group name used in manifests.
pub fn group_name(diver: usize) -> String {
    format!("diver{:02}", diver + 1)
}

fn class_index(opts: &SynthOptions, g: Gesture) -> usize {
    opts.classes.iter().position(|c| *c == g).unwrap_or(g.index())
}

/// Generate clip `seq` (1-based) of `gesture` with the given divers (see [`divers`]). `Gesture::None`
/// gives a negative clip: the sign replaced by an activity of the options' activity families (all of
/// them when none is selected).
pub fn clip_with(opts: &SynthOptions, divers: &[Diver], gesture: Gesture, seq: usize) -> SynthClip {
    let seq = seq.max(1);
    let ci = class_index(opts, gesture);
    let key = (gesture.index() as u64, seq as u64);
    let diver_id = opts.diver_for(ci, seq);
    let diver = &divers[diver_id % divers.len()];
    let mut rng = rng_for(opts.seed, tag::CLIP, key.0, key.1);
    // Families and performances come from streams of their own, so the default selection (one family
    // per axis, classic performances) leaves every other draw, and so the clip, as it was.
    let drawn = opts
        .families
        .draw(opts.degrade, &mut rng_for(opts.seed, tag::FAMILY, key.0, key.1));
    let mut perf_rng = rng_for(opts.seed, tag::PERFORMANCE, key.0, key.1);
    let performance = Performance::sample(drawn.performance, gesture, &mut perf_rng);
    // No activity families selected means hovering only, as the generator always made NONE clips (the
    // engine tests replay them as idle time).
    let activity = (gesture == Gesture::None && !opts.families.activities.is_empty()).then(|| {
        let pool = Activity::pool(&opts.families.activities);
        pool[perf_rng.random_range(0..pool.len())]
    });

    let onset_s = rng.random_range(0.0..=opts.max_onset);
    let idle_style = Style::sample(diver, &mut rng);
    let mut sign_style = Style::sample(diver, &mut rng).with_performance(performance);
    sign_style.lean = idle_style.lean;
    let action = match activity {
        Some(a) => Action::Activity(a),
        None => Action::Sign(gesture),
    };
    let form = (gesture != Gesture::None).then(|| sign_style.form(gesture));
    let tl = Timeline {
        spans: vec![
            Span {
                action: Action::Idle,
                start: 0.0,
                style: idle_style,
            },
            Span {
                action,
                start: onset_s,
                style: sign_style,
            },
        ],
        phase: std::array::from_fn(|_| rng.random_range(0.0..std::f64::consts::TAU)),
    };
    let chest = V3::new(0.0, -0.75 * diver.torso, 0.0);
    let view = View::sample(&mut rng, &drawn.camera.clip_ranges(), chest);
    let t0 = rng.random_range(0.0..30.0);
    let rendered: Vec<camera::Rendered> = (0..opts.clip_len)
        .map(|k| {
            let t = k as f64 / FPS;
            camera::render(&view, &body::skeleton(diver, &tl.state_at(diver, t)), t0 + t)
        })
        .collect();

    // Footage-level effects are shared by both extractors; detections are not.
    let mut footage = rng_for(opts.seed, tag::FOOTAGE, key.0, key.1);
    let p = Profile::new(drawn.noise, Layout::Holistic);
    let fps15 = footage.random_bool(p.fps15).then(|| footage.random_range(0..2));
    let run = |layout: Layout, t: u64| {
        let mut r = rng_for(opts.seed, t, key.0, key.1);
        degrade::extract(
            &rendered,
            layout,
            &Profile::new(drawn.noise, layout),
            fps15,
            &mut r,
        )
    };
    let mut files = rng_for(opts.seed, tag::FILES, key.0, key.1);
    let mut missing = |layout: Layout| {
        let p = Profile::new(drawn.noise, layout);
        let mut m = Vec::new();
        if opts.clip_len > 2 && files.random_bool(p.missing_files) {
            for _ in 0..files.random_range(1..=2) {
                m.push(files.random_range(1..opts.clip_len));
            }
            m.sort_unstable();
            m.dedup();
        }
        m
    };
    let missing = [missing(Layout::Holistic), missing(Layout::Hands)];
    SynthClip {
        gesture,
        seq,
        diver: diver.id,
        holistic: run(Layout::Holistic, tag::HOLISTIC),
        hands: run(Layout::Hands, tag::HANDS),
        missing,
        onset: (onset_s * FPS).round() as usize,
        fps15: fps15.is_some(),
        families: drawn,
        performance,
        form,
        activity,
    }
}

/// Generate one clip (samples the divers; prefer [`clip_with`] in loops).
pub fn clip(opts: &SynthOptions, gesture: Gesture, seq: usize) -> SynthClip {
    clip_with(opts, &divers(opts), gesture, seq)
}

/// In-memory clip frames in `layout`, as a reader of the written files would load them.
pub fn clip_frames(opts: &SynthOptions, gesture: Gesture, seq: usize, layout: Layout) -> Vec<Frame> {
    clip(opts, gesture, seq).frames_as_loaded(layout)
}

/// The clips of a set: every class's sequences, then the negatives (`NONE`).
pub(crate) fn clip_jobs(opts: &SynthOptions) -> Vec<(Gesture, usize)> {
    opts.classes
        .iter()
        .flat_map(|g| (1..=opts.clips_per_class).map(move |s| (*g, s)))
        .chain((1..=opts.negatives).map(|s| (Gesture::None, s)))
        .collect()
}

/// Every clip of the options' set, generated in parallel, in class then sequence order (negatives
/// last).
pub fn synth_clips(opts: &SynthOptions) -> Vec<SynthClip> {
    use rayon::prelude::*;
    let divers = divers(opts);
    let jobs = clip_jobs(opts);
    jobs.par_iter()
        .map(|(g, s)| clip_with(opts, &divers, *g, *s))
        .collect()
}

/// The set as loaded clips in `layout`, with diver groups (no files involved).
pub fn clips(opts: &SynthOptions, layout: Layout) -> Vec<Clip> {
    synth_clips(opts)
        .into_iter()
        .map(|c| Clip {
            label: c.gesture,
            frames: c.frames_as_loaded(layout),
            path: c.rel_path(),
            group: Some(group_name(c.diver)),
        })
        .collect()
}

/// Recording number `index` (0-based) in both variants.
pub fn synth_recording(opts: &SynthOptions, index: usize) -> SynthRecording {
    stream::recording(opts, &divers(opts), index)
}

/// The options' recordings in `layout`, generated in parallel.
pub fn recordings(opts: &SynthOptions, layout: Layout) -> Vec<Recording> {
    use rayon::prelude::*;
    let divers = divers(opts);
    (0..opts.streams)
        .into_par_iter()
        .map(|i| {
            let r = stream::recording(opts, &divers, i);
            Recording {
                name: r.name.clone(),
                frames: r.frames(layout).to_vec(),
                fps: FPS,
                segments: r.segments,
            }
        })
        .collect()
}
