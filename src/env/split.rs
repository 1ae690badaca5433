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

/// Rows of a chronic, counted in its load_p table without parsing the values (a chronic with no
/// readable load_p has no episodes; one with bad values fails when it is loaded, naming the row).
fn rows(dir: &Path) -> Option<usize> {
    let table = chronics::find_table(dir, "load_p")?;
    chronics::count_rows(&table).ok()
}

/// All episodes of `length` steps in these chronic folders (sorted as grid2op sorts them).
pub fn episodes(chronic_dirs: &[std::path::PathBuf], length: usize) -> Vec<Episode> {
    let mut out = Vec::new();
    if length == 0 {
        return out;
    }
    for (c, dir) in chronic_dirs.iter().enumerate() {
        let Some(n) = rows(dir) else { continue };
        let steps = n.saturating_sub(1);
        let mut start = 0;
        while start + length <= steps {
            let id = out.len();
            out.push(Episode {
                id,
                chronic: c,
                chronic_name: dir
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                start,
                length,
                split: Split::of(id),
            });
            start += length;
        }
    }
    out
}
