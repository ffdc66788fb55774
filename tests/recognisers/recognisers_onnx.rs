//! ONNX Runtime runs the exported fixture models and agrees with PyTorch and with the built-in runtime
//! to 1e-4, directly and through bundles: `predict` and the Engine treat an ONNX bundle like a
//! safetensors one. Needs ORT_DYLIB_PATH (`source .venv/diverlink.env`); without it the tests fail.

use crate::onnx_common;

use diverlink::Layout;
use diverlink::config::Config;
use diverlink::engine::Engine;
use diverlink::recognisers::bundle::ModelFormat;
use diverlink::recognisers::onnx::{OnnxFrame, OnnxSequence};
use diverlink::recognisers::torch_import::{self, ImportOptions};
use diverlink::recognisers::{Bundle, ModelKind, SequenceClassifier, SttrPreset};
use diverlink::synth::{SynthOptions, synth_recording};
use onnx_common::*;

#[test]
fn onnx_runtime_matches_pytorch_and_candle() {
    require_ort();
    for (preset, name, layout, classes) in [
        (SttrPreset::Paper, "paper", Layout::Holistic, 11),
        (SttrPreset::AuthorsDemo, "authors-demo", Layout::Hands, 12),
    ] {
        let x = npy(&fixture(&format!("{name}.input.npy")));
        let want = npy(&fixture(&format!("{name}.logits.npy")));
        let mut onnx = OnnxSequence::open(&fixture(&format!("{name}.onnx")), layout, 60, classes, 1)
            .unwrap_or_else(|e| panic!("{e}"));
        let got_onnx = run_all(&mut onnx, &x);
        assert!(
            max_diff(&got_onnx, &want) < 1e-4,
            "{name}: ORT vs PyTorch {}",
            max_diff(&got_onnx, &want)
        );

        let opts = ImportOptions {
            preset,
            features: layout.len(),
            window: 60,
        };
        let (meta, w) =
            torch_import::import_sttr(&fixture(&format!("{name}.safetensors")), &opts, None).unwrap();
        let dir = tempfile::tempdir().unwrap();
        Bundle::write(dir.path(), &meta, &torch_import::weights_map(w)).unwrap();
        let mut ours = Bundle::load(dir.path()).unwrap().sttr().unwrap();
        let got = run_all(ours.as_mut(), &x);
        assert!(
            max_diff(&got, &got_onnx) < 1e-4,
            "{name}: candle-side vs ORT {}",
            max_diff(&got, &got_onnx)
        );
        let mut short = vec![0f32; 11];
        assert!(onnx.logits_into(&x[..10], &mut short).is_err());
    }

    let x = npy(&fixture("mlp.input.npy"));
    let want = npy(&fixture("mlp.logits.npy"));
    let mut mlp = OnnxFrame::open(&fixture("mlp.onnx"), Layout::Holistic, 12, 1).unwrap();
    let got = run_frames(&mut mlp, &x);
    assert!(
        max_diff(&got, &want) < 1e-4,
        "MLP: ORT vs PyTorch {}",
        max_diff(&got, &want)
    );
}

#[test]
fn onnx_bundle_equals_candle_bundle_through_predict_and_engine() {
    require_ort();
    let tmp = tempfile::tempdir().unwrap();
    let (candle, onnx) = (tmp.path().join("candle"), tmp.path().join("onnx"));
    candle_bundle(&candle);
    onnx_bundle(&onnx);
    let (cb, ob) = (Bundle::load(&candle).unwrap(), Bundle::load(&onnx).unwrap());
    assert_eq!(ob.meta.format_version, 2);
    assert_eq!(cb.meta.format_version, 1);
    assert_eq!(ob.format(ModelKind::Sttr), Some(ModelFormat::Onnx));
    assert_eq!(ob.format(ModelKind::Mlp), Some(ModelFormat::Onnx));
    assert_eq!(cb.format(ModelKind::Sttr), Some(ModelFormat::Safetensors));
    assert_eq!(ob.model_classes(ModelKind::Sttr).unwrap().len(), 11);
    assert_eq!(ob.normaliser(), cb.normaliser());
    assert!(ob.weights(ModelKind::Sttr).is_none());
    assert_ne!(ob.hash(), cb.hash());

    // `diverlink predict` on windows (ST-TR) and frames (MLP), raw and normalised.
    for (input, want, extra) in [
        ("paper.input.npy", Some("paper.logits.npy"), None),
        ("paper.input.npy", None, Some("--normalise")),
        ("mlp.input.npy", Some("mlp.logits.npy"), None),
        ("mlp.input.npy", None, Some("--normalise")),
    ] {
        let mut got = Vec::new();
        for (tag, dir) in [("candle", &candle), ("onnx", &onnx)] {
            let out = tmp.path().join(format!("{tag}.npy"));
            let input_path = fixture(input);
            let mut args = vec![
                "predict",
                "--bundle",
                s(dir),
                "--input",
                s(&input_path),
                "--out",
                s(&out),
            ];
            args.extend(extra);
            let stderr = String::from_utf8(ok(diverlink(&args)).stderr).unwrap();
            let format = if tag == "onnx" { "onnx" } else { "safetensors" };
            assert!(stderr.contains(format), "{stderr}");
            got.push(npy(&out));
        }
        let d = max_diff(&got[0], &got[1]);
        assert!(d < 1e-4, "{input} {extra:?}: predict candle vs ONNX bundle {d}");
        if let Some(want) = want {
            let d = max_diff(&got[1], &npy(&fixture(want)));
            assert!(d < 1e-4, "{input}: ONNX bundle vs PyTorch {d}");
        }
        assert!(got[1].iter().all(|v| v.is_finite()));
    }

    // The engine: clip logits and a streamed recording, decision by decision.
    let rec = synth_recording(&SynthOptions::default(), 0);
    let frames = &rec.frames(Layout::Holistic)[..150];
    let mut config = Config::for_bundle(&cb).unwrap();
    config.window.stride = 15;
    let mut ec = Engine::new(&cb, config.clone()).unwrap();
    let mut eo = Engine::new(&ob, config).unwrap();
    let (lc, lo) = (ec.clip_logits(frames).unwrap(), eo.clip_logits(frames).unwrap());
    let (sc, so) = (lc.sttr.unwrap(), lo.sttr.unwrap());
    assert!(
        max_diff(&sc, &so) < 1e-4,
        "engine ST-TR logits {}",
        max_diff(&sc, &so)
    );
    assert!(!lc.mlp.is_empty(), "the synthetic clip has hands");
    assert!(
        max_diff(&lc.mlp, &lo.mlp) < 1e-4,
        "engine MLP logits {}",
        max_diff(&lc.mlp, &lo.mlp)
    );
    let mut steps = 0;
    for (i, f) in frames.iter().enumerate() {
        let t = i as f64 / 30.0;
        let (dc, dob) = (ec.push(f, t).unwrap(), eo.push(f, t).unwrap());
        assert_eq!(dc.is_some(), dob.is_some());
        if let (Some(a), Some(b)) = (dc, dob) {
            steps += 1;
            assert_eq!(
                (a.gesture, a.sttr.0, a.mlp.0),
                (b.gesture, b.sttr.0, b.mlp.0),
                "frame {i}"
            );
            for (x, y) in [
                (a.confidence, b.confidence),
                (a.sttr.1, b.sttr.1),
                (a.mlp.1, b.mlp.1),
            ] {
                assert!((x - y).abs() < 1e-4, "frame {i}: {a:?} vs {b:?}");
            }
        }
    }
    assert!(steps >= 3, "{steps} decisions");
    assert_eq!(ec.stats().sttr_runs, eo.stats().sttr_runs);
}
