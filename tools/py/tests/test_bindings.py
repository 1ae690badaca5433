"""Tests of the Python bindings (tools/py). Reference numbers are grid2op's (spec §9)."""

import json
import math
import pickle
import re
from pathlib import Path

import numpy as np
import pytest

import gridsentry
from gridsentry import Env, VecEnv

ROOT = Path(__file__).resolve().parents[3]
SANDBOX = str(ROOT / "data" / "l2rpn_case14_sandbox")
REALISTIC = str(ROOT / "data" / "rte_case14_realistic")


def sandbox(**kw):
    return Env({"dataset": SANDBOX, **kw})


def run_do_nothing(env, **reset_kw):
    env.reset(**reset_kw)
    total, steps, survived = 0.0, 0, 0
    while True:
        _, reward, done, info = env.step(0)
        steps += 1
        total += reward
        if not info["game_over"]:
            survived += 1
        if done:
            return total, steps, survived, info


def test_do_nothing_sandbox_chronic0_matches_grid2op():
    env = sandbox(max_steps=None)
    total, steps, survived, info = run_do_nothing(env, chronic=0)
    assert steps == 575 and survived == 575
    assert not info["game_over"] and info["truncated"]
    assert total == pytest.approx(38229.82, abs=0.05)
    assert info["final_reward"] == pytest.approx(total)
    assert info["episode_steps"] == 575 and info["episode_length"] == 575
    assert info["chronic"] == "0000"


def test_do_nothing_realistic_chronic0_game_over_at_799():
    env = Env({"dataset": REALISTIC, "max_steps": 2016})
    total, steps, survived, info = run_do_nothing(env, chronic=0)
    assert survived == 798 and steps == 799
    assert info["game_over"] and not info["truncated"]
    assert info["exception"], "a game over names its cause"
    assert env.done


def test_action_table_default_size_and_dict_form():
    env = sandbox()
    # do-nothing + 133 unitary substation topologies + 20 reconnections (add_alone_line False)
    assert env.n_actions == 1 + 133 + 20 == 154
    table = json.loads(env.action_table_json)
    assert len(table["actions"]) == 154
    assert table["actions"][0] == {"kind": "do_nothing"}
    assert env.table_action(0) == {}
    assert env.table_action(153) == {"set_line_status": [[19, 1]]}
    assert len(env.action_table_hash) == 16
    # Table options change the table and its hash.
    bigger = sandbox(table={"redispatch_steps": [2.5], "drop_reference": True})
    assert bigger.n_actions != env.n_actions
    assert bigger.action_table_hash != env.action_table_hash


def test_table_game_over_filter_and_stored_tables(tmp_path, monkeypatch):
    # grid2op: 23 of the 178 unitary topologies (add_alone_line) end the game at sandbox t0.
    full = sandbox(table={"add_alone_line": True, "reconnections": False})
    assert full.n_actions == 1 + 178
    env = sandbox(
        table={"add_alone_line": True, "reconnections": False, "drop_game_overs": [[0, 0]]}
    )
    assert env.n_actions == 1 + 178 - 23
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)  # the filter's simulations do not start an episode
    # A stored table (as written by `gridsentry actions --out`) is used as is.
    path = tmp_path / "table.json"
    path.write_text(env.action_table_json)
    monkeypatch.chdir(tmp_path)
    stored = sandbox(action_table="table.json")
    assert stored.config["action_table"] == str(path)
    assert stored.action_table_hash == env.action_table_hash
    assert stored.n_actions == env.n_actions
    assert pickle.loads(pickle.dumps(stored)).action_table_hash == env.action_table_hash
    with pytest.raises(ValueError, match="action_table"):
        sandbox(action_table=str(path), table={})
    with pytest.raises(ValueError, match="action_table"):
        sandbox(action_table=str(tmp_path / "missing.json"))
    bad = json.loads(env.action_table_json)
    bad["actions"].append({"kind": "set_substation", "sub": 99, "buses": [1, 2]})
    path.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match=rf"entry {len(bad['actions']) - 1}: substation 99 \(the grid has 14\)"):
        sandbox(action_table=str(path))
    bad["actions"].pop()
    bad["grid"] = "another_grid"
    path.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="another_grid"):
        sandbox(action_table=str(path))
    with pytest.raises(ValueError, match="drop_game_overs"):
        sandbox(table={"drop_game_overs": [[7, 0]]})
    with pytest.raises(ValueError, match="drop_game_overs"):
        sandbox(table={"drop_game_overs": [0, 0]})


@pytest.mark.parametrize(
    "entry,message",
    [
        # A busbar 0 or -1 in a substation's split, a redispatch past the generator's ramp:
        # the bindings' own check let them through, the tables' check refuses them.
        ({"kind": "set_substation", "sub": 1, "buses": [1, 0, 1, 2, 1, 2]},
         "substation 1 has 6 elements, each on busbar 1 or 2"),
        ({"kind": "set_substation", "sub": 1, "buses": [1, -1, 1, 2, 1, 2]},
         "substation 1 has 6 elements, each on busbar 1 or 2"),
        ({"kind": "redispatch", "generator": 0, "mw": 1000.0}, "redispatch of 1000 MW on generator 0"),
    ],
    ids=["busbar-0", "busbar-minus-1", "redispatch-past-ramp"],
)
def test_a_table_file_is_checked_as_the_stored_tables_are(tmp_path, entry, message):
    """`action_table` files pass `env::stored_tables::parse_checked`, the one check of a table
    against its grid (the error names the table's grid, the entry and what is wrong)."""
    env = sandbox()
    table = json.loads(env.action_table_json)
    table["actions"].append(entry)
    path = tmp_path / "table.json"
    path.write_text(json.dumps(table))
    index = len(table["actions"]) - 1
    with pytest.raises(ValueError, match=rf"action table for l2rpn_case14_sandbox: entry {index}: {re.escape(message)}"):
        sandbox(action_table=str(path))


def test_obs_spec_and_encode_raw_observation():
    env = sandbox()
    obs = env.reset(chronic=0)
    assert obs.dtype == np.float32 and obs.shape == (env.obs_size,)
    spec = json.loads(env.obs_spec_json)
    assert spec["size"] == env.obs_size
    assert len(env.obs_spec_hash) == 16
    raw = env.raw_observation()
    np.testing.assert_array_equal(env.encode(raw), obs)
    assert raw["rho"].dtype == np.float64 and raw["rho"].shape == (20,)
    assert raw["line_status"].dtype == np.bool_
    assert raw["topo_vect"].dtype == np.int32
    # spec §9.3: t = 0 of sandbox chronic 0000
    np.testing.assert_allclose(raw["rho"][:3], [0.3001, 0.2911, 0.2845], atol=1e-4)
    np.testing.assert_allclose(raw["a_or"][0], 162.34, atol=0.01)
    # Plain lists work too, and the encoding follows the spec's offsets.
    as_lists = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in raw.items()}
    np.testing.assert_array_equal(env.encode(as_lists), obs)
    rho = next(f for f in spec["fields"] if f["name"] == "rho")
    np.testing.assert_allclose(obs[rho["offset"] : rho["offset"] + rho["len"]], raw["rho"], rtol=1e-6)
    # After a step too.
    obs1, reward, _, _ = env.step(0)
    assert reward == pytest.approx(63.4441, abs=1e-3)
    np.testing.assert_array_equal(env.encode(env.raw_observation()), obs1)
    np.testing.assert_array_equal(env.observation(), obs1)


def test_encode_errors():
    env = sandbox()
    env.reset(chronic=0)
    raw = env.raw_observation()
    del raw["gen_p"]
    with pytest.raises(ValueError, match="gen_p"):
        env.encode(raw)
    raw = env.raw_observation()
    raw["rho"] = raw["rho"][:5]
    with pytest.raises(ValueError, match="rho"):
        env.encode(raw)
    raw = env.raw_observation()
    raw["load_p"] = raw["load_p"].copy()
    raw["load_p"][0] = np.nan
    with pytest.raises(ValueError, match="load_p"):
        env.encode(raw)
    with pytest.raises(ValueError):
        env.encode([1, 2, 3])


def test_step_with_grid2op_dicts_and_info():
    env = sandbox()
    env.reset(chronic=0)
    _, reward, done, info = env.step({"set_line_status": [[3, -1]]})
    assert not done and not info["is_illegal"]
    raw = env.raw_observation()
    assert not raw["line_status"][3]
    for key in (
        "is_illegal",
        "is_ambiguous",
        "failed_redispatching",
        "exception",
        "reward_l2rpn",
        "score",
        "opponent_attack_line",
        "game_over",
    ):
        assert key in info
    assert info["opponent_attack_line"] is None
    # Two lines at once: illegal, do-nothing applied (spec §9.5).
    _, _, _, info = env.step({"set_line_status": [[5, -1], [6, -1]]})
    assert info["is_illegal"] and info["exception"]
    # Redispatch beyond the ramp is ambiguous, reward 0; numpy values are accepted.
    _, reward, _, info = env.step({"redispatch": [[np.int64(0), np.float64(6.0)]]})
    assert info["is_ambiguous"] and reward == 0.0
    # The JSON text of an action works as well.
    _, _, _, info = env.step('{"redispatch": [[0, 5.0]]}')
    assert not info["is_ambiguous"]
    np.testing.assert_allclose(env.raw_observation()["target_dispatch"][0], 5.0)


def test_action_mask():
    env = sandbox()
    env.reset(chronic=0)
    table = json.loads(env.action_table_json)["actions"]
    mask = env.action_mask()
    assert mask.dtype == np.bool_ and mask.shape == (env.n_actions,)
    reconnect = {a["line"]: k for k, a in enumerate(table) if a["kind"] == "reconnect"}
    # All lines connected: no reconnection is useful; every topology is legal.
    assert mask[0]
    assert not any(mask[k] for k in reconnect.values())
    assert all(mask[k] for k, a in enumerate(table) if a["kind"] == "set_substation")
    # Disconnect line 3 by hand: its reconnection becomes available (no cooldown by default).
    env.step({"set_line_status": [[3, -1]]})
    mask = env.action_mask()
    assert mask[reconnect[3]]
    # With a line cooldown, the line's actions are masked until it runs out.
    env = sandbox(parameters={"nb_timestep_cooldown_line": 3, "nb_timestep_cooldown_sub": 3})
    env.reset(chronic=0)
    env.step({"set_line_status": [[3, -1]]})
    assert not env.action_mask()[reconnect[3]]
    _, _, _, info = env.step(reconnect[3])
    assert info["is_illegal"], "the mask agrees with the env's legality check"
    # A substation in cooldown masks its topologies.
    sub_entry = next(k for k, a in enumerate(table) if a["kind"] == "set_substation")
    sub = table[sub_entry]["sub"]
    env.reset(chronic=0)
    _, _, _, info = env.step(sub_entry)
    assert not info["is_illegal"]
    mask = env.action_mask()
    assert not any(mask[k] for k, a in enumerate(table) if a.get("sub") == sub)
    # Masked-in actions are legal: step a few random legal actions and check.
    rng = np.random.default_rng(0)
    env.reset(chronic=1)
    for _ in range(30):
        legal = np.flatnonzero(env.action_mask())
        _, _, done, info = env.step(int(rng.choice(legal)))
        assert not info["is_illegal"] and not info["is_ambiguous"]
        if done:
            break


def test_action_mask_for_a_given_observation():
    """`action_mask_for(raw)` applies the same rules to an observation given from outside (what
    tools/grid2op_agent.py passes from grid2op): it equals `action_mask()` on the env's own state,
    including a substation in cooldown and a disconnected line in cooldown, whose reconnection by a
    set_bus of its substation is then illegal too."""
    env = sandbox(parameters={"nb_timestep_cooldown_line": 3, "nb_timestep_cooldown_sub": 3})
    table = json.loads(env.action_table_json)["actions"]
    other = sandbox()
    env.reset(chronic=0)
    first_sub_entry = next(k for k, a in enumerate(table) if a["kind"] == "set_substation")
    masks = []
    for action in [{}, {"set_line_status": [[3, -1]]}, {}, first_sub_entry, {}]:
        env.step(action)
        mask, given = env.action_mask(), other.action_mask_for(env.raw_observation())
        np.testing.assert_array_equal(mask, given)
        masks.append(given)
    # Line 3 (1_3_3, substations 1 and 3) is out and in cooldown after the second step: every
    # topology of substation 1 sets its origin on a busbar, i.e. would reconnect it: masked.
    sub1 = [k for k, a in enumerate(table) if a["kind"] == "set_substation" and a["sub"] == 1]
    assert sub1 and not any(masks[1][k] for k in sub1)
    assert all(masks[0][k] for k in sub1)
    with pytest.raises(ValueError):
        other.action_mask_for([1, 2, 3])


def test_config_errors_name_the_key():
    """The config is one serde type (tools/py/src/config.rs): a wrong value names its key, nested
    keys included; the adversary is read by the crate's AdversaryKind, and "dataset" on a dataset
    whose config.py declares no opponent (the sandbox) is refused naming the file."""
    with pytest.raises(ValueError, match=r'config\["seed"\]'):
        sandbox(seed="one")
    with pytest.raises(ValueError, match=r'config\["table.reconnections"\]'):
        sandbox(table={"reconnections": "yes"})
    with pytest.raises(ValueError, match=r'config\["table.drop_game_overs"\]'):
        sandbox(table={"drop_game_overs": [[0]]})
    with pytest.raises(ValueError, match=r'config\["parameters.max_sub_changed"\]'):
        sandbox(parameters={"max_sub_changed": "two"})
    with pytest.raises(ValueError, match=r'config\["adversary"\]: "dataset": .*declares no opponent in its config.py'):
        sandbox(adversary="dataset")
    assert sandbox(seed=None).config["seed"] is None  # null = the key left out


def test_value_errors():
    with pytest.raises(ValueError, match="bogus"):
        Env({"dataset": SANDBOX, "bogus": 1})
    with pytest.raises(ValueError, match="dataset"):
        Env({"dataset": "/nonexistent/dataset"})
    with pytest.raises(ValueError, match="chronics"):
        sandbox(chronics=["9999"])
    with pytest.raises(ValueError, match="chronics"):
        sandbox(chronics=[17])
    with pytest.raises(ValueError, match="adversary"):
        sandbox(adversary="evil")
    with pytest.raises(ValueError, match="schedule"):
        sandbox(adversary="random", schedule="weekly")
    with pytest.raises(ValueError, match="attack_lines"):
        sandbox(adversary="random", attack_lines=["no_such_line"])
    with pytest.raises(ValueError, match="max_steps"):
        sandbox(max_steps=-3)
    with pytest.raises(ValueError, match="table"):
        sandbox(table={"add_alone_lines": True})
    with pytest.raises(ValueError, match="redispatch_steps"):
        sandbox(table={"redispatch_steps": [float("nan")]})
    with pytest.raises(ValueError, match="parameters"):
        sandbox(parameters={"no_such_parameter": 1})
    with pytest.raises(ValueError, match="config"):
        Env([1, 2])
    env = sandbox()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    with pytest.raises(ValueError, match="chronic"):
        env.reset(chronic=99)
    with pytest.raises(ValueError, match="chronic"):
        env.reset(chronic="nope")
    with pytest.raises(ValueError, match="start"):
        env.reset(chronic=0, start=10_000)
    env.reset(chronic=0)
    with pytest.raises(ValueError, match="out of range"):
        env.step(154)
    with pytest.raises(ValueError, match="out of range"):
        env.step(-1)
    with pytest.raises(ValueError):
        env.step(True)
    with pytest.raises(ValueError):
        env.step(1.5)
    with pytest.raises(ValueError, match="finite"):
        env.step({"redispatch": [[0, float("nan")]]})
    with pytest.raises(ValueError):
        env.step({"not_an_action": 1})
    with pytest.raises(ValueError):
        env.step({"set_bus": {"substations_id": [[1, [1, 2]]]}})
    with pytest.raises(ValueError):
        env.step("{not json")
    with pytest.raises(ValueError):
        env.step({"set_line_status": [[99, -1]]})
    # None of those consumed a step.
    assert env.current_step == 0
    env.step(0)
    assert env.current_step == 1
    with pytest.raises(ValueError, match="thermal"):
        env.set_thermal_limits([1.0, 2.0])


def test_chronic_cycle_and_selection():
    env = sandbox(chronics=["0002", 0], max_steps=3)
    assert env.chronics == ["0002", "0000"]
    env.reset()
    assert env.chronic == "0002"
    env.reset()
    assert env.chronic == "0000"
    env.reset()
    assert env.chronic == "0002"
    env.reset(chronic="0001")
    assert env.chronic == "0001"
    assert env.max_step == 3
    for k in range(3):
        _, _, done, _ = env.step(0)
    assert done


def test_pickle_round_trip(tmp_path, monkeypatch):
    env = sandbox(max_steps=5, seed=3, table={"redispatch_steps": [2.0]})
    env.set_thermal_limits([x * 1.1 for x in env.thermal_limits])
    # The dataset path is absolute in the stored config, so unpickling elsewhere works.
    monkeypatch.chdir(tmp_path)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.config == env.config
    assert clone.action_table_hash == env.action_table_hash
    assert clone.obs_spec_hash == env.obs_spec_hash
    assert clone.thermal_limits == pytest.approx(env.thermal_limits)
    a = env.reset(chronic=1)
    b = clone.reset(chronic=1)
    np.testing.assert_array_equal(a, b)
    for _ in range(5):
        ra = env.step(0)
        rb = clone.step(0)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1] == rb[1]
    venv = VecEnv({"dataset": SANDBOX, "max_steps": 4}, 3, seed=7)
    vclone = pickle.loads(pickle.dumps(venv))
    assert vclone.num_envs == 3 and vclone.seed == 7
    np.testing.assert_array_equal(venv.reset(copy=True), vclone.reset(copy=True))


def test_default_dataset_is_relative_to_cwd(monkeypatch):
    monkeypatch.chdir(ROOT)
    env = Env({})
    assert env.config["dataset"] == SANDBOX
    assert Env().n_actions == 154
    assert gridsentry.DEFAULT_DATASET == "data/l2rpn_case14_sandbox"


def test_vecenv_shapes_dtypes_and_autoreset():
    n = 3
    venv = VecEnv({"dataset": SANDBOX, "max_steps": 4}, n, seed=0)
    assert venv.num_envs == n == len(venv)
    obs = venv.reset()
    assert obs.shape == (n, venv.obs_size) and obs.dtype == np.float32
    assert venv.chronics == ["0000", "0001", "0002"]
    single = sandbox()
    np.testing.assert_array_equal(obs[1], single.reset(chronic=1))
    masks = venv.action_masks()
    assert masks.shape == (n, venv.n_actions) and masks.dtype == np.bool_
    for t in range(1, 5):
        obs, rewards, dones, infos = venv.step(np.zeros(n, dtype=np.int64))
        assert obs.shape == (n, venv.obs_size) and obs.dtype == np.float32
        assert rewards.shape == (n,) and rewards.dtype == np.float32
        assert dones.shape == (n,) and dones.dtype == np.bool_
        assert isinstance(infos, list) and len(infos) == n
        if t < 4:
            assert not dones.any()
            assert all("final_score" not in i for i in infos)
    # Step 4 ended every episode: auto-reset onto the next chronic of each env's cycle.
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["episode_steps"] == 4 and info["episode_length"] == 4
        assert info["final_score"] > 0
        assert info["final_obs"].shape == (venv.obs_size,)
        assert info["chronic"] == ["0000", "0001", "0002"][i]
    assert venv.chronics == ["0001", "0002", "0000"]
    np.testing.assert_array_equal(obs[2], single.reset(chronic=0))
    # Buffers are reused unless copy=True; lists and int32 arrays are accepted as actions.
    o1, *_ = venv.step([0, 0, 0])
    o2, *_ = venv.step(np.zeros(n, dtype=np.int32), copy=True)
    assert o1 is obs and o2 is not obs
    with pytest.raises(ValueError, match="ids"):
        venv.step(np.zeros(n + 1, dtype=np.int64))
    with pytest.raises(ValueError, match="out of range"):
        venv.step(np.array([0, 0, 999]))
    with pytest.raises(ValueError, match="integer"):
        venv.step(np.zeros(n))
    with pytest.raises(ValueError):
        VecEnv({"dataset": SANDBOX}, 0)


def test_vecenv_game_over_autoreset():
    venv = VecEnv({"dataset": REALISTIC, "max_steps": 2016, "chronics": [0]}, 1)
    venv.reset()
    for t in range(1, 800):
        obs, rewards, dones, infos = venv.step(np.zeros(1, dtype=np.int64))
        if dones[0]:
            break
    assert t == 799
    info = infos[0]
    assert info["game_over"] and info["episode_steps"] == 798 and info["episode_length"] == 799
    assert rewards[0] == pytest.approx(-10.0)
    assert venv.raw_observation(0)["step"] == 0


def test_vecenv_threads_give_the_single_thread_results():
    """`threads` only splits the envs over threads: every array and info equal, step by step,
    through auto-resets and random attacks; the setting pickles; threads=0 is refused."""
    cfg = {"dataset": REALISTIC, "adversary": "random", "max_steps": 60}
    rng = np.random.default_rng(0)
    n, steps = 5, 150
    plan = rng.integers(0, 2, size=(steps, n))
    runs = []
    for threads in (1, 2, 3):
        venv = VecEnv(cfg, n, seed=7, threads=threads)
        assert venv.threads == threads
        trace = [venv.reset(copy=True)]
        for t in range(steps):
            masks = venv.action_masks()
            acts = [int(np.flatnonzero(masks[i])[-1]) if plan[t, i] else 0 for i in range(n)]
            obs, rewards, dones, infos = venv.step(acts, copy=True)
            trace.append((obs, rewards, dones, infos))
        runs.append(trace)
    dones_per_env = sum(step[2].astype(int) for step in runs[0][1:])
    assert (dones_per_env >= 1).all()  # every env auto-reset at least once
    for other in runs[1:]:
        np.testing.assert_array_equal(other[0], runs[0][0])
        for a, b in zip(runs[0][1:], other[1:]):
            for x, y in zip(a[:3], b[:3]):
                np.testing.assert_array_equal(x, y)
            for ia, ib in zip(a[3], b[3]):
                assert ia.keys() == ib.keys()
                for k in ia:
                    if isinstance(ia[k], np.ndarray):
                        np.testing.assert_array_equal(ia[k], ib[k])  # final_obs, bit for bit
                    else:
                        assert ia[k] == ib[k], k
    clone = pickle.loads(pickle.dumps(VecEnv(cfg, 2, seed=1, threads=2)))
    assert (clone.threads, clone.num_envs, clone.seed) == (2, 2, 1)
    with pytest.raises(ValueError, match="threads"):
        VecEnv(cfg, 2, threads=0)


def test_a_failed_vecenv_step_has_stepped_the_same_envs_with_or_without_threads(tmp_path):
    """An env whose auto-reset fails (its next chronic was corrupted on disk after the VecEnv
    started) raises a RuntimeError naming it; the envs after it have stepped all the same, with
    one thread as with two."""
    import shutil

    after = {}
    for threads in (1, 2):
        ds = tmp_path / f"sandbox_{threads}"
        shutil.copytree(SANDBOX, ds)
        venv = VecEnv({"dataset": str(ds), "max_steps": 2}, 2, threads=threads)
        venv.reset()  # env 0 on chronic 0000, env 1 on 0001; their next ones: 0001 and 0002
        venv.step([0, 0])
        (ds / "chronics" / "0001" / "load_p.csv.bz2").write_bytes(b"not a bz2 stream")
        with pytest.raises(RuntimeError, match=r"env 0: auto-reset.*0001"):
            venv.step([0, 0])  # both episodes end (max_steps 2) and auto-reset
        after[threads] = (venv.raw_observation(1)["step"], venv.chronics[1])
    assert after[1] == after[2] == (0, "0002")


def _step_in_child(venv, queue):
    obs, *_ = venv.step(np.zeros(venv.num_envs, dtype=np.int64), copy=True)
    queue.put(obs.shape)


def test_a_threaded_vecenv_steps_in_a_forked_child():
    """The pool's threads do not survive fork(): the child builds its own instead of waiting."""
    import multiprocessing

    venv = VecEnv({"dataset": SANDBOX}, 4, threads=2)
    venv.reset()
    venv.step(np.zeros(4, dtype=np.int64))  # the parent's pool has run
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_step_in_child, args=(venv, queue))
    child.start()
    child.join(timeout=60)
    if child.is_alive():
        child.kill()
        pytest.fail("a forked child's VecEnv.step hung")
    assert child.exitcode == 0 and queue.get(timeout=5) == (4, venv.obs_size)


def reconnect_agent(env, table):
    """grid2op's RecoPowerlineAgent through the table: reconnect the first line that can be."""
    mask = env.action_mask()
    for k, a in enumerate(table):
        if a["kind"] == "reconnect" and mask[k]:
            return k
    return 0


def test_opponent_grid2op_schedule_attacks_at_96_and_288():
    env = sandbox(adversary="random", schedule="grid2op", seed=0)
    table = json.loads(env.action_table_json)["actions"]
    env.reset(chronic=0)
    starts, attacked, lines = [], 0, set()
    attackable = {env.line_names.index(n) for n in gridsentry.DEFAULT_ATTACK_LINES}
    while True:
        _, _, done, info = env.step(reconnect_agent(env, table))
        if info["opponent_attack_line"] is not None:
            attacked += 1
            lines.add(info["opponent_attack_line"])
        if info["opponent_attack_started"]:
            starts.append(info["step"])
            assert info["opponent_attack_duration"] == 48
        if done:
            break
    assert starts[:2] == [96, 288]
    assert starts == [96, 288], f"no attack at 576 within 575 steps ({starts})"
    assert attacked == 96
    assert lines <= attackable


def test_opponent_paper_schedule():
    env = sandbox(adversary="random", schedule="paper", attack_duration=5, max_steps=100)
    table = json.loads(env.action_table_json)["actions"]
    env.reset(chronic=0)
    starts = []
    while True:
        _, _, done, info = env.step(reconnect_agent(env, table))
        if info["opponent_attack_started"]:
            starts.append(info["step"])
        if done:
            break
    assert starts[:3] == [20, 40, 60]


def test_reset_seed_makes_opponent_reproducible():
    def attacked_lines(seed):
        env = sandbox(adversary="random", schedule="paper", max_steps=120)
        env.reset(chronic=0, seed=seed)
        out = []
        while True:
            _, _, done, info = env.step(0)
            if info["opponent_attack_started"]:
                out.append(info["opponent_attack_line"])
            if done:
                return out

    first = attacked_lines(5)
    assert first and first == attacked_lines(5)
    # and the seed matters: other seeds draw other lines
    assert any(attacked_lines(s) != first for s in range(6, 12))


@pytest.mark.filterwarnings("ignore:.*Box observation space")
def test_gym_wrappers():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from gridsentry.gym import GridSentryEnv, GridSentryVectorEnv

    env = GridSentryEnv({"dataset": SANDBOX, "max_steps": 10})
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=1, options={"chronic": 2})
    assert env.observation_space.contains(obs)
    assert info["chronic"] == "0002" and info["action_mask"].shape == (154,)
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(0)
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            break
    assert truncated and not terminated
    # A random legal action is accepted (it may end the episode: a topology can split the grid).
    env.reset(seed=2)
    action = env.action_space.sample(mask=info["action_mask"].astype(np.int8))
    *_, info = env.step(action)
    assert not info["is_illegal"]
    assert env.action_masks().shape == (154,)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.env.config == env.env.config

    made = gym.make("gridsentry/L2RPN-v0", config={"dataset": SANDBOX, "max_steps": 3})
    made.reset(seed=0)
    made.close()

    venv = GridSentryVectorEnv({"dataset": SANDBOX, "max_steps": 3}, num_envs=2, threads=2)
    assert venv.env.threads == 2
    obs, info = venv.reset(seed=0)
    assert obs.shape == (2, venv.single_observation_space.shape[0])
    for _ in range(3):
        obs, rewards, term, trunc, infos = venv.step(np.zeros(2, dtype=np.int64))
    assert trunc.all() and not term.any()
    assert infos["_final_score"].all()
    assert infos["action_mask"].shape == (2, 154)
    assert math.isfinite(float(rewards.sum()))


def test_adversary_env_from_python():
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[3]
    protagonist = str(root / "tests/fixtures/policy/protagonist_linear.onnx")
    adv = gridsentry.AdversaryEnv({"dataset": SANDBOX, "protagonist": protagonist})
    n_lines = len(gridsentry.DEFAULT_ATTACK_LINES)
    assert adv.n_actions == n_lines + 1  # one per attackable line, then "no attack"
    obs = adv.reset(chronic=0)
    assert obs.shape == (adv.obs_size,) and obs.dtype == np.float32
    obs, reward, done, info = adv.step(n_lines)
    assert info["attacked"] is None and info["steps"] == 20 and -20.0 <= reward < 0.0
    obs, reward, done, info = adv.step(1)
    assert info["attacked"] == 4
    with pytest.raises(ValueError):
        adv.step(99)
    with pytest.raises(ValueError, match="protagonist"):
        gridsentry.AdversaryEnv({"dataset": SANDBOX})
