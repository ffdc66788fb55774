//! The frame `.npy` reader: any bytes as a frame file of an SDG11 clip, through the header cache as a
//! clip reads its frames, then into frames as the clip loader makes them.
#![no_main]

use diverlink::Frame;
use diverlink::keypoints::Layout;
use diverlink::sdg11::npy::{HeaderCache, NpyArray, parse_npy, parse_npy_cached};
use libfuzzer_sys::fuzz_target;

/// Same shape and the same value bits (NaN included, which `==` never equals).
fn same(a: Option<&NpyArray>, b: Option<&NpyArray>) -> bool {
    let bits = |a: &NpyArray| {
        (
            a.shape.clone(),
            a.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        )
    };
    a.map(bits) == b.map(bits)
}

fuzz_target!(|data: &[u8]| {
    let plain = parse_npy(data, "fuzz.npy");
    // The second read of the same bytes takes its header from the cache: same answer.
    let mut cache = HeaderCache::default();
    let first = parse_npy_cached(data, "fuzz.npy", &mut cache);
    let cached = parse_npy_cached(data, "fuzz.npy", &mut cache);
    assert!(same(plain.as_ref().ok(), first.as_ref().ok()));
    assert!(same(first.as_ref().ok(), cached.as_ref().ok()));
    let Ok(arr) = plain else { return };
    assert_eq!(arr.shape.iter().product::<usize>(), arr.data.len());
    // A frame file is (F,) or (1, F), a clip file (T, F); F names the layout.
    if let Some(&f) = arr.shape.last()
        && Layout::from_len(f).is_some()
    {
        for row in arr.data.chunks_exact(f) {
            let _ = Frame::from_values(row);
        }
    }
});
