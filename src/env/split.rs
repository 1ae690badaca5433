//! The fixed train / validation / test split of episodes. An episode is `length` steps cut from
//! one chronic at row `start` (the paper's 864 steps = 3 days at 5 minutes). Episodes are cut at
//! starts 0, length, 2·length, … while they fit, numbered chronic by chronic in grid2op's sorted
//! folder order, and assigned by their global number k: k mod 6 = 5 → test, k mod 6 = 4 →
//! validation, otherwise train. The rule depends only on the folder list and the length, so every
//! tool (training, evaluation, the daemon's replays) derives the same split; test episodes are never
//! used in training.

use std::path::Path;

use serde::Serialize;

use super::chronics;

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
}

/// The rows of a chronic, counted in its tables without parsing the values: every required table
/// present, every table present readable with the same number of rows (a forecast table: a whole
/// multiple of them, one row per horizon), at least two (one step).
/// A bad value is reported when the chronic is loaded, naming the row.
fn rows(dir: &Path) -> Result<usize, String> {
    let mut n: Option<(usize, &str)> = None;
    let tables = chronics::REQUIRED_TABLES
        .iter()
        .map(|s| (s, true))
        .chain(chronics::OPTIONAL_TABLES.iter().map(|s| (s, false)));
    for (stem, required) in tables {
        let Some(table) = chronics::find_table(dir, stem) else {
            if required {
                return Err(format!(
                    "{}: missing {stem}.csv or {stem}.csv.bz2",
                    dir.display()
                ));
            }
            continue;
        };
        let count = chronics::count_rows(&table).map_err(|e| e.to_string())?;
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

/// All episodes of `length` steps in these chronic folders (sorted as grid2op sorts them). No
/// folder at all is an error; a bad chronic is one too unless `bad` says to skip it.
pub fn episodes(
    chronic_dirs: &[std::path::PathBuf],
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
    for (c, dir) in chronic_dirs.iter().enumerate() {
        let name = dir
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        let n = match rows(dir) {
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
    Ok(out)
}
