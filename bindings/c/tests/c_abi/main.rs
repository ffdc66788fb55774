//! The C ABI: the committed header against cbindgen, a C program compiled against it, and the session
//! entry points against the pymavlink peer. One test binary: each links the whole engine (candle, ONNX
//! Runtime and OpenCV in an all-features build).

mod c_program;
mod header;
mod session;
