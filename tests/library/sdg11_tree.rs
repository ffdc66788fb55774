//! Valid trees written into temporary folders: ordering, file variants, clip arrays, streams, manifest,
//! splits and augmentation over loaded data.

use crate::sdg11_common;

use std::collections::HashSet;

use diverlink::gesture::Gesture;
use diverlink::keypoints::{Frame, Layout, Part};
use diverlink::sdg11::augment::Augment;
use diverlink::sdg11::write::{write_array_npy, write_clip_frames, write_manifest, write_recording};
use diverlink::sdg11::{LoadOptions, Recording, Segment, load, read_recording, split};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sdg11_common::*;

#[test]
fn frames_are_sorted_numerically_not_lexically() {
    let tmp = tempfile::tempdir().unwrap();
    let frames: Vec<Frame> = (0..12).map(frame).collect();
    write_clip_frames(&tmp.path().join("ASCEND/1"), &frames).unwrap();
    let opts = LoadOptions {
        target_len: 12,
        ..LoadOptions::default()
    };
    let ds = load(tmp.path(), &opts).unwrap();
    // Lexical order would put 10.npy and 11.npy right after 1.npy.
    assert_eq!(ds.clips[0].frames, frames);
    assert_eq!(ds.report.resized_clips, 0);
}

#[test]
fn sequences_sorted_numerically_and_classes_by_index() {
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "LEVEL", 11, 2, Layout::Holistic);
    write_class(tmp.path(), "ASCEND", 2, 2, Layout::Holistic);
    write_class(tmp.path(), "BUDDYUP", 1, 2, Layout::Holistic);
    let ds = load(tmp.path(), &LoadOptions::default()).unwrap();
    let paths: Vec<&str> = ds.clips.iter().map(|c| c.path.as_str()).collect();
    assert_eq!(&paths[..4], ["ASCEND/1", "ASCEND/2", "BUDDYUP/1", "LEVEL/1"]);
    assert_eq!(paths[4], "LEVEL/2");
    assert_eq!(paths[13], "LEVEL/11");
    assert_eq!(ds.clips[2].label, Gesture::BuddyUp);
    // Parallel loading is deterministic.
    let again = load(tmp.path(), &LoadOptions::default()).unwrap();
    assert_eq!(ds.clips, again.clips);
}

#[test]
fn missing_first_and_middle_frames_are_filled_and_counted() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("STOP/3");
    write_clip_frames(&dir, &(0..60).map(frame).collect::<Vec<_>>()).unwrap();
    for gone in [0, 30, 31] {
        std::fs::remove_file(dir.join(format!("{gone}.npy"))).unwrap();
    }
    let ds = load(tmp.path(), &LoadOptions::default()).unwrap();
    let c = &ds.clips[0].frames;
    assert_eq!(ds.report.filled_gaps, 3);
    assert_eq!(c[0], frame(1), "a leading gap takes the first frame that exists");
    assert_eq!(c[30], frame(29));
    assert_eq!(c[31], frame(29));
    assert_eq!(c[32], frame(32));
    assert!(
        ds.report
            .warnings
            .iter()
            .any(|w| w.starts_with("STOP/3: 3 missing"))
    );
}

#[test]
fn float32_big_endian_and_v2_v3_files_in_a_tree() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ME/1");
    let v = holistic(0);
    let f32_be: Vec<u8> = v.iter().flat_map(|x| (*x as f32).to_be_bytes()).collect();
    let f64_be: Vec<u8> = v.iter().flat_map(|x| x.to_be_bytes()).collect();
    write_bytes(&dir.join("0.npy"), &npy_bytes(1, &dict(">f4", "(225,)"), &f32_be));
    write_bytes(&dir.join("1.npy"), &npy_bytes(2, &dict(">f8", "(225,)"), &f64_be));
    write_bytes(
        &dir.join("2.npy"),
        &npy_bytes(3, &dict("<f8", "(1, 225)"), &f64_le(&v)),
    );
    let opts = LoadOptions {
        target_len: 3,
        ..LoadOptions::default()
    };
    let ds = load(tmp.path(), &opts).unwrap();
    let c = &ds.clips[0].frames;
    assert_eq!(c[1], c[2]);
    assert_eq!(
        c[0],
        Frame::from_values(&v).unwrap(),
        "f32 values equal after rounding to f32"
    );
}

#[test]
fn clip_arrays_and_hands_layout() {
    let tmp = tempfile::tempdir().unwrap();
    let frames: Vec<Frame> = (0..30).map(|t| frame(t).to_hands()).collect();
    std::fs::create_dir_all(tmp.path().join("OKAY")).unwrap();
    write_array_npy(&tmp.path().join("OKAY/1.npy"), &frames).unwrap();
    write_class(tmp.path(), "OK", 1, 60, Layout::Hands);
    let ds = load(tmp.path(), &LoadOptions::default()).unwrap();
    assert_eq!(ds.layout, Layout::Hands);
    assert_eq!(ds.clips.len(), 2);
    assert!(
        ds.clips
            .iter()
            .all(|c| c.label == Gesture::Okay && c.frames.len() == 60)
    );
    let from_array = ds.clips.iter().find(|c| c.path == "OKAY/1.npy").unwrap();
    assert_eq!(from_array.frames[0], frames[0]);
    assert_eq!(from_array.frames[59], frames[29]);
    assert!(!from_array.frames[10].is_present(Part::Pose));
}

fn recording(n: usize) -> Recording {
    let mut frames: Vec<Frame> = (0..n).map(frame).collect();
    for f in &mut frames[40..60] {
        f.clear_part(Part::LeftHand);
    }
    let segments = vec![
        Segment {
            start: 0,
            end: 30,
            label: Gesture::None,
        },
        Segment {
            start: 30,
            end: 90,
            label: Gesture::Ascend,
        },
        Segment {
            start: 100,
            end: 160,
            label: Gesture::FollowMe,
        },
    ];
    Recording {
        name: "dive1".into(),
        frames,
        fps: 30.0,
        segments,
    }
}

#[test]
fn streams_round_trip() {
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 1, 60, Layout::Holistic);
    let rec = recording(200);
    write_recording(&tmp.path().join("streams"), &rec).unwrap();
    let ds = load(tmp.path(), &LoadOptions::default()).unwrap();
    assert_eq!(ds.recordings, vec![rec.clone()]);
    let direct = read_recording(
        &tmp.path().join("streams/dive1.npy"),
        &tmp.path().join("streams/dive1.csv"),
    )
    .unwrap();
    assert_eq!(direct, rec);
    // streams/ alone is a valid root too.
    let only = tempfile::tempdir().unwrap();
    write_recording(&only.path().join("streams"), &rec).unwrap();
    let ds = load(only.path(), &LoadOptions::default()).unwrap();
    assert!(ds.clips.is_empty());
    assert_eq!(ds.recordings.len(), 1);
}

#[test]
fn manifest_groups_drive_the_grouped_split() {
    let tmp = tempfile::tempdir().unwrap();
    let mut rows = Vec::new();
    for class in ["ASCEND", "STOP", "YOU"] {
        write_class(tmp.path(), class, 10, 4, Layout::Holistic);
        for seq in 1..=10 {
            rows.push((format!("{class}/{seq}"), format!("diver{}", seq % 5)));
        }
    }
    write_manifest(&tmp.path().join("manifest.csv"), &rows).unwrap();
    let ds = load(
        tmp.path(),
        &LoadOptions {
            target_len: 4,
            ..LoadOptions::default()
        },
    )
    .unwrap();
    assert!(ds.clips.iter().all(|c| c.group.is_some()));
    for seed in 0..10 {
        let s = split::grouped(&ds.clips, 0.2, seed);
        let test: HashSet<_> = s.test.iter().map(|i| ds.clips[*i].group.clone()).collect();
        let train: HashSet<_> = s.train.iter().map(|i| ds.clips[*i].group.clone()).collect();
        assert!(test.is_disjoint(&train));
        assert_eq!(s.test.len() + s.train.len(), 30);
        assert_eq!(s.test.len(), 6);
    }
    let st = split::stratified(&ds.clips, 0.2, 42);
    assert_eq!(st.test.len(), 6);
    for class in [Gesture::Ascend, Gesture::Stop, Gesture::You] {
        assert_eq!(st.test.iter().filter(|i| ds.clips[**i].label == class).count(), 2);
    }
}

#[test]
fn augmentation_of_a_loaded_clip_keeps_missing_hands_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let frames: Vec<Frame> = (0..60)
        .map(|t| if t % 2 == 0 { pose_only(t) } else { frame(t) })
        .collect();
    write_clip_frames(&tmp.path().join("DESCEND/1"), &frames).unwrap();
    let ds = load(tmp.path(), &LoadOptions::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for aug in [Augment::paper(), Augment::underwater()] {
        let out = aug.apply(&ds.clips[0].frames, &mut rng);
        assert_eq!(out.len(), 60);
        let before = ds.clips[0]
            .frames
            .iter()
            .filter(|f| f.is_present(Part::RightHand))
            .count();
        let after = out.iter().filter(|f| f.is_present(Part::RightHand)).count();
        // Warping may shift which frame shows a hand, but never create detections from nothing.
        assert!(after <= before + 6, "{before} -> {after}");
        for f in &out {
            if !f.is_present(Part::RightHand) {
                assert!(f.values()[162..].iter().all(|v| *v == 0.0));
            }
        }
    }
}
