//! Training is reproducible: the same seed gives the same log and the same weights, bit for bit, on one
//! thread and on several (every parallel step of the fused ops splits its work independently of threads).
//! And clips alone teach None: the clip-built negatives are labelled None, seeded, sized by their share,
//! and a model trained on nothing else says None on held and resting windows.

use candle_core::{DType, Device};
use candle_nn::VarBuilder;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::recognisers::config::Pooling;

const WINDOW: usize = 5;
const FEATURES: usize = 6;

/// Three classes told apart by the sign pattern of the first two features, plus noise.
fn samples(n: usize, seq: bool, seed: u64) -> Samples {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let len = if seq { WINDOW * FEATURES } else { FEATURES };
    let mut s = Samples::new(len);
    for i in 0..n {
        let label = (i % 3) as u32;
        let values: Vec<f32> = (0..len)
            .map(|j| {
                let signal = match (j % FEATURES, label) {
                    (0, 1) | (1, 2) => 1.0,
                    (0, 2) | (1, 1) => -1.0,
                    _ => 0.0,
                };
                signal + rng.random_range(-0.5..0.5)
            })
            .collect();
        s.push(&values, label);
    }
    s
}

fn options() -> FitOptions {
    FitOptions {
        epochs: 4,
        batch: 64,
        lr: 3e-3,
        optimiser: OptimiserKind::Adam,
        weight_decay: 0.0,
        schedule: Schedule::Constant,
        warmup_epochs: 0,
        label_smoothing: 0.0,
        ema_epochs: None,
        patience: None,
        grad_clip: None,
        seed: 11,
        progress: crate::progress::Progress::silent(),
    }
}

/// Builds the model under test on a variable store.
type Build = Box<dyn Fn(VarBuilder) -> Box<dyn Trainable>>;

/// The log without its timings, and every weight's bits.
type Outcome = (Vec<(f64, f64, f64, f64)>, Vec<(String, Vec<u32>)>);

fn run(kind: ModelKind, threads: usize) -> Outcome {
    run_with(kind, threads, &options())
}

fn run_with(kind: ModelKind, threads: usize, opts: &FitOptions) -> Outcome {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let dev = Device::Cpu;
        let seq = kind != ModelKind::Mlp;
        let (train, val) = (samples(150, seq, 1), samples(30, seq, 2));
        let (params, model): (Vec<_>, Build) = match kind {
            ModelKind::Sttr => {
                let cfg = SttrConfig {
                    features: FEATURES,
                    window: WINDOW,
                    d_model: 8,
                    heads: 2,
                    layers: 2,
                    ff: 16,
                    dropout: 0.1,
                    classes: 3,
                    pooling: Pooling::Mean,
                    norm_first: false,
                    final_norm: false,
                    layer_norm_eps: 1e-5,
                };
                (
                    cfg.params(),
                    Box::new(move |vb| Box::new(SttrT(Sttr::new(&cfg, vb).unwrap())) as Box<dyn Trainable>),
                )
            }
            ModelKind::Mlp => {
                let cfg = MlpConfig::standard(FEATURES, 3);
                (
                    cfg.params(),
                    Box::new(move |vb| Box::new(MlpT(Mlp::new(&cfg, vb).unwrap())) as Box<dyn Trainable>),
                )
            }
            ModelKind::Lstm => {
                let cfg = LstmConfig::standard(FEATURES, WINDOW, 3);
                (
                    cfg.params(),
                    Box::new(move |vb| Box::new(LstmT(Lstm::new(&cfg, vb).unwrap())) as Box<dyn Trainable>),
                )
            }
        };
        let varmap = seeded_varmap(&params, 5).unwrap();
        let m = model(VarBuilder::from_varmap(&varmap, DType::F32, &dev));
        let result = fit::fit(m.as_ref(), &varmap, |_| train.clone(), &val, opts, "test").unwrap();
        let log = result
            .log
            .iter()
            .map(|e| (e.train_loss, e.train_accuracy, e.val_loss, e.val_accuracy))
            .collect();
        let data = varmap.data().lock().unwrap();
        let mut weights: Vec<(String, Vec<u32>)> = data
            .iter()
            .map(|(n, v)| {
                let values = v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
                (n.clone(), values.iter().map(|x| x.to_bits()).collect())
            })
            .collect();
        weights.sort();
        (log, weights)
    })
}

#[test]
fn training_is_bitwise_reproducible_across_runs_and_thread_counts() {
    for kind in [ModelKind::Sttr, ModelKind::Mlp, ModelKind::Lstm] {
        let a = run(kind, 1);
        let b = run(kind, 1);
        let c = run(kind, 2);
        assert_eq!(a, b, "{kind}: two runs on one thread differ");
        assert_eq!(a, c, "{kind}: one and two threads differ");
        let first = a.0.first().unwrap().0;
        let last = a.0.last().unwrap().0;
        assert!(
            last < first,
            "{kind}: training loss did not fall ({first} -> {last})"
        );
    }
}

#[test]
fn the_weight_average_is_what_is_validated_and_kept_while_the_raw_weights_train_on() {
    // 150 samples in batches of 64: 3 steps an epoch.
    let steps = 3.0;
    for kind in [ModelKind::Sttr, ModelKind::Mlp] {
        let raw = run(kind, 1);
        // A horizon of one step is no average at all: the same log and the same weights, bit for bit
        // (the swap to the average and back for validation loses nothing).
        let one_step = run_with(
            kind,
            1,
            &FitOptions {
                ema_epochs: Some(1.0 / steps),
                ..options()
            },
        );
        assert_eq!(raw, one_step, "{kind}: a one-step average changed the run");
        let avg = run_with(
            kind,
            1,
            &FitOptions {
                ema_epochs: Some(2.0),
                ..options()
            },
        );
        let train_side = |o: &Outcome| o.0.iter().map(|e| (e.0, e.1)).collect::<Vec<_>>();
        assert_eq!(
            train_side(&raw),
            train_side(&avg),
            "{kind}: the average changed the raw weights' training"
        );
        let val_side = |o: &Outcome| o.0.iter().map(|e| (e.2, e.3)).collect::<Vec<_>>();
        assert_ne!(
            val_side(&raw),
            val_side(&avg),
            "{kind}: the average was not validated"
        );
        assert_ne!(raw.1, avg.1, "{kind}: the raw weights were kept, not the average");
        assert_eq!(
            avg,
            run_with(
                kind,
                2,
                &FitOptions {
                    ema_epochs: Some(2.0),
                    ..options()
                }
            )
        );
    }
}

#[test]
fn the_weight_average_forgets_its_start_and_then_holds_its_horizon() {
    // Early steps average over a few steps only, whatever the horizon.
    assert_eq!(fit::ema_decay(5.0, 100, 0), 0.1);
    assert!((fit::ema_decay(5.0, 100, 10) - 11.0 / 20.0).abs() < 1e-12);
    // Then 1 - 1 / (epochs * steps per epoch).
    assert!((fit::ema_decay(5.0, 100, 100_000) - (1.0 - 1.0 / 500.0)).abs() < 1e-12);
    // A horizon under one step is no average.
    assert_eq!(fit::ema_decay(0.001, 10, 100_000), 0.0);
}

/// Clips alone (no recordings, no NONE clips), as SDG11 gives them.
fn clips_only(seed: u64, clips_per_class: usize, divers: usize) -> Dataset {
    let opts = crate::synth::SynthOptions {
        seed,
        clips_per_class,
        divers,
        streams: 0,
        ..crate::synth::SynthOptions::default()
    };
    Dataset {
        root: std::path::PathBuf::from("<synthetic>"),
        layout: crate::keypoints::Layout::Holistic,
        clips: crate::synth::clips(&opts, crate::keypoints::Layout::Holistic),
        recordings: Vec::new(),
        report: crate::sdg11::LoadReport::default(),
    }
}

#[test]
fn clip_built_negatives_are_labelled_none_seeded_and_sized_by_their_share() {
    let ds = clips_only(3, 4, 3);
    let refs: Vec<&Clip> = ds.clips.iter().collect();
    let opts = ClipNegatives::default();
    let build = |seed| {
        negative_windows(
            &refs,
            &opts,
            Some(&Augment::transfer()),
            &mut ChaCha8Rng::seed_from_u64(seed),
        )
    };
    let a = build(1);
    assert_eq!(a.len(), (refs.len() as f64 * opts.window_share).round() as usize);
    assert_eq!(a, build(1));
    assert_ne!(a, build(2));
    let norm = Normaliser::fit_in(ds.layout, Coords::Body, all_frames(&refs)).unwrap();
    let s = data::windows(&refs, &[], &a, &norm, None);
    assert_eq!(s.n(), refs.len() + a.len());
    let none = Gesture::None.index() as u32;
    assert!(s.y[..refs.len()].iter().all(|y| *y != none));
    assert!(s.y[refs.len()..].iter().all(|y| *y == none));
    let rest = rest_frames(&refs, opts.frame_share, &mut ChaCha8Rng::seed_from_u64(4));
    assert!(!rest.is_empty());
    let f = data::frames(&[], &[], &rest, &norm, 0.25, 0);
    assert_eq!(f.n(), rest.len());
    assert!(f.y.iter().all(|y| *y == none));
}

fn probs(bundle: &Bundle, window: &[Frame]) -> Vec<f32> {
    let norm = bundle.normaliser().unwrap();
    let mut x = Vec::new();
    data::normalise_into(norm, window, &mut x);
    let mut m = bundle.sttr().unwrap();
    let mut logits = vec![0f32; m.num_classes()];
    m.logits_into(&x, &mut logits).unwrap();
    let t = bundle.temperature(ModelKind::Sttr);
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let e: Vec<f32> = logits.iter().map(|l| ((l - max) / t).exp()).collect();
    let sum: f32 = e.iter().sum();
    e.into_iter().map(|v| v / sum).collect()
}

#[test]
fn training_on_clips_alone_says_none_on_held_and_resting_windows_and_signs_on_signs() {
    use crate::sdg11::augment::negative::{at_rest, still};
    let ds = clips_only(21, 10, 5);
    let opts = TrainOptions {
        models: vec![ModelKind::Sttr],
        preset: SttrPreset::AuthorsDemo,
        fit: FitOptions {
            epochs: 20,
            lr: 2e-3,
            ..options()
        },
        mlp_epochs: 1,
        holdout: 0.0,
        val_frac: 0.15,
        split: SplitPolicy::Auto,
        augment: Augment::paper(),
        coords: Coords::Body,
        sequence_none: true,
        negatives: Some(ClipNegatives::default()),
        mlp_idle_share: 0.25,
        source: "test".into(),
        created_by: "test".into(),
    };
    let tmp = tempfile::tempdir().unwrap();
    train(&ds, &opts, tmp.path()).unwrap();
    let bundle = Bundle::load(tmp.path()).unwrap();
    assert_eq!(
        bundle.model_classes(ModelKind::Sttr).unwrap().len(),
        12,
        "a None class from clips alone"
    );
    // Other divers, never trained on.
    let test = clips_only(99, 3, 3);
    let none = Gesture::None.index();
    let argmax = |p: &[f32]| (0..p.len()).max_by(|a, b| p[*a].total_cmp(&p[*b])).unwrap();
    let (mut quiet, mut n_still, mut signs, mut n_signs) = (0, 0, 0, 0);
    let mut p_none = Vec::new();
    for c in &test.clips {
        let kind = c.label.default_kind();
        let mid = &c.frames[c.frames.len() / 2];
        let held = vec![still(mid, kind, &mut ChaCha8Rng::seed_from_u64(1)); c.frames.len()];
        let resting: Vec<Frame> = c.frames.iter().map(|f| at_rest(f, 0.25, 0.05)).collect();
        for w in [held, resting] {
            let p = probs(&bundle, &w);
            p_none.push(p[none]);
            quiet += usize::from(argmax(&p) == none);
            n_still += 1;
        }
        signs += usize::from(argmax(&probs(&bundle, &c.frames)) != none);
        n_signs += 1;
    }
    let mean_none = p_none.iter().sum::<f32>() / p_none.len() as f32;
    eprintln!(
        "None on {quiet} of {n_still} held or resting windows, mean P(None) {mean_none:.2}; {signs} of {n_signs} signs"
    );
    assert!(
        quiet * 10 >= n_still * 7 && mean_none > 0.6,
        "None on {quiet} of {n_still} held or resting windows, mean P(None) {mean_none:.2}"
    );
    // Not by saying None to everything: the signs themselves are mostly not None.
    assert!(
        signs * 10 >= n_signs * 7,
        "{signs} of {n_signs} signs said as a sign"
    );
}
