//! `transport.ros2_options.loopback_only` (the default) keeps `gridsentry run --ros2` on
//! 127.0.0.1: every UDP socket of the daemon is bound to the loopback
//! address or to the DDS multicast group (`ss -ulpn`), an Eclipse Cyclone DDS writer in another
//! network namespace that addresses the host's veth address is never matched and none of its
//! samples reach the daemon, while a peer on loopback still gets its recommendations.
//!
//! The off-host peer: a network namespace made by this test with one veth pair (10.200.0.1/24 on
//! the host side, 10.200.0.2/24 inside, nothing else), Cyclone (`tools/tests/cyclone_peer.py`)
//! bound to the inner end with the host address as its only discovery peer, and
//! `tools/tests/udp_relay.py` forwarding whatever Cyclone sends to the node's advertised
//! 127.0.0.1 locators to the same ports on 10.200.0.1, as a remote sender that knows the ports
//! would. With wildcard sockets (RustDDS upstream) that writer matches and its samples are
//! received; with the sockets on 127.0.0.1 nothing arrives. The namespace part needs root
//! (CAP_NET_ADMIN): without it the test says so on stderr and checks the rest.
//!
//! Network safety: the only non-loopback addresses are those of the test's own veth pair, which
//! it deletes with the namespace (also when it fails).

use std::io::{BufRead, BufReader, Write};
use std::net::Ipv4Addr;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use gridsentry::msgs::{GridTelemetry, RosMessage, Time, Topic};

mod common;

const HOST_ADDR: &str = "10.200.0.1";
const NS_ADDR: &str = "10.200.0.2";
/// The DDS multicast group RustDDS listens on (SPDP and user traffic).
const DDS_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 0, 1);
const SIM_STEPS: u64 = 10;
/// How long the off-host writer waits for a match (matching on loopback takes 1–3 s).
const ATTACKER_WAIT_S: u64 = 10;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> PathBuf {
    common::venv_python("the Cyclone DDS peer needs the project's .venv")
}

/// A domain of its own (213..=232), away from tests/transport_ros2.rs (100..212).
fn test_domain() -> u16 {
    213 + (std::process::id() % 20) as u16
}

fn is_root() -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("Uid:"))
        .and_then(|uids| uids.split_whitespace().nth(1))
        .is_some_and(|euid| euid == "0")
}

fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn ip(args: &[&str]) {
    run_ok(Command::new("ip").args(args));
}

/// A network namespace with one veth pair, deleted on drop.
struct Netns {
    name: String,
    host_if: String,
    inner_if: String,
}

impl Netns {
    fn create() -> Netns {
        let id = std::process::id() % 100_000;
        let ns = Netns {
            name: format!("gs-lo-{id}"),
            host_if: format!("gsh{id}"),
            inner_if: format!("gsn{id}"),
        };
        ip(&["netns", "add", &ns.name]);
        ip(&[
            "link",
            "add",
            &ns.host_if,
            "type",
            "veth",
            "peer",
            "name",
            &ns.inner_if,
        ]);
        ip(&["link", "set", &ns.inner_if, "netns", &ns.name]);
        ip(&[
            "addr",
            "add",
            &format!("{HOST_ADDR}/24"),
            "dev",
            &ns.host_if,
        ]);
        ip(&["link", "set", &ns.host_if, "up"]);
        let inner = |args: &[&str]| {
            let mut all = vec!["-n", ns.name.as_str()];
            all.extend_from_slice(args);
            ip(&all);
        };
        inner(&["addr", "add", &format!("{NS_ADDR}/24"), "dev", &ns.inner_if]);
        inner(&["link", "set", &ns.inner_if, "up"]);
        inner(&["link", "set", "lo", "up"]);
        ns
    }

    /// `cmd` run inside the namespace.
    fn command(&self, program: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.name]).arg(program);
        c
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = Command::new("ip")
            .args(["link", "del", &self.host_if])
            .output();
        let _ = Command::new("ip")
            .args(["netns", "del", &self.name])
            .output();
    }
}

/// A child process killed on drop, its stdout lines on a channel.
struct Proc {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<String>,
    log: Vec<String>,
}

impl Proc {
    fn spawn(cmd: &mut Command) -> Proc {
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {cmd:?}: {e}"));
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let stdin = child.stdin.take();
        Proc {
            child,
            stdin,
            lines,
            log: Vec::new(),
        }
    }

    fn expect(&mut self, prefix: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) => {
                    self.log.push(l.clone());
                    if l.starts_with(prefix) {
                        return l;
                    }
                }
                Err(_) => panic!("no {prefix:?} line; output so far: {:#?}", self.log),
            }
        }
    }

    fn send(&mut self, line: &str) {
        if let Some(stdin) = self.stdin.as_mut() {
            let _ = writeln!(stdin, "{line}");
            let _ = stdin.flush();
        }
    }

    /// Close stdin, wait for the exit (killed after `timeout`), return every stdout line.
    fn finish(mut self, timeout: Duration) -> (std::process::ExitStatus, Vec<String>) {
        drop(self.stdin.take());
        let deadline = Instant::now() + timeout;
        let status = loop {
            if let Some(status) = self.child.try_wait().expect("child status") {
                break status;
            }
            assert!(
                Instant::now() < deadline,
                "child did not exit; output: {:#?}",
                self.log
            );
            std::thread::sleep(Duration::from_millis(50));
        };
        while let Ok(l) = self.lines.recv_timeout(Duration::from_millis(500)) {
            self.log.push(l);
        }
        (status, std::mem::take(&mut self.log))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The daemon, killed if the test fails before it stops it.
struct KillOnDrop(Option<Child>);

impl KillOnDrop {
    fn child(&mut self) -> &mut Child {
        self.0.as_mut().expect("daemon child")
    }
}

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// The local addresses of the UDP sockets of process `pid`, from `ss -ulpnH`.
fn udp_sockets(pid: u32) -> Vec<(String, u16)> {
    let out = Command::new("ss")
        .args(["-u", "-a", "-l", "-p", "-n", "-H"])
        .output()
        .unwrap_or_else(|e| panic!("cannot run ss (install iproute2): {e}"));
    assert!(out.status.success(), "ss failed");
    let tag = format!("pid={pid},");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.contains(&tag))
        .map(|l| {
            let local = l
                .split_whitespace()
                .nth(3)
                .expect("ss local address column");
            let (addr, port) = local.rsplit_once(':').expect("address:port");
            (
                addr.trim_matches(['[', ']']).to_string(),
                port.parse().expect("port number"),
            )
        })
        .collect()
}

fn now_stamp() -> Time {
    let d = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("clock after 1970");
    Time {
        sec: i32::try_from(d.as_secs()).expect("seconds fit i32"),
        nanosec: d.subsec_nanos(),
    }
}

#[test]
fn loopback_only_daemon_is_unreachable_off_loopback() {
    let t0 = Instant::now();
    let domain = test_domain();
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_gridsentry"));
    let mut daemon = KillOnDrop(Some(
        Command::new(&bin)
            .current_dir(root())
            .args(["run", "--ros2", "--no-iceoryx2", "--no-record"])
            .args(["--model", "do-nothing", "--duration", "60", "--json"])
            .env("ROS_DOMAIN_ID", domain.to_string())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start gridsentry run --ros2"),
    ));
    let pid = daemon.child().id();

    // (a) Every socket on 127.0.0.0/8, or on the multicast group (loopback membership only).
    // RustDDS opens two multicast and two unicast listeners and one sender.
    let deadline = Instant::now() + Duration::from_secs(20);
    let sockets = loop {
        let s = udp_sockets(pid);
        if s.len() >= 5 {
            // Let a late socket appear too.
            std::thread::sleep(Duration::from_millis(300));
            break udp_sockets(pid);
        }
        if let Ok(Some(status)) = daemon.child().try_wait() {
            panic!("the daemon exited before opening its DDS sockets: {status}");
        }
        assert!(
            Instant::now() < deadline,
            "the daemon opened {} UDP sockets: {s:?}",
            s.len()
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    eprintln!("daemon UDP sockets: {sockets:?}");
    for (addr, port) in &sockets {
        let ip: Ipv4Addr = addr
            .parse()
            .unwrap_or_else(|_| panic!("socket on {addr}:{port} is not IPv4 ({sockets:?})"));
        assert!(
            ip.is_loopback() || ip == DDS_GROUP,
            "socket bound to {addr}:{port}: loopback_only must bind 127.0.0.1 (all: {sockets:?})"
        );
    }
    let ports: Vec<String> = sockets.iter().map(|(_, p)| p.to_string()).collect();

    // (b) An off-host Cyclone writer (network namespace) addressing the host is not matched.
    if !is_root() {
        eprintln!(
            "SKIPPED the network-namespace part of this test: creating a namespace and a veth \
             pair needs root (CAP_NET_ADMIN); run the test as root to check that an off-host \
             DDS peer cannot reach the daemon"
        );
    } else {
        let ns = Netns::create();
        let dir = std::env::temp_dir().join(format!("gridsentry_loopback_{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let cyclone_cfg = dir.join("cyclone_netns.xml");
        std::fs::write(
            &cyclone_cfg,
            format!(
                r#"<?xml version="1.0" encoding="UTF-8"?>
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces><NetworkInterface name="{}"/></Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
      <Peers><Peer Address="{HOST_ADDR}"/></Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
"#,
                ns.inner_if
            ),
        )
        .expect("write Cyclone config");
        let data = dir.join("attacker_telemetry.json");
        let telemetry: Vec<GridTelemetry> = (1..=5)
            .map(|seq| GridTelemetry {
                stamp: now_stamp(),
                grid_id: "attacker".into(),
                seq,
                ..GridTelemetry::default()
            })
            .collect();
        std::fs::write(&data, serde_json::to_string(&telemetry).expect("json")).expect("write");

        let mut relay = Proc::spawn(
            ns.command(&python())
                .arg(root().join("tools/tests/udp_relay.py"))
                .args(["--ports", &ports.join(","), "--to", HOST_ADDR])
                .args(["--seconds", &(ATTACKER_WAIT_S + 5).to_string()]),
        );
        relay.expect("READY", Duration::from_secs(10));
        let mut writer = Proc::spawn(
            ns.command(&python())
                .arg(root().join("tools/tests/cyclone_peer.py"))
                .args(["pub", "--topic", Topic::Telemetry.short()])
                .args(["--type", GridTelemetry::NAME, "--data"])
                .arg(&data)
                .args(["--timeout", &ATTACKER_WAIT_S.to_string()])
                .env("ROS_DOMAIN_ID", domain.to_string())
                .env(
                    "CYCLONEDDS_URI",
                    format!("file://{}", cyclone_cfg.display()),
                ),
        );
        writer.expect("READY", Duration::from_secs(15));
        // A matched writer probes until GO; say GO at once so that it sends everything.
        writer.send("GO");
        let (status, log) = writer.finish(Duration::from_secs(ATTACKER_WAIT_S + 15));
        let (_, relay_log) = relay.finish(Duration::from_secs(ATTACKER_WAIT_S + 10));
        eprintln!("off-host writer: {status}, {log:?}; relay: {relay_log:?}");
        let _ = std::fs::remove_dir_all(&dir);
        assert!(
            !log.iter().any(|l| l == "MATCHED"),
            "a Cyclone writer on {NS_ADDR} (another network namespace) matched the loopback-only \
             daemon: {log:#?}"
        );
        assert!(
            log.iter().any(|l| l == "TIMEOUT no matched reader"),
            "the off-host writer should time out unmatched: {status}, {log:#?}"
        );
        drop(ns);
    }

    // A peer on loopback (the simulator, closed loop) gets a recommendation for every step.
    let sim = run_ok(
        Command::new(&bin)
            .current_dir(root())
            .args([
                "sim",
                "--ros2",
                "--no-iceoryx2",
                "--no-record",
                "--closed-loop",
            ])
            .args([
                "--steps",
                &SIM_STEPS.to_string(),
                "--adversary",
                "none",
                "--json",
            ])
            .env("ROS_DOMAIN_ID", domain.to_string())
            .stderr(Stdio::null()),
    );
    let sim: serde_json::Value = serde_json::from_slice(sim.stdout.trim_ascii()).expect("sim json");
    assert_eq!(sim["timeouts"], 0, "{sim}");
    assert_eq!(sim["episodes"][0]["recommendations"], SIM_STEPS, "{sim}");

    // The daemon received exactly the simulator's telemetry: nothing from the other namespace.
    run_ok(Command::new("kill").args(["-TERM", &pid.to_string()]));
    let out = daemon
        .0
        .take()
        .expect("daemon child")
        .wait_with_output()
        .expect("daemon exits");
    assert!(out.status.success(), "daemon: {}", out.status);
    let summary: serde_json::Value =
        serde_json::from_slice(out.stdout.trim_ascii()).expect("daemon --json summary");
    eprintln!("daemon status: {}", summary["status"]);
    assert_eq!(summary["status"]["received"], SIM_STEPS, "{summary}");
    assert_eq!(summary["status"]["published"], SIM_STEPS, "{summary}");
    eprintln!(
        "loopback_only_daemon_is_unreachable_off_loopback: {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}
