//! Keypoints to replay as one stream (`diverlink run --source`, `examples/keypoints_to_mavlink.rs`): a
//! recording `streams/<name>.npy` (with its `<name>.csv` when present), a bare `(N, F)` array, or one
//! clip folder of `<frame>.npy` files. Read by the same readers as a data tree, so a clip folder with a
//! missing frame has the gap filled as [`load()`](super::load) fills it.

use std::path::{Path, PathBuf};

use super::clip::{Job, Source, frames_from_rows, read_clip};
use super::npy::read_npy;
use super::{LoadOptions, STREAM_FPS, Sdg11Error, Segment, read_recording};
use crate::gesture::Gesture;
use crate::keypoints::Frame;

/// Frames to replay in order, at `fps`.
#[derive(Debug, Clone, PartialEq)]
pub struct Keypoints {
    pub name: String,
    pub frames: Vec<Frame>,
    pub fps: f64,
    /// Ground truth, when the recording has its `.csv`.
    pub segments: Vec<Segment>,
    /// Frames a clip folder lacked, filled from their neighbours.
    pub filled: usize,
}

impl Keypoints {
    /// Read `path`: a clip folder, or a `.npy` recording (its `.csv` beside it is read when present).
    pub fn read(path: &Path) -> Result<Keypoints, Sdg11Error> {
        let rel = path.display().to_string();
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        if path.is_dir() {
            let job = Job {
                label: Gesture::None,
                folder: String::new(),
                seq: 0,
                rel,
                abs: PathBuf::from(path),
                source: Source::Frames,
            };
            let clip = read_clip(&job, &LoadOptions::default())?;
            return Ok(Keypoints {
                name,
                frames: clip.frames,
                fps: STREAM_FPS,
                segments: Vec::new(),
                filled: clip.info.filled,
            });
        }
        if path.extension().and_then(|e| e.to_str()) != Some("npy") {
            return Err(Sdg11Error::NotKeypoints { path: rel });
        }
        let csv = path.with_extension("csv");
        if csv.is_file() {
            let rec = read_recording(path, &csv)?;
            return Ok(Keypoints {
                name: rec.name,
                frames: rec.frames,
                fps: rec.fps,
                segments: rec.segments,
                filled: 0,
            });
        }
        let arr = read_npy(path, &rel)?;
        let f = match arr.shape[..] {
            [n, f] if n > 0 && crate::keypoints::Layout::from_len(f).is_some() => f,
            _ => {
                return Err(Sdg11Error::Shape {
                    path: rel,
                    found: arr.shape.iter().map(|d| *d as u64).collect(),
                    expected: "a recording: (N, 225) holistic or (N, 126) hands with N >= 1".into(),
                });
            }
        };
        Ok(Keypoints {
            name,
            frames: frames_from_rows(&arr.data, f, &rel)?,
            fps: STREAM_FPS,
            segments: Vec::new(),
            filled: 0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::Layout;

    fn write_frame(dir: &Path, n: usize, v: f64) {
        let values = vec![v; Layout::Holistic.len()];
        crate::sdg11::write_values_npy(&dir.join(format!("{n}.npy")), &[values.len()], &values).unwrap();
    }

    #[test]
    fn a_clip_folder_with_a_missing_frame_has_the_gap_filled() {
        let dir = tempfile::tempdir().unwrap();
        for (n, v) in [(0, 0.1), (1, 0.2), (3, 0.4)] {
            write_frame(dir.path(), n, v);
        }
        let k = Keypoints::read(dir.path()).unwrap();
        assert_eq!((k.frames.len(), k.filled), (4, 1));
        assert_eq!(k.frames[3].values()[0], 0.4_f32);
    }

    #[test]
    fn not_keypoints_is_an_error_naming_the_file() {
        let e = Keypoints::read(Path::new("some/video.txt")).unwrap_err();
        assert!(e.to_string().contains("some/video.txt"), "{e}");
        let e = Keypoints::read(Path::new("no/such.npy")).unwrap_err();
        assert!(e.to_string().contains("no/such.npy"), "{e}");
    }
}
