//! The fixed train / validation / test split of episodes. An episode is `length` steps cut from
//! one chronic at row `start` (the paper's 864 steps = 3 days at 5 minutes). Episodes are cut at
//! starts 0, length, 2·length, … while they fit, numbered chronic by chronic in grid2op's sorted
//! folder order, and assigned by their global number k: k mod 6 = 5 → test, k mod 6 = 4 →
//! validation, otherwise train. The rule depends only on the folder list and the length, so every
//! tool (training, evaluation, the daemon's replays) derives the same split; test episodes are never
//! used in training. The row counts come from the dataset's chronics manifest
//! ([`chronics_manifest`]) for the chronics whose files it still describes, otherwise from the
//! tables themselves: the same counts either way.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::chronics;
use super::chronics_manifest::{self, Manifest, TableEntry, file_name};
use crate::grid::GridError;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Validation,
    Test,
}

impl Split {
    pub fn parse(s: &str) -> Option<Split> {
        match s {
            "train" => Some(Split::Train),
            "validation" | "val" => Some(Split::Validation),
            "test" => Some(Split::Test),
            _ => None,
        }
    }

    fn of(k: usize) -> Split {
        match k % 6 {
            5 => Split::Test,
            4 => Split::Validation,
            _ => Split::Train,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Episode {
    /// Global episode number.
    pub id: usize,
    /// Index into the dataset's sorted chronics and its folder name.
    pub chronic: usize,
    pub chronic_name: String,
    pub start: usize,
    pub length: usize,
    pub split: Split,
}

/// What [`episodes`] does with a chronic that cannot give episodes (a required table missing, a
/// table that cannot be read or decompressed, no data rows, tables of different lengths).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BadChronics {
    /// Refuse the dataset, naming the chronic and why: the split never changes silently.
    #[default]
    Fail,
    /// Leave such chronics out (the caller lists them): the episodes after them are numbered
    /// without them, so the split differs from the whole dataset's.
    Skip,
}

#[derive(Debug, thiserror::Error)]
pub enum SplitError {
    #[error("no scenario folders: the dataset's chronics/ folder is missing or empty")]
    NoChronics,
    #[error(
        "chronic {name}: {reason}; repair or remove that folder, or skip bad chronics explicitly \
         (--skip-bad-chronics) knowing that the split then changes"
    )]
    BadChronic { name: String, reason: String },
}

/// A chronic that [`BadChronics::Skip`] left out, and why.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct SkippedChronic {
    /// Index into the dataset's sorted chronics and its folder name.
    pub chronic: usize,
    pub name: String,
    pub reason: String,
}

/// The episodes of a split and the chronics left out of it.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct EpisodeList {
    pub episodes: Vec<Episode>,
    pub skipped: Vec<SkippedChronic>,
    /// Where the row counts came from.
    pub manifest: ManifestUse,
}

/// How [`episodes`] used the dataset's chronics manifest ([`chronics_manifest`]).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ManifestUse {
    /// The manifest file, where the dataset has one.
    pub path: Option<PathBuf>,
    /// Why the whole manifest was not used (unreadable, another format).
    pub refused: Option<String>,
    /// Chronics whose row counts came from the manifest.
    pub verified: usize,
    /// Chronics counted from their tables although the manifest was used, and why (each
    /// reason names the chronic and what differs).
    pub counted: Vec<String>,
}

/// The rows of a chronic, counted in its tables without parsing the values: every required table
/// present, every table present readable with the same number of rows (a forecast table: a whole
/// multiple of them, one row per horizon), at least two (one step).
/// A bad value is reported when the chronic is loaded, naming the row.
/// Each table's count comes from `manifest` when it lists this chronic with exactly these files,
/// each of the listed size and hash (the same bytes: the same counts); otherwise from the file.
/// The second value says why the manifest was not used for this chronic.
fn rows(
    dir: &Path,
    name: &str,
    manifest: Option<&Manifest>,
) -> (Result<usize, String>, Option<String>) {
    let tables = chronics::table_files(dir);
    let found: Vec<&Path> = tables.iter().filter_map(|(_, _, p)| p.as_deref()).collect();
    let (mut listed, why) = match manifest.map(|m| m.verified_rows(name, &found)) {
        Some(Ok(counts)) => (Some(counts.into_iter()), None),
        Some(Err(why)) => (None, Some(why)),
        None => (None, None),
    };
    let mut count_of = |table: &Path| match listed.as_mut() {
        Some(counts) => counts
            .next()
            .ok_or_else(|| format!("{}: not in the manifest", table.display())),
        None => chronics::count_rows(table).map_err(|e| e.to_string()),
    };
    (count_rows_checked(dir, &tables, &mut count_of), why)
}

/// [`rows`] with each table's count from `count_of`.
fn count_rows_checked(
    dir: &Path,
    tables: &[(&str, bool, Option<PathBuf>)],
    count_of: &mut dyn FnMut(&Path) -> Result<usize, String>,
) -> Result<usize, String> {
    let mut n: Option<(usize, &str)> = None;
    for (stem, required, table) in tables {
        let Some(table) = table else {
            if *required {
                return Err(format!(
                    "{}: missing {stem}.csv or {stem}.csv.bz2",
                    dir.display()
                ));
            }
            continue;
        };
        let count = count_of(table)?;
        match n {
            None => n = Some((count, stem)),
            // A forecast table may hold several rows per chronic row (grid2op's `h_forecast`,
            // l2rpn_idf_2023: 12); `Scenario::load_with_horizons` checks the dataset's count.
            Some((first, _))
                if stem.ends_with("_forecasted") && first > 0 && count % first == 0 => {}
            Some((first, first_stem)) if first != count => {
                return Err(format!(
                    "{} has {count} rows, {first_stem} has {first}",
                    table.display()
                ));
            }
            Some(_) => {}
        }
    }
    let (count, stem) = n.unwrap_or((0, "load_p"));
    if count < 2 {
        return Err(format!(
            "{}: {stem} has {count} data rows (a header only?); a chronic needs at least 2",
            dir.display()
        ));
    }
    Ok(count)
}

/// The manifest of the dataset folder holding these chronics, and how it was found.
fn manifest_of(chronic_dirs: &[PathBuf]) -> (Option<Manifest>, ManifestUse) {
    let Some(dataset) = chronics_manifest::dataset_of(chronic_dirs) else {
        return (None, ManifestUse::default());
    };
    let path = dataset.join(chronics_manifest::FILE);
    match Manifest::read(dataset) {
        Ok(None) => (None, ManifestUse::default()),
        Ok(Some(m)) => (
            Some(m),
            ManifestUse {
                path: Some(path),
                ..Default::default()
            },
        ),
        Err(why) => (
            None,
            ManifestUse {
                path: Some(path),
                refused: Some(why),
                ..Default::default()
            },
        ),
    }
}

/// The manifest of these chronic folders as they are now: every chronic whose tables can all be
/// read and counted, with each table file's size, rows and hash; a chronic that cannot is left
/// out (the split counts it, and refuses or skips it as without a manifest) and returned with
/// why. `progress(done)` is called after each chronic.
pub fn manifest(
    chronic_dirs: &[PathBuf],
    progress: &mut dyn FnMut(usize),
) -> (Manifest, Vec<(PathBuf, String)>) {
    let mut m = Manifest::default();
    let mut left_out = Vec::new();
    for (done, dir) in chronic_dirs.iter().enumerate() {
        let entry: Result<chronics_manifest::ChronicEntry, GridError> = chronics::table_files(dir)
            .into_iter()
            .filter_map(|(_, _, p)| p)
            .map(|p| TableEntry::read(&p).map(|e| (file_name(&p), e)))
            .collect();
        match entry {
            Ok(entry) => {
                m.chronics.insert(file_name(dir), entry);
            }
            Err(e) => left_out.push((dir.clone(), e.to_string())),
        }
        progress(done + 1);
    }
    (m, left_out)
}

/// All episodes of `length` steps in these chronic folders (sorted as grid2op sorts them). No
/// folder at all is an error; a bad chronic is one too unless `bad` says to skip it.
pub fn episodes(
    chronic_dirs: &[PathBuf],
    length: usize,
    bad: BadChronics,
) -> Result<EpisodeList, SplitError> {
    if chronic_dirs.is_empty() {
        return Err(SplitError::NoChronics);
    }
    let mut out = EpisodeList::default();
    if length == 0 {
        return Ok(out);
    }
    let (manifest, used) = manifest_of(chronic_dirs);
    out.manifest = used;
    for (c, dir) in chronic_dirs.iter().enumerate() {
        let name = file_name(dir);
        let (n, unverified) = rows(dir, &name, manifest.as_ref());
        match unverified {
            Some(why) => out.manifest.counted.push(why),
            None if manifest.is_some() => out.manifest.verified += 1,
            None => {}
        }
        let n = match n {
            Ok(n) => n,
            Err(reason) if bad == BadChronics::Skip => {
                out.skipped.push(SkippedChronic {
                    chronic: c,
                    name,
                    reason,
                });
                continue;
            }
            Err(reason) => return Err(SplitError::BadChronic { name, reason }),
        };
        let steps = n.saturating_sub(1);
        let mut start = 0;
        while start + length <= steps {
            let id = out.episodes.len();
            out.episodes.push(Episode {
                id,
                chronic: c,
                chronic_name: name.clone(),
                start,
                length,
                split: Split::of(id),
            });
            start += length;
        }
    }
    warn_about_manifest(&out.manifest);
    Ok(out)
}

/// One warning where a manifest was there and some counts still had to be read from the tables.
fn warn_about_manifest(used: &ManifestUse) {
    let Some(path) = &used.path else {
        return;
    };
    let fix = "`gridsentry scenarios --dataset DIR --write-manifest` rewrites it";
    if let Some(why) = &used.refused {
        tracing::warn!("chronics manifest not used ({why}): every table was counted; {fix}");
    } else if let Some(first) = used.counted.first() {
        tracing::warn!(
            "chronics manifest {}: {} of {} chronics differ from it (first: {first}); their \
             tables were counted; {fix}",
            path.display(),
            used.counted.len(),
            used.counted.len() + used.verified
        );
    }
}
