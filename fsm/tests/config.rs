//! Loading and validating mission configs: defaults, unknown keys, ranges and the gesture mapping.

use std::path::Path;

use diverlink_fsm::{Behaviour, Gesture, MissionConfig};

#[test]
fn default_is_valid_and_round_trips() {
    let cfg = MissionConfig::default();
    cfg.validate().unwrap();
    let text = cfg.to_toml_string();
    assert_eq!(MissionConfig::from_toml_str(&text).unwrap(), cfg);
}

#[test]
fn unknown_key_is_named() {
    let err = MissionConfig::from_toml_str("[follow]\nstandof_size = 0.4\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("standof_size"), "{err}");
}

#[test]
fn out_of_range_names_the_key() {
    let err = MissionConfig::from_toml_str("[limits]\nspeed_cap = 1.5\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("limits.speed_cap") && err.contains("1.5"), "{err}");
    let err = MissionConfig::from_toml_str("[follow]\ntarget_size = 0.5\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("follow.target_size"), "{err}");
}

#[test]
fn unreachable_engage_size_is_rejected() {
    let err = MissionConfig::from_toml_str("[approach]\nengage_size = 0.3\n")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("approach.engage_size") && err.contains("target_size"),
        "{err}"
    );
}

#[test]
fn mapping_overrides_and_errors() {
    let cfg = MissionConfig::from_toml_str("[gestures]\nYOU = \"back\"\nbuddy_up = \"follow\"\n").unwrap();
    assert_eq!(cfg.behaviour(Gesture::You), Behaviour::Back);
    assert_eq!(cfg.behaviour(Gesture::BuddyUp), Behaviour::Follow);
    assert_eq!(cfg.behaviour(Gesture::Ascend), Behaviour::Ascend);
    let err = MissionConfig::from_toml_str("[gestures]\nWAVE = \"left\"\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("gestures.WAVE"), "{err}");
    let err = MissionConfig::from_toml_str("[gestures]\nSTOP = \"left\"\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("gestures.STOP"), "{err}");
    let err = MissionConfig::from_toml_str("[gestures]\nOKAY = \"left\"\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("gestures.OKAY"), "{err}");
    let err = MissionConfig::from_toml_str("[gestures]\nLEFT = \"jump\"\n")
        .unwrap_err()
        .to_string();
    assert!(err.contains("jump"), "{err}");
}

#[test]
fn file_errors_name_the_file() {
    let err = MissionConfig::from_file(Path::new("no/such/mission.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("no/such/mission.toml"), "{err}");
}

/// The error for this TOML, which must name `key` and mention every one of `words`.
fn rejected(toml: &str, key: &str, words: &[&str]) {
    let err = MissionConfig::from_toml_str(toml)
        .map(|_| ())
        .expect_err(toml)
        .to_string();
    assert!(err.contains(&format!("`{key}`")), "{toml}: {err}");
    for w in words {
        assert!(err.contains(w), "{toml}: {err} (expected {w:?})");
    }
}

#[test]
fn stop_stays_effective() {
    // A threshold no honest STOP reaches, or a run no diver holds, would disable STOP.
    rejected(
        "[stop]\nmin_confidence = 1.0\n",
        "stop.min_confidence",
        &["[0, 0.9]"],
    );
    rejected(
        "[stop]\nmin_confidence = 0.95\n",
        "stop.min_confidence",
        &["[0, 0.9]"],
    );
    rejected("[stop]\npersistence = 1000\n", "stop.persistence", &["1..=10"]);
    rejected("[stop]\npersistence = 0\n", "stop.persistence", &["1..=10"]);
    // STOP is never harder to accept than the gestures that start motion.
    rejected(
        "[decisions]\nmin_confidence = 0.4\n",
        "stop.min_confidence",
        &["decisions.min_confidence"],
    );
    rejected(
        "[stop]\npersistence = 3\n[decisions]\npersistence = 2\n",
        "stop.persistence",
        &["decisions.persistence"],
    );
    let ok = MissionConfig::from_toml_str(
        "[stop]\nmin_confidence = 0.9\npersistence = 10\n[decisions]\nmin_confidence = 0.95\npersistence = 12\n",
    );
    assert!(ok.is_ok(), "{ok:?}");
}

#[test]
fn motions_are_bounded() {
    for k in [
        "vertical_s",
        "lateral_s",
        "surge_s",
        "turn_s",
        "level_s",
        "me_timeout_s",
    ] {
        rejected(
            &format!("[motion]\n{k} = 600\n"),
            &format!("motion.{k}"),
            &["[0, 30]"],
        );
        rejected(
            &format!("[motion]\n{k} = 30.5\n"),
            &format!("motion.{k}"),
            &["[0, 30]"],
        );
        let ok = MissionConfig::from_toml_str(&format!("[motion]\n{k} = 30\n"));
        assert!(ok.is_ok(), "{k}: {ok:?}");
    }
}

#[test]
fn time_limits_are_bounded() {
    for (section, key, hi) in [
        ("search", "timeout_s", "600"),
        ("approach", "timeout_s", "300"),
        ("follow", "max_s", "3600"),
    ] {
        let dotted = format!("{section}.{key}");
        let range = format!("[1, {hi}]");
        for bad in ["0", "0.5", "1e6", "nan", "inf"] {
            rejected(&format!("[{section}]\n{key} = {bad}\n"), &dotted, &[&range]);
        }
        let ok = MissionConfig::from_toml_str(&format!("[{section}]\n{key} = {hi}\n"));
        assert!(ok.is_ok(), "{dotted}: {ok:?}");
    }
    let d = MissionConfig::default();
    assert_eq!(
        (d.search.timeout_s, d.approach.timeout_s, d.follow.max_s),
        (120.0, 30.0, 300.0)
    );
}

#[test]
fn one_gesture_under_two_spellings_is_rejected_naming_both() {
    rejected(
        "[gestures]\nBUDDY_UP = \"follow\"\nbuddy-up = \"ignore\"\n",
        "gestures.buddy-up",
        &["`gestures.BUDDY_UP`", "BUDDY_UP"],
    );
    rejected(
        "[gestures]\nToLeft = \"back\"\nLEFT = \"left\"\n",
        "gestures.ToLeft",
        &["`gestures.LEFT`"],
    );
    let ok = MissionConfig::from_toml_str("[gestures]\nBUDDY_UP = \"follow\"\nLEFT = \"back\"\n");
    assert!(ok.is_ok(), "{ok:?}");
}
