//! iceoryx2 local hardening (`docs/DEPLOYMENT.md`): a service that another
//! process created first with settings gridsentry cannot use stops the start with an error that
//! names the service, the setting and the fix (the service created by iceoryx2's Python binding,
//! `tools/tests/iceoryx_peer.py`); a private root path (`IceoryxOptions::root_path`) is created
//! 0700 and nothing iceoryx2 puts under it, nor the global management segment of its prefix in
//! `/dev/shm`, stays reachable by group or others (modes read with `stat`); a root path other
//! users can reach is refused.

use std::io::{BufRead, BufReader};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use gridsentry::msgs::{GridTelemetry, Message, Topic, now_ns};
use gridsentry::transport::iceoryx::{IceoryxOptions, IceoryxTransport, service_name, topic_qos};
use gridsentry::transport::{Inbound, Transport};
use tokio::sync::mpsc;

mod common;
use common::iceoryx_local::opts;
use common::iceoryx_peer;

fn unique(test: &str) -> String {
    format!("{test}{}x{}", std::process::id(), now_ns() % 1_000_000_000)
}

/// The mode bits of `path` from `stat` (an outside reader of the file system).
fn stat_mode(path: &Path) -> u32 {
    let out = Command::new("stat")
        .args(["-c", "%a"])
        .arg(path)
        .output()
        .expect("run stat");
    assert!(out.status.success(), "stat {}", path.display());
    u32::from_str_radix(String::from_utf8_lossy(&out.stdout).trim(), 8).expect("octal mode")
}

#[test]
fn existing_service_with_other_settings_is_a_clear_startup_error() {
    let prefix = format!("{}/", unique("gsincompat"));
    let service = service_name(&prefix, Topic::Telemetry);
    // Another process creates the telemetry service first, allowing one publisher only.
    let mut qos = iceoryx_peer::qos_json(topic_qos(Topic::Telemetry));
    qos["max_publishers"] = 1.into();
    let cfg = serde_json::json!({
        "msg_dir": common::root().join("msgs/msg"),
        "timeout_s": 10,
        "send": {"service": service, "type": Topic::Telemetry.ros_type(), "qos": qos,
                 "messages": []},
        "event": {"max_notifiers": 16, "max_listeners": 16, "max_nodes": 20},
    });
    let (mut peer, cfg_path) = iceoryx_peer::spawn(&cfg, "incompat");
    let mut lines = BufReader::new(peer.stdout.take().expect("stdout")).lines();
    let ready = lines.next().and_then(Result::ok).unwrap_or_default();
    assert_eq!(ready, "READY", "the Python peer did not create the service");

    let (tx, _rx) = mpsc::channel::<Inbound>(16);
    let err = IceoryxTransport::start(opts(&prefix, "daemon", &[], &[Topic::Telemetry]), tx)
        .expect_err("a service allowing one publisher cannot be used")
        .to_string();
    eprintln!("start-up error: {err}");
    for needed in [
        service.as_str(),
        "already exists with settings gridsentry cannot use",
        "max_publishers >= 4 (it has 1)",
        "Fix: stop the processes using",
        "--service-prefix",
        "transport.iceoryx2_options.root_path",
    ] {
        assert!(err.contains(needed), "{needed:?} missing in: {err}");
    }

    // The daemon says the same at start-up and exits with an error.
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_gridsentry"));
    let out = Command::new(bin)
        .current_dir(common::root())
        .args([
            "run",
            "--no-record",
            "--model",
            "do-nothing",
            "--duration",
            "5",
        ])
        .args(["--service-prefix", &prefix])
        .output()
        .expect("run the daemon");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the daemon started: {stderr}");
    assert!(
        stderr.contains(&service) && stderr.contains("max_publishers >= 4 (it has 1)"),
        "daemon stderr: {stderr}"
    );
    drop(peer.stdin.take());
    let _ = peer.wait();
    let _ = std::fs::remove_file(&cfg_path);
}

#[test]
fn private_root_path_is_owner_only() {
    let base = std::env::temp_dir().join(unique("gridsentry_iox_root"));
    let iox_root = base.join("iceoryx2");
    let file_prefix = format!("{}_", unique("gsp"));
    let private = |node: &str, publish: &[Topic], subscribe: &[Topic]| IceoryxOptions {
        root_path: Some(iox_root.clone()),
        file_prefix: Some(file_prefix.clone()),
        ..opts("", node, publish, subscribe)
    };
    let (tx, mut rx) = mpsc::channel::<Inbound>(64);
    let sub = IceoryxTransport::start(private("sub", &[], &[Topic::Telemetry]), tx)
        .expect("starts with a private root path");
    let (tx2, _rx2) = mpsc::channel::<Inbound>(64);
    let publisher = IceoryxTransport::start(private("pub", &[Topic::Telemetry], &[]), tx2)
        .expect("a second process of the same user shares it");

    // Both ends meet under the private root: one telemetry goes through.
    let telemetry = GridTelemetry {
        grid_id: "private".into(),
        seq: 1,
        ..GridTelemetry::default()
    };
    let deadline = Instant::now() + Duration::from_secs(10);
    let got = loop {
        assert!(
            Instant::now() < deadline,
            "no telemetry under the private root"
        );
        publisher
            .publish(&Message::Telemetry(telemetry.clone()))
            .expect("publish");
        std::thread::sleep(Duration::from_millis(50));
        if let Ok(inbound) = rx.try_recv() {
            break inbound;
        }
    };
    assert!(matches!(got.result, Ok((Message::Telemetry(ref t), _)) if t.grid_id == "private"));

    assert_eq!(stat_mode(&iox_root), 0o700, "root path mode");
    let mut entries = Vec::new();
    let mut stack = vec![iox_root.clone()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).expect("read dir").flatten() {
            let path = e.path();
            if std::fs::symlink_metadata(&path).expect("stat").is_dir() {
                stack.push(path.clone());
            }
            entries.push((path.clone(), stat_mode(&path)));
        }
    }
    eprintln!("under the private root: {entries:?}");
    assert!(
        entries.iter().any(|(p, _)| p.ends_with("services")),
        "iceoryx2 wrote no service files under {}: {entries:?}",
        iox_root.display()
    );
    for (path, mode) in &entries {
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:03o}", path.display());
    }
    let shm: Vec<(PathBuf, u32)> = std::fs::read_dir("/dev/shm")
        .expect("/dev/shm")
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&file_prefix))
        .map(|e| (e.path(), stat_mode(&e.path())))
        .collect();
    eprintln!("in /dev/shm with prefix {file_prefix}: {shm:?}");
    let mgmt: Vec<_> = shm
        .iter()
        .filter(|(p, _)| p.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert_eq!(mgmt.len(), 1, "one global management segment: {shm:?}");
    for (path, mode) in &shm {
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:03o}", path.display());
    }
    drop(publisher);
    drop(sub);
    for (path, _) in &mgmt {
        let _ = std::fs::remove_file(path);
    }
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn root_path_reachable_by_others_is_refused() {
    let base = std::env::temp_dir().join(unique("gridsentry_iox_open"));
    std::fs::create_dir_all(&base).expect("mkdir");
    std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    let (tx, _rx) = mpsc::channel::<Inbound>(4);
    let err = IceoryxTransport::start(
        IceoryxOptions {
            root_path: Some(base.clone()),
            ..opts("", "open_root", &[], &[Topic::Telemetry])
        },
        tx,
    )
    .expect_err("a 0755 root path is refused")
    .to_string();
    eprintln!("{err}");
    assert!(
        err.contains(&base.display().to_string()) && err.contains("mode 0755"),
        "{err}"
    );
    assert!(
        err.contains(&format!("chmod 700 {}", base.display())),
        "{err}"
    );
    assert_eq!(
        std::fs::metadata(&base).expect("stat").mode() & 0o777,
        0o755
    );
    let _ = std::fs::remove_dir_all(&base);
}
