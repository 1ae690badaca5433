#!/usr/bin/env python3
"""Independent check of gridsentry MCAP logs with readers written by others.

Every message of every LOG is decoded twice:
  (a) mcap 1.6 `make_reader` + `mcap_ros2.decoder.DecoderFactory` (the indexed reader: it needs
      the summary, so this also checks that the file is finished), and
  (b) rosbags `rosbag2.Reader` on the bare .mcap, with the types registered from the embedded
      schemas (`get_types_from_msg`, as `AnyReader` does) and `deserialize_cdr`.
Both decodings must agree field by field; then the expectations are checked.

usage: check_mcap_log.py LOG [LOG ...] [--expect JSON]

JSON keys (all optional; counts are totals over all LOGs):
  counts      {topic: n}              exact number of messages per topic (topics not listed: 0)
  min_counts  {topic: n}              at least n messages
  types       {topic: ros_type}
  qos         {topic: {"durability": "transient_local", "reliability": "reliable", "depth": 1}}
  fields      [{"topic": t, "index": i, "field": "a.b[2].c", "value": v, "tol": 1e-9}]
              (index over that topic's messages in log order; pseudo-fields _log_time,
              _publish_time, _sequence)
  consecutive {topic: field}          the field counts up by 1 from its first value
  sequences   true                    each channel's sequence numbers count up by 1
Prints a one-line JSON report on success; exits 1 with the reasons on stderr otherwise.
"""
import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

SEP = "=" * 80 + "\n"


def plain(obj):
    """Decoded message (either library) -> plain Python data."""
    if isinstance(obj, np.ndarray):
        return [plain(x) for x in obj.tolist()]
    if isinstance(obj, (bytes, bytearray)):
        return list(obj)
    if isinstance(obj, (list, tuple)):
        return [plain(x) for x in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (bool, int, float, str)) or obj is None:
        return obj
    if dataclasses.is_dataclass(obj):
        names = [f.name for f in dataclasses.fields(obj)]
    else:
        names = list(getattr(obj, "__slots__", []))
    # rosbags lists `__msgtype__` and the .msg constants (upper case) among the fields.
    names = [n for n in names if not n.startswith("__") and not n.isupper()]
    return {n: plain(getattr(obj, n)) for n in names}


def same(a, b, path="msg"):
    """First difference between two plain values, or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return f"{path}: fields {sorted(a)} vs {sorted(b)}"
        for k in a:
            d = same(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = same(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return None
    if a != b:
        return f"{path}: {a!r} vs {b!r}"
    return None


def get_field(msg, path):
    cur = msg
    for part in path.replace("]", "").replace("[", ".").split("."):
        if part == "":
            continue
        cur = cur[int(part)] if isinstance(cur, list) else cur[part]
    return cur


def close(a, b, tol):
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(close(x, y, tol) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return set(a) == set(b) and all(close(a[k], b[k], tol) for k in a)
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return abs(a - b) <= tol
    return a == b


def read_mcap(path, errors):
    """[(topic, schema name, log_time, publish_time, sequence, plain msg)], qos per topic."""
    out, qos, types = [], {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        if header.profile != "ros2":
            errors.append(f"{path}: profile {header.profile!r}")
        summary = reader.get_summary()
        if summary is None:
            errors.append(f"{path}: no summary section (file not finished)")
            return out, qos, types
        for ch in summary.channels.values():
            sc = summary.schemas.get(ch.schema_id)
            if ch.message_encoding != "cdr":
                errors.append(f"{path}: {ch.topic}: message_encoding {ch.message_encoding!r}")
            if sc is None or sc.encoding != "ros2msg":
                errors.append(f"{path}: {ch.topic}: schema encoding {getattr(sc, 'encoding', None)!r}")
            if "offered_qos_profiles" not in ch.metadata:
                errors.append(f"{path}: {ch.topic}: no offered_qos_profiles metadata")
            types[ch.topic] = sc.name if sc else ""
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out.append((channel.topic, schema.name, message.log_time, message.publish_time,
                        message.sequence, plain(decoded)))
    return out, qos, types


def read_rosbags(path, errors):
    """[(topic, msgtype, log_time, plain msg)], qos per topic."""
    out, qos = [], {}
    with Rosbag2Reader(Path(path)) as reader:
        typs = {}
        for c in reader.connections:
            typs.update(get_types_from_msg(c.msgdef.data, c.msgtype))
        store = get_typestore(Stores.EMPTY)
        store.register(typs)
        for c in reader.connections:
            profiles = getattr(c.ext, "offered_qos_profiles", [])
            if profiles:
                q = profiles[0]
                qos[c.topic] = {
                    "durability": q.durability.name.lower(),
                    "reliability": q.reliability.name.lower(),
                    "history": q.history.name.lower(),
                    "depth": q.depth,
                }
        for c, ts, raw in reader.messages():
            out.append((c.topic, c.msgtype, ts, plain(store.deserialize_cdr(raw, c.msgtype))))
    return out, qos


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+")
    ap.add_argument("--expect", default="{}")
    args = ap.parse_args()
    expect = json.loads(args.expect)
    errors = []
    msgs, qos, types = [], {}, {}
    for log in args.logs:
        try:
            m_a, _, t_a = read_mcap(log, errors)
            m_b, q_b = read_rosbags(log, errors)
        except Exception as e:  # noqa: BLE001 - report whatever the readers raise
            errors.append(f"{log}: {type(e).__name__}: {e}")
            continue
        types.update(t_a)
        qos.update(q_b)
        if len(m_a) != len(m_b):
            errors.append(f"{log}: mcap read {len(m_a)} messages, rosbags {len(m_b)}")
        # rosbags yields in log-time order, mcap (log_time_order=False) in file order; compare
        # per topic in log-time order (stable for equal times).
        def by_topic(rows, key):
            d = {}
            for r in sorted(rows, key=key):
                d.setdefault(r[0], []).append(r)
            return d
        a_t = by_topic(m_a, lambda r: r[2])
        b_t = by_topic(m_b, lambda r: r[2])
        for topic in sorted(set(a_t) | set(b_t)):
            ra, rb = a_t.get(topic, []), b_t.get(topic, [])
            if len(ra) != len(rb):
                errors.append(f"{log}: {topic}: mcap {len(ra)} vs rosbags {len(rb)} messages")
                continue
            for i, (x, y) in enumerate(zip(ra, rb)):
                if x[1] != y[1] or x[2] != y[2]:
                    errors.append(f"{log}: {topic}[{i}]: type/time {x[1:3]} vs {y[1:3]}")
                d = same(x[5], y[3])
                if d:
                    errors.append(f"{log}: {topic}[{i}]: mcap vs rosbags: {d}")
                    break
        # Keep file order (mcap's) for the field checks.
        msgs.extend(m_a)

    per_topic = {}
    for topic, _typ, log_time, pub, seq, m in msgs:
        row = dict(m)
        row.update(_log_time=log_time, _publish_time=pub, _sequence=seq)
        per_topic.setdefault(topic, []).append(row)
    counts = {t: len(v) for t, v in per_topic.items()}

    if "counts" in expect:
        for t in sorted(set(expect["counts"]) | set(counts)):
            if counts.get(t, 0) != expect["counts"].get(t, 0):
                errors.append(f"count {t}: {counts.get(t, 0)}, expected {expect['counts'].get(t, 0)}")
    for t, n in expect.get("min_counts", {}).items():
        if counts.get(t, 0) < n:
            errors.append(f"count {t}: {counts.get(t, 0)}, expected at least {n}")
    for t, typ in expect.get("types", {}).items():
        if types.get(t) != typ:
            errors.append(f"type {t}: {types.get(t)!r}, expected {typ!r}")
    for t, q in expect.get("qos", {}).items():
        got = qos.get(t)
        if got is None:
            errors.append(f"qos {t}: none parsed by rosbags")
            continue
        for k, v in q.items():
            if got.get(k) != v:
                errors.append(f"qos {t}.{k}: {got.get(k)!r}, expected {v!r}")
    for f in expect.get("fields", []):
        rows = per_topic.get(f["topic"], [])
        i = f.get("index", 0)
        if i >= len(rows):
            errors.append(f"field {f['topic']}[{i}]: only {len(rows)} messages")
            continue
        try:
            got = get_field(rows[i], f["field"])
        except (KeyError, IndexError, ValueError) as e:
            errors.append(f"field {f['topic']}[{i}].{f['field']}: missing ({e})")
            continue
        if not close(plain(got), f["value"], f.get("tol", 0.0)):
            errors.append(f"field {f['topic']}[{i}].{f['field']}: {got!r}, expected {f['value']!r}")
    for t, field in expect.get("consecutive", {}).items():
        vals = [get_field(r, field) for r in per_topic.get(t, [])]
        if vals and vals != list(range(vals[0], vals[0] + len(vals))):
            errors.append(f"{t}.{field} not consecutive: {vals[:5]}...")
    if expect.get("sequences"):
        for t, rows in per_topic.items():
            seqs = [r["_sequence"] for r in rows]
            if seqs != list(range(seqs[0], seqs[0] + len(seqs))):
                errors.append(f"{t}: sequence numbers not consecutive: {seqs[:8]}...")

    if errors:
        for e in errors[:40]:
            print(e, file=sys.stderr)
        if len(errors) > 40:
            print(f"... {len(errors) - 40} more", file=sys.stderr)
        return 1
    print(json.dumps({"ok": True, "files": len(args.logs), "messages": len(msgs), "counts": counts}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
