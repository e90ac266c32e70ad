//! Particle frames: `frames.h5` beside `results.h5` (schemas/results-hdf5.md),
//! one group `/frames/<k>` (k zero-padded to 6 digits, counting from 0) per
//! frame with the datasets `x`, `y`, `vx`, `vy`, `c`, `kind`, `id` and the
//! attributes `time` and `step`. Written when `solver.snapshot_interval` is
//! set; read by `mpsdf snapshot`.
//!
//! A frame is complete once its `step` attribute exists: the writer creates
//! the datasets first and that attribute last, then flushes. Readers and a
//! resume ignore incomplete frames (a kill in the middle of a frame).
//!
//! On resume the engine keeps only the frames up to the checkpoint's step
//! ([`FrameWriter::keep_until`]); the run then writes the later ones again,
//! so the finished file holds the frames of an uninterrupted run, bit for bit.

use std::path::{Path, PathBuf};

use hdf5::File;

use super::hdf5::{array, write_attr};
use super::{AttrValue, OutputError};
use crate::sim::particles::{Kind, Particles};

/// Name of the frames file in a case directory.
pub const FILE_NAME: &str = "frames.h5";

/// The frames file that belongs to a results file (same directory).
pub fn frames_path(results: &Path) -> PathBuf {
    results.with_file_name(FILE_NAME)
}

/// One particle frame as stored: every particle (dummies included) in the
/// solver's array order at that step; `id` is the stable identity.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Simulated time (s).
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    /// Position (m).
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// Velocity (m/s).
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    /// Sediment volume concentration (1).
    pub c: Vec<f64>,
    pub kind: Vec<Kind>,
    pub id: Vec<u64>,
}

impl Frame {
    /// The frame of a particle state.
    pub fn of(time: f64, step: u64, p: &Particles) -> Frame {
        Frame {
            time,
            step,
            x: p.x.clone(),
            y: p.y.clone(),
            vx: p.vx.clone(),
            vy: p.vy.clone(),
            c: p.c.clone(),
            kind: p.kind.clone(),
            id: p.id.clone(),
        }
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// Opens (or creates) a file to write with the strong close degree: dropping
/// the handle closes the file at once, even if an object handle lingers,
/// so a reader in the same process can open it right after the run.
pub(crate) fn open_for_writing(path: &Path, create: bool) -> hdf5::Result<File> {
    let mut options = File::with_options();
    options.with_fapl(|fapl| fapl.fclose_degree(hdf5::file::FileCloseDegree::Strong));
    if create {
        options.create(path)
    } else {
        options.open_rw(path)
    }
}

fn group_name(k: usize) -> String {
    format!("frames/{k:06}")
}

/// Writes frame `k` into an open file and flushes it.
fn write_frame(file: &File, k: usize, f: &Frame) -> hdf5::Result<()> {
    let root = match file.group("frames") {
        Ok(g) => g,
        Err(_) => file.create_group("frames")?,
    };
    let g = root.create_group(&format!("{k:06}"))?;
    let kind: Vec<u8> = f.kind.iter().map(|k| k.code()).collect();
    array(&g, "x", "m", &f.x)?;
    array(&g, "y", "m", &f.y)?;
    array(&g, "vx", "m/s", &f.vx)?;
    array(&g, "vy", "m/s", &f.vy)?;
    array(&g, "c", "1", &f.c)?;
    array(&g, "kind", "0 fluid (mobile), 1 wall, 2 dummy, 3 static", &kind)?;
    array(&g, "id", "1", &f.id)?;
    write_attr(&g, "time", &AttrValue::Real(f.time))?;
    // Last: marks the frame complete.
    write_attr(&g, "step", &AttrValue::Int(f.step as i64))?;
    file.flush()
}

/// (index, time, step) of every complete frame, by index.
fn catalogue(file: &File) -> hdf5::Result<Vec<(usize, f64, u64)>> {
    let Ok(root) = file.group("frames") else { return Ok(Vec::new()) };
    let mut out = Vec::new();
    for name in root.member_names()? {
        let Ok(k) = name.parse::<usize>() else { continue };
        let Ok(g) = root.group(&name) else { continue };
        let (Ok(time), Ok(step)) = (g.attr("time"), g.attr("step")) else { continue };
        out.push((k, time.read_scalar::<f64>()?, step.read_scalar::<i64>()? as u64));
    }
    out.sort_by_key(|e| e.0);
    Ok(out)
}

fn read_group(file: &File, k: usize) -> hdf5::Result<Frame> {
    let g = file.group(&group_name(k))?;
    let kind: Vec<u8> = g.dataset("kind")?.read_raw::<u8>()?;
    Ok(Frame {
        time: g.attr("time")?.read_scalar::<f64>()?,
        step: g.attr("step")?.read_scalar::<i64>()? as u64,
        x: g.dataset("x")?.read_raw::<f64>()?,
        y: g.dataset("y")?.read_raw::<f64>()?,
        vx: g.dataset("vx")?.read_raw::<f64>()?,
        vy: g.dataset("vy")?.read_raw::<f64>()?,
        c: g.dataset("c")?.read_raw::<f64>()?,
        // Unknown codes (a newer writer) read as dummies: not drawn.
        kind: kind.into_iter().map(|c| Kind::from_code(c).unwrap_or(Kind::Dummy)).collect(),
        id: g.dataset("id")?.read_raw::<u64>()?,
    })
}

/// Times (s) of the complete frames in a frames file, in frame order.
pub fn frame_times(path: &Path) -> Result<Vec<f64>, OutputError> {
    let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
    let file = File::open(path).map_err(err)?;
    Ok(catalogue(&file).map_err(err)?.into_iter().map(|e| e.1).collect())
}

/// Frame `k` (0 = the first, at t = 0 for a fresh run).
pub fn read_frame(path: &Path, k: usize) -> Result<Frame, OutputError> {
    let err = |cause| OutputError::Read { path: path.to_path_buf(), cause };
    let file = File::open(path).map_err(err)?;
    let frames = catalogue(&file).map_err(err)?;
    if !frames.iter().any(|e| e.0 == k) {
        return Err(OutputError::Content {
            path: path.to_path_buf(),
            what: format!("no frame {k} (the file holds {})", frames.len()),
        });
    }
    read_group(&file, k).map_err(err)
}

/// Index of the frame whose time is nearest `t` (the earlier one on a tie);
/// `None` without frames or for a NaN `t`.
pub fn nearest_frame(times: &[f64], t: f64) -> Option<usize> {
    if t.is_nan() {
        return None;
    }
    let mut best: Option<(usize, f64)> = None;
    for (k, &time) in times.iter().enumerate() {
        let d = (time - t).abs();
        if best.is_none_or(|(_, b)| d < b) {
            best = Some((k, d));
        }
    }
    best.map(|b| b.0)
}

/// Writes the frames of one run, appending to the file a resumed run left.
#[derive(Debug)]
pub struct FrameWriter {
    path: PathBuf,
    file: Option<File>,
    count: usize,
}

impl FrameWriter {
    /// A writer for `path`; nothing is opened or created until needed.
    pub fn new(path: &Path) -> Self {
        FrameWriter { path: path.to_path_buf(), file: None, count: 0 }
    }

    fn err(&self) -> impl Fn(hdf5::Error) -> OutputError {
        let path = self.path.clone();
        move |cause| OutputError::Hdf5 { path: path.clone(), cause }
    }

    /// A fresh run: removes any frames file left by an earlier run.
    pub fn discard(&mut self) -> Result<(), OutputError> {
        self.file = None;
        self.count = 0;
        match std::fs::remove_file(&self.path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(OutputError::Io { path: self.path.clone(), cause: e })
            }
            _ => Ok(()),
        }
    }

    /// A resumed run: keeps the complete frames up to `step` (the
    /// checkpoint's) and drops later or incomplete ones, rewriting the file
    /// only when something must go. A file that no longer opens (killed in
    /// the middle of a write) is started over, with a warning.
    pub fn keep_until(&mut self, step: u64) -> Result<(), OutputError> {
        self.file = None;
        self.count = 0;
        if !self.path.exists() {
            return Ok(());
        }
        let path = self.path.clone();
        let read_err = |cause| OutputError::Read { path: path.clone(), cause };
        // Every member of /frames, and the complete frames among them.
        // (members, then (index, time, step) of each complete frame)
        type Listed = (usize, Vec<(usize, f64, u64)>);
        let listed = |f: &File| -> hdf5::Result<Listed> {
            let members = match f.group("frames") {
                Ok(g) => g.member_names()?.len(),
                Err(_) => 0,
            };
            Ok((members, catalogue(f)?))
        };
        let (all, kept) = match File::open(&self.path).and_then(|f| listed(&f)) {
            Ok((n, frames)) => (n, frames.into_iter().filter(|e| e.2 <= step).collect::<Vec<_>>()),
            Err(e) => {
                tracing::warn!(
                    "{}: unreadable ({e}); its frames are lost and it is written anew from this checkpoint on",
                    self.path.display()
                );
                return self.discard();
            }
        };
        let in_place = kept.len() == all && kept.iter().enumerate().all(|(k, e)| e.0 == k);
        if !in_place {
            // Copy the kept frames, renumbered from 0, and swap the files.
            let tmp = self.path.with_extension("h5.tmp");
            {
                let old = File::open(&self.path).map_err(read_err)?;
                let new = open_for_writing(&tmp, true).map_err(self.err())?;
                for (k, e) in kept.iter().enumerate() {
                    let frame = read_group(&old, e.0).map_err(read_err)?;
                    write_frame(&new, k, &frame).map_err(self.err())?;
                }
            }
            std::fs::rename(&tmp, &self.path).map_err(|cause| OutputError::Io { path: self.path.clone(), cause })?;
        }
        self.file = Some(open_for_writing(&self.path, false).map_err(self.err())?);
        self.count = kept.len();
        Ok(())
    }

    /// Appends one frame and flushes the file.
    pub fn write(&mut self, time: f64, step: u64, p: &Particles) -> Result<(), OutputError> {
        if self.file.is_none() {
            self.file = Some(open_for_writing(&self.path, true).map_err(self.err())?);
        }
        let file = self.file.as_ref().expect("opened above");
        write_frame(file, self.count, &Frame::of(time, step, p)).map_err(self.err())?;
        self.count += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn particles(n: usize, shift: f64) -> Particles {
        let kinds = [Kind::Fluid, Kind::Wall, Kind::Dummy, Kind::Static];
        Particles {
            kind: (0..n).map(|i| kinds[i % 4]).collect(),
            x: (0..n).map(|i| i as f64 * 0.1 + shift).collect(),
            y: (0..n).map(|i| -(i as f64) / 3.0).collect(),
            vx: (0..n).map(|i| (i as f64).sin()).collect(),
            vy: vec![f64::MIN_POSITIVE; n],
            p: vec![1.0; n],
            n: vec![2.0; n],
            c: (0..n).map(|i| (i % 7) as f64 * 0.1).collect(),
            id: (0..n as u64).map(|i| i * 3 + 1).collect(),
            next_id: 3 * n as u64 + 1,
        }
    }

    #[test]
    fn frames_round_trip_and_a_resume_drops_the_later_ones() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let mut w = FrameWriter::new(&path);
        w.discard().unwrap();
        for k in 0..4 {
            w.write(k as f64 * 0.25, 10 * k, &particles(9, k as f64)).unwrap();
        }
        drop(w);
        assert_eq!(frame_times(&path).unwrap(), vec![0.0, 0.25, 0.5, 0.75]);
        let f = read_frame(&path, 2).unwrap();
        assert_eq!(f, Frame::of(0.5, 20, &particles(9, 2.0)));
        assert!(read_frame(&path, 4).unwrap_err().to_string().contains("no frame 4"));

        // Resume from a checkpoint at step 25: frame 3 (step 30) goes.
        let mut w = FrameWriter::new(&path);
        w.keep_until(25).unwrap();
        w.write(0.8, 31, &particles(5, 9.0)).unwrap();
        drop(w);
        assert_eq!(frame_times(&path).unwrap(), vec![0.0, 0.25, 0.5, 0.8]);
        assert_eq!(read_frame(&path, 1).unwrap(), Frame::of(0.25, 10, &particles(9, 1.0)));
        assert_eq!(read_frame(&path, 3).unwrap(), Frame::of(0.8, 31, &particles(5, 9.0)));

        // Nothing after the checkpoint: kept in place and appended to.
        let mut w = FrameWriter::new(&path);
        w.keep_until(31).unwrap();
        w.write(1.0, 40, &particles(0, 0.0)).unwrap();
        drop(w);
        assert_eq!(frame_times(&path).unwrap().len(), 5);
        assert!(read_frame(&path, 4).unwrap().is_empty());

        // A fresh run starts over.
        FrameWriter::new(&path).discard().unwrap();
        assert!(!path.exists());
    }

    #[test]
    fn an_incomplete_frame_is_ignored_and_dropped_on_resume() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let mut w = FrameWriter::new(&path);
        w.write(0.0, 0, &particles(4, 0.0)).unwrap();
        drop(w);
        // What a kill between the datasets and the `step` attribute leaves.
        let f = File::open_rw(&path).unwrap();
        let g = f.group("frames").unwrap().create_group("000001").unwrap();
        array(&g, "x", "m", &[1.0]).unwrap();
        drop(f);
        assert_eq!(frame_times(&path).unwrap(), vec![0.0]);
        let mut w = FrameWriter::new(&path);
        w.keep_until(100).unwrap();
        w.write(0.5, 7, &particles(4, 1.0)).unwrap();
        drop(w);
        assert_eq!(frame_times(&path).unwrap(), vec![0.0, 0.5]);
    }

    #[test]
    fn nearest_frame_picks_the_closest_time() {
        let t = [0.0, 0.1, 0.2, 0.3];
        assert_eq!(nearest_frame(&t, -5.0), Some(0));
        assert_eq!(nearest_frame(&t, 0.14), Some(1));
        assert_eq!(nearest_frame(&t, 0.26), Some(3));
        assert_eq!(nearest_frame(&t, 9.0), Some(3));
        assert_eq!(nearest_frame(&[], 0.0), None);
        assert_eq!(nearest_frame(&t, f64::NAN), None);
    }
}
