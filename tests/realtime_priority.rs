//! `daemon.realtime_priority`: the node's threads run under `SCHED_FIFO` at the configured
//! priority and the console and recorder threads below it, as the kernel reports each thread's
//! policy in `/proc/PID/task/TID/stat`; a priority the process may not take is a start-up error
//! naming the key.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{TempDir, path_str, stderr};

/// Linux's policy numbers (`include/uapi/linux/sched.h`).
const SCHED_OTHER: u32 = 0;
const SCHED_FIFO: u32 = 1;
const SCHED_IDLE: u32 = 5;

struct Demo(Child);

impl Drop for Demo {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// (thread name, policy, real-time priority) of every thread of `pid`, from `/proc`.
fn threads(pid: u32) -> Vec<(String, u32, u32)> {
    let mut out = Vec::new();
    for task in std::fs::read_dir(format!("/proc/{pid}/task")).expect("/proc task dir") {
        let dir = task.expect("task entry").path();
        let Ok(stat) = std::fs::read_to_string(dir.join("stat")) else {
            continue; // the thread ended in between
        };
        let name = stat[stat.find('(').expect("(") + 1..stat.rfind(')').expect(")")].to_string();
        // Fields after the name, from field 3 (state) on: rt_priority is field 40, policy 41.
        let rest: Vec<&str> = stat[stat.rfind(')').expect(")") + 2..]
            .split_whitespace()
            .collect();
        let field = |n: usize| rest[n - 3].parse::<u32>().expect("number");
        out.push((name, field(41), field(40)));
    }
    out
}

fn config(dir: &std::path::Path, priority: u32) -> std::path::PathBuf {
    let path = dir.join("rt.toml");
    // The guard simulates at every step, so its speculation worker starts at once; without the
    // planner, whose searches of up to its time budget would hold both cores at real-time
    // priority.
    std::fs::write(
        &path,
        format!(
            "[daemon]\nrealtime_priority = {priority}\n[agent]\nsafe_rho = 0.0001\n[agent.planner]\nenabled = false\n[record]\nenabled = true\ndir = \"{}\"\n",
            path_str(&dir.join("logs"))
        ),
    )
    .expect("write config");
    path
}

/// Whether this process may take SCHED_FIFO priority 7: CAP_SYS_NICE in its effective set, or
/// RLIMIT_RTPRIO at least 7.
fn may_take_realtime_priority() -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let cap_eff = status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        .unwrap_or(0);
    const CAP_SYS_NICE: u32 = 23;
    let limits = std::fs::read_to_string("/proc/self/limits").unwrap_or_default();
    let rtprio = limits
        .lines()
        .find(|l| l.starts_with("Max realtime priority"))
        .and_then(|l| l.split_whitespace().nth(3))
        .and_then(|v| v.parse::<u32>().ok())
        .unwrap_or(0);
    cap_eff & (1 << CAP_SYS_NICE) != 0 || rtprio >= 7
}

#[test]
fn the_node_runs_at_the_configured_priority_and_the_console_and_recorder_below_it() {
    if !may_take_realtime_priority() {
        eprintln!("skipped: this test process has neither CAP_SYS_NICE nor RLIMIT_RTPRIO >= 7");
        return;
    }
    let tmp = TempDir::new("realtime");
    let cfg = config(tmp.path(), 7);
    let child = Command::new(env!("CARGO_BIN_EXE_gridsentry"))
        .args([
            "demo",
            "--config",
            path_str(&cfg),
            "--console",
            "127.0.0.1:0",
        ])
        .args(["--rate", "50", "--steps", "400"])
        .current_dir(common::root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start gridsentry demo");
    let mut demo = Demo(child);
    let pid = demo.0.id();
    let mut lines = BufReader::new(demo.0.stderr.take().expect("stderr"));
    let mut line = String::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while !line.contains("http://") {
        line.clear();
        let n = lines.read_line(&mut line).expect("read stderr");
        assert!(
            n > 0 && Instant::now() < deadline,
            "the demo printed no console address (is it allowed real-time priority?): {line}"
        );
    }
    std::thread::spawn(move || for _ in lines.lines() {});
    // The speculation worker starts with the first guarded decision.
    let mut seen = threads(pid);
    while !seen.iter().any(|t| t.0.starts_with("gridsentry-spec")) {
        assert!(Instant::now() < deadline, "no speculation worker: {seen:?}");
        std::thread::sleep(Duration::from_millis(100));
        seen = threads(pid);
    }
    let of = |prefix: &str| -> Vec<(u32, u32)> {
        seen.iter()
            .filter(|t| t.0.starts_with(prefix))
            .map(|t| (t.1, t.2))
            .collect()
    };
    // The main thread and the threads started unnamed carry the process's name.
    let unnamed: Vec<(u32, u32)> = seen
        .iter()
        .filter(|t| t.0 == "gridsentry")
        .map(|t| (t.1, t.2))
        .collect();
    assert!(
        !unnamed.is_empty() && unnamed.iter().all(|&p| p == (SCHED_FIFO, 7)),
        "the main thread: {seen:?}"
    );
    for decision_path in ["tokio-", "gridsentry-spec"] {
        let found = of(decision_path);
        assert!(!found.is_empty(), "no {decision_path} thread in {seen:?}");
        assert!(
            found.iter().all(|&p| p == (SCHED_FIFO, 7)),
            "{decision_path}: {found:?} (all threads: {seen:?})"
        );
    }
    assert_eq!(of("gridsentry-cons"), vec![(SCHED_IDLE, 0)], "{seen:?}");
    assert_eq!(of("gridsentry-reco"), vec![(SCHED_OTHER, 0)], "{seen:?}");
}

#[test]
fn a_priority_the_process_may_not_take_is_a_start_up_error_naming_the_key() {
    let tmp = TempDir::new("realtime-refused");
    let cfg = config(tmp.path(), 7);
    // Without CAP_SYS_NICE and with RLIMIT_RTPRIO 0, as an unprivileged service would run.
    let out = Command::new("setpriv")
        .args([
            "--inh-caps=-sys_nice",
            "--bounding-set=-sys_nice",
            "prlimit",
            "--rtprio=0",
        ])
        .arg(env!("CARGO_BIN_EXE_gridsentry"))
        .args(["demo", "--config", path_str(&cfg), "--steps", "5"])
        .current_dir(common::root())
        .output()
        .expect("run setpriv (util-linux)");
    common::assert_refused(
        &out,
        &[
            "daemon.realtime_priority = 7",
            "CAP_SYS_NICE",
            "LimitRTPRIO",
        ],
    );
    assert!(
        !tmp.path().join("logs").exists()
            || std::fs::read_dir(tmp.path().join("logs"))
                .map(|mut d| d.next().is_none())
                .unwrap_or(true),
        "a refused start wrote a log: {}",
        stderr(&out)
    );
}

#[test]
fn a_priority_out_of_range_names_the_key() {
    let tmp = TempDir::new("realtime-range");
    let cfg = config(tmp.path(), 100);
    let out = common::gridsentry(&["demo", "--config", path_str(&cfg), "--steps", "5"]);
    common::assert_refused(
        &out,
        &["daemon.realtime_priority is 100", "between 0 and 99"],
    );
}
