#!/usr/bin/env python3
"""Independent iceoryx2 peer for tests/transport_iceoryx.rs (not a pytest module).

Opens gridsentry's iceoryx2 services with the Python binding (iceoryx2 0.10.0), decodes and
encodes the CDR payloads with an independent implementation (rosbags, typestore built from the
`msgs/msg/*.msg` texts on top of ROS 2 Jazzy), and recomputes the schema hash of the FrameHeader
from the `.msg` files itself (FNV-1a 64 of the `ros2msg` schema text: the type's text, then for
each dependency a line of 80 '=', `MSG: pkg/Type` and its text).

Usage: iceoryx_peer.py CONFIG.json, with
  {"msg_dir": "...", "timeout_s": 10,
   "recv": {"service": "...", "type": "gridsentry_msgs/msg/Recommendation", "qos": {...},
            "expected": [<message as JSON>, ...]},
   "send": {"service": "...", "type": "gridsentry_msgs/msg/GridTelemetry", "qos": {...},
            "messages": [<message as JSON>, ...]},
   "event": {"max_notifiers": 16, "max_listeners": 16, "max_nodes": 20}}
Protocol on stdout: `READY` (ports created), `RECV_OK n` (all expected messages received and
equal field by field), `SENT n`; then it waits for EOF on stdin before it exits (so its samples
stay valid until the Rust side has read them). On any failure: `FAIL <reason>` and exit code 1.
"""

import ctypes
import json
import sys
import time
from pathlib import Path

import iceoryx2 as iox2
import numpy as np
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.store import Nodetype

PACKAGE = "gridsentry_msgs"
TIME_TEXT = "int32 sec\nuint32 nanosec\n"
# The dependency closure of each top-level type, in the order the schema lists them
# (src/msgs/mod.rs `RosMessage::DEPENDENCIES`).
DEPENDENCIES = {
    "GridInfo": ["builtin_interfaces/Time"],
    "GridTelemetry": ["builtin_interfaces/Time"],
    "GridAction": [],
    "Candidate": ["gridsentry_msgs/GridAction"],
    "Recommendation": [
        "builtin_interfaces/Time",
        "gridsentry_msgs/GridAction",
        "gridsentry_msgs/Candidate",
    ],
    "GridEvent": ["builtin_interfaces/Time"],
    "NodeStatus": ["builtin_interfaces/Time"],
}


class FrameHeader(ctypes.Structure):
    """Mirror of the Rust `#[repr(C)] FrameHeader` user header."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("publish_ns", ctypes.c_uint64),
        ("schema_hash", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "FrameHeader"


class Failure(Exception):
    pass


def fnv1a64(data: bytes) -> int:
    h = 0xCBF29CE484222325
    for b in data:
        h ^= b
        h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def msg_text(msg_dir: Path, dep: str) -> str:
    if dep == "builtin_interfaces/Time":
        return TIME_TEXT
    pkg, name = dep.split("/")
    assert pkg == PACKAGE, dep
    return (msg_dir / f"{name}.msg").read_text()


def schema_hash(msg_dir: Path, ros_type: str) -> int:
    name = ros_type.rsplit("/", 1)[-1]
    s = (msg_dir / f"{name}.msg").read_text()
    for dep in DEPENDENCIES[name]:
        if not s.endswith("\n"):
            s += "\n"
        s += "=" * 80 + "\n" + f"MSG: {dep}\n" + msg_text(msg_dir, dep)
    return fnv1a64(s.encode())


def make_typestore(msg_dir: Path):
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(msg_dir.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


NUMPY_TYPES = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "uint8": np.uint8,
    "int8": np.int8,
    "uint16": np.uint16,
    "int16": np.int16,
    "uint32": np.uint32,
    "int32": np.int32,
    "uint64": np.uint64,
    "int64": np.int64,
    "float32": np.float32,
    "float64": np.float64,
}


def fields_of(store, typename):
    return store.fielddefs[typename][1]


def check_scalar(kind: str, got, want, path: str):
    if kind == "string":
        ok = isinstance(got, str) and got == want
    elif kind == "bool":
        ok = bool(got) == want and isinstance(want, bool)
    elif kind in ("float32", "float64"):
        dtype = NUMPY_TYPES[kind]
        ok = dtype(got) == dtype(want) and float(got) == float(dtype(want))
    else:
        ok = int(got) == int(want)
    if not ok:
        raise Failure(f"{path}: got {got!r}, expected {want!r} ({kind})")


def check(store, typename: str, got, want: dict, path: str):
    """Every field of `typename` in the decoded `got` against the JSON `want`."""
    fdefs = fields_of(store, typename)
    names = [n for n, _ in fdefs]
    if sorted(names) != sorted(want.keys()):
        raise Failure(f"{path}: fields {names} vs expected keys {sorted(want.keys())}")
    for name, (nodetype, detail) in fdefs:
        g, w, p = getattr(got, name), want[name], f"{path}.{name}"
        if nodetype == Nodetype.BASE:
            check_scalar(detail[0], g, w, p)
        elif nodetype == Nodetype.NAME:
            check(store, detail, g, w, p)
        elif nodetype in (Nodetype.SEQUENCE, Nodetype.ARRAY):
            (inner_type, inner_detail), _count = detail
            if len(g) != len(w):
                raise Failure(f"{p}: length {len(g)} vs {len(w)}")
            for i, (gi, wi) in enumerate(zip(g, w)):
                if inner_type == Nodetype.BASE:
                    check_scalar(inner_detail[0], gi, wi, f"{p}[{i}]")
                else:
                    check(store, inner_detail, gi, wi, f"{p}[{i}]")
        else:
            raise Failure(f"{p}: unsupported field kind {nodetype}")


def build(store, typename: str, value: dict):
    """A rosbags message object of `typename` from its JSON form."""
    kwargs = {}
    for name, (nodetype, detail) in fields_of(store, typename):
        v = value[name]
        if nodetype == Nodetype.BASE:
            kind = detail[0]
            kwargs[name] = v if kind in ("string", "bool") else NUMPY_TYPES[kind](v).item()
        elif nodetype == Nodetype.NAME:
            kwargs[name] = build(store, detail, v)
        else:
            (inner_type, inner_detail), _count = detail
            if inner_type == Nodetype.BASE and inner_detail[0] != "string":
                kwargs[name] = np.array(v, dtype=NUMPY_TYPES[inner_detail[0]])
            elif inner_type == Nodetype.BASE:
                kwargs[name] = list(v)
            else:
                kwargs[name] = [build(store, inner_detail, x) for x in v]
    return store.types[typename](**kwargs)


def pubsub_service(node, service: str, qos: dict):
    return (
        node.service_builder(iox2.ServiceName.new(service))
        .publish_subscribe(iox2.Slice[ctypes.c_uint8])
        .user_header(FrameHeader)
        .enable_safe_overflow(qos["enable_safe_overflow"])
        .subscriber_max_buffer_size(qos["subscriber_max_buffer_size"])
        .history_size(qos["history_size"])
        .max_publishers(qos["max_publishers"])
        .max_subscribers(qos["max_subscribers"])
        .max_nodes(qos["max_nodes"])
        .subscriber_max_borrowed_samples(qos["subscriber_max_borrowed_samples"])
        .open_or_create()
    )


def event_service(node, service: str, ev: dict):
    return (
        node.service_builder(iox2.ServiceName.new(service))
        .event()
        .max_notifiers(ev["max_notifiers"])
        .max_listeners(ev["max_listeners"])
        .max_nodes(ev["max_nodes"])
        .open_or_create()
    )


def say(line: str):
    print(line, flush=True)


def run(cfg: dict) -> None:
    msg_dir = Path(cfg["msg_dir"])
    timeout = float(cfg.get("timeout_s", 10))
    store = make_typestore(msg_dir)
    node = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new("gridsentry_py_peer"))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    ev = cfg["event"]

    recv = cfg.get("recv")
    send = cfg.get("send")
    if recv:
        rsvc = pubsub_service(node, recv["service"], recv["qos"])
        subscriber = rsvc.subscriber_builder().create()
        listener = event_service(node, recv["service"], ev).listener_builder().create()
        recv_hash = schema_hash(msg_dir, recv["type"])
    if send:
        ssvc = pubsub_service(node, send["service"], send["qos"])
        publisher = (
            ssvc.publisher_builder()
            .initial_max_slice_len(send["qos"]["initial_max_slice_len"])
            .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
            .create()
        )
        notifier = event_service(node, send["service"], ev).notifier_builder().create()
        send_hash = schema_hash(msg_dir, send["type"])
    say("READY")

    if recv:
        expected = recv["expected"]
        got = 0
        last_seq = None
        deadline = time.monotonic() + timeout
        while got < len(expected):
            left = deadline - time.monotonic()
            if left <= 0:
                raise Failure(f"timeout: received {got} of {len(expected)}")
            # Wake on the paired event service; the short timeout also covers a missed wake-up.
            listener.timed_wait(iox2.Duration.from_secs_f64(min(left, 0.1)))
            while True:
                sample = subscriber.receive()
                if sample is None:
                    break
                header = sample.user_header().contents
                if header.schema_hash != recv_hash:
                    raise Failure(
                        f"schema hash {header.schema_hash:016x}, expected {recv_hash:016x}"
                    )
                if last_seq is not None and header.seq != last_seq + 1:
                    raise Failure(f"seq {header.seq} after {last_seq}")
                last_seq = header.seq
                data = bytes(sample.payload().as_memory_view())
                msg = store.deserialize_cdr(data, recv["type"])
                if got >= len(expected):
                    raise Failure("more messages than expected")
                check(store, recv["type"], msg, expected[got], f"msg[{got}]")
                got += 1
        say(f"RECV_OK {got}")

    if send:
        for seq, value in enumerate(send["messages"]):
            data = bytes(store.serialize_cdr(build(store, send["type"], value), send["type"]))
            sample = publisher.loan_slice_uninit(len(data))
            header = sample.user_header().contents
            header.seq = seq
            header.publish_ns = time.time_ns()
            header.schema_hash = send_hash
            ctypes.memmove(sample.payload().as_ptr(), data, len(data))
            sample.assume_init().send()
            notifier.notify()
        say(f"SENT {len(send['messages'])}")

    # Keep the ports (and the samples in the Rust subscriber's queue) alive until told.
    sys.stdin.read()


def main() -> int:
    cfg = json.loads(Path(sys.argv[1]).read_text())
    try:
        run(cfg)
    except Failure as e:
        say(f"FAIL {e}")
        return 1
    except Exception as e:  # noqa: BLE001 - report anything to the Rust side
        say(f"FAIL {type(e).__name__}: {e}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
