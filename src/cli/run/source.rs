//! Keypoints to replay: a recording file or a clip directory.

use std::path::Path;

use anyhow::{Context, bail};
use diverlink::Frame;
use diverlink::sdg11::{self, STREAM_FPS, Segment, npy::read_npy};

/// Frames to replay in order, at `fps`.
pub struct Source {
    pub name: String,
    pub frames: Vec<Frame>,
    pub fps: f64,
    /// Ground truth, when the recording has its `.csv`.
    pub segments: Vec<Segment>,
}

/// `path` is a `(N, F)` `.npy` recording (with `<name>.csv` beside it when there is one), or a clip
/// directory of per-frame `<n>.npy` files numbered from 0.
pub fn load(path: &Path) -> anyhow::Result<Source> {
    let source = load_any(path)?;
    let layout = source.frames[0].layout();
    if let Some(i) = source.frames.iter().position(|f| f.layout() != layout) {
        bail!(
            "{}: frame {i} is in the {} layout but frame 0 is {}; one source holds one layout",
            path.display(),
            source.frames[i].layout().name(),
            layout.name()
        );
    }
    Ok(source)
}

fn load_any(path: &Path) -> anyhow::Result<Source> {
    if path.is_dir() {
        return load_clip_dir(path);
    }
    if path.extension().and_then(|e| e.to_str()) != Some("npy") {
        bail!(
            "--source {}: expected a .npy recording or a clip directory of <frame>.npy files",
            path.display()
        );
    }
    let csv = path.with_extension("csv");
    if csv.is_file() {
        let rec = sdg11::read_recording(path, &csv)?;
        return Ok(Source {
            name: rec.name,
            frames: rec.frames,
            fps: rec.fps,
            segments: rec.segments,
        });
    }
    let arr = read_npy(path, &path.display().to_string())?;
    let [n, f] = arr.shape[..] else {
        bail!(
            "{}: shape {:?}; expected (N, 225) or (N, 126) keypoints",
            path.display(),
            arr.shape
        );
    };
    if n == 0 {
        bail!("{}: the recording has no frames", path.display());
    }
    let frames = arr
        .data
        .chunks_exact(f)
        .enumerate()
        .map(|(row, v)| Frame::from_values(v).with_context(|| format!("{} row {row}", path.display())))
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Source {
        name: stem(path),
        frames,
        fps: STREAM_FPS,
        segments: Vec::new(),
    })
}

fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn load_clip_dir(dir: &Path) -> anyhow::Result<Source> {
    let mut numbered = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let path = entry
            .with_context(|| format!("cannot list {}", dir.display()))?
            .path();
        let index = path
            .file_stem()
            .and_then(|s| s.to_str())
            .filter(|_| path.extension().and_then(|e| e.to_str()) == Some("npy"))
            .and_then(|s| s.parse::<u64>().ok());
        if let Some(i) = index {
            numbered.push((i, path));
        }
    }
    if numbered.is_empty() {
        bail!(
            "{}: no <frame>.npy files (0.npy, 1.npy, ...) in this directory",
            dir.display()
        );
    }
    numbered.sort();
    let mut frames = Vec::with_capacity(numbered.len());
    for (expected, (i, path)) in numbered.iter().enumerate() {
        if *i != expected as u64 {
            bail!(
                "{}: frame {expected}.npy is missing (next is {i}.npy)",
                dir.display()
            );
        }
        let arr = read_npy(path, &path.display().to_string())?;
        frames.push(Frame::from_values(&arr.data).with_context(|| path.display().to_string())?);
    }
    Ok(Source {
        name: stem(dir),
        frames,
        fps: STREAM_FPS,
        segments: Vec::new(),
    })
}

/// Video file extensions `--source` treats as video rather than keypoints.
const VIDEO_EXTENSIONS: [&str; 4] = ["mp4", "avi", "mkv", "mov"];
const IMAGE_EXTENSIONS: [&str; 6] = ["jpg", "jpeg", "png", "bmp", "tif", "tiff"];

fn has_extension(path: &Path, list: &[&str]) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| list.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// Is `--source` a video source (video file, camera, RTP stream, GStreamer pipeline, image folder) rather than
/// keypoints? Decided without OpenCV, so that a build without video support can say so.
pub fn is_video(path: &Path) -> bool {
    let s = path.to_string_lossy();
    let rtp = s == "rtp" || s.starts_with("rtp:") || s.starts_with("udp://");
    if rtp
        || s.starts_with("camera:")
        || s.starts_with("gst:")
        || s.contains(" ! ")
        || s.parse::<i32>().is_ok()
    {
        return true;
    }
    if path.is_dir() {
        let Ok(entries) = std::fs::read_dir(path) else {
            return false;
        };
        let files: Vec<_> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        let npy = files.iter().any(|p| has_extension(p, &["npy"]));
        return !npy && files.iter().any(|p| has_extension(p, &IMAGE_EXTENSIONS));
    }
    has_extension(path, &VIDEO_EXTENSIONS)
}
