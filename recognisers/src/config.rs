//! Architectures and hyperparameters of the three recognisers, as stored in a bundle's metadata, and the
//! tensor names and shapes each one needs (PyTorch's names for the ST-TR, so that the authors' state
//! dicts load as they are).

use serde::{Deserialize, Serialize};

/// How the ST-TR turns the encoder's output sequence into one vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pooling {
    /// Temporal average over the frame tokens (paper eq. 8).
    Mean,
    /// A learned token prepended to the sequence; its output is the summary (the authors' 4-encoder script).
    Cls,
}

/// ST-TR hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SttrConfig {
    /// Values per frame (225 holistic, 126 hands).
    pub features: usize,
    /// Frames per window.
    pub window: usize,
    pub d_model: usize,
    pub heads: usize,
    pub layers: usize,
    /// Feed-forward width (PyTorch `dim_feedforward`).
    pub ff: usize,
    pub dropout: f32,
    pub classes: usize,
    pub pooling: Pooling,
    /// Pre-norm layers (PyTorch `norm_first=True`); the default `false` is PyTorch's post-norm.
    #[serde(default)]
    pub norm_first: bool,
    /// A LayerNorm after the last layer (`transformer_encoder.norm`), usual with pre-norm.
    #[serde(default)]
    pub final_norm: bool,
    /// LayerNorm epsilon (PyTorch default 1e-5).
    #[serde(default = "default_eps")]
    pub layer_norm_eps: f32,
}

fn default_eps() -> f32 {
    1e-5
}

/// The three ST-TR variants of the seed work.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SttrPreset {
    /// The paper's text: d 64, 4 layers, 4 heads, FF 128, mean pooling, post-norm.
    Paper,
    /// The authors' demo script: as the paper but one encoder layer.
    AuthorsDemo,
    /// The authors' 4-encoder training script: d 128, 8 heads, 4 layers, FF 256, pre-norm, CLS pooling.
    #[serde(rename = "authors-4enc")]
    Authors4enc,
}

impl SttrPreset {
    pub const ALL: [SttrPreset; 3] = [
        SttrPreset::Paper,
        SttrPreset::AuthorsDemo,
        SttrPreset::Authors4enc,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SttrPreset::Paper => "paper",
            SttrPreset::AuthorsDemo => "authors-demo",
            SttrPreset::Authors4enc => "authors-4enc",
        }
    }

    /// The preset for `features` values per frame, `window` frames and `classes` outputs.
    pub fn config(self, features: usize, window: usize, classes: usize) -> SttrConfig {
        let base = SttrConfig {
            features,
            window,
            d_model: 64,
            heads: 4,
            layers: 4,
            ff: 128,
            dropout: 0.1,
            classes,
            pooling: Pooling::Mean,
            norm_first: false,
            final_norm: false,
            layer_norm_eps: 1e-5,
        };
        match self {
            SttrPreset::Paper => base,
            SttrPreset::AuthorsDemo => SttrConfig { layers: 1, ..base },
            SttrPreset::Authors4enc => SttrConfig {
                d_model: 128,
                heads: 8,
                layers: 4,
                ff: 256,
                pooling: Pooling::Cls,
                norm_first: true,
                final_norm: true,
                ..base
            },
        }
    }
}

/// Per-frame MLP hyperparameters: `features -> hidden[0] -> ... -> classes`, ReLU between layers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpConfig {
    pub features: usize,
    pub hidden: Vec<usize>,
    pub dropout: f32,
    pub classes: usize,
}

impl MlpConfig {
    /// 225-128-64-12, the shape of the peer benchmark's MLP.
    pub fn standard(features: usize, classes: usize) -> MlpConfig {
        MlpConfig {
            features,
            hidden: vec![128, 64],
            dropout: 0.2,
            classes,
        }
    }
}

/// LSTM baseline hyperparameters: stacked LSTM, last hidden state, linear head.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LstmConfig {
    pub features: usize,
    pub window: usize,
    pub hidden: usize,
    pub layers: usize,
    pub dropout: f32,
    pub classes: usize,
}

impl LstmConfig {
    /// Two layers of 128, as in the peer benchmark.
    pub fn standard(features: usize, window: usize, classes: usize) -> LstmConfig {
        LstmConfig {
            features,
            window,
            hidden: 128,
            layers: 2,
            dropout: 0.1,
            classes,
        }
    }
}

/// Why a set of hyperparameters cannot describe a model.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid {model} hyperparameters: {reason}")]
pub struct ConfigError {
    pub model: &'static str,
    pub reason: String,
}

fn bad(model: &'static str, reason: impl Into<String>) -> ConfigError {
    ConfigError {
        model,
        reason: reason.into(),
    }
}

/// A tensor a model needs: its name in the weights file and its shape.
pub type ParamSpec = (String, Vec<usize>);

impl SttrConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let m = "ST-TR";
        if self.features == 0 || self.window == 0 || self.classes == 0 || self.layers == 0 {
            return Err(bad(m, "features, window, classes and layers must be positive"));
        }
        if self.d_model == 0 || self.heads == 0 || !self.d_model.is_multiple_of(self.heads) {
            return Err(bad(
                m,
                format!(
                    "d_model {} must be a positive multiple of heads {}",
                    self.d_model, self.heads
                ),
            ));
        }
        if !self.d_model.is_multiple_of(2) {
            return Err(bad(
                m,
                format!("d_model {} must be even (sinusoidal encoding)", self.d_model),
            ));
        }
        if self.ff == 0
            || !(0.0..1.0).contains(&self.dropout)
            || self.layer_norm_eps.is_nan()
            || self.layer_norm_eps <= 0.0
        {
            return Err(bad(
                m,
                "ff must be positive, dropout in [0, 1), layer_norm_eps positive",
            ));
        }
        Ok(())
    }

    /// Tokens the encoder sees: the frames, plus the CLS token when pooling by it.
    pub fn tokens(&self) -> usize {
        self.window + usize::from(self.pooling == Pooling::Cls)
    }

    /// Every tensor, with PyTorch's `ActionTransformer` names.
    pub fn params(&self) -> Vec<ParamSpec> {
        let (d, f) = (self.d_model, self.ff);
        let mut p = vec![
            ("input_proj.weight".to_string(), vec![d, self.features]),
            ("input_proj.bias".to_string(), vec![d]),
        ];
        if self.pooling == Pooling::Cls {
            p.push(("cls_token".to_string(), vec![1, 1, d]));
        }
        for l in 0..self.layers {
            let n = |s: &str| format!("transformer_encoder.layers.{l}.{s}");
            p.push((n("self_attn.in_proj_weight"), vec![3 * d, d]));
            p.push((n("self_attn.in_proj_bias"), vec![3 * d]));
            p.push((n("self_attn.out_proj.weight"), vec![d, d]));
            p.push((n("self_attn.out_proj.bias"), vec![d]));
            p.push((n("linear1.weight"), vec![f, d]));
            p.push((n("linear1.bias"), vec![f]));
            p.push((n("linear2.weight"), vec![d, f]));
            p.push((n("linear2.bias"), vec![d]));
            for norm in ["norm1", "norm2"] {
                p.push((n(&format!("{norm}.weight")), vec![d]));
                p.push((n(&format!("{norm}.bias")), vec![d]));
            }
        }
        if self.final_norm {
            p.push(("transformer_encoder.norm.weight".to_string(), vec![d]));
            p.push(("transformer_encoder.norm.bias".to_string(), vec![d]));
        }
        p.push(("fc_out.weight".to_string(), vec![self.classes, d]));
        p.push(("fc_out.bias".to_string(), vec![self.classes]));
        p
    }
}

impl MlpConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.features == 0 || self.classes == 0 || self.hidden.contains(&0) {
            return Err(bad(
                "MLP",
                "features, classes and every hidden width must be positive",
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(bad("MLP", "dropout must be in [0, 1)"));
        }
        Ok(())
    }

    /// Widths of every layer boundary: features, hidden..., classes.
    pub fn widths(&self) -> Vec<usize> {
        let mut w = vec![self.features];
        w.extend(&self.hidden);
        w.push(self.classes);
        w
    }

    /// `layers.N.weight` / `layers.N.bias`, N from 0 (the last one is the head).
    pub fn params(&self) -> Vec<ParamSpec> {
        let w = self.widths();
        let mut p = Vec::new();
        for (i, pair) in w.windows(2).enumerate() {
            p.push((format!("layers.{i}.weight"), vec![pair[1], pair[0]]));
            p.push((format!("layers.{i}.bias"), vec![pair[1]]));
        }
        p
    }
}

impl LstmConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.features == 0 || self.window == 0 || self.hidden == 0 || self.layers == 0 || self.classes == 0
        {
            return Err(bad(
                "LSTM",
                "features, window, hidden, layers and classes must be positive",
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(bad("LSTM", "dropout must be in [0, 1)"));
        }
        Ok(())
    }

    /// PyTorch `nn.LSTM` names (`lstm.weight_ih_l0`, ...), gate order i, f, g, o; head `fc.*`.
    pub fn params(&self) -> Vec<ParamSpec> {
        let h = self.hidden;
        let mut p = Vec::new();
        for l in 0..self.layers {
            let input = if l == 0 { self.features } else { h };
            p.push((format!("lstm.weight_ih_l{l}"), vec![4 * h, input]));
            p.push((format!("lstm.weight_hh_l{l}"), vec![4 * h, h]));
            p.push((format!("lstm.bias_ih_l{l}"), vec![4 * h]));
            p.push((format!("lstm.bias_hh_l{l}"), vec![4 * h]));
        }
        p.push(("fc.weight".to_string(), vec![self.classes, h]));
        p.push(("fc.bias".to_string(), vec![self.classes]));
        p
    }
}

/// Number of scalars in a parameter list.
pub fn count_params(params: &[ParamSpec]) -> usize {
    params.iter().map(|(_, s)| s.iter().product::<usize>()).sum()
}

/// The sinusoidal positional encoding of the authors' code: `pe[t, 2i] = sin(t * div_i)`,
/// `pe[t, 2i+1] = cos(t * div_i)`, `div_i = exp(-2i * ln(10000) / d)`; row-major `(tokens, d)`.
pub fn positional_encoding(tokens: usize, d: usize) -> Vec<f32> {
    let mut pe = vec![0f32; tokens * d];
    for t in 0..tokens {
        for i in (0..d).step_by(2) {
            // f32 as in `torch.exp(torch.arange(0, d, 2).float() * (-math.log(10000.0) / d))`.
            let div = ((i as f32) * (-(10000f32).ln() / d as f32)).exp();
            let arg = t as f32 * div;
            pe[t * d + i] = arg.sin();
            if i + 1 < d {
                pe[t * d + i + 1] = arg.cos();
            }
        }
    }
    pe
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preset_parameter_counts_match_the_peer_table() {
        // 149,067 and 48,651 parameters for 225 features and 11 classes (reference peer table).
        assert_eq!(
            count_params(&SttrPreset::Paper.config(225, 60, 11).params()),
            149_067
        );
        assert_eq!(
            count_params(&SttrPreset::AuthorsDemo.config(225, 60, 11).params()),
            48_651
        );
        for p in SttrPreset::ALL {
            p.config(126, 60, 12).validate().unwrap();
        }
    }

    #[test]
    fn positional_encoding_values() {
        let pe = positional_encoding(3, 4);
        assert_eq!(pe[0], 0.0);
        assert_eq!(pe[1], 1.0);
        assert!((pe[4] - 1f32.sin()).abs() < 1e-7);
        assert!((pe[4 + 2] - (0.01f32).sin()).abs() < 1e-6);
        assert!((pe[4 + 3] - (0.01f32).cos()).abs() < 1e-6);
    }

    #[test]
    fn invalid_configs_are_rejected() {
        let mut c = SttrPreset::Paper.config(225, 60, 12);
        c.heads = 5;
        assert!(c.validate().unwrap_err().reason.contains("multiple of heads"));
        let m = MlpConfig {
            hidden: vec![0],
            ..MlpConfig::standard(225, 12)
        };
        assert!(m.validate().is_err());
    }
}
