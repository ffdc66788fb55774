//! Annotated video sent out live as RTP H.264 on UDP, for the pilot's video player (QGroundControl's
//! "UDP h.264 Video Stream", or any GStreamer receiver).
//!
//! The stream must never slow the decisions down: frames go into GStreamer's `appsrc`, whose own thread
//! encodes and sends them, and whose queue holds at most two frames, dropping the oldest when the encoder
//! falls behind (`leaky-type=downstream`). The encoder is tuned for latency (no B-frames, no look-ahead)
//! and repeats SPS/PPS with every key frame, once a second, so a receiver that joins late shows a picture
//! within a second.

use opencv::core::{Mat, Size};
use opencv::prelude::*;
use opencv::videoio::{self, VideoWriter};

use super::VisionError;
use super::overlay::SizedWriter;
use super::source::has_gstreamer;

/// The Debian packages holding the pipeline's elements (`x264enc` in -ugly, `rtph264pay` and `udpsink`
/// in -good).
const RTP_OUT_PACKAGES: &str = "gstreamer1.0-plugins-ugly and gstreamer1.0-plugins-good";

/// Where the annotated stream goes: `rtp://HOST:PORT` or `udp://HOST:PORT` (HOST an IP address).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StreamTarget {
    pub host: String,
    pub port: u16,
}

impl StreamTarget {
    pub fn parse(s: &str) -> Result<StreamTarget, VisionError> {
        let bad = || VisionError::BadStreamTarget {
            target: s.to_string(),
        };
        let rest = s
            .strip_prefix("rtp://")
            .or_else(|| s.strip_prefix("udp://"))
            .ok_or_else(bad)?;
        let (host, port) = rest.rsplit_once(':').ok_or_else(bad)?;
        let host = host.trim_start_matches('[').trim_end_matches(']');
        host.parse::<std::net::IpAddr>().map_err(|_| bad())?;
        let port = port.parse::<u16>().ok().filter(|p| *p != 0).ok_or_else(bad)?;
        Ok(StreamTarget {
            host: host.to_string(),
            port,
        })
    }

    /// The GStreamer pipeline the writer opens.
    pub fn pipeline(&self) -> String {
        format!(
            "appsrc is-live=true max-buffers=2 leaky-type=downstream ! videoconvert ! \
             video/x-raw,format=I420 ! x264enc tune=zerolatency speed-preset=ultrafast bitrate=2000 \
             key-int-max=30 bframes=0 ! video/x-h264,profile=constrained-baseline ! \
             rtph264pay config-interval=-1 pt=96 ! udpsink host={} port={} sync=false async=false",
            self.host, self.port
        )
    }
}

impl std::fmt::Display for StreamTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "rtp://{}:{}", self.host, self.port)
    }
}

/// A live RTP H.264 sender of BGR frames.
pub struct RtpWriter {
    target: StreamTarget,
    sink: SizedWriter,
}

impl RtpWriter {
    /// Start sending frames of `width` x `height` at a nominal `fps` to `target`.
    pub fn create(
        target: &StreamTarget,
        fps: f64,
        width: i32,
        height: i32,
    ) -> Result<RtpWriter, VisionError> {
        let err = |reason: String| VisionError::StreamOut {
            target: target.to_string(),
            reason,
        };
        if !has_gstreamer() {
            return Err(err(
                "this OpenCV build has no GStreamer support (see `GStreamer:` in cv::getBuildInformation())"
                    .into(),
            ));
        }
        let size = Size::new(width, height);
        let fps = if fps.is_finite() && fps > 0.0 { fps } else { 30.0 };
        let pipeline = target.pipeline();
        let writer = VideoWriter::new_with_backend(&pipeline, videoio::CAP_GSTREAMER, 0, fps, size, true)?;
        if !writer.is_opened()? {
            return Err(err(format!(
                "GStreamer could not start `{pipeline}` (the elements are in {RTP_OUT_PACKAGES}, installed by \
                 scripts/setup-vision.sh)"
            )));
        }
        Ok(RtpWriter {
            target: target.clone(),
            sink: SizedWriter::new(writer, size),
        })
    }

    pub fn target(&self) -> &StreamTarget {
        &self.target
    }

    /// Hand one BGR frame to the sender; frames of another size are resized to the stream's.
    pub fn write(&mut self, frame: &Mat) -> Result<(), VisionError> {
        self.sink.write(frame)
    }

    /// Frames handed to the sender (the encoder may have dropped some when it fell behind).
    pub fn frames(&self) -> u64 {
        self.sink.frames()
    }

    /// Stop the stream; returns the frames handed over.
    pub fn finish(self) -> Result<u64, VisionError> {
        self.sink.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_parse_and_name_what_was_expected() {
        let t = StreamTarget::parse("rtp://127.0.0.1:5601").expect("parses");
        assert_eq!(
            t,
            StreamTarget {
                host: "127.0.0.1".into(),
                port: 5601
            }
        );
        assert_eq!(t.to_string(), "rtp://127.0.0.1:5601");
        assert_eq!(
            StreamTarget::parse("udp://192.168.2.1:5600")
                .expect("parses")
                .port,
            5600
        );
        assert!(
            t.pipeline()
                .ends_with("udpsink host=127.0.0.1 port=5601 sync=false async=false")
        );
        for bad in [
            "127.0.0.1:5601",
            "rtp://127.0.0.1",
            "rtp://host:5601",
            "rtp://127.0.0.1:0",
            "file.mp4",
        ] {
            let e = StreamTarget::parse(bad).expect_err(bad).to_string();
            assert!(e.contains(bad) && e.contains("rtp://HOST:PORT"), "{bad}: {e}");
        }
    }
}
