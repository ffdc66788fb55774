//! Frame sources through OpenCV: video files, image folders, camera devices and GStreamer pipelines
//! (such as the BlueROV2's UDP H.264 camera stream).

use std::path::{Path, PathBuf};

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};

use super::VisionError;

/// Image file extensions an image folder may hold.
const IMAGE_EXTENSIONS: [&str; 6] = ["jpg", "jpeg", "png", "bmp", "tif", "tiff"];

/// The UDP port BlueOS sends the BlueROV2's camera stream to on the topside computer.
pub const BLUEOS_VIDEO_PORT: u16 = 5600;

/// The Debian packages holding the elements of [`SourceSpec::Rtp`]'s pipeline (`udpsrc` and
/// `rtph264depay` in -good, `avdec_h264` in -libav).
const RTP_IN_PACKAGES: &str = "gstreamer1.0-plugins-good and gstreamer1.0-libav";

/// Where frames come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SourceSpec {
    /// A video file (MP4 as in SDG11, or anything the OpenCV build decodes).
    File(PathBuf),
    /// A folder of still images, read in file-name order (static-image mode).
    ImageDir(PathBuf),
    /// A camera device index (`/dev/videoN`).
    Camera(i32),
    /// A GStreamer pipeline ending in `appsink`, e.g. the BlueROV2 camera:
    /// `udpsrc port=5600 ! application/x-rtp,payload=96 ! rtph264depay ! avdec_h264 ! videoconvert ! appsink`.
    Gstreamer(String),
    /// An RTP H.264 stream received on UDP, as BlueOS sends the BlueROV2's camera to the topside:
    /// `address` is the address to listen on (`0.0.0.0`, or a multicast group to join).
    Rtp { address: String, port: u16 },
}

impl SourceSpec {
    /// `camera:N` or a bare number is a camera, `gst:PIPELINE` or anything containing ` ! ` a GStreamer
    /// pipeline, `rtp`, `rtp:PORT`, `rtp://ADDRESS:PORT` or `udp://ADDRESS:PORT` an RTP H.264 stream on UDP
    /// (`rtp` alone: port 5600, where BlueOS sends the BlueROV2's camera), a directory an image folder,
    /// anything else a video file. Errors only on a malformed `rtp`/`udp` spelling.
    pub fn parse(s: &str) -> Result<SourceSpec, VisionError> {
        if let Some(rtp) = parse_rtp(s) {
            return rtp;
        }
        if let Some(rest) = s.strip_prefix("camera:")
            && let Ok(i) = rest.parse()
        {
            return Ok(SourceSpec::Camera(i));
        }
        if let Ok(i) = s.parse::<i32>() {
            return Ok(SourceSpec::Camera(i));
        }
        if let Some(p) = s.strip_prefix("gst:") {
            return Ok(SourceSpec::Gstreamer(p.trim().to_string()));
        }
        if s.contains(" ! ") {
            return Ok(SourceSpec::Gstreamer(s.to_string()));
        }
        let p = PathBuf::from(s);
        Ok(if p.is_dir() {
            SourceSpec::ImageDir(p)
        } else {
            SourceSpec::File(p)
        })
    }

    /// The GStreamer pipeline OpenCV opens, for pipeline and RTP sources.
    ///
    /// The RTP pipeline keeps no queue of old frames: the appsink holds one decoded frame and replaces it
    /// when the next arrives (`drop=true max-buffers=1`), and hands it over as soon as it is decoded rather
    /// than at its presentation time (`sync=false`). No jitter buffer either: it would hold every frame for
    /// its latency to reorder packets, which a direct link to the vehicle does not need.
    pub fn pipeline(&self) -> Option<String> {
        match self {
            SourceSpec::Gstreamer(p) => Some(p.clone()),
            SourceSpec::Rtp { address, port } => Some(format!(
                "udpsrc address={address} port={port} caps=\"application/x-rtp,media=video,\
                 clock-rate=90000,encoding-name=H264,payload=96\" ! rtph264depay ! avdec_h264 ! \
                 videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1 sync=false"
            )),
            _ => None,
        }
    }

    /// Still images get static-image mode; streams get tracking.
    pub fn is_static(&self) -> bool {
        matches!(self, SourceSpec::ImageDir(_))
    }

    /// Cameras and GStreamer pipelines deliver frames at their own pace, on the wall clock (read them
    /// through [`super::Capture`]); video files and image folders are recordings, timed by frame index.
    pub fn is_live(&self) -> bool {
        matches!(
            self,
            SourceSpec::Camera(_) | SourceSpec::Gstreamer(_) | SourceSpec::Rtp { .. }
        )
    }
}

/// `rtp`, `rtp:PORT`, `rtp://ADDRESS:PORT`, `udp://ADDRESS:PORT`; None for anything else.
fn parse_rtp(s: &str) -> Option<Result<SourceSpec, VisionError>> {
    let bad = |expected: &str| {
        Err(VisionError::BadSource {
            spec: s.to_string(),
            expected: expected.to_string(),
        })
    };
    let port = |p: &str| p.parse::<u16>().ok().filter(|p| *p != 0);
    if s == "rtp" {
        return Some(Ok(SourceSpec::Rtp {
            address: "0.0.0.0".into(),
            port: BLUEOS_VIDEO_PORT,
        }));
    }
    let url = s.strip_prefix("rtp://").or_else(|| s.strip_prefix("udp://"));
    if let Some(rest) = url {
        let Some((address, p)) = rest.rsplit_once(':') else {
            return Some(bad("ADDRESS:PORT after the scheme, e.g. rtp://0.0.0.0:5600"));
        };
        let address = address.trim_start_matches('[').trim_end_matches(']');
        let valid = address.parse::<std::net::IpAddr>().is_ok();
        return Some(match (valid, port(p)) {
            (true, Some(port)) => Ok(SourceSpec::Rtp {
                address: address.to_string(),
                port,
            }),
            (false, _) => bad("an IP address to listen on (0.0.0.0, or a multicast group)"),
            (_, None) => bad("a UDP port from 1 to 65535"),
        });
    }
    let rest = s.strip_prefix("rtp:")?;
    Some(match port(rest) {
        Some(port) => Ok(SourceSpec::Rtp {
            address: "0.0.0.0".into(),
            port,
        }),
        None => bad("rtp:PORT with a UDP port from 1 to 65535, e.g. rtp:5600"),
    })
}

impl std::fmt::Display for SourceSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceSpec::File(p) => write!(f, "video {}", p.display()),
            SourceSpec::ImageDir(p) => write!(f, "image folder {}", p.display()),
            SourceSpec::Camera(i) => write!(f, "camera {i}"),
            SourceSpec::Gstreamer(p) => write!(f, "GStreamer pipeline '{p}'"),
            SourceSpec::Rtp { address, port } => {
                write!(f, "RTP H.264 stream on udp://{address}:{port}")
            }
        }
    }
}

/// Does this OpenCV build have the GStreamer video I/O backend?
pub fn has_gstreamer() -> bool {
    opencv::core::get_build_information()
        .map(|info| {
            info.lines().any(|l| {
                let l = l.trim();
                l.starts_with("GStreamer:") && l.contains("YES")
            })
        })
        .unwrap_or(false)
}

/// An open source of BGR frames with timestamps.
pub struct FrameSource {
    spec: SourceSpec,
    capture: Option<VideoCapture>,
    images: Vec<PathBuf>,
    next: usize,
    fps: f64,
    index: u64,
}

impl FrameSource {
    pub fn open(spec: SourceSpec) -> Result<FrameSource, VisionError> {
        let open_err = |reason: String| VisionError::Open {
            what: spec.to_string(),
            reason,
        };
        let mut images = Vec::new();
        let capture = match &spec {
            SourceSpec::File(p) => {
                if !p.is_file() {
                    return Err(open_err("no such file".into()));
                }
                let path = p
                    .to_str()
                    .ok_or_else(|| open_err("path is not valid UTF-8".into()))?;
                Some(VideoCapture::from_file(path, videoio::CAP_ANY)?)
            }
            SourceSpec::Camera(i) => Some(VideoCapture::new(*i, videoio::CAP_ANY)?),
            SourceSpec::Gstreamer(_) | SourceSpec::Rtp { .. } => {
                let pipeline = spec.pipeline().unwrap_or_default();
                if !has_gstreamer() {
                    return Err(open_err(
                        "this OpenCV build has no GStreamer support (see `GStreamer:` in \
                         cv::getBuildInformation()); install an OpenCV built with GStreamer"
                            .into(),
                    ));
                }
                Some(VideoCapture::from_file(&pipeline, videoio::CAP_GSTREAMER)?)
            }
            SourceSpec::ImageDir(dir) => {
                images = list_images(dir).map_err(|e| open_err(e.to_string()))?;
                if images.is_empty() {
                    return Err(open_err(format!(
                        "no image files ({})",
                        IMAGE_EXTENSIONS.join(", ")
                    )));
                }
                None
            }
        };
        let mut fps = 0.0;
        if let Some(cap) = &capture {
            if !cap.is_opened()? {
                return Err(open_err(match &spec {
                    SourceSpec::Rtp { .. } => format!(
                        "GStreamer could not start `{}` (the port may be in use, or the elements \
                         missing: they are in {RTP_IN_PACKAGES}, installed by scripts/setup-vision.sh)",
                        spec.pipeline().unwrap_or_default()
                    ),
                    _ => "OpenCV could not open it (unreadable, corrupt or unsupported)".into(),
                }));
            }
            fps = cap.get(videoio::CAP_PROP_FPS).unwrap_or(0.0);
        }
        // Videos without a usable rate are timed as SDG11 clips (30 fps).
        if !(fps.is_finite() && fps > 0.0 && fps < 1000.0) {
            fps = 30.0;
        }
        Ok(FrameSource {
            spec,
            capture,
            images,
            next: 0,
            fps,
            index: 0,
        })
    }

    pub fn spec(&self) -> &SourceSpec {
        &self.spec
    }

    /// Frames per second (30 when the container does not say).
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Number of frames, where known (files and folders).
    pub fn frame_count(&self) -> Option<u64> {
        match (&self.spec, &self.capture) {
            (SourceSpec::ImageDir(_), _) => Some(self.images.len() as u64),
            (SourceSpec::File(_), Some(cap)) => cap
                .get(videoio::CAP_PROP_FRAME_COUNT)
                .ok()
                .filter(|n| *n > 0.0)
                .map(|n| n as u64),
            _ => None,
        }
    }

    /// The image file the last frame came from (image folders).
    pub fn current_image(&self) -> Option<&Path> {
        self.next
            .checked_sub(1)
            .and_then(|i| self.images.get(i))
            .map(PathBuf::as_path)
    }

    /// Read the next frame into `frame`; returns its time in seconds (its index over the frame rate: a
    /// recording's time), or None at the end.
    pub fn read(&mut self, frame: &mut Mat) -> Result<Option<f64>, VisionError> {
        let t = self.index as f64 / self.fps;
        self.read_stamped(frame, || t)
    }

    /// Read the next frame into `frame`, stamped by `now()` the moment it was grabbed, before it is
    /// decoded (a live source's time); None at the end.
    pub fn read_stamped(
        &mut self,
        frame: &mut Mat,
        now: impl FnOnce() -> f64,
    ) -> Result<Option<f64>, VisionError> {
        let t;
        match &mut self.capture {
            Some(cap) => {
                if !cap.grab()? {
                    return Ok(None);
                }
                t = now();
                if !cap.retrieve(frame, 0)? || frame.empty() {
                    return Ok(None);
                }
            }
            None => {
                let Some(path) = self.images.get(self.next) else {
                    return Ok(None);
                };
                self.next += 1;
                let name = path.to_str().ok_or_else(|| VisionError::Open {
                    what: path.display().to_string(),
                    reason: "path is not valid UTF-8".into(),
                })?;
                t = now();
                *frame = opencv::imgcodecs::imread(name, opencv::imgcodecs::IMREAD_COLOR)?;
                if frame.empty() {
                    return Err(VisionError::Open {
                        what: path.display().to_string(),
                        reason: "not a readable image".into(),
                    });
                }
            }
        }
        self.index += 1;
        Ok(Some(t))
    }
}

fn list_images(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        })
        .collect();
    out.sort();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> SourceSpec {
        SourceSpec::parse(s).unwrap_or_else(|e| panic!("{s}: {e}"))
    }

    #[test]
    fn specs_parse_by_shape() {
        assert_eq!(parse("camera:2"), SourceSpec::Camera(2));
        assert_eq!(parse("0"), SourceSpec::Camera(0));
        assert!(matches!(
            parse("udpsrc port=5600 ! appsink"),
            SourceSpec::Gstreamer(_)
        ));
        assert_eq!(
            parse("gst: videotestsrc ! appsink"),
            SourceSpec::Gstreamer("videotestsrc ! appsink".into())
        );
        assert_eq!(parse("clip.mp4"), SourceSpec::File("clip.mp4".into()));
    }

    #[test]
    fn the_bluerov2_stream_has_short_spellings() {
        let rtp = |address: &str, port| SourceSpec::Rtp {
            address: address.into(),
            port,
        };
        assert_eq!(parse("rtp"), rtp("0.0.0.0", 5600));
        assert_eq!(parse("rtp:5602"), rtp("0.0.0.0", 5602));
        assert_eq!(parse("rtp://127.0.0.1:5601"), rtp("127.0.0.1", 5601));
        assert_eq!(parse("udp://239.0.0.1:5600"), rtp("239.0.0.1", 5600));
        assert_eq!(parse("udp://[::]:5600"), rtp("::", 5600));
        assert!(parse("rtp").is_live());
        let p = parse("rtp:5602").pipeline().expect("a pipeline");
        assert!(p.starts_with("udpsrc address=0.0.0.0 port=5602 "), "{p}");
        assert!(p.ends_with("appsink drop=true max-buffers=1 sync=false"), "{p}");
        for bad in [
            "rtp:",
            "rtp:0",
            "rtp:70000",
            "rtp:x",
            "rtp://5600",
            "udp://host:5600",
            "rtp://1.2.3.4:",
        ] {
            let e = SourceSpec::parse(bad).expect_err(bad).to_string();
            assert!(e.contains(bad) && e.contains("expected"), "{bad}: {e}");
        }
    }

    #[test]
    fn missing_file_is_a_clear_error() {
        let err = FrameSource::open(SourceSpec::File("/nonexistent/x.mp4".into()))
            .err()
            .unwrap();
        assert!(err.to_string().contains("no such file"), "{err}");
    }
}
