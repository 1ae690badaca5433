#!/usr/bin/env python3
"""A subscriber of `/gridsentry/recommendation` over ROS 2 (DDS) with Eclipse Cyclone DDS (PyPI
`cyclonedds`; no ROS installation needed): prints each recommendation as one JSON line on stdout.

    ROS_DOMAIN_ID=0 .venv/bin/python examples/python/recommendations_ros2.py [--count N]

Start it beside `gridsentry demo --ros2` (or `run --ros2`) on the same ROS_DOMAIN_ID. The DDS
types are made from `msgs/msg/*.msg` with ROS 2's names (topic `rt/gridsentry/recommendation`, type
`gridsentry_msgs::msg::dds_::Recommendation_`). CYCLONEDDS_URI, when unset, is a loopback-only
configuration (tools/tests/cyclone_loopback.xml), matching the daemon's default of DDS on loopback.
"""
import argparse
import os
import pathlib
import sys
import time

import gridsentry_msgs

REPO = pathlib.Path(__file__).resolve().parents[2]
os.environ.setdefault("CYCLONEDDS_URI", (REPO / "tools/tests/cyclone_loopback.xml").as_uri())

from cyclonedds.core import Policy, Qos  # noqa: E402 - reads CYCLONEDDS_URI on import
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import make_idl_struct  # noqa: E402
from cyclonedds.idl import types as T  # noqa: E402
from cyclonedds.idl.annotations import final  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402
from rosbags.typesys.store import Nodetype  # noqa: E402

BASE = {"bool": bool, "string": str, "byte": T.uint8, "char": T.uint8, "int8": T.int8, "uint8": T.uint8,
        "int16": T.int16, "uint16": T.uint16, "int32": T.int32, "uint32": T.uint32, "int64": T.int64,
        "uint64": T.uint64, "float32": T.float32, "float64": T.float64}


def dds_types(store):
    """A function from a ROS type name (`pkg/msg/Name`) to its Cyclone class (final, XCDR1)."""
    classes = {}

    def member(desc):
        kind, detail = desc
        if kind == Nodetype.BASE:
            return BASE[detail[0]]
        if kind == Nodetype.NAME:
            return struct(detail)
        if kind == Nodetype.SEQUENCE:
            return T.sequence[member(detail[0])]
        return T.array[member(detail[0]), detail[1]]

    def struct(name):
        if name not in classes:
            pkg, _, short = name.split("/")
            fields = {field: member(desc) for field, desc in store.fielddefs[name][1]}
            classes[name] = final(make_idl_struct(short, f"{pkg}::msg::dds_::{short}_", fields))
        return classes[name]

    return struct


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=0, help="exit after this many recommendations (0 = never)")
    ap.add_argument("--timeout", type=float, default=60.0, help="exit with an error after this long without one")
    args = ap.parse_args()
    store = gridsentry_msgs.typestore()
    recommendation = dds_types(store)(gridsentry_msgs.RECOMMENDATION)
    participant = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID") or 0))
    # The daemon's QoS for this topic: reliable, volatile, keep-last 10.
    qos = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.Durability.Volatile,
              Policy.History.KeepLast(10))
    topic = Topic(participant, "rt/gridsentry/recommendation", recommendation, qos=qos)
    reader = DataReader(participant, topic, qos=qos)
    print("subscribed to rt/gridsentry/recommendation", file=sys.stderr, flush=True)
    received, last = 0, time.monotonic()
    while args.count == 0 or received < args.count:
        if time.monotonic() - last > args.timeout:
            raise SystemExit(f"no recommendation for {args.timeout} s")
        for r in reader.take(N=args.count - received if args.count else 64):
            if isinstance(r, recommendation):  # not a lifecycle notice (a writer gone, …)
                print(gridsentry_msgs.line(store, r), flush=True)
                received, last = received + 1, time.monotonic()
        time.sleep(0.01)
    return 0


if __name__ == "__main__":
    sys.exit(main())
