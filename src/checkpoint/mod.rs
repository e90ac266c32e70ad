//! Checkpoints of a run: the simulation's [`State`] plus where the run stood
//! ([`RunPosition`]: output cadence, recorder accumulators, the series rows
//! written so far), in a versioned, checksummed container (layout and failure
//! cases in schemas/checkpoint.md). All of the codec lives here, behind
//! [`FORMAT_VERSION`], so it can change; [`store`] keeps a case's directory
//! of checkpoints.
//!
//! Layout: preamble (magic, format version, header length), a bincode
//! header, one zstd section per particle array (raw little-endian, bytes
//! shuffled so that byte k of every value sits together), and a trailer
//! (CRC-32 of everything before it, total length, end magic).
//!
//! Invariant: `decode(encode(s)) == s` bit for bit, and resuming from a
//! checkpoint continues exactly as the uninterrupted run (the per-step
//! scratch, neighbour lists included, is rebuilt and changes no bits).

pub mod policy;
pub mod store;

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::sim::particles::{Kind, Particles};
use crate::sim::State;

const MAGIC: &[u8; 8] = b"MPSDFCKP";
const END_MAGIC: &[u8; 8] = b"MPSDFEND";
/// Version of the container; a reader refuses any other major version.
pub const FORMAT_VERSION: u16 = 6;
/// Preamble flag: the checkpoint holds a 1D model state (section `oned`)
/// instead of particles. Particle checkpoints keep flags = 0 and are
/// byte-for-byte what they were before the 1D model existed.
pub const FLAG_ONE_D: u16 = 1;

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("checkpoint {}: {cause}", path.display())]
    Io { path: PathBuf, cause: std::io::Error },
    #[error("checkpoint {}: not a checkpoint (bad magic)", path.display())]
    BadMagic { path: PathBuf },
    #[error(
        "checkpoint {}: format version {found}, this program reads {supported}: it was written by another \
         mpsdf; resume it with that one, or start over with --fresh",
        path.display()
    )]
    UnsupportedVersion { path: PathBuf, found: u16, supported: u16 },
    #[error("checkpoint {}: truncated ({len} bytes)", path.display())]
    Truncated { path: PathBuf, len: usize },
    #[error("checkpoint {}: checksum mismatch{}", path.display(), section.as_ref().map(|s| format!(" in section {s}")).unwrap_or_default())]
    ChecksumMismatch { path: PathBuf, section: Option<String> },
    #[error("checkpoint {}: cannot decode: {message}", path.display())]
    Decode { path: PathBuf, message: String },
}

/// One compressed array.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Section {
    name: String,
    /// Bytes per element (1 or 8).
    width: u8,
    raw_len: u64,
    stored_len: u64,
    crc32: u32,
}

/// The small metadata of a checkpoint (bincode).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub case_id: String,
    pub step: u64,
    /// Simulated time (s).
    pub time: f64,
    /// Largest fluid acceleration of the last step (m/s²).
    pub accel_max: f64,
    pub next_id: u64,
    pub particles: u64,
    /// The erosion clock: (strip ⌊x/l0⌋, accumulated depth in m), ascending strips.
    pub erosion: Vec<(i64, f64)>,
    /// What has left through the outflow so far.
    pub outflow: crate::sim::stages::Carried,
    /// What has entered through the inflow so far, and its accumulator.
    pub inflow: crate::sim::stages::inflow::InflowState,
    /// Sediment stopped into and eroded from the bed so far.
    pub exchange: crate::sim::stages::bed::Exchange,
    pub program_version: String,
    pub git_commit: String,
    pub run: RunPosition,
    sections: Vec<Section>,
}

/// Where a run stood when the checkpoint was written, besides the particles.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunPosition {
    /// Canonical resolved parameters (JSON) the run was started with; a
    /// resume with other parameters is refused and this says which differ.
    pub params: String,
    /// Simulated time of the next output sample (s).
    pub next_output: f64,
    /// Rows in `/series` at this point (the `series` section holds them).
    pub samples: u64,
    /// Values per row.
    pub columns: u32,
    /// Steps per stability limit since the last sample.
    pub limit_counts: Vec<u64>,
    /// Δt (s), limit code and sound speed (m/s) of the last step, if any.
    pub last_step: Option<[f64; 3]>,
    /// What the observers have accumulated (gauges, budget).
    pub accumulators: Accumulators,
    /// Wall-clock seconds spent on the run before this point, all attempts.
    pub wall_seconds: f64,
    /// The run had ended (completed or diverged) when this was written.
    pub finished: bool,
    /// How it ended: "completed", or the divergence message.
    pub end: String,
}

/// What the run's observers carry from one step to the next: without it a
/// resumed run would write other numbers. Missing parts (a scene without
/// that gauge) are empty.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Accumulators {
    /// The profile gauge (`/profiles/steady`), if the scene has one.
    pub profile: Option<ProfileSums>,
    /// One per window gauge, in scene order.
    pub windows: Vec<WindowSums>,
    /// One per deposit gauge, in scene order.
    pub deposits: Vec<DepositSums>,
    /// The sediment budget's initial inventory (m² per unit width; NaN
    /// before the first sample); None for a scene without a budget.
    pub budget_initial: Option<f64>,
}

/// The profile gauge's sums per height bin of `bin` l0 above the bed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProfileSums {
    /// Samples added.
    pub samples: u64,
    /// Per bin, over the samples: Σ c (1), Σ u_x (m/s), particle count.
    pub bins: Vec<[f64; 3]>,
}

/// A window gauge since the last sample.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowSums {
    /// ∫ dt of the discharge sum (m³/s · s: Σ A u_x, or Σ q over 1D cells),
    /// of the sediment discharge sum (same units), of the sediment sum
    /// Σ A c (m²·s) and of the size Σ A (m²·s; Σ h for 1D cells), and ∫ dt (s).
    pub sums: [f64; 5],
    /// First sample time with q > 0 (s); NaN until then.
    pub arrival: f64,
}

impl Default for WindowSums {
    fn default() -> Self {
        WindowSums { sums: [0.0; 5], arrival: f64::NAN }
    }
}

/// A deposit gauge: when the flow reached its section, and the profiles taken.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DepositSums {
    /// Arrival time at `arrival_x` (s); NaN until then.
    pub arrival: f64,
    pub taken: Vec<TakenProfile>,
}

impl Default for DepositSums {
    fn default() -> Self {
        DepositSums { arrival: f64::NAN, taken: Vec::new() }
    }
}

/// One deposit profile taken.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TakenProfile {
    /// Index into the gauge's `times`.
    pub index: u64,
    /// Simulated time it was taken (s).
    pub time: f64,
    /// Deposit surface Z per X bin (m; NaN where no deposit).
    pub z: Vec<f64>,
}

/// A decoded checkpoint.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    pub header: Header,
    /// The particle state (empty, with the header's time and step, for a 1D checkpoint).
    pub state: State,
    /// The 1D model's state, for a checkpoint with [`FLAG_ONE_D`].
    pub oned: Option<crate::oned::State>,
    /// The series rows written so far, row-major (`samples × columns`).
    pub series: Vec<f64>,
}

fn shuffle(bytes: &[u8], width: usize) -> Vec<u8> {
    let n = bytes.len() / width;
    let mut out = vec![0u8; bytes.len()];
    for (i, chunk) in bytes.chunks_exact(width).enumerate() {
        for (k, b) in chunk.iter().enumerate() {
            out[k * n + i] = *b;
        }
    }
    out
}

fn unshuffle(bytes: &[u8], width: usize) -> Vec<u8> {
    let n = bytes.len() / width;
    let mut out = vec![0u8; bytes.len()];
    for i in 0..n {
        for k in 0..width {
            out[i * width + k] = bytes[k * n + i];
        }
    }
    out
}

fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn u64_bytes(v: &[u64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Encodes a run's state into checkpoint bytes (zstd `level`, 1–19).
pub fn encode(state: &State, run: &RunPosition, series: &[f64], case_id: &str, level: i32) -> Vec<u8> {
    encode_as(state, run, series, case_id, level, (crate::VERSION, crate::GIT_COMMIT))
}

/// Re-encodes a decoded checkpoint unchanged, keeping the program version and
/// commit it names (for tools and tests that rewrite checkpoints).
pub fn reencode(c: &Checkpoint, level: i32) -> Vec<u8> {
    let h = &c.header;
    let provenance = (h.program_version.as_str(), h.git_commit.as_str());
    match &c.oned {
        Some(o) => encode_oned_as(o, &h.run, &c.series, &h.case_id, level, provenance),
        None => encode_as(&c.state, &h.run, &c.series, &h.case_id, level, provenance),
    }
}

/// Encodes a 1D model's state (flags = [`FLAG_ONE_D`]): the header as for
/// particles with no particles, then the sections `oned` (the state as one
/// f64 array, `oned::State::to_flat`) and `series`.
pub fn encode_oned(
    state: &crate::oned::State,
    run: &RunPosition,
    series: &[f64],
    case_id: &str,
    level: i32,
) -> Vec<u8> {
    encode_oned_as(state, run, series, case_id, level, (crate::VERSION, crate::GIT_COMMIT))
}

fn encode_oned_as(
    state: &crate::oned::State,
    run: &RunPosition,
    series: &[f64],
    case_id: &str,
    level: i32,
    provenance: (&str, &str),
) -> Vec<u8> {
    let empty = empty_state(state.time, state.step);
    let arrays: Vec<(&str, u8, Vec<u8>)> =
        vec![("oned", 8, f64_bytes(&state.to_flat())), ("series", 8, f64_bytes(series))];
    container(&empty, arrays, FLAG_ONE_D, run, case_id, level, provenance)
}

/// A particle state with no particles at `time` and `step` (what a 1D
/// checkpoint decodes to besides its own state).
fn empty_state(time: f64, step: u64) -> State {
    State {
        particles: Particles::default(),
        time,
        step,
        accel_max: 0.0,
        erosion: Default::default(),
        outflow: Default::default(),
        inflow: Default::default(),
        exchange: Default::default(),
    }
}

fn encode_as(
    state: &State,
    run: &RunPosition,
    series: &[f64],
    case_id: &str,
    level: i32,
    (version, commit): (&str, &str),
) -> Vec<u8> {
    let p = &state.particles;
    let arrays: Vec<(&str, u8, Vec<u8>)> = vec![
        ("kind", 1, p.kind.iter().map(|k| k.code()).collect()),
        ("x", 8, f64_bytes(&p.x)),
        ("y", 8, f64_bytes(&p.y)),
        ("vx", 8, f64_bytes(&p.vx)),
        ("vy", 8, f64_bytes(&p.vy)),
        ("c", 8, f64_bytes(&p.c)),
        ("id", 8, u64_bytes(&p.id)),
        ("series", 8, f64_bytes(series)),
    ];
    container(state, arrays, 0, run, case_id, level, (version, commit))
}

/// Compresses `arrays` into sections and frames them with the header of `state`.
fn container(
    state: &State,
    arrays: Vec<(&str, u8, Vec<u8>)>,
    flags: u16,
    run: &RunPosition,
    case_id: &str,
    level: i32,
    (version, commit): (&str, &str),
) -> Vec<u8> {
    let p = &state.particles;
    let mut sections = Vec::new();
    let mut payload = Vec::new();
    for (name, width, raw) in &arrays {
        // zstd into a Vec cannot fail short of memory exhaustion.
        let stored = zstd::bulk::compress(&shuffle(raw, *width as usize), level.clamp(1, 19))
            .unwrap_or_else(|e| panic!("zstd: {e}"));
        sections.push(Section {
            name: name.to_string(),
            width: *width,
            raw_len: raw.len() as u64,
            stored_len: stored.len() as u64,
            crc32: crc32fast::hash(&stored),
        });
        payload.extend_from_slice(&stored);
    }
    let header = Header {
        case_id: case_id.to_string(),
        step: state.step,
        time: state.time,
        accel_max: state.accel_max,
        next_id: p.next_id,
        particles: p.len() as u64,
        erosion: state.erosion.iter().map(|(&k, &d)| (k, d)).collect(),
        outflow: state.outflow,
        inflow: state.inflow,
        exchange: state.exchange,
        program_version: version.into(),
        git_commit: commit.into(),
        run: run.clone(),
        sections,
    };
    let header_bytes =
        bincode::serde::encode_to_vec(&header, bincode::config::standard()).unwrap_or_else(|e| panic!("bincode: {e}"));
    let mut out = Vec::with_capacity(payload.len() + header_bytes.len() + 40);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&flags.to_le_bytes());
    out.extend_from_slice(&(header_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(&header_bytes);
    out.extend_from_slice(&payload);
    let crc = crc32fast::hash(&out);
    let total = out.len() as u64 + 20;
    out.extend_from_slice(&crc.to_le_bytes());
    out.extend_from_slice(&total.to_le_bytes());
    out.extend_from_slice(END_MAGIC);
    out
}

/// Decodes and validates checkpoint bytes (`path` names them in errors).
pub fn decode(bytes: &[u8], path: &Path) -> Result<Checkpoint, CheckpointError> {
    let path_buf = || path.to_path_buf();
    let len = bytes.len();
    if len < 8 || &bytes[..8] != MAGIC {
        return Err(if len < 8 {
            CheckpointError::Truncated { path: path_buf(), len }
        } else {
            CheckpointError::BadMagic { path: path_buf() }
        });
    }
    if len < 16 + 20 {
        return Err(CheckpointError::Truncated { path: path_buf(), len });
    }
    let version = u16::from_le_bytes([bytes[8], bytes[9]]);
    if version != FORMAT_VERSION {
        return Err(CheckpointError::UnsupportedVersion {
            path: path_buf(),
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    let trailer = &bytes[len - 20..];
    let total = u64::from_le_bytes(trailer[4..12].try_into().unwrap_or([0; 8]));
    if &trailer[12..] != END_MAGIC || total != len as u64 {
        return Err(CheckpointError::Truncated { path: path_buf(), len });
    }
    let crc = u32::from_le_bytes(trailer[..4].try_into().unwrap_or([0; 4]));
    if crc32fast::hash(&bytes[..len - 20]) != crc {
        return Err(CheckpointError::ChecksumMismatch { path: path_buf(), section: None });
    }
    let flags = u16::from_le_bytes([bytes[10], bytes[11]]);
    let header_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap_or([0; 4])) as usize;
    let decode_err = |message: String| CheckpointError::Decode { path: path_buf(), message };
    let header_bytes = bytes.get(16..16 + header_len).ok_or_else(|| decode_err("header runs past the end".into()))?;
    let (header, _): (Header, usize) = bincode::serde::decode_from_slice(header_bytes, bincode::config::standard())
        .map_err(|e| decode_err(e.to_string()))?;
    let mut offset = 16 + header_len;
    let n = header.particles as usize;
    let mut raw = std::collections::HashMap::new();
    for s in &header.sections {
        let stored = bytes
            .get(offset..offset + s.stored_len as usize)
            .ok_or_else(|| decode_err(format!("section {} runs past the end", s.name)))?;
        if crc32fast::hash(stored) != s.crc32 {
            return Err(CheckpointError::ChecksumMismatch { path: path_buf(), section: Some(s.name.clone()) });
        }
        let shuffled = zstd::bulk::decompress(stored, s.raw_len as usize)
            .map_err(|e| decode_err(format!("section {}: {e}", s.name)))?;
        let expected = match s.name.as_str() {
            "series" => header.run.samples * header.run.columns as u64 * 8,
            // Self-describing: its first value is the cell count, checked by from_flat.
            "oned" => s.raw_len,
            _ => n as u64 * s.width as u64,
        };
        if shuffled.len() as u64 != s.raw_len || s.raw_len != expected {
            return Err(decode_err(format!("section {} has {} bytes for {n} particles", s.name, shuffled.len())));
        }
        raw.insert(s.name.as_str(), unshuffle(&shuffled, s.width as usize));
        offset += s.stored_len as usize;
    }
    let get = |name: &str| raw.get(name).ok_or_else(|| decode_err(format!("section {name} is missing")));
    let f64s = |name: &str| -> Result<Vec<f64>, CheckpointError> {
        Ok(get(name)?.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect())
    };
    if flags & FLAG_ONE_D != 0 {
        let oned = crate::oned::State::from_flat(&f64s("oned")?)
            .ok_or_else(|| decode_err("section oned does not hold a 1D state".into()))?;
        let state = empty_state(header.time, header.step);
        let series = f64s("series")?;
        return Ok(Checkpoint { header, state, oned: Some(oned), series });
    }
    let kind = get("kind")?
        .iter()
        .map(|&k| match k {
            0 => Ok(Kind::Fluid),
            1 => Ok(Kind::Wall),
            2 => Ok(Kind::Dummy),
            3 => Ok(Kind::Static),
            other => Err(decode_err(format!("unknown particle kind {other}"))),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let particles = Particles {
        kind,
        x: f64s("x")?,
        y: f64s("y")?,
        vx: f64s("vx")?,
        vy: f64s("vy")?,
        p: vec![0.0; n],
        n: vec![0.0; n],
        c: f64s("c")?,
        id: get("id")?.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect(),
        next_id: header.next_id,
    };
    let erosion = header.erosion.iter().copied().collect();
    let state = State {
        particles,
        time: header.time,
        step: header.step,
        accel_max: header.accel_max,
        erosion,
        outflow: header.outflow,
        inflow: header.inflow,
        exchange: header.exchange,
    };
    let series = f64s("series")?;
    Ok(Checkpoint { header, state, oned: None, series })
}

/// Writes checkpoint bytes crash-safely as `dir/ckpt-<step:012>.zck`: a
/// temporary file in the same directory, fsync, rename, fsync of the
/// directory, so a crash leaves either no new file or a complete one.
pub fn write_bytes(dir: &Path, step: u64, bytes: &[u8]) -> Result<PathBuf, CheckpointError> {
    let path = dir.join(file_name(step));
    let tmp = dir.join(format!("ckpt-{step:012}.tmp"));
    let io = |cause| CheckpointError::Io { path: path.clone(), cause };
    let written = File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    if let Err(cause) = written.and_then(|()| fs::rename(&tmp, &path)) {
        // A full disk: leave no partial file behind, only the checkpoints before it.
        let _ = fs::remove_file(&tmp);
        return Err(io(cause));
    }
    File::open(dir).and_then(|d| d.sync_all()).map_err(io)?;
    Ok(path)
}

/// The file name of the checkpoint at `step`.
pub fn file_name(step: u64) -> String {
    format!("ckpt-{step:012}.zck")
}

/// Reads and validates one checkpoint file.
pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let bytes = fs::read(path).map_err(|cause| CheckpointError::Io { path: path.to_path_buf(), cause })?;
    decode(&bytes, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Case;
    use crate::sim::neighbors::SearchMethod;

    const DAM_BREAK: &str = include_str!("../../campaigns/dam-break.toml");

    fn case() -> Case {
        Case::from_text(DAM_BREAK, "dam-break.toml", &[("scene.spacing".into(), "0.0073".into())]).unwrap()
    }

    fn bits(s: &State) -> Vec<u64> {
        let p = &s.particles;
        let mut v: Vec<u64> =
            [&p.x, &p.y, &p.vx, &p.vy, &p.c].iter().flat_map(|a| a.iter().map(|x| x.to_bits())).collect();
        v.extend(&p.id);
        v.extend([s.time.to_bits(), s.step, s.accel_max.to_bits(), p.next_id]);
        v.extend(p.kind.iter().map(|&k| k.code() as u64));
        v.extend(s.erosion.iter().flat_map(|(&k, &d)| [k as u64, d.to_bits()]));
        let o = &s.outflow;
        v.extend([
            o.particles,
            o.volume.to_bits(),
            o.sediment.to_bits(),
            o.mass.to_bits(),
            o.momentum[0].to_bits(),
            o.momentum[1].to_bits(),
        ]);
        let f = &s.inflow;
        let t = &f.totals;
        v.extend([
            f.accumulator.to_bits(),
            f.first_buffer_id,
            t.particles,
            t.volume.to_bits(),
            t.sediment.to_bits(),
            t.mass.to_bits(),
        ]);
        v.extend([
            t.momentum[0].to_bits(),
            t.momentum[1].to_bits(),
            s.exchange.deposited.to_bits(),
            s.exchange.eroded.to_bits(),
        ]);
        v
    }

    #[test]
    fn round_trip_is_bit_exact() {
        let mut sim = case().simulation(SearchMethod::Cells);
        for _ in 0..50 {
            sim.step().unwrap();
        }
        let run = RunPosition {
            params: "{}".into(),
            samples: 2,
            columns: 3,
            limit_counts: vec![4, 0, 1],
            last_step: Some([1e-4, 0.0, 2.5]),
            ..Default::default()
        };
        let series = [1.0, 2.0, f64::NAN, -0.0, 5.0, 6.0];
        let bytes = encode(sim.state(), &run, &series, "abc123", 3);
        let c = decode(&bytes, Path::new("mem")).unwrap();
        assert_eq!(c.header.case_id, "abc123");
        assert_eq!(c.header.step, 50);
        assert_eq!(c.header.run, run);
        assert_eq!(
            c.series.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            series.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(bits(&c.state), bits(sim.state()));
        assert_eq!(c.state.particles.kind, sim.state().particles.kind);
    }

    #[test]
    fn resume_from_a_checkpoint_matches_the_uninterrupted_run() {
        let c = case();
        let mut straight = c.simulation(SearchMethod::Cells);
        for _ in 0..400 {
            straight.step().unwrap();
        }
        let dir = tempfile::tempdir().unwrap();
        let mut first = c.simulation(SearchMethod::Cells);
        for _ in 0..157 {
            first.step().unwrap();
        }
        let bytes = encode(first.state(), &RunPosition::default(), &[], "case", 1);
        let path = write_bytes(dir.path(), first.state().step, &bytes).unwrap();
        drop(first);
        let state = read(&path).unwrap().state;
        let mut resumed = c.simulation(SearchMethod::Brute);
        resumed.set_state(state);
        resumed.params.search = SearchMethod::Cells;
        for _ in 157..400 {
            resumed.step().unwrap();
        }
        assert_eq!(bits(resumed.state()), bits(straight.state()));
    }

    /// Deposition and erosion carry state between steps (the erosion clock
    /// per strip, and particle kinds): clear water eroding the 18° bed,
    /// checkpointed mid-way while clocks are partly filled, resumes bit for bit.
    #[test]
    fn resume_during_erosion_matches_the_uninterrupted_run() {
        let text = include_str!("../../campaigns/uniform-flow-erodible-18.toml");
        let c = Case::from_text(
            text,
            "uniform-flow-erodible-18.toml",
            &[("scene.fluid.1.concentration".into(), "0.01".into())],
        )
        .unwrap();
        let (split, total) = (700, 1400);
        let mut straight = c.simulation(SearchMethod::Cells);
        for _ in 0..total {
            straight.step().unwrap();
        }
        assert!(straight.state().particles.count(Kind::Static) < 400, "the bed eroded");
        let mut first = c.simulation(SearchMethod::Cells);
        for _ in 0..split {
            first.step().unwrap();
        }
        assert!(first.state().erosion.values().any(|&d| d > 0.0), "clocks are running at the checkpoint");
        let bytes = encode(first.state(), &RunPosition::default(), &[], "case", 3);
        let state = decode(&bytes, Path::new("mem")).unwrap().state;
        assert!(bits(&state) == bits(first.state()), "the decoded state differs");
        let mut resumed = c.simulation(SearchMethod::Cells);
        resumed.set_state(state);
        for _ in split..total {
            resumed.step().unwrap();
        }
        assert_eq!(bits(resumed.state()), bits(straight.state()));
    }

    #[test]
    fn damaged_files_are_rejected_with_the_reason() {
        let sim = case().simulation(SearchMethod::Cells);
        let bytes = encode(sim.state(), &RunPosition::default(), &[], "x", 3);
        let p = Path::new("f");
        assert!(matches!(decode(&bytes[..bytes.len() - 7], p), Err(CheckpointError::Truncated { .. })));
        assert!(matches!(decode(&bytes[..3], p), Err(CheckpointError::Truncated { .. })));
        let mut flipped = bytes.clone();
        flipped[bytes.len() / 2] ^= 0x40;
        assert!(matches!(decode(&flipped, p), Err(CheckpointError::ChecksumMismatch { .. })));
        let mut other = bytes.clone();
        other[8] = 9;
        assert!(matches!(decode(&other, p), Err(CheckpointError::UnsupportedVersion { found: 9, .. })));
        // Format 5 kept the accumulators as a flat list: refused with what to do.
        other[8] = 5;
        let refusal = decode(&other, p).unwrap_err().to_string();
        assert!(refusal.contains("format version 5, this program reads 6") && refusal.contains("--fresh"), "{refusal}");
        let mut magic = bytes.clone();
        magic[0] = b'X';
        assert!(matches!(decode(&magic, p), Err(CheckpointError::BadMagic { .. })));
    }
}
