//! A dataset folder without a thermal-limit source is refused, naming the folder and what is
//! missing, instead of loading with grid.json's ratings and rho about 100 times too small (issue
//! 30, item 3); grid2op's own behaviour there (its backend's ratings) is an explicit opt-in of the
//! loader. Each case is a temporary copy of data/rte_case14_realistic, run as a user would.

mod common;

use std::path::Path;

use gridsentry::grid::grid2op::{self, LoadOptions, ThermalLimitSource};

use common::{assert_refused, gridsentry, path_str, realistic_copy, root};

/// config.py without its `"thermal_limits": [...]` entry.
fn drop_thermal_limits(dir: &Path) {
    let path = dir.join("config.py");
    let text = std::fs::read_to_string(&path).expect("config.py");
    let start = text.find("\"thermal_limits\"").expect("thermal_limits key");
    let end = start + text[start..].find("],").expect("end of the list") + 2;
    std::fs::write(&path, format!("{}{}", &text[..start], &text[end..])).expect("write");
}

#[test]
fn a_dataset_without_thermal_limits_is_refused_naming_it() {
    let (_tmp, dir) = realistic_copy("no-config");
    std::fs::remove_file(dir.join("config.py")).expect("remove config.py");
    let out = gridsentry(&["episode", "--dataset", path_str(&dir), "--max-steps", "2"]);
    assert_refused(&out, &[path_str(&dir), "no config.py", "thermal_limits"]);
    // The daemon's and the evaluation's loader is the same one.
    let out = gridsentry(&["eval", "--dataset", path_str(&dir), "--episodes", "1"]);
    assert_refused(&out, &[path_str(&dir), "no config.py"]);

    let (_tmp, dir) = realistic_copy("no-limits");
    drop_thermal_limits(&dir);
    let out = gridsentry(&["episode", "--dataset", path_str(&dir), "--max-steps", "2"]);
    assert_refused(
        &out,
        &[path_str(&dir), "config.py has no \"thermal_limits\" list"],
    );
}

/// The opt-in fallback gives grid2op's own limits for such a folder: grid2op 1.12.6
/// (`env.get_thermal_limit()` of rte_case14_realistic with "thermal_limits" removed from its
/// config.py) uses its backend's ratings from grid.json. With the list present, the fallback
/// changes nothing.
#[test]
fn the_opt_in_grid_json_fallback_gives_grid2ops_limits() {
    const GRID2OP_BACKEND_LIMITS: [f64; 20] = [
        41418.60546875,
        41418.60546875,
        41418.60546875,
        41418.60546875,
        41418.60546875,
        41418.60546875,
        41418.60546875,
        285788.375,
        285788.375,
        285788.375,
        285788.375,
        285788.375,
        285788.375,
        285788.375,
        285788.375,
        41418.60546875,
        41418.60546875,
        41418.60546875,
        408269.125,
        285788.375,
    ];
    let fallback = LoadOptions {
        thermal_limits: ThermalLimitSource::GridJsonFallback,
    };
    let (_tmp, dir) = realistic_copy("fallback");
    drop_thermal_limits(&dir);
    assert!(grid2op::load(&dir).is_err());
    let ds = grid2op::load_with(&dir, &fallback).expect("fallback loads");
    for (b, want) in ds.network.branches.iter().zip(GRID2OP_BACKEND_LIMITS) {
        let got = b.thermal_limit_a.expect("a limit");
        // grid2op stores its limits as float32.
        assert_eq!(
            got as f32, want as f32,
            "{}: {got} vs grid2op {want}",
            b.name
        );
    }
    for name in [
        "l2rpn_case14_sandbox",
        "rte_case14_realistic",
        "rte_case14_opponent",
    ] {
        let shipped = root().join("data").join(name);
        let strict = grid2op::load(&shipped).expect("shipped dataset loads");
        let opted = grid2op::load_with(&shipped, &fallback).expect("loads");
        assert_eq!(strict.network, opted.network, "{name}");
    }
}
