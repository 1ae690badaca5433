//! The scenario generator: deterministic for a seed, the grid2op chronics format (read back by the
//! same loader grid2op's datasets use), injections within the documented variation, and playable;
//! the window method's output unchanged, week-long scenarios from short chronics (days method),
//! maintenance drawn from a dataset's rules, forecast error, and the `scenarios --generate` CLI.
//! tools/tests/test_generated_scenarios.py reads generated weeks with grid2op itself.

use std::path::PathBuf;

use gridsentry::env::generator::{
    ForecastError, GeneratorOptions, Method, generate, generate_with_progress,
};
use gridsentry::env::scenario::Scenario;
use gridsentry::env::{Action, Env};
use gridsentry::grid::grid2op;

mod common;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gridsentry-gen-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn generated_scenarios_are_deterministic_and_playable() {
    let src =
        grid2op::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/l2rpn_case14_sandbox"))
            .expect("sandbox");
    let opts = GeneratorOptions {
        count: 3,
        length: 864,
        seed: 7,
        ..Default::default()
    };
    let (a, b) = (tmp("a"), tmp("b"));
    let fa = generate(&src, &a, &opts).expect("generate a");
    let fb = generate(&src, &b, &opts).expect("generate b");
    for (x, y) in fa.iter().zip(&fb) {
        for file in ["load_p.csv", "prod_p.csv", "load_q_forecasted.csv"] {
            assert_eq!(
                std::fs::read(x.join(file)).expect("a"),
                std::fs::read(y.join(file)).expect("b"),
                "{file}"
            );
        }
    }
    let ds = grid2op::load(&a).expect("generated folder is a grid2op dataset");
    assert_eq!(ds.chronics.len(), 3);
    let base_load: f64 = Scenario::load(&src.chronics[0], &src.network)
        .expect("src")
        .load_p[0]
        .iter()
        .sum();
    for dir in &ds.chronics {
        let sc = Scenario::load(dir, &ds.network).expect("read back");
        assert_eq!(sc.rows(), 865);
        assert!(sc.forecast.is_some());
        let total: f64 = sc.load_p[0].iter().sum();
        assert!(
            (total / base_load - 1.0).abs() < 0.5,
            "load stays in a plausible range: {total} vs {base_load}"
        );
        for row in &sc.prod_p {
            for (g, c) in ds.gen_characteristics.iter().enumerate() {
                assert!(
                    row[g] >= c.pmin_mw - 1e-3 && row[g] <= c.pmax_mw + 1e-3,
                    "gen {g} within its limits"
                );
            }
        }
    }
    let mut env = Env::new(ds).expect("env");
    let mut longest = 0;
    for c in 0..3 {
        env.reset(c, 0, None, 0).expect("reset");
        let mut steps = 0;
        loop {
            let r = env.step(&Action::do_nothing(&env.layout)).expect("step");
            steps += usize::from(r.obs.is_some());
            if r.done {
                break;
            }
        }
        longest = longest.max(steps);
    }
    assert!(
        longest > 100,
        "a do-nothing agent survives a while on generated scenarios ({longest})"
    );
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

/// FNV-1a over the files under `dir/chronics` (relative path, a NUL, the bytes), in path order,
/// leaving out `generator.json` (it names the source folder, which depends on the checkout).
fn chronics_fingerprint(dir: &std::path::Path) -> (u64, usize) {
    fn walk(base: &std::path::Path, dir: &std::path::Path, out: &mut Vec<String>) {
        for entry in std::fs::read_dir(dir).expect("read_dir") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                walk(base, &path, out);
            } else if path.file_name().is_some_and(|n| n != "generator.json") {
                let rel = path.strip_prefix(base).expect("prefix");
                out.push(rel.to_string_lossy().replace('\\', "/"));
            }
        }
    }
    let mut files = Vec::new();
    walk(dir, &dir.join("chronics"), &mut files);
    files.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for f in &files {
        let mut bytes = f.as_bytes().to_vec();
        bytes.push(0);
        bytes.extend(std::fs::read(dir.join(f)).expect("read"));
        for b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    (h, files.len())
}

/// The window method's output is the one the committed 14-bus tables were generated with: the
/// fingerprint was taken from the generator before the days method and forecast error were added
/// (same options, seed 7), by an independent Python implementation of the same FNV-1a.
#[test]
fn window_method_output_is_unchanged() {
    let src =
        grid2op::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/l2rpn_case14_sandbox"))
            .expect("sandbox");
    let out = tmp("pin");
    let opts = GeneratorOptions {
        count: 3,
        length: 864,
        seed: 7,
        ..Default::default()
    };
    let mut calls = Vec::new();
    generate_with_progress(&src, &out, &opts, &mut |done, total| {
        calls.push((done, total))
    })
    .expect("generate");
    assert_eq!(
        calls,
        vec![(1, 3), (2, 3), (3, 3)],
        "one progress call per scenario"
    );
    assert_eq!(chronics_fingerprint(&out), (0x2143_89a0_58fb_612c, 27));
    let _ = std::fs::remove_dir_all(&out);
}

fn week_options(count: usize, forecast: ForecastError) -> GeneratorOptions {
    GeneratorOptions {
        count,
        length: 2016,
        seed: 3,
        method: Method::Days,
        forecast,
        compress: true,
        ..Default::default()
    }
}

/// Relative error of forecast row t against row t + 1 over values above 1 MW: (mean, σ).
fn forecast_error(actual: &[Vec<f64>], forecast: &[Vec<f64>]) -> (f64, f64) {
    let e: Vec<f64> = (0..actual.len() - 1)
        .flat_map(|r| {
            actual[r + 1]
                .iter()
                .zip(&forecast[r])
                .filter(|(a, _)| a.abs() > 1.0)
                .map(|(a, f)| f / a - 1.0)
        })
        .collect();
    let n = e.len() as f64;
    let mean = e.iter().sum::<f64>() / n;
    (
        mean,
        (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt(),
    )
}

/// Weeks from l2rpn_neurips_2020_track1's two 3-day chronics: deterministic, 2017 rows starting at
/// the source's midnight, days of the source's month and (where the source has it) weekday, joins
/// no steeper than the scenario's own steps, the source days' maintenance, forecast error of the
/// spread of the dataset's own forecasts, and every scenario plays in the Env.
#[test]
fn week_scenarios_from_short_chronics() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let src = grid2op::load(&root.join("data/l2rpn_neurips_2020_track1")).expect("track1");
    let (a, b, c) = (tmp("wa"), tmp("wb"), tmp("wc"));
    let fa = generate(&src, &a, &week_options(6, ForecastError::FIELD)).expect("a");
    generate(&src, &b, &week_options(6, ForecastError::FIELD)).expect("b");
    assert_eq!(fa.len(), 6);
    assert_eq!(
        chronics_fingerprint(&a),
        chronics_fingerprint(&b),
        "same seed, same files"
    );
    // Forecast error changes the forecasts only.
    generate(&src, &c, &week_options(6, ForecastError::PERFECT)).expect("c");
    for f in &fa {
        let name = f.file_name().expect("name");
        for table in ["load_p.csv.bz2", "prod_p.csv.bz2", "maintenance.csv.bz2"] {
            assert_eq!(
                std::fs::read(f.join(table)).expect("a"),
                std::fs::read(c.join("chronics").join(name).join(table)).expect("c"),
                "{table}"
            );
        }
    }
    let source_days: Vec<(String, u32, u32)> = src
        .chronics
        .iter()
        .flat_map(|dir| {
            let name = dir.file_name().expect("n").to_string_lossy().into_owned();
            // 23:55 starts: rows 1, 289, 577 are midnights of the three following days.
            let start = std::fs::read_to_string(dir.join("start_datetime.info")).expect("start");
            let date = start.split_whitespace().next().expect("date").to_string();
            let (y, m, d) = ymd(&date);
            (1..=3).map(move |k| (name.clone(), m, weekday(y, m, d + k)))
        })
        .collect();
    let packaged = Scenario::load(&src.chronics[0], &src.network).expect("packaged");
    let packaged_fc = packaged.forecast.as_ref().expect("packaged forecasts");
    let (_, packaged_sigma) = forecast_error(&packaged.load_p, &packaged_fc.load_p);
    let ds = grid2op::load(&a).expect("generated folder is a grid2op dataset");
    let mut maintained = 0;
    for dir in &ds.chronics {
        let sc = Scenario::load(dir, &ds.network).expect("read back");
        assert_eq!(sc.rows(), 2017);
        assert!(
            sc.start_datetime
                .as_deref()
                .is_some_and(|s| s.ends_with("23:55"))
        );
        let meta: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("generator.json")).expect("meta"))
                .expect("json");
        let days = meta["days"].as_array().expect("days");
        assert_eq!(days.len(), 7);
        for day in days {
            let (y, m, d) = ymd(day["date"].as_str().expect("date"));
            let chronic = day["source_chronic"].as_str().expect("chronic");
            let row = day["source_first_row"].as_u64().expect("row") as u32;
            let (_, src_month, src_weekday) = &source_days
                .iter()
                .filter(|(n, _, _)| n == chronic)
                .nth(((row - 1) / 288) as usize)
                .expect("a source day");
            assert_eq!(*src_month, m, "the target day's month");
            let target = weekday(y, m, d);
            let offered = source_days
                .iter()
                .any(|(_, mm, w)| *mm == m && *w == target);
            if offered {
                assert_eq!(*src_weekday, target, "same weekday where the source has it");
            }
        }
        // Joins: no step at a day boundary steeper than the largest step inside the days.
        for (name, t) in [("load_p", &sc.load_p), ("prod_p", &sc.prod_p)] {
            let step = |r: usize, e: usize| (t[r][e] - t[r - 1][e]).abs();
            for e in 0..t[0].len() {
                let inner = (2..2017)
                    .filter(|r| (r - 1) % 288 != 0)
                    .map(|r| step(r, e))
                    .fold(0.0, f64::max);
                for d in 1..7 {
                    let s = 1 + 288 * d;
                    assert!(
                        step(s, e) <= inner + 1e-3,
                        "{name}[{e}] jumps {} at day {d}, more than inside the days ({inner})",
                        step(s, e)
                    );
                }
            }
        }
        let fc = sc.forecast.as_ref().expect("forecasts");
        let (mean, sigma) = forecast_error(&sc.load_p, &fc.load_p);
        assert!(mean.abs() < 2e-3, "unbiased: {mean}");
        assert!(
            (sigma - packaged_sigma).abs() < 0.0015,
            "σ {sigma}: the dataset's own forecasts have {packaged_sigma}"
        );
        let m = sc.maintenance.as_ref().expect("maintenance table");
        for (r, row) in m.iter().enumerate() {
            if row.iter().any(|&x| x) {
                maintained += 1;
                assert!((108..204).contains(&(r % 288)), "maintenance at row {r}");
            }
        }
    }
    assert!(
        maintained > 0,
        "the August source days' maintenance is carried"
    );
    let mut env = Env::new(ds).expect("env");
    for k in 0..6 {
        env.reset(k, 0, None, 0).expect("reset");
        let r = env.step(&Action::do_nothing(&env.layout)).expect("step");
        assert!(r.obs.is_some(), "scenario {k}: a do-nothing step");
    }
    for dir in [a, b, c] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// l2rpn_wcci_2022_dev draws maintenance at reset from maintenance_meta.json: the generator draws
/// it from those rules into maintenance.csv and the copy's config.py reads that file. With the
/// packaged rules (probability 0 in February) there is none; with a February probability of 1 and
/// at most 2 lines a day, exactly 2 listed lines are out from 9 h to 17 h on each weekday.
#[test]
fn week_scenarios_draw_maintenance_from_the_rules() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let packaged = root.join("data/l2rpn_wcci_2022_dev");
    let src = grid2op::load(&packaged).expect("wcci");
    let out = tmp("wcci");
    generate(&src, &out, &week_options(2, ForecastError::PERFECT)).expect("generate");
    let config = std::fs::read_to_string(out.join("config.py")).expect("config");
    assert!(
        !config.contains("WithMaintenance"),
        "the copy reads maintenance.csv"
    );
    let ds = grid2op::load(&out).expect("generated dataset loads");
    for dir in &ds.chronics {
        let sc = Scenario::load(dir, &ds.network).expect("read back");
        let m = sc.maintenance.as_ref().expect("table");
        assert!(
            m.iter().flatten().all(|&x| !x),
            "no maintenance in February"
        );
    }
    let mut env = Env::new(ds).expect("env");
    env.reset(1, 0, None, 0).expect("reset");
    assert!(
        env.step(&Action::do_nothing(&env.layout))
            .expect("step")
            .obs
            .is_some()
    );
    // The same dataset with rules that maintain 2 lines every weekday of February.
    let strict = tmp("wcci-rules");
    copy_dir(&packaged, &strict);
    let rules_path = strict.join("chronics/2050-02-14_0/maintenance_meta.json");
    let mut rules: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&rules_path).expect("rules")).expect("json");
    rules["daily_proba_per_month_maintenance"][1] = 1.0.into();
    rules["max_daily_number_per_month_maintenance"][1] = 2.into();
    std::fs::write(&rules_path, rules.to_string()).expect("write rules");
    let listed = common::string_list(&rules["line_to_maintenance"], "line_to_maintenance");
    let src = grid2op::load(&strict).expect("a dataset whose maintenance is drawn loads");
    let out2 = tmp("wcci-drawn");
    generate(&src, &out2, &week_options(3, ForecastError::PERFECT)).expect("generate");
    let ds = grid2op::load(&out2).expect("generated dataset loads");
    let names: Vec<&str> = ds
        .network
        .branches
        .iter()
        .map(|b| b.name.as_str())
        .collect();
    let mut lines_seen = std::collections::BTreeSet::new();
    for dir in &ds.chronics {
        let sc = Scenario::load(dir, &ds.network).expect("read back");
        let m = sc.maintenance.as_ref().expect("table");
        // Row 0 is Sunday 2050-02-13 23:55; days 0..5 are Monday to Friday, 5 and 6 the weekend.
        for d in 0..7 {
            let rows = &m[288 * d..288 * (d + 1)];
            for (k, row) in rows.iter().enumerate() {
                let out: Vec<usize> = (0..row.len()).filter(|&l| row[l]).collect();
                let expected = if d < 5 && (108..204).contains(&k) {
                    2
                } else {
                    0
                };
                assert_eq!(out.len(), expected, "{} day {d} row {k}", sc.name);
                for l in out {
                    assert!(listed.iter().any(|n| n == names[l]));
                    lines_seen.insert(l);
                }
            }
        }
    }
    assert!(lines_seen.len() > 2, "the drawn lines vary: {lines_seen:?}");
    let mut env = Env::new(ds).expect("env");
    let obs = env.reset(0, 0, None, 0).expect("reset");
    assert!(
        obs.time_next_maintenance
            .iter()
            .filter(|&&t| t == 108)
            .count()
            == 2,
        "the Env sees Monday's two maintenances at 08:55"
    );
    for dir in [out, strict, out2] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// `scenarios --generate` from the command line: the days method, a summary on stdout, no
/// progress on stderr when it is not a terminal, and bad flags refused by name.
#[test]
fn scenarios_generate_cli() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = tmp("cli");
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_gridsentry"))
            .arg("scenarios")
            .arg("--dataset")
            .arg(root.join("data/l2rpn_wcci_2022_dev"))
            .args(["--generate", "2", "--length", "400", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .expect("run gridsentry")
    };
    let ok = run(&["--method", "days", "--forecast-load-sigma", "0.02"]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&ok.stdout),
        format!("wrote 2 scenarios of 400 steps to {}\n", out.display())
    );
    assert!(
        ok.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let ds = grid2op::load(&out).expect("generated");
    let sc = Scenario::load(&ds.chronics[0], &ds.network).expect("read");
    assert_eq!(sc.rows(), 401);
    let fc = sc.forecast.as_ref().expect("forecasts");
    let (_, sigma) = forecast_error(&sc.load_p, &fc.load_p);
    assert!(
        (sigma - 0.02).abs() < 0.002,
        "--forecast-load-sigma 0.02 gives σ {sigma}"
    );
    let window = run(&["--method", "window"]);
    assert!(!window.status.success());
    let msg = String::from_utf8_lossy(&window.stderr);
    assert!(msg.contains("--method days"), "{msg}");
    let bad = run(&["--method", "weeks"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--method \"weeks\""));
    let _ = std::fs::remove_dir_all(&out);
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("read_dir") {
        let path = entry.expect("entry").path();
        let target = to.join(path.file_name().expect("name"));
        if path.is_dir() {
            copy_dir(&path, &target);
        } else {
            std::fs::copy(&path, &target).expect("copy");
        }
    }
}

fn ymd(date: &str) -> (i64, u32, i64) {
    let p: Vec<i64> = date
        .split('-')
        .map(|x| x.parse().expect("number"))
        .collect();
    (p[0], p[1] as u32, p[2])
}

/// Day of the week (0 = Monday) by Zeller's congruence (days past a month's end roll over).
fn weekday(y: i64, m: u32, d: i64) -> u32 {
    let (y, m) = if m < 3 {
        (y - 1, i64::from(m) + 12)
    } else {
        (y, i64::from(m))
    };
    let h = (d + 13 * (m + 1) / 5 + y + y / 4 - y / 100 + y / 400).rem_euclid(7);
    // Zeller: 0 = Saturday.
    ((h + 5) % 7) as u32
}
