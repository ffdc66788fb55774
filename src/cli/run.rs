//! `diverlink run`: keypoints -> engine -> mission -> BlueROV2 over MAVLink.

mod decisions;
mod feed;
mod journal;
mod source;
mod vehicle;
#[cfg(feature = "video")]
mod video;

use std::io::{BufRead, IsTerminal};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use diverlink::ardusub::{ControlMap, Link, Mode, Options};
use diverlink::fsm::{Command, DiverBox, Event, Mission, MissionConfig, Operator};
use serde_json::json;

use decisions::{Decided, Decider, EngineDecider, FileDecider};
use feed::Feed;
use journal::Journal;
use vehicle::Vehicle;

#[derive(clap::Args)]
pub struct Args {
    /// Keypoints: a recording `streams/<name>.npy` of shape (N, F) (its `.csv` beside it is read when
    /// present) or a clip directory of `<frame>.npy` files. With `--features video` also a video file
    /// (.mp4/.avi/.mkv/.mov), a camera (`camera:0` or `0`), an image folder or a GStreamer pipeline
    /// (`gst:...` or anything with ` ! `), turned into keypoints by the MediaPipe extractor
    #[arg(long)]
    source: PathBuf,
    /// Write the video source's frames, annotated with keypoints, votes, decision, mission state and
    /// command, to this MP4 (feature `video`)
    #[arg(long)]
    annotate: Option<PathBuf>,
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

    /// One control step at recording time `t`: time, vehicle, operator, then the command goes out.
    fn step(&mut self, t: f64, frame: Option<&diverlink::Frame>, start: bool) -> anyhow::Result<()> {
        self.mission.handle(&Event::Tick { now: t });
        let status = self.vehicle.status();
        self.mission.handle(&Event::Vehicle(status));
        if self.seen.link_alive != Some(status.link_alive) {
            self.seen.link_alive = Some(status.link_alive);
            self.journal.log("vehicle", t, serde_json::to_value(status)?)?;
        }
        match frame {
            Some(f) => {
                let diver = f.bbox().map(|b| {
                    let (cx, cy) = b.center();
                    DiverBox {
                        cx: cx.into(),
                        cy: cy.into(),
                        w: b.width().into(),
                        h: b.height().into(),
                    }
                });
                self.mission.handle(&Event::Diver(diver));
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

/// Sleep until `deadline`, waking early on Ctrl-C. Returns false when interrupted.
fn sleep_until(deadline: Instant, stop: &AtomicBool) -> bool {
    loop {
        if stop.load(Ordering::SeqCst) {
            return false;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return true;
        }
        std::thread::sleep(left.min(Duration::from_millis(20)));
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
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
        None => Box::new(EngineDecider::open(
            args.bundle.as_deref(),
            args.config.as_deref(),
        )?),
    };
    let (mut feed, start_info) = match source {
        Some(src) => Feed::replay(src, decider.as_ref(), &args.source)?,
        None => feed::open_video(&args, decider.as_ref())?,
    };
    let opts = link_options(&args)?;
    let mut journal = Journal::open(args.log.as_deref())?;

    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst))
            .context("installing the Ctrl-C handler")?;
    }

    let vehicle = if args.dry_run {
        Vehicle::DryRun {
            armed: !args.no_arm,
            map: opts.control,
            last: None,
        }
    } else {
        let link = Link::connect(&args.mavlink, opts)?;
        eprintln!("run: waiting for the vehicle on {} ...", args.mavlink);
        let status = link.wait_for_vehicle(wait_heartbeat)?;
        journal.log("vehicle", 0.0, serde_json::to_value(status)?)?;
        // Arms (unless --no-arm) and sets ALT_HOLD, disarming again if that fails.
        let engaged = link.engage(Mode::AltHold, !args.no_arm)?;
        eprintln!(
            "run: vehicle {} in ALT_HOLD{}; throttle {}",
            args.target_system,
            if args.no_arm { "" } else { ", armed" },
            engaged.params.describe()
        );
        Vehicle::Link(link)
    };
    journal.log(
        "start",
        0.0,
        json!({
            "source": args.source.display().to_string(),
            "name": start_info["name"],
            "frames": start_info["frames"],
            "fps": start_info["fps"],
            "speed": args.speed,
            "decisions": decider.describe(),
            "mavlink": if args.dry_run { "dry-run".to_string() } else { args.mavlink.clone() },
            "segments": start_info["segments"],
        }),
    )?;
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

    let wall0 = Instant::now();
    let mut outcome: anyhow::Result<&str> = Ok("finished");
    let dt = 1.0 / feed.fps();
    let mut last_t = None;
    loop {
        let (t, frame) = match feed.next_frame() {
            Ok(Some(next)) => next,
            Ok(None) => break,
            Err(e) => {
                outcome = Err(e);
                break;
            }
        };
        if !sleep_until(wall0 + Duration::from_secs_f64(t / args.speed), &stop) {
            outcome = Ok("interrupted");
            break;
        }
        let first = last_t.is_none();
        last_t = Some(t);
        let stepped = run
            .step(t, Some(&frame), first && !args.wait_start)
            .and_then(|()| feed.after_step(&frame, &run));
        if let Err(e) = stepped {
            outcome = Err(e);
            break;
        }
    }
    let annotated = feed.finish();
    // Linger past the last frame at the control rate, so the mission sees the stream end.
    if matches!(outcome, Ok("finished")) {
        let end = last_t.map_or(0.0, |t| t + dt);
        let step = 1.0 / args.control_hz;
        let mut t = end;
        while t < end + linger.as_secs_f64() {
            if !sleep_until(wall0 + Duration::from_secs_f64(t / args.speed), &stop) {
                outcome = Ok("interrupted");
                break;
            }
            if let Err(e) = run.step(t, None, false) {
                outcome = Err(e);
                break;
            }
            t += step;
        }
    }

    let t_end = wall0.elapsed().as_secs_f64() * args.speed;
    let shut = run.vehicle.shut_down(!args.no_arm);
    let reason = match &outcome {
        Ok(r) => r.to_string(),
        Err(e) => format!("error: {e:#}"),
    };
    let stats = run.vehicle.stats();
    run.journal.log(
        "end",
        t_end,
        json!({
            "reason": reason,
            "state": run.mission.state_name(),
            "link": stats,
            "engine": run.decider.stats(),
            "annotated_frames": annotated.as_ref().ok().copied().flatten(),
        }),
    )?;
    run.journal.finish()?;
    drop(run);
    let outcome = outcome?;
    annotated?;
    shut.context("shutting down: the vehicle may still be armed")?;
    if let Some(s) = stats {
        eprintln!(
            "run: {outcome}; sent {} MANUAL_CONTROL, {} HEARTBEAT; received {} ({} malformed, {} ignored)",
            s.manual_control_sent, s.heartbeats_sent, s.received, s.malformed, s.ignored
        );
    }
    Ok(if outcome == "interrupted" {
        ExitCode::from(130)
    } else {
        ExitCode::SUCCESS
    })
}
