//! Where false idle commands come from: each one charged to what the diver was doing (hovering,
//! swimming, handling gear, a look-alike sign), with the idle time spent doing it.
//!
//! A command is a false idle command exactly as `eval::streams` scores it: fired outside every gesture
//! event's window `[start, end + late)`.

use std::collections::BTreeMap;

use crate::eval::streams::{Events, Step, StreamOptions};
use crate::gesture::Gesture;
use crate::sdg11::Recording;
use crate::synth::SynthRecording;

/// Idle time and false commands of one activity (summed over recordings).
#[derive(Debug, Clone, PartialEq)]
pub struct IdleTally {
    /// `hover`, `swim` or the activity's name.
    pub what: String,
    pub kind: &'static str,
    pub family: Option<&'static str>,
    /// Frames outside every gesture segment.
    pub idle_frames: usize,
    pub fps: f64,
    pub false_commands: usize,
    /// The commands fired, by label.
    pub fired: BTreeMap<Gesture, usize>,
}

/// Tally one recording: `synth` is the generated recording (its spans), `rec` what was streamed.
pub fn attribute(
    synth: &SynthRecording,
    rec: &Recording,
    steps: &[Step],
    opts: &StreamOptions,
) -> Vec<IdleTally> {
    let fps = rec.frame_rate();
    let n = rec.frames.len();
    let events = Events::of(rec, opts);
    let in_gesture = &events.in_gesture;
    let mut out: Vec<IdleTally> = Vec::new();
    let slot = |span: &crate::synth::stream::ActionSpan, out: &mut Vec<IdleTally>| -> usize {
        let what = if span.kind == "activity" {
            span.name.clone()
        } else {
            span.kind.to_string()
        };
        match out.iter().position(|t| t.what == what) {
            Some(i) => i,
            None => {
                out.push(IdleTally {
                    what,
                    kind: span.kind,
                    family: if span.kind == "activity" {
                        span.family
                    } else {
                        None
                    },
                    idle_frames: 0,
                    fps,
                    false_commands: 0,
                    fired: BTreeMap::new(),
                });
                out.len() - 1
            }
        }
    };
    for span in synth.actions.iter().filter(|s| s.kind != "sign") {
        let i = slot(span, &mut out);
        out[i].idle_frames += (span.start..span.end.min(n)).filter(|&f| !in_gesture[f]).count();
    }
    for step in steps.iter().filter(|s| s.fired && s.gesture != Gesture::None) {
        let f = step.frame;
        if events.window_at(f) {
            continue;
        }
        let Some(span) = synth.actions.iter().find(|s| f >= s.start && f < s.end) else {
            continue;
        };
        let i = slot(span, &mut out);
        out[i].false_commands += 1;
        *out[i].fired.entry(step.gesture).or_default() += 1;
    }
    out
}

/// Add one recording's tallies to the running ones.
pub fn merge(total: &mut Vec<IdleTally>, more: Vec<IdleTally>) {
    for t in more {
        match total.iter_mut().find(|x| x.what == t.what) {
            Some(x) => {
                x.idle_frames += t.idle_frames;
                x.false_commands += t.false_commands;
                for (g, n) in t.fired {
                    *x.fired.entry(g).or_default() += n;
                }
            }
            None => total.push(t),
        }
    }
}
