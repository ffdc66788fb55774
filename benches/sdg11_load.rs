//! Loading the full SDG11 size (11 classes x 80 clips x 60 frame files = 52,800 float64 .npy files)
//! from a tree generated in a temporary folder during setup.
//!
//! `cargo bench --bench sdg11_load`

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use diverlink::gesture::Gesture;
use diverlink::keypoints::{Frame, Part};
use diverlink::sdg11::npy::{HeaderCache, parse_npy, parse_npy_cached};
use diverlink::sdg11::write::write_clip_frames;
use diverlink::sdg11::{LoadOptions, load};
use rayon::prelude::*;

const CLIPS: usize = 80;
const FRAMES: usize = 60;

fn frame(class: usize, clip: usize, t: usize) -> Frame {
    let v: Vec<f64> = (0..225)
        .map(|i| 0.2 + 0.5 * (((i * 7 + t * 3 + clip * 11 + class * 13) % 97) as f64 / 97.0))
        .collect();
    let mut f = Frame::from_values(&v).expect("valid synthetic frame");
    // Hands missing now and then, as in real recordings.
    if (t + clip).is_multiple_of(3) {
        f.clear_part(Part::LeftHand);
    }
    f
}

fn write_tree(root: &Path) {
    let jobs: Vec<(usize, usize)> = (0..Gesture::SDG11.len())
        .flat_map(|c| (1..=CLIPS).map(move |s| (c, s)))
        .collect();
    jobs.par_iter().for_each(|&(c, s)| {
        let frames: Vec<Frame> = (0..FRAMES).map(|t| frame(c, s, t)).collect();
        let dir = root.join(Gesture::SDG11[c].name()).join(s.to_string());
        write_clip_frames(&dir, &frames).expect("write bench tree");
    });
}

fn bench(c: &mut Criterion) {
    let tmp = tempfile::tempdir().expect("temp dir");
    write_tree(tmp.path());
    let opts = LoadOptions::default();
    let ds = load(tmp.path(), &opts).expect("bench tree loads");
    assert_eq!(ds.clips.len(), Gesture::SDG11.len() * CLIPS);

    let mut g = c.benchmark_group("sdg11_load");
    g.sample_size(10);
    g.bench_function("full_tree_52800_files", |b| {
        b.iter(|| load(tmp.path(), &opts).expect("load"))
    });
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    g.bench_function("full_tree_52800_files_1_thread", |b| {
        b.iter(|| one_thread.install(|| load(tmp.path(), &opts).expect("load")))
    });
    g.finish();

    let bytes = std::fs::read(tmp.path().join("ASCEND/1/0.npy")).expect("frame file");
    c.bench_function("sdg11_parse_one_frame_npy", |b| {
        b.iter(|| parse_npy(&bytes, "0.npy").expect("parse"))
    });
    // As inside a clip: the header of the previous frame file is reused when its bytes are identical.
    let mut cache = HeaderCache::default();
    c.bench_function("sdg11_parse_one_frame_npy_cached_header", |b| {
        b.iter(|| parse_npy_cached(&bytes, "0.npy", &mut cache).expect("parse"))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
