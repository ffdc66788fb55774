//! Every check on `bundle.json` that needs no model file: its format version, the metadata itself, the
//! normalisation statistics, and each model's classes, temperature, format version, features, outputs,
//! window and hyperparameters. [`Bundle::load`](super::Bundle::load) runs them all before it reads a
//! weight file, so that a bad metadata file is reported as such and never sizes an allocation.

use std::path::Path;

use serde::Deserialize;

use super::meta::{Architecture, BundleMeta, FORMAT_VERSION, ModelRef, ONNX_FORMAT_VERSION};
use super::{BundleError, ModelKind, features_of, outputs_of};
use crate::config::ConfigError;
use diverlink_fsm::gesture::Gesture;

impl BundleMeta {
    /// Parse the bytes of a `bundle.json` read from `path` (which the errors name) and check everything in
    /// it that needs no model file.
    pub fn parse(text: &[u8], path: &Path) -> Result<BundleMeta, BundleError> {
        // The version first, so that a newer format is reported as such rather than as a parse error.
        #[derive(Deserialize)]
        struct Version {
            format_version: u32,
        }
        let meta_err = |source| BundleError::Meta {
            path: path.to_path_buf(),
            source,
        };
        let version: Version = serde_json::from_slice(text).map_err(meta_err)?;
        if !(1..=FORMAT_VERSION).contains(&version.format_version) {
            return Err(BundleError::UnknownVersion {
                path: path.to_path_buf(),
                found: version.format_version,
            });
        }
        let meta: BundleMeta = serde_json::from_slice(text).map_err(meta_err)?;
        check(&meta, path)?;
        Ok(meta)
    }
}

/// The classes of a bundle in logit order: the longest class list of its models.
pub(super) fn bundle_classes(meta: &BundleMeta) -> Vec<Gesture> {
    ModelKind::ALL
        .into_iter()
        .filter_map(|kind| meta.model(kind).map(ModelRef::classes))
        .fold(&[][..], |a, b| if b.len() > a.len() { b } else { a })
        .to_vec()
}

/// A model entry whose architecture is another model's.
pub(super) fn foreign_architecture(path: &Path, kind: ModelKind) -> BundleError {
    BundleError::Config {
        path: path.to_path_buf(),
        source: ConfigError {
            model: "bundle",
            reason: format!("the {kind} entry holds an architecture of another model"),
        },
    }
}

fn check(meta: &BundleMeta, meta_path: &Path) -> Result<(), BundleError> {
    let path = meta_path.to_path_buf();
    let expected = meta.layout.len();
    if let Some(n) = &meta.normaliser {
        if n.layout != meta.layout {
            return Err(BundleError::NormaliserLayout {
                path,
                found: n.layout.name(),
                expected: meta.layout.name(),
            });
        }
        n.validate().map_err(|source| BundleError::Normaliser {
            path: path.clone(),
            source,
        })?;
    }
    for kind in ModelKind::ALL {
        let Some(model) = meta.model(kind) else { continue };
        let model_classes = model.classes();
        if model_classes.len() > Gesture::ALL.len()
            || model_classes[..] != Gesture::ALL[..model_classes.len()]
        {
            let names = |g: &[Gesture]| g.iter().map(|g| g.name()).collect::<Vec<_>>().join(",");
            return Err(BundleError::ClassOrder {
                path,
                model: kind,
                n: model_classes.len(),
                order: names(&Gesture::ALL),
                found: names(model_classes),
            });
        }
        if !(model.temperature().is_finite() && model.temperature() > 0.0) {
            return Err(BundleError::Temperature {
                path,
                model: kind,
                value: model.temperature(),
            });
        }
        let entry = match model {
            ModelRef::Safetensors(entry) => entry,
            ModelRef::Onnx(_) if meta.format_version < ONNX_FORMAT_VERSION => {
                return Err(BundleError::OnnxVersion {
                    path,
                    model: kind,
                    found: meta.format_version,
                });
            }
            // The graph's shapes are checked when ONNX Runtime opens it.
            ModelRef::Onnx(_) => continue,
        };
        let features = features_of(&entry.arch);
        if features != expected {
            return Err(BundleError::FeatureMismatch {
                path,
                model: kind,
                features,
                layout: meta.layout.name(),
                expected,
            });
        }
        let outputs = outputs_of(&entry.arch);
        if entry.classes.len() != outputs {
            return Err(BundleError::ClassCount {
                path,
                model: kind,
                listed: entry.classes.len(),
                outputs,
            });
        }
        let cfg_err = |source| BundleError::Config {
            path: path.clone(),
            source,
        };
        let window = match (&entry.arch, kind) {
            (Architecture::Sttr(c), ModelKind::Sttr) => {
                c.validate().map_err(cfg_err)?;
                Some(c.window)
            }
            (Architecture::Mlp(c), ModelKind::Mlp) => {
                c.validate().map_err(cfg_err)?;
                None
            }
            (Architecture::Lstm(c), ModelKind::Lstm) => {
                c.validate().map_err(cfg_err)?;
                Some(c.window)
            }
            _ => return Err(foreign_architecture(meta_path, kind)),
        };
        if let Some(found) = window.filter(|w| *w != meta.window) {
            return Err(BundleError::WindowMismatch {
                path,
                model: kind,
                found,
                expected: meta.window,
            });
        }
    }
    if bundle_classes(meta).is_empty() {
        return Err(BundleError::Empty { path });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use serde_json::{Value, json};

    use super::*;
    use crate::bundle::META_FILE;

    /// The bundle the workspace ships (`diverlink::default_bundle_dir`), as real metadata to vary.
    fn shipped() -> Value {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default");
        serde_json::from_slice(&std::fs::read(dir.join(META_FILE)).unwrap()).unwrap()
    }

    fn parse(v: &Value) -> Result<BundleMeta, BundleError> {
        BundleMeta::parse(&serde_json::to_vec(v).unwrap(), Path::new("b/bundle.json"))
    }

    #[test]
    fn metadata_is_checked_without_reading_a_model_file() {
        let mut v = shipped();
        v["sttr"]["weights"] = "no/such.safetensors".into();
        let meta = parse(&v).unwrap();
        assert_eq!(bundle_classes(&meta), Gesture::ALL);

        let err = |edit: &dyn Fn(&mut Value)| {
            let mut v = shipped();
            edit(&mut v);
            parse(&v).unwrap_err()
        };
        let e = err(&|v| v["format_version"] = 99.into());
        assert!(
            matches!(e, BundleError::UnknownVersion { found: 99, .. }),
            "{e:?}"
        );
        assert!(matches!(
            err(&|v| v["window"] = "sixty".into()),
            BundleError::Meta { .. }
        ));
        let e = err(&|v| v["mlp"]["temperature"] = (-1.0).into());
        assert!(
            matches!(
                e,
                BundleError::Temperature {
                    model: ModelKind::Mlp,
                    ..
                }
            ) && e.to_string().contains("b/bundle.json"),
            "{e}"
        );
        let e = err(&|v| v["sttr"]["classes"] = json!(["STOP", "ASCEND"]));
        assert!(
            matches!(
                e,
                BundleError::ClassOrder {
                    model: ModelKind::Sttr,
                    ..
                }
            ),
            "{e:?}"
        );
        let e = err(&|v| v["mlp"]["arch"]["features"] = 126.into());
        assert!(
            matches!(e, BundleError::FeatureMismatch { features: 126, .. }),
            "{e:?}"
        );
        let e = err(&|v| v["mlp"]["arch"]["classes"] = 11.into());
        assert!(matches!(e, BundleError::ClassCount { outputs: 11, .. }), "{e:?}");
        let e = err(&|v| v["window"] = 30.into());
        assert!(
            matches!(
                e,
                BundleError::WindowMismatch {
                    found: 60,
                    expected: 30,
                    ..
                }
            ),
            "{e:?}"
        );
        let e = err(&|v| v["sttr"]["arch"]["heads"] = 0.into());
        assert!(matches!(e, BundleError::Config { .. }), "{e:?}");
        let e = err(&|v| v["mlp"]["arch"] = v["sttr"]["arch"].clone());
        assert!(e.to_string().contains("architecture of another model"), "{e}");
        let e = err(&|v| v["normaliser"]["layout"] = "hands".into());
        assert!(matches!(e, BundleError::NormaliserLayout { .. }), "{e:?}");
        let e = err(&|v| {
            v["sttr"] = Value::Null;
            v["mlp"] = Value::Null;
        });
        assert!(matches!(e, BundleError::Empty { .. }), "{e:?}");
        let e = err(&|v| {
            v["sttr"] = json!({"format": "onnx", "file": "sttr.onnx", "classes": ["ASCEND"]});
        });
        assert!(matches!(e, BundleError::OnnxVersion { found: 1, .. }), "{e:?}");
    }
}
