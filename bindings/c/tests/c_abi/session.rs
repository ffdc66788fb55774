//! The session entry points against the pymavlink ArduSub peer (tests/peers/vehicle.py, the Python of
//! DIVERLINK_PYTHON): the engine's decisions, MANUAL_CONTROL on the wire, disarmed on shut-down.

use std::ffi::{CStr, CString};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use diverlink::config::Config;
use diverlink::default_bundle_dir;
use diverlink::engine::Engine;
use diverlink::keypoints::Part;
use diverlink::recognisers::Bundle;
use diverlink::synth::{SynthOptions, synth_recording};
use diverlink_c::*;

const FPS: f64 = 30.0;
const FRAMES: usize = 450;

fn python() -> PathBuf {
    std::env::var_os("DIVERLINK_PYTHON").map_or_else(|| PathBuf::from("python3"), PathBuf::from)
}

fn last_error() -> String {
    // SAFETY: a NUL-terminated string owned by this thread.
    unsafe { CStr::from_ptr(dl_last_error()) }
        .to_string_lossy()
        .into_owned()
}

#[test]
fn session_drives_the_peer_vehicle_with_the_engines_decisions() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("peer.jsonl");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/peers/vehicle.py");
    let mut peer = Command::new(python())
        .arg(&script)
        .arg("--out")
        .arg(&out)
        .args(["--until-eof", "--vehicle", "--duration", "120"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("start the pymavlink peer (DIVERLINK_PYTHON)");
    let mut line = String::new();
    BufReader::new(peer.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("the peer's port");
    let port: u16 = line
        .trim()
        .strip_prefix("PORT ")
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("the peer said {line:?} (is pymavlink installed?)"));

    let bundle = Bundle::load(&default_bundle_dir()).expect("bundle");
    let recording = synth_recording(&SynthOptions::default(), 0);
    let frames = &recording.frames(bundle.layout())[..FRAMES];
    let mut engine = Engine::new(&bundle, Config::for_bundle(&bundle).expect("config")).expect("engine");
    let expected: Vec<_> = frames
        .iter()
        .enumerate()
        .filter_map(|(i, f)| engine.push(f, i as f64 / FPS).expect("push"))
        .collect();

    let address = CString::new(format!("udpout:127.0.0.1:{port}")).expect("address");
    let mut session = std::ptr::null_mut();
    // SAFETY: valid strings and out-pointer.
    let status = unsafe { dl_session_open(std::ptr::null(), address.as_ptr(), 20.0, &mut session) };
    assert_eq!(status, DlStatus::DlOk, "{}", last_error());
    // SAFETY: live handle.
    unsafe { dl_session_start(session) };
    let mut decided = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        let presence = Part::ALL.map(|p| f.is_present(p));
        let mut step = std::mem::MaybeUninit::<DlStep>::uninit();
        // SAFETY: live handle, the frame's values and 3 flags, writable step.
        let status = unsafe {
            dl_session_step(
                session,
                f.values().as_ptr(),
                f.values().len(),
                presence.as_ptr(),
                i as f64 / FPS,
                step.as_mut_ptr(),
            )
        };
        assert_eq!(status, DlStatus::DlOk, "{}", last_error());
        // SAFETY: filled on DL_OK.
        let step = unsafe { step.assume_init() };
        assert!(step.has_sticks, "a MAVLink vehicle reports its sticks");
        if step.decided {
            decided.push(step);
        }
    }
    assert_eq!(decided.len(), expected.len());
    for (c, r) in decided.iter().zip(&expected) {
        assert_eq!(c.gesture as usize, r.gesture.index());
        assert_eq!(c.fired, r.fired);
        assert!((c.confidence - r.confidence).abs() <= 1e-6);
    }
    let last = decided.last().expect("decisions");
    // SAFETY: state names stay valid while the session lives.
    let state = unsafe { CStr::from_ptr(last.state) }
        .to_string_lossy()
        .into_owned();
    assert_ne!(state, "Idle");
    let mut disarmed = false;
    // SAFETY: live handle, writable flag.
    assert_eq!(
        unsafe { dl_session_shut_down(session, &mut disarmed) },
        DlStatus::DlOk
    );
    assert!(disarmed);
    // SAFETY: the handle from dl_session_open, freed once.
    unsafe { dl_session_free(session) };

    drop(peer.stdin.take());
    assert!(peer.wait().expect("peer exit").success());
    let text = std::fs::read_to_string(&out).expect("transcript");
    let records: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON"))
        .collect();
    assert!(records.iter().any(|r| r["type"] == "MANUAL_CONTROL"));
    let summary = records.last().expect("summary");
    assert_eq!(summary["type"], "SUMMARY");
    assert_eq!(summary["armed"], false);
}

#[test]
fn session_with_no_vehicle_is_a_session_error_with_the_link_message() {
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let address = CString::new(format!("udpout:{}", silent.local_addr().expect("addr"))).expect("address");
    let mut session = std::ptr::null_mut();
    // SAFETY: valid strings and out-pointer.
    let status = unsafe { dl_session_open(std::ptr::null(), address.as_ptr(), 0.5, &mut session) };
    assert_eq!(status, DlStatus::DlSession);
    assert!(session.is_null());
    assert_eq!(
        last_error(),
        "no HEARTBEAT from vehicle system 1 within 500ms; is the address right and the vehicle on?"
    );
}
