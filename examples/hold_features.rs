//! What the hold, turn, place and shape measures (`engine::hold`) read on continuous recordings: one CSV
//! row per decision step with the engine's decision, what the diver was doing (the generator's spans) and
//! the measures, for choosing `[gate]` thresholds on validation recordings of the training families. The
//! `sway` and `spread30` columns are a measure tried and not kept (docs/arbiter.md, "Turn and hold
//! rules, measured"): the raised hand's fingertips about the wrist over 30 frames, smoothed and raw.
//!
//! ```text
//! cargo run --release --example hold_features -- --families train/activity=none --seed 31 \
//!     --divers 12 --streams 40 --bundle models/default --out /tmp/val-hold.csv
//! ```

use std::io::Write;
use std::path::PathBuf;

use diverlink::Gesture;
use diverlink::config::Config;
use diverlink::engine::Engine;
use diverlink::engine::hold::{HOLD_FRAMES, HOLD_LANDMARKS, HandPoints, hand_points, median, raised_hand};
use diverlink::recognisers::Bundle;
use diverlink::synth::{self, Families, SynthOptions};
use rayon::prelude::*;

fn main() -> anyhow::Result<()> {
    let mut families = "train/activity=none".to_string();
    let (mut seed, mut divers, mut streams) = (31u64, 12usize, 40usize);
    let mut bundle_dir = PathBuf::from("models/default");
    let mut out = PathBuf::from("hold_features.csv");
    let mut config_path: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut v = || args.next().ok_or_else(|| anyhow::anyhow!("{a} needs a value"));
        match a.as_str() {
            "--families" => families = v()?,
            "--seed" => seed = v()?.parse()?,
            "--divers" => divers = v()?.parse()?,
            "--streams" => streams = v()?.parse()?,
            "--bundle" => bundle_dir = v()?.into(),
            "--config" => config_path = Some(PathBuf::from(v()?)),
            "--out" => out = v()?.into(),
            other => anyhow::bail!("unknown option {other}"),
        }
    }
    let opts = SynthOptions {
        seed,
        divers,
        streams,
        families: Families::parse(&families).map_err(|e| anyhow::anyhow!("{e}"))?,
        ..SynthOptions::default()
    };
    opts.validate()?;
    let bundle = Bundle::load(&bundle_dir)?;
    let config = match &config_path {
        Some(p) => Config::from_file(p)?,
        None => Config::for_bundle_dir(&bundle_dir)?,
    };
    let layout = bundle.layout();
    let ds = synth::divers(&opts);
    let rows: Vec<String> = (0..opts.streams)
        .into_par_iter()
        .map(|i| -> anyhow::Result<Vec<String>> {
            let rec = synth::stream::recording(&opts, &ds, i);
            let frames = rec.frames(layout);
            let mut engine = Engine::new(&bundle, config.clone())?;
            let mut rows = Vec::new();
            let placed: Vec<[Option<HandPoints>; 2]> = frames.iter().map(hand_points).collect();
            for (f, frame) in frames.iter().enumerate() {
                let Some(d) = engine.push(frame, f as f64 / synth::FPS)? else {
                    continue;
                };
                let label = rec
                    .segments
                    .iter()
                    .find(|s| f >= s.start && f < s.end)
                    .map_or(Gesture::None, |s| s.label);
                let span = rec.actions.iter().find(|s| f >= s.start && f < s.end);
                let (kind, name) = span.map_or(("?", "?".to_string()), |s| (s.kind, s.name.clone()));
                let mut row = vec![
                    i.to_string(),
                    f.to_string(),
                    label.to_string(),
                    kind.to_string(),
                    name,
                    d.gesture.to_string(),
                    (d.fired as u8).to_string(),
                    d.held_back.map_or("-".to_string(), |g| g.to_string()),
                    d.sttr.0.to_string(),
                    format!("{:.3}", d.sttr.1),
                    d.mlp.0.to_string(),
                    format!("{:.3}", d.mlp.1),
                    format!("{:.4}", d.motion),
                ];
                row.push(d.hand_motion.map_or("".into(), |m| format!("{m:.4}")));
                row.push(format!("{:.3}", d.turn));
                row.push(d.held_by.unwrap_or("-").to_string());
                let tip = |axis: usize| d.tip.map_or("".into(), |t| format!("{:.3}", t[axis]));
                row.push(tip(0));
                row.push(tip(1));
                row.push(d.index_reach.map_or("".into(), |o| format!("{o:.3}")));
                row.push(d.highest_tip.map_or("".into(), |o| format!("{o:.3}")));
                let (smooth, raw) = sway(&placed[..=f]);
                row.push(smooth.map_or("".into(), |m| format!("{m:.4}")));
                row.push(raw.map_or("".into(), |m| format!("{m:.4}")));
                rows.push(row);
            }
            Ok(rows.into_iter().map(|r| r.join(",")).collect())
        })
        .collect::<anyhow::Result<Vec<Vec<String>>>>()?
        .concat();
    let mut w = std::io::BufWriter::new(std::fs::File::create(&out)?);
    writeln!(
        w,
        "rec,frame,label,kind,action,gesture,fired,held,sttr,sttr_p,mlp,mlp_p,motion,hand,turn,held_by,tip_x,tip_y,index_reach,highest_tip,sway,spread30"
    )?;
    for r in rows {
        writeln!(w, "{r}")?;
    }
    Ok(())
}

/// The raised hand's fingertips about the wrist over the last 30 frames: the spread of their 5-frame
/// moving averages (white detection noise averaged down, a 1-2 Hz wave or rock kept) and the raw spread.
fn sway(placed: &[[Option<HandPoints>; 2]]) -> (Option<f32>, Option<f32>) {
    let recent = &placed[placed.len().saturating_sub(30)..];
    let last = &placed[placed.len().saturating_sub(HOLD_FRAMES)..];
    let Some(h) = raised_hand(|| last.iter()) else {
        return (None, None);
    };
    let pts: Vec<HandPoints> = recent.iter().filter_map(|s| s[h]).collect();
    if pts.len() < 15 {
        return (None, None);
    }
    let spread = |track: &[[f32; 2]]| {
        let mut c = [0.0f32; 2];
        for (a, axis) in c.iter_mut().zip(0..2) {
            let mut v: Vec<f32> = track.iter().map(|p| p[axis]).collect();
            *a = median(&mut v);
        }
        let mut d: Vec<f32> = track.iter().map(|p| (p[0] - c[0]).hypot(p[1] - c[1])).collect();
        median(&mut d)
    };
    let (mut smooth, mut raw) = (0.0, 0.0);
    for l in 1..HOLD_LANDMARKS.len() {
        let rel: Vec<[f32; 2]> = pts
            .iter()
            .map(|p| [p[l][0] - p[0][0], p[l][1] - p[0][1]])
            .collect();
        let avg: Vec<[f32; 2]> = rel
            .windows(5)
            .map(|w| {
                let s = w.iter().fold([0.0f32; 2], |a, p| [a[0] + p[0], a[1] + p[1]]);
                [s[0] / 5.0, s[1] / 5.0]
            })
            .collect();
        smooth += spread(&avg);
        raw += spread(&rel);
    }
    let tips = (HOLD_LANDMARKS.len() - 1) as f32;
    (Some(smooth / tips), Some(raw / tips))
}
