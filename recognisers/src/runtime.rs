//! Batch-1 inference without candle: the same arithmetic as the candle models, written out over
//! buffers sized once and weights packed once when a runner is built, so that a call allocates nothing
//! and pays no per-op dispatch. candle stays the reference; tests check that both agree, on every
//! instruction-set path of [`kernels`](super::kernels).

mod attention;
mod lstm;
mod mlp;
mod sttr;

pub use super::kernels::Isa;
pub use lstm::LstmRunner;
pub use mlp::MlpRunner;
pub use sttr::SttrRunner;

use super::RecogniserError;
use diverlink_keypoints::Layout;

fn check_len(found: usize, expected: usize, what: &'static str) -> Result<(), RecogniserError> {
    if found != expected {
        return Err(RecogniserError::InputShape {
            expected,
            found,
            what,
        });
    }
    Ok(())
}

fn layout_of(features: usize) -> Layout {
    // Bundles are validated to have 225 or 126 features before a runner is built.
    Layout::from_len(features).unwrap_or(Layout::Holistic)
}

/// What a window model reads and writes: the trivial part of [`SequenceClassifier`](super::SequenceClassifier),
/// shared by the ST-TR and LSTM runners through [`sequence_classifier!`].
#[derive(Debug, Clone, Copy)]
struct SeqShape {
    features: usize,
    window: usize,
    classes: usize,
    /// Names for shape errors, e.g. "ST-TR window (frames x features)" and "ST-TR logits".
    window_what: &'static str,
    logits_what: &'static str,
}

impl SeqShape {
    fn check(&self, window: &[f32], out: &[f32]) -> Result<(), RecogniserError> {
        check_len(window.len(), self.window * self.features, self.window_what)?;
        check_len(out.len(), self.classes, self.logits_what)
    }
}

/// `impl SequenceClassifier` for a runner with a `shape: SeqShape` field and an infallible
/// `fn forward(&mut self, window: &[f32], out: &mut [f32])` that may assume checked lengths.
macro_rules! sequence_classifier {
    ($ty:ty) => {
        impl $crate::SequenceClassifier for $ty {
            fn layout(&self) -> ::diverlink_keypoints::Layout {
                super::layout_of(self.shape.features)
            }
            fn window_len(&self) -> usize {
                self.shape.window
            }
            fn num_classes(&self) -> usize {
                self.shape.classes
            }
            fn logits_into(
                &mut self,
                window: &[f32],
                out: &mut [f32],
            ) -> Result<(), $crate::RecogniserError> {
                self.shape.check(window, out)?;
                self.forward(window, out);
                Ok(())
            }
        }
    };
}
use sequence_classifier;

/// `with_isa` / `isa` for a runner with an `isa: Isa` field (every runner: the kernels take the path on
/// each call).
macro_rules! isa_choice {
    ($ty:ty) => {
        impl $ty {
            /// Run on instruction-set path `isa` (lowered to what the CPU has) instead of the best one.
            pub fn with_isa(mut self, isa: $crate::kernels::Isa) -> Self {
                self.isa = isa.clamp();
                self
            }

            /// The instruction-set path the runner uses.
            pub fn isa(&self) -> $crate::kernels::Isa {
                self.isa
            }
        }
    };
}
use isa_choice;
