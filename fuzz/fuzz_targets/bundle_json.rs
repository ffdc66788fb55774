//! `bundle.json`: parsing and every check that needs no model file, then the round trip that
//! `Bundle::write` relies on (metadata that loaded is written back and loads again, unchanged).
#![no_main]

use std::path::Path;

use diverlink::recognisers::BundleMeta;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("bundle.json");
    let Ok(meta) = BundleMeta::parse(data, path) else {
        return;
    };
    let written = serde_json::to_vec_pretty(&meta).expect("loaded metadata serialises");
    let back = BundleMeta::parse(&written, path).expect("written metadata loads again");
    assert_eq!(back, meta);
});
