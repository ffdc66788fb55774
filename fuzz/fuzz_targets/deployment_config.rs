//! The deployment TOML (`[engine]`, `[mission]`, `[link]`, each a section or an include): parse and
//! validate every section, then the check across sections (STOP's thresholds along the chain). Includes
//! point into a folder that does not exist, so they are refused, never read.
#![no_main]

use std::path::Path;

use diverlink::config::Deployment;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(deployment) = Deployment::from_toml_str(text, Path::new("/nonexistent-fuzz/deploy.toml")) else {
        return;
    };
    let _ = deployment.check();
});
