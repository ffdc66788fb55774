//! The vehicle end: the ArduSub link and `diverlink run` against a real pymavlink peer on loopback
//! (`tests/peers/vehicle.py`). These measure message rates and reaction times on the wall clock, so
//! they live in a binary of their own, away from the tests that train models. Needs `DIVERLINK_PYTHON`
//! (`source .venv/diverlink.env` after `bash scripts/setup.sh`).

// The Rust side of the peer stays beside its Python script.
#[path = "../peers/peer.rs"]
mod peer;
mod run_common;

mod link_common;
mod mavlink_link;
mod mavlink_run;
mod mavlink_run_engine;
mod mavlink_signals;
mod mavlink_vehicle;
