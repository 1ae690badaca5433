"""What the Python examples share: the gridsentry message types, read from `msgs/msg/*.msg` (the
one definition of the wire contract) with rosbags, and the line printed per recommendation (the
same JSON object as `examples/recommendations.rs` prints)."""
import json
import pathlib

from rosbags.typesys import Stores, get_typestore, get_types_from_msg

MSG_DIR = pathlib.Path(__file__).resolve().parents[2] / "msgs" / "msg"
RECOMMENDATION = "gridsentry_msgs/msg/Recommendation"


def typestore():
    """ROS 2 Jazzy's types (builtin_interfaces/Time, …) plus gridsentry_msgs, for CDR decoding."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"gridsentry_msgs/msg/{path.stem}"))
    store.register(types)
    return store


def constant_names(store, typename, prefix):
    """{value: name} of a .msg's constants, e.g. REASON_SAFE=0 -> {0: "safe"}."""
    return {value: name[len(prefix):].lower() for name, _, value in store.fielddefs[typename][0]
            if name.startswith(prefix)}


def line(store, r) -> str:
    """One recommendation (any object with the .msg's fields) as a JSON line."""
    reasons = constant_names(store, RECOMMENDATION, "REASON_")
    kinds = constant_names(store, "gridsentry_msgs/msg/GridAction", "KIND_")
    return json.dumps({
        "step": int(r.step),
        "telemetry_seq": int(r.telemetry_seq),
        "stamp_ns": int(r.stamp.sec) * 1_000_000_000 + int(r.stamp.nanosec),
        "model_id": r.model_id,
        "reason": reasons.get(int(r.reason), "unknown"),
        "action": kinds.get(int(r.action.kind), "unknown"),
        "table_index": int(r.action.table_index),
        "description": r.action.description,
        "current_max_rho": float(r.current_max_rho),
        "simulated_max_rho": float(r.simulated_max_rho),
        "candidates": len(r.candidates),
        "latency_us": int(r.latency_us),
    }, sort_keys=True, separators=(",", ":"))
