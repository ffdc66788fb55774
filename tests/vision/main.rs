//! Video in and out (feature `video`; Cargo.toml gives this binary `required-features`): MediaPipe
//! keypoint extraction, parity with MediaPipe Python, and `diverlink run` on files, cameras and RTP
//! streams. Needs `bash scripts/setup-vision.sh`.

mod vision_common;

mod vision_extract;
mod vision_motion;
mod vision_parity;
mod vision_rtp;
mod vision_run;
