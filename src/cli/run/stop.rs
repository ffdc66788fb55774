//! How `diverlink run` stops on a signal. SIGINT (Ctrl-C), SIGTERM (what systemd, docker and BlueOS send
//! to stop a service) and SIGHUP all stop it the same safe way: the sticks go neutral at once, then the
//! run loop ends, disarms what it armed, writes the log's `end` and exits with 128 + the signal number.
//! SIGHUP does not reload the configuration; it stops, so that it never kills the process with the sticks
//! in force (SIGUSR1 reloads: `reload.rs`).

use std::process::ExitCode;
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use std::time::Duration;

use anyhow::Context;
use diverlink::ardusub::Link;
use diverlink::fsm::Command;
use diverlink::session::Interlock;
use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use signal_hook::iterator::Signals;

/// The signals that stop the run.
const STOPPING: [i32; 3] = [SIGINT, SIGTERM, SIGHUP];

pub fn signal_name(signal: i32) -> &'static str {
    match signal {
        SIGINT => "SIGINT",
        SIGTERM => "SIGTERM",
        SIGHUP => "SIGHUP",
        _ => "signal",
    }
}

/// Shared between the run and the thread that receives the signals.
pub struct Stop {
    state: Mutex<State>,
}

#[derive(Default)]
struct State {
    /// The first stopping signal received.
    signal: Option<i32>,
    /// The link whose sticks go neutral the moment a signal arrives, when there is one.
    link: Weak<Link>,
}

impl Stop {
    /// Take over SIGINT, SIGTERM and SIGHUP for the rest of the process.
    pub fn install() -> anyhow::Result<Arc<Stop>> {
        let stop = Arc::new(Stop {
            state: Mutex::new(State::default()),
        });
        let mut signals = Signals::new(STOPPING).context("installing the SIGINT/SIGTERM/SIGHUP handlers")?;
        let watcher = stop.clone();
        std::thread::Builder::new()
            .name("signals".into())
            .spawn(move || {
                for signal in signals.forever() {
                    watcher.on_signal(signal);
                }
            })
            .context("starting the signal thread")?;
        Ok(stop)
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Runs on the signal thread, so it works whatever the run loop is blocked in.
    fn on_signal(&self, signal: i32) {
        let mut st = self.lock();
        let first = st.signal.is_none();
        let exit_with = *st.signal.get_or_insert(signal);
        let link = st.link.upgrade();
        // Under the lock: once the signal is recorded no motion can be handed to the link any more.
        if let Some(l) = &link {
            l.set_command(Command::Neutral);
        }
        drop(st);
        if first {
            eprintln!(
                "\nrun: {}: stopping (neutral, then disarm); send it again to exit at once",
                signal_name(signal)
            );
            return;
        }
        // A second signal: whatever the run is doing (a disarm that is not confirmed, a camera that does
        // not open) takes too long for the operator. Leave with the sticks neutral on the wire.
        if let Some(l) = &link {
            std::thread::sleep(l.options().control_period() + Duration::from_millis(20));
        }
        eprintln!(
            "run: {} again: exiting now, sticks neutral{}",
            signal_name(signal),
            if link.is_some() {
                "; the vehicle may still be armed"
            } else {
                ""
            }
        );
        std::process::exit(128 + exit_with);
    }

    /// The signal that stopped the run, once one has arrived.
    pub fn signal(&self) -> Option<i32> {
        self.lock().signal
    }

    pub fn requested(&self) -> bool {
        self.signal().is_some()
    }

    /// From now on a signal puts `link`'s sticks to neutral itself, before the run loop hears of it.
    pub fn guard(&self, link: &Arc<Link>) {
        self.lock().link = Arc::downgrade(link);
    }


    /// 128 + the signal number, as a shell reports a process killed by it (130 SIGINT, 143 SIGTERM,
    /// 129 SIGHUP); 0 when no signal came.
    pub fn exit_code(&self) -> ExitCode {
        self.signal()
            .map_or(ExitCode::SUCCESS, |s| ExitCode::from(128 + s as u8))
    }
}

impl Interlock for Stop {
    fn stopped(&self) -> bool {
        self.requested()
    }

    /// Hand `command` to the link unless a signal has arrived (then neutral), atomically with the signal
    /// thread, so that a step that was under way when the signal came cannot undo its neutral.
    fn set_command(&self, link: &Link, command: Command) {
        let st = self.lock();
        link.set_command(if st.signal.is_some() {
            Command::Neutral
        } else {
            command
        });
    }
}
