//! Writing the authors' layout: float64 `.npy` files (one vector per frame, or one (T, F) array), and
//! the CSV files beside them. For the synthetic generator, extraction and tests.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use npyz::WriterBuilder;

use super::{Recording, Segment};
use crate::keypoints::Frame;

fn with_path(path: &Path, e: io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// Write `values` (C order) as a little-endian float64 array of `shape`, as `numpy.save` does.
pub fn write_values_npy(path: &Path, shape: &[usize], values: &[f64]) -> io::Result<()> {
    let n: usize = shape.iter().product();
    if n != values.len() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "{}: shape {shape:?} needs {n} values, got {}",
                path.display(),
                values.len()
            ),
        ));
    }
    let shape64: Vec<u64> = shape.iter().map(|d| *d as u64).collect();
    let write = || -> io::Result<()> {
        let file = BufWriter::new(File::create(path)?);
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&shape64)
            .writer(file)
            .begin_nd()?;
        w.extend(values.iter().copied())?;
        w.finish()
    };
    write().map_err(|e| with_path(path, e))
}

/// Write one frame as the authors do: a float64 vector of 225 or 126 values, missing parts as zeros.
pub fn write_frame_npy(path: &Path, frame: &Frame) -> io::Result<()> {
    let v: Vec<f64> = frame.values().iter().map(|x| *x as f64).collect();
    write_values_npy(path, &[v.len()], &v)
}

/// Alias of [`write_frame_npy`].
pub fn write_frame(path: &Path, frame: &Frame) -> io::Result<()> {
    write_frame_npy(path, frame)
}

/// Write frames as one (T, F) float64 array (a `<seq>.npy` clip or a recording).
pub fn write_array_npy(path: &Path, frames: &[Frame]) -> io::Result<()> {
    let Some(first) = frames.first() else {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{}: no frames to write", path.display()),
        ));
    };
    let f = first.layout().len();
    if frames.iter().any(|fr| fr.layout() != first.layout()) {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "{}: frames of different layouts cannot share one array",
                path.display()
            ),
        ));
    }
    let v: Vec<f64> = frames
        .iter()
        .flat_map(|fr| fr.values().iter().map(|x| *x as f64))
        .collect();
    write_values_npy(path, &[frames.len(), f], &v)
}

/// Write a clip in the per-frame layout: `dir/0.npy`, `dir/1.npy`, ... (creating `dir`).
pub fn write_clip_frames(dir: &Path, frames: &[Frame]) -> io::Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| with_path(dir, e))?;
    for (i, f) in frames.iter().enumerate() {
        write_frame_npy(&dir.join(format!("{i}.npy")), f)?;
    }
    Ok(())
}

/// Write ground-truth segments as `start_frame,end_frame,label`.
pub fn write_segments_csv(path: &Path, segments: &[Segment]) -> io::Result<()> {
    let write = || -> io::Result<()> {
        let mut w = BufWriter::new(File::create(path)?);
        writeln!(w, "start_frame,end_frame,label")?;
        for s in segments {
            writeln!(w, "{},{},{}", s.start, s.end, s.label.name())?;
        }
        w.flush()
    };
    write().map_err(|e| with_path(path, e))
}

/// Write a recording as `dir/<name>.npy` and `dir/<name>.csv` (creating `dir`).
pub fn write_recording(dir: &Path, rec: &Recording) -> io::Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| with_path(dir, e))?;
    write_array_npy(&dir.join(format!("{}.npy", rec.name)), &rec.frames)?;
    write_segments_csv(&dir.join(format!("{}.csv", rec.name)), &rec.segments)
}

/// Write `manifest.csv` rows (`clip,group`).
pub fn write_manifest(path: &Path, rows: &[(String, String)]) -> io::Result<()> {
    let write = || -> io::Result<()> {
        let mut w = csv::Writer::from_path(path).map_err(io::Error::other)?;
        w.write_record(["clip", "group"]).map_err(io::Error::other)?;
        for (clip, group) in rows {
            w.write_record([clip, group]).map_err(io::Error::other)?;
        }
        w.flush()
    };
    write().map_err(|e| with_path(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keypoints::{Layout, Part};
    use crate::sdg11::npy::read_npy;

    #[test]
    fn frame_round_trip_through_npy() {
        let dir = tempfile::tempdir().unwrap();
        let mut f = Frame::empty(Layout::Holistic);
        f.set_part(Part::Pose, &[0.25; 99]);
        let p = dir.path().join("0.npy");
        write_frame_npy(&p, &f).unwrap();
        let a = read_npy(&p, "0.npy").unwrap();
        assert_eq!(a.shape, [225]);
        assert_eq!(Frame::from_values(&a.data).unwrap(), f);
        let q = dir.path().join("c.npy");
        write_array_npy(&q, &[f.clone(), f.clone(), f]).unwrap();
        assert_eq!(read_npy(&q, "c.npy").unwrap().shape, [3, 225]);
        assert!(write_values_npy(&q, &[2, 2], &[1.0]).is_err());
    }
}
