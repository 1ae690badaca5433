//! Helpers shared by the tests: fixture loading, reference solver settings and the tolerances of
//! the power-flow comparisons with pandapower and grid2op, the JSON summary line of a CLI run.

#![allow(dead_code)]

pub mod iceoryx_local;
pub mod iceoryx_peer;
pub mod pf;
pub mod record_messages;
pub mod replay;
pub mod ros2_local;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use gridsentry::powerflow::AcOptions;
use serde_json::Value;

pub const TOL_VM_PU: f64 = 1e-6;
pub const TOL_VA_DEG: f64 = 1e-5;
pub const TOL_PQ: f64 = 1e-4;
pub const TOL_A: f64 = 1e-3;
pub const TOL_GEN: f64 = 1e-4;
pub const TOL_RHO: f64 = 1e-6;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn fixture(name: &str) -> Value {
    let path = root()
        .join("tests/fixtures/pf")
        .join(format!("{name}.json"));
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read fixture {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("fixture {}: {e}", path.display()))
}

/// Tight settings for comparisons with the 1e-12 references.
pub fn ref_opts() -> AcOptions {
    AcOptions {
        tol: 1e-10,
        max_iter: 20,
        ..Default::default()
    }
}

pub fn num(v: &Value, key: &str) -> Option<f64> {
    v.get(key).and_then(Value::as_f64)
}

pub fn id_of(v: &Value) -> usize {
    v.get("id")
        .and_then(Value::as_u64)
        .unwrap_or_else(|| panic!("fixture item without an integer id: {v}")) as usize
}

/// Difference of two angles in degrees, wrapped into (−180, 180].
pub fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b) % 360.0;
    if d > 180.0 {
        d - 360.0
    } else if d <= -180.0 {
        d + 360.0
    } else {
        d
    }
}

/// The JSON object a `gridsentry … --json` run printed: the whole stdout, or its last line that
/// starts with `{` (progress lines may come before it).
pub fn json_of_stdout(text: &str) -> Value {
    if let Ok(v) = serde_json::from_str(text.trim()) {
        return v;
    }
    let line = text
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or_else(|| panic!("no JSON in {text}"));
    serde_json::from_str(line).expect("JSON")
}

/// The first `.mcap` file in `dir` (a node's `--record` folder), if any.
pub fn mcap_in(dir: &Path) -> Option<PathBuf> {
    std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
}

/// SIGKILLs `node` (recording into `dir`) once a flush has put messages in its log, read through
/// a recovered copy at `probe` while it writes (polled: a loaded machine may take longer than
/// the flush period to start the node); waits at most 60 s. Returns the log, or `None` when no
/// message reached it in time.
pub fn kill_after_first_flush(
    node: &mut std::process::Child,
    dir: &Path,
    probe: &Path,
) -> Option<PathBuf> {
    let started = std::time::Instant::now();
    let flushed = loop {
        std::thread::sleep(std::time::Duration::from_millis(200));
        let seen = mcap_in(dir)
            .and_then(|log| gridsentry::record::recover_to(&log, probe).ok())
            .is_some_and(|r| r.messages > 0);
        if seen || started.elapsed() > std::time::Duration::from_secs(60) {
            break seen;
        }
    };
    node.kill().expect("SIGKILL");
    let _ = node.wait();
    let _ = std::fs::remove_file(probe);
    if flushed { mcap_in(dir) } else { None }
}

/// The arguments of a `demo` of the greedy model without adversary, `steps` steps long.
pub fn greedy_demo(steps: &str) -> [&str; 7] {
    [
        "demo",
        "--model",
        "greedy",
        "--adversary",
        "none",
        "--steps",
        steps,
    ]
}

/// A 570-step greedy demo on the sandbox's chronic 0000 recording into `dir`, SIGKILLed once a
/// flush has put messages in its log (`kill_after_first_flush`); returns the log. Paced at 200
/// steps/s, so the loop (≈ 2.9 s) outlasts the recorder's first flush (`record.flush_ms`, 1 s)
/// however fast the machine: unpaced, it could finish and close its log before the kill.
pub fn sigkilled_demo_log(dir: &Path) -> PathBuf {
    let mut demo = std::process::Command::new(env!("CARGO_BIN_EXE_gridsentry"))
        .args(greedy_demo("570"))
        .args(["--rate", "200"])
        .args(["--chronic", "0000", "--dataset"])
        .arg(root().join("data/l2rpn_case14_sandbox"))
        .arg("--record")
        .arg(dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start the demo");
    let probe = dir.with_extension("probe.mcap");
    kill_after_first_flush(&mut demo, dir, &probe)
        .expect("no flushed message in the demo's log within 60 s")
}

/// The project venv's Python (tools/setup-python.sh makes it); `needed_for` says what needs it
/// in the failure.
pub fn venv_python(needed_for: &str) -> PathBuf {
    let python = root().join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} missing: run tools/setup-python.sh ({needed_for})",
        python.display()
    );
    python
}

/// An empty folder `group/name` under Cargo's temp dir for integration tests.
pub fn scratch(group: &str, name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(group)
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create the scratch folder");
    d
}

/// tools/tests/check_mcap_log.py (mcap `make_reader` + mcap-ros2-support, and rosbags) on `logs`
/// with its `--expect`.
pub fn check_mcap_log<P: AsRef<Path>>(logs: &[P], expect: &Value) -> std::process::Output {
    std::process::Command::new(venv_python("the Python readers are the reference"))
        .arg(root().join("tools/tests/check_mcap_log.py"))
        .args(logs.iter().map(AsRef::as_ref))
        .arg("--expect")
        .arg(expect.to_string())
        .output()
        .expect("run the Python checker")
}

/// A scratch folder under the system temp dir, removed when dropped.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let dir = std::env::temp_dir().join(format!(
            "gridsentry-test-{tag}-{}-{}-{nanos}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Copy a folder tree (a dataset) file by file.
pub fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).expect("create dir");
    for entry in std::fs::read_dir(src).expect("read dir") {
        let entry = entry.expect("dir entry");
        let to = dst.join(entry.file_name());
        if entry.file_type().expect("file type").is_dir() {
            copy_dir(&entry.path(), &to);
        } else {
            std::fs::copy(entry.path(), &to).expect("copy file");
        }
    }
}

/// A copy of the shipped dataset `data/<name>` in a fresh temp dir; returns (guard, its folder).
pub fn dataset_copy(name: &str, tag: &str) -> (TempDir, PathBuf) {
    let tmp = TempDir::new(tag);
    let dir = tmp.path().join(name);
    copy_dir(&root().join("data").join(name), &dir);
    (tmp, dir)
}

/// Run the gridsentry binary from the repository root.
pub fn gridsentry(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_gridsentry"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("cannot start the gridsentry binary")
}

/// The step lines of `gridsentry episode --agent reconnect --seed 1 --json` against the
/// dataset's own opponent (`--adversary dataset`), and the dataset's line names.
pub fn dataset_opponent_episode(dataset: &Path) -> (Vec<serde_json::Value>, Vec<String>) {
    let ds = dataset.display().to_string();
    let out = gridsentry(&[
        "episode",
        "--dataset",
        &ds,
        "--adversary",
        "dataset",
        "--agent",
        "reconnect",
        "--seed",
        "1",
        "--json",
    ]);
    assert_ran(&out, "episode --adversary dataset");
    let line_names = gridsentry::grid::grid2op::load(dataset)
        .expect("dataset")
        .network
        .branches
        .iter()
        .map(|b| b.name.clone())
        .collect();
    let steps = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v.get("opponent_attack_duration").is_some())
        .collect();
    (steps, line_names)
}

/// A copy of `data/rte_case14_realistic` in a fresh temporary folder.
pub fn realistic_copy(tag: &str) -> (TempDir, PathBuf) {
    dataset_copy("rte_case14_realistic", tag)
}

/// The command exited with success (else the failure shows `what` and its stderr).
pub fn assert_ran(out: &std::process::Output, what: &str) {
    assert!(out.status.success(), "{what} failed: {}", stderr(out));
}

pub fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Exit status 1 (an error, not success and not a panic's 101) with every `needles` on stderr.
pub fn assert_refused(out: &std::process::Output, needles: &[&str]) {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(1), "stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in stderr: {err}");
    }
    assert!(!err.contains("panicked"), "stderr: {err}");
}

pub fn path_str(p: &Path) -> &str {
    p.to_str().expect("UTF-8 temp path")
}

/// The header line and the step lines of a JSON-lines fixture's text.
fn header_and_steps(text: &str, name: &str) -> (Value, Vec<Value>) {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty()).map(|l| {
        serde_json::from_str::<Value>(l).unwrap_or_else(|e| panic!("{name}: bad JSON line: {e}"))
    });
    let header = lines.next().expect("header line");
    (header, lines.collect())
}

/// A JSON-lines fixture `tests/fixtures/env/<name>.jsonl`: its header line and its step lines.
pub fn read_jsonl_fixture(name: &str) -> (Value, Vec<Value>) {
    let path = root()
        .join("tests/fixtures/env")
        .join(format!("{name}.jsonl"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    header_and_steps(&text, name)
}

/// A bzip2-compressed JSON-lines fixture `tests/fixtures/env/<subdir>/<name>.jsonl.bz2`: its
/// header line and its step lines.
pub fn read_bz2_fixture(subdir: &str, name: &str) -> (Value, Vec<Value>) {
    use std::io::Read;
    let path = root()
        .join("tests/fixtures/env")
        .join(subdir)
        .join(format!("{name}.jsonl.bz2"));
    let raw = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut text = String::new();
    bzip2::read::BzDecoder::new(raw.as_slice())
        .read_to_string(&mut text)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    header_and_steps(&text, name)
}

/// A dataset of `data/` loaded as grid2op would.
pub fn dataset(name: &str) -> gridsentry::grid::grid2op::Dataset {
    gridsentry::grid::grid2op::load(&root().join("data").join(name)).expect("dataset")
}

/// A fixture's JSON array as numbers (NaN where an entry is not one).
pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
        .unwrap_or_default()
}

/// A fixture's JSON array as integers (i64::MIN where an entry is not one).
pub fn ints(v: &Value) -> Vec<i64> {
    v.as_array()
        .map(|a| a.iter().map(|x| x.as_i64().unwrap_or(i64::MIN)).collect())
        .unwrap_or_default()
}

/// A fixture's JSON array as booleans (false where an entry is not one).
pub fn bools(v: &Value) -> Vec<bool> {
    v.as_array()
        .map(|a| a.iter().map(|x| x.as_bool().unwrap_or(false)).collect())
        .unwrap_or_default()
}

/// A fixture's JSON array of strings (entries that are not strings left out).
/// The strings of the fixture list `v`; `what` names it in the failure.
pub fn string_list(v: &Value, what: &str) -> Vec<String> {
    v.as_array()
        .unwrap_or_else(|| panic!("{what}: not a list"))
        .iter()
        .map(|x| {
            x.as_str()
                .unwrap_or_else(|| panic!("{what}: {x} is not a string"))
                .to_string()
        })
        .collect()
}

pub fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}
