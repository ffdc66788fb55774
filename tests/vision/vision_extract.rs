//! `diverlink extract` end to end on real video: a short MP4 made from a parity photograph, a corrupt
//! file and a non-class folder; checks the SDG11 layout, the .npy format and the skip report. Also
//! writes an annotated video and reads it back. Needs `bash scripts/setup-vision.sh`.

use crate::vision_common;

use std::path::Path;

use diverlink::keypoints::{Frame, Part};
use diverlink::vision::{
    AnnotatedWriter, Annotation, ExtractOptions, Mode, PipelineOptions, draw_annotation, extract_folder,
    source::{FrameSource, SourceSpec},
};
use opencv::core::Mat;
use opencv::prelude::*;
use vision_common::{model_dir, write_drifting_video};

const FRAMES: usize = 8;

fn read_npy(path: &Path) -> (Vec<u64>, Vec<f64>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let npy = npyz::NpyFile::new(&bytes[..]).expect("npy header");
    let shape = npy.shape().to_vec();
    assert_eq!(
        npy.dtype(),
        npyz::DType::Plain("<f8".parse().unwrap()),
        "{}: float64",
        path.display()
    );
    (shape, npy.into_vec::<f64>().expect("f64 data"))
}

#[test]
fn extract_writes_the_sdg11_layout_and_skips_bad_videos() {
    let models = model_dir();
    let tmp = tempfile::tempdir().expect("tmp");
    let input = tmp.path().join("in");
    std::fs::create_dir_all(input.join("ASCEND")).unwrap();
    std::fs::create_dir_all(input.join("STOP")).unwrap();
    std::fs::create_dir_all(input.join("holiday")).unwrap();
    write_drifting_video(&input.join("ASCEND/ASCEND_TANK-LOWVIZ_front_ab12.mp4"), FRAMES);
    std::fs::write(input.join("STOP/STOP_SEA_left_00.mp4"), b"this is not a video").unwrap();
    let out = tmp.path().join("out");

    for (mode, len) in [(Mode::Holistic, 225usize), (Mode::Hands, 126)] {
        let opts = ExtractOptions {
            mode,
            pipeline: PipelineOptions {
                model_dir: models.clone(),
                ..PipelineOptions::default()
            },
            progress: diverlink::progress::Progress::silent(),
        };
        let dir = out.join(format!("{mode:?}"));
        let report = extract_folder(&input, &dir, &opts).expect("extract");
        assert_eq!(report.videos.len(), 1, "{report:?}");
        assert_eq!(report.videos[0].clip, "ASCEND/1");
        assert_eq!(report.videos[0].frames, FRAMES as u64);
        assert_eq!(report.skipped.len(), 1);
        assert!(
            report.skipped[0].0.ends_with("STOP/STOP_SEA_left_00.mp4"),
            "{:?}",
            report.skipped
        );
        assert!(
            report.ignored.iter().any(|i| i.starts_with("holiday/")),
            "{:?}",
            report.ignored
        );
        assert!(!dir.join("STOP").exists(), "no folder for a skipped video");
        let manifest = std::fs::read_to_string(dir.join("manifest.csv")).unwrap();
        assert_eq!(manifest, "clip,group\nASCEND/1,TANK-LOWVIZ\n");
        let mut hands_seen = 0;
        for f in 0..FRAMES {
            let (shape, values) = read_npy(&dir.join(format!("ASCEND/1/{f}.npy")));
            assert_eq!(shape, vec![len as u64]);
            let frame = Frame::from_values(&values).expect("valid frame");
            if mode == Mode::Holistic {
                assert!(frame.is_present(Part::Pose), "frame {f}: pose");
            }
            hands_seen +=
                frame.is_present(Part::LeftHand) as usize + frame.is_present(Part::RightHand) as usize;
        }
        assert!(
            hands_seen >= FRAMES,
            "{mode:?}: hands found {hands_seen} times in {FRAMES} frames"
        );
        assert!(!dir.join(format!("ASCEND/1/{FRAMES}.npy")).exists());
    }
}

#[test]
fn annotated_video_round_trips() {
    let tmp = tempfile::tempdir().expect("tmp");
    let path = tmp.path().join("annotated.mp4");
    let mut frame = Frame::empty(diverlink::Layout::Holistic);
    let hand: Vec<f32> = (0..21).flat_map(|i| [0.3 + 0.01 * i as f32, 0.5, 0.0]).collect();
    frame.set_part(Part::LeftHand, &hand);
    let probs = [("ASCEND", 0.7f32), ("STOP", 0.2), ("NONE", 0.1)];
    let mut writer = AnnotatedWriter::create(&path, 15.0, 320, 240).expect("writer");
    for _ in 0..5 {
        let mut img =
            Mat::new_rows_cols_with_default(240, 320, opencv::core::CV_8UC3, opencv::core::Scalar::all(90.0))
                .expect("mat");
        let a = Annotation {
            frame: Some(&frame),
            probabilities: &probs,
            decision: Some(("ASCEND", 0.7)),
            mission_state: Some("Hover"),
            status: Some("neutral"),
        };
        draw_annotation(&mut img, &a).expect("draw");
        writer.write(&img).expect("write");
    }
    writer.finish().expect("finish");
    let mut src = FrameSource::open(SourceSpec::File(path.clone())).expect("reopen");
    let mut m = Mat::default();
    let mut n = 0;
    while src.read(&mut m).expect("read").is_some() {
        assert_eq!((m.cols(), m.rows()), (320, 240));
        n += 1;
    }
    assert_eq!(n, 5);
}
