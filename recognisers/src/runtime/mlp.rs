//! The per-frame MLP for one frame at a time.

use super::{check_len, isa_choice, layout_of};
use crate::config::MlpConfig;
use crate::kernels::{Epilogue, Isa, Mat, PackedB, gemm};
use crate::weights::{Weights, WeightsError};
use crate::{FrameClassifier, RecogniserError};
use diverlink_keypoints::Layout;

/// The per-frame MLP for one frame at a time.
#[derive(Debug, Clone)]
pub struct MlpRunner {
    cfg: MlpConfig,
    isa: Isa,
    layers: Vec<(PackedB, Vec<f32>)>,
    a: Vec<f32>,
    b: Vec<f32>,
}

impl MlpRunner {
    pub fn new(cfg: &MlpConfig, w: &Weights) -> Result<MlpRunner, WeightsError> {
        w.check(&cfg.params(), "MLP", |_| false)?;
        let widths = cfg.widths();
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, io)| {
                let weight = w.get(&format!("layers.{i}.weight"));
                let bias = w.get(&format!("layers.{i}.bias")).to_vec();
                (PackedB::from_weight(weight, io[1], io[0]), bias)
            })
            .collect();
        let widest = widths.into_iter().max().unwrap_or(1);
        Ok(MlpRunner {
            cfg: cfg.clone(),
            isa: Isa::best(),
            layers,
            a: vec![0.0; widest],
            b: vec![0.0; widest],
        })
    }
}

isa_choice!(MlpRunner);

impl FrameClassifier for MlpRunner {
    fn layout(&self) -> Layout {
        layout_of(self.cfg.features)
    }
    fn num_classes(&self) -> usize {
        self.cfg.classes
    }
    fn logits_into(&mut self, frame: &[f32], out: &mut [f32]) -> Result<(), RecogniserError> {
        check_len(frame.len(), self.cfg.features, "MLP frame")?;
        check_len(out.len(), self.cfg.classes, "MLP logits")?;
        let last = self.layers.len() - 1;
        self.a[..frame.len()].copy_from_slice(frame);
        for (i, (w, bias)) in self.layers.iter().enumerate() {
            let x = Mat::new(&self.a[..w.k()], 1, w.k());
            if i == last {
                gemm(self.isa, x, w.view(), out, w.n(), Epilogue::bias(bias));
            } else {
                let hidden = Epilogue {
                    bias: Some(bias),
                    accumulate: false,
                    relu: true,
                };
                gemm(self.isa, x, w.view(), &mut self.b[..w.n()], w.n(), hidden);
                std::mem::swap(&mut self.a, &mut self.b);
            }
        }
        Ok(())
    }
}
