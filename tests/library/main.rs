//! The library's data, synthesis, configuration and evaluation, through its API and the commands over
//! it: SDG11 trees and files, synthetic divers, config validation and live reload, metrics, reports,
//! stream scoring, the transfer protocol and tuning. One test binary: each binary links candle, ONNX
//! Runtime and OpenCV, and the link dominated the test build when every file was its own.
//!
//! Every test writes only into its own temporary folder and gives the binary it spawns explicit paths, so
//! the tests share the process (and its threads) safely.

mod sdg11_common;

mod config_validation;
mod eval_metrics;
mod eval_report;
mod eval_streams;
mod eval_transfer;
mod eval_tune;
mod sdg11_defects;
mod sdg11_fixture;
mod sdg11_inspect;
mod sdg11_tree;
mod synth_degrade;
mod synth_determinism;
mod synth_families;
mod synth_layout;
