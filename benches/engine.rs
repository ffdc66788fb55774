//! Engine cost per frame: ST-TR + MLP + arbiter at stride 1 (the worst case), and the arbiter alone.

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
    for (name, method) in [
        (
            "push_stride1_kind_aware",
            diverlink::config::FusionMethod::KindAware,
        ),
        ("push_stride1_mlp_only", diverlink::config::FusionMethod::MlpOnly),
    ] {
        let mut cfg = config.clone();
        cfg.fusion.method = method;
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
