//! Batch-1 inference of the recognisers (all three ST-TR presets on one 60x225 window, one MLP frame,
//! one LSTM window) and training cost (one epoch over a small sample of windows, candle forward + backward
//! + Adam). `cargo bench --bench recognisers`.

use std::hint::black_box;

use candle_core::{DType, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder};
use criterion::{Criterion, criterion_group, criterion_main};
use diverlink::recognisers::runtime::{Isa, LstmRunner, MlpRunner, SttrRunner};
use diverlink::recognisers::sttr::Sttr;
use diverlink::recognisers::weights::Weights;
use diverlink::recognisers::{
    FrameClassifier, LstmConfig, MlpConfig, SequenceClassifier, SttrPreset, seeded_init,
};
use diverlink::train::fit::cross_entropy;
use diverlink::train::seeded_varmap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn weights(params: &[(String, Vec<usize>)]) -> Weights {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let map = seeded_init(params, &mut rng, &Device::Cpu).unwrap();
    Weights::from_candle(std::path::Path::new("bench"), map.iter()).unwrap()
}

fn random(n: usize) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn inference(c: &mut Criterion) {
    let window = random(60 * 225);
    // Every instruction-set path this CPU runs; the last is the one the runtime picks by default.
    for isa in Isa::available() {
        let tag = isa.name().replace('+', "_");
        for preset in SttrPreset::ALL {
            let cfg = preset.config(225, 60, 11);
            let mut m = SttrRunner::new(&cfg, &weights(&cfg.params()))
                .unwrap()
                .with_isa(isa);
            let mut out = vec![0f32; 11];
            c.bench_function(&format!("sttr_{}_batch1/{tag}", preset.name()), |b| {
                b.iter(|| m.logits_into(black_box(&window), &mut out).unwrap())
            });
        }
        let cfg = MlpConfig::standard(225, 12);
        let mut m = MlpRunner::new(&cfg, &weights(&cfg.params()))
            .unwrap()
            .with_isa(isa);
        let (frame, mut out) = (random(225), vec![0f32; 12]);
        c.bench_function(&format!("mlp_frame/{tag}"), |b| {
            b.iter(|| m.logits_into(black_box(&frame), &mut out).unwrap())
        });
        let cfg = LstmConfig::standard(225, 60, 11);
        let mut m = LstmRunner::new(&cfg, &weights(&cfg.params()))
            .unwrap()
            .with_isa(isa);
        let mut out = vec![0f32; 11];
        c.bench_function(&format!("lstm_2x128_batch1/{tag}"), |b| {
            b.iter(|| m.logits_into(black_box(&window), &mut out).unwrap())
        });
    }
}

/// One epoch over 128 windows (2 batches of 64) of the paper ST-TR; multiply by clips/128 for a full
/// epoch (660 clips: x5.2).
fn training(c: &mut Criterion) {
    // As `diverlink train` does: candle's spinning elementwise pool off, the fused ops use rayon.
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: criterion runs the groups one after the other on this thread; no other thread of the
        // process reads the environment meanwhile.
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    }
    let dev = Device::Cpu;
    let cfg = SttrPreset::Paper.config(225, 60, 11);
    let varmap = seeded_varmap(&cfg.params(), 3).unwrap();
    let model = Sttr::new(&cfg, VarBuilder::from_varmap(&varmap, DType::F32, &dev)).unwrap();
    let mut opt = AdamW::new(
        varmap.all_vars(),
        ParamsAdamW {
            lr: 1e-3,
            weight_decay: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    let x = Tensor::from_vec(random(64 * 60 * 225), (64, 60, 225), &dev).unwrap();
    let y = Tensor::from_vec((0..64u32).map(|i| i % 11).collect::<Vec<_>>(), 64, &dev).unwrap();
    let rng = std::cell::RefCell::new(ChaCha8Rng::seed_from_u64(4));
    let mut group = c.benchmark_group("training");
    group.sample_size(10);
    group.bench_function("sttr_paper_epoch_128_windows", |b| {
        b.iter(|| {
            for _ in 0..2 {
                let loss = cross_entropy(&model.forward_t(&x, Some(&rng)).unwrap(), &y, 0.0).unwrap();
                opt.backward_step(&loss).unwrap();
            }
        })
    });
    group.finish();
}

criterion_group!(benches, inference, training);
criterion_main!(benches);
