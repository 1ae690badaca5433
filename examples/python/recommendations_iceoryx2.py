#!/usr/bin/env python3
"""A subscriber of `/gridsentry/recommendation` over iceoryx2 (PyPI `iceoryx2`, the version the
daemon links): prints each recommendation as one JSON line on stdout.

    .venv/bin/python examples/python/recommendations_iceoryx2.py [--service-prefix P] [--count N]

Run it from the repository (iceoryx2 reads `config/iceoryx2.toml` there, as the daemon does) beside
`gridsentry demo` or `gridsentry run`; it waits for the daemon's service. A sample is the CDR bytes
of the message, behind a 24-byte user header (`FrameHeader`: seq, publish_ns, schema_hash).
"""
import argparse
import ctypes
import sys
import time

import iceoryx2 as iox2

import gridsentry_msgs


class FrameHeader(ctypes.Structure):
    """The user header of every gridsentry sample (`#[repr(C)]` in src/transport/iceoryx/frame.rs)."""

    _fields_ = [("seq", ctypes.c_uint64), ("publish_ns", ctypes.c_uint64), ("schema_hash", ctypes.c_uint64)]

    @staticmethod
    def type_name() -> str:
        return "FrameHeader"


def open_when_there(open_service, what: str, timeout: float):
    """Open a service the daemon creates, retrying until it exists."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return open_service()
        except Exception as e:  # noqa: BLE001 - iceoryx2's open errors (DoesNotExist, …)
            if time.monotonic() > deadline:
                raise SystemExit(f"{what}: not opened within {timeout} s ({e}); is gridsentry running?")
            time.sleep(0.05)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--service-prefix", default="", help="the daemon's transport.iceoryx2_options.service_prefix")
    ap.add_argument("--count", type=int, default=0, help="exit after this many recommendations (0 = never)")
    ap.add_argument("--timeout", type=float, default=60.0, help="exit with an error after this long without one")
    args = ap.parse_args()
    store = gridsentry_msgs.typestore()
    service_name = f"{args.service_prefix}gridsentry/recommendation"
    name = iox2.ServiceName.new(service_name)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    service = open_when_there(
        lambda: node.service_builder(name).publish_subscribe(iox2.Slice[ctypes.c_uint8]).user_header(FrameHeader).open(),
        service_name, args.timeout)
    subscriber = service.subscriber_builder().create()
    # The paired event service of the same name wakes the subscriber when a sample arrives.
    listener = open_when_there(lambda: node.service_builder(name).event().open(), service_name, args.timeout) \
        .listener_builder().create()
    print(f"subscribed to {service_name}", file=sys.stderr, flush=True)
    received, last = 0, time.monotonic()
    while args.count == 0 or received < args.count:
        if time.monotonic() - last > args.timeout:
            raise SystemExit(f"no recommendation for {args.timeout} s")
        listener.timed_wait(iox2.Duration.from_secs_f64(0.1))
        while (args.count == 0 or received < args.count) and (sample := subscriber.receive()) is not None:
            cdr = bytes(sample.payload().as_memory_view())
            print(gridsentry_msgs.line(store, store.deserialize_cdr(cdr, gridsentry_msgs.RECOMMENDATION)), flush=True)
            received, last = received + 1, time.monotonic()
    return 0


if __name__ == "__main__":
    sys.exit(main())
