//! `diverlink run`: keypoints -> engine -> mission -> BlueROV2 over MAVLink.

mod decisions;
mod feed;
mod journal;
mod source;
mod stop;
mod vehicle;
#[cfg(feature = "video")]
mod video;

use std::io::{BufRead, IsTerminal};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use diverlink::ardusub::{ControlMap, Link, Mode, Options};
use diverlink::config::{Config, check_chain};
use diverlink::fsm::{Command, Event, Mission, MissionConfig, Operator};
use serde_json::json;

use decisions::{Decided, Decider, EngineDecider, FileDecider};
use feed::{Feed, Next};
use journal::Journal;
use stop::{Stop, signal_name};
use vehicle::Vehicle;

#[derive(clap::Args)]
pub struct Args {
    /// Keypoints: a recording `streams/<name>.npy` of shape (N, F) (its `.csv` beside it is read when
    /// present) or a clip directory of `<frame>.npy` files. With `--features video` also a video file
    /// (.mp4/.avi/.mkv/.mov), a camera (`camera:0` or `0`), an image folder, the BlueROV2's RTP H.264
    /// stream (`rtp` for UDP port 5600, `rtp:PORT`, `rtp://ADDRESS:PORT`) or a GStreamer pipeline
    /// (`gst:...` or anything with ` ! `), turned into keypoints by the MediaPipe extractor
    #[arg(long)]
    source: PathBuf,
    /// Write the video source's frames, annotated with keypoints, votes, decision, mission state and
    /// command, to this MP4 (feature `video`)
    #[arg(long)]
    annotate: Option<PathBuf>,
    /// Send the annotated frames live as RTP H.264 to rtp://HOST:PORT (e.g. QGroundControl's video
    /// port), besides or instead of --annotate (feature `video`)
    #[arg(long, value_name = "rtp://HOST:PORT")]
    stream_out: Option<String>,
    /// Folder with the converted MediaPipe models for video sources [default: models/mediapipe]
    #[arg(long)]
    models: Option<PathBuf>,
    /// MAVLink address: udpin:0.0.0.0:14550, udpout:192.168.2.1:14550 or tcpout:127.0.0.1:5777
    #[arg(long, default_value = "udpin:0.0.0.0:14550")]
    mavlink: String,
    /// Engine configuration (TOML); default: the bundle's engine.toml, else the built-in default
    #[arg(long)]
    config: Option<PathBuf>,
    /// Model bundle directory [default: models/default]
    #[arg(long)]
    bundle: Option<PathBuf>,
    /// Mission configuration (TOML); default: the documented built-in mission
    #[arg(long)]
    mission_config: Option<PathBuf>,
    /// Replay decisions from a JSON-lines file instead of running the engine on the keypoints
    #[arg(long)]
    decisions: Option<PathBuf>,
    /// Do not arm on start nor disarm on exit (the pilot arms)
    #[arg(long)]
    no_arm: bool,
    /// Wait for the operator: type `start` (or an empty line) on stdin; `abort` stops the mission
    #[arg(long)]
    wait_start: bool,
    /// Replay speed: 1 = the recording's frame rate, 2 = twice as fast
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Print the commands instead of sending them (no network)
    #[arg(long)]
    dry_run: bool,
    /// JSON-lines log of decisions, transitions and commands
    #[arg(long)]
    log: Option<PathBuf>,
    /// Seconds to keep the mission running (and sending) after the last frame
    #[arg(long, default_value_t = 1.0)]
    linger: f64,
    /// Seconds to wait for the vehicle's first HEARTBEAT
    #[arg(long, default_value_t = 30.0)]
    wait_heartbeat: f64,
    /// Our MAVLink system id (the vehicle's SYSID_MYGCS / MAV_GCS_SYSID)
    #[arg(long, default_value_t = 255)]
    system_id: u8,
    /// The vehicle's system id (SYSID_THISMAV)
    #[arg(long, default_value_t = 1)]
    target_system: u8,
    /// MANUAL_CONTROL rate, 10 to 20 Hz
    #[arg(long, default_value_t = 10.0)]
    control_hz: f64,
    /// Seconds of vehicle silence that count as link loss
    #[arg(long, default_value_t = 3.0)]
    vehicle_timeout: f64,
    /// A fixed ALT_HOLD throttle dead zone in z units (0 for a linear heave) instead of the one derived
    /// from the vehicle's parameters
    #[arg(long)]
    heave_dead_zone: Option<i16>,
    /// MAVLink 2 signing key file: 32 raw bytes or 64 hex digits (the vehicle must hold the same key)
    #[arg(long)]
    signing_key: Option<PathBuf>,
}

fn seconds(name: &str, v: f64, max: f64) -> anyhow::Result<Duration> {
    if !(v.is_finite() && v >= 0.0 && v <= max) {
        bail!("--{name} must be between 0 and {max} seconds, found {v}");
    }
    Ok(Duration::from_secs_f64(v))
}

fn link_options(args: &Args) -> anyhow::Result<Options> {
    let opts = Options {
        system_id: args.system_id,
        target_system: args.target_system,
        control_hz: args.control_hz,
        vehicle_timeout: seconds("vehicle-timeout", args.vehicle_timeout, 60.0)?,
        signing_key: args.signing_key.clone(),
        control: ControlMap {
            heave_dead_zone: args.heave_dead_zone,
            ..ControlMap::default()
        },
        ..Options::default()
    };
    opts.validate()?;
    Ok(opts)
}

/// Lines typed by the operator: `start`/empty starts, `abort`/`stop` aborts.
fn operator_input() -> mpsc::Receiver<Operator> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines().map_while(Result::ok) {
            let op = match line.trim().to_ascii_lowercase().as_str() {
                "" | "start" | "s" => Operator::Start,
                "abort" | "stop" | "a" => Operator::Abort,
                other => {
                    eprintln!("operator: unknown input {other:?}; type `start` or `abort`");
                    continue;
                }
            };
            if tx.send(op).is_err() {
                break;
            }
        }
    });
    rx
}

/// The run loop's memory of what it last logged, so the log records changes rather than every frame.
#[derive(Default)]
struct Seen {
    decision: Option<(diverlink::Gesture, bool)>,
    command: Option<Command>,
    link_alive: Option<bool>,
    last_decision: String,
    last_decided: Option<Decided>,
}

struct Run {
    mission: Mission,
    decider: Box<dyn Decider>,
    vehicle: Vehicle,
    journal: Journal,
    seen: Seen,
    operator: Option<mpsc::Receiver<Operator>>,
}

impl Run {
    fn decision(&mut self, d: Decided) -> anyhow::Result<()> {
        let ev = if d.stalled {
            Event::NoDecision
        } else {
            Event::Decision {
                gesture: d.gesture,
                confidence: d.confidence,
                fired: self.decider.fires().then_some(d.fired),
            }
        };
        self.mission.handle(&ev);
        let key = (d.gesture, d.stalled);
        if d.fired || self.seen.decision != Some(key) {
            self.seen.decision = Some(key);
            self.journal.log("decision", d.t, serde_json::to_value(&d)?)?;
        }
        self.seen.last_decision = if d.stalled {
            "stalled".into()
        } else {
            format!("{} {:.2}", d.gesture, d.confidence)
        };
        self.seen.last_decided = Some(d);
        Ok(())
    }

    /// One control step at recording time `t`: time, vehicle, the frame (None: the source has ended),
    /// operator, then the command goes out.
    fn step(&mut self, t: f64, frame: Option<&diverlink::Frame>, start: bool) -> anyhow::Result<()> {
        self.tick(t)?;
        match frame {
            Some(f) => {
                self.mission.handle(&Event::Diver(f.diver_view()));
                if let Some(d) = self.decider.push(f, t)? {
                    self.decision(d)?;
                }
            }
            None => {
                self.mission.handle(&Event::Diver(None));
                if let Some(d) = self.decider.tick(t) {
                    self.decision(d)?;
                }
            }
        }
        self.send(t, start)
    }

    /// A control step at time `t` while a live source has no new frame: the diver's last box ages in
    /// the mission, and the engine reports a stall once no frame has come for its `stall_after_s`.
    fn idle(&mut self, t: f64, start: bool) -> anyhow::Result<()> {
        self.tick(t)?;
        if let Some(d) = self.decider.tick(t) {
            self.decision(d)?;
        }
        self.send(t, start)
    }

    fn tick(&mut self, t: f64) -> anyhow::Result<()> {
        self.mission.handle(&Event::Tick { now: t });
        let status = self.vehicle.status();
        self.mission.handle(&Event::Vehicle(status));
        if self.seen.link_alive != Some(status.link_alive) {
            self.seen.link_alive = Some(status.link_alive);
            self.journal.log("vehicle", t, serde_json::to_value(status)?)?;
        }
        Ok(())
    }

    /// Operator input, the mission's log, then the mission's command to the vehicle.
    fn send(&mut self, t: f64, start: bool) -> anyhow::Result<()> {
        if start {
            self.mission.handle(&Event::Operator(Operator::Start));
        }
        while let Some(op) = self.operator.as_ref().and_then(|rx| rx.try_recv().ok()) {
            self.journal.log("operator", t, json!({ "operator": op }))?;
            self.mission.handle(&Event::Operator(op));
        }
        for entry in self.mission.drain_log() {
            self.journal.log_tagged(&entry)?;
        }
        let command = self.mission.command();
        let state = self.mission.state_name();
        self.vehicle.send(command, t, state);
        if self.seen.command != Some(command) {
            self.seen.command = Some(command);
            let sticks = self.vehicle.sticks(&command);
            self.journal.log(
                "command",
                t,
                json!({ "state": state, "command": command, "sticks": sticks }),
            )?;
        }
        let (decision, command_text) = (&self.seen.last_decision, describe(&command));
        self.journal
            .status(|| format!("t={t:7.2}s  {state:<20} decision: {decision:<16} command: {command_text}"));
        Ok(())
    }
}

fn describe(c: &Command) -> String {
    match c {
        Command::Neutral => "neutral".into(),
        Command::Hold => "hold".into(),
        Command::Wrench { wrench: w } => format!(
            "surge {:+.2} sway {:+.2} heave {:+.2} yaw {:+.2}",
            w[0], w[1], w[2], w[5]
        ),
    }
}

/// Sleep until `deadline`, waking early on a signal. Returns false when interrupted.
fn sleep_until(deadline: Instant, stop: &Stop) -> bool {
    loop {
        if stop.requested() {
            return false;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return true;
        }
        std::thread::sleep(left.min(Duration::from_millis(20)));
    }
}

/// Wait for the vehicle, arm it (unless `--no-arm`) and set ALT_HOLD. False when a signal came first: the
/// steps not yet taken are skipped, and an arm under way is finished and undone on the way out.
fn start_vehicle(
    vehicle: &mut Vehicle,
    args: &Args,
    wait_heartbeat: Duration,
    journal: &mut Journal,
    stop: &Stop,
) -> anyhow::Result<bool> {
    if vehicle.connection().is_none() {
        return Ok(!stop.requested());
    }
    eprintln!("run: waiting for the vehicle on {} ...", args.mavlink);
    let Some(status) = vehicle.wait_for_vehicle(wait_heartbeat)? else {
        return Ok(false);
    };
    journal.log("vehicle", 0.0, serde_json::to_value(status)?)?;
    // Arms (unless --no-arm) and sets ALT_HOLD, disarming again if that fails; a signal stops between.
    let Some(engaged) = vehicle.engage(Mode::AltHold, !args.no_arm)? else {
        return Ok(false);
    };
    eprintln!(
        "run: vehicle {} in ALT_HOLD{}; throttle {}",
        args.target_system,
        if args.no_arm { "" } else { ", armed" },
        engaged.params.describe()
    );
    Ok(!stop.requested())
}

/// The frames through the mission until the source ends, then `--linger` at the control rate with no
/// frames, so that the mission sees the stream end. "finished", or "interrupted" on a signal.
fn drive(
    run: &mut Run,
    feed: &mut Feed,
    args: &Args,
    wall0: Instant,
    linger: Duration,
    stop: &Stop,
) -> anyhow::Result<&'static str> {
    let control = Duration::from_secs_f64(1.0 / args.control_hz);
    let mut started = args.wait_start;
    let mut last_t: Option<f64> = None;
    loop {
        if stop.requested() {
            return Ok("interrupted");
        }
        let (t, frame) = match feed.next(control)? {
            Next::Frame(t, frame) => (t, Some(frame)),
            Next::Idle(t) => (t, None),
            Next::End => break,
        };
        if !sleep_until(wall0 + Duration::from_secs_f64(t / args.speed), stop) {
            return Ok("interrupted");
        }
        // A live frame grabbed just before an idle step may be handed over just after it.
        let t = last_t.map_or(t, |last| t.max(last));
        last_t = Some(t);
        let start = !started;
        started = true;
        match &frame {
            Some(f) => {
                run.step(t, Some(f), start)?;
                feed.after_step(f, run)?;
            }
            None => run.idle(t, start)?,
        }
    }
    let now = wall0.elapsed().as_secs_f64() * args.speed;
    let end = last_t.map_or(0.0, |t| t + 1.0 / feed.fps()).max(now);
    let mut t = end;
    while t < end + linger.as_secs_f64() {
        if !sleep_until(wall0 + Duration::from_secs_f64(t / args.speed), stop) {
            return Ok("interrupted");
        }
        run.step(t, None, false)?;
        t += control.as_secs_f64();
    }
    Ok("finished")
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // First of all, so that a signal at any later moment stops the run the safe way.
    let stop = Stop::install()?;
    if !(args.speed.is_finite() && args.speed > 0.0 && args.speed <= 1000.0) {
        bail!("--speed must be in (0, 1000], found {}", args.speed);
    }
    let linger = seconds("linger", args.linger, 3600.0)?;
    let wait_heartbeat = seconds("wait-heartbeat", args.wait_heartbeat, 3600.0)?;
    let video = feed::check_video_args(&args)?;
    // Keypoints load (and fail) before anything else opens; video opens once the engine's layout is known.
    let source = if video {
        None
    } else {
        Some(source::load(&args.source)?)
    };
    let mission_cfg = match &args.mission_config {
        Some(p) => MissionConfig::from_file(p)?,
        None => MissionConfig::default(),
    };
    let mission = Mission::new(mission_cfg)?;
    let decider: Box<dyn Decider> = match &args.decisions {
        Some(p) => Box::new(FileDecider::open(p)?),
        None => {
            let engine_cfg = Config::for_engine(args.config.as_deref(), args.bundle.as_deref())?;
            // Refuse a pair whose mission would drop a STOP the engine fires (docs/config.md), before
            // the bundle loads.
            check_chain(&engine_cfg, mission.config())?;
            Box::new(EngineDecider::open(args.bundle.as_deref(), engine_cfg)?)
        }
    };
    let opened = match source {
        Some(src) => Some(Feed::replay(src, decider.as_ref(), &args.source)?),
        None => feed::open_video(&args, decider.as_ref(), &stop)?,
    };
    let Some((mut feed, start_info)) = opened else {
        // A signal while the camera was opening: nothing else is open yet.
        return Ok(stop.exit_code());
    };
    let opts = link_options(&args)?;
    let mut journal = Journal::open(args.log.as_deref())?;

    let mut vehicle = if args.dry_run {
        Vehicle::dry_run(!args.no_arm, opts.control, stop.clone())
    } else {
        Vehicle::link(Link::connect(&args.mavlink, opts)?, stop.clone())
    };
    let started = start_vehicle(&mut vehicle, &args, wait_heartbeat, &mut journal, &stop);
    if matches!(started, Ok(true)) {
        journal.log(
            "start",
            0.0,
            json!({
                "source": args.source.display().to_string(),
                "name": start_info["name"],
                "frames": start_info["frames"],
                "fps": start_info["fps"],
                "live": feed.epoch().is_some(),
                "speed": args.speed,
                "decisions": decider.describe(),
                "mavlink": if args.dry_run { "dry-run".to_string() } else { args.mavlink.clone() },
                "segments": start_info["segments"],
            }),
        )?;
    }
    let operator = (args.wait_start || std::io::stdin().is_terminal()).then(operator_input);
    if args.wait_start {
        eprintln!("run: type `start` (or press Enter) to start the mission, `abort` to stop it");
    }
    let mut run = Run {
        mission,
        decider,
        vehicle,
        journal,
        seen: Seen::default(),
        operator,
    };

    // A live source's frames are stamped on its own clock; a recording starts now.
    let wall0 = feed.epoch().unwrap_or_else(Instant::now);
    let outcome = match started {
        Ok(true) => drive(&mut run, &mut feed, &args, wall0, linger, &stop),
        Ok(false) => Ok("interrupted"),
        Err(e) => Err(e),
    };
    let capture = feed.capture_stats();
    let capture_line = feed.capture_summary();
    let annotated = feed.finish();

    let t_end = wall0.elapsed().as_secs_f64() * args.speed;
    let shut = run.vehicle.shut_down();
    let signal = stop.signal().map(signal_name);
    let reason = match (&outcome, signal) {
        (Ok("interrupted"), Some(name)) => format!("interrupted by {name}"),
        (Ok(r), _) => r.to_string(),
        (Err(e), _) => format!("error: {e:#}"),
    };
    let stats = run.vehicle.stats();
    run.journal.log(
        "end",
        t_end,
        json!({
            "reason": reason,
            "signal": signal,
            "state": run.mission.state_name(),
            "link": stats,
            "engine": run.decider.stats(),
            "capture": capture,
            "annotated_frames": annotated.as_ref().ok().copied().flatten(),
        }),
    )?;
    run.journal.finish()?;
    drop(run);
    if let Some(line) = capture_line {
        eprintln!("run: camera: {line}");
    }
    let outcome = outcome?;
    annotated?;
    shut.context("shutting down: the vehicle may still be armed")?;
    if let Some(s) = stats {
        eprintln!(
            "run: {reason}; sent {} MANUAL_CONTROL, {} HEARTBEAT; received {} ({} malformed, {} ignored)",
            s.manual_control_sent, s.heartbeats_sent, s.received, s.malformed, s.ignored
        );
    }
    Ok(if outcome == "interrupted" {
        stop.exit_code()
    } else {
        ExitCode::SUCCESS
    })
}
