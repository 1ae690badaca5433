"""The Foxglove / Lichtblick layout (tools/foxglove/gridsentry-layout.json) against a log that
`gridsentry demo` has just recorded, read by the `mcap` Python reader and `mcap_ros2`'s decoder
(not gridsentry's code): every topic a panel names is a channel of the log, and every message
path (Foxglove's syntax: `/topic.field.sub[0]`, `{field==value}` filters) resolves on at least
one recorded message, to a number where a Plot or State Transitions panel needs one.
"""
import json
import re
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

REPO = Path(__file__).resolve().parents[2]
BIN = REPO / "target" / "release" / "gridsentry"
LAYOUT = REPO / "tools" / "foxglove" / "gridsentry-layout.json"
PANEL_KINDS = {"Plot", "StateTransitions", "RawMessages", "Table"}

pytestmark = pytest.mark.skipif(not BIN.exists(), reason="build target/release/gridsentry first")

TOPIC = re.compile(r"/[A-Za-z0-9_/]*[A-Za-z0-9_]")
SEGMENT = re.compile(r"\.(?P<field>[A-Za-z_][A-Za-z0-9_]*)|\[(?P<index>\d+)\]|"
                     r"\{(?P<key>[A-Za-z_][A-Za-z0-9_]*)==(?P<value>[^}]+)\}")


def parse(path):
    """A message path: (topic, [("field", name) | ("index", i) | ("filter", key, value)])."""
    m = TOPIC.match(path)
    assert m, f"{path}: no topic"
    topic, rest, steps = m.group(0), path[m.end():], []
    while rest:
        s = SEGMENT.match(rest)
        assert s, f"{path}: cannot read {rest!r}"
        if s.group("field"):
            steps.append(("field", s.group("field")))
        elif s.group("index"):
            steps.append(("index", int(s.group("index"))))
        else:
            steps.append(("filter", s.group("key"), json.loads(s.group("value"))))
        rest = rest[s.end():]
    return topic, steps


MISSING = object()


def resolve(msg, steps, apply_filters=True):
    """The value a path's steps give on one decoded message, or MISSING. A filter's key must be a
    field of the value it filters; without apply_filters its value is not compared (a path may
    filter for what this log does not hold, e.g. protection trips)."""
    v = msg
    for step in steps:
        if step[0] == "field":
            if not hasattr(v, "__slots__") and not hasattr(v, "__dict__"):
                return MISSING
            v = getattr(v, step[1], MISSING)
        elif step[0] == "index":
            v = v[step[1]] if isinstance(v, (list, tuple)) and step[1] < len(v) else MISSING
        else:
            got = getattr(v, step[1], MISSING)
            if got is MISSING or (apply_filters and got != step[2]):
                return MISSING
        if v is MISSING:
            return MISSING
    return v


def layout_paths(layout):
    """(panel id, message path, needs a number) for every path of every panel."""
    out = []
    for pid, cfg in layout["configById"].items():
        kind = pid.split("!", 1)[0]
        for p in cfg.get("paths", []):
            out.append((pid, p["value"], kind in ("Plot", "StateTransitions")))
        if "topicPath" in cfg:
            out.append((pid, cfg["topicPath"], False))
    return out


def leaves(node):
    if isinstance(node, str):
        return [node]
    return leaves(node["first"]) + leaves(node["second"])


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The messages of a fresh demo log with attacks, decoded: {topic: [message]}, and the
    channels' schema names."""
    d = tmp_path_factory.mktemp("foxglove-log")
    out = subprocess.run([str(BIN), "demo", "--record", str(d), "--steps", "60", "--adversary",
                          "random", "--json"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    (log,) = list(d.glob("*.mcap"))
    msgs, schemas = {}, {}
    with open(log, "rb") as f:
        for schema, channel, _, decoded in make_reader(f, decoder_factories=[DecoderFactory()]) \
                .iter_decoded_messages():
            msgs.setdefault(channel.topic, []).append(decoded)
            schemas[channel.topic] = schema.name
    return msgs, schemas


def test_layout_is_a_consistent_panel_tree():
    layout = json.loads(LAYOUT.read_text())
    ids = leaves(layout["layout"])
    assert sorted(ids) == sorted(layout["configById"]), "layout leaves and configById differ"
    assert {i.split("!", 1)[0] for i in ids} <= PANEL_KINDS


def test_every_topic_and_path_exists_in_a_recorded_log(recorded):
    msgs, schemas = recorded
    layout = json.loads(LAYOUT.read_text())
    paths = layout_paths(layout)
    assert paths
    covered = set()
    for pid, path, numeric in paths:
        topic, steps = parse(path)
        assert topic in msgs, f"{pid}: topic {topic} is not in the log (it has {sorted(msgs)})"
        covered.add(topic)
        values = [v for v in (resolve(m, steps, False) for m in msgs[topic]) if v is not MISSING]
        assert values, f"{pid}: {path} resolves on no {schemas[topic]} message of {topic}"
        if numeric:
            assert all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values), \
                f"{pid}: {path} is plotted but gives {type(values[0]).__name__}"
    # the panels the layout promises: max rho, the recommendation, the events
    assert {"/gridsentry/recommendation", "/gridsentry/events"} <= covered
    assert any(p == "/gridsentry/recommendation.current_max_rho" for _, p, _ in paths)
    # the demo's adversary attacks: the attack filter matches recorded events
    topic, steps = parse("/gridsentry/events{kind==2}.line")
    assert any(resolve(m, steps) is not MISSING for m in msgs[topic])


def test_the_resolver_rejects_what_the_log_does_not_have(recorded):
    msgs, _ = recorded
    for bad in ("/gridsentry/recommendation.max_rho", "/gridsentry/recommendation.action.descr",
                "/gridsentry/events{kindd==2}.line", "/gridsentry/recommendation.candidates[999]"):
        topic, steps = parse(bad)
        assert all(resolve(m, steps, False) is MISSING for m in msgs[topic]), bad
