//! `diverlink run`: keypoints -> engine -> mission -> BlueROV2 over MAVLink.

mod feed;
mod journal;
mod reload;
mod settings;
mod stop;
#[cfg(feature = "video")]
mod video;

use std::io::{BufRead, IsTerminal};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use diverlink::ardusub::{Link, Mode};
use diverlink::config::{LinkConfig, check_chain};
use diverlink::fsm::{Command, Mission, Operator};
use diverlink::session::{
    DecisionSource, DryRunVehicle, EngineSource, FileSource, Input, Interlock, LinkVehicle, Session, Shutdown,
    Step, Vehicle,
};
use serde_json::json;

use feed::{Feed, Next};
use journal::Journal;
use reload::Reload;
use stop::{Stop, signal_name};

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
    /// [default: the config's `link.address`, else udpin:0.0.0.0:14550]
    #[arg(long)]
    mavlink: Option<String>,
    /// Configuration (TOML): a deployment file with `[engine]`, `[mission]` and `[link]` sections, or an
    /// engine config alone; default: the bundle's engine.toml, else the built-in default. Reloaded
    /// while the run goes on when the file changes or on SIGUSR1 (docs/config.md, "Live retuning")
    #[arg(long)]
    config: Option<PathBuf>,
    /// Model bundle directory [default: models/default]
    #[arg(long)]
    bundle: Option<PathBuf>,
    /// Mission configuration (TOML) beside an engine `--config`; default: the documented built-in mission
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
    /// Seconds to wait for the vehicle's first HEARTBEAT [default: `link.wait_heartbeat_s`, 30]
    #[arg(long)]
    wait_heartbeat: Option<f64>,
    /// Our MAVLink system id (the vehicle's SYSID_MYGCS / MAV_GCS_SYSID) [default: `link.system_id`, 255]
    #[arg(long)]
    system_id: Option<u8>,
    /// The vehicle's system id (SYSID_THISMAV) [default: `link.target_system`, 1]
    #[arg(long)]
    target_system: Option<u8>,
    /// MANUAL_CONTROL rate, 10 to 20 Hz [default: `link.control_hz`, 10]
    #[arg(long)]
    control_hz: Option<f64>,
    /// Seconds of vehicle silence that count as link loss [default: `link.vehicle_timeout_s`, 3]
    #[arg(long)]
    vehicle_timeout: Option<f64>,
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
    sent: Option<Command>,
    link_alive: Option<bool>,
    last_decision: String,
}

/// The session and what `diverlink run` adds around it: the log, the status line, the dry run's printout,
/// operator input from stdin and live retuning.
struct Run {
    session: Session<Box<dyn Vehicle>>,
    journal: Journal,
    seen: Seen,
    operator: Option<mpsc::Receiver<Operator>>,
    reload: Option<Reload>,
    dry_run: bool,
}

impl Run {
    /// One control step at time `t`; `start` hands the mission the operator's start first.
    fn step(&mut self, t: f64, input: Input<'_>, start: bool) -> anyhow::Result<Step> {
        if let Some(r) = self.reload.as_mut() {
            r.poll(t, &mut self.session, &mut self.journal)?;
        }
        if start {
            self.session.operator(Operator::Start);
        }
        while let Some(op) = self.operator.as_ref().and_then(|rx| rx.try_recv().ok()) {
            self.journal.log("operator", t, json!({ "operator": op }))?;
            self.session.operator(op);
        }
        let step = self.session.step(t, input)?;
        self.record(&step)?;
        Ok(step)
    }

    /// The step in the log (changes only), the status line and the dry run's printout.
    fn record(&mut self, step: &Step) -> anyhow::Result<()> {
        let t = step.t;
        if self.seen.link_alive != Some(step.vehicle.link_alive) {
            self.seen.link_alive = Some(step.vehicle.link_alive);
            self.journal.log("vehicle", t, serde_json::to_value(step.vehicle)?)?;
        }
        if let Some(d) = &step.decision {
            let key = (d.gesture, d.stalled);
            if d.fired || self.seen.decision != Some(key) {
                self.seen.decision = Some(key);
                self.journal.log("decision", d.t, serde_json::to_value(d)?)?;
            }
            self.seen.last_decision = if d.stalled {
                "stalled".into()
            } else {
                format!("{} {:.2}", d.gesture, d.confidence)
            };
        }
        for entry in &step.log {
            self.journal.log_tagged(entry)?;
        }
        let (command, state) = (step.command, step.state);
        if self.dry_run && self.seen.sent != Some(step.sent) {
            self.seen.sent = Some(step.sent);
            if let Some(m) = step.sticks {
                println!(
                    "t={t:8.3} {state:<20} MANUAL_CONTROL x={} y={} z={} r={}  ({})",
                    m.x,
                    m.y,
                    m.z,
                    m.r,
                    serde_json::to_string(&step.sent).unwrap_or_default()
                );
            }
        }
        if self.seen.command != Some(command) {
            self.seen.command = Some(command);
            let sticks = self.session.vehicle().sticks(&command);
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

pub(crate) fn describe(c: &Command) -> String {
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
    vehicle: &mut LinkVehicle,
    link: &LinkConfig,
    journal: &mut Journal,
    stop: &Stop,
) -> anyhow::Result<bool> {
    eprintln!("run: waiting for the vehicle on {} ...", link.address);
    let Some(status) = vehicle.wait_for_vehicle(Duration::from_secs_f64(link.wait_heartbeat_s))? else {
        return Ok(false);
    };
    journal.log("vehicle", 0.0, serde_json::to_value(status)?)?;
    // Arms (unless --no-arm) and sets ALT_HOLD, disarming again if that fails; a signal stops between.
    let Some(engaged) = vehicle.engage(Mode::AltHold, link.arm)? else {
        return Ok(false);
    };
    eprintln!(
        "run: vehicle {} in ALT_HOLD{}; throttle {}",
        link.target_system,
        if link.arm { ", armed" } else { "" },
        engaged.params.describe()
    );
    Ok(!stop.requested())
}

/// The frames through the session until the source ends, then `--linger` at the control rate with no
/// frames, so that the mission sees the stream end. "finished", or "interrupted" on a signal.
fn drive(
    run: &mut Run,
    feed: &mut Feed,
    args: &Args,
    control_hz: f64,
    wall0: Instant,
    linger: Duration,
    stop: &Stop,
) -> anyhow::Result<&'static str> {
    let control = Duration::from_secs_f64(1.0 / control_hz);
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
                let step = run.step(t, Input::Frame(f), start)?;
                feed.after_step(f, &step, run.session.last_decision())?;
            }
            None => {
                run.step(t, Input::Idle, start)?;
            }
        }
    }
    let now = wall0.elapsed().as_secs_f64() * args.speed;
    let end = last_t.map_or(0.0, |t| t + 1.0 / feed.fps()).max(now);
    let mut t = end;
    while t < end + linger.as_secs_f64() {
        if !sleep_until(wall0 + Duration::from_secs_f64(t / args.speed), stop) {
            return Ok("interrupted");
        }
        run.step(t, Input::Ended, false)?;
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
    let video = feed::check_video_args(&args)?;
    // Keypoints load (and fail) before anything else opens; video opens once the engine's layout is known.
    let source = if video {
        None
    } else {
        Some(diverlink::sdg11::Keypoints::read(&args.source)?)
    };
    let setup = settings::Settings::load(&args)?;
    let link_cfg = setup.link.clone();
    let mission = Mission::new(setup.mission.clone())?;
    let decider: Box<dyn DecisionSource> = match &args.decisions {
        Some(p) => Box::new(FileSource::open(p)?),
        None => {
            // Refuse a pair whose mission would drop a STOP the engine fires (docs/config.md), before
            // the bundle loads.
            check_chain(&setup.engine, &setup.mission)?;
            Box::new(EngineSource::open(args.bundle.as_deref(), setup.engine.clone())?)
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
    let opts = link_cfg.options().map_err(|e| {
        anyhow::anyhow!("{} {}", settings::flag_for(&e.key).unwrap_or(&e.key), e.message)
    })?;
    let mut journal = Journal::open(args.log.as_deref())?;

    let interlock: Arc<dyn Interlock> = stop.clone();
    let (vehicle, started): (Box<dyn Vehicle>, anyhow::Result<bool>) = if args.dry_run {
        let v = DryRunVehicle::new(link_cfg.arm, opts.control).with_interlock(interlock);
        (Box::new(v), Ok(!stop.requested()))
    } else {
        let mut v = LinkVehicle::new(Link::connect(&link_cfg.address, opts)?).with_interlock(interlock);
        stop.guard(v.link());
        let started = start_vehicle(&mut v, &link_cfg, &mut journal, &stop);
        (Box::new(v), started)
    };
    let about = decider.describe();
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
                "decisions": about,
                "config": setup.path.as_ref().map(|p| p.display().to_string()),
                "mavlink": if args.dry_run { "dry-run".to_string() } else { link_cfg.address.clone() },
                "segments": start_info["segments"],
            }),
        )?;
    }
    let operator = (args.wait_start || std::io::stdin().is_terminal()).then(operator_input);
    if args.wait_start {
        eprintln!("run: type `start` (or press Enter) to start the mission, `abort` to stop it");
    }
    let reload = match (&setup.path, &args.decisions) {
        (Some(p), None) => Some(Reload::watch(p, setup.clone())?),
        _ => None,
    };
    let mut run = Run {
        session: Session::new(mission, decider, vehicle),
        journal,
        seen: Seen::default(),
        operator,
        reload,
        dry_run: args.dry_run,
    };

    // A live source's frames are stamped on its own clock; a recording starts now.
    let wall0 = feed.epoch().unwrap_or_else(Instant::now);
    let outcome = match started {
        Ok(true) => drive(&mut run, &mut feed, &args, link_cfg.control_hz, wall0, linger, &stop),
        Ok(false) => Ok("interrupted"),
        Err(e) => Err(e),
    };
    let capture = feed.capture_stats();
    let annotated = feed.finish();

    let t_end = wall0.elapsed().as_secs_f64() * args.speed;
    let shut = run.session.shut_down();
    if args.dry_run && matches!(shut, Ok(Shutdown { disarmed: true })) {
        println!("disarm (dry run)");
    }
    let signal = stop.signal().map(signal_name);
    let reason = match (&outcome, signal) {
        (Ok("interrupted"), Some(name)) => format!("interrupted by {name}"),
        (Ok(r), _) => r.to_string(),
        (Err(e), _) => format!("error: {e:#}"),
    };
    let stats = run.session.vehicle().stats();
    run.journal.log(
        "end",
        t_end,
        json!({
            "reason": reason,
            "signal": signal,
            "state": run.session.mission().state_name(),
            "link": stats,
            "engine": run.session.source().stats(),
            "capture": capture,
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
