//! The Python iceoryx2 peer of the iceoryx tests (`tools/tests/iceoryx_peer.py`): the QoS of a
//! topic as its config writes it, and the peer started on a config.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

use gridsentry::msgs::now_ns;
use gridsentry::transport::iceoryx::TopicQos;
use serde_json::Value;

use super::{root, venv_python};

pub fn qos_json(q: TopicQos) -> Value {
    serde_json::json!({
        "subscriber_max_buffer_size": q.subscriber_max_buffer_size,
        "history_size": q.history_size,
        "max_publishers": q.max_publishers,
        "max_subscribers": q.max_subscribers,
        "max_nodes": q.max_nodes,
        "subscriber_max_borrowed_samples": q.subscriber_max_borrowed_samples,
        "enable_safe_overflow": q.enable_safe_overflow,
        "initial_max_slice_len": q.initial_max_slice_len,
    })
}

/// The peer started on `cfg` (written to a temp file named after `tag`, returned for the caller
/// to remove), its stdin and stdout piped.
pub fn spawn(cfg: &Value, tag: &str) -> (Child, PathBuf) {
    let cfg_path = std::env::temp_dir().join(format!(
        "gridsentry_iox_{tag}_{}_{}.json",
        std::process::id(),
        now_ns()
    ));
    std::fs::write(&cfg_path, serde_json::to_vec(cfg).expect("json")).expect("write config");
    let child = Command::new(venv_python("iceoryx2==0.10.0, rosbags==0.11.9"))
        .arg(root().join("tools/tests/iceoryx_peer.py"))
        .arg(&cfg_path)
        .current_dir(root())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn the Python peer");
    (child, cfg_path)
}
