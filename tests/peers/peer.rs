//! Runs `tests/peers/vehicle.py` (pymavlink) as the far end of a MAVLink link and reads back what it
//! decoded. Declared once, through `#[path]`, by the vehicle test binary (tests/vehicle/main.rs).
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::{Map, Value};

/// The Python that has pymavlink. Fails the test loudly when the set-up script has not been run: a
/// MAVLink test that cannot reach its peer must not pass.
pub fn python() -> PathBuf {
    match std::env::var_os("DIVERLINK_PYTHON") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => panic!(
            "DIVERLINK_PYTHON is not set: the MAVLink tests need the pymavlink peer. Run \
             `bash scripts/setup.sh` and then `source .venv/diverlink.env` before `cargo test`."
        ),
    }
}

pub fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/vehicle.py")
}

/// Seconds since the Unix epoch, the clock the peer stamps its records with.
pub fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// One message the peer decoded.
#[derive(Debug, Clone)]
pub struct Record {
    pub t: f64,
    pub kind: String,
    pub src_system: i64,
    pub src_component: i64,
    pub signed: bool,
    pub fields: Map<String, Value>,
    /// MANUAL_CONTROL: the climb rate (cm/s) ArduSub's ALT_HOLD would ask for, by the peer's own model.
    pub climb: Option<f64>,
}

impl Record {
    pub fn int(&self, field: &str) -> i64 {
        self.fields
            .get(field)
            .and_then(Value::as_f64)
            .unwrap_or_else(|| panic!("{} has no numeric field {field}: {:?}", self.kind, self.fields))
            as i64
    }
    pub fn float(&self, field: &str) -> f64 {
        self.fields.get(field).and_then(Value::as_f64).unwrap_or(f64::NAN)
    }

    /// A MANUAL_CONTROL's sticks (x, y, z, r).
    pub fn sticks(&self) -> (i64, i64, i64, i64) {
        (self.int("x"), self.int("y"), self.int("z"), self.int("r"))
    }

    /// A MANUAL_CONTROL with centred sticks and neutral heave (z = 500).
    pub fn is_neutral(&self) -> bool {
        self.sticks() == (0, 0, 500, 0)
    }
}

/// The vehicle stopped at `at` (Unix seconds): the first neutral MANUAL_CONTROL received from then on
/// came within `within` seconds, and nothing after it moved. The link's sender reads the sticks and then
/// writes them, and a busy machine can hold it between the two: one message with the motion read just
/// before `at` may still arrive after it, ahead of that neutral, but no more than one. Returns the
/// neutral's delay.
#[allow(dead_code)] // not every test binary that includes the peer stops a vehicle
pub fn assert_stopped_after(mcs: &[&Record], at: f64, within: f64) -> f64 {
    let after: Vec<&Record> = mcs.iter().copied().filter(|r| r.t >= at).collect();
    let first = after
        .iter()
        .position(|r| r.is_neutral())
        .unwrap_or_else(|| panic!("no neutral MANUAL_CONTROL after the stop at {at:.3}: {after:?}"));
    assert!(
        first <= 1,
        "motion after the stop beyond the one message in flight: {:?}",
        &after[..first]
    );
    let delay = after[first].t - at;
    assert!(
        delay <= within,
        "neutral {delay:.3} s after the stop (at most {within:.3} s): {:?}",
        after[first]
    );
    let moving: Vec<_> = after[first..].iter().filter(|r| !r.is_neutral()).collect();
    assert!(moving.is_empty(), "motion after the stop: {moving:?}");
    delay
}

/// What the peer wrote when it finished.
#[derive(Debug)]
pub struct Transcript {
    pub records: Vec<Record>,
    /// When the peer went silent (`--silent-after`), Unix seconds.
    pub silent_from: Option<f64>,
    /// When the peer last sent a heartbeat (`--vehicle`), Unix seconds: a loaded peer sends it late or
    /// skips it, so a link timeout runs from this, not from `silent_from`.
    pub last_heartbeat: Option<f64>,
    pub bad_data: usize,
    /// Whether the vehicle was armed when the peer stopped (`--vehicle`).
    pub armed_at_end: bool,
    /// When it last armed, Unix seconds.
    pub armed_at: Option<f64>,
    /// Things the vehicle did on its own or was made to do (`what`: `mode`, `armed`, `disarmed`), in order.
    pub events: Vec<Value>,
    /// The peer's last word: `armed`, `mode`, `heartbeats_sent`, `side_sent`, `side_received`, ...
    pub summary: Value,
}

impl Transcript {
    /// Messages of `kind` that came from our GCS (system 255).
    pub fn gcs(&self, kind: &str) -> Vec<&Record> {
        self.records
            .iter()
            .filter(|r| r.kind == kind && r.src_system == 255)
            .collect()
    }

    /// When the vehicle first did `what` (an event), Unix seconds.
    pub fn event(&self, what: &str) -> Option<f64> {
        self.events
            .iter()
            .find(|e| e["what"] == what)
            .and_then(|e| e["t"].as_f64())
    }

    /// A number from the summary.
    pub fn summary_int(&self, key: &str) -> i64 {
        self.summary[key]
            .as_i64()
            .unwrap_or_else(|| panic!("no {key} in the peer's summary {}", self.summary))
    }

    /// Our COMMAND_LONGs as (command, param1, param2), in order, repeats (retries) merged.
    pub fn commands(&self) -> Vec<(i64, i64, i64)> {
        let mut c: Vec<_> = self
            .gcs("COMMAND_LONG")
            .iter()
            .map(|r| {
                (
                    r.int("command"),
                    r.float("param1") as i64,
                    r.float("param2") as i64,
                )
            })
            .collect();
        c.dedup();
        c
    }
}

pub struct Peer {
    child: Child,
    stdin: Option<ChildStdin>,
    pub port: u16,
    out: PathBuf,
    _dir: tempfile::TempDir,
    deadline: Instant,
}

impl Peer {
    /// Start the peer with `args` (see the script's --help); returns once it has bound its socket.
    /// The peer stops after `--duration` seconds or when [`Peer::finish`] closes its stdin.
    pub fn start(args: &[&str]) -> Peer {
        let dir = tempfile::tempdir().expect("temp dir");
        let out = dir.path().join("peer.jsonl");
        let duration: f64 = args
            .windows(2)
            .find(|w| w[0] == "--duration")
            .map(|w| w[1].parse().expect("--duration number"))
            .unwrap_or(5.0);
        let mut child = Command::new(python())
            .arg(script())
            .arg("--out")
            .arg(&out)
            .arg("--until-eof")
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {} (DIVERLINK_PYTHON): {e}", python().display()));
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = BufReader::new(stdout).read_line(&mut line);
            let _ = tx.send(line);
        });
        let line = match rx.recv_timeout(Duration::from_secs(20)) {
            Ok(l) => l,
            Err(_) => {
                let _ = child.kill();
                panic!("the pymavlink peer did not report its port within 20 s");
            }
        };
        let port = line
            .trim()
            .strip_prefix("PORT ")
            .and_then(|p| p.parse().ok())
            .unwrap_or_else(|| {
                panic!("unexpected first line from the peer: {line:?} (is pymavlink installed?)")
            });
        let stdin = child.stdin.take();
        Peer {
            child,
            stdin,
            port,
            out,
            _dir: dir,
            deadline: Instant::now() + Duration::from_secs_f64(duration + 15.0),
        }
    }

    /// Stop the peer and read its transcript.
    pub fn finish(mut self) -> Transcript {
        // Closing stdin tells the peer (run with --until-eof) to stop and write its transcript.
        drop(self.stdin.take());
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => {
                    assert!(status.success(), "the pymavlink peer failed: {status}");
                    break;
                }
                Ok(None) if Instant::now() < self.deadline => std::thread::sleep(Duration::from_millis(20)),
                _ => {
                    let _ = self.child.kill();
                    panic!("the pymavlink peer did not finish in time");
                }
            }
        }
        let text = std::fs::read_to_string(&self.out).expect("peer transcript");
        let mut records = Vec::new();
        let (mut silent_from, mut last_heartbeat, mut bad_data) = (None, None, 0);
        let (mut armed_at_end, mut armed_at) = (false, None);
        let (mut events, mut summary) = (Vec::new(), Value::Null);
        for line in text.lines() {
            let v: Value = serde_json::from_str(line).expect("transcript line is JSON");
            let kind = v["type"].as_str().unwrap_or_default().to_string();
            match kind.as_str() {
                "SUMMARY" => {
                    silent_from = v["silent_from"].as_f64();
                    last_heartbeat = v["last_heartbeat"].as_f64();
                    armed_at_end = v["armed"].as_bool().unwrap_or(false);
                    armed_at = v["armed_at"].as_f64();
                    summary = v;
                }
                "EVENT" => events.push(v),
                "BAD_DATA" => bad_data += 1,
                _ => records.push(Record {
                    t: v["t"].as_f64().unwrap_or(f64::NAN),
                    kind,
                    src_system: v["src_system"].as_i64().unwrap_or(-1),
                    src_component: v["src_component"].as_i64().unwrap_or(-1),
                    signed: v["signed"].as_bool().unwrap_or(false),
                    fields: v["fields"].as_object().cloned().unwrap_or_default(),
                    climb: v["climb"].as_f64(),
                }),
            }
        }
        Transcript {
            records,
            silent_from,
            last_heartbeat,
            bad_data,
            armed_at_end,
            armed_at,
            events,
            summary,
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        // A test that panicked before finish() must not leave the peer running.
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The median of the gaps between successive times.
pub fn median_gap(times: &[f64]) -> f64 {
    let mut gaps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.sort_by(|a, b| a.total_cmp(b));
    gaps.get(gaps.len() / 2).copied().unwrap_or(f64::NAN)
}

/// A UDP port on 127.0.0.1 that was free a moment ago (for `udpin` on our side).
pub fn free_udp_port() -> u16 {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    s.local_addr().expect("local addr").port()
}
