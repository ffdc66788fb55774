//! What an underwater keypoint extractor does to perfect detections: jitter and tracking wobble, bursty
//! loss of hands and of the whole pose, left/right hand swaps, whole-body mis-fits that put a hand on the
//! torso (the paper's Fig. 8 failure), 15 FPS footage upsampled to 30, and lost frame files.

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::camera::{Point, Rendered};
use crate::keypoints::layout::{HAND_LANDMARKS, hand as hl, pose as pl};
use crate::keypoints::{Frame, Layout, Part};

/// Severity of the degradations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Degrade {
    /// Perfect detections with a little landmark noise.
    Clean,
    /// The paper's tank: hands found in ~75% of frames (Holistic) and ~35% (Hands).
    #[default]
    Tank,
    /// Low visibility: fewer detections, more noise, swaps and mis-fits.
    Murky,
    /// Another failure structure: hands lost for a frame or two very often (a detector on the edge of
    /// its confidence threshold), noisier landmarks, frequent short handedness swaps.
    Flicker,
    /// Stirred-up silt: long outages of the pose and both hands, slow tracking drift, long mis-fits,
    /// most footage at 15 FPS.
    Silt,
}

impl Degrade {
    /// Every noise model: the severity ladder (clean, tank, murky), then the two of another structure.
    pub const ALL: [Degrade; 5] = [
        Degrade::Clean,
        Degrade::Tank,
        Degrade::Murky,
        Degrade::Flicker,
        Degrade::Silt,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Degrade::Clean => "clean",
            Degrade::Tank => "tank",
            Degrade::Murky => "murky",
            Degrade::Flicker => "flicker",
            Degrade::Silt => "silt",
        }
    }

    pub fn parse(s: &str) -> Option<Degrade> {
        Degrade::ALL
            .into_iter()
            .find(|d| d.name().eq_ignore_ascii_case(s))
    }
}

/// The knobs of one extractor (Holistic or Hands) at one severity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    /// Per-landmark noise (image widths), pose and hands.
    pub pose_jitter: f64,
    pub hand_jitter: f64,
    /// Slow whole-part tracking wobble (AR(1) offset, stationary std, image widths).
    pub wobble: f64,
    /// Target share of frames with the pose detected, and the mean length of a pose loss (frames).
    pub pose_coverage: f64,
    pub pose_burst: f64,
    /// Target share of frames with each hand detected, and the mean length of a hand loss (frames).
    pub hand_coverage: f64,
    pub hand_burst: f64,
    /// Per-frame chance of a left/right swap starting, and its length range (frames).
    pub swap_rate: f64,
    pub swap_len: (usize, usize),
    /// Per-frame chance of a whole-body mis-fit starting (Holistic only), and its length range.
    pub misfit_rate: f64,
    pub misfit_len: (usize, usize),
    /// Share of clips / recordings shot at 15 FPS and upsampled by frame duplication.
    pub fps15: f64,
    /// Share of clips with one or two frame files missing.
    pub missing_files: f64,
}

impl Profile {
    pub fn new(degrade: Degrade, layout: Layout) -> Profile {
        let hands = layout == Layout::Hands;
        match degrade {
            Degrade::Clean => Profile {
                pose_jitter: 0.0015,
                hand_jitter: 0.001,
                wobble: 0.0,
                pose_coverage: 1.0,
                pose_burst: 1.0,
                hand_coverage: 1.0,
                hand_burst: 1.0,
                swap_rate: 0.0,
                swap_len: (1, 1),
                misfit_rate: 0.0,
                misfit_len: (1, 1),
                fps15: 0.0,
                missing_files: 0.0,
            },
            Degrade::Tank => Profile {
                pose_jitter: 0.003,
                hand_jitter: 0.0025,
                wobble: 0.004,
                pose_coverage: 0.97,
                pose_burst: 5.0,
                hand_coverage: if hands { 0.35 } else { 0.75 },
                hand_burst: if hands { 14.0 } else { 9.0 },
                swap_rate: if hands { 0.008 } else { 0.006 },
                swap_len: (3, 12),
                misfit_rate: if hands { 0.0 } else { 0.008 },
                misfit_len: (6, 20),
                fps15: 0.25,
                missing_files: 0.03,
            },
            Degrade::Murky => Profile {
                pose_jitter: 0.006,
                hand_jitter: 0.005,
                wobble: 0.008,
                pose_coverage: 0.88,
                pose_burst: 8.0,
                hand_coverage: if hands { 0.22 } else { 0.55 },
                hand_burst: if hands { 16.0 } else { 11.0 },
                swap_rate: if hands { 0.01 } else { 0.008 },
                swap_len: (3, 15),
                misfit_rate: if hands { 0.0 } else { 0.012 },
                misfit_len: (6, 24),
                fps15: 0.5,
                missing_files: 0.06,
            },
            Degrade::Flicker => Profile {
                pose_jitter: 0.004,
                hand_jitter: 0.006,
                wobble: 0.002,
                pose_coverage: 0.95,
                pose_burst: 2.0,
                hand_coverage: if hands { 0.4 } else { 0.65 },
                hand_burst: 2.5,
                swap_rate: if hands { 0.03 } else { 0.02 },
                swap_len: (1, 4),
                misfit_rate: if hands { 0.0 } else { 0.004 },
                misfit_len: (3, 8),
                fps15: 0.0,
                missing_files: 0.02,
            },
            Degrade::Silt => Profile {
                pose_jitter: 0.004,
                hand_jitter: 0.004,
                wobble: 0.012,
                pose_coverage: 0.8,
                pose_burst: 25.0,
                hand_coverage: if hands { 0.25 } else { 0.5 },
                hand_burst: if hands { 35.0 } else { 28.0 },
                swap_rate: if hands { 0.004 } else { 0.003 },
                swap_len: (5, 20),
                misfit_rate: if hands { 0.0 } else { 0.015 },
                misfit_len: (10, 30),
                fps15: 0.6,
                missing_files: 0.05,
            },
        }
    }
}

/// Apparent/face-on extent above which a hand is always detectable.
const QUALITY_FULL: f64 = 0.55;

/// Two-state (Gilbert) detection process: stationary share `target` of "found", lost runs of mean
/// length `burst`, so detections come and go in bursts as they do when turbidity or pose hides a hand.
#[derive(Debug, Clone)]
struct Bursty {
    recover: f64,
    fail: f64,
    on: bool,
}

impl Bursty {
    fn new(target: f64, burst: f64, rng: &mut impl Rng) -> Bursty {
        let target = target.clamp(0.0, 1.0);
        if target >= 1.0 {
            return Bursty {
                recover: 1.0,
                fail: 0.0,
                on: true,
            };
        }
        let recover = (1.0 / burst.max(1.0)).min(1.0);
        let fail = if target <= 0.0 {
            1.0
        } else {
            (recover * (1.0 - target) / target).min(1.0)
        };
        Bursty {
            recover,
            fail,
            on: rng.random_bool(target),
        }
    }

    fn step(&mut self, rng: &mut impl Rng) -> bool {
        let was = self.on;
        self.on = if self.on {
            !rng.random_bool(self.fail)
        } else {
            rng.random_bool(self.recover)
        };
        was
    }
}

/// A run of frames during which some event lasts.
#[derive(Debug, Clone, Copy, Default)]
struct Event {
    left: usize,
    side: usize,
    u: f64,
}

impl Event {
    fn step(&mut self, rate: f64, len: (usize, usize), rng: &mut impl Rng) -> bool {
        if self.left == 0 && rate > 0.0 && rng.random_bool(rate.min(1.0)) {
            self.left = rng.random_range(len.0..=len.1.max(len.0));
            self.side = rng.random_range(0..2);
            self.u = rng.random_range(0.3..0.8);
        }
        if self.left > 0 {
            self.left -= 1;
            true
        } else {
            false
        }
    }
}

fn gauss(rng: &mut impl Rng) -> f64 {
    rng.sample::<f64, _>(StandardNormal)
}

/// AR(1) offset with stationary standard deviation `sd`.
#[derive(Debug, Clone, Copy, Default)]
struct Wobble([f64; 2]);

impl Wobble {
    fn step(&mut self, sd: f64, rng: &mut impl Rng) -> [f64; 2] {
        const A: f64 = 0.85;
        let k = sd * (1.0f64 - A * A).sqrt();
        for v in self.0.iter_mut() {
            *v = A * *v + k * gauss(rng);
        }
        self.0
    }
}

fn noisy(points: &[Point], sigma: f64, offset: [f64; 2], rng: &mut impl Rng) -> Vec<f32> {
    let mut out = Vec::with_capacity(points.len() * 3);
    for p in points {
        out.push((p[0] + offset[0] + sigma * gauss(rng)) as f32);
        out.push((p[1] + offset[1] + sigma * gauss(rng)) as f32);
        out.push((p[2] + 2.0 * sigma * gauss(rng)) as f32);
    }
    out
}

/// The Fig. 8 failure: the arm of `side` is fitted onto the torso and a hand is "found" there.
fn misfit(r: &Rendered, side: usize, u: f64) -> ([Point; 33], [Point; HAND_LANDMARKS]) {
    let mut pose = r.pose;
    let (sh, el, wr, hand_pts) = if side == 0 {
        (
            pl::LEFT_SHOULDER,
            pl::LEFT_ELBOW,
            pl::LEFT_WRIST,
            [pl::LEFT_PINKY, pl::LEFT_INDEX, pl::LEFT_THUMB],
        )
    } else {
        (
            pl::RIGHT_SHOULDER,
            pl::RIGHT_ELBOW,
            pl::RIGHT_WRIST,
            [pl::RIGHT_PINKY, pl::RIGHT_INDEX, pl::RIGHT_THUMB],
        )
    };
    let (other_sh, hip) = if side == 0 {
        (pl::RIGHT_SHOULDER, pl::LEFT_HIP)
    } else {
        (pl::LEFT_SHOULDER, pl::RIGHT_HIP)
    };
    let lerp = |a: Point, b: Point, w: f64| {
        [
            a[0] + (b[0] - a[0]) * w,
            a[1] + (b[1] - a[1]) * w,
            a[2] + (b[2] - a[2]) * w,
        ]
    };
    let fake_wrist = lerp(pose[other_sh], pose[hip], u);
    let fake_elbow = lerp(pose[sh], fake_wrist, 0.5);
    let true_wrist = r.hands[side][hl::WRIST];
    let shift = [fake_wrist[0] - true_wrist[0], fake_wrist[1] - true_wrist[1]];
    pose[el] = [fake_elbow[0] + 0.02, fake_elbow[1], fake_elbow[2]];
    pose[wr] = fake_wrist;
    for i in hand_pts {
        let p = pose[i];
        pose[i] = [p[0] + shift[0], p[1] + shift[1], fake_wrist[2]];
    }
    // The hand model, cropped around the wrong wrist, finds a squashed hand lying on the torso.
    let mut hand = r.hands[side];
    for p in hand.iter_mut() {
        let dx = p[0] - true_wrist[0];
        let dy = p[1] - true_wrist[1];
        *p = [fake_wrist[0] + 0.7 * dy, fake_wrist[1] + 0.7 * dx, p[2] * 0.5];
    }
    (pose, hand)
}

/// Run one extractor over a rendered sequence: the frames it would output, in `layout`.
/// `fps15`: duplicate every other frame (footage shot at 15 FPS), phase 0 or 1.
pub fn extract(
    rendered: &[Rendered],
    layout: Layout,
    profile: &Profile,
    fps15: Option<usize>,
    rng: &mut impl Rng,
) -> Vec<Frame> {
    let holistic = layout == Layout::Holistic;
    let mut pose_det = Bursty::new(profile.pose_coverage, profile.pose_burst, rng);
    // Holistic finds hands only where it found the pose, so the hand process is scaled up to land on
    // the target share overall.
    let hand_target = if holistic {
        profile.hand_coverage / profile.pose_coverage.max(1e-3)
    } else {
        profile.hand_coverage
    };
    // Clips differ: some divers face the light, some are in the murk.
    let clip_target = (hand_target + 0.1 * gauss(rng)).clamp(0.02, 1.0);
    let clip_target = if hand_target >= 1.0 { 1.0 } else { clip_target };
    // A foreshortened hand (pointing at the camera, seen edge-on) is found less often; the detection
    // process is scaled so the clip still lands on its share, moving detections to clearer frames.
    let shows = |q: f64| {
        if clip_target >= 1.0 {
            1.0
        } else {
            (q / QUALITY_FULL).min(1.0)
        }
    };
    let mut hand_det: [Bursty; 2] = std::array::from_fn(|side| {
        let mean =
            rendered.iter().map(|r| shows(r.hand_quality[side])).sum::<f64>() / rendered.len().max(1) as f64;
        Bursty::new(clip_target / mean.max(0.2), profile.hand_burst, rng)
    });
    let (mut swap, mut fit) = (Event::default(), Event::default());
    let mut wob = [Wobble::default(); 3];
    let parts = [Part::LeftHand, Part::RightHand];

    let mut out = Vec::with_capacity(rendered.len());
    for r in rendered {
        let mut frame = Frame::empty(layout);
        let pose_on = pose_det.step(rng) && r.pose_visible;
        let hand_on = [hand_det[0].step(rng), hand_det[1].step(rng)];
        let swapped = swap.step(profile.swap_rate, profile.swap_len, rng);
        let misfit_on = holistic && pose_on && fit.step(profile.misfit_rate, profile.misfit_len, rng);
        let offs = [
            wob[0].step(profile.wobble, rng),
            wob[1].step(profile.wobble, rng),
            wob[2].step(profile.wobble, rng),
        ];

        let mut hands: [Option<Vec<f32>>; 2] = [None, None];
        let mut pose = r.pose;
        for side in 0..2 {
            let clear = rng.random_bool(shows(r.hand_quality[side]));
            let found = hand_on[side] && clear && r.hand_visible[side] && (!holistic || pose_on);
            if found {
                hands[side] = Some(noisy(&r.hands[side], profile.hand_jitter, offs[1 + side], rng));
            }
        }
        if misfit_on {
            let (p, h) = misfit(r, fit.side, fit.u);
            pose = p;
            hands[fit.side] = Some(noisy(&h, profile.hand_jitter, offs[1 + fit.side], rng));
        }
        if holistic && pose_on {
            frame.set_part(Part::Pose, &noisy(&pose, profile.pose_jitter, offs[0], rng));
        }
        if swapped {
            hands.swap(0, 1);
        }
        for (side, h) in hands.iter().enumerate() {
            if let Some(v) = h {
                frame.set_part(parts[side], v);
            }
        }
        out.push(frame);
    }
    if let Some(phase) = fps15 {
        for k in 1..out.len() {
            if (k + phase) % 2 == 1 {
                out[k] = out[k - 1].clone();
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn bursty_process_hits_its_share_in_runs() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut b = Bursty::new(0.35, 12.0, &mut rng);
        let states: Vec<bool> = (0..200_000).map(|_| b.step(&mut rng)).collect();
        let share = states.iter().filter(|s| **s).count() as f64 / states.len() as f64;
        assert!((share - 0.35).abs() < 0.02, "share {share}");
        let losses = states.windows(2).filter(|w| w[0] && !w[1]).count() as f64;
        let lost = states.iter().filter(|s| !**s).count() as f64;
        let mean_loss = lost / losses;
        assert!((mean_loss - 12.0).abs() < 1.5, "mean loss run {mean_loss}");
    }

    #[test]
    fn degrade_names_round_trip() {
        for d in Degrade::ALL {
            assert_eq!(Degrade::parse(d.name()), Some(d));
        }
        assert_eq!(Degrade::parse("MURKY"), Some(Degrade::Murky));
        assert_eq!(Degrade::parse("foggy"), None);
    }
}
