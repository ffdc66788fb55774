//! A synthetic set is a pure function of its options: same seed, same frames, whatever the thread count.

use diverlink::Gesture;
use diverlink::keypoints::Layout;
use diverlink::synth::{self, Degrade, SynthOptions};

fn opts(seed: u64, degrade: Degrade) -> SynthOptions {
    SynthOptions {
        seed,
        clips_per_class: 4,
        divers: 4,
        degrade,
        streams: 2,
        stream_secs: (10.0, 14.0),
        ..Default::default()
    }
}

#[test]
fn same_seed_same_set_other_seed_other_set() {
    let a = synth::synth_clips(&opts(3, Degrade::Tank));
    let b = synth::synth_clips(&opts(3, Degrade::Tank));
    assert_eq!(a, b);
    let c = synth::synth_clips(&opts(4, Degrade::Tank));
    assert_eq!(a.len(), c.len());
    assert!(a.iter().zip(&c).all(|(x, y)| x.holistic != y.holistic));
    assert_eq!(
        synth::recordings(&opts(3, Degrade::Tank), Layout::Hands),
        synth::recordings(&opts(3, Degrade::Tank), Layout::Hands)
    );
}

#[test]
fn thread_count_does_not_change_the_data() {
    let o = opts(9, Degrade::Murky);
    let single = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let one = single.install(|| (synth::synth_clips(&o), synth::recordings(&o, Layout::Holistic)));
    let many = (synth::synth_clips(&o), synth::recordings(&o, Layout::Holistic));
    assert_eq!(one, many);
}

#[test]
fn a_clip_does_not_depend_on_the_size_of_the_set() {
    let small = opts(5, Degrade::Tank);
    let big = SynthOptions {
        clips_per_class: 9,
        ..small.clone()
    };
    assert_eq!(
        synth::clip(&small, Gesture::You, 3),
        synth::clip(&big, Gesture::You, 3)
    );
    assert_eq!(
        synth::clip_frames(&small, Gesture::You, 3, Layout::Hands),
        synth::clip(&big, Gesture::You, 3).frames_as_loaded(Layout::Hands)
    );
}

#[test]
fn degradation_changes_detections_not_movements() {
    let clean = synth::clip(&opts(2, Degrade::Clean), Gesture::FollowMe, 1);
    let murky = synth::clip(&opts(2, Degrade::Murky), Gesture::FollowMe, 1);
    assert_eq!(clean.onset, murky.onset);
    assert_eq!(clean.diver, murky.diver);
    assert_ne!(clean.holistic, murky.holistic);
}
