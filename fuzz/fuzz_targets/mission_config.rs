//! The mission's TOML config: parse and validate, then the round trip of `--print-config` (a config that
//! loaded is written back and loads again, unchanged).
#![no_main]

use diverlink_fsm::MissionConfig;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(config) = MissionConfig::from_toml_str(text) else {
        return;
    };
    let back = MissionConfig::from_toml_str(&config.to_toml_string()).expect("written config loads again");
    assert_eq!(back, config);
});
