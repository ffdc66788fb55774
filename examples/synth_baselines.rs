//! How hard is the synthetic set? Two simple baselines per degradation level, per class:
//!
//! - frame: a per-frame softmax (linear) classifier trained with a few epochs of mini-batch gradient
//!   descent, then a majority vote over the clip's frames (also its per-frame accuracy);
//! - stats: a clip-level softmax classifier on temporal statistics (per-feature mean, std and range over
//!   the frames where the part was detected, plus detection shares).
//!
//! Features are body-centred frames (pose relative to the shoulders in shoulder widths, hands relative to
//! their wrists in palm lengths, missing parts zero) plus presence flags, standardised on the training
//! split only. Two splits: the paper's stratified 80/20 (seed 42) and a
//! diver-grouped one (divers 4, 8, 12 held out: no diver in both train and test).
//!
//! ```text
//! cargo run --release --example synth_baselines -- [--clips-per-class N] [--seed N] [--layout holistic|hands]
//! ```

use std::time::Instant;

use diverlink::keypoints::{Frame, Layout, Part};
use diverlink::synth::{self, Degrade, SynthOptions};
use diverlink::{Gesture, Kind};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

const K: usize = 11;
/// Frames after the onset by which a sign has taken shape (the transition lasts about 0.4 s).
const FORMED: usize = 12;

struct Data {
    x: Vec<Vec<f32>>,
    y: Vec<usize>,
}

/// A frame in body-centred coordinates: the pose relative to the shoulder midpoint in shoulder widths,
/// each hand relative to its wrist in palm lengths plus its wrist relative to the shoulders (Hands
/// layout: the raw wrist position), missing parts zero; then the presence flags.
fn centred(f: &Frame) -> Frame {
    let layout = f.layout();
    let mut out = Frame::empty(layout);
    let shoulders = f.part(Part::Pose).map(|p| {
        let (l, r) = (&p[33..36], &p[36..39]);
        let mid = [(l[0] + r[0]) / 2.0, (l[1] + r[1]) / 2.0, (l[2] + r[2]) / 2.0];
        let width = ((l[0] - r[0]).powi(2) + (l[1] - r[1]).powi(2)).sqrt().max(1e-3);
        (mid, width)
    });
    if let (Some(p), Some((mid, w))) = (f.part(Part::Pose), shoulders) {
        let v: Vec<f32> = p
            .chunks_exact(3)
            .flat_map(|q| [(q[0] - mid[0]) / w, (q[1] - mid[1]) / w, q[2] / w])
            .collect();
        out.set_part(Part::Pose, &v);
    }
    for part in [Part::LeftHand, Part::RightHand] {
        let Some(h) = f.part(part) else { continue };
        let (wx, wy) = (h[0], h[1]);
        let palm = ((h[27] - wx).powi(2) + (h[28] - wy).powi(2)).sqrt().max(1e-3);
        let mut v: Vec<f32> = h
            .chunks_exact(3)
            .flat_map(|q| [(q[0] - wx) / palm, (q[1] - wy) / palm, q[2] / palm])
            .collect();
        // The wrist slot carries where the hand is: relative to the shoulders when the pose is known.
        (v[0], v[1]) = match shoulders {
            Some((mid, w)) => ((wx - mid[0]) / w, (wy - mid[1]) / w),
            None => (wx, wy),
        };
        if v.iter().all(|x| *x == 0.0) {
            v[2] = 1e-6;
        }
        out.set_part(part, &v);
    }
    out
}

fn frame_features(f: &Frame) -> Vec<f32> {
    let mut v = f.values().to_vec();
    for p in f.layout().parts() {
        v.push(f.is_present(*p) as u8 as f32);
    }
    v
}

/// Per-feature mean / std / range over detected frames, then detection shares.
fn clip_features(frames: &[Frame]) -> Vec<f32> {
    let layout = frames[0].layout();
    let mut out = Vec::new();
    for &part in layout.parts() {
        let r = layout.range(part).expect("own part");
        let present: Vec<&[f32]> = frames
            .iter()
            .filter(|f| f.is_present(part))
            .map(|f| &f.values()[r.clone()])
            .collect();
        for j in 0..r.len() {
            if present.is_empty() {
                out.extend([0.0, 0.0, 0.0]);
                continue;
            }
            let n = present.len() as f32;
            let mean = present.iter().map(|v| v[j]).sum::<f32>() / n;
            let var = present.iter().map(|v| (v[j] - mean).powi(2)).sum::<f32>() / n;
            let (lo, hi) = present
                .iter()
                .fold((f32::MAX, f32::MIN), |(lo, hi), v| (lo.min(v[j]), hi.max(v[j])));
            out.extend([mean, var.sqrt(), hi - lo]);
        }
        out.push(present.len() as f32 / frames.len() as f32);
    }
    out
}

struct Standardiser {
    mean: Vec<f32>,
    std: Vec<f32>,
}

impl Standardiser {
    fn fit(x: &[Vec<f32>]) -> Standardiser {
        let d = x[0].len();
        let n = x.len() as f32;
        let mut mean = vec![0.0; d];
        let mut var = vec![0.0; d];
        for v in x {
            for j in 0..d {
                mean[j] += v[j] / n;
            }
        }
        for v in x {
            for j in 0..d {
                var[j] += (v[j] - mean[j]).powi(2) / n;
            }
        }
        Standardiser {
            mean,
            std: var.iter().map(|v: &f32| v.sqrt().max(1e-4)).collect(),
        }
    }
    fn apply(&self, x: &mut [Vec<f32>]) {
        for v in x {
            for ((x, m), s) in v.iter_mut().zip(&self.mean).zip(&self.std) {
                *x = (*x - m) / s;
            }
        }
    }
}

/// Multinomial logistic regression.
struct Softmax {
    w: Vec<f32>, // d x K
    b: [f32; K],
    d: usize,
}

impl Softmax {
    fn new(d: usize) -> Softmax {
        Softmax {
            w: vec![0.0; d * K],
            b: [0.0; K],
            d,
        }
    }
    fn logits(&self, x: &[f32]) -> [f32; K] {
        let mut z = self.b;
        for (j, xj) in x.iter().enumerate() {
            if *xj != 0.0 {
                let row = &self.w[j * K..(j + 1) * K];
                for k in 0..K {
                    z[k] += xj * row[k];
                }
            }
        }
        z
    }
    fn predict(&self, x: &[f32]) -> usize {
        argmax(&self.logits(x))
    }
    /// Mini-batch gradient descent with momentum and L2.
    fn fit(&mut self, data: &Data, epochs: usize, batch: usize, lr: f32, l2: f32, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut order: Vec<usize> = (0..data.x.len()).collect();
        let mut vel_w = vec![0.0f32; self.w.len()];
        let mut vel_b = [0.0f32; K];
        for _ in 0..epochs {
            order.shuffle(&mut rng);
            for chunk in order.chunks(batch) {
                let (gw, gb) = chunk
                    .par_iter()
                    .fold(
                        || (vec![0.0f32; self.d * K], [0.0f32; K]),
                        |(mut gw, mut gb), &i| {
                            let x = &data.x[i];
                            let p = softmax(&self.logits(x));
                            let mut e = p;
                            e[data.y[i]] -= 1.0;
                            for (j, xj) in x.iter().enumerate() {
                                if *xj != 0.0 {
                                    for k in 0..K {
                                        gw[j * K + k] += xj * e[k];
                                    }
                                }
                            }
                            for k in 0..K {
                                gb[k] += e[k];
                            }
                            (gw, gb)
                        },
                    )
                    .reduce(
                        || (vec![0.0f32; self.d * K], [0.0f32; K]),
                        |(mut a, mut ab), (b, bb)| {
                            a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                            ab.iter_mut().zip(bb).for_each(|(x, y)| *x += y);
                            (a, ab)
                        },
                    );
                let n = chunk.len() as f32;
                for (idx, g) in gw.iter().enumerate() {
                    vel_w[idx] = 0.9 * vel_w[idx] + g / n + l2 * self.w[idx];
                    self.w[idx] -= lr * vel_w[idx];
                }
                for k in 0..K {
                    vel_b[k] = 0.9 * vel_b[k] + gb[k] / n;
                    self.b[k] -= lr * vel_b[k];
                }
            }
        }
    }
}

fn softmax(z: &[f32; K]) -> [f32; K] {
    let m = z.iter().cloned().fold(f32::MIN, f32::max);
    let mut e = z.map(|v| (v - m).exp());
    let s: f32 = e.iter().sum();
    e.iter_mut().for_each(|v| *v /= s);
    e
}

fn argmax(z: &[f32]) -> usize {
    z.iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i)
}

struct Scores {
    /// Per class: (correct, total) for frames, frames once the sign is formed, frame-vote clips, stats clips.
    frame: [(usize, usize); K],
    formed: [(usize, usize); K],
    vote: [(usize, usize); K],
    stats: [(usize, usize); K],
}

fn evaluate(
    clips: &[synth::SynthClip],
    layout: Layout,
    train: &[usize],
    test: &[usize],
    seed: u64,
) -> Scores {
    let frames: Vec<Vec<Frame>> = clips
        .iter()
        .map(|c| c.frames_as_loaded(layout).iter().map(centred).collect())
        .collect();
    let label = |i: usize| clips[i].gesture.index();

    // Per-frame softmax + vote.
    let mut tr = Data {
        x: Vec::new(),
        y: Vec::new(),
    };
    for &i in train {
        for f in &frames[i] {
            tr.x.push(frame_features(f));
            tr.y.push(label(i));
        }
    }
    let norm = Standardiser::fit(&tr.x);
    norm.apply(&mut tr.x);
    let mut model = Softmax::new(tr.x[0].len());
    model.fit(&tr, 8, 256, 0.05, 1e-4, seed);
    let mut s = Scores {
        frame: [(0, 0); K],
        formed: [(0, 0); K],
        vote: [(0, 0); K],
        stats: [(0, 0); K],
    };
    for &i in test {
        let mut x: Vec<Vec<f32>> = frames[i].iter().map(frame_features).collect();
        norm.apply(&mut x);
        let mut votes = [0usize; K];
        for (t, v) in x.iter().enumerate() {
            let p = model.predict(v);
            votes[p] += 1;
            s.frame[label(i)].1 += 1;
            s.frame[label(i)].0 += (p == label(i)) as usize;
            if t >= clips[i].onset + FORMED {
                s.formed[label(i)].1 += 1;
                s.formed[label(i)].0 += (p == label(i)) as usize;
            }
        }
        let v = votes
            .iter()
            .enumerate()
            .max_by_key(|(k, n)| (**n, usize::MAX - k))
            .map_or(0, |(k, _)| k);
        s.vote[label(i)].1 += 1;
        s.vote[label(i)].0 += (v == label(i)) as usize;
    }

    // Clip-level softmax on temporal statistics.
    let mut tr = Data {
        x: train.iter().map(|&i| clip_features(&frames[i])).collect(),
        y: train.iter().map(|&i| label(i)).collect(),
    };
    let norm = Standardiser::fit(&tr.x);
    norm.apply(&mut tr.x);
    let mut model = Softmax::new(tr.x[0].len());
    model.fit(&tr, 150, 32, 0.02, 1e-3, seed);
    for &i in test {
        let mut x = vec![clip_features(&frames[i])];
        norm.apply(&mut x);
        let p = model.predict(&x[0]);
        s.stats[label(i)].1 += 1;
        s.stats[label(i)].0 += (p == label(i)) as usize;
    }
    s
}

fn stratified(clips: &[synth::SynthClip], seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut train, mut test) = (Vec::new(), Vec::new());
    for g in Gesture::SDG11 {
        let mut idx: Vec<usize> = (0..clips.len()).filter(|&i| clips[i].gesture == g).collect();
        idx.shuffle(&mut rng);
        let n_test = (idx.len() as f64 * 0.2).round() as usize;
        test.extend_from_slice(&idx[..n_test]);
        train.extend_from_slice(&idx[n_test..]);
    }
    (train, test)
}

fn grouped(clips: &[synth::SynthClip]) -> (Vec<usize>, Vec<usize>) {
    (0..clips.len()).partition(|&i| clips[i].diver % 4 != 3)
}

fn pct((c, n): (usize, usize)) -> f64 {
    if n == 0 { 0.0 } else { 100.0 * c as f64 / n as f64 }
}

fn sum(v: &[(usize, usize)], pick: impl Fn(usize) -> bool) -> (usize, usize) {
    v.iter()
        .enumerate()
        .filter(|(k, _)| pick(*k))
        .fold((0, 0), |(a, b), (_, (c, n))| (a + c, b + n))
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mut opts = SynthOptions {
        streams: 0,
        ..SynthOptions::default()
    };
    let mut layout = Layout::Holistic;
    while let Some(a) = args.next() {
        let mut val = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--clips-per-class" => opts.clips_per_class = val().parse().expect("--clips-per-class N"),
            "--seed" => opts.seed = val().parse().expect("--seed N"),
            "--layout" => {
                layout = if val() == "hands" {
                    Layout::Hands
                } else {
                    Layout::Holistic
                }
            }
            other => panic!("unknown argument {other}; see the header of examples/synth_baselines.rs"),
        }
    }
    println!(
        "synthetic set: {} clips/class, {} divers, seed {}, layout {}; baselines trained on the train split only",
        opts.clips_per_class,
        opts.divers,
        opts.seed,
        layout.name()
    );
    for degrade in [Degrade::Clean, Degrade::Tank, Degrade::Murky] {
        let o = SynthOptions {
            degrade,
            ..opts.clone()
        };
        let t = Instant::now();
        let clips = synth::synth_clips(&o);
        let gen_s = t.elapsed().as_secs_f64();
        for (split_name, (train, test)) in [
            ("stratified 80/20", stratified(&clips, 42)),
            ("diver-grouped", grouped(&clips)),
        ] {
            let s = evaluate(&clips, layout, &train, &test, o.seed ^ 7);
            println!(
                "\n## {} / {split_name} (train {}, test {} clips; generated in {gen_s:.1} s)",
                degrade.name(),
                train.len(),
                test.len()
            );
            println!(
                "| class | kind | frame acc | frame acc, sign formed | frame+vote clip acc | stats clip acc |"
            );
            println!("|---|---|---:|---:|---:|---:|");
            for g in Gesture::SDG11 {
                let k = g.index();
                println!(
                    "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
                    g.name(),
                    g.default_kind(),
                    pct(s.frame[k]),
                    pct(s.formed[k]),
                    pct(s.vote[k]),
                    pct(s.stats[k])
                );
            }
            for (name, pick) in [
                (
                    "static",
                    Box::new(|k: usize| Gesture::ALL[k].default_kind() == Kind::Static)
                        as Box<dyn Fn(usize) -> bool>,
                ),
                (
                    "dynamic",
                    Box::new(|k: usize| Gesture::ALL[k].default_kind() == Kind::Dynamic),
                ),
                ("all", Box::new(|_| true)),
            ] {
                println!(
                    "| **{name}** | | {:.1} | {:.1} | {:.1} | {:.1} |",
                    pct(sum(&s.frame, &pick)),
                    pct(sum(&s.formed, &pick)),
                    pct(sum(&s.vote, &pick)),
                    pct(sum(&s.stats, &pick))
                );
            }
        }
    }
}
