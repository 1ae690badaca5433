//! The console's HTTP contract over a real recorded log (`gridsentry demo --record`, then
//! `gridsentry console --log`): the endpoints answer, bad requests are refused with the right
//! status and change nothing, a port already taken is a start-up error naming it, SIGTERM stops
//! it cleanly. What the endpoints say is checked against the log with the `mcap` Python reader
//! in `tools/tests/test_console.py`, and in a real browser there too.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{TempDir, gridsentry, path_str, stderr};
use serde_json::Value;

fn record_demo(dir: &Path) -> PathBuf {
    let out = gridsentry(&[
        "demo",
        "--record",
        path_str(dir),
        "--steps",
        "40",
        "--adversary",
        "random",
        "--json",
    ]);
    assert!(out.status.success(), "demo failed: {}", stderr(&out));
    common::mcap_in(dir).expect("the demo wrote no .mcap")
}

struct Served {
    child: Child,
    addr: SocketAddr,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(log: &Path) -> Served {
    let child = Command::new(env!("CARGO_BIN_EXE_gridsentry"))
        .args(["console", "--log", path_str(log), "--addr", "127.0.0.1:0"])
        .current_dir(common::root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start gridsentry console");
    // From here on, a failed assertion still kills and reaps the child (Served's Drop).
    let mut served = Served {
        child,
        addr: SocketAddr::from(([127, 0, 0, 1], 0)),
    };
    let mut lines = BufReader::new(served.child.stderr.take().expect("stderr"));
    let mut line = String::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        line.clear();
        let n = lines.read_line(&mut line).expect("read stderr");
        assert!(
            n > 0 && Instant::now() < deadline,
            "the console printed no address: {line}"
        );
        if let Some(rest) = line.split("at http://").nth(1) {
            served.addr = rest
                .split('/')
                .next()
                .expect("address")
                .parse()
                .expect("addr");
            // Keep draining stderr so the child never blocks on a full pipe.
            std::thread::spawn(move || for _ in lines.lines() {});
            return served;
        }
    }
}

/// One raw HTTP/1.1 exchange: (status, body).
fn exchange(addr: SocketAddr, request: &[u8]) -> (u16, String) {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(20))).ok();
    s.write_all(request).expect("send");
    let mut raw = Vec::new();
    let _ = s.read_to_end(&mut raw);
    let text = String::from_utf8_lossy(&raw).to_string();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = text.split("\r\n\r\n").nth(1).unwrap_or("").to_string();
    (status, body)
}

fn get(addr: SocketAddr, path: &str) -> (u16, String) {
    exchange(
        addr,
        format!(
            "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nConnection: close\r\n\r\n",
            addr.port()
        )
        .as_bytes(),
    )
}

fn get_json(addr: SocketAddr, path: &str) -> Value {
    let (code, body) = get(addr, path);
    assert_eq!(code, 200, "{path}: {body}");
    serde_json::from_str(&body).unwrap_or_else(|e| panic!("{path}: {e}: {body}"))
}

#[test]
fn replay_console_serves_the_log_and_refuses_bad_requests() {
    let tmp = TempDir::new("console-http");
    let log = record_demo(tmp.path());
    let served = serve(&log);
    let addr = served.addr;

    let info = get_json(addr, "/api/info");
    // grid2op's rte_case14_realistic: 14 substations, 20 lines.
    assert_eq!(info["substations"].as_array().map(Vec::len), Some(14));
    assert_eq!(info["lines"].as_array().map(Vec::len), Some(20));
    assert_eq!(info["mode"], "replay");
    assert_eq!(info["layout"]["unplaced"].as_array().map(Vec::len), Some(0));
    let frames = info["frames"].as_array().map(Vec::len).unwrap_or(0);
    assert_eq!(
        frames, 40,
        "one frame per telemetry step of the 40-step demo"
    );

    let before = get_json(addr, "/api/state?frame=5");
    assert_eq!(before["step"], 5);
    assert_eq!(before["lines"].as_array().map(Vec::len), Some(20));

    let port = addr.port();
    let bad: Vec<(String, u16)> = vec![
        (
            "GET /nope HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n".into(),
            404,
        ),
        (
            format!(
                "POST /api/state HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Length: 2\r\nConnection: close\r\n\r\n{{}}"
            ),
            405,
        ),
        (
            format!(
                "DELETE /api/events HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
            ),
            405,
        ),
        (
            format!(
                "GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Length: 5\r\nConnection: close\r\n\r\nhello"
            ),
            413,
        ),
        (
            format!(
                "GET /api/state?frame={} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n",
                "9".repeat(3000)
            ),
            414,
        ),
        (
            format!(
                "GET /api/state?frame=abc HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
            ),
            400,
        ),
        (
            format!(
                "GET /api/state?frame=40 HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
            ),
            400,
        ),
        (
            format!(
                "GET /api/state?step=1 HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
            ),
            400,
        ),
        (
            format!(
                "GET /api/state HTTP/1.1\r\nHost: rebound.example:{port}\r\nConnection: close\r\n\r\n"
            ),
            421,
        ),
        (
            format!(
                "GET /api/stream HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
            ),
            404,
        ),
    ];
    for (req, want) in &bad {
        let (code, body) = exchange(addr, req.as_bytes());
        assert_eq!(code, *want, "request {req:?} answered {code}: {body}");
    }
    // Garbage that is not HTTP at all: the connection is closed, the console keeps serving.
    let (code, _) = exchange(addr, b"\x16\x03\x01\x00\xff garbage\r\n\r\n");
    assert_ne!(code, 200);

    let after = get_json(addr, "/api/state?frame=5");
    let strip = |mut v: Value| {
        v.as_object_mut().map(|o| o.remove("console"));
        v
    };
    assert_eq!(
        strip(before),
        strip(after.clone()),
        "a request changed the state"
    );
    let refused = after["console"]["refused"].as_u64().unwrap_or(0);
    assert!(refused >= bad.len() as u64, "refusals not counted: {after}");

    let page = get(addr, "/");
    assert_eq!(page.0, 200);
    assert!(page.1.contains("<svg id=\"diagram\""));

    // SIGTERM: a clean stop.
    let mut served = served;
    let pid = served.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .expect("kill")
            .success()
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Some(s) = served.child.try_wait().expect("wait") {
            break s;
        }
        assert!(Instant::now() < deadline, "console did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "exit status {status}");
}

#[test]
fn a_taken_port_is_a_start_up_error_naming_the_address() {
    let tmp = TempDir::new("console-bind");
    let log = record_demo(tmp.path());
    let holder = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = holder.local_addr().expect("addr").to_string();
    let out = gridsentry(&["console", "--log", path_str(&log), "--addr", &addr]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(
        err.contains(&addr) && err.contains("cannot listen"),
        "{err}"
    );

    let out = gridsentry(&["console", "--log", path_str(&log), "--addr", "nowhere"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("not an address"), "{}", stderr(&out));
}

#[test]
fn a_file_that_is_not_a_log_is_refused_by_name() {
    let tmp = TempDir::new("console-badlog");
    let f = tmp.path().join("notes.mcap");
    std::fs::write(&f, b"not an mcap file at all").expect("write");
    let out = gridsentry(&["console", "--log", path_str(&f), "--addr", "127.0.0.1:0"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("notes.mcap"), "{}", stderr(&out));
}
