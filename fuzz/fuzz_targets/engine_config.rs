//! The engine's TOML config: parse, validate and resolve, then the round trip of `diverlink config` and
//! `diverlink tune` (a config that loaded is written back and loads again, unchanged).
#![no_main]

use diverlink::config::Config;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(config) = Config::from_toml_str(text) else {
        return;
    };
    config.resolve().expect("a config that loaded resolves");
    let back = Config::from_toml_str(&config.to_toml_string()).expect("written config loads again");
    assert_eq!(back, config);
});
