"""tools/train/ray_rollout.py on a real two-node Ray cluster on this machine (a head and a second
node, each `ray start --block` on 127.0.0.1 with one CPU, so the two workers land on different
nodes; both stopped by the fixture, by the pids this file started). Ray's gcs_server and raylet
listen on every interface whatever --node-ip-address says (seen with `ss -ltnp`), so the cluster
tests run in a private network namespace holding only the loopback interface (`unshare -n`, in a
pytest child; the namespace goes away with its last process): PPO with 2 workers
gives the same metrics, bit for bit, as the same workers run in this process; a worker killed
during a run (ray.kill while its rollout is under way, os.kill of its process between epochs) is
replaced and its share redone, with the same result as the in-process fault drill and every
episode counted once against the env's own episode lengths; an unreachable --ray-address fails
at once with a clear message."""
import csv
import os
import pathlib
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest
import torch

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools/train"))

import gtrxl  # noqa: E402
import ppo  # noqa: E402
import ray_rollout  # noqa: E402
import train_common as common  # noqa: E402

torch.set_num_threads(1)
IN_NETNS = os.environ.get("GS_RAY_NETNS") == "1"
in_private_netns = pytest.mark.skipif(not IN_NETNS, reason="run by test_ray_cluster_in_a_private_network_namespace")
REALISTIC = str(ROOT / "data/rte_case14_realistic")
RAY = str(pathlib.Path(sys.executable).with_name("ray"))
TINY = dict(embed=32, shared=16, actor=(16, 16), critic=(16, 16))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def descendants(pids) -> set:
    """These processes and all their descendants (Ray's workers start sessions of their own, so
    the process group of `ray start` does not hold them)."""
    out = subprocess.run(["ps", "-eo", "pid=,ppid="], capture_output=True, text=True).stdout.split()
    children = {}
    for pid, ppid in zip(out[::2], out[1::2]):
        children.setdefault(int(ppid), []).append(int(pid))
    found, todo = set(), list(pids)
    while todo:
        p = todo.pop()
        if p not in found:
            found.add(p)
            todo += children.get(p, [])
    return found


def alive(pids) -> list:
    out = []
    for p in pids:
        try:
            os.kill(p, 0)
            with open(f"/proc/{p}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] != "Z":
                    out.append(p)
        except (OSError, IndexError):
            pass
    return out


def stop_nodes(procs):
    """SIGTERM each `ray start --block` process (it stops its node), then SIGKILL whatever this
    fixture's processes started that is still alive, by pid."""
    started = descendants([p.pid for p in procs])
    for p in reversed(procs):
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            pass
    deadline = time.time() + 10
    while alive(started) and time.time() < deadline:
        time.sleep(0.2)
    for pid in alive(started):
        os.kill(pid, signal.SIGKILL)
    for p in procs:
        if p.poll() is None:
            p.wait(timeout=10)
    time.sleep(0.3)
    return alive(started)


@pytest.fixture(scope="module")
def cluster():
    """A head node and a second node on 127.0.0.1, one CPU each; yields the head's HOST:PORT."""
    port = free_port()
    address = f"127.0.0.1:{port}"
    temp = tempfile.mkdtemp(prefix="rgs-")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    # Ray's token authentication (on by default for `ray start`): a fresh token for this cluster
    # alone, readable by this user only, given to both nodes and to the drivers of this process
    # (the fixture's check and the trainers under test), never to ~/.ray.
    token = pathlib.Path(temp) / "auth_token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    env["RAY_AUTH_TOKEN_PATH"] = str(token)
    driver_token = os.environ.get("RAY_AUTH_TOKEN_PATH")
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(token)
    common_flags = ["--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--num-gpus", "0", "--block",
                    "--disable-usage-stats", "--object-store-memory", str(80 * 1024 * 1024)]
    procs = []
    log = open(pathlib.Path(temp) / "nodes.log", "w")
    try:
        procs.append(subprocess.Popen([RAY, "start", "--head", "--port", str(port), "--include-dashboard", "false",
                                       "--temp-dir", temp, *common_flags], env=env, stdout=log, stderr=log,
                                      start_new_session=True))
        deadline = time.time() + 90
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.time() > deadline or procs[0].poll() is not None:
                    raise RuntimeError(f"ray head did not come up: {(pathlib.Path(temp) / 'nodes.log').read_text()}")
                time.sleep(0.5)
        procs.append(subprocess.Popen([RAY, "start", "--address", address, *common_flags], env=env, stdout=log,
                                      stderr=log, start_new_session=True))
        import ray

        ray.init(address=address, log_to_driver=False)
        try:
            deadline = time.time() + 90
            while len([n for n in ray.nodes() if n["Alive"]]) < 2:
                if time.time() > deadline or procs[1].poll() is not None:
                    raise RuntimeError(f"second node did not join: {(pathlib.Path(temp) / 'nodes.log').read_text()}")
                time.sleep(0.5)
        finally:
            ray.shutdown()
        yield address
    finally:
        left = stop_nodes(procs)
        log.close()
        if driver_token is None:
            os.environ.pop("RAY_AUTH_TOKEN_PATH", None)
        else:
            os.environ["RAY_AUTH_TOKEN_PATH"] = driver_token
        shutil.rmtree(temp, ignore_errors=True)
        assert not left, f"Ray processes left running: {left}"


def run_cluster_tests_in_private_netns(test_file, passed: int):
    """The `test_cluster_*` tests of `test_file`, in a pytest child inside `unshare -n` (loopback
    only); all `passed` of them pass."""
    if IN_NETNS:
        pytest.skip("already inside the namespace")
    if shutil.which("unshare") is None or subprocess.run(["unshare", "-n", "true"]).returncode != 0:
        pytest.skip("needs `unshare -n` (root or CAP_SYS_ADMIN): Ray's servers would listen on every interface")
    env = {**os.environ, "GS_RAY_NETNS": "1"}
    cmd = ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$0" -m pytest -q -x -p no:cacheprovider "$1" '
           '-k test_cluster_', sys.executable, str(test_file)]
    out = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, timeout=600)
    print(out.stdout[-6000:], out.stderr[-3000:])
    assert out.returncode == 0, out.stdout[-6000:]
    assert re.search(rf"\b{passed} passed", out.stdout), out.stdout[-2000:]


def test_ray_cluster_in_a_private_network_namespace():
    """The cluster tests of this file, in a pytest child inside `unshare -n` (loopback only)."""
    run_cluster_tests_in_private_netns(__file__, passed=3)


def ppo_args(run_dir, **kw):
    base = dict(run_dir=str(run_dir), dataset=REALISTIC, epochs=2, num_envs=4, num_steps=48, update_epochs=2,
                num_minibatches=2, max_steps=20, progress=False, tensorboard=False, eval_split="", seed=3,
                workers=2, envs_per_worker=2, **TINY)
    base.update(kw)
    return ppo.Args(**base)


def rows(run_dir):
    return list(csv.DictReader((pathlib.Path(run_dir) / "metrics.csv").open()))


LEARNING = lambda k: k.startswith(("losses/", "charts/")) or k in ("epoch", "global_step")  # noqa: E731


@in_private_netns
def test_cluster_ppo_on_two_nodes_equals_the_in_process_run(cluster, tmp_path):
    on_ray = ppo.train(ppo_args(tmp_path / "ray", ray_address=cluster))
    local = ppo.train(ppo_args(tmp_path / "local", ray_address="inprocess"))
    a, b = rows(tmp_path / "ray"), rows(tmp_path / "local")
    assert len(a) == len(b) == 2
    for ra, rb in zip(a, b):
        keys = [k for k in ra if LEARNING(k)]
        assert "losses/policy_loss" in keys and "charts/episodic_return" in keys
        assert {k: ra[k] for k in keys} == {k: rb[k] for k in keys}  # the CSV's exact decimal strings
        assert float(ra["charts/episodes"]) > 0
    assert on_ray["model_id"] == local["model_id"]  # the weights digest: the same trained weights
    card = (pathlib.Path(on_ray["card"])).read_text()
    assert "2 worker(s) x 2 env(s) (Ray cluster 127.0.0.1" in card and "2 node(s)" in card


def spec_and_policy(seed=5):
    args = ppo_args("/unused", max_steps=9)
    cfg_env = common.env_config(args)
    probe = common.make_vec_env(args)
    net = gtrxl.NetConfig(obs_size=probe.obs_size, n_actions=probe.n_actions, **TINY)
    torch.manual_seed(seed)
    policy = gtrxl.FeedForwardPolicy(net)
    spec = ray_rollout.WorkerSpec(env_config=cfg_env, n_envs=2, net=net.to_dict(), reward="score", reward_scale=0.01,
                                  gamma=0.99)
    return spec, policy


def run_pool(pool, policy, epochs, t_len, between=None):
    out = []
    try:
        for e in range(epochs):
            if between:
                between(pool, e)
            out.append(pool.rollout(policy, t_len))
            with torch.no_grad():  # the learner's update: the next epoch's weights differ
                for p in policy.parameters():
                    p.add_(0.01 * torch.randn_like(p))
    finally:
        pool.close()
    return out


def check_episodes_exact(parts, workers, m):
    """Every counted episode is one `done` of the gathered batch and lasted exactly the steps
    the batch holds for it: the env's own `episode_length` (steps played) equals the distance to
    the env column's previous done (or to the start of that worker incarnation's columns)."""
    n = workers * m
    since = np.zeros(n, int)
    total = 0
    for r in parts:
        starts = r.get("fresh_columns", [])
        since[starts] = 0
        by_cell = {(e["t"], e["env"]): e for e in r["finished"]}
        assert len(by_cell) == len(r["finished"])
        done = r["done"]
        assert int(done.sum()) == len(r["finished"])
        for t in range(done.shape[0]):
            since += 1
            for c in np.flatnonzero(done[t]):
                e = by_cell[(t, int(c))]
                assert e["episode_length"] == since[c], (t, c, e, since[c])
                since[c] = 0
        total += len(r["finished"])
    return total


@in_private_netns
def test_cluster_killed_worker_is_replaced_and_its_share_redone(cluster):
    """Worker 1 dies twice: ray.kill while its epoch-1 rollout is under way (the drill), then
    os.kill of its process before epoch 3. The reference is the in-process pool whose worker 1
    raises half-way through epochs 1 and 3: a replaced worker's share does not depend on when
    or how its predecessor died (the partial rollout is dropped, the new incarnation starts fresh
    episodes from its own seeds), so the two runs must match bit for bit."""
    t_len, epochs = 40, 4
    spec, policy0 = spec_and_policy()
    state = {k: v.clone() for k, v in policy0.state_dict().items()}

    def fresh_policy():
        p = gtrxl.FeedForwardPolicy(policy0.cfg)
        p.load_state_dict(state)
        torch.manual_seed(11)
        return p

    ref_pool = ray_rollout.RolloutPool(spec, 2, 7, address="inprocess", fault_plan={(1, 1), (1, 3)})
    ref = run_pool(ref_pool, fresh_policy(), epochs, t_len)

    def os_kill_before_epoch_3(pool, e):
        if e == 3:
            pid = pool.pids()[1]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    killed = []
    pool = ray_rollout.RolloutPool(spec, 2, 7, address=cluster, fault_plan={(1, 1)})
    assert len(pool.nodes) == 2
    on_ray = run_pool(pool, fresh_policy(), epochs, t_len, between=os_kill_before_epoch_3)
    assert killed and not alive(killed)
    assert pool.restarts == ref_pool.restarts == 2 and pool.incarnation == ref_pool.incarnation == [0, 2]
    for r, o in zip(ref, on_ray):
        for k in ("obs", "masks", "act", "logp", "val", "rew", "done", "next_value"):
            assert np.array_equal(r[k], o[k]), k
        assert r["finished"] == o["finished"] and r["illegal"] == o["illegal"]
    # worker 1's new incarnations play columns 2, 3 from fresh episodes at epochs 1 and 3
    ref[1]["fresh_columns"] = ref[3]["fresh_columns"] = [2, 3]
    assert check_episodes_exact(ref, 2, 2) > 4 * 2 * 2  # episodes of at most 9 steps in 40-step rollouts


@in_private_netns
def test_cluster_grid2op_table_cells_on_ray_equal_the_sequential_ones(cluster):
    """tools/grid2op_table.py --ray-address: its cells run as Ray tasks on the cluster come back in
    order and equal, figure for figure, the same cells run one after the other here."""
    sys.path.insert(0, str(ROOT / "tools"))
    import grid2op_table

    chronics = sorted(p.name for p in (pathlib.Path(REALISTIC) / "chronics").iterdir() if p.is_dir())
    calls = [(REALISTIC, "do-nothing", adv, [(0, chronics[0], 0, seed)], chronics)
             for adv, seed in (("none", 0), ("random", 5))]
    here = list(grid2op_table.run_cells(calls, None))
    on_ray = grid2op_table.run_cells(calls, cluster)
    strip = lambda c: {k: v for k, v in c.items() if k != "wall_s"}  # noqa: E731
    assert [strip(c) for c in on_ray] == [strip(c) for c in here]
    assert here[0]["episodes"][0]["steps"] > 0


def test_unreachable_ray_address_is_a_clear_error_at_once(tmp_path):
    """Nothing listens on the port: the connection is refused at once and the run stops with the
    address and the fix, before Ray's own connection retries (which go on for minutes)."""
    port = free_port()
    msg = rf"--ray-address 127.0.0.1:{port}: no Ray head reachable there \(.*refused.*\); start one with `ray start"
    t0 = time.time()
    with pytest.raises(SystemExit, match=msg):
        ray_rollout.connect(f"127.0.0.1:{port}", 1)
    assert time.time() - t0 < 5
    t0 = time.time()
    with pytest.raises(SystemExit, match=msg):  # through ppo.py (its env set up first)
        ppo.train(ppo_args(tmp_path / "x", ray_address=f"127.0.0.1:{port}"))
    assert time.time() - t0 < 60
    with pytest.raises(SystemExit, match="expected HOST:PORT"):
        ppo.train(ppo_args(tmp_path / "y", ray_address="nonsense"))


def test_fault_drill_and_resume_through_ppo_in_process(tmp_path):
    """`--fault-drill 1@1` through ppo.py (the workers in this process): the run ends with every
    epoch's steps and one restart logged from epoch 2 on; then `--resume` from the run's
    checkpoint continues with workers (seeded from the resume epoch) for one more epoch."""
    run = tmp_path / "drill"
    ppo.train(ppo_args(run, ray_address="inprocess", fault_drill=("1@1",), epochs=2, checkpoint_every=1))
    r = rows(run)
    assert [int(float(x["global_step"])) for x in r] == [4 * 48, 2 * 4 * 48]
    assert [float(x["workers/restarts"]) for x in r] == [0.0, 1.0]
    ppo.train(ppo_args(run, ray_address="inprocess", epochs=3, resume=str(run / "checkpoint.pt")))
    r = rows(run)
    assert [int(float(x["epoch"])) for x in r] == [1, 2, 3] and int(float(r[-1]["global_step"])) == 3 * 4 * 48
    assert np.isfinite(float(r[-1]["losses/policy_loss"]))
    assert ray_rollout.worker_seed(3, 1, 0, 2) not in {ray_rollout.worker_seed(3, w, k, 0) for w in range(2)
                                                       for k in range(3)}
    with pytest.raises(SystemExit, match="--fault-drill '5@1': expected W@E with W < --workers 2"):
        ppo.train(ppo_args(tmp_path / "bad", ray_address="inprocess", fault_drill=("5@1",)))
