"""The seed paper's attack schedule as a grid2op opponent, so agents can be scored under the same
threat model inside real grid2op (gridsentry's `Schedule::Periodic`, `src/env/opponent.rs`).

The paper's schedule: the first attack after the protagonist has run 20 steps, then one every 20
steps, each disconnecting one line for 10 steps (the line cannot be reconnected meanwhile). The
target is drawn uniformly among the attackable lines that are connected at that moment.

    import grid2op_opponent as opp
    env = grid2op.make(DIR, backend=LightSimBackend(), **opp.paper_schedule_kwargs(lines))

grid2op's OpponentSpace decides when the opponent is consulted (budget and cooldown, spec §7.2);
the settings below make it consult the opponent at every step that is not inside an attack and
never refuse an attack on budget, so the schedule is this class's alone: it attacks when the env's
step counter reaches FIRST, FIRST + EVERY, … (the counter of the step being played, 1-based, as
gridsentry's). `tools/tests/test_grid2op_opponent.py` checks the attack steps and durations
against gridsentry's `episode --adversary random --schedule paper` on the same chronic.

`LearnedScheduleOpponent` (`learned_schedule_kwargs(model, dataset)`) is the same schedule with a
learned adversary choosing the line, as gridsentry deploys one (`policy::adversary::
LearnedAdversary`): its ONNX model scores the attackable lines from the observation the agent
acted on, encoded by gridsentry's encoder (the Python bindings), and the best-scored connected line
is attacked. The model must have been trained on the same line list (`gridsentry.attack_lines`).
"""
from __future__ import annotations

import numpy as np
from grid2op.Action import PowerlineSetAction
from grid2op.Opponent import BaseActionBudget, BaseOpponent

FIRST, EVERY, DURATION = 20, 20, 10
# gridsentry's default attackable lines (rte_case14_opponent's six without 12_13_14, whose loss is
# an immediate blackout: `gridsentry attack-survey`), from the Rust crate through the bindings.
from gridsentry import DEFAULT_ATTACK_LINES

DEFAULT_LINES = list(DEFAULT_ATTACK_LINES)


class PaperScheduleOpponent(BaseOpponent):
    """Attacks at steps FIRST, FIRST + EVERY, … for `duration` steps, a uniform draw among the
    connected attackable lines (no attack when none is connected)."""

    def init(self, partial_env, lines_attacked=DEFAULT_LINES, first=FIRST, every=EVERY, duration=DURATION, **kwargs):
        names = list(partial_env.name_line)
        missing = [name for name in lines_attacked if name not in names]
        if missing:
            raise ValueError(f"PaperScheduleOpponent: unknown lines {missing}")
        self._lines = np.array([names.index(name) for name in lines_attacked], dtype=int)
        self._attacks = [self.action_space({"set_line_status": [(int(l), -1)]}) for l in self._lines]
        self._first, self._every, self._duration = int(first), int(every), int(duration)
        self._rng = np.random.default_rng(0)

    def reset(self, initial_budget):
        pass

    def seed(self, seed):
        self._rng = np.random.default_rng(None if seed is None else int(seed))
        return super().seed(seed)

    def attack(self, observation, agent_action, env_action, budget, previous_fails):
        if observation is None:
            return None, None
        # The observation is the one the agent acted on: step t is being played, t = its step + 1.
        t = int(observation.current_step) + 1
        if t < self._first or (t - self._first) % self._every != 0:
            return None, None
        connected = [k for k, line in enumerate(self._lines) if observation.line_status[line]]
        if not connected:
            return None, None
        k = self._choose(observation, connected)
        return self._attacks[k], self._duration

    def _choose(self, observation, connected: list[int]) -> int:
        """The attacked line (an index into the attackable lines) among the connected ones."""
        return connected[int(self._rng.integers(len(connected)))]


def paper_schedule_kwargs(lines=DEFAULT_LINES, first=FIRST, every=EVERY, duration=DURATION) -> dict:
    """`grid2op.make` keyword arguments installing the paper's schedule."""
    return {
        "opponent_class": PaperScheduleOpponent,
        "opponent_action_class": PowerlineSetAction,
        "opponent_budget_class": BaseActionBudget,
        "opponent_attack_duration": duration,
        # Consulted again as soon as an attack ends; the class itself waits for the next slot.
        "opponent_attack_cooldown": duration,
        "opponent_budget_per_ts": 1.0,
        "opponent_init_budget": float(duration),
        "kwargs_opponent": {"lines_attacked": list(lines), "first": first, "every": every, "duration": duration},
    }


class LearnedScheduleOpponent(PaperScheduleOpponent):
    """The paper's schedule, the target chosen by a learned adversary (gridsentry ONNX model)."""

    def init(self, partial_env, model=None, dataset=None, **kwargs):
        super().init(partial_env, **kwargs)
        import onnxruntime as ort
        import gridsentry

        if model is None or dataset is None:
            raise ValueError("LearnedScheduleOpponent needs kwargs_opponent model= and dataset=")
        self._session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
        meta = self._session.get_modelmeta().custom_metadata_map
        self._encoder = gridsentry.Env({"dataset": str(dataset)})
        if meta.get("gridsentry.obs_spec_hash") != self._encoder.obs_spec_hash:
            raise ValueError(f"{model}: gridsentry.obs_spec_hash {meta.get('gridsentry.obs_spec_hash')!r} does not "
                             f"match the encoder's {self._encoder.obs_spec_hash!r}")
        names = [partial_env.name_line[l] for l in self._lines]
        trained = meta.get("gridsentry.attack_lines", "").split(",")
        if trained != names:
            raise ValueError(f"{model}: trained against the attackable lines {trained}, this opponent attacks {names}")

    def _choose(self, observation, connected: list[int]) -> int:
        from grid2op_agent import raw_from_grid2op

        x = self._encoder.encode(raw_from_grid2op(observation)).astype(np.float32)[None, :]
        (logits,) = self._session.run(["logits"], {"obs": x})
        # Ties go to the later line, as Rust's max_by in LearnedAdversary::pick.
        return max(connected, key=lambda c: (float(logits[0][c]), c))


def learned_schedule_kwargs(model, dataset, lines=DEFAULT_LINES, first=FIRST, every=EVERY, duration=DURATION) -> dict:
    """`grid2op.make` keyword arguments installing the paper's schedule with a learned adversary."""
    kwargs = paper_schedule_kwargs(lines, first, every, duration)
    kwargs["opponent_class"] = LearnedScheduleOpponent
    kwargs["kwargs_opponent"].update({"model": str(model), "dataset": str(dataset)})
    return kwargs
