//! Damaged logs: a corrupted unfinished log in the record directory never
//! stops a start, and no reader of logs (start-up recovery, `recover`, `inspect`, `replay`)
//! panics, aborts or makes a huge allocation on a mutated log: each gives an error naming the
//! problem or a partial result.
//!
//! - `a_corrupt_chunk_in_an_unfinished_log_does_not_stop_start_up`: a real daemon log whose
//!   message chunk holds a record length of 0x40_3480_0000 bytes (what a flipped byte in a zstd
//!   chunk decodes to; the crate reserved it and the process aborted), in the record directory of
//!   a restarted daemon; also `inspect` and `replay --compare-model` on that file.
//! - `mutated_logs_give_errors_or_partial_results`: bit flips at seeded random offsets,
//!   truncations at many offsets and huge length fields in record and chunk headers, over real
//!   daemon logs and recorder logs (zstd, lz4, uncompressed chunks), each read by the reader, the
//!   summary, replay's reader and recovery, under an allocator that records the largest request.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use gridsentry::msgs::{GridEvent, GridTelemetry, Message, NodeStatus, Recommendation, Time};
use gridsentry::record::{
    LogCompression, LogReader, Recorder, RecorderConfig, is_finished, read_contract_messages,
    read_log, recover_dir, recover_to, summarize,
};
use serde_json::Value;

mod common;

/// The system allocator, recording the largest single request.
struct Watch;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is passed unchanged to `System`, which upholds `GlobalAlloc`'s contract;
// the only addition is an atomic maximum, which neither allocates nor touches the memory.
unsafe impl GlobalAlloc for Watch {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: the caller's layout, as `GlobalAlloc::alloc` requires.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` with this layout (every allocation goes there).
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        // SAFETY: as for `dealloc`; `new_size` is the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Watch = Watch;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}
fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_gridsentry")
}
fn sandbox() -> PathBuf {
    root().join("data/l2rpn_case14_sandbox")
}

fn scratch(name: &str) -> PathBuf {
    common::scratch("record_fuzz", name)
}

fn run(cmd: &mut Command) -> Output {
    cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"))
}

fn describe(out: &Output) -> String {
    format!(
        "status {:?}\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// A finished log of the real daemon: `gridsentry demo` (greedy agent, sandbox) recording into
/// `dir`; returns its path.
fn demo_log(dir: &Path, steps: u32) -> PathBuf {
    let out = run(Command::new(bin())
        .args(["demo", "--model", "greedy", "--json", "--chronic", "0000"])
        .args(["--steps", &steps.to_string()])
        .arg("--dataset")
        .arg(sandbox())
        .arg("--record")
        .arg(dir));
    assert!(out.status.success(), "{}", describe(&out));
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    PathBuf::from(summary["mcap"].as_str().unwrap())
}

/// (offset, opcode, length) of the top-level records of an MCAP file, up to the footer.
fn records(bytes: &[u8]) -> Vec<(usize, u8, usize)> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() {
        let op = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push((at, op, len));
        if op == 0x02 {
            break;
        }
        at += 9 + len;
    }
    out
}

/// The file up to its Data End record: what a writer killed after its last chunk leaves.
fn unfinished(bytes: &[u8]) -> Vec<u8> {
    let data_end = records(bytes)
        .into_iter()
        .find(|r| r.1 == 0x0f)
        .expect("a Data End record");
    bytes[..data_end.0].to_vec()
}

/// Rewrites the largest zstd chunk of `src` so that its third record declares
/// 0x40_3480_0000 bytes (re-compressed with Python's `zstandard`, the chunk's CRC left as it
/// was), and drops the file's end (unfinished); writes the result to `dst`.
fn plant_huge_record_length(src: &Path, dst: &Path) {
    const SCRIPT: &str = r#"
import struct, sys, zstandard
b = open(sys.argv[1], "rb").read()
at, chunks = 8, []
while at + 9 <= len(b):
    op, ln = struct.unpack_from("<BQ", b, at)
    if op == 0x0F:
        break
    if op == 0x06:
        chunks.append((ln, at))
    at += 9 + ln
b = b[:at]
ln, at = max(chunks)
body = b[at + 9 : at + 9 + ln]
start, end, usize, crc, clen = struct.unpack_from("<QQQII", body, 0)
assert body[32 : 32 + clen] == b"zstd"
(csize,) = struct.unpack_from("<Q", body, 32 + clen)
data = zstandard.ZstdDecompressor().decompress(body[40 + clen : 40 + clen + csize], max_output_size=usize)
records, pos = [], 0
while pos < len(data):
    op, rl = struct.unpack_from("<BQ", data, pos)
    records.append(pos)
    pos += 9 + rl
assert len(records) >= 3, records
data = bytearray(data)
struct.pack_into("<Q", data, records[2] + 1, 0x4034800000)
comp = zstandard.ZstdCompressor().compress(bytes(data))
head = struct.pack("<QQQII", start, end, len(data), crc, clen) + b"zstd" + struct.pack("<Q", len(comp))
new = head + comp
out = b[:at] + struct.pack("<BQ", 0x06, len(new)) + new + b[at + 9 + ln :]
open(sys.argv[2], "wb").write(out)
"#;
    let python = root().join(".venv/bin/python");
    let out = run(Command::new(&python)
        .arg("-c")
        .arg(SCRIPT)
        .arg(src)
        .arg(dst));
    assert!(out.status.success(), "{}", describe(&out));
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_corrupt_chunk_in_an_unfinished_log_does_not_stop_start_up() {
    let src = scratch("startup_src");
    let good = demo_log(&src, 60);
    let dir = scratch("startup");
    let planted = dir.join("old-0.mcap");
    plant_huge_record_length(&good, &planted);
    // A log no recovery can read (its header record is cut), beside it.
    let magic_only = dir.join("old-1.mcap");
    std::fs::write(&magic_only, mcap::MAGIC).unwrap();
    let planted_bytes = std::fs::read(&planted).unwrap();

    // `inspect` and `replay --compare-model` on the planted file: a report, not an abort.
    let out = run(Command::new(bin()).arg("inspect").arg(&planted));
    assert!(out.status.success(), "inspect: {}", describe(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("read error:") && text.contains("old-0.mcap: corrupt data at offset"),
        "{text}"
    );
    let out = run(Command::new(bin())
        .arg("replay")
        .arg(&planted)
        .args(["--compare-model", "greedy", "--json", "--dataset"])
        .arg(sandbox()));
    assert!(out.status.success(), "replay: {}", describe(&out));
    let replay: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(replay["damaged_records"], 1, "{replay}");

    // A restart recording into that directory: starts, records, leaves no temporary file.
    for restart in 0..2 {
        let out = run(Command::new(bin())
            .args([
                "demo",
                "--model",
                "greedy",
                "--steps",
                "5",
                "--json",
                "--chronic",
                "0000",
            ])
            .arg("--dataset")
            .arg(sandbox())
            .arg("--record")
            .arg(&dir));
        assert!(
            out.status.success(),
            "restart {restart}: {}",
            describe(&out)
        );
        let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(summary["steps_survived"], 5, "{summary}");
        let files = names(&dir);
        assert!(
            !files.iter().any(|f| f.ends_with(".recover-tmp")),
            "restart {restart}: {files:?}"
        );
        if restart == 0 {
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(
                stderr.contains("old-1.mcap") && stderr.contains("moved it aside"),
                "{stderr}"
            );
        }
    }
    let files = names(&dir);
    // The planted log: recovered in place (the damaged chunk skipped), original kept.
    assert!(is_finished(&planted).unwrap());
    assert_eq!(
        std::fs::read(dir.join("old-0.mcap.unfinished")).unwrap(),
        planted_bytes
    );
    let mut r = read_log(&planted).unwrap();
    assert!(r.by_ref().all(|m| m.is_ok()));
    assert!(r.tail().finished);
    let meta: Vec<_> = r
        .metadata()
        .iter()
        .filter(|(n, _)| n == "gridsentry.recovery")
        .collect();
    assert_eq!(meta.len(), 1);
    assert_eq!(
        meta[0].1.get("corrupt_records").map(String::as_str),
        Some("1")
    );
    // The unreadable one: moved aside once, not met again.
    assert!(!magic_only.exists(), "{files:?}");
    assert_eq!(
        std::fs::read(dir.join("old-1.mcap.corrupt")).unwrap(),
        mcap::MAGIC
    );
    assert_eq!(
        files.iter().filter(|f| f.ends_with(".corrupt")).count(),
        1,
        "{files:?}"
    );
}

fn telemetry(step: u32) -> Message {
    let s = f64::from(step);
    Message::Telemetry(GridTelemetry {
        stamp: Time::from_nanos(1_700_000_000_000_000_000 + u64::from(step) * 5_000_000),
        grid_id: "l2rpn_case14_sandbox".into(),
        seq: u64::from(step),
        scenario: "0001".into(),
        step,
        a_or: (0..20)
            .map(|l| 100.0 + 13.25 * f64::from(l) + 1.5 * s)
            .collect(),
        p_or: (0..20).map(|l| 40.0 - f64::from(l) + 0.1 * s).collect(),
        line_status: (0..20).map(|l| l != step % 20).collect(),
        topo_vect: vec![1; 57],
        ..GridTelemetry::default()
    })
}

/// A recorder log with small chunks (many of them) of every topic but grid_info.
fn recorder_log(dir: &Path, compression: LogCompression) -> PathBuf {
    let mut cfg = RecorderConfig::new(dir);
    cfg.compression = compression;
    cfg.chunk_size = 3 * 1024;
    cfg.sync_on_flush = false;
    let mut rec = Recorder::create(cfg).unwrap();
    for step in 0..80u32 {
        let t = telemetry(step);
        let ns = 1_700_000_000_000_000_000 + u64::from(step) * 5_000_000;
        rec.write_message(&t, ns).unwrap();
        let r = Message::Recommendation(Recommendation {
            stamp: Time::from_nanos(ns),
            step,
            telemetry_seq: u64::from(step),
            model_id: "greedy".into(),
            ..Recommendation::default()
        });
        rec.write_message(&r, ns + 1).unwrap();
        if step % 10 == 0 {
            let e = Message::Event(GridEvent {
                stamp: Time::from_nanos(ns),
                scenario: "0001".into(),
                step,
                line: (step % 20) as i32,
                detail: "attack".into(),
                ..GridEvent::default()
            });
            rec.write_message(&e, ns + 2).unwrap();
            let st = Message::Status(NodeStatus {
                stamp: Time::from_nanos(ns),
                node: "gridsentry".into(),
                state: "running".into(),
                received: u64::from(step),
                ..NodeStatus::default()
            });
            rec.write_message(&st, ns + 3).unwrap();
        }
    }
    rec.finish().unwrap().remove(0)
}

/// xorshift64: the mutations are the same on every run.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Offsets of 8-byte length fields in `bytes`: every top-level record's length; in chunks the
/// uncompressed and compressed sizes; in uncompressed chunks every inner record's length.
fn length_fields(bytes: &[u8]) -> Vec<usize> {
    let mut out = Vec::new();
    for (at, op, len) in records(bytes) {
        out.push(at + 1);
        if op != 0x06 || at + 9 + len > bytes.len() {
            continue;
        }
        let body = &bytes[at + 9..at + 9 + len];
        let clen = u32::from_le_bytes(body[28..32].try_into().unwrap()) as usize;
        out.push(at + 9 + 16);
        out.push(at + 9 + 32 + clen);
        if clen == 0 {
            let data = &body[40..];
            let mut pos = 0;
            while pos + 9 <= data.len() {
                out.push(at + 9 + 40 + pos + 1);
                pos += 9 + u64::from_le_bytes(data[pos + 1..pos + 9].try_into().unwrap()) as usize;
            }
        }
    }
    out
}

/// Everything that reads a log, on one mutated file: the reader, the summary, replay's reader,
/// recovery to a copy and start-up recovery of a directory holding it. Returns a line saying
/// what came out (for the failure message). Panics only where a reader broke its contract.
fn read_everything(path: &Path, work: &Path) -> String {
    let mut said = Vec::new();
    match LogReader::open(path) {
        Err(e) => {
            assert!(e.to_string().contains(&*path.to_string_lossy()), "{e}");
            said.push(format!("open: {e}"));
        }
        Ok(mut r) => {
            let (mut ok, mut bad) = (0, 0);
            for item in r.by_ref() {
                match item {
                    Ok(_) => ok += 1,
                    Err(e) => {
                        let e = e.to_string();
                        assert!(e.contains(&*path.to_string_lossy()), "{e}");
                        bad += 1;
                    }
                }
            }
            assert_eq!(r.corrupt_records(), bad, "{path:?}");
            said.push(format!("read {ok} messages, {bad} damaged"));
        }
    }
    match summarize(path) {
        Ok(s) => said.push(format!("summary {} messages", s.messages)),
        Err(e) => said.push(format!("summary: {e}")),
    }
    match read_contract_messages(path) {
        Ok(c) => said.push(format!("replay {} messages", c.messages.len())),
        Err(e) => said.push(format!("replay: {e}")),
    }
    let copy = work.join("copy.mcap");
    match recover_to(path, &copy) {
        Ok(rep) => {
            assert!(is_finished(&copy).unwrap(), "{rep:?}");
            let n = read_log(&copy).unwrap().filter(|m| m.is_ok()).count() as u64;
            assert_eq!(n, rep.messages, "{rep:?}");
            said.push(format!("recovered {}", rep.messages));
        }
        Err(e) => said.push(format!("recover: {e}")),
    }
    let dir = work.join("dir");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(path, dir.join("log.mcap")).unwrap();
    let d = recover_dir(&dir).unwrap();
    let left = names(&dir);
    assert!(
        !left.iter().any(|f| f.ends_with(".recover-tmp")),
        "{left:?}"
    );
    if !d.failed.is_empty() {
        assert!(d.failed[0].moved_to.is_some(), "{d:?}");
        assert_eq!(left, ["log.mcap.corrupt"], "{d:?}");
    } else {
        assert!(is_finished(&dir.join("log.mcap")).unwrap(), "{d:?}");
    }
    said.join("; ")
}

#[test]
fn mutated_logs_give_errors_or_partial_results() {
    let src = scratch("fuzz_src");
    let mut corpus: Vec<(String, Vec<u8>)> = Vec::new();
    let demo = std::fs::read(demo_log(&src.join("demo"), 60)).unwrap();
    corpus.push(("demo unfinished".into(), unfinished(&demo)));
    corpus.push(("demo".into(), demo));
    for (name, c) in [
        ("zstd", LogCompression::Zstd),
        ("lz4", LogCompression::Lz4),
        ("none", LogCompression::None),
    ] {
        let bytes = std::fs::read(recorder_log(&src.join(name), c)).unwrap();
        corpus.push((format!("{name} unfinished"), unfinished(&bytes)));
    }
    let work = scratch("fuzz_work");
    let file = work.join("mutated.mcap");
    let mut rng = Rng(0x05ee_d304);
    let started = Instant::now();
    let mut mutations = 0;
    let mut partial = 0;
    let largest_file = corpus.iter().map(|(_, b)| b.len()).max().unwrap();
    for (name, bytes) in &corpus {
        assert!(
            records(bytes).iter().filter(|r| r.1 == 0x06).count() >= 2,
            "{name}"
        );
        let mut variants: Vec<(String, Vec<u8>)> = Vec::new();
        for _ in 0..50 {
            let at = rng.below(bytes.len());
            let bit = rng.below(8);
            let mut b = bytes.clone();
            b[at] ^= 1 << bit;
            variants.push((format!("bit {bit} of byte {at} flipped"), b));
        }
        for i in 1..=20 {
            let cut = bytes.len() * i / 21 + rng.below(64);
            variants.push((
                format!("cut at {cut}"),
                bytes[..cut.min(bytes.len())].to_vec(),
            ));
        }
        let fields = length_fields(bytes);
        for _ in 0..25 {
            let at = fields[rng.below(fields.len())];
            let value: u64 = match rng.below(4) {
                0 => u64::MAX,
                1 => 0x40_3480_0000,
                2 => 1 << (32 + rng.below(31)),
                _ => u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) + 1,
            };
            let mut b = bytes.clone();
            b[at..at + 8].copy_from_slice(&value.to_le_bytes());
            variants.push((format!("length at {at} set to {value:#x}"), b));
        }
        for (what, b) in variants {
            std::fs::write(&file, &b).unwrap();
            let said = std::panic::catch_unwind(|| read_everything(&file, &work))
                .unwrap_or_else(|_| panic!("{name}, {what}: a reader panicked"));
            if said.contains("recovered") {
                partial += 1;
            }
            mutations += 1;
        }
    }
    let largest = LARGEST.load(Ordering::Relaxed);
    eprintln!(
        "{mutations} mutated logs in {:.1} s, {partial} recovered (partly), largest allocation \
         {largest} bytes (largest log {largest_file} bytes)",
        started.elapsed().as_secs_f64()
    );
    assert!(mutations >= 400);
    assert!(partial > mutations / 2, "{partial} of {mutations}");
    // The readers buffer a chunk and its decompressed records; nothing near a corrupt length.
    assert!(
        largest < 4 << 20,
        "an allocation of {largest} bytes for logs of at most {largest_file} bytes"
    );
    assert!(started.elapsed() < Duration::from_secs(120));
}

/// The environment variable that makes this binary measure one read (the child of
/// `a_zstd_frame_asking_for_a_huge_window_costs_no_window_memory`).
const WINDOW_CHILD_ENV: &str = "GRIDSENTRY_ZSTD_WINDOW_CHILD";

/// This process's peak virtual memory (VmPeak), bytes. A buffer the zstd decoder mallocs
/// counts here in full even if it is never touched (C allocations bypass the watching
/// allocator above).
fn vm_peak() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmPeak:"))
        .and_then(|v| v.trim().strip_suffix("kB"))
        .and_then(|v| v.trim().parse().ok())
        .expect("VmPeak in /proc/self/status");
    kb * 1024
}

/// Sets the window descriptor of the zstd frame of every chunk of `bytes` to 2^`log` bytes.
/// The frames carry no content size (the recorder compresses streaming), so a streaming decoder
/// allocates the whole window; the data still decodes to the same records (a larger window
/// admits every smaller one), and the chunk CRC covers the uncompressed records, so the log
/// stays valid.
fn ask_for_windows(bytes: &mut [u8], log: u8) -> usize {
    let mut patched = 0;
    for (at, op, _) in records(bytes) {
        if op != 0x06 {
            continue;
        }
        let body = at + 9;
        let name_len_at = body + 8 + 8 + 8 + 4;
        let name_len =
            u32::from_le_bytes(bytes[name_len_at..name_len_at + 4].try_into().unwrap()) as usize;
        let name = &bytes[name_len_at + 4..name_len_at + 4 + name_len];
        assert_eq!(name, b"zstd");
        let frame = name_len_at + 4 + name_len + 8;
        assert_eq!(
            bytes[frame..frame + 4],
            [0x28, 0xb5, 0x2f, 0xfd],
            "zstd magic"
        );
        let descriptor = bytes[frame + 4];
        assert_eq!(
            descriptor & 0xe0,
            0,
            "frame with a content size or single segment ({descriptor:#x}): no window to ask for"
        );
        bytes[frame + 5] = (log - 10) << 3;
        patched += 1;
    }
    patched
}

/// Messages read from `path` and damaged records reported.
fn read_counts(path: &Path) -> (usize, u64) {
    let mut reader = read_log(path).unwrap();
    let messages = reader.by_ref().filter(|m| m.is_ok()).count();
    (messages, reader.corrupt_records())
}

#[test]
fn a_zstd_frame_asking_for_a_huge_window_costs_no_window_memory() {
    if let Ok(paths) = std::env::var(WINDOW_CHILD_ENV) {
        // The child: only this test runs in this process. The same read of the log as written
        // first warms up this thread's allocator (a new glibc arena reserves address space).
        let paths: Vec<&str> = paths.split('\n').collect();
        let (warm, _) = read_counts(Path::new(paths[0]));
        let before = vm_peak();
        let (huge, huge_damaged) = read_counts(Path::new(paths[1]));
        let after = vm_peak();
        let (large, large_damaged) = read_counts(Path::new(paths[2]));
        println!("\nWINDOW {warm} {huge} {huge_damaged} {large} {large_damaged} {before} {after}");
        return;
    }
    let dir = scratch("zstd_window");
    let log = recorder_log(&dir, LogCompression::Zstd);
    let (plain, _) = read_counts(&log);
    let original = std::fs::read(&log).unwrap();
    let variant = |log2: u8| {
        let mut bytes = original.clone();
        assert!(ask_for_windows(&mut bytes, log2) >= 2);
        let path = dir.join(format!("window-2^{log2}.mcap"));
        std::fs::write(&path, &bytes).unwrap();
        // Python's mcap reader (zstandard) reads the file: it is a valid log.
        let py = root().join(".venv/bin/python");
        let out = run(Command::new(&py)
            .arg("-c")
            .arg(
                "import sys\nfrom mcap.reader import make_reader\n\
                 r = make_reader(open(sys.argv[1], 'rb'))\n\
                 print(sum(1 for _ in r.iter_messages()))",
            )
            .arg(&path));
        assert!(out.status.success(), "{}", describe(&out));
        assert_eq!(
            String::from_utf8_lossy(&out.stdout).trim(),
            plain.to_string(),
            "the log asking for 2^{log2}-byte windows reads as the original in Python"
        );
        path
    };
    // zstd's default decoder limit (128 MiB), and the largest window admitted for small chunks.
    let (huge, large) = (variant(27), variant(23));
    let exe = std::env::current_exe().unwrap();
    let out = run(Command::new(exe)
        .args([
            "--exact",
            "a_zstd_frame_asking_for_a_huge_window_costs_no_window_memory",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(
            WINDOW_CHILD_ENV,
            format!("{}\n{}\n{}", log.display(), huge.display(), large.display()),
        ));
    assert!(out.status.success(), "{}", describe(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("WINDOW "))
        .unwrap_or_else(|| panic!("no measurement: {}", describe(&out)));
    let v: Vec<u64> = line.split(' ').map(|x| x.parse().unwrap()).collect();
    let [
        warm,
        huge_read,
        huge_damaged,
        large_read,
        large_damaged,
        before,
        after,
    ] = v[..]
    else {
        panic!("{line}");
    };
    eprintln!(
        "2^27 windows: {huge_read} messages, {huge_damaged} damaged chunks, peak virtual memory \
         {before} -> {after} bytes; 2^23 windows: {large_read} of {plain} messages"
    );
    assert_eq!(warm, plain as u64);
    // Before: the decoder allocated the 128 MiB window each header asks for, and read them.
    assert!(
        after - before < 16 << 20,
        "reading a log of small chunks raised the peak virtual memory by {} bytes",
        after - before
    );
    assert!(
        huge_damaged >= 2,
        "the chunks asking for 128 MiB are refused"
    );
    // A window within the cap still decodes.
    assert_eq!((large_read, large_damaged), (plain as u64, 0));
}
