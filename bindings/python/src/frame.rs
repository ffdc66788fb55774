//! A numpy array to a keypoint frame, under the library's rules (`Frame::from_values`): 225 (holistic)
//! or 126 (hands) values; a part all zeros or all NaN is missing, a part partly NaN is an error.

use diverlink::keypoints::{Frame, Layout, Part};
use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::{FrameError, message};

/// Copy a 1-D float32 / float64 array into `out` (as f64, the library's input width).
pub fn read_values(frame: &Bound<'_, PyAny>, out: &mut Vec<f64>) -> PyResult<()> {
    out.clear();
    if let Ok(a) = frame.cast::<PyArrayDyn<f32>>() {
        check_shape(a.shape())?;
        let a = a.readonly();
        out.extend(a.as_array().iter().map(|v| *v as f64));
    } else if let Ok(a) = frame.cast::<PyArrayDyn<f64>>() {
        check_shape(a.shape())?;
        let a = a.readonly();
        match a.as_slice() {
            Ok(s) => out.extend_from_slice(s),
            Err(_) => out.extend(a.as_array().iter().copied()),
        }
    } else {
        return Err(FrameError::new_err(format!(
            "a frame is a numpy array of float32 or float64, got {}",
            frame.get_type().name()?
        )));
    }
    Ok(())
}

fn check_shape(shape: &[usize]) -> PyResult<()> {
    if shape.len() == 1 {
        // The length is the library's to judge (its message names both layouts).
        return Ok(());
    }
    Err(FrameError::new_err(format!(
        "a frame is one keypoint vector, shape (225,) holistic or (126,) hands; got shape {shape:?}"
    )))
}

/// The frame, with `presence` (pose, left hand, right hand) overriding detection: a part marked absent is
/// missing whatever its values.
pub fn to_frame(values: &mut [f64], presence: Option<[bool; 3]>) -> Result<Frame, String> {
    if let (Some(p), Some(layout)) = (presence, Layout::from_len(values.len())) {
        for (part, present) in Part::ALL.iter().zip(p) {
            if let (false, Some(r)) = (present, layout.range(*part)) {
                values[r].fill(0.0);
            }
        }
    }
    Frame::from_values(values).map_err(|e| message(&e))
}
