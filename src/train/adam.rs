//! AdamW as one pass per parameter.
//!
//! candle-nn's `AdamW` runs fourteen tensor ops per parameter and step (each allocating its result),
//! about 800 small ops a step for the paper ST-TR. This is the same update, element by element, with
//! the same f32 operations in the same order as candle's (its scalar ops are `x * mul + add` with the
//! constants rounded to f32), so a seeded run trains to the same bits; the moments are plain vectors.

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};
use candle_nn::ParamsAdamW;

/// One parameter and its two moments.
struct Slot {
    var: Var,
    m: Vec<f32>,
    v: Vec<f32>,
}

pub struct AdamW {
    slots: Vec<Slot>,
    params: ParamsAdamW,
    step_t: usize,
}

impl AdamW {
    pub fn new(vars: Vec<Var>, params: ParamsAdamW) -> AdamW {
        let slots = vars
            .into_iter()
            .filter(|v| v.dtype().is_float())
            .map(|var| {
                let n = var.elem_count();
                Slot {
                    var,
                    m: vec![0.0; n],
                    v: vec![0.0; n],
                }
            })
            .collect();
        AdamW {
            slots,
            params,
            step_t: 0,
        }
    }

    pub fn set_learning_rate(&mut self, lr: f64) {
        self.params.lr = lr;
    }

    /// One update of every parameter that has a gradient in `grads`.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step_t += 1;
        let p = &self.params;
        let t = self.step_t as i32;
        // candle's scalar ops: `x * c` is `x * (c as f32) + 0`, `x + c` is `x * 1 + (c as f32)`.
        let b1 = p.beta1 as f32;
        let c1 = (1.0 - p.beta1) as f32;
        let b2 = p.beta2 as f32;
        let c2 = (1.0 - p.beta2) as f32;
        let scale_m = (1.0 / (1.0 - p.beta1.powi(t))) as f32;
        let scale_v = (1.0 / (1.0 - p.beta2.powi(t))) as f32;
        let decay = (1.0 - p.lr * p.weight_decay) as f32;
        let eps = p.eps as f32;
        let lr = p.lr as f32;
        for slot in &mut self.slots {
            let Some(g) = grads.get(slot.var.as_tensor()) else {
                continue;
            };
            let g = g.flatten_all()?.to_vec1::<f32>()?;
            let theta = slot.var.as_tensor().flatten_all()?.to_vec1::<f32>()?;
            let mut next = Vec::with_capacity(theta.len());
            for (((&g, &th), m), v) in g.iter().zip(&theta).zip(&mut slot.m).zip(&mut slot.v) {
                *m = (*m * b1 + 0.0) + (g * c1 + 0.0);
                *v = (*v * b2 + 0.0) + ((g * g) * c2 + 0.0);
                let m_hat = *m * scale_m + 0.0;
                let v_hat = *v * scale_v + 0.0;
                let adjusted = m_hat / (v_hat.sqrt() * 1.0 + eps);
                next.push((th * decay + 0.0) - (adjusted * lr + 0.0));
            }
            slot.var
                .set(&Tensor::from_vec(next, slot.var.shape(), slot.var.device())?)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor, Var};
    use candle_nn::Optimizer;

    use super::*;

    /// Three steps of this AdamW and of candle-nn's on the same parameters and gradients, with weight
    /// decay and a learning rate that changes: the same bits.
    #[test]
    fn updates_are_candles_bit_for_bit() {
        let dev = Device::Cpu;
        let start: Vec<f32> = (0..37).map(|i| (i as f32 * 0.37).sin()).collect();
        let make = || Var::from_tensor(&Tensor::from_vec(start.clone(), (37,), &dev).unwrap()).unwrap();
        let params = ParamsAdamW {
            lr: 3e-3,
            weight_decay: 0.01,
            ..ParamsAdamW::default()
        };
        let (ours_var, theirs_var) = (make(), make());
        let mut ours = AdamW::new(vec![ours_var.clone()], params.clone());
        let mut theirs = candle_nn::AdamW::new(vec![theirs_var.clone()], params).unwrap();
        for step in 0..3 {
            let lr = 3e-3 / (step + 1) as f64;
            ours.set_learning_rate(lr);
            theirs.set_learning_rate(lr);
            let target = Tensor::from_vec(
                (0..37)
                    .map(|i| ((i * (step + 2)) as f32).cos())
                    .collect::<Vec<f32>>(),
                (37,),
                &dev,
            )
            .unwrap();
            let loss = |v: &Var| {
                (v.as_tensor() - &target)
                    .unwrap()
                    .sqr()
                    .unwrap()
                    .sum_all()
                    .unwrap()
            };
            ours.step(&loss(&ours_var).backward().unwrap()).unwrap();
            theirs.step(&loss(&theirs_var).backward().unwrap()).unwrap();
            let a = ours_var.as_tensor().to_vec1::<f32>().unwrap();
            let b = theirs_var.as_tensor().to_vec1::<f32>().unwrap();
            assert_eq!(
                a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                b.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "step {step}"
            );
            assert_ne!(a, start, "the parameters moved");
        }
    }
}
