//! The `diverlink` binary's long-running commands end to end, as child processes: `eval` (both
//! protocols, reports and their files) and `train`. One test binary (each links candle, ONNX Runtime
//! and OpenCV); these train models and keep the CPU busy, which is why they are not beside the
//! timing-sensitive vehicle tests.

mod eval_cli;
mod train_cli;
