//! A case's checkpoint directory: write with pruning to the newest K, list,
//! and pick the newest checkpoint that validates (falling back past damaged
//! ones, which are reported, never trusted by name alone).

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::{file_name, read, write_bytes, Checkpoint, CheckpointError};

/// One checkpoint file on disk.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    pub step: u64,
    pub path: PathBuf,
    pub bytes: u64,
}

/// What a write cost.
#[derive(Clone, Debug, PartialEq)]
pub struct Written {
    pub path: PathBuf,
    pub bytes: u64,
    /// Encode + write + fsync (s).
    pub seconds: f64,
}

/// The checkpoint directory of one case.
#[derive(Clone, Debug)]
pub struct Store {
    dir: PathBuf,
}

impl Store {
    /// A view of `dir` for reading (listing, `show`): touches nothing, so it
    /// is safe while a run writes there.
    pub fn at(dir: &Path) -> Store {
        Store { dir: dir.to_path_buf() }
    }

    /// Opens (creating) `dir` for the run that owns it, and removes temporary
    /// files a crash left behind. Only the owner may call this: a temporary
    /// file may be a checkpoint being written.
    pub fn open(dir: &Path) -> Result<Store, CheckpointError> {
        fs::create_dir_all(dir).map_err(|cause| CheckpointError::Io { path: dir.to_path_buf(), cause })?;
        if let Ok(entries) = fs::read_dir(dir) {
            for e in entries.flatten() {
                let name = e.file_name();
                let name = name.to_string_lossy();
                if name.starts_with("ckpt-") && name.ends_with(".tmp") {
                    let _ = fs::remove_file(e.path());
                }
            }
        }
        Ok(Store { dir: dir.to_path_buf() })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Checkpoint files, oldest first (by the step in the name).
    pub fn list(&self) -> Vec<Entry> {
        let mut out: Vec<Entry> = fs::read_dir(&self.dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                let step = name.strip_prefix("ckpt-")?.strip_suffix(".zck")?.parse().ok()?;
                let bytes = e.metadata().map(|m| m.len()).unwrap_or(0);
                Some(Entry { step, path: e.path(), bytes })
            })
            .collect();
        out.sort_by_key(|e| e.step);
        out
    }

    /// Writes `bytes` as the checkpoint of `step`, then keeps only the newest
    /// `keep` (at least 1) checkpoints.
    pub fn write(&self, step: u64, bytes: &[u8], keep: usize, started: Instant) -> Result<Written, CheckpointError> {
        let path = write_bytes(&self.dir, step, bytes)?;
        let seconds = started.elapsed().as_secs_f64();
        let entries = self.list();
        let excess = entries.len().saturating_sub(keep.max(1));
        for e in entries.iter().take(excess) {
            if e.path != path {
                let _ = fs::remove_file(&e.path);
            }
        }
        Ok(Written { path, bytes: bytes.len() as u64, seconds })
    }

    /// The newest checkpoint that validates, and the damaged ones skipped on
    /// the way (newest first).
    pub fn latest_valid(&self) -> (Option<(PathBuf, Checkpoint)>, Vec<CheckpointError>) {
        let mut skipped = Vec::new();
        for e in self.list().into_iter().rev() {
            match read(&e.path) {
                Ok(c) if c.header.step == e.step => return (Some((e.path, c)), skipped),
                Ok(c) => skipped.push(CheckpointError::Decode {
                    path: e.path.clone(),
                    message: format!("named step {} but holds step {}", e.step, c.header.step),
                }),
                Err(err) => skipped.push(err),
            }
        }
        (None, skipped)
    }

    /// Removes every checkpoint (a fresh start).
    pub fn clear(&self) -> Result<(), CheckpointError> {
        for e in self.list() {
            fs::remove_file(&e.path).map_err(|cause| CheckpointError::Io { path: e.path.clone(), cause })?;
        }
        Ok(())
    }

    /// Path a checkpoint of `step` would have.
    pub fn path_of(&self, step: u64) -> PathBuf {
        self.dir.join(file_name(step))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{encode, RunPosition};
    use super::*;
    use crate::scene::Case;
    use crate::sim::neighbors::SearchMethod;

    #[test]
    fn keeps_the_newest_and_falls_back_past_damaged_files() {
        let text = include_str!("../../campaigns/dam-break.toml");
        let case = Case::from_text(text, "dam-break.toml", &[("scene.spacing".into(), "0.0146".into())]).unwrap();
        let mut sim = case.simulation(SearchMethod::Cells);
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        fs::write(dir.path().join("ckpt-000000000099.tmp"), b"half").unwrap();
        // A reader's view never touches a checkpoint being written (`mpsdf show`
        // once deleted a worker's temporary file mid-write this way).
        assert!(Store::at(store.dir()).list().is_empty());
        assert!(dir.path().join("ckpt-000000000099.tmp").exists(), "readers leave temporaries alone");
        let store = Store::open(store.dir()).unwrap();
        assert!(!dir.path().join("ckpt-000000000099.tmp").exists(), "the owner removes stale temporaries");
        for _ in 0..4 {
            sim.step().unwrap();
            let bytes = encode(sim.state(), &RunPosition::default(), &[], "id", 1);
            store.write(sim.state().step, &bytes, 3, Instant::now()).unwrap();
        }
        let steps: Vec<u64> = store.list().iter().map(|e| e.step).collect();
        assert_eq!(steps, vec![2, 3, 4]);

        // Truncate the newest, flip a byte in the next: the oldest is used.
        let newest = store.path_of(4);
        let len = fs::metadata(&newest).unwrap().len();
        fs::OpenOptions::new().write(true).open(&newest).unwrap().set_len(len / 2).unwrap();
        let middle = store.path_of(3);
        let mut bytes = fs::read(&middle).unwrap();
        let k = bytes.len() / 3;
        bytes[k] ^= 1;
        fs::write(&middle, bytes).unwrap();
        let (found, skipped) = store.latest_valid();
        let (path, c) = found.unwrap();
        assert_eq!(path, store.path_of(2));
        assert_eq!(c.header.step, 2);
        assert!(matches!(skipped[0], CheckpointError::Truncated { .. }), "{:?}", skipped[0]);
        assert!(matches!(skipped[1], CheckpointError::ChecksumMismatch { .. }), "{:?}", skipped[1]);
        store.clear().unwrap();
        assert!(store.latest_valid().0.is_none());
    }
}
