//! The chronics manifest (`chronics_manifest.json` beside a dataset's `chronics/` folder): per
//! chronic, per table file, its size in bytes, its row count and a hash over both. The episode
//! split ([`super::split`]) needs every chronic's row count; counting decompresses every
//! `.csv.bz2` table, minutes for a folder of generated weeks. The split takes a chronic's counts
//! from the manifest only when that chronic's table files are exactly the ones listed, each of the
//! listed size and hash: the same bytes give the same counts, so the split is the one counting
//! gives. Any other chronic is counted. `gridsentry scenarios --generate` writes the manifest,
//! `gridsentry scenarios --write-manifest` writes one for any dataset folder.
//!
//! The hash is FNV-1a 64 ([`crate::hash`]) over the file's bytes followed by the row count as 8
//! little-endian bytes, so an entry whose count was edited no longer matches either. It guards
//! against stale and edited manifests, not against one forged on purpose.

use std::collections::BTreeMap;
use std::io::Read as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::chronics;
use crate::grid::GridError;

/// The manifest's file name, in the dataset folder (beside `chronics/`).
pub const FILE: &str = "chronics_manifest.json";

/// The `format` a manifest of this layout carries; any other is not trusted.
const FORMAT: &str = "gridsentry chronics manifest 1";

/// One table file of a chronic.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TableEntry {
    /// The file's size in bytes (as stored: compressed for `.csv.bz2`).
    pub bytes: u64,
    /// Data rows ([`chronics::count_rows`]).
    pub rows: usize,
    /// FNV-1a 64 over the file's bytes and then `rows` (8 bytes, little-endian), 16 hex digits.
    pub hash: String,
}

impl TableEntry {
    /// The entry of a table file's stored bytes `raw` holding `rows` data rows.
    pub fn of(raw: &[u8], rows: usize) -> TableEntry {
        let mut h = crate::hash::Fnv1a::default();
        h.bytes(raw);
        TableEntry {
            bytes: raw.len() as u64,
            rows,
            hash: hash_hex(h, rows),
        }
    }

    /// Read, hash and count the table file `path`.
    pub fn read(path: &Path) -> Result<TableEntry, GridError> {
        let raw = std::fs::read(path).map_err(|error| GridError::Io {
            path: path.display().to_string(),
            error,
        })?;
        let mut h = crate::hash::Fnv1a::default();
        h.bytes(&raw);
        let bytes = raw.len() as u64;
        let rows = chronics::count_rows_in(path, &chronics::decompress(path, raw)?)?;
        Ok(TableEntry {
            bytes,
            rows,
            hash: hash_hex(h, rows),
        })
    }

    /// Whether the file at `path` is the one this entry describes: its size first (a `stat`),
    /// then its hash, read in blocks. Err names what differs.
    fn check(&self, path: &Path) -> Result<(), String> {
        let shown = path.display();
        let file = std::fs::File::open(path).map_err(|e| format!("{shown}: {e}"))?;
        let size = file.metadata().map_err(|e| format!("{shown}: {e}"))?.len();
        if size != self.bytes {
            return Err(format!(
                "{shown} has {size} bytes, the manifest {}",
                self.bytes
            ));
        }
        let mut h = crate::hash::Fnv1a::default();
        let mut reader = std::io::BufReader::with_capacity(1 << 16, file);
        let mut block = [0u8; 1 << 16];
        loop {
            match reader.read(&mut block) {
                Ok(0) => break,
                Ok(n) => h.bytes(&block[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(format!("{shown}: {e}")),
            }
        }
        let hash = hash_hex(h, self.rows);
        if hash != self.hash {
            return Err(format!(
                "{shown}: hash {hash} with {} rows, the manifest {}",
                self.rows, self.hash
            ));
        }
        Ok(())
    }
}

fn hash_hex(mut h: crate::hash::Fnv1a, rows: usize) -> String {
    h.bytes(&(rows as u64).to_le_bytes());
    format!("{:016x}", h.finish())
}

/// A chronic's table files by file name (`load_p.csv.bz2`).
pub type ChronicEntry = BTreeMap<String, TableEntry>;

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    /// Chronics by folder name.
    pub chronics: BTreeMap<String, ChronicEntry>,
}

impl Default for Manifest {
    fn default() -> Self {
        Manifest {
            format: FORMAT.into(),
            chronics: BTreeMap::new(),
        }
    }
}

/// The dataset folder of these chronic folders: the parent of the `chronics/` folder they all
/// share (None when they do not share one).
pub fn dataset_of(chronic_dirs: &[PathBuf]) -> Option<&Path> {
    let parent = chronic_dirs.first()?.parent()?;
    if chronic_dirs.iter().all(|d| d.parent() == Some(parent)) {
        parent.parent()
    } else {
        None
    }
}

impl Manifest {
    /// The manifest of the dataset folder `dataset`: None when it has none; Err when it has one
    /// that cannot be read or is not a manifest of this format.
    pub fn read(dataset: &Path) -> Result<Option<Manifest>, String> {
        let path = dataset.join(FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("{}: {e}", path.display())),
        };
        let m: Manifest =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        if m.format != FORMAT {
            return Err(format!(
                "{}: format {:?}, expected {FORMAT:?}",
                path.display(),
                m.format
            ));
        }
        Ok(Some(m))
    }

    /// Write it as `dataset/chronics_manifest.json` (through a temporary file, so that a reader
    /// sees the old manifest or the new one).
    pub fn write(&self, dataset: &Path) -> Result<PathBuf, GridError> {
        let path = dataset.join(FILE);
        let tmp = dataset.join(format!("{FILE}.tmp"));
        let io = |error| GridError::Io {
            path: path.display().to_string(),
            error,
        };
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| GridError::invalid(path.display(), e.to_string()))?;
        std::fs::write(&tmp, format!("{text}\n")).map_err(io)?;
        std::fs::rename(&tmp, &path).map_err(io)?;
        Ok(path)
    }

    /// The row count of each of `tables` (a chronic's table files, as the split finds them) when
    /// the manifest lists chronic `name` with exactly these files, each of the listed size and
    /// hash; Err says why not.
    pub fn verified_rows(&self, name: &str, tables: &[&Path]) -> Result<Vec<usize>, String> {
        let entry = self
            .chronics
            .get(name)
            .ok_or_else(|| format!("chronic {name} is not in the manifest"))?;
        let found: Vec<String> = tables.iter().map(|p| file_name(p)).collect();
        let mut sorted = found.clone();
        sorted.sort();
        let listed: Vec<&String> = entry.keys().collect();
        if sorted.iter().collect::<Vec<_>>() != listed {
            return Err(format!(
                "chronic {name} has the tables {sorted:?}, the manifest lists {listed:?}"
            ));
        }
        tables
            .iter()
            .zip(&found)
            .map(|(path, f)| {
                let e = entry
                    .get(f)
                    .ok_or_else(|| format!("chronic {name}: {f} is not in the manifest"))?;
                e.check(path).map(|()| e.rows)
            })
            .collect()
    }
}

/// The last component of `path` as the manifest keys chronics and tables by ("" for none).
pub fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default()
}
