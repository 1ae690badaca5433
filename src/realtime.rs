//! Which threads run first: the decision path at real-time priority (`daemon.realtime_priority`),
//! the best-effort threads below everything else.
//!
//! Contract:
//! - With a priority N in 1..=99, [`enter`] puts the calling thread (the main thread of `run`
//!   and `demo`, before they start anything) under `SCHED_FIFO` at N. `replay` and `sim` stay
//!   on the ordinary scheduler: batch work at a live daemon's priority would starve it. Linux threads inherit their creator's
//!   policy, so every thread the node starts afterwards inherits it: the tokio runtime's
//!   workers (the daemon's decisions, the simulator's loop), the transports' receive threads,
//!   the guard's speculation worker, ONNX Runtime's pool. No normal-priority process on the
//!   machine (a browser, a build, an SSE client) can then take a core from a decision.
//! - The best-effort threads step down as they start, whatever the node's policy: the
//!   console's thread to `SCHED_IDLE` ([`idle`]: it runs only on a core nothing else wants),
//!   the MCAP recorder's and the simulator's chronic prefetch to `SCHED_OTHER` ([`normal`]: a
//!   chunk compressed or a chronic decoded at the decision's priority would hold a core from
//!   it; the recorder's queue and the episode's length absorb the delay).
//! - Not allowed to (no `CAP_SYS_NICE` and `RLIMIT_RTPRIO` below N) is a start-up error naming
//!   the key and the ways to grant it; 0 (the default) changes nothing.
//! - Elsewhere than Linux, 0 is the only accepted value and the step-downs are skipped.
//!
//! `tests/realtime_priority.rs` reads each thread's policy from `/proc` while a demo runs.

#[derive(Debug, thiserror::Error)]
pub enum RealtimeError {
    #[error(
        "daemon.realtime_priority = {priority}: cannot run the decision path under SCHED_FIFO: {source} (grant CAP_SYS_NICE, e.g. run as root or `setcap cap_sys_nice+ep` on the binary, or raise RLIMIT_RTPRIO to at least {priority}, e.g. systemd's LimitRTPRIO={priority}; in a container the cgroup also needs a real-time budget, cpu.rt_runtime_us; or set it to 0)"
    )]
    NotPermitted {
        priority: u32,
        source: std::io::Error,
    },
    #[error(
        "daemon.realtime_priority = {0}: real-time priority is only supported on Linux; set it to 0"
    )]
    Unsupported(u32),
}

/// Puts the calling thread, and so every thread it starts afterwards, under `SCHED_FIFO` at
/// `priority`; nothing for 0. Call it before the node starts any thread.
pub fn enter(priority: u32) -> Result<(), RealtimeError> {
    if priority == 0 {
        return Ok(());
    }
    #[cfg(target_os = "linux")]
    {
        set_policy(libc::SCHED_FIFO, priority as libc::c_int)
            .map_err(|source| RealtimeError::NotPermitted { priority, source })
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err(RealtimeError::Unsupported(priority))
    }
}

/// The calling thread runs only when no other thread wants its core (`SCHED_IDLE`).
pub fn idle() {
    #[cfg(target_os = "linux")]
    step_down(libc::SCHED_IDLE, "SCHED_IDLE");
}

/// The calling thread runs under the ordinary time-sharing policy (`SCHED_OTHER`), below the
/// decision path when that runs at real-time priority.
pub fn normal() {
    #[cfg(target_os = "linux")]
    step_down(libc::SCHED_OTHER, "SCHED_OTHER");
}

#[cfg(target_os = "linux")]
fn step_down(policy: libc::c_int, name: &str) {
    if let Err(e) = set_policy(policy, 0) {
        let thread = std::thread::current();
        tracing::debug!(
            "{}: could not step down to {name}: {e}",
            thread.name().unwrap_or("a thread")
        );
    }
}

#[cfg(target_os = "linux")]
fn set_policy(policy: libc::c_int, priority: libc::c_int) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid, initialised `sched_param` that outlives the call, which only
    // reads it; `pid = 0` names the calling thread, and a failure (reported by the return
    // value) changes nothing.
    let rc = unsafe { libc::sched_setscheduler(0, policy, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}
