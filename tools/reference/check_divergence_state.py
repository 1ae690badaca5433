#!/usr/bin/env python3
"""What grid2op says about the state that ends tests/fixtures/env/divergence_realistic_000.jsonl.

Run from the repository root after `cargo build --release`:

    .venv/bin/python tools/reference/check_divergence_state.py

It replays the fixture's actions with `gridsentry episode` (the fixture header's adversary and
seed) to get the step-88 observation, sets that topology in grid2op 1.12.6 at the same row of the
chronic (checking that the line currents agree), applies the step-89 action, and prints how
lightsim2grid and pandapower end that step. Both diverge (the fixture header records their
messages); gridsentry ends the episode there with "Divergence of the AC power flow".
"""

import json
import os
import subprocess
import sys
import tempfile
import warnings

import numpy as np

warnings.filterwarnings("ignore")
import grid2op  # noqa: E402
from grid2op.Parameters import Parameters  # noqa: E402
from lightsim2grid import LightSimBackend  # noqa: E402

FIXTURE = "tests/fixtures/env/divergence_realistic_000.jsonl"


def main():
    lines = open(FIXTURE).read().splitlines()
    header = json.loads(lines[0])
    actions = [json.loads(x) for x in lines[1:]]
    adv = header["adversary"]
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "actions.jsonl")
        with open(log, "w") as f:
            f.write("".join(json.dumps(a) + "\n" for a in actions))
        run = subprocess.run(
            ["target/release/gridsentry", "episode", "--dataset", "data/" + header["dataset"],
             "--chronic", header["chronic"], "--start", str(header["start"]),
             "--max-steps", str(header["max_step"]), "--adversary", adv["kind"],
             "--schedule", adv["schedule"], "--attack-duration", str(adv["attack_duration"]),
             "--attack-lines", ",".join(adv["attack_lines"]), "--seed", str(header["seed"]),
             "--actions", log, "--json"],
            capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"gridsentry episode failed: {run.stderr.strip()}")
    steps = [json.loads(x) for x in run.stdout.splitlines()]
    last = header["divergence_step"] - 1
    before = next(s for s in steps if s["step"] == last)
    topo = np.array(before["topo_vect"])
    params = Parameters()
    params.MAX_SUB_CHANGED = 99
    params.MAX_LINE_STATUS_CHANGED = 99
    row = header["start"] + last
    for name in ["lightsim2grid", "pandapower"]:
        kw = {"param": params}
        if name == "lightsim2grid":
            kw["backend"] = LightSimBackend()
        env = grid2op.make("data/" + header["dataset"], **kw)
        # The same topology one step earlier: grid2op's currents must match gridsentry's.
        env.reset(seed=0, options={"time serie id": 0, "init ts": row - 1})
        obs, _, done, _ = env.step(env.action_space({"set_bus": list(enumerate(topo.tolist()))}))
        assert not done
        diff = float(np.abs(obs.a_or - np.array(before["a_or"])).max())
        # The step-89 action on that state.
        sub, conf = actions[last]["set_bus"]["substations_id"][0]
        new = topo.copy()
        first = int(np.sum(env.sub_info[:sub]))
        new[first:first + len(conf)] = conf
        env.reset(seed=0, options={"time serie id": 0, "init ts": row})
        _, _, done, info = env.step(env.action_space({"set_bus": list(enumerate(new.tolist()))}))
        print(f"{name}: step-{last} state max |a_or diff| {diff:.2e} A; step {last + 1}: done {done}, "
              f"exception {[str(e) for e in info['exception']]}")


if __name__ == "__main__":
    main()
