//! `diverlink.Decision`: one decision step of the engine, as the Rust `engine::Decision` holds it.

use diverlink::engine;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// One decision step. Gestures are their canonical names (`"STOP"`, `"BUDDY_UP"`, `"NONE"`).
#[pyclass(frozen, get_all, module = "diverlink")]
#[derive(Clone)]
pub struct Decision {
    /// The active gesture; "NONE" = no gesture.
    pub gesture: &'static str,
    /// Fused probability of `gesture` (for "NONE": one minus the top gesture's fused probability).
    pub confidence: f32,
    /// Timestamp (s) of the newest frame, or of the tick for a stall.
    pub t: f64,
    /// The ST-TR's top class and calibrated probability (("NONE", 0) when it did not run).
    pub sttr: (&'static str, f32),
    /// The MLP's top pooled class and probability (("NONE", 0) when too few frames had a hand).
    pub mlp: (&'static str, f32),
    /// The (ST-TR, MLP) fusion weights used for the decided class.
    pub weights: (f32, f32),
    /// Detection coverage of the window's frames: (pose, left hand, right hand).
    pub coverage: (f64, f64, f64),
    /// Engine frame numbers [start, end) the window holds.
    pub frames: (u64, u64),
    /// True on the step a command fires.
    pub fired: bool,
    /// True when the stream has stalled (the mission must fail safe).
    pub stalled: bool,
}

impl From<&engine::Decision> for Decision {
    fn from(d: &engine::Decision) -> Decision {
        Decision {
            gesture: d.gesture.name(),
            confidence: d.confidence,
            t: d.t,
            sttr: (d.sttr.0.name(), d.sttr.1),
            mlp: (d.mlp.0.name(), d.mlp.1),
            weights: d.weights,
            coverage: (d.coverage.pose, d.coverage.left_hand, d.coverage.right_hand),
            frames: (d.frames.start, d.frames.end),
            fired: d.fired,
            stalled: d.stalled,
        }
    }
}

#[pymethods]
impl Decision {
    /// The decision as a dict with the field names above.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("gesture", self.gesture)?;
        d.set_item("confidence", self.confidence)?;
        d.set_item("t", self.t)?;
        d.set_item("sttr", self.sttr)?;
        d.set_item("mlp", self.mlp)?;
        d.set_item("weights", self.weights)?;
        d.set_item("coverage", self.coverage)?;
        d.set_item("frames", self.frames)?;
        d.set_item("fired", self.fired)?;
        d.set_item("stalled", self.stalled)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Decision(gesture={:?}, confidence={:.4}, t={:.3}, fired={}, stalled={})",
            self.gesture,
            self.confidence,
            self.t,
            if self.fired { "True" } else { "False" },
            if self.stalled { "True" } else { "False" }
        )
    }
}
