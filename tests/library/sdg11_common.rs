//! Helpers shared by the sdg11_* integration tests: raw .npy bytes (for broken headers) and small trees.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use diverlink::keypoints::{Frame, Layout, Part};
use diverlink::sdg11::write::write_clip_frames;

pub fn fixture_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sdg11")
}

/// A complete .npy file: magic, version, padded header dict, payload.
pub fn npy_bytes(version: u8, dict: &str, payload: &[u8]) -> Vec<u8> {
    let prefix = if version == 1 { 10 } else { 12 };
    let mut text = dict.as_bytes().to_vec();
    while !(prefix + text.len() + 1).is_multiple_of(64) {
        text.push(b' ');
    }
    text.push(b'\n');
    let mut out = b"\x93NUMPY".to_vec();
    out.extend([version, 0]);
    if version == 1 {
        out.extend((text.len() as u16).to_le_bytes());
    } else {
        out.extend((text.len() as u32).to_le_bytes());
    }
    out.extend(text);
    out.extend(payload);
    out
}

pub fn dict(descr: &str, shape: &str) -> String {
    format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}")
}

pub fn f64_le(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// A valid holistic vector, every part present, varying with `t`.
pub fn holistic(t: usize) -> Vec<f64> {
    (0..225)
        .map(|i| 0.1 + 0.001 * i as f64 + 0.01 * t as f64)
        .collect()
}

pub fn hands(t: usize) -> Vec<f64> {
    holistic(t)[99..].to_vec()
}

pub fn frame(t: usize) -> Frame {
    Frame::from_values(&holistic(t)).unwrap()
}

/// A holistic frame with only the pose (hands not detected).
pub fn pose_only(t: usize) -> Frame {
    let mut f = frame(t);
    f.clear_part(Part::LeftHand);
    f.clear_part(Part::RightHand);
    f
}

/// Write `<root>/<class>/<seq>/<frame>.npy` for seq 1..=clips with `frames` frames each.
pub fn write_class(root: &Path, class: &str, clips: usize, frames: usize, layout: Layout) {
    for seq in 1..=clips {
        let fr: Vec<Frame> = (0..frames)
            .map(|t| match layout {
                Layout::Holistic => frame(t + seq),
                Layout::Hands => frame(t + seq).to_hands(),
            })
            .collect();
        write_clip_frames(&root.join(class).join(seq.to_string()), &fr).unwrap();
    }
}

pub fn write_bytes(path: &Path, bytes: &[u8]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, bytes).unwrap();
}
