//! None windows built from gesture clips alone, for data sets (SDG11) that have no idle recordings.
//!
//! A model trained only on full signs has never seen a window that is not one, so it names a sign for
//! whatever it is shown between signals: a diver hovering with the hands at rest, the first second of a
//! stream (padding, then a body), a camera that pans over someone standing still. Each builder here
//! takes one clip and makes a window of the same length that shows no full sign of the set:
//!
//! - [`NegativeKind::Onset`] and [`NegativeKind::Offset`]: a still body, then (or after) at most
//!   [`MAX_FRAGMENT`] of the clip's first (last) frames: the sign just starting or just over;
//! - [`NegativeKind::Frozen`]: one frame held for the whole window (a held frame is no movement);
//! - [`NegativeKind::StreamStart`]: empty padding, then a still body: the window as it fills at the
//!   start of a stream, or after a gap, while nobody signals;
//! - [`NegativeKind::CameraMotion`]: a still body under a moving camera (pan, zoom, roll, shake),
//!   hands hidden on half of them (a person the hand detector does not find);
//! - [`NegativeKind::Scrambled`]: a dynamic sign cut into pieces of at most [`MAX_FRAGMENT`] of the
//!   window put back in another order: the hand shapes of the sign without its movement;
//! - [`NegativeKind::Rest`]: the clip with both hands brought down to the hips (the hand shapes and
//!   fidgeting stay, the sign's place in front of the body goes);
//! - [`NegativeKind::Swim`]: a still body with the arms tucked at the hips that turns side-on, pitches
//!   prone and travels across the picture: a diver swimming off between signals, whose whole body moves
//!   against the camera (a window the ST-TR otherwise reads as LEFT or RIGHT).
//!
//! A still frame of a *static* sign is that sign (a static sign is a held hand shape), so every still
//! body made from a static clip has its hands hidden or brought to rest ([`still`]); a dynamic sign's
//! frame is kept as it is (a held pointing hand is not YOU). Scrambling needs movement, so it is only
//! made from dynamic signs.
//!
//! Every draw comes from the generator passed in. Each output frame records which clip frame it came
//! from ([`Negative::source`]), which is what the tests check "no full sign" on.

use rand::Rng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::geometry::{ARMS, Arm, View, clip_centre};
use crate::gesture::Kind;
use crate::keypoints::layout::pose;
use crate::keypoints::normalise::ASPECT;
use crate::keypoints::{Frame, Part};

/// The longest share of a clip's window that a negative may take from the clip unchanged and in order.
pub const MAX_FRAGMENT: f64 = 1.0 / 6.0;

/// The kinds of clip-built None windows (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NegativeKind {
    Onset,
    Offset,
    Frozen,
    StreamStart,
    CameraMotion,
    Scrambled,
    Rest,
    Swim,
}

impl NegativeKind {
    pub const ALL: [NegativeKind; 8] = [
        NegativeKind::Onset,
        NegativeKind::Offset,
        NegativeKind::Frozen,
        NegativeKind::StreamStart,
        NegativeKind::CameraMotion,
        NegativeKind::Scrambled,
        NegativeKind::Rest,
        NegativeKind::Swim,
    ];

    pub fn name(self) -> &'static str {
        match self {
            NegativeKind::Onset => "onset",
            NegativeKind::Offset => "offset",
            NegativeKind::Frozen => "frozen",
            NegativeKind::StreamStart => "stream-start",
            NegativeKind::CameraMotion => "camera-motion",
            NegativeKind::Scrambled => "scrambled",
            NegativeKind::Rest => "rest",
            NegativeKind::Swim => "swim",
        }
    }

    /// Whether a clip of a sign of `kind` can give this negative (scrambling needs a movement).
    pub fn applies_to(self, kind: Kind) -> bool {
        self != NegativeKind::Scrambled || kind == Kind::Dynamic
    }
}

/// A clip-built None window and, per frame, the clip frame it came from (`None` for padding).
#[derive(Debug, Clone, PartialEq)]
pub struct Negative {
    pub kind: NegativeKind,
    pub frames: Vec<Frame>,
    pub source: Vec<Option<usize>>,
}

/// The longest run of output frames that come from consecutive clip frames, in order.
pub fn longest_run(source: &[Option<usize>]) -> usize {
    let (mut best, mut run) = (0usize, 0usize);
    let mut prev: Option<usize> = None;
    for s in source {
        run = match (prev, s) {
            (Some(p), Some(i)) if *i == p + 1 => run + 1,
            (_, Some(_)) => 1,
            _ => 0,
        };
        best = best.max(run);
        prev = *s;
    }
    best
}

/// Longest fragment of a `window`-frame clip a negative may keep in order (at least one frame).
pub fn max_fragment(window: usize) -> usize {
    ((window as f64 * MAX_FRAGMENT).floor() as usize).max(1)
}

/// Build one negative of `kind` from a clip of a sign of `sign` kind; `None` where the kind does not
/// apply (scrambling a static sign, a clip too short to cut) or the clip is empty.
pub fn build(kind: NegativeKind, frames: &[Frame], sign: Kind, rng: &mut impl Rng) -> Option<Negative> {
    let w = frames.len();
    if w < 2 || !kind.applies_to(sign) {
        return None;
    }
    let frag = max_fragment(w);
    let (out, source): (Vec<Frame>, Vec<Option<usize>>) = match kind {
        NegativeKind::Onset => {
            let k = rng.random_range(1..=frag);
            let body = still(&frames[0], sign, rng);
            let mut out = vec![body; w - k];
            out.extend_from_slice(&frames[..k]);
            let source = std::iter::repeat_n(Some(0), w - k)
                .chain((0..k).map(Some))
                .collect();
            (out, source)
        }
        NegativeKind::Offset => {
            let k = rng.random_range(1..=frag);
            let body = still(&frames[w - 1], sign, rng);
            let mut out = frames[w - k..].to_vec();
            out.extend(std::iter::repeat_n(body, w - k));
            let source = (w - k..w)
                .map(Some)
                .chain(std::iter::repeat_n(Some(w - 1), w - k))
                .collect();
            (out, source)
        }
        NegativeKind::Frozen => {
            let i = rng.random_range(0..w);
            (vec![still(&frames[i], sign, rng); w], vec![Some(i); w])
        }
        NegativeKind::StreamStart => {
            // At least a sixth of the window padded (a full window is Frozen), at most all but one frame.
            let pad = rng.random_range(frag..w);
            let i = rng.random_range(0..w);
            let body = still(&frames[i], sign, rng);
            let mut out = vec![Frame::empty(frames[i].layout()); pad];
            out.extend(std::iter::repeat_n(body, w - pad));
            let source = std::iter::repeat_n(None, pad)
                .chain(std::iter::repeat_n(Some(i), w - pad))
                .collect();
            (out, source)
        }
        NegativeKind::CameraMotion => {
            let i = rng.random_range(0..w);
            let mut body = still(&frames[i], sign, rng);
            if rng.random_bool(0.5) {
                body.clear_part(Part::LeftHand);
                body.clear_part(Part::RightHand);
            }
            (camera_motion(&body, w, rng), vec![Some(i); w])
        }
        NegativeKind::Scrambled => {
            let piece = rng.random_range(2.max(frag / 2)..=frag.max(2));
            let mut pieces: Vec<std::ops::Range<usize>> =
                (0..w).step_by(piece).map(|s| s..(s + piece).min(w)).collect();
            if pieces.len() < 2 {
                return None;
            }
            // Reshuffle until no piece follows the one it followed in the clip: two neighbours kept in
            // order would be a longer fragment of the sign than MAX_FRAGMENT.
            let mut tries = 0;
            loop {
                pieces.shuffle(rng);
                let joined = pieces.windows(2).any(|p| p[0].end == p[1].start);
                tries += 1;
                if !joined || tries > 100 {
                    break;
                }
            }
            if pieces.windows(2).any(|p| p[0].end == p[1].start) {
                return None;
            }
            let order: Vec<usize> = pieces.into_iter().flatten().collect();
            (
                order.iter().map(|&i| frames[i].clone()).collect(),
                order.into_iter().map(Some).collect(),
            )
        }
        NegativeKind::Rest => {
            let outward = rng.random_range(0.1..0.4);
            let drop = rng.random_range(0.0..0.15);
            let out: Vec<Frame> = frames.iter().map(|f| at_rest(f, outward, drop)).collect();
            (out, (0..w).map(Some).collect())
        }
        NegativeKind::Swim => {
            // A body to turn: a frame with a pose (none in the clip, nothing to swim).
            let posed: Vec<usize> = (0..w).filter(|&i| frames[i].is_present(Part::Pose)).collect();
            let &i = posed.get(rng.random_range(0..posed.len().max(1)))?;
            let body = at_rest(
                &frames[i],
                rng.random_range(0.0..0.15),
                rng.random_range(0.0..0.1),
            );
            (swimming(&body, w, rng), vec![Some(i); w])
        }
    };
    Some(Negative {
        kind,
        frames: out,
        source,
    })
}

/// A frame to hold still: a dynamic sign's frame as it is; a static sign's with the hands brought to
/// rest (where there is a pose to put them on) or hidden, since a held static hand shape is the sign.
pub fn still(f: &Frame, sign: Kind, rng: &mut impl Rng) -> Frame {
    if sign == Kind::Dynamic {
        return f.clone();
    }
    if f.is_present(Part::Pose) && rng.random_bool(0.5) {
        return at_rest(f, rng.random_range(0.1..0.4), rng.random_range(0.0..0.15));
    }
    let mut out = f.clone();
    out.clear_part(Part::LeftHand);
    out.clear_part(Part::RightHand);
    out
}

/// One side's arm (the landmarks a hand carries along, `geometry::ARMS`) with the hips its rest
/// position is taken from.
struct Side {
    arm: &'static Arm,
    hip: usize,
    other_hip: usize,
}

const SIDES: [Side; 2] = [
    Side {
        arm: &ARMS[0],
        hip: pose::LEFT_HIP,
        other_hip: pose::RIGHT_HIP,
    },
    Side {
        arm: &ARMS[1],
        hip: pose::RIGHT_HIP,
        other_hip: pose::LEFT_HIP,
    },
];

fn pt(v: &[f32], l: usize) -> [f32; 3] {
    [v[l * 3], v[l * 3 + 1], v[l * 3 + 2]]
}

fn set_pt(v: &mut [f32], l: usize, p: [f32; 3]) {
    v[l * 3..l * 3 + 3].copy_from_slice(&p);
}

/// Where a side's wrist rests: beside its hip, `outward` of the hip width further out and `drop` of the
/// shoulder-to-hip height lower.
pub fn rest_point(pose_values: &[f32], side: usize, outward: f32, drop: f32) -> [f32; 3] {
    let s = &SIDES[side];
    let (hip, other, shoulder) = (
        pt(pose_values, s.hip),
        pt(pose_values, s.other_hip),
        pt(pose_values, s.arm.shoulder),
    );
    [
        hip[0] + (hip[0] - other[0]) * outward,
        hip[1] + (hip[1] - shoulder[1]) * drop,
        hip[2],
    ]
}

/// The frame with each arm hanging: the wrist, the pose's knuckles and the hand moved together to the
/// side's [`rest_point`], the elbow halfway between shoulder and wrist. Without a pose there is nowhere
/// to put the hands, so they are hidden.
pub fn at_rest(f: &Frame, outward: f32, drop: f32) -> Frame {
    let mut out = f.clone();
    let Some(p) = f.part(Part::Pose) else {
        out.clear_part(Part::LeftHand);
        out.clear_part(Part::RightHand);
        return out;
    };
    let mut pv = p.to_vec();
    for (k, s) in SIDES.iter().enumerate() {
        let wrist = pt(p, s.arm.wrist);
        let rest = rest_point(p, k, outward, drop);
        let d = [rest[0] - wrist[0], rest[1] - wrist[1], rest[2] - wrist[2]];
        let moved = |q: [f32; 3]| [q[0] + d[0], q[1] + d[1], q[2] + d[2]];
        for l in [s.arm.wrist].into_iter().chain(s.arm.knuckles) {
            set_pt(&mut pv, l, moved(pt(p, l)));
        }
        let shoulder = pt(p, s.arm.shoulder);
        let elbow = [
            (shoulder[0] + rest[0]) / 2.0 + (rest[0] - pt(p, s.other_hip)[0]) * 0.1,
            (shoulder[1] + rest[1]) / 2.0,
            (shoulder[2] + rest[2]) / 2.0,
        ];
        set_pt(&mut pv, s.arm.elbow, elbow);
        if let Some(h) = f.part(s.arm.hand) {
            let hv: Vec<f32> = h
                .chunks_exact(3)
                .flat_map(|q| moved([q[0], q[1], q[2]]))
                .collect();
            out.set_part(s.arm.hand, &hv);
        }
    }
    out.set_part(Part::Pose, &pv);
    out
}

/// Where frame `i` of a `frames`-frame window lies in it, 0 at the first frame and 1 at the last.
fn window_time(i: usize, frames: usize) -> f32 {
    if frames > 1 {
        i as f32 / (frames - 1) as f32
    } else {
        0.0
    }
}

/// `frames` copies of `body` seen by a camera that moves the whole picture rigidly: a pan of up to a
/// fifth of the picture, a zoom of up to 1.4x either way and a roll of up to 25 degrees over the
/// window, each on or off, plus a shake (a random walk of up to 1% of the picture per frame) on half.
pub fn camera_motion(body: &Frame, frames: usize, rng: &mut impl Rng) -> Vec<Frame> {
    let centre = clip_centre(std::slice::from_ref(body));
    fn on(rng: &mut impl Rng, max: f32) -> f32 {
        if rng.random_bool(0.6) {
            rng.random_range(-max..max)
        } else {
            0.0
        }
    }
    let pan = [on(rng, 0.2), on(rng, 0.2)];
    let zoom = on(rng, 1.4f32.ln());
    let roll = on(rng, 25f32.to_radians());
    let shake = if rng.random_bool(0.5) {
        rng.random_range(0.002..0.01)
    } else {
        0.0
    };
    let mut walk = [0f32; 2];
    (0..frames)
        .map(|i| {
            let t = window_time(i, frames);
            if shake > 0.0 {
                walk[0] += rng.random_range(-shake..shake);
                walk[1] += rng.random_range(-shake..shake);
            }
            let view = View {
                centre,
                scale: (zoom * t).exp(),
                stretch: 1.0,
                roll: roll * t,
                shift: [pan[0] * t + walk[0], pan[1] * t + walk[1]],
            };
            let mut f = body.clone();
            view.apply(&mut f);
            f
        })
        .collect()
}

/// `frames` copies of `body` (arms at rest) swimming off: over a stroke that may start before the window
/// or end after it, the body turns side-on (a yaw of 45 to 90 degrees either way about the hips), pitches
/// prone (up to 1.25 rad, the generator's swimming pitch, as a foreshortening of its height) and travels
/// up to a third of the picture across, easing in and out, with a kick's bob. The hands go with their
/// wrists and are hidden on half of the windows (a swimmer's hands are seldom found).
pub fn swimming(body: &Frame, frames: usize, rng: &mut impl Rng) -> Vec<Frame> {
    let Some(p) = body.part(Part::Pose) else {
        return vec![body.clone(); frames];
    };
    let mid = |a: [f32; 3], b: [f32; 3]| [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0, (a[2] + b[2]) / 2.0];
    let hips = mid(pt(p, pose::LEFT_HIP), pt(p, pose::RIGHT_HIP));
    let heading = if rng.random_bool(0.5) { 1.0 } else { -1.0 } * rng.random_range(0.5f32..1.0);
    let pitch = rng.random_range(0.3f32..1.25);
    let start = rng.random_range(-0.6f32..0.4);
    let length = rng.random_range(0.8f32..1.8);
    let travel = [
        heading.signum() * rng.random_range(0.05f32..0.33),
        rng.random_range(-0.08f32..0.08),
    ];
    let bob = rng.random_range(0.0f32..0.01);
    // The fin kick's bob at 1.2 Hz over the window's seconds at 30 FPS.
    let secs = frames as f32 / 30.0;
    let mut base = body.clone();
    if rng.random_bool(0.5) {
        base.clear_part(Part::LeftHand);
        base.clear_part(Part::RightHand);
    }
    (0..frames)
        .map(|i| {
            let t = window_time(i, frames);
            let s = ((t - start) / length).clamp(0.0, 1.0);
            let turn = (std::f32::consts::PI * s).sin().max(0.0).powf(0.3);
            let along = s * s * (3.0 - 2.0 * s);
            let (ys, yc) = (heading * std::f32::consts::FRAC_PI_2 * turn).sin_cos();
            let fore = (pitch * turn).cos();
            let shift = [
                travel[0] * along,
                travel[1] * along + bob * (std::f32::consts::TAU * 1.2 * t * secs).sin(),
            ];
            // The body turned about its hips, in width units (y scaled by ASPECT), z on the scale of x.
            let place = |q: [f32; 3]| {
                let (dx, dy, dz) = (q[0] - hips[0], (q[1] - hips[1]) * ASPECT, q[2] - hips[2]);
                [
                    hips[0] + yc * dx + ys * dz + shift[0],
                    hips[1] + (dy * fore) / ASPECT + shift[1],
                    hips[2] - ys * dx + yc * dz,
                ]
            };
            let pv: Vec<f32> = p
                .chunks_exact(3)
                .flat_map(|q| place([q[0], q[1], q[2]]))
                .collect();
            let mut f = base.clone();
            for side in &SIDES {
                // A hand's z is relative to its own wrist: it follows the wrist, foreshortened with the body.
                let Some(h) = base.part(side.arm.hand) else {
                    continue;
                };
                let (w0, w1) = (pt(p, side.arm.wrist), pt(&pv, side.arm.wrist));
                let hv: Vec<f32> = h
                    .chunks_exact(3)
                    .flat_map(|q| {
                        [
                            w1[0] + (q[0] - w0[0]) * yc.abs().max(0.2),
                            w1[1] + (q[1] - w0[1]) * fore.max(0.2),
                            q[2],
                        ]
                    })
                    .collect();
                f.set_part(side.arm.hand, &hv);
            }
            f.set_part(Part::Pose, &pv);
            f
        })
        .collect()
}

#[cfg(test)]
mod tests;
