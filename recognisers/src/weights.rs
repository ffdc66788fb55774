//! Named f32 tensors read from and written to safetensors files, checked against what a model needs.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use safetensors::{Dtype, SafeTensors};

use super::config::ParamSpec;

/// What is wrong with a weights file.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    #[error("cannot read weights {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not a valid safetensors file: {reason}")]
    Format { path: PathBuf, reason: String },
    #[error("{path}: tensor {name:?} has dtype {dtype}; only F32, F64, F16 and BF16 are read")]
    Dtype {
        path: PathBuf,
        name: String,
        dtype: String,
    },
    #[error("{path}: missing tensor {name:?} (shape {shape:?}) needed by the {model}")]
    Missing {
        path: PathBuf,
        name: String,
        shape: Vec<usize>,
        model: String,
    },
    #[error("{path}: tensor {name:?} has shape {found:?}, the {model} needs {expected:?}")]
    Shape {
        path: PathBuf,
        name: String,
        expected: Vec<usize>,
        found: Vec<usize>,
        model: String,
    },
    #[error("{path}: tensors the {model} does not use: {names}; is the architecture or preset right?")]
    Unexpected {
        path: PathBuf,
        names: String,
        model: String,
    },
    #[error("{path}: tensor {name:?} holds a non-finite value")]
    NonFinite { path: PathBuf, name: String },
    #[error("cannot write weights {path}: {reason}")]
    Write { path: PathBuf, reason: String },
}

/// A set of named tensors (row-major f32), with the file they came from for error messages.
#[derive(Debug, Clone, Default)]
pub struct Weights {
    pub source: PathBuf,
    tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
}

impl Weights {
    pub fn new(source: impl Into<PathBuf>) -> Weights {
        Weights {
            source: source.into(),
            tensors: BTreeMap::new(),
        }
    }

    /// Read every tensor of a safetensors file, converting floating types to f32.
    pub fn read(path: &Path) -> Result<Weights, WeightsError> {
        let bytes = std::fs::read(path).map_err(|source| WeightsError::Io {
            path: path.into(),
            source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Weights, WeightsError> {
        let st = SafeTensors::deserialize(bytes).map_err(|e| WeightsError::Format {
            path: path.into(),
            reason: e.to_string(),
        })?;
        let mut w = Weights::new(path);
        for (name, view) in st.tensors() {
            let data = view.data();
            let values: Vec<f32> = match view.dtype() {
                Dtype::F32 => data
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
                Dtype::F64 => data
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")) as f32)
                    .collect(),
                Dtype::F16 => data
                    .chunks_exact(2)
                    .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
                    .collect(),
                Dtype::BF16 => data
                    .chunks_exact(2)
                    .map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32())
                    .collect(),
                other => {
                    return Err(WeightsError::Dtype {
                        path: path.into(),
                        name,
                        dtype: format!("{other:?}"),
                    });
                }
            };
            if values.iter().any(|v| !v.is_finite()) {
                return Err(WeightsError::NonFinite {
                    path: path.into(),
                    name,
                });
            }
            w.tensors.insert(name, (view.shape().to_vec(), values));
        }
        Ok(w)
    }

    /// From candle tensors (after training).
    pub fn from_candle<'a>(
        source: &Path,
        tensors: impl IntoIterator<Item = (&'a String, &'a Tensor)>,
    ) -> candle_core::Result<Weights> {
        let mut w = Weights::new(source);
        for (name, t) in tensors {
            let values = t
                .to_dtype(candle_core::DType::F32)?
                .flatten_all()?
                .to_vec1::<f32>()?;
            w.tensors.insert(name.clone(), (t.dims().to_vec(), values));
        }
        Ok(w)
    }

    pub fn insert(&mut self, name: impl Into<String>, shape: Vec<usize>, values: Vec<f32>) {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        self.tensors.insert(name.into(), (shape, values));
    }

    pub fn remove(&mut self, name: &str) -> Option<(Vec<usize>, Vec<f32>)> {
        self.tensors.remove(name)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(String::as_str)
    }

    pub fn contains(&self, name: &str) -> bool {
        self.tensors.contains_key(name)
    }

    /// The values of a tensor. Call [`Weights::check`] first: unknown names panic.
    pub fn get(&self, name: &str) -> &[f32] {
        &self
            .tensors
            .get(name)
            .unwrap_or_else(|| panic!("tensor {name} checked before use"))
            .1
    }

    /// The tensor transposed from (rows, cols) to (cols, rows), for the kernels' `x W^T` layout.
    pub fn get_t(&self, name: &str) -> Vec<f32> {
        let (shape, v) = self
            .tensors
            .get(name)
            .unwrap_or_else(|| panic!("tensor {name} checked before use"));
        let (r, c) = (shape[0], shape[1..].iter().product::<usize>());
        let mut out = vec![0f32; v.len()];
        super::kernels::transpose(v, r, c, &mut out);
        out
    }

    /// Every tensor of `params` present with its shape, and nothing else except names `ignore` accepts.
    pub fn check(
        &self,
        params: &[ParamSpec],
        model: &str,
        ignore: impl Fn(&str) -> bool,
    ) -> Result<(), WeightsError> {
        for (name, shape) in params {
            match self.tensors.get(name) {
                None => {
                    return Err(WeightsError::Missing {
                        path: self.source.clone(),
                        name: name.clone(),
                        shape: shape.clone(),
                        model: model.to_string(),
                    });
                }
                Some((found, _)) if found != shape => {
                    return Err(WeightsError::Shape {
                        path: self.source.clone(),
                        name: name.clone(),
                        expected: shape.clone(),
                        found: found.clone(),
                        model: model.to_string(),
                    });
                }
                Some(_) => {}
            }
        }
        let extra: Vec<&str> = self
            .names()
            .filter(|n| !params.iter().any(|(p, _)| p == n) && !ignore(n))
            .collect();
        if !extra.is_empty() {
            return Err(WeightsError::Unexpected {
                path: self.source.clone(),
                names: extra.join(", "),
                model: model.to_string(),
            });
        }
        Ok(())
    }

    /// The tensors as candle tensors, for a `VarBuilder::from_tensors`.
    pub fn to_candle(&self, device: &Device) -> candle_core::Result<HashMap<String, Tensor>> {
        self.tensors
            .iter()
            .map(|(n, (s, v))| Ok((n.clone(), Tensor::from_slice(v, s.as_slice(), device)?)))
            .collect()
    }

    /// Only the tensors whose names start with `prefix`, with the prefix removed.
    pub fn strip_prefix(&self, prefix: &str) -> Weights {
        let mut w = Weights::new(&self.source);
        for (n, t) in &self.tensors {
            if let Some(rest) = n.strip_prefix(prefix) {
                w.tensors.insert(rest.to_string(), t.clone());
            }
        }
        w
    }

    /// Write as safetensors (F32, little endian), names sorted so the file is reproducible.
    pub fn write(&self, path: &Path) -> Result<(), WeightsError> {
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(n, (s, v))| {
                (
                    n.clone(),
                    s.clone(),
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                )
            })
            .collect();
        let views = bytes
            .iter()
            .map(|(n, s, b)| {
                safetensors::tensor::TensorView::new(Dtype::F32, s.clone(), b).map(|v| (n.clone(), v))
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| WeightsError::Write {
                path: path.into(),
                reason: e.to_string(),
            })?;
        safetensors::serialize_to_file(views, None, path).map_err(|e| WeightsError::Write {
            path: path.into(),
            reason: e.to_string(),
        })
    }
}
