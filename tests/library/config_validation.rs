//! Config loading: defaults round-trip, every kind of bad value is an error naming its key, the shipped
//! bundle config is valid, the CLI checks files (and an engine / mission pair), `run` refuses a pair
//! that disagrees on STOP, and the file watcher sees changes.

use std::process::Command;

use diverlink::config::{Config, ConfigError, ConfigWatcher};
use diverlink::default_bundle_dir;
use diverlink::gesture::{Gesture, Kind};
use diverlink::keypoints::{Frame, Layout};
use diverlink::sdg11::write_array_npy;

fn err(toml: &str) -> ConfigError {
    Config::from_toml_str(toml).expect_err(toml)
}

#[test]
fn default_round_trips_and_partial_files_take_defaults() {
    let d = Config::default();
    assert_eq!(Config::from_toml_str(&d.to_toml_string()).unwrap(), d);
    let c = Config::from_toml_str("[window]\nstride = 3\n").unwrap();
    assert_eq!(c.window.stride, 3);
    assert_eq!(c.fusion, d.fusion);
    assert_eq!(Config::from_toml_str("").unwrap(), d);
}

#[test]
fn unknown_keys_and_wrong_types_name_the_key() {
    let e = err("[fusion]\nmlp_spann = 3\n").to_string();
    assert!(e.contains("mlp_spann"), "{e}");
    let e = err("[window]\nstride = \"two\"\n").to_string();
    assert!(e.contains("stride") || e.contains("window"), "{e}");
    let e = err("[policy.class.STOP]\nhodl = 1\n").to_string();
    assert!(e.contains("hodl"), "{e}");
    let e = err("[fusion]\nmethod = \"median\"\n").to_string();
    assert!(e.contains("median") && e.contains("kind_aware"), "{e}");
}

#[test]
fn out_of_range_values_name_the_key() {
    for (toml, key) in [
        ("[fusion]\nsttr_weight_static = 1.5", "fusion.sttr_weight_static"),
        ("[fusion]\nmlp_span = 0", "fusion.mlp_span"),
        (
            "[fusion]\nmlp_span = 5\nmlp_min_usable = 6",
            "fusion.mlp_min_usable",
        ),
        ("[window]\nstride = 0", "window.stride"),
        ("[gate]\nstatic_min_mlp = 1.5", "gate.static_min_mlp"),
        ("[window]\nmin_frames = 61", "window.min_frames"),
        ("[stream]\nstall_after_s = nan", "stream.stall_after_s"),
        (
            "[calibration]\nsttr_temperature = 0.0",
            "calibration.sttr_temperature",
        ),
        (
            "[policy.default]\nenter = 0.6\nexit = 0.3\nmargin = 0.1\nhold = 0\nrefractory_s = 1.0",
            "policy.default.hold",
        ),
    ] {
        assert_eq!(err(toml).key(), Some(key), "{toml}");
    }
}

#[test]
fn thresholds_that_can_never_fire_are_rejected() {
    let e = err("[policy.class.OKAY]\nenter = 1.0\n");
    assert_eq!(e.key(), Some("policy.class.OKAY.enter"));
    assert!(e.to_string().contains("never fire"), "{e}");
    assert_eq!(
        err("[policy.class.LEVEL]\nmargin = 1.0\n").key(),
        Some("policy.class.LEVEL.margin")
    );
    // Exit at or above enter leaves no hysteresis band: a gesture would release the step it fires.
    assert_eq!(
        err("[policy.class.ME]\nexit = 0.7\nenter = 0.7\n").key(),
        Some("policy.class.ME.exit")
    );
    assert_eq!(
        err("[policy.class.WAVE]\nenter = 0.5\n").key(),
        Some("policy.class.WAVE")
    );
    assert_eq!(
        err("[policy.class.NONE]\nenter = 0.5\n").key(),
        Some("policy.class.NONE")
    );
    assert_eq!(
        err("[policy.class.OK]\nhold = 1\n[policy.class.OKAY]\nhold = 2\n").key(),
        Some("policy.class.OKAY")
    );
}

#[test]
fn kinds_table_and_class_overrides_resolve() {
    let c = Config::from_toml_str("[kinds]\nLEVEL = \"dynamic\"\n[policy.class.\"BUDDY UP\"]\nhold = 9\n")
        .unwrap();
    let r = c.resolve().unwrap();
    assert_eq!(r.kinds[Gesture::Level.index()], Kind::Dynamic);
    assert_eq!(r.kinds[Gesture::Ascend.index()], Kind::Static);
    assert_eq!(r.policy[Gesture::BuddyUp.index()].hold, 9);
    assert_eq!(r.policy[Gesture::BuddyUp.index()].enter, c.policy.default.enter);
    assert!(
        err("[kinds]\nLEVEL = \"wobbly\"\n")
            .to_string()
            .contains("wobbly")
    );
}

#[test]
fn held_dynamic_names_gestures() {
    let r = Config::from_toml_str("[gate]\nheld_dynamic = [\"BUDDY_UP\", \"YOU\"]\n")
        .unwrap()
        .resolve()
        .unwrap();
    let held: Vec<Gesture> = Gesture::ALL
        .into_iter()
        .filter(|g| r.held_dynamic[g.index()])
        .collect();
    assert_eq!(held, [Gesture::BuddyUp, Gesture::You]);
    for (toml, key) in [
        ("[gate]\nheld_dynamic = [\"WAVE\"]\n", "gate.held_dynamic.WAVE"),
        ("[gate]\nheld_dynamic = [\"NONE\"]\n", "gate.held_dynamic.NONE"),
    ] {
        assert_eq!(err(toml).key(), Some(key), "{toml}");
    }
    // A kinds table that makes BUDDY_UP static does not trip over the list: the entry is moot.
    assert!(
        Config::from_toml_str("[kinds]\nBUDDY_UP = \"static\"\n[gate]\nheld_dynamic = [\"BUDDY_UP\"]\n")
            .is_ok()
    );
}

#[test]
fn shipped_bundle_config_is_valid() {
    let dir = default_bundle_dir();
    let c = Config::for_bundle_dir(&dir).unwrap();
    assert_eq!(c.window.len, 60);
}

#[test]
fn cli_checks_files_and_prints_a_loadable_default() {
    let exe = env!("CARGO_BIN_EXE_diverlink");
    let out = Command::new(exe)
        .args(["config", "--print-default"])
        .output()
        .unwrap();
    assert!(out.status.success());
    Config::from_toml_str(&String::from_utf8(out.stdout).unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[fusion]\nsttr_weight_dynamic = 2.0\n").unwrap();
    let out = Command::new(exe)
        .args(["config", "--check"])
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(
        msg.contains("fusion.sttr_weight_dynamic") && msg.contains("bad.toml"),
        "{msg}"
    );
}

#[test]
fn watcher_reports_changes_once() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("engine.toml");
    std::fs::write(&p, "[window]\nstride = 2\n").unwrap();
    let mut w = ConfigWatcher::new(&p);
    assert!(w.poll().is_none());
    std::fs::write(&p, "[window]\nstride = 4\n").unwrap();
    let later = std::time::SystemTime::now() + std::time::Duration::from_secs(5);
    std::fs::File::options()
        .write(true)
        .open(&p)
        .unwrap()
        .set_modified(later)
        .unwrap();
    assert_eq!(w.poll().unwrap().unwrap().window.stride, 4);
    assert!(w.poll().is_none());
    std::fs::write(&p, "[window]\nstride = 0\n").unwrap();
    let later2 = later + std::time::Duration::from_secs(5);
    std::fs::File::options()
        .write(true)
        .open(&p)
        .unwrap()
        .set_modified(later2)
        .unwrap();
    assert_eq!(w.poll().unwrap().unwrap_err().key(), Some("window.stride"));
}

#[test]
fn run_refuses_an_engine_stop_the_mission_would_drop_naming_both_fields() {
    let exe = env!("CARGO_BIN_EXE_diverlink");
    let dir = tempfile::tempdir().unwrap();
    let source = dir.path().join("still.npy");
    let frames = vec![Frame::empty(Layout::Holistic); 30];
    write_array_npy(&source, &frames).unwrap();
    // Valid on its own, as `tune` used to write it: STOP enter 0.3 under the mission's 0.5.
    let engine = dir.path().join("engine.toml");
    std::fs::write(
        &engine,
        "[policy.class.STOP]\nenter = 0.3\nexit = 0.18\nhold = 2\n",
    )
    .unwrap();
    Config::from_file(&engine).unwrap();
    let lowered = dir.path().join("mission.toml");
    std::fs::write(&lowered, "[stop]\nmin_confidence = 0.3\n").unwrap();
    let run = |mission: Option<&std::path::Path>| {
        let mut cmd = Command::new(exe);
        cmd.arg("run")
            .arg("--source")
            .arg(&source)
            .arg("--config")
            .arg(&engine)
            .args(["--dry-run", "--no-arm", "--speed", "1000", "--linger", "0"])
            .stdin(std::process::Stdio::null());
        if let Some(m) = mission {
            cmd.arg("--mission-config").arg(m);
        }
        cmd.output().unwrap()
    };
    let out = run(None);
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "started:\n{msg}");
    assert!(
        msg.contains("policy.class.STOP.enter") && msg.contains("0.3") && msg.contains("stop.min_confidence"),
        "{msg}"
    );
    assert!(
        !String::from_utf8_lossy(&out.stdout).contains("MANUAL_CONTROL"),
        "it ran"
    );
    // The same engine with a mission that accepts its STOPs runs.
    let out = run(Some(&lowered));
    assert!(
        out.status.success() && String::from_utf8_lossy(&out.stdout).contains("MANUAL_CONTROL"),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );

    // `config --check` checks the pair when given the mission, and the engine file alone otherwise.
    let check = |mission: Option<&std::path::Path>| {
        let mut cmd = Command::new(exe);
        cmd.args(["config", "--check"]).arg(&engine);
        if let Some(m) = mission {
            cmd.arg("--mission-config").arg(m);
        }
        cmd.output().unwrap()
    };
    assert!(check(None).status.success());
    assert!(check(Some(&lowered)).status.success());
    let default_mission = dir.path().join("default-mission.toml");
    std::fs::write(&default_mission, "").unwrap();
    let out = check(Some(&default_mission));
    assert_eq!(out.status.code(), Some(1));
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(
        msg.contains("policy.class.STOP.enter")
            && msg.contains("stop.min_confidence")
            && msg.contains("engine.toml"),
        "{msg}"
    );
}

#[test]
fn cli_checks_a_deployment_file_naming_the_dotted_key_across_sections() {
    let exe = env!("CARGO_BIN_EXE_diverlink");
    let dir = tempfile::tempdir().unwrap();
    let check = |text: &str| {
        let p = dir.path().join("deploy.toml");
        std::fs::write(&p, text).unwrap();
        let out = Command::new(exe)
            .args(["config", "--check"])
            .arg(&p)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    std::fs::write(dir.path().join("mission.toml"), "[follow]\nkp_yaw = 0.3\n").unwrap();
    let ok = "[engine.window]\nstride = 2\n[mission]\ninclude = \"mission.toml\"\n\
              [link]\naddress = \"udpout:127.0.0.1:14550\"\n";
    assert_eq!(check(ok).0, Some(0));
    let (code, msg) = check("[engine.fusion]\nsttr_weight_dynamic = 2.0\n");
    assert_eq!(code, Some(1));
    assert!(
        msg.contains("`engine.fusion.sttr_weight_dynamic`") && msg.contains("deploy.toml"),
        "{msg}"
    );
    let (_, msg) = check("[link]\ncontrol_hz = 50.0\n");
    assert!(msg.contains("`link.control_hz`"), "{msg}");
    // STOP along the chain: the engine's enter below the mission's threshold.
    let (code, msg) =
        check("[engine.policy.class.STOP]\nenter = 0.4\nexit = 0.2\n[mission.stop]\nmin_confidence = 0.5\n");
    assert_eq!(code, Some(1));
    assert!(
        msg.contains("engine.policy.class.STOP.enter") && msg.contains("stop.min_confidence"),
        "{msg}"
    );
    // The mission's second gate: refused with what to do instead.
    let (code, msg) = check("[mission.decisions]\npersistence = 3\n");
    assert_eq!(code, Some(1));
    assert!(
        msg.contains("`mission.decisions`") && msg.contains("engine.policy"),
        "{msg}"
    );
}
