"""Run a gridsentry ONNX policy inside real grid2op, so L2RPN users can score gridsentry agents
with grid2op's own tooling (Runner, evaluation scripts).

The observation grid2op gives the agent is encoded by gridsentry's own encoder (the Python
bindings' `Env.encode`, the one definition of the observation layout), the policy runs in
onnxruntime, illegal actions are masked with the same rules as gridsentry (cooldowns, one line and
one substation per action; the bindings' `action_mask_for`), and the chosen action-table entry is
turned into a grid2op action dict.

    from grid2op_agent import GridsentryAgent
    env = grid2op.make("data/l2rpn_case14_sandbox", backend=LightSimBackend())
    agent = GridsentryAgent(env.action_space, "models/adv_tppo.onnx", "data/l2rpn_case14_sandbox")
    grid2op.Runner.Runner(**env.get_params_for_runner(), agentClass=None, agentInstance=agent).run(nb_episode=2)

`AdvisorAgent` instead runs gridsentry's daemon itself inside grid2op (`gridsentry.Advisor`: its
validation, agent, guard and simulator; the same decision code as `gridsentry run` and `eval`):
each observation becomes a daemon telemetry snapshot (`telemetry_from_grid2op`) and the daemon's
`grid2op_json` is the action taken. It scores every gridsentry agent, guarded or not:

    agent = AdvisorAgent(env.action_space, dataset="data/l2rpn_case14_sandbox", agent="greedy",
                         guard=True, config="config/greedy_guard.toml")

The model must follow docs/spec/DESIGN.md §4: input `obs` f32[B, OBS] (feed-forward models; history models
also take `memory`/`memory_len`, which this agent fills from its own ring of `memory_out`), output
`logits` f32[B, A], metadata `gridsentry.obs_spec_hash` equal to the encoder's, and
`gridsentry.action_table` (the action table's hash) matching the table the agent builds, as the
daemon requires.
"""
from __future__ import annotations

import json

import numpy as np
import onnxruntime as ort
from grid2op.Agent import BaseAgent
from grid2op.Exceptions import NoForecastAvailable

import gridsentry

RAW_FIELDS = {
    "rho": "rho",
    "a_or": "a_or",
    "p_or": "p_or",
    "q_or": "q_or",
    "v_or": "v_or",
    "p_ex": "p_ex",
    "a_ex": "a_ex",
    "gen_p": "gen_p",
    "gen_q": "gen_q",
    "gen_v": "gen_v",
    "load_p": "load_p",
    "load_q": "load_q",
    "actual_dispatch": "actual_dispatch",
    "target_dispatch": "target_dispatch",
    "line_status": "line_status",
    "topo_vect": "topo_vect",
    "timestep_overflow": "timestep_overflow",
    "time_before_cooldown_line": "time_before_cooldown_line",
    "time_before_cooldown_sub": "time_before_cooldown_sub",
}


# The fields of a daemon telemetry snapshot (`msgs::GridTelemetry`, what `gridsentry.Advisor.decide`
# reads) beyond the encoder's (rho is the daemon's own: a_or over its thermal limits).
TELEMETRY_FIELDS = [k for k in RAW_FIELDS if k != "rho"] + ["time_next_maintenance", "duration_next_maintenance"]

# The next step's forecast in a snapshot, by the names of grid2op's `get_forecast_arrays()`.
FORECAST_FIELDS = {"load_p_forecast": 0, "load_q_forecast": 1, "gen_p_forecast": 2, "gen_v_forecast": 3}


def as_grid2op(action: dict) -> dict:
    """gridsentry's JSON action dict in the form grid2op's constructor takes: it wants
    `(sub_id, topo)` tuples under `set_bus.substations_id` / `change_bus.substations_id`."""
    out = {}
    for key, value in action.items():
        if isinstance(value, dict) and "substations_id" in value:
            value = dict(value)
            value["substations_id"] = [tuple(pair) for pair in value["substations_id"]]
        out[key] = value
    return out


def raw_from_grid2op(obs) -> dict:
    """The raw quantities gridsentry's encoder reads, taken from a grid2op observation."""
    raw = {ours: np.asarray(getattr(obs, theirs)) for ours, theirs in RAW_FIELDS.items()}
    raw["step"] = int(obs.current_step)
    return raw


def telemetry_from_grid2op(obs, scenario: str = "") -> dict:
    """A daemon telemetry snapshot (the dict `gridsentry.Advisor.decide` takes) of a grid2op
    observation: the measured state, cooldowns, overflow counters and maintenance, and the
    forecast grid2op's own `obs.simulate` uses for the next step (`get_forecast_arrays()` row 1:
    load P and Q, the chronic's generator P, generator V in kV; without forecasts, none: the
    daemon then assumes persistence), and the storage units' charge and power, the generators'
    curtailment limits and the MW they removed this step (`obs.curtailment_mw`), and the
    generators' P beyond their setpoints (`obs.gen_p_delta`: the slack's losses), so that the
    daemon simulates from the grid's real storage, curtailment and setpoint state."""
    t = {k: np.asarray(getattr(obs, RAW_FIELDS.get(k, k))) for k in TELEMETRY_FIELDS}
    for k in ("storage_charge", "storage_power", "curtailment_limit", "curtailment_mw", "gen_p_delta"):
        t[k] = np.asarray(getattr(obs, k), float)
    t["step"] = int(obs.current_step)
    t["scenario"] = scenario
    try:
        arrays = obs.get_forecast_arrays()
    except NoForecastAvailable:
        return t
    if arrays[0].shape[0] > 1:
        for name, k in FORECAST_FIELDS.items():
            t[name] = np.asarray(arrays[k][1], float)
    return t


class AdvisorAgent(BaseAgent):
    """gridsentry's daemon deciding inside grid2op: every observation becomes a telemetry snapshot
    (`telemetry_from_grid2op`), `gridsentry.Advisor` (the daemon's own validation, agent, guard
    and simulator) recommends, and its `grid2op_json` is the action taken. `advisor_args` are
    `gridsentry.Advisor`'s (config, dataset, agent, guard)."""

    def __init__(self, action_space, **advisor_args):
        super().__init__(action_space)
        self.advisor = gridsentry.Advisor(**advisor_args)
        self.episode = 0
        self.last = None

    def reset(self, obs):
        self.episode += 1

    def act(self, observation, reward, done=False):
        self.last = self.advisor.decide(telemetry_from_grid2op(observation, scenario=f"episode {self.episode}"))
        return self.action_space(as_grid2op(json.loads(self.last["grid2op_json"])))


class GridsentryAgent(BaseAgent):
    def __init__(self, action_space, model_path: str, dataset: str, table: dict | None = None, mask: bool = True):
        super().__init__(action_space)
        config = {"dataset": dataset}
        if table is not None:
            config["table"] = table
        self.encoder = gridsentry.Env(config)
        self.session = ort.InferenceSession(model_path, providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        want = meta.get("gridsentry.obs_spec_hash")
        if want != self.encoder.obs_spec_hash:
            raise ValueError(
                f"{model_path}: gridsentry.obs_spec_hash {want!r} does not match the encoder's "
                f"{self.encoder.obs_spec_hash!r}"
            )
        table_hash = meta.get("gridsentry.action_table")
        if table_hash != self.encoder.action_table_hash:
            raise ValueError(
                f"{model_path}: gridsentry.action_table {table_hash!r} does not match the table "
                f"({self.encoder.action_table_hash!r}); pass the table options the model was trained with"
            )
        self.table = json.loads(self.encoder.action_table_json)["actions"]
        self.mask = mask
        names = [i.name for i in self.session.get_inputs()]
        self.history = "memory" in names
        if self.history:
            mem = next(i for i in self.session.get_inputs() if i.name == "memory")
            _, layers, slots, width = mem.shape
            self.memory = np.zeros((1, layers, slots, width), np.float32)
            self.memory_len = 0

    def reset(self, obs):
        if self.history:
            self.memory[:] = 0.0
            self.memory_len = 0

    def legal(self, obs) -> np.ndarray:
        """Table entries legal in this grid2op state, by gridsentry's own rules (the bindings'
        `action_mask_for`: cooldowns of the lines and substations an entry affects, including a
        set_bus that would reconnect a line under attack, limits on lines/substations changed,
        ambiguity, reconnections of connected lines)."""
        return np.asarray(self.encoder.action_mask_for(raw_from_grid2op(obs)), bool)

    def act(self, observation, reward, done=False):
        x = self.encoder.encode(raw_from_grid2op(observation)).astype(np.float32)[None, :]
        feeds = {"obs": x}
        if self.history:
            feeds["memory"] = self.memory
            feeds["memory_len"] = np.array([self.memory_len], np.int64)
            logits, memory_out = self.session.run(["logits", "memory_out"], feeds)
            self.memory = np.roll(self.memory, -1, axis=2)
            self.memory[:, :, -1, :] = memory_out
            self.memory_len = min(self.memory_len + 1, self.memory.shape[2])
        else:
            (logits,) = self.session.run(["logits"], feeds)
        logits = logits[0].astype(np.float64)
        if self.mask:
            logits = np.where(self.legal(observation), logits, -np.inf)
        choice = int(np.argmax(logits))
        return self.action_space(as_grid2op(self.encoder.table_action(choice)))
