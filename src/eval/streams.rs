//! Scoring the engine's streaming decisions against a continuous recording's ground-truth segments.
//!
//! Every non-`NONE` segment is a gesture *event*. A fired command (a step with `fired` set and a gesture
//! other than `None`) at frame `f` is matched against the events whose window `[start, end + late)`
//! contains `f`: the late allowance exists because a 60-frame window keeps voting for a gesture for a
//! while after the diver stops. A command with the event's label is *correct* and detects that event
//! (latency = `f - start` frames, from onset); a command inside some event window with another label is
//! *wrong*; a command outside every event window is a *false idle command*. Idle time is every frame not
//! covered by a gesture segment.
//!
//! Beside these, the field's stream metric (Köpüklü et al. 2019, Real-time-GesRec): the *Levenshtein
//! accuracy* of the sequence of fired commands against the sequence of true signs, which charges a
//! wrong command, a repeated one and a missed sign alike, whatever their timing.

use serde::{Deserialize, Serialize};

use crate::gesture::Gesture;
use crate::sdg11::{Recording, Segment};

/// One streaming decision, reduced to what scoring needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Index of the newest frame the decision rests on.
    pub frame: usize,
    /// The decided label (`None` = no gesture, also used for stalled steps).
    pub gesture: Gesture,
    /// True on the step a command fires.
    pub fired: bool,
}

impl From<&crate::engine::Decision> for Step {
    fn from(d: &crate::engine::Decision) -> Step {
        let gesture = if d.stalled { Gesture::None } else { d.gesture };
        Step {
            frame: d.frames.end.saturating_sub(1) as usize,
            gesture,
            fired: d.fired && !d.stalled,
        }
    }
}

/// Scoring options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StreamOptions {
    /// Seconds after a segment's end during which a command still counts for it.
    pub late_s: f64,
}

impl Default for StreamOptions {
    fn default() -> Self {
        StreamOptions { late_s: 1.0 }
    }
}

/// Counts from one or more recordings; [`StreamMetrics::merge`] pools recordings.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StreamMetrics {
    pub recordings: usize,
    /// Gesture segments (labels other than `NONE`).
    pub events: usize,
    pub detected: usize,
    /// Fired commands (gesture other than `None`).
    pub commands: usize,
    pub correct_commands: usize,
    /// Commands inside some event's window with another label.
    pub wrong_commands: usize,
    /// Commands outside every event window.
    pub false_idle_commands: usize,
    /// Of those, the STOPs: a false STOP halts the vehicle until the operator restarts the mission,
    /// a nuisance and not a hazard, where any other false command may move it.
    #[serde(default)]
    pub false_idle_stops: usize,
    /// Correct commands for an event that was already detected (a refractory period too short).
    pub repeated_commands: usize,
    pub duration_s: f64,
    pub idle_s: f64,
    /// Onset-to-command latency of each detected event, seconds.
    pub latencies_s: Vec<f64>,
    /// Decision steps and how many of them said `None`.
    pub steps: usize,
    pub none_steps: usize,
    /// Steps inside gesture segments and how many of them said `None`.
    pub gesture_steps: usize,
    pub gesture_none_steps: usize,
    /// Changes of the decided label between consecutive steps.
    pub label_changes: usize,
    /// Per recording: the fired command sequence against the true sign sequence.
    #[serde(default)]
    pub sequences: Vec<SequenceScore>,
}

/// One recording's command sequence against its sign sequence.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SequenceScore {
    /// Signs in the recording (segments other than `NONE`).
    pub truth: usize,
    /// Commands fired.
    pub fired: usize,
    /// Levenshtein distance between the two label sequences (insertions, deletions, substitutions).
    pub distance: usize,
}

impl SequenceScore {
    pub fn new(truth: &[Gesture], fired: &[Gesture]) -> SequenceScore {
        SequenceScore {
            truth: truth.len(),
            fired: fired.len(),
            distance: levenshtein(truth, fired),
        }
    }

    /// `1 - distance / truth`, clipped at 0; `None` for a recording without signs.
    pub fn accuracy(&self) -> Option<f64> {
        (self.truth > 0).then(|| (1.0 - self.distance as f64 / self.truth as f64).max(0.0))
    }
}

/// Edit distance between two label sequences: the fewest insertions, deletions and substitutions that
/// turn `a` into `b`.
pub fn levenshtein(a: &[Gesture], b: &[Gesture]) -> usize {
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, x) in a.iter().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, y) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (diagonal + usize::from(x != y)).min(above + 1).min(row[j] + 1);
            diagonal = above;
        }
    }
    row[b.len()]
}

impl StreamMetrics {
    pub fn merge(&mut self, o: &StreamMetrics) {
        self.recordings += o.recordings;
        self.events += o.events;
        self.detected += o.detected;
        self.commands += o.commands;
        self.correct_commands += o.correct_commands;
        self.wrong_commands += o.wrong_commands;
        self.false_idle_commands += o.false_idle_commands;
        self.false_idle_stops += o.false_idle_stops;
        self.repeated_commands += o.repeated_commands;
        self.duration_s += o.duration_s;
        self.idle_s += o.idle_s;
        self.latencies_s.extend_from_slice(&o.latencies_s);
        self.steps += o.steps;
        self.none_steps += o.none_steps;
        self.gesture_steps += o.gesture_steps;
        self.gesture_none_steps += o.gesture_none_steps;
        self.label_changes += o.label_changes;
        self.sequences.extend_from_slice(&o.sequences);
    }

    /// Levenshtein accuracy over the recordings with signs: each recording's `1 - distance / signs`
    /// (clipped at 0), averaged with the recordings' sign counts as weights, as Köpüklü et al.'s
    /// evaluation averages its videos; `None` when no recording has a sign.
    pub fn levenshtein_accuracy(&self) -> Option<f64> {
        let signs: usize = self.sequences.iter().map(|s| s.truth).sum();
        let weighted: f64 = self
            .sequences
            .iter()
            .filter_map(|s| s.accuracy().map(|a| a * s.truth as f64))
            .sum();
        (signs > 0).then(|| weighted / signs as f64)
    }

    /// Correct commands over all commands; `None` when nothing fired.
    pub fn command_precision(&self) -> Option<f64> {
        (self.commands > 0).then(|| self.correct_commands as f64 / self.commands as f64)
    }

    /// Share of events detected; `None` without events.
    pub fn detection_rate(&self) -> Option<f64> {
        (self.events > 0).then(|| self.detected as f64 / self.events as f64)
    }

    /// False idle commands per minute of idle time; `None` without idle time.
    pub fn false_commands_per_min(&self) -> Option<f64> {
        (self.idle_s > 0.0).then(|| self.false_idle_commands as f64 / (self.idle_s / 60.0))
    }

    /// False idle commands other than STOP per minute of idle time; `None` without idle time.
    pub fn false_non_stop_per_min(&self) -> Option<f64> {
        (self.idle_s > 0.0)
            .then(|| (self.false_idle_commands - self.false_idle_stops) as f64 / (self.idle_s / 60.0))
    }

    /// Median onset-to-command latency of detected events; `None` when nothing was detected.
    pub fn median_latency_s(&self) -> Option<f64> {
        median(&self.latencies_s)
    }

    /// Label changes per minute of recording.
    pub fn flicker_per_min(&self) -> Option<f64> {
        (self.duration_s > 0.0).then(|| self.label_changes as f64 / (self.duration_s / 60.0))
    }

    /// Share of decision steps that said `None`.
    pub fn none_share(&self) -> Option<f64> {
        (self.steps > 0).then(|| self.none_steps as f64 / self.steps as f64)
    }

    /// Share of decision steps inside gesture segments that said `None` (the paper's 63.5% figure).
    pub fn none_share_in_gestures(&self) -> Option<f64> {
        (self.gesture_steps > 0).then(|| self.gesture_none_steps as f64 / self.gesture_steps as f64)
    }
}

/// Median of a list (mean of the middle two for even lengths); `None` when empty.
pub fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// A recording's gesture events and the frames they cover: what stream scoring and the attribution of
/// false idle commands (`eval::transfer`) both measure against.
pub(crate) struct Events<'a> {
    /// The gesture segments (not NONE, not empty).
    pub(crate) list: Vec<&'a Segment>,
    /// Per frame: inside some gesture segment.
    pub(crate) in_gesture: Vec<bool>,
    /// Frames after an event's end in which a command still counts for it (`late_s`).
    pub(crate) late: usize,
}

impl<'a> Events<'a> {
    pub(crate) fn of(rec: &'a Recording, opts: &StreamOptions) -> Events<'a> {
        let n = rec.frames.len();
        let list: Vec<&Segment> = rec
            .segments
            .iter()
            .filter(|s| s.label != Gesture::None && s.end > s.start)
            .collect();
        let mut in_gesture = vec![false; n];
        for e in &list {
            for flag in in_gesture.iter_mut().take(e.end.min(n)).skip(e.start) {
                *flag = true;
            }
        }
        Events {
            list,
            in_gesture,
            late: (opts.late_s.max(0.0) * rec.frame_rate()).round() as usize,
        }
    }

    /// Whether a command at frame `f` falls in some event's window `[start, end + late)`.
    pub(crate) fn window_at(&self, f: usize) -> bool {
        self.list.iter().any(|e| f >= e.start && f < e.end + self.late)
    }
}

/// Score the engine's decisions on one recording with default options.
pub fn score(rec: &Recording, decisions: &[crate::engine::Decision]) -> StreamMetrics {
    let steps: Vec<Step> = decisions.iter().map(Step::from).collect();
    score_steps(rec, &steps, &StreamOptions::default())
}

/// Score decision steps on one recording.
pub fn score_steps(rec: &Recording, steps: &[Step], opts: &StreamOptions) -> StreamMetrics {
    let fps = rec.frame_rate();
    let n = rec.frames.len();
    let Events {
        list: events,
        in_gesture,
        late,
    } = Events::of(rec, opts);
    let idle_frames = in_gesture.iter().filter(|g| !**g).count();

    let mut m = StreamMetrics {
        recordings: 1,
        events: events.len(),
        duration_s: n as f64 / fps,
        idle_s: idle_frames as f64 / fps,
        ..StreamMetrics::default()
    };
    let mut detected = vec![false; events.len()];
    let mut fired = Vec::new();
    let mut previous: Option<Gesture> = None;
    for step in steps {
        m.steps += 1;
        if step.gesture == Gesture::None {
            m.none_steps += 1;
        }
        if in_gesture.get(step.frame).copied().unwrap_or(false) {
            m.gesture_steps += 1;
            if step.gesture == Gesture::None {
                m.gesture_none_steps += 1;
            }
        }
        if previous.is_some_and(|p| p != step.gesture) {
            m.label_changes += 1;
        }
        previous = Some(step.gesture);

        if !step.fired || step.gesture == Gesture::None {
            continue;
        }
        m.commands += 1;
        fired.push(step.gesture);
        let f = step.frame;
        let open: Vec<usize> = (0..events.len())
            .filter(|&i| f >= events[i].start && f < events[i].end + late)
            .collect();
        let matching: Vec<usize> = open
            .iter()
            .copied()
            .filter(|&i| events[i].label == step.gesture)
            .collect();
        if let Some(&i) = matching.iter().find(|&&i| !detected[i]) {
            detected[i] = true;
            m.correct_commands += 1;
            m.detected += 1;
            m.latencies_s.push((f - events[i].start) as f64 / fps);
        } else if !matching.is_empty() {
            m.correct_commands += 1;
            m.repeated_commands += 1;
        } else if !open.is_empty() {
            m.wrong_commands += 1;
        } else {
            m.false_idle_commands += 1;
            m.false_idle_stops += usize::from(step.gesture == Gesture::Stop);
        }
    }
    let mut signs: Vec<_> = events.iter().map(|e| (e.start, e.label)).collect();
    signs.sort_by_key(|(start, _)| *start);
    let truth: Vec<Gesture> = signs.into_iter().map(|(_, g)| g).collect();
    m.sequences.push(SequenceScore::new(&truth, &fired));
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use Gesture::{Ascend, Left, Level, Me, Right, Stop, You};

    #[test]
    fn levenshtein_counts_insertions_deletions_and_substitutions() {
        assert_eq!(levenshtein(&[], &[]), 0);
        assert_eq!(levenshtein(&[Ascend, Stop], &[]), 2);
        assert_eq!(levenshtein(&[], &[Ascend, Stop, Me]), 3);
        assert_eq!(levenshtein(&[Ascend, Stop, Me], &[Ascend, Stop, Me]), 0);
        assert_eq!(levenshtein(&[Ascend, Stop, Me], &[Ascend, Left, Me]), 1);
        // A double firing is one insertion, a missed sign one deletion.
        assert_eq!(levenshtein(&[Ascend, Stop], &[Ascend, Ascend, Stop]), 1);
        assert_eq!(levenshtein(&[Ascend, Stop, Me], &[Ascend, Me]), 1);
        // The classic: kitten -> sitting is 3 (two substitutions and an insertion).
        let kitten = [Ascend, Me, Stop, Stop, Right, Left];
        let sitting = [You, Me, Stop, Stop, Me, Left, Level];
        assert_eq!(levenshtein(&kitten, &sitting), 3);
        assert_eq!(levenshtein(&sitting, &kitten), 3);
    }

    #[test]
    fn levenshtein_accuracy_is_clipped_and_weighted_by_signs() {
        let s = SequenceScore::new(&[Ascend, Stop, Me, You], &[Ascend, Stop, You]);
        assert_eq!((s.truth, s.fired, s.distance), (4, 3, 1));
        assert_eq!(s.accuracy(), Some(0.75));
        // Five spurious commands on a one-sign recording: 1 - 5 is clipped to 0, not -4.
        let noisy = SequenceScore::new(&[Stop], &[Stop, Me, Me, Me, Me, Me]);
        assert_eq!(noisy.accuracy(), Some(0.0));
        assert_eq!(SequenceScore::new(&[], &[Me]).accuracy(), None);
        let mut m = StreamMetrics::default();
        assert_eq!(m.levenshtein_accuracy(), None);
        m.sequences = vec![s, noisy, SequenceScore::new(&[], &[Me])];
        // (4 * 0.75 + 1 * 0) / 5 signs; the recording without signs has no say.
        assert_eq!(m.levenshtein_accuracy(), Some(0.6));
    }
}
