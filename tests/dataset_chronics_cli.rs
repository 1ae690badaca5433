//! Dataset folders whose scenarios are missing or damaged are refused with an error that names
//! the folder or chronic and why, never a panic or a silently smaller split;
//! a bad chronic is left out only when asked (`--skip-bad-chronics`), and then listed on stderr.
//! Each case is a temporary copy of data/rte_case14_realistic, run through the CLI as a user would.

mod common;

use std::io::Read;
use std::path::Path;
use std::process::Output;

use serde_json::Value;

use common::{assert_refused, gridsentry, json_of_stdout, path_str, realistic_copy, stderr};

#[test]
fn a_dataset_without_chronics_is_refused_naming_the_folder() {
    let (_tmp, dir) = realistic_copy("no-chronics");
    let chronics = dir.join("chronics");
    std::fs::remove_dir_all(&chronics).expect("remove chronics");
    for (state, what) in [
        ("missing", "is missing"),
        ("empty", "has no scenario folders"),
    ] {
        if state == "empty" {
            std::fs::create_dir(&chronics).expect("empty chronics/");
        }
        let shown = path_str(&chronics);
        let out = gridsentry(&["episode", "--dataset", path_str(&dir)]);
        assert_refused(&out, &[shown, what]);
        let out = gridsentry(&["eval", "--dataset", path_str(&dir), "--length", "30"]);
        assert_refused(&out, &[shown, what]);
        let out = gridsentry(&["scenarios", "--dataset", path_str(&dir)]);
        assert_refused(&out, &["no scenario folders"]);
    }
}

/// The ways a chronic can be unusable, each applied to chronic 000 of a fresh copy.
fn damage(dir: &Path, how: &str) -> &'static str {
    let chronic = dir.join("chronics/000");
    match how {
        "corrupt" => {
            let path = chronic.join("load_p.csv.bz2");
            let bytes = std::fs::read(&path).expect("read");
            std::fs::write(&path, &bytes[..bytes.len() / 2]).expect("truncate");
            "load_p.csv.bz2"
        }
        "missing-table" => {
            std::fs::remove_file(chronic.join("load_q.csv.bz2")).expect("remove");
            "missing load_q.csv or load_q.csv.bz2"
        }
        "header-only" => {
            let path = chronic.join("prod_p.csv.bz2");
            let mut text = String::new();
            bzip2::read::BzDecoder::new(std::fs::File::open(&path).expect("open"))
                .read_to_string(&mut text)
                .expect("bz2");
            let header = text.lines().next().expect("header");
            std::fs::remove_file(&path).expect("remove");
            std::fs::write(chronic.join("prod_p.csv"), format!("{header}\n")).expect("write");
            "prod_p.csv has 0 rows"
        }
        other => panic!("no damage {other:?}"),
    }
}

fn episode_chronics(out: &Output) -> Vec<String> {
    let v: Value = json_of_stdout(&String::from_utf8_lossy(&out.stdout));
    v["episodes"]
        .as_array()
        .expect("episodes")
        .iter()
        .map(|e| e["chronic"].as_str().expect("chronic").to_string())
        .collect()
}

#[test]
fn a_bad_chronic_is_named_and_skipped_only_when_asked() {
    // The intact dataset's test split of 30-step episodes, the reference for the skipped runs.
    let eval = |dir: &Path, extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--dataset",
            path_str(dir),
            "--length",
            "30",
            "--episodes",
            "500",
            "--json",
        ];
        args.extend_from_slice(extra);
        gridsentry(&args)
    };
    let (_tmp, intact) = realistic_copy("intact");
    let whole = eval(&intact, &[]);
    assert!(whole.status.success(), "{}", stderr(&whole));
    let whole = episode_chronics(&whole);
    assert!(whole.iter().any(|c| c == "000") && whole.iter().any(|c| c == "001"));

    for how in ["corrupt", "missing-table", "header-only"] {
        let (_tmp, dir) = realistic_copy(how);
        let why = damage(&dir, how);
        let out = eval(&dir, &[]);
        assert_refused(&out, &["chronic 000", why, "--skip-bad-chronics"]);
        let out = gridsentry(&["scenarios", "--dataset", path_str(&dir), "--length", "30"]);
        assert_refused(&out, &["chronic 000", why]);
        let out = gridsentry(&["episode", "--dataset", path_str(&dir), "--chronic", "000"]);
        assert_refused(&out, &["chronic 000"]);

        let out = eval(&dir, &["--skip-bad-chronics"]);
        let err = stderr(&out);
        assert!(out.status.success(), "{how}: {err}");
        assert!(
            err.contains("skipped chronic 000") && err.contains(why),
            "{how}: {err}"
        );
        let got = episode_chronics(&out);
        assert!(
            !got.is_empty() && got.iter().all(|c| c == "001"),
            "{how}: {got:?}"
        );
        let out = gridsentry(&[
            "scenarios",
            "--dataset",
            path_str(&dir),
            "--length",
            "30",
            "--skip-bad-chronics",
        ]);
        assert!(out.status.success(), "{how}: {}", stderr(&out));
        assert!(stderr(&out).contains("skipped chronic 000"), "{how}");
    }
}
