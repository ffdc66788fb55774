//! `synth::generate` writes the authors' layout: readable float64 files of the right length, frames
//! numbered from 0 and sequences from 1, manifests, streams; the files hold exactly the in-memory frames.

use std::collections::BTreeSet;
use std::fs;
use std::path::Path;

use diverlink::Gesture;
use diverlink::keypoints::{Frame, Layout, Part};
use diverlink::sdg11::{self, LoadOptions};
use diverlink::synth::{self, Degrade, SynthError, SynthOptions};

fn small(degrade: Degrade) -> SynthOptions {
    SynthOptions {
        seed: 7,
        clips_per_class: 3,
        divers: 3,
        degrade,
        streams: 1,
        stream_secs: (20.0, 20.0),
        ..SynthOptions::default()
    }
}

fn read_f64(path: &Path) -> (Vec<u64>, Vec<f64>) {
    let bytes = fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        npy.dtype(),
        npyz::DType::Plain("<f8".parse().unwrap()),
        "{} is not float64",
        path.display()
    );
    let shape = npy.shape().to_vec();
    (shape, npy.into_vec::<f64>().unwrap())
}

fn numbered(dir: &Path, suffix: &str) -> BTreeSet<usize> {
    fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .map(|n| {
            n.strip_suffix(suffix)
                .unwrap_or(&n)
                .parse::<usize>()
                .unwrap_or_else(|_| panic!("{n} not numbered"))
        })
        .collect()
}

#[test]
fn writes_the_authors_layout_in_both_variants() {
    let dir = tempfile::tempdir().unwrap();
    let opts = SynthOptions {
        degrade: Degrade::Murky,
        clips_per_class: 8,
        ..small(Degrade::Murky)
    };
    let summary = synth::generate(dir.path(), &opts).unwrap();
    assert_eq!(summary.clips, 11 * 8);
    let clips = synth::synth_clips(&opts);

    for (layout, len) in [(Layout::Holistic, 225), (Layout::Hands, 126)] {
        let root = dir.path().join(layout.name());
        let classes: BTreeSet<String> = fs::read_dir(&root)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        let mut expected: BTreeSet<String> = Gesture::SDG11.iter().map(|g| g.name().to_string()).collect();
        expected.insert("manifest.csv".into());
        expected.insert("streams".into());
        assert_eq!(classes, expected);

        let mut missing_seen = 0;
        for clip in &clips {
            let cdir = root.join(clip.gesture.name()).join(clip.seq.to_string());
            let frames = numbered(&cdir, ".npy");
            let want: BTreeSet<usize> = (0..60).filter(|k| !clip.missing(layout).contains(k)).collect();
            assert_eq!(frames, want, "{}", cdir.display());
            missing_seen += 60 - frames.len();
            for k in frames {
                let (shape, values) = read_f64(&cdir.join(format!("{k}.npy")));
                assert_eq!(shape, [len as u64]);
                let frame = Frame::from_values(&values).unwrap();
                assert_eq!(&frame, &clip.frames(layout)[k], "{} frame {k}", cdir.display());
                // Missing parts are all zeros (the authors' convention).
                for part in layout.parts() {
                    if !frame.is_present(*part) {
                        let r = layout.range(*part).unwrap();
                        assert!(values[r].iter().all(|v| *v == 0.0));
                    }
                }
            }
        }
        assert_eq!(
            missing_seen,
            summary.missing_files[(layout == Layout::Hands) as usize]
        );
        for g in Gesture::SDG11 {
            assert_eq!(
                numbered(&root.join(g.name()), ""),
                (1..=8).collect::<BTreeSet<_>>()
            );
        }

        let manifest = fs::read_to_string(root.join("manifest.csv")).unwrap();
        let mut lines = manifest.lines();
        assert_eq!(lines.next(), Some("clip,group"));
        let rows: Vec<&str> = lines.collect();
        assert_eq!(rows.len(), clips.len());
        assert!(rows.contains(&"ASCEND/1,diver01"));
        let groups: BTreeSet<&str> = rows.iter().map(|r| r.split(',').nth(1).unwrap()).collect();
        assert_eq!(groups.len(), 3);

        let (shape, values) = read_f64(&root.join("streams/stream_001.npy"));
        assert_eq!(shape, [600, len as u64]);
        assert_eq!(values.len(), 600 * len);
        let csv = fs::read_to_string(root.join("streams/stream_001.csv")).unwrap();
        assert!(csv.starts_with("start_frame,end_frame,label\n"));
    }
    // Murky loses some frame files on purpose; the set is big enough that some are gone.
    assert!(summary.missing_files[0] + summary.missing_files[1] > 0);
}

#[test]
fn the_sdg11_reader_loads_what_synth_writes() {
    let dir = tempfile::tempdir().unwrap();
    let opts = small(Degrade::Tank);
    synth::generate(dir.path(), &opts).unwrap();
    let clips = synth::synth_clips(&opts);
    for layout in [Layout::Holistic, Layout::Hands] {
        let root = dir.path().join(layout.name());
        let ds = sdg11::load(&root, &LoadOptions::default()).unwrap();
        assert_eq!(ds.layout, layout);
        assert_eq!(ds.clips.len(), clips.len());
        for c in &ds.clips {
            let ours = clips.iter().find(|s| s.rel_path() == c.path).unwrap();
            assert_eq!(c.label, ours.gesture);
            assert_eq!(c.group.as_deref(), Some(synth::group_name(ours.diver).as_str()));
            assert_eq!(c.frames.len(), 60);
            if ours.missing(layout).is_empty() {
                assert_eq!(c.frames, ours.frames(layout), "{}", c.path);
            }
        }
        let rec = sdg11::read_recording(
            &root.join("streams/stream_001.npy"),
            &root.join("streams/stream_001.csv"),
        )
        .unwrap();
        assert_eq!(rec.frames.len(), 600);
        assert_eq!(rec.segments.first().map(|s| s.start), Some(0));
        assert_eq!(rec.segments.last().map(|s| s.end), Some(600));
    }
}

#[test]
fn refuses_to_mix_with_an_existing_set_unless_forced() {
    let dir = tempfile::tempdir().unwrap();
    let opts = SynthOptions {
        clips_per_class: 2,
        streams: 0,
        ..small(Degrade::Clean)
    };
    synth::generate(dir.path(), &opts).unwrap();
    let err = synth::generate(dir.path(), &opts).unwrap_err();
    assert!(matches!(err, SynthError::NotEmpty(_)), "{err}");
    assert!(err.to_string().contains("--force"));
    // A smaller set with --force leaves nothing of the bigger one behind.
    let smaller = SynthOptions {
        clips_per_class: 1,
        overwrite: true,
        ..opts
    };
    synth::generate(dir.path(), &smaller).unwrap();
    assert!(!dir.path().join("holistic/ASCEND/2").exists());
    assert!(dir.path().join("holistic/ASCEND/1/0.npy").exists());
}

#[test]
fn bad_options_are_named() {
    let dir = tempfile::tempdir().unwrap();
    for (opts, field) in [
        (
            SynthOptions {
                clips_per_class: 0,
                ..SynthOptions::default()
            },
            "clips_per_class",
        ),
        (
            SynthOptions {
                divers: 0,
                ..SynthOptions::default()
            },
            "divers",
        ),
        (
            SynthOptions {
                stream_secs: (90.0, 30.0),
                ..SynthOptions::default()
            },
            "stream_secs",
        ),
        (
            SynthOptions {
                classes: vec![Gesture::None],
                ..SynthOptions::default()
            },
            "classes",
        ),
    ] {
        let err = synth::generate(dir.path(), &opts).unwrap_err();
        assert!(err.to_string().contains(field), "{err}");
    }
    assert!(!dir.path().join("holistic").exists());
}

#[test]
fn hands_variant_is_the_same_clip_without_pose() {
    let opts = small(Degrade::Clean);
    let clip = synth::clip(&opts, Gesture::Okay, 2);
    for (h, s) in clip.holistic.iter().zip(&clip.hands) {
        assert!(h.is_present(Part::Pose));
        assert!(!s.is_present(Part::Pose));
        // Clean detections of the same kinematics: the hands agree up to the landmark noise.
        if let (Some(a), Some(b)) = (h.part(Part::RightHand), s.part(Part::RightHand)) {
            let worst = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
            assert!(worst < 0.02, "right hands differ by {worst}");
        }
    }
}
