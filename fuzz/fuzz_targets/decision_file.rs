//! Decision files (`diverlink run --decisions`): parse and check, then look decisions up in time as the
//! run loop does on every frame.
#![no_main]

use diverlink::decision_file::DecisionFile;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(file) = DecisionFile::parse(text, "fuzz.jsonl") else {
        return;
    };
    let d = file.decisions();
    assert!(!d.is_empty());
    assert!(d.windows(2).all(|w| w[0].t <= w[1].t));
    assert!(
        d.iter()
            .all(|d| d.t.is_finite() && (0.0..=1.0).contains(&d.confidence))
    );
    assert!(file.at(d[0].t.next_down()).is_none());
    for x in d {
        let held = file.at(x.t).expect("a line's own time finds a decision");
        assert_eq!(held.t, x.t);
    }
    assert!(file.at(f64::INFINITY).is_some() && file.at(f64::NAN).is_none());
});
