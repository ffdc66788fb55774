//! Stream scoring on a hand-built recording and decision sequence, with every figure worked out by hand.

use diverlink::eval::streams::{self, Step, StreamMetrics, StreamOptions};
use diverlink::sdg11::{Recording, Segment};
use diverlink::{Frame, Gesture, Layout};

fn recording() -> Recording {
    let seg = |start, end, label| Segment { start, end, label };
    Recording {
        name: "hand_built".into(),
        frames: vec![Frame::empty(Layout::Holistic); 600],
        fps: 30.0,
        segments: vec![
            seg(0, 60, Gesture::None),
            seg(60, 120, Gesture::Ascend),
            seg(200, 260, Gesture::Stop),
            seg(400, 460, Gesture::BuddyUp),
        ],
    }
}

/// One step per frame: `None` except the labelled spans, commands firing at the listed frames.
fn steps() -> Vec<Step> {
    let spans = [
        (75, 130, Gesture::Ascend),
        (210, 230, Gesture::Left),
        (320, 321, Gesture::Okay),
        (465, 480, Gesture::BuddyUp),
    ];
    let fires = [80, 100, 215, 320, 470];
    (0..600)
        .map(|f| {
            let gesture = spans
                .iter()
                .find(|(a, b, _)| f >= *a && f < *b)
                .map_or(Gesture::None, |s| s.2);
            Step {
                frame: f,
                gesture,
                fired: fires.contains(&f),
            }
        })
        .collect()
}

#[test]
fn hand_built_recording_scores_as_worked_out() {
    let m = streams::score_steps(&recording(), &steps(), &StreamOptions { late_s: 1.0 });
    assert_eq!(m.events, 3);
    // ASCEND at frame 80 (latency 20 frames) and BUDDY_UP at 470, 10 frames after its end (late allowance 30).
    assert_eq!(m.detected, 2);
    assert_eq!(m.commands, 5);
    assert_eq!(
        m.correct_commands, 3,
        "the repeat at frame 100 matches ASCEND too"
    );
    assert_eq!(m.repeated_commands, 1);
    assert_eq!(m.wrong_commands, 1, "LEFT during STOP");
    assert_eq!(m.false_idle_commands, 1, "OKAY at frame 320");
    assert_eq!(m.false_idle_stops, 0, "the false command is OKAY");
    assert!((m.false_non_stop_per_min().unwrap() - 60.0 / 14.0).abs() < 1e-12);
    assert_eq!(m.command_precision(), Some(0.6));
    assert!(
        (m.idle_s - 14.0).abs() < 1e-12,
        "600 - 180 gesture frames at 30 fps"
    );
    assert!((m.false_commands_per_min().unwrap() - 60.0 / 14.0).abs() < 1e-12);
    let median = m.median_latency_s().unwrap();
    assert!(
        (median - (20.0 / 30.0 + 70.0 / 30.0) / 2.0).abs() < 1e-12,
        "{median}"
    );
    assert_eq!(m.label_changes, 8);
    assert!((m.flicker_per_min().unwrap() - 24.0).abs() < 1e-12);
    assert_eq!(m.steps, 600);
    assert_eq!(m.none_steps, 600 - 55 - 20 - 1 - 15);
    // Inside the 180 gesture frames only ASCEND 75..120 and LEFT 210..230 say something.
    assert_eq!(m.gesture_steps, 180);
    assert_eq!(m.gesture_none_steps, 180 - 45 - 20);
    // Signs ASCEND STOP BUDDY_UP against commands ASCEND ASCEND LEFT OKAY BUDDY_UP: the repeat and OKAY
    // are insertions, LEFT for STOP a substitution; 3 edits on 3 signs.
    assert_eq!(m.sequences.len(), 1);
    assert_eq!(
        (
            m.sequences[0].truth,
            m.sequences[0].fired,
            m.sequences[0].distance
        ),
        (3, 5, 3)
    );
    assert_eq!(m.levenshtein_accuracy(), Some(0.0));
}

#[test]
fn levenshtein_accuracy_charges_a_miss_and_ignores_timing() {
    // Commands for ASCEND (on time) and BUDDY_UP (late), STOP missed: 1 edit on 3 signs.
    let steps: Vec<Step> = (0..600)
        .map(|f| Step {
            frame: f,
            gesture: match f {
                80 => Gesture::Ascend,
                480 => Gesture::BuddyUp,
                _ => Gesture::None,
            },
            fired: f == 80 || f == 480,
        })
        .collect();
    let strict = streams::score_steps(&recording(), &steps, &StreamOptions { late_s: 0.0 });
    let m = streams::score_steps(&recording(), &steps, &StreamOptions::default());
    let want = 1.0 - 1.0 / 3.0;
    assert!((m.levenshtein_accuracy().unwrap() - want).abs() < 1e-12);
    // The late BUDDY_UP is a false idle command without the allowance, but the same sequence.
    assert_eq!(strict.false_idle_commands, 1);
    assert_eq!(strict.levenshtein_accuracy(), m.levenshtein_accuracy());
}

#[test]
fn no_late_allowance_turns_the_late_command_false() {
    let m = streams::score_steps(&recording(), &steps(), &StreamOptions { late_s: 0.0 });
    assert_eq!(m.detected, 1);
    assert_eq!(m.false_idle_commands, 2);
}

#[test]
fn silent_engine_detects_nothing_and_commands_nothing() {
    let steps: Vec<Step> = (0..600)
        .map(|f| Step {
            frame: f,
            gesture: Gesture::None,
            fired: false,
        })
        .collect();
    let m = streams::score_steps(&recording(), &steps, &StreamOptions::default());
    assert_eq!((m.events, m.detected, m.commands), (3, 0, 0));
    assert_eq!(m.command_precision(), None);
    assert_eq!(m.median_latency_s(), None);
    assert_eq!(m.false_commands_per_min(), Some(0.0));
    assert_eq!(m.none_share(), Some(1.0));
    assert_eq!(m.flicker_per_min(), Some(0.0));
    assert_eq!(m.levenshtein_accuracy(), Some(0.0), "every sign missed");
}

#[test]
fn merging_pools_counts_and_latencies() {
    let one = streams::score_steps(&recording(), &steps(), &StreamOptions::default());
    let mut total = StreamMetrics::default();
    total.merge(&one);
    total.merge(&one);
    assert_eq!(total.recordings, 2);
    assert_eq!(total.events, 6);
    assert_eq!(total.latencies_s.len(), 4);
    assert_eq!(total.command_precision(), one.command_precision());
    assert_eq!(total.sequences.len(), 2);
    assert_eq!(total.levenshtein_accuracy(), one.levenshtein_accuracy());
    assert!((total.false_commands_per_min().unwrap() - one.false_commands_per_min().unwrap()).abs() < 1e-12);
}

#[test]
fn false_stops_are_counted_apart_from_the_commands_that_may_move_the_vehicle() {
    // Idle STOPs at frames 300 and 340 and an idle OKAY at 320 (none inside an event window); a STOP
    // that fires on the STOP segment (frame 210) is a correct command, not a false one.
    let steps: Vec<Step> = (0..600)
        .map(|f| {
            let gesture = match f {
                210 | 300 | 340 => Gesture::Stop,
                320 => Gesture::Okay,
                _ => Gesture::None,
            };
            Step {
                frame: f,
                gesture,
                fired: gesture != Gesture::None,
            }
        })
        .collect();
    let m = streams::score_steps(&recording(), &steps, &StreamOptions { late_s: 1.0 });
    assert_eq!((m.correct_commands, m.false_idle_commands), (1, 3));
    assert_eq!(m.false_idle_stops, 2);
    assert!((m.false_commands_per_min().unwrap() - 3.0 * 60.0 / 14.0).abs() < 1e-12);
    assert!((m.false_non_stop_per_min().unwrap() - 60.0 / 14.0).abs() < 1e-12);
    let mut pooled = m.clone();
    pooled.merge(&m);
    assert_eq!((pooled.false_idle_commands, pooled.false_idle_stops), (6, 4));
}
