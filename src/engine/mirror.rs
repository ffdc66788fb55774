//! The MLP's second look at each frame, in its mirror image (`fusion.mlp_mirror`): a sign made with the
//! other hand is the same sign, so an MLP trained on a few divers reads both hands' versions and the two
//! logit vectors are averaged, LEFT and RIGHT exchanged back.

use super::Engine;
use crate::gesture::Gesture;
use crate::keypoints::{Frame, Layout, Normaliser};
use crate::recognisers::{FrameClassifier, RecogniserError};

/// The MLP's second look at a frame, in its mirror image (`fusion.mlp_mirror`): the buffers, kept so
/// that no frame allocates.
pub(super) struct MirrorView {
    frame: Frame,
    pub(super) features: Vec<f32>,
    logits: Vec<f32>,
}

impl MirrorView {
    pub(super) fn new(layout: Layout, features: usize, classes: usize) -> MirrorView {
        MirrorView {
            frame: Frame::empty(layout),
            features: vec![0.0; features],
            logits: vec![0.0; classes],
        }
    }

    /// Average into `logits` (the MLP's for `frame`) its logits for the mirror image of `frame`, LEFT
    /// and RIGHT exchanged back: a sign made with the other hand is the same sign, and the mirror turns
    /// a direction round (`sdg11::augment`'s mirror, which the training saw on half of the clips).
    pub(super) fn blend(
        &mut self,
        mlp: &mut dyn FrameClassifier,
        layout: Layout,
        normaliser: Option<&Normaliser>,
        frame: &Frame,
        logits: &mut [f32],
    ) -> Result<(), RecogniserError> {
        frame.mirror_into(&mut self.frame);
        let mut non_finite = 0;
        Engine::convert(
            layout,
            normaliser,
            &self.frame,
            &mut self.features,
            &mut non_finite,
        );
        mlp.logits_into(&self.features, &mut self.logits)?;
        // Every MLP has LEFT and RIGHT: the engine takes 11 or 12 classes (`Engine::from_models`).
        self.logits.swap(Gesture::Left.index(), Gesture::Right.index());
        for (a, b) in logits.iter_mut().zip(&self.logits) {
            *a = 0.5 * (*a + b);
        }
        Ok(())
    }
}
