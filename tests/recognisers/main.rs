//! The recognisers on their own and in the engine: the committed bundle and its format rules, the
//! runtime against candle and PyTorch, ONNX Runtime (feature `onnx`), and the engine's streamed
//! decisions. One test binary (each links candle, ONNX Runtime and OpenCV); the allocation count is the
//! exception, in `tests/recognisers_alloc.rs`, since its counting global allocator would see the other
//! tests' allocations.

#[cfg(feature = "onnx")]
mod onnx_common;

mod engine_stream;
mod recognisers_agree;
mod recognisers_bundle;
#[cfg(feature = "onnx")]
mod recognisers_onnx;
#[cfg(feature = "onnx")]
mod recognisers_onnx_bundle;
mod recognisers_torch;
