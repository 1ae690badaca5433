#!/usr/bin/env python3
"""Independent DDS peer for tests/transport_ros2.rs: Eclipse Cyclone DDS (PyPI `cyclonedds` 11.0.1).

The DDS types are built at run time by parsing `msgs/msg/*.msg` (the one definition of the wire
contract), with the ROS 2 name mangling: topic `/gridsentry/x` -> `rt/gridsentry/x`, type
`gridsentry_msgs/msg/X` -> `gridsentry_msgs::msg::dds_::X_`, final extensibility, XCDR1.

Modes (line protocol on stdout, one flushed line per event; errors on stderr):

  sub --topic recommendation --type Recommendation --expected FILE.json [--ignore-grid-id probe]
      Reader (reliable, volatile, keep-last 10). Prints READY, then FIRST at the first sample of any
      kind (so the other side can stop probing), and compares every field of the samples whose
      grid_id is not the ignored one against FILE.json (a JSON list of messages, in order, as
      serde_json writes the Rust structs). float32 fields compare as float32, float64 bit-exact.
      Exit 0 and `OK <messages> <fields>`; 1 and `MISMATCH <path> ...`; 2 and `TIMEOUT ...`.

  pub --topic telemetry --type GridTelemetry --data FILE.json [--probe-grid-id probe]
      Writer (reliable, volatile, keep-last 10). Prints READY, waits for a matched reader, writes
      data[0] with grid_id replaced by the probe id every 200 ms until stdin says GO, then writes
      every message of FILE.json, printing `CDR <i> <hex>` (its serialized payload, header + body)
      for each and `SENT <n>`; waits for acknowledgements, then for DONE or EOF on stdin.
      `--fields N` writes only the first N fields under the same type name (a peer whose
      contract differs, to check that undecodable samples are reported).

  describe
      Prints the parsed message definitions as JSON (no DDS).

ROS_DOMAIN_ID selects the domain (required for sub/pub). CYCLONEDDS_URI defaults to
cyclone_loopback.xml next to this file, which keeps Cyclone on `lo` (no multicast).
"""

import argparse
import json
import os
import pathlib
import queue
import struct
import sys
import threading
import time

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parent.parent
MSG_DIR = REPO / "msgs" / "msg"
PACKAGE = "gridsentry_msgs"

# Network safety: never start Cyclone with its default configuration (multicast on every
# interface) from this script.
os.environ.setdefault("CYCLONEDDS_URI", (HERE / "cyclone_loopback.xml").as_uri())

try:
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import make_idl_struct
    from cyclonedds.idl import types as T
    from cyclonedds.idl.annotations import final
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
except ImportError as e:
    print(f"cyclone_peer: the Cyclone DDS Python binding is missing ({e}); "
          f"install it with: {sys.executable} -m pip install cyclonedds==11.0.1",
          file=sys.stderr, flush=True)
    sys.exit(3)

PRIMITIVES = {
    "bool": bool,
    "byte": T.uint8,
    "char": T.uint8,
    "int8": T.int8,
    "uint8": T.uint8,
    "int16": T.int16,
    "uint16": T.uint16,
    "int32": T.int32,
    "uint32": T.uint32,
    "int64": T.int64,
    "uint64": T.uint64,
    "float32": T.float32,
    "float64": T.float64,
}
INTEGERS = {"byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64"}

# builtin_interfaces as ROS 2 defines them (not part of msgs/).
BUILTIN = {
    "builtin_interfaces/Time": [("sec", "int32"), ("nanosec", "uint32")],
    "builtin_interfaces/Duration": [("sec", "int32"), ("nanosec", "uint32")],
}


def fail(message):
    print(f"cyclone_peer: {message}", file=sys.stderr, flush=True)
    sys.exit(3)


# ---------------------------------------------------------------------------------------------
# .msg parsing -> type descriptions -> Cyclone IdlStruct classes
# ---------------------------------------------------------------------------------------------

class Struct:
    """A message type: ROS name, field list [(name, kind)], and its Cyclone class."""

    def __init__(self, ros_name, fields, cls):
        self.ros_name = ros_name
        self.fields = fields
        self.cls = cls


# kind: ("prim", name) | ("string", bound) | ("struct", Struct) | ("seq", kind, bound) |
#       ("array", kind, n)

def parse_msg(text):
    """[(type_text, field_name)] of a .msg text: comments, blank lines and constants dropped."""
    fields = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split(None, 1)
        if len(parts) != 2:
            raise ValueError(f"cannot parse .msg line {raw!r}")
        type_text, rest = parts
        name = rest.split()[0]
        if "=" in name or rest[len(name):].lstrip().startswith("="):
            continue  # constant, e.g. `uint8 KIND_TOPOLOGY=1` or `int32 X = 3`
        fields.append((type_text, name))  # an optional default value may follow the name
    return fields


class Registry:
    def __init__(self, msg_dir):
        self.msg_dir = pathlib.Path(msg_dir)
        self.structs = {}

    def struct(self, ros_name, _stack=()):
        """`pkg/Name` (or bare `Name` of this package) -> Struct, building dependencies first."""
        if "/" not in ros_name:
            ros_name = f"{PACKAGE}/{ros_name}"
        pkg, _, name = ros_name.rpartition("/")
        pkg = pkg.removesuffix("/msg")
        ros_name = f"{pkg}/{name}"
        if ros_name in self.structs:
            return self.structs[ros_name]
        if ros_name in _stack:
            raise ValueError(f"recursive message type {ros_name}")
        if ros_name in BUILTIN:
            raw_fields = BUILTIN[ros_name]
        elif pkg == PACKAGE:
            path = self.msg_dir / f"{name}.msg"
            if not path.exists():
                raise ValueError(f"no definition for {ros_name} ({path})")
            raw_fields = [(n, t) for t, n in parse_msg(path.read_text())]
        else:
            raise ValueError(f"unsupported message type {ros_name}")
        fields = [(fname, self.kind(ftype, pkg, _stack + (ros_name,))) for fname, ftype in raw_fields]
        typename = f"{pkg}::msg::dds_::{name}_"
        cls = make_idl_struct(name, typename, {fname: idl_type(k) for fname, k in fields})
        cls = final(cls)
        s = Struct(ros_name, fields, cls)
        self.structs[ros_name] = s
        return s

    def kind(self, type_text, pkg, stack):
        if type_text.endswith("]"):
            base, _, size = type_text[:-1].partition("[")
            inner = self.kind(base, pkg, stack)
            if size == "":
                return ("seq", inner, None)
            if size.startswith("<="):
                return ("seq", inner, int(size[2:]))
            return ("array", inner, int(size))
        if type_text == "string":
            return ("string", None)
        if type_text.startswith("string<="):
            return ("string", int(type_text[len("string<="):]))
        if type_text in PRIMITIVES:
            return ("prim", type_text)
        if type_text in ("wstring",) or type_text.startswith("wstring<="):
            raise ValueError("wstring is not supported")
        # A message type: `pkg/Name` or a bare name of the same package.
        full = type_text if "/" in type_text else f"{pkg}/{type_text}"
        return ("struct", self.struct(full, stack))


def idl_type(kind):
    tag = kind[0]
    if tag == "prim":
        return PRIMITIVES[kind[1]]
    if tag == "string":
        return str if kind[1] is None else T.bounded_str[kind[1]]
    if tag == "struct":
        return kind[1].cls
    if tag == "seq":
        inner = idl_type(kind[1])
        return T.sequence[inner] if kind[2] is None else T.sequence[inner, kind[2]]
    if tag == "array":
        return T.array[idl_type(kind[1]), kind[2]]
    raise ValueError(kind)


def describe_kind(kind):
    tag = kind[0]
    if tag == "prim":
        return kind[1]
    if tag == "string":
        return "string" if kind[1] is None else f"string<={kind[1]}"
    if tag == "struct":
        return kind[1].ros_name
    if tag == "seq":
        return describe_kind(kind[1]) + ("[]" if kind[2] is None else f"[<={kind[2]}]")
    return describe_kind(kind[1]) + f"[{kind[2]}]"


# ---------------------------------------------------------------------------------------------
# JSON <-> samples, field-by-field comparison
# ---------------------------------------------------------------------------------------------

def from_json(kind, value):
    tag = kind[0]
    if tag == "prim":
        name = kind[1]
        if name == "bool":
            if not isinstance(value, bool):
                raise ValueError(f"expected bool, got {value!r}")
            return value
        if name in INTEGERS:
            return int(value)
        return float(value)
    if tag == "string":
        return str(value)
    if tag == "struct":
        s = kind[1]
        missing = [n for n, _ in s.fields if n not in value]
        if missing:
            raise ValueError(f"{s.ros_name}: missing fields {missing}")
        return s.cls(**{n: from_json(k, value[n]) for n, k in s.fields})
    return [from_json(kind[1], v) for v in value]


def f32_bits(x):
    return struct.pack("<f", x)


def f64_bits(x):
    return struct.pack("<d", x)


def compare(kind, expected, got, path, errors):
    """Compare one value; returns the number of leaf fields checked."""
    tag = kind[0]
    if tag == "prim":
        name = kind[1]
        if name == "float32":
            ok = f32_bits(float(expected)) == f32_bits(float(got))
        elif name == "float64":
            ok = f64_bits(float(expected)) == f64_bits(float(got))
        elif name == "bool":
            ok = isinstance(got, bool) and got == expected
        else:
            ok = int(got) == int(expected)
        if not ok:
            errors.append(f"{path}: expected {expected!r}, got {got!r}")
        return 1
    if tag == "string":
        if got != expected:
            errors.append(f"{path}: expected {expected!r}, got {got!r}")
        return 1
    if tag == "struct":
        n = 0
        for fname, fkind in kind[1].fields:
            n += compare(fkind, expected[fname], getattr(got, fname), f"{path}.{fname}", errors)
        return n
    got = list(got)
    if len(got) != len(expected):
        errors.append(f"{path}: expected {len(expected)} elements, got {len(got)}")
        return 1
    n = 1
    for i, (e, g) in enumerate(zip(expected, got)):
        n += compare(kind[1], e, g, f"{path}[{i}]", errors)
    return n


# ---------------------------------------------------------------------------------------------
# DDS
# ---------------------------------------------------------------------------------------------

def say(*parts):
    print(*parts, flush=True)


def qos():
    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(10),
    )


def domain_id():
    raw = os.environ.get("ROS_DOMAIN_ID", "")
    try:
        d = int(raw)
    except ValueError:
        fail(f"ROS_DOMAIN_ID must be set to a domain id, got {raw!r}")
    if not 0 <= d <= 232:
        fail(f"ROS_DOMAIN_ID {d} is out of range 0..=232")
    return d


def dds_topic_name(short):
    if not short.replace("_", "").isalnum():
        fail(f"bad topic {short!r}")
    return f"rt/gridsentry/{short}"


def stdin_lines():
    q = queue.Queue()

    def pump():
        for line in sys.stdin:
            q.put(line.strip())
        q.put(None)  # EOF

    threading.Thread(target=pump, daemon=True).start()
    return q


def run_sub(args, registry):
    s = registry.struct(args.type)
    expected = json.loads(pathlib.Path(args.expected).read_text())
    dp = DomainParticipant(domain_id())
    topic = Topic(dp, dds_topic_name(args.topic), s.cls, qos=qos())
    reader = DataReader(dp, topic, qos=qos())
    say("READY", dds_topic_name(args.topic), s.cls.__idl_typename__)
    received = []
    first = False
    deadline = time.monotonic() + args.timeout
    while len(received) < len(expected) and time.monotonic() < deadline:
        samples = [x for x in reader.take(N=64) if isinstance(x, s.cls)]
        for x in samples:
            if not first:
                say("FIRST")
                first = True
            if args.ignore_grid_id is not None and getattr(x, "grid_id", None) == args.ignore_grid_id:
                continue
            received.append(x)
        if not samples:
            time.sleep(0.01)
    if len(received) < len(expected):
        say("TIMEOUT", f"received {len(received)} of {len(expected)}")
        return 2
    errors = []
    fields = 0
    for i, (e, g) in enumerate(zip(expected, received)):
        fields += compare(("struct", s), e, g, f"[{i}]", errors)
    extra = len(received) - len(expected)
    if extra > 0:
        errors.append(f"{extra} unexpected extra samples")
    if errors:
        for err in errors[:20]:
            say("MISMATCH", err)
        return 1
    say("OK", len(expected), fields)
    return 0


def truncated(s, n):
    """The same DDS type name with only the first `n` fields: a peer with a different contract."""
    fields = s.fields[:n]
    name = s.cls.__name__ + "Truncated"
    cls = final(make_idl_struct(name, s.cls.__idl_typename__, {f: idl_type(k) for f, k in fields}))
    return Struct(s.ros_name, fields, cls)


def run_pub(args, registry):
    s = registry.struct(args.type)
    if args.fields is not None:
        s = truncated(s, args.fields)
    data = json.loads(pathlib.Path(args.data).read_text())
    if not data:
        fail("no data to publish")
    samples = [from_json(("struct", s), d) for d in data]
    control = stdin_lines()
    dp = DomainParticipant(domain_id())
    topic = Topic(dp, dds_topic_name(args.topic), s.cls, qos=qos())
    writer = DataWriter(dp, topic, qos=qos())
    say("READY", dds_topic_name(args.topic), s.cls.__idl_typename__)
    deadline = time.monotonic() + args.timeout
    while not writer.get_matched_subscriptions():
        if time.monotonic() > deadline:
            say("TIMEOUT", "no matched reader")
            return 2
        time.sleep(0.02)
    say("MATCHED")
    probe = dict(data[0])
    probe["grid_id"] = args.probe_grid_id
    probe = from_json(("struct", s), probe)
    go = False
    while not go:
        if time.monotonic() > deadline:
            say("TIMEOUT", "no GO")
            return 2
        writer.write(probe)
        try:
            line = control.get(timeout=0.2)
        except queue.Empty:
            continue
        if line is None:
            fail("stdin closed before GO")
        go = line == "GO"
    for i, x in enumerate(samples):
        writer.write(x)
        say("CDR", i, x.serialize().hex())
        time.sleep(0.01)
    say("SENT", len(samples))
    writer.wait_for_acks(duration(seconds=5))
    while time.monotonic() < deadline:
        try:
            line = control.get(timeout=0.2)
        except queue.Empty:
            continue
        if line is None or line == "DONE":
            break
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--msg-dir", default=str(MSG_DIR))
    sub = ap.add_subparsers(dest="mode", required=True)
    p_sub = sub.add_parser("sub")
    p_sub.add_argument("--topic", required=True)
    p_sub.add_argument("--type", required=True)
    p_sub.add_argument("--expected", required=True)
    p_sub.add_argument("--ignore-grid-id", default=None)
    p_sub.add_argument("--timeout", type=float, default=25.0)
    p_pub = sub.add_parser("pub")
    p_pub.add_argument("--topic", required=True)
    p_pub.add_argument("--type", required=True)
    p_pub.add_argument("--data", required=True)
    p_pub.add_argument("--probe-grid-id", default="probe")
    p_pub.add_argument("--fields", type=int, default=None,
                       help="publish only the first N fields under the same type name (a bad peer)")
    p_pub.add_argument("--timeout", type=float, default=25.0)
    sub.add_parser("describe")
    args = ap.parse_args()

    registry = Registry(args.msg_dir)
    try:
        if args.mode == "describe":
            out = {}
            for path in sorted(pathlib.Path(args.msg_dir).glob("*.msg")):
                st = registry.struct(path.stem)
                out[st.ros_name] = {
                    "dds_type": st.cls.__idl_typename__,
                    "fields": [f"{describe_kind(k)} {n}" for n, k in st.fields],
                }
            say(json.dumps(out, indent=1))
            return 0
        if args.mode == "sub":
            return run_sub(args, registry)
        return run_pub(args, registry)
    except ValueError as e:
        fail(str(e))


if __name__ == "__main__":
    sys.exit(main())
