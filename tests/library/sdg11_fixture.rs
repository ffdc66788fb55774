//! The committed fixture (written by numpy, scripts/make_sdg11_fixture.py): the authors' exact layout.

use crate::sdg11_common;

use diverlink::gesture::Gesture;
use diverlink::keypoints::{Frame, FrameError, Layout, Part};
use diverlink::sdg11::npy::read_npy;
use diverlink::sdg11::{LengthPolicy, LoadOptions, Sdg11Error, load};
use sdg11_common::fixture_root;

fn lenient() -> LoadOptions {
    LoadOptions {
        lenient: true,
        ..LoadOptions::default()
    }
}

#[test]
fn strict_load_names_the_broken_file() {
    let err = load(&fixture_root().join("holistic"), &LoadOptions::default()).unwrap_err();
    assert!(matches!(err, Sdg11Error::Truncated { .. }), "{err}");
    assert_eq!(err.path(), "YOU/1/4.npy");
    assert!(err.to_string().starts_with("YOU/1/4.npy: truncated"), "{err}");
}

#[test]
fn lenient_load_reads_the_rest() {
    let ds = load(&fixture_root().join("holistic"), &lenient()).unwrap();
    assert_eq!(ds.layout, Layout::Holistic);
    let labels: Vec<(Gesture, &str)> = ds.clips.iter().map(|c| (c.label, c.path.as_str())).collect();
    // Sorted by class index: ASCEND, STOP, LEFT (the older folder name ToLeft).
    assert_eq!(
        labels,
        [
            (Gesture::Ascend, "ASCEND/1"),
            (Gesture::Stop, "STOP/1"),
            (Gesture::Left, "ToLeft/1")
        ]
    );
    assert!(ds.clips.iter().all(|c| c.frames.len() == 60));
    assert_eq!(ds.report.filled_gaps, 1);
    assert_eq!(ds.report.resized_clips, 1);
    assert_eq!(ds.report.rejected.len(), 1);
    assert_eq!(ds.report.rejected[0].path, "YOU/1/4.npy");
    assert!(
        ds.report.rejected[0].reason.contains("YOU/1 skipped"),
        "{:?}",
        ds.report.rejected
    );
    let groups: Vec<Option<&str>> = ds.clips.iter().map(|c| c.group.as_deref()).collect();
    assert_eq!(groups, [Some("diver1"), Some("diver1"), Some("diver2")]);
}

#[test]
fn zero_filled_hands_are_missing_and_gap_is_carried_forward() {
    let root = fixture_root().join("holistic");
    let ds = load(&root, &lenient()).unwrap();
    let ascend = &ds.clips[0];
    for (t, f) in ascend.frames.iter().enumerate() {
        let hands_seen = !(20..35).contains(&t);
        assert_eq!(f.is_present(Part::LeftHand), hands_seen, "frame {t}");
        assert_eq!(f.is_present(Part::RightHand), hands_seen, "frame {t}");
        assert!(f.is_present(Part::Pose));
    }
    // Values are the file's values (float64 -> f32).
    let raw = read_npy(&root.join("ASCEND/1/7.npy"), "ASCEND/1/7.npy").unwrap();
    assert_eq!(ascend.frames[7], Frame::from_values(&raw.data).unwrap());

    let stop = &ds.clips[1];
    assert!(
        stop.frames
            .iter()
            .all(|f| !f.is_present(Part::LeftHand) && f.is_present(Part::RightHand))
    );
    assert_eq!(
        stop.frames[17], stop.frames[16],
        "missing 17.npy carries 16.npy forward"
    );
    assert_ne!(stop.frames[18], stop.frames[16]);
}

#[test]
fn thirty_frame_clip_follows_the_length_policy() {
    let root = fixture_root().join("holistic");
    let keep = load(
        &root,
        &LoadOptions {
            length_policy: LengthPolicy::Keep,
            ..lenient()
        },
    )
    .unwrap();
    assert_eq!(keep.clips[2].frames.len(), 30);
    assert_eq!(keep.report.resized_clips, 0);
    let pad = load(
        &root,
        &LoadOptions {
            length_policy: LengthPolicy::Pad,
            ..lenient()
        },
    )
    .unwrap();
    assert_eq!(pad.clips[2].frames[..30], keep.clips[2].frames[..]);
    assert!(pad.clips[2].frames[30..].iter().all(Frame::is_empty));
    let resampled = load(&root, &lenient()).unwrap();
    assert_eq!(resampled.clips[2].frames[0], keep.clips[2].frames[0]);
    assert_eq!(resampled.clips[2].frames[59], keep.clips[2].frames[29]);
    let crop = load(
        &root,
        &LoadOptions {
            length_policy: LengthPolicy::Crop,
            ..lenient()
        },
    )
    .unwrap();
    assert_eq!(crop.clips.len(), 2);
    assert!(
        crop.report
            .rejected
            .iter()
            .any(|r| r.path == "ToLeft/1" && r.reason.contains("30 frames"))
    );
}

fn variant(name: &str) -> Vec<f64> {
    read_npy(&fixture_root().join("npy").join(name), name)
        .unwrap_or_else(|e| panic!("{e}"))
        .data
}

#[test]
fn numpy_format_variants_read_the_same() {
    let base = variant("f8_le_v1.npy");
    assert_eq!(base.len(), 225);
    for name in ["f8_be.npy", "f8_v2.npy", "f8_v3.npy"] {
        assert_eq!(variant(name), base, "{name}");
    }
    for name in ["f4_le.npy", "f4_be.npy"] {
        let v = variant(name);
        assert!(v.iter().zip(&base).all(|(a, b)| (a - b).abs() < 1e-6), "{name}");
        assert!(
            v.iter().zip(&base).any(|(a, b)| a != b),
            "{name} really is float32"
        );
    }
    let c = read_npy(&fixture_root().join("npy/clip_c.npy"), "c").unwrap();
    let f = read_npy(&fixture_root().join("npy/clip_fortran.npy"), "f").unwrap();
    assert_eq!(c.shape, [4, 225]);
    assert_eq!(f, c, "Fortran order is reordered to C order");
    let hands = Frame::from_values(&variant("hands.npy")).unwrap();
    assert_eq!(hands.layout(), Layout::Hands);
    let nan = Frame::from_values(&variant("nan_right_hand.npy")).unwrap();
    assert!(!nan.is_present(Part::RightHand) && nan.is_present(Part::LeftHand));
}

#[test]
fn numpy_written_defects_are_named() {
    let dir = fixture_root().join("npy");
    for name in ["int64.npy", "complex128.npy", "object.npy"] {
        let e = read_npy(&dir.join(name), name).unwrap_err();
        assert!(matches!(e, Sdg11Error::Dtype { .. }), "{name}: {e}");
        assert!(
            e.to_string().starts_with(name) && e.to_string().contains("float64"),
            "{e}"
        );
    }
    assert!(matches!(
        Frame::from_values(&variant("inf.npy")),
        Err(FrameError::Infinite { index: 5, .. })
    ));
    assert!(matches!(
        Frame::from_values(&variant("partly_nan_left.npy")),
        Err(FrameError::PartlyNan {
            part: "left_hand",
            nan: 10,
            ..
        })
    ));
}

/// The numpy defect files placed as frames of a tree: each gets an error naming the file.
#[test]
fn numpy_defects_inside_a_tree() {
    let cases = [
        ("square.npy", "shape [15, 15]"),
        ("len100.npy", "shape [100]"),
        ("inf.npy", "infinite"),
        ("partly_nan_left.npy", "left_hand has 10 NaN"),
        ("int64.npy", "dtype"),
    ];
    for (name, needle) in cases {
        let tmp = tempfile::tempdir().unwrap();
        sdg11_common::write_class(tmp.path(), "ASCEND", 2, 3, Layout::Holistic);
        std::fs::copy(
            fixture_root().join("npy").join(name),
            tmp.path().join("ASCEND/2/1.npy"),
        )
        .unwrap();
        let e = load(tmp.path(), &LoadOptions::default()).unwrap_err();
        assert_eq!(e.path(), "ASCEND/2/1.npy", "{name}: {e}");
        assert!(e.to_string().contains(needle), "{name}: {e}");
        let ds = load(tmp.path(), &lenient()).unwrap();
        assert_eq!(ds.clips.len(), 1);
        assert_eq!(ds.report.rejected[0].path, "ASCEND/2/1.npy");
    }
}
