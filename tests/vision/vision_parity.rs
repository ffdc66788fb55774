//! Parity with MediaPipe Python 0.10.18 on real photographs (static-image mode, model_complexity=1):
//! same presence decisions, mean landmark error within 1 px for hands and 2 px for the pose at the
//! image's resolution. Reference values: tests/fixtures/vision/reference.json, made by
//! scripts/vision/mediapipe_reference.py. Needs `bash scripts/setup-vision.sh` (models and photographs)
//! and ORT_DYLIB_PATH; fails, never skips, without them.

use crate::vision_common;

use diverlink::vision::{Hands, Holistic, PipelineOptions, to_rgb};
use opencv::core::Mat;
use opencv::prelude::*;
use serde_json::Value;
use sha2::{Digest, Sha256};
use vision_common::{fixtures, load_image, model_dir, read_json};

/// Landmarks as (x, y) in normalised image coordinates.
type Points = Vec<[f64; 2]>;

const HAND_TOLERANCE_PX: f64 = 1.0;
const POSE_TOLERANCE_PX: f64 = 2.0;

fn options() -> PipelineOptions {
    PipelineOptions {
        model_dir: model_dir(),
        static_image_mode: true,
        ..PipelineOptions::default()
    }
}

fn points(v: &Value) -> Option<Points> {
    v.as_array().map(|rows| {
        rows.iter()
            .map(|r| [r[0].as_f64().expect("x"), r[1].as_f64().expect("y")])
            .collect()
    })
}

/// Mean and max distance in pixels between two landmark sets.
fn pixel_error(ours: &[[f64; 2]], theirs: &[[f64; 2]], w: f64, h: f64) -> (f64, f64) {
    assert_eq!(ours.len(), theirs.len());
    let d: Vec<f64> = ours
        .iter()
        .zip(theirs)
        .map(|(a, b)| ((a[0] - b[0]) * w).hypot((a[1] - b[1]) * h))
        .collect();
    (
        d.iter().sum::<f64>() / d.len() as f64,
        d.iter().cloned().fold(0.0, f64::max),
    )
}

struct Case {
    name: String,
    rgb: Mat,
    w: f64,
    h: f64,
    reference: Value,
}

fn cases() -> Vec<Case> {
    let reference = read_json(&fixtures().join("reference.json"));
    let mut out = Vec::new();
    for r in reference["images"].as_array().expect("images") {
        let name = r["name"].as_str().expect("name").to_string();
        let bgr = load_image(&name);
        let mut rgb = Mat::default();
        to_rgb(&bgr, &mut rgb).expect("rgb");
        let digest = hex(&Sha256::digest(rgb.data_bytes().expect("bytes")));
        assert_eq!(
            digest,
            r["rgb_sha256"].as_str().expect("rgb_sha256"),
            "{name}: the decoded pixels differ from the ones MediaPipe saw (image decoder difference), so \
             landmarks cannot be compared"
        );
        let (w, h) = (rgb.cols() as f64, rgb.rows() as f64);
        out.push(Case {
            name,
            rgb,
            w,
            h,
            reference: r.clone(),
        });
    }
    out
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn holistic_matches_mediapipe() {
    let mut holistic = Holistic::new(options()).expect("holistic");
    let mut failures = Vec::new();
    for case in cases() {
        let ex = holistic.process_rgb(&case.rgb, 0.0).expect("process");
        let reference = &case.reference["holistic"];
        let ours_pose = ex
            .pose
            .as_ref()
            .map(|p| p.iter().map(|l| [l.x as f64, l.y as f64]).collect::<Vec<_>>());
        let parts: [(&str, Option<Points>, f64); 3] = [
            ("pose", ours_pose, POSE_TOLERANCE_PX),
            (
                "left_hand",
                ex.hands[0]
                    .as_ref()
                    .map(|h| h.landmarks.iter().map(|p| [p[0] as f64, p[1] as f64]).collect()),
                HAND_TOLERANCE_PX,
            ),
            (
                "right_hand",
                ex.hands[1]
                    .as_ref()
                    .map(|h| h.landmarks.iter().map(|p| [p[0] as f64, p[1] as f64]).collect()),
                HAND_TOLERANCE_PX,
            ),
        ];
        for (part, ours, tol) in parts {
            let theirs = points(&reference[part]);
            match (&ours, &theirs) {
                (Some(o), Some(t)) => {
                    let (mean, max) = pixel_error(o, t, case.w, case.h);
                    println!(
                        "{} holistic {part}: mean {mean:.3} px, max {max:.3} px",
                        case.name
                    );
                    if mean > tol {
                        failures.push(format!(
                            "{} {part}: mean error {mean:.2} px > {tol} px",
                            case.name
                        ));
                    }
                }
                (None, None) => println!("{} holistic {part}: absent in both", case.name),
                _ => failures.push(format!(
                    "{} {part}: presence differs (ours {}, MediaPipe {})",
                    case.name,
                    ours.is_some(),
                    theirs.is_some()
                )),
            }
        }
    }
    assert!(
        failures.is_empty(),
        "Holistic parity failures:\n{}",
        failures.join("\n")
    );
}

#[test]
fn hands_match_mediapipe() {
    let mut hands = Hands::new(options()).expect("hands");
    let mut failures = Vec::new();
    for case in cases() {
        let found = hands.detect_hands(&case.rgb).expect("hands");
        let theirs = case.reference["hands"].as_array().expect("hands").clone();
        let label = |p: f32| if p > 0.5 { "Left" } else { "Right" };
        let ours_labels: Vec<&str> = found.iter().map(|h| label(h.handedness_left)).collect();
        let their_labels: Vec<&str> = theirs
            .iter()
            .map(|h| h["label"].as_str().expect("label"))
            .collect();
        let (mut a, mut b) = (ours_labels.clone(), their_labels.clone());
        a.sort();
        b.sort();
        if a != b {
            failures.push(format!(
                "{}: hands {ours_labels:?} vs MediaPipe {their_labels:?}",
                case.name
            ));
            continue;
        }
        for t in &theirs {
            let tl = t["label"].as_str().expect("label");
            let tp = points(&t["landmarks"]).expect("landmarks");
            // Same label: pick the nearest of ours (two hands may share a label).
            let best = found
                .iter()
                .filter(|h| label(h.handedness_left) == tl)
                .map(|h| {
                    let o: Vec<[f64; 2]> = h.landmarks.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
                    pixel_error(&o, &tp, case.w, case.h)
                })
                .min_by(|x, y| x.0.total_cmp(&y.0))
                .expect("a hand with this label");
            println!(
                "{} hands {tl}: mean {:.3} px, max {:.3} px",
                case.name, best.0, best.1
            );
            if best.0 > HAND_TOLERANCE_PX {
                failures.push(format!(
                    "{} {tl} hand: mean error {:.2} px > {HAND_TOLERANCE_PX} px",
                    case.name, best.0
                ));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "Hands parity failures:\n{}",
        failures.join("\n")
    );
}

/// The two hands of a Holistic frame run on two threads by default. That must change the time only: in
/// video mode (tracking, smoothing), over frames of a drifting picture of a man with both hands visible,
/// the parallel and the one-after-the-other extractor give bit-identical frames.
#[test]
fn holistic_parallel_hands_match_sequential_hands() {
    let case = cases()
        .into_iter()
        .find(|c| c.name == "bus_man")
        .expect("bus_man photograph");
    let video = |parallel_hands: bool| PipelineOptions {
        model_dir: model_dir(),
        smoothing: Some(diverlink::vision::smoothing::OneEuroParams::MEDIAPIPE_POSE),
        parallel_hands,
        ..PipelineOptions::default()
    };
    let mut parallel = Holistic::new(video(true)).expect("holistic");
    let mut sequential = Holistic::new(video(false)).expect("holistic");
    let mut both_hands = 0;
    for i in 0..12 {
        // A small drift so that tracking, not detection, finds the hands after the first frame.
        let shift = opencv::core::Mat::from_slice_2d(&[[1.0f64, 0.0, i as f64], [0.0, 1.0, 0.5 * i as f64]])
            .expect("matrix");
        let mut frame = Mat::default();
        opencv::imgproc::warp_affine(
            &case.rgb,
            &mut frame,
            &shift,
            case.rgb.size().expect("size"),
            opencv::imgproc::INTER_LINEAR,
            opencv::core::BORDER_REPLICATE,
            opencv::core::Scalar::default(),
        )
        .expect("warp");
        let t = i as f64 / 30.0;
        let a = parallel.process_rgb(&frame, t).expect("parallel");
        let b = sequential.process_rgb(&frame, t).expect("sequential");
        assert_eq!(
            a.frame, b.frame,
            "frame {i}: parallel and sequential hands differ"
        );
        both_hands += (a.hands[0].is_some() && a.hands[1].is_some()) as usize;
    }
    assert!(
        both_hands >= 10,
        "both hands found on {both_hands} of 12 frames: the parallel path was hardly exercised"
    );
}
