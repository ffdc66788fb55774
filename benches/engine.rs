//! Engine cost per frame: ST-TR + MLP + arbiter at stride 1 (the worst case), the MLP and arbiter alone,
//! and the same with the MLP's mirror look.

use criterion::{Criterion, criterion_group, criterion_main};
use diverlink::config::Config;
use diverlink::default_bundle_dir;
use diverlink::engine::Engine;
use diverlink::engine::bench::synthetic_frames;
use diverlink::recognisers::Bundle;

fn engine_per_frame(c: &mut Criterion) {
    let bundle = Bundle::load(&default_bundle_dir()).expect("the default bundle loads");
    let mut config = Config::for_bundle(&bundle).expect("the bundle's config is valid");
    config.window.stride = 1;
    let frames = synthetic_frames(bundle.layout(), 97);
    let mut group = c.benchmark_group("engine");
    // The shipped config reads each frame once; `_mirror` adds the MLP's look at the mirror image, as a
    // bundle without an `engine.toml` has it.
    for (name, method, mirror) in [
        (
            "push_stride1_kind_aware",
            diverlink::config::FusionMethod::KindAware,
            false,
        ),
        (
            "push_stride1_mlp_only",
            diverlink::config::FusionMethod::MlpOnly,
            false,
        ),
        (
            "push_stride1_mlp_only_mirror",
            diverlink::config::FusionMethod::MlpOnly,
            true,
        ),
    ] {
        let mut cfg = config.clone();
        cfg.fusion.method = method;
        cfg.fusion.mlp_mirror = mirror;
        let mut engine = Engine::new(&bundle, cfg).expect("engine");
        let mut i = 0usize;
        group.bench_function(name, |b| {
            b.iter(|| {
                let d = engine
                    .push(&frames[i % frames.len()], i as f64 / 30.0)
                    .expect("push");
                i += 1;
                std::hint::black_box(d)
            })
        });
    }
    let mut cfg = config.clone();
    cfg.window.stride = 15;
    let mut engine = Engine::new(&bundle, cfg).expect("engine");
    let mut i = 0usize;
    group.bench_function("push_stride15_kind_aware", |b| {
        b.iter(|| {
            let d = engine
                .push(&frames[i % frames.len()], i as f64 / 30.0)
                .expect("push");
            i += 1;
            std::hint::black_box(d)
        })
    });
    group.finish();
}

criterion_group!(benches, engine_per_frame);
criterion_main!(benches);
