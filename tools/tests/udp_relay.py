#!/usr/bin/env python3
"""UDP relay for the DDS loopback test (tests/transport_ros2_loopback.rs), run inside the test's
network namespace: an off-host attacker that knows the node's ports.

The node advertises 127.0.0.1 locators only, so a DDS peer in another network namespace sends its
discovery and data to 127.0.0.1:PORT, which is its own loopback there. This relay listens on those
ports of the namespace's loopback and forwards every datagram to TO:PORT (the host's address on the
veth pair), as a remote sender addressing the host would. It prints `READY` once bound, and
`FORWARDED <n>` when it stops (after --seconds, or at EOF on stdin).

    udp_relay.py --ports 7410,7411 --to 10.200.0.1 --seconds 20
"""

import argparse
import selectors
import socket
import sys
import threading
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ports", required=True, help="comma-separated UDP ports to relay")
    ap.add_argument("--to", required=True, help="IPv4 address to forward to")
    ap.add_argument("--listen", default="127.0.0.1")
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    ports = [int(p) for p in args.ports.split(",") if p]
    sel = selectors.DefaultSelector()
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for port in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((args.listen, port))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ, port)
    stop = threading.Event()

    def watch_stdin():
        sys.stdin.read()
        stop.set()

    threading.Thread(target=watch_stdin, daemon=True).start()
    print("READY", flush=True)
    forwarded = 0
    deadline = time.monotonic() + args.seconds
    while not stop.is_set() and time.monotonic() < deadline:
        for key, _ in sel.select(timeout=0.1):
            try:
                data = key.fileobj.recv(65536)
            except BlockingIOError:
                continue
            try:
                out.sendto(data, (args.to, key.data))
                forwarded += 1
            except OSError as e:
                print(f"udp_relay: send to {args.to}:{key.data}: {e}", file=sys.stderr, flush=True)
    print("FORWARDED", forwarded, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
