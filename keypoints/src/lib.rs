//! Keypoint frames in the authors' layouts: which value is which landmark, which parts are present,
//! and the statistics (coverage, bounding box, normalisation) computed from them, and the diver as the
//! mission sees her (`Frame::diver_view`: where in the image, how far from her body's proportions).

pub mod diver;
pub mod frame;
pub mod handedness;
pub mod layout;
pub mod normalise;

pub use frame::{BBox, Coverage, Frame, FrameError};
pub use layout::{HANDS_LEN, HOLISTIC_LEN, Layout, Part};
pub use normalise::{Coords, Normaliser};
