"""Pieces shared by the training scripts that are not the algorithm: the command line from a
settings dataclass and the settings the scripts share (`RunArgs`, `PpoLossArgs`, `PpoArgs`), the env config (the
fixed train split and the adversary mix are the bindings' config keys `episodes` and `adversary`:
the split rule is the Rust `env::split::episodes`, never re-implemented here), GAE, the CSV +
TensorBoard logger, checkpoints, the evaluation of an exported ONNX model: through the gridsentry
env (`evaluate_onnx`, illegal actions masked, argmax) and through the Rust CLI `gridsentry eval`
(`cli_eval`, the daemon's own decision path), the end of a protagonist run (`finish`: export,
evaluation, card) and the int8 quantization of an export (`quantize_file`)."""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import pathlib
import shutil
import subprocess
import sys
import time

import numpy as np
import torch

import gtrxl

ROOT = pathlib.Path(__file__).resolve().parents[2]


# ---------------------------------------------------------------------------------------------
# command line from a dataclass
# ---------------------------------------------------------------------------------------------


def _parse_bool(s: str) -> bool:
    if s.lower() in ("1", "true", "yes", "on"):
        return True
    if s.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {s!r}")


def field_docs(cls) -> dict[str, str]:
    """The docstring under each field of the settings dataclass `cls` (`x: int = 1` then
    `\"\"\"what x is\"\"\"`), read from its source; the section comments (`# run`) of the fields
    that have none."""
    import ast
    import inspect
    import textwrap

    docs = {}
    # Base classes first: a field a subclass restates (a new default) keeps its base's docstring
    # unless the subclass gives one.
    for klass in reversed(cls.__mro__):
        if klass is object:
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, after in zip(body, body[1:] + [None]):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                    and isinstance(after, ast.Expr) and isinstance(getattr(after, "value", None), ast.Constant)
                    and isinstance(after.value.value, str)):
                docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def model_outputs(out) -> list[pathlib.Path]:
    """The files an export to `out` writes: the model, its card, a history model's sidecar."""
    out = pathlib.Path(out)
    return [out, out.with_suffix(".json"), out.with_name(out.stem + ".memory.onnx")]


def parse_args(cls, argv=None, description: str | None = None, outputs=None):
    """`--field-name VALUE` for every field of the settings dataclass `cls`; each flag's help is
    the field's docstring (or its name) and its default. The description keeps its line breaks
    (one example command per line). `--force` is added: without it, a run whose outputs
    (`outputs(args)`, default: the model files of `args.out`) would replace files git tracks (the
    shipped models) is refused before it starts."""
    parser = argparse.ArgumentParser(description=description,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--force", action="store_true",
                        help="allow replacing files git tracks (the shipped models under models/)")
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        flag = "--" + f.name.replace("_", "-")
        what = docs.get(f.name, f.name.replace("_", " "))
        what = what.replace("%", "%%")
        if isinstance(default, bool):
            parser.add_argument(flag, type=_parse_bool, default=default, metavar="BOOL",
                                help=f"{what} (default {default})")
        elif isinstance(default, (tuple, list)):
            kind = type(default[0]) if default else str
            parser.add_argument(flag, type=lambda s, k=kind: tuple(k(x) for x in s.split(",") if x), default=default,
                                metavar="A,B,..", help=f"{what} (default {','.join(map(str, default))})")
        elif default is None:
            parser.add_argument(flag, type=str, default=None, help=f"{what} (default none)")
        else:
            shown = str(default).replace('%', '%%') if default != "" else "empty"
            parser.add_argument(flag, type=type(default), default=default, help=f"{what} (default {shown})")
    ns = vars(parser.parse_args(argv))
    force = ns.pop("force")
    args = cls(**ns)
    if outputs is None:
        def outputs(a):
            return model_outputs(a.out) if getattr(a, "out", "") else []
    sys.path.insert(0, str(ROOT / "tools"))
    import outputs as output_rule

    output_rule.check_writable(outputs(args), force)
    return args


# ---------------------------------------------------------------------------------------------
# settings the training scripts share (each script's Args adds its own and its defaults)
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass
class RunControlArgs:
    """Where a run writes, its seed, resumption and when it stops: the settings of every learner
    (`RunArgs` adds the env, PPO's batch, the network and the evaluation)."""
    # run
    run_dir: str = "runs"
    """metrics.csv, tb/, checkpoint.pt go here"""
    out: str = ""
    """ONNX file to export at the end (default <run_dir>/model.onnx); the card is beside it"""
    model_id: str = ""
    """default <algorithm>-<grid>-<weights digest>"""
    seed: int = 1
    threads: int = 1
    """torch.set_num_threads"""
    resume: str = ""
    """checkpoint to continue from (weights, optimizer, counters, RNG)"""
    checkpoint_every: int = 10
    keep_checkpoints: bool = False
    """also keep each checkpoint as checkpoint-epochN.pt (for choosing one on the validation split)"""
    tensorboard: bool = True
    progress: bool = True
    # stopping: whichever comes first (0 = no limit; at least one must be set)
    epochs: int = 2000
    total_steps: int = 0
    max_wall_s: float = 0.0


@dataclasses.dataclass
class RunArgs(RunControlArgs):
    # env
    dataset: str = "data/rte_case14_realistic"
    split: str = "train"
    """episodes the env samples: train | validation | test | all (the fixed split of src/env/split.rs, through
    the bindings' `episodes` config) or none (whole chronics from row 0)"""
    episode_length: int = 864
    chronics: tuple = ()
    """chronic folder names to restrict to (default all)"""
    # PPO (paper: 2,000 steps per epoch, 10 updates, γ 0.99, clip 0.2)
    num_envs: int = 4
    num_steps: int = 500
    """steps per env per epoch: num_envs × num_steps = 2,000"""
    update_epochs: int = 10
    num_minibatches: int = 4
    learning_rate: float = 3e-4
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    # network
    embed: int = 400
    shared: int = 200
    actor: tuple = (200, 200)
    critic: tuple = (200, 200)
    # evaluation of the exported model (argmax, through the env; 0 = none)
    eval_split: str = "test"
    """evaluation with the Rust CLI `gridsentry eval` on this split ("" = none), for each eval adversary"""
    eval_episodes: int = 30
    eval_seed: int = 0
    notes: str = ""
    """free text for the model card"""


@dataclasses.dataclass
class PpoLossArgs(RunArgs):
    """PPO's loss (ppo.py, ppo_gtrxl.py, ppo_adversary.py)."""
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_coef: float = 0.2
    clip_vloss: bool = True
    norm_adv: bool = True
    ent_coef: float = 0.01
    target_kl: float = 0.0
    """stop the update passes of an epoch early above this KL (0 = never)"""


@dataclasses.dataclass
class AdversaryMixArgs:
    """A protagonist's episodes: their length cap, the adversary mix and the reward (ppo.py,
    ppo_gtrxl.py, imitate_greedy.py; `env_config` and `data_section` read them)."""
    max_steps: int = 0
    """cap on the episode length (0 = to the end of the chronic)"""
    adversary: str = "none"
    """none | random | dataset | FILE.onnx, or a comma-separated mix drawn per episode (e.g. none,random)"""
    adversary_weights: tuple = ()
    """weights of the mix (default equal), e.g. 1,1"""
    schedule: str = "paper"
    attack_lines: tuple = ()
    """lines the random adversary attacks (default the bindings': the 14-bus grids' five; name them on other grids)"""
    reward: str = "score"
    """score: per-step [0, 1] score (0 on game over); redisp: RedispReward × reward_scale"""


@dataclasses.dataclass
class PpoArgs(AdversaryMixArgs, PpoLossArgs):
    """The protagonist PPO runs (ppo.py, ppo_gtrxl.py): the env's adversary mix and reward and the
    evaluation of the export."""
    init_from: str = ""
    """start from these weights (a checkpoint.pt or an exported .onnx with its card); fresh optimizer and counters"""
    dataset_command: str = ""
    """the command that generates `dataset` when git does not track it (e.g. /tmp/gen/...: the card's
    generated_data, with the folder's fingerprint, so tools/check_cards.py --generated can re-run its cells)"""
    critic_warmup_epochs: int = 0
    """first epochs of the run in which only the critic's own layers learn (value loss alone, the policy's
    outputs unchanged): for fine-tuning a policy whose critic was not trained with it (e.g. a distilled one)"""
    reward_scale: float = 0.01
    anneal_lr: bool = False
    eval_chronics: tuple = ()
    """Python-side evaluation (through the env) on these whole chronics (default none)"""
    eval_adversaries: tuple = ("none",)


# ---------------------------------------------------------------------------------------------
# rollout workers (tools/train/ray_rollout.py): the settings every learner shares
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass
class RolloutArgs:
    workers: int = 0
    """rollout workers (each a VecEnv + a CPU policy copy); 0 = the single-process loop, no workers"""
    envs_per_worker: int = 0
    """envs of each worker (0 = num_envs / workers); the run has workers x envs_per_worker envs"""
    ray_address: str = ""
    """with --workers: "" starts a local Ray instance (node address 127.0.0.1, though Ray's servers
    listen on every interface: `unshare -n` keeps them private), HOST:PORT joins that cluster,
    inprocess runs the same workers in this process without Ray"""
    worker_restarts: int = 3
    """rounds of restarts an epoch may need (a worker that dies redoes its share of the rollout)"""
    fault_drill: tuple = ()
    """W@E,...: worker W dies during epoch E's rollout (a drill of the recovery; default none)"""


def rollout_pool(args, net_cfg, start_epoch: int = 0, kind: str = "ppo", config: dict | None = None,
                 extra: dict | None = None):
    """The RolloutPool of `args` (None with --workers 0): workers x envs_per_worker envs of the
    run's env config (or `config`), policy copies of `net_cfg` (gtrxl.NetConfig), seeded from
    args.seed and `start_epoch` (see ray_rollout.worker_seed); `kind` names the learner's worker
    (ray_rollout.WORKERS), `extra` what it needs besides."""
    if not args.workers:
        return None
    import ray_rollout

    per = args.envs_per_worker or args.num_envs // args.workers
    if per < 1 or (not args.envs_per_worker and args.num_envs % args.workers):
        raise SystemExit(f"--num-envs {args.num_envs} does not split over --workers {args.workers}: "
                         f"set --envs-per-worker")
    plan = set()
    for item in args.fault_drill:
        w, sep, e = str(item).partition("@")
        if not sep or not w.isdigit() or not e.isdigit() or int(w) >= args.workers:
            raise SystemExit(f"--fault-drill {item!r}: expected W@E with W < --workers {args.workers}, E an epoch")
        plan.add((int(w), int(e)))
    spec = ray_rollout.WorkerSpec(env_config=env_config(args) if config is None else config, n_envs=per,
                                  net=net_cfg.to_dict(), reward=getattr(args, "reward", "score"),
                                  reward_scale=float(getattr(args, "reward_scale", 1.0)),
                                  gamma=float(getattr(args, "gamma", 0.99)), kind=kind, extra=extra or {})
    return ray_rollout.RolloutPool(spec, args.workers, args.seed, address=args.ray_address, start_epoch=start_epoch,
                                   max_restarts=args.worker_restarts, fault_plan=plan)


# ---------------------------------------------------------------------------------------------
# environment
# ---------------------------------------------------------------------------------------------


def bar_num(x, spec: str = ".0f") -> str:
    """A number for a tqdm postfix: `spec`-formatted, "-" when there is none (NaN: no episode
    ended in this epoch); integers in full (tqdm would print 10000 as 1e+4)."""
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return format(float(x), spec)


def resolve_dataset(dataset: str) -> str:
    p = pathlib.Path(dataset)
    if not p.is_absolute() and not p.exists() and (ROOT / p).exists():
        p = ROOT / p
    return str(p.resolve())


def adversary_spec(adversary: str, weights=()):
    """`--adversary` as the env config wants it: "none", "random", a .onnx path (made absolute), or
    a comma-separated mix of those (each episode draws one, with `--adversary-weights`)."""
    names = [a.strip() for a in str(adversary).split(",") if a.strip()] or ["none"]
    names = [str(pathlib.Path(a).resolve()) if a.endswith(".onnx") else a for a in names]
    if len(names) == 1:
        if weights:
            raise SystemExit("--adversary-weights needs a mix: --adversary none,random,...")
        return names[0], None
    w = [float(x) for x in weights] if weights else None
    if w is not None and len(w) != len(names):
        raise SystemExit(f"--adversary-weights: {len(w)} weights for {len(names)} adversaries")
    return names, w


def env_config(args, adversary: str | None = None, split: str | None = None) -> dict:
    """The gridsentry env config of a run (see tools/py/README.md). `split` (default args.split):
    "train" etc. = the env's resets sample that split's episodes of args.episode_length steps
    (src/env/split.rs through the bindings); "none" = whole chronics from row 0 (the old way)."""
    cfg = {"dataset": resolve_dataset(args.dataset), "seed": int(args.seed)}
    adv, weights = adversary_spec(args.adversary if adversary is None else adversary,
                                  getattr(args, "adversary_weights", ()) if adversary is None else ())
    cfg["adversary"] = adv
    if weights is not None:
        cfg["adversary_weights"] = weights
    if adv != "none":
        cfg["schedule"] = args.schedule
        if getattr(args, "attack_lines", ()):
            cfg["attack_lines"] = list(args.attack_lines)
    if args.max_steps > 0:
        cfg["max_steps"] = int(args.max_steps)
    if args.chronics:
        cfg["chronics"] = list(args.chronics)
    split = getattr(args, "split", "none") if split is None else split
    if split and split != "none":
        cfg["episodes"] = split
        cfg["episode_length"] = int(getattr(args, "episode_length", 864))
    return cfg


def make_vec_env(args):
    """The run's VecEnv; with rollout workers (--workers) a one-env VecEnv for the learner's
    metadata (observation spec, action table, episodes), the workers holding the envs."""
    import gridsentry

    n = 1 if getattr(args, "workers", 0) else args.num_envs
    return gridsentry.VecEnv(env_config(args), n, seed=args.seed)


def step_reward(kind: str, env_reward: np.ndarray, infos, scale: float) -> np.ndarray:
    """'score': the per-step [0, 1] score (L2RPNReward / n_line, 0 on game over: the paper's
    reward range); 'redisp': the env's RedispReward × scale."""
    if kind == "score":
        return np.array([float(i["score"]) for i in infos], np.float32)
    if kind == "redisp":
        return (np.asarray(env_reward, np.float32) * np.float32(scale)).astype(np.float32)
    raise ValueError(f"unknown reward {kind!r} (score or redisp)")


def safe_masks(masks: np.ndarray) -> np.ndarray:
    """Action masks with do-nothing (entry 0) forced legal in a row with no legal entry."""
    masks = np.array(masks, dtype=bool, copy=True)
    empty = ~masks.any(axis=1)
    masks[empty, 0] = True
    return masks


def gae(rewards, values, dones, next_value, gamma: float, lam: float):
    """rewards, values, dones [T, N] (dones[t]: the episode ended with transition t; truncations
    already bootstrapped into the reward), next_value [N] → advantages, returns [T, N]."""
    t_len = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(t_len)):
        nv = next_value if t == t_len - 1 else values[t + 1]
        nonterminal = 1.0 - dones[t]
        delta = rewards[t] + gamma * nv * nonterminal - values[t]
        last = delta + gamma * lam * nonterminal * last
        adv[t] = last
    return adv, adv + values


def explained_variance(y_pred: np.ndarray, y_true: np.ndarray) -> float:
    var = np.var(y_true)
    return float("nan") if var == 0 else float(1 - np.var(y_true - y_pred) / var)


# ---------------------------------------------------------------------------------------------
# the fixed episode split (src/env/split.rs), read from the Rust CLI
# ---------------------------------------------------------------------------------------------


def gridsentry_binary() -> str | None:
    for cand in (ROOT / "target/release/gridsentry", ROOT / "target/debug/gridsentry"):
        if cand.exists():
            return str(cand)
    return shutil.which("gridsentry")


def episode_split(dataset: str, length: int = 864):
    """All episodes of `length` steps with their split (list of dicts as `gridsentry scenarios
    --json`), from the bindings (the Rust `env::split::episodes`); [] when there is none."""
    import gridsentry

    try:
        return gridsentry.Env({"dataset": resolve_dataset(dataset), "episodes": "all",
                               "episode_length": int(length)}).episodes
    except ValueError:
        return []


def generated_data(args) -> list:
    """The card's `generated_data` entry for a dataset git does not track (a generated one under
    runs/ or /tmp): its path, the command that makes it (`args.dataset_command`) and its fingerprint
    (`tools/check_cards.py`'s); empty for a committed dataset, and outside a git work tree."""
    path = pathlib.Path(resolve_dataset(args.dataset))
    rel = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)
    try:
        in_git = subprocess.run(["git", "rev-parse", "--is-inside-work-tree"], cwd=ROOT,
                                capture_output=True).returncode == 0
    except FileNotFoundError:  # no git binary
        in_git = False
    if not in_git:  # a copy of the tree without git (a tarball): what is committed cannot be told
        return []
    tracked = subprocess.run(["git", "ls-files", "--error-unmatch", f"{rel}/grid.json"], cwd=ROOT,
                             capture_output=True).returncode == 0
    if tracked:
        return []
    if not args.dataset_command:
        raise SystemExit(f"--dataset {rel} is not committed: give --dataset-command (the command that generates it)")
    sys.path.insert(0, str(ROOT / "tools"))
    import check_cards

    return [{"path": rel, "command": args.dataset_command, "fingerprint": check_cards.fingerprint(path),
             "fingerprint_of": "sha256 of the sorted `sha256sum` lines of the files under chronics/ but "
                               "generator.json (docs/SCENARIOS.md)"}]


def data_section(venv, args) -> dict:
    """What the model was trained on, for the card."""
    dataset = resolve_dataset(args.dataset)
    length = int(getattr(args, "episode_length", 864))
    split = getattr(args, "split", "none")
    adv, weights = adversary_spec(args.adversary, getattr(args, "adversary_weights", ()))
    rel = lambda p: os.path.relpath(p, ROOT) if str(p).startswith(str(ROOT)) else str(p)  # noqa: E731
    section = {
        "dataset": pathlib.Path(dataset).name,
        "dataset_path": rel(dataset),
        "chronics": list(args.chronics) if args.chronics else "all",
        "adversary": [rel(a) for a in adv] if isinstance(adv, list) else rel(adv),
        "adversary_weights": weights if isinstance(adv, list) else None,
        "adversary_per_episode": ("each episode draws one adversary of the list (seeded), with these weights "
                                  "(equal when null)") if isinstance(adv, list) else "every episode",
        "schedule": args.schedule if adv != "none" else None,
        "reward": args.reward,
        "max_steps": args.max_steps or None,
    }
    eps = episode_split(dataset, length)
    counts = {s: sum(1 for e in eps if e["split"] == s) for s in ("train", "validation", "test")}
    section["split_rule"] = (f"src/env/split.rs (through the bindings), episodes of {length} steps cut at rows 0, "
                             f"{length}, ..., numbered globally: k mod 6 = 5 test, 4 validation, else train")
    section["split_counts"] = counts
    if split and split != "none":
        used = venv.episodes
        section["split"] = split
        section["episode"] = (f"{split}-split episodes of {length} steps (resets walk a seeded permutation of "
                              f"them; max_steps {args.max_steps or 'none'})")
        section["episodes_used"] = [{"id": e["id"], "chronic": e["chronic_name"], "start": e["start"]} for e in used]
        section["test_episodes_used"] = sum(1 for e in used if e["split"] == "test")
    else:
        section["split"] = "none"
        section["episode"] = f"whole chronics from row 0, max_steps {args.max_steps or 'none'}"
        chronics_used = list(args.chronics) if args.chronics else None
        held = [e for e in eps if e["split"] != "train"
                and (chronics_used is None or e["chronic_name"] in chronics_used)]
        section["test_episodes_used"] = (
            f"{sum(1 for e in held if e['split'] == 'test')} test episodes lie inside the chronics used"
            if held else 0)
    return section


def cli_eval(onnx_path, dataset: str, adversary: str = "none", split: str = "test", episodes: int = 30,
             seed: int = 0, length: int = 864, agent: str | None = None, timeout: float = 1200,
             guard: bool = False, config: str | None = None) -> dict:
    """`gridsentry eval --json` (the daemon's decision path on the fixed split's episodes) for a
    protagonist model (or `agent`: do-nothing, reconnect, greedy) against `adversary`, with the
    guard if `guard` and the gridsentry TOML `config` if given. Returns the CLI's JSON with the
    exact command, or {"error": ...}."""
    exe = gridsentry_binary()
    rel = lambda p: os.path.relpath(p, ROOT) if str(p).startswith(str(ROOT)) else str(p)  # noqa: E731
    agent_arg = agent or rel(pathlib.Path(onnx_path).resolve())
    adv_arg = rel(pathlib.Path(adversary).resolve()) if adversary.endswith(".onnx") else adversary
    cmd = ["gridsentry", "eval", "--agent", agent_arg, "--adversary", adv_arg, "--dataset",
           rel(resolve_dataset(dataset)), "--split", split, "--episodes", str(episodes), "--seed", str(seed),
           "--length", str(length), "--json"] + (["--guard"] if guard else []) + (["--config", config] if config else [])
    if exe is None:
        return {"command": " ".join(cmd), "error": "gridsentry binary not found (target/release/gridsentry)"}
    try:
        out = subprocess.run([exe] + cmd[1:], capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    except Exception as e:  # pragma: no cover
        return {"command": " ".join(cmd), "error": str(e)}
    if out.returncode != 0:
        return {"command": " ".join(cmd), "error": (out.stderr or out.stdout).strip()[-2000:]}
    res = json.loads(out.stdout)
    res["command"] = " ".join(cmd)
    res["n_episodes"] = len(res.get("episodes", []))
    return res


# ---------------------------------------------------------------------------------------------
# logging and checkpoints
# ---------------------------------------------------------------------------------------------


class Logger:
    """Every metric of every epoch to metrics.csv and to TensorBoard event files."""

    def __init__(self, run_dir: pathlib.Path, resume: bool = False, tensorboard: bool = True,
                 resume_step: int | None = None):
        """`resume`: keep the run's metrics.csv; with `resume_step` (the checkpoint's global_step)
        only its rows up to that step: epochs logged after the checkpoint are run again."""
        self.run_dir = pathlib.Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.run_dir / "metrics.csv"
        self.fields = None
        self.rows = []
        if resume and self.csv_path.exists():
            with self.csv_path.open() as f:
                reader = csv.DictReader(f)
                self.fields = reader.fieldnames
                self.rows = list(reader)
            if resume_step is not None:
                kept = [r for r in self.rows if float(r["global_step"]) <= resume_step]
                if len(kept) != len(self.rows):
                    self.rows = kept
                    self._rewrite()
        elif self.csv_path.exists():
            self.csv_path.unlink()
        self.writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.run_dir / "tb"))

    def _rewrite(self):
        with self.csv_path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields, restval="")
            w.writeheader()
            w.writerows(self.rows)

    def text(self, tag: str, text: str):
        if self.writer:
            self.writer.add_text(tag, text)

    def log(self, step: int, metrics: dict):
        row = {"global_step": step, **{k: (float(v) if v is not None else float("nan")) for k, v in metrics.items()}}
        if self.fields is None or any(k not in self.fields for k in row):
            self.fields = list(dict.fromkeys((self.fields or []) + list(row)))
            self.rows.append(row)
            self._rewrite()  # with the wider header
        else:
            self.rows.append(row)
            with self.csv_path.open("a", newline="") as f:
                csv.DictWriter(f, fieldnames=self.fields, restval="").writerow(row)
        if self.writer:
            for k, v in row.items():
                if k != "global_step" and np.isfinite(v):
                    self.writer.add_scalar(k, v, step)
            self.writer.flush()

    def close(self):
        if self.writer:
            self.writer.close()


def save_checkpoint(path, *, policy, optimizer, epoch, global_step, wall_time_s, args, net_cfg):
    path = pathlib.Path(path)
    tmp = path.with_suffix(".tmp")
    torch.save(
        {
            "policy": policy.state_dict(),
            "optimizer": optimizer.state_dict(),
            "epoch": epoch,
            "global_step": global_step,
            "wall_time_s": wall_time_s,
            "args": dataclasses.asdict(args),
            "net": net_cfg.to_dict(),
            "torch_rng": torch.get_rng_state(),
            "numpy_rng": np.random.get_state(),
        },
        tmp,
    )
    os.replace(tmp, path)


def load_checkpoint(path):
    return torch.load(path, map_location="cpu", weights_only=False)


def resumed_net(args):
    """With `--resume`, the network the checkpoint was trained with (a run started `--init-from`
    a model has that model's sizes, not the flags'); None without."""
    import gtrxl

    if not args.resume:
        return None
    return gtrxl.NetConfig.from_dict(load_checkpoint(args.resume)["net"])


def restore_checkpoint(path, *, policy, optimizer, net_cfg=None):
    """`--resume`: the weights, optimizer and RNG state of a `save_checkpoint` file put back into
    `policy` / `optimizer` / torch / numpy; returns its (epoch, global_step, wall_time_s). With
    `net_cfg`, the checkpoint's network must be that one."""
    ck = load_checkpoint(path)
    if net_cfg is not None and json.dumps(ck["net"], sort_keys=True) != json.dumps(net_cfg.to_dict(), sort_keys=True):
        raise SystemExit(f"--resume {path}: network {ck['net']} differs from this run's {net_cfg.to_dict()}")
    policy.load_state_dict(ck["policy"])
    optimizer.load_state_dict(ck["optimizer"])
    torch.set_rng_state(ck["torch_rng"])
    np.random.set_state(ck["numpy_rng"])
    return ck["epoch"], ck["global_step"], ck["wall_time_s"]


def init_policy(path, cls, venv):
    """A `cls` policy (gtrxl.FeedForwardPolicy / GTrXLPolicy) with the weights of `path`: a
    checkpoint.pt of these scripts, or an exported .onnx with its card beside it (the card gives
    the network sizes). Its observation spec and action table must be the env's."""
    import gtrxl

    path = pathlib.Path(path)
    if path.suffix == ".onnx":
        card_path = path.with_suffix(".json")
        if not card_path.exists():
            raise SystemExit(f"--init-from {path}: no model card {card_path} (it gives the network sizes)")
        card = json.loads(card_path.read_text())
        want = "gtrxl" if cls is gtrxl.GTrXLPolicy else "feedforward"
        if card["architecture"]["type"] != want:
            raise SystemExit(f"--init-from {path}: a {card['architecture']['type']} model, this script trains {want}")
        if card["obs_spec_hash"] != venv.obs_spec_hash or card["action_table_hash"] != venv.action_table_hash:
            raise SystemExit(f"--init-from {path}: built for another observation spec / action table")
        policy = cls(gtrxl.NetConfig.from_dict(card["architecture"]["net"]))
        gtrxl.load_onnx_weights(policy, path)
    else:
        ck = load_checkpoint(path)
        net = gtrxl.NetConfig.from_dict(ck["net"])
        policy = cls(net)
        policy.load_state_dict(ck["policy"])
    if policy.cfg.obs_size != venv.obs_size or policy.cfg.n_actions != venv.n_actions:
        raise SystemExit(f"--init-from {path}: sizes {policy.cfg.obs_size}/{policy.cfg.n_actions} differ from the "
                         f"env's {venv.obs_size}/{venv.n_actions}")
    return policy


class Clock:
    def __init__(self, already: float = 0.0):
        self.t0 = time.time() - already

    def elapsed(self) -> float:
        return time.time() - self.t0


# ---------------------------------------------------------------------------------------------
# evaluation of an exported model through the env
# ---------------------------------------------------------------------------------------------


def evaluate_onnx(onnx_path, env_cfg: dict, chronics, seed: int = 1000) -> dict:
    """Runs the ONNX policy (argmax over legal actions; the ring of the ONNX contract for history
    models) on one episode per chronic; returns per-episode and summary figures.
    onnx_path None: the do-nothing baseline (table entry 0 at every step), same episodes."""
    import gridsentry
    import onnxruntime as ort

    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"]) if onnx_path else None
    names = [i.name for i in sess.get_inputs()] if sess else []
    history = "memory" in names
    if history:
        shape = next(i.shape for i in sess.get_inputs() if i.name == "memory")
        memory = np.zeros((1, shape[1], shape[2], shape[3]), np.float32)
    env = gridsentry.Env(env_cfg)
    episodes = []
    for k, chronic in enumerate(chronics):
        if isinstance(chronic, dict):  # a split episode of the config's `episodes`
            obs = env.reset(episode=int(chronic["episode"]), seed=seed + k)
        else:
            obs = env.reset(chronic=chronic, seed=seed + k)
        mlen = 0
        total_reward = total_score = 0.0
        while True:
            feeds = {"obs": obs[None, :].astype(np.float32)}
            if sess is None:
                logits = np.zeros((1, env.n_actions), np.float32)
                logits[0, 0] = 1.0
            elif history:
                feeds["memory"] = memory
                feeds["memory_len"] = np.array([mlen], np.int64)
                logits, mem_out = sess.run(["logits", "memory_out"], feeds)
                memory = np.roll(memory, -1, axis=2)
                memory[:, :, -1, :] = mem_out
                mlen = min(mlen + 1, memory.shape[2])
            else:
                (logits,) = sess.run(["logits"], feeds)
            mask = env.action_mask()
            if not mask.any():
                mask[0] = True
            action = int(np.argmax(np.where(mask, logits[0], -np.inf)))
            obs, reward, done, info = env.step(action)
            total_reward += reward
            total_score += info["score"]
            if done:
                episodes.append({
                    "episode_id": info.get("episode_id"),
                    "chronic": info.get("chronic", str(chronic)),
                    "episode_steps": int(info["episode_steps"]),
                    "episode_length": int(info["episode_length"]),
                    "max_step": int(env.max_step),
                    "final_reward": float(info["final_reward"]),
                    "final_score": float(info["final_score"]),
                    "game_over": bool(info["game_over"]),
                })
                break
    steps = np.array([e["episode_steps"] for e in episodes], float)
    rewards = np.array([e["final_reward"] for e in episodes], float)
    scores = np.array([e["final_score"] for e in episodes], float)
    return {
        "episodes": episodes,
        "n_episodes": len(episodes),
        "steps_mean": float(steps.mean()),
        "steps_std": float(steps.std()),
        "reward_mean": float(rewards.mean()),
        "reward_std": float(rewards.std()),
        "score_mean": float(scores.mean()),
        "score_std": float(scores.std()),
        "policy": "argmax over legal actions (env.action_mask)" if sess else "do-nothing",
    }


# ---------------------------------------------------------------------------------------------
# the end of a protagonist run: export, evaluation, card
# ---------------------------------------------------------------------------------------------


def episode_metrics(finished: list) -> dict:
    """Means over the episodes that ended during the epoch (NaN when none did)."""
    if not finished:
        nan = float("nan")
        return {"charts/episodes": 0, "charts/episodic_return": nan, "charts/episodic_score": nan,
                "charts/episode_steps": nan, "charts/episode_length": nan, "charts/game_over_fraction": nan}
    return {
        "charts/episodes": len(finished),
        "charts/episodic_return": float(np.mean([i["final_reward"] for i in finished])),
        "charts/episodic_score": float(np.mean([i["final_score"] for i in finished])),
        "charts/episode_steps": float(np.mean([i["episode_steps"] for i in finished])),
        "charts/episode_length": float(np.mean([i["episode_length"] for i in finished])),
        "charts/game_over_fraction": float(np.mean([bool(i["game_over"]) for i in finished])),
    }


def cli_evaluation(onnx_path, args) -> dict:
    """`gridsentry eval` of the exported model (and of do-nothing, the baseline) on the
    `eval_split` episodes against each `eval_adversaries` entry: measured figures + commands."""
    ev = {"protocol": (f"Rust CLI `gridsentry eval --json` (the daemon's decision path: argmax over legal actions, "
                       f"no guard) on the first {args.eval_episodes} episodes of the {args.eval_split!r} split of "
                       f"{args.dataset} ({args.episode_length} steps each; all of them if it has fewer: "
                       f"n_episodes gives the number run), seed {args.eval_seed}; survival = steps survived, "
                       f"reward = sum of the per-step [0, 1] score")}
    for adv in args.eval_adversaries:
        name = pathlib.Path(adv).stem
        for who, agent in (("model", None), ("do_nothing_baseline", "do-nothing")):
            r = cli_eval(onnx_path, args.dataset, adversary=adv, split=args.eval_split,
                                episodes=args.eval_episodes, seed=args.eval_seed, length=args.episode_length,
                                agent=agent)
            key = f"{args.eval_split}_adversary_{name}" + ("" if agent is None else f"_{who}")
            ev[key] = summarize_cli(r)
    return ev


def summarize_cli(r: dict) -> dict:
    """The figures of a `gridsentry eval --json` result for a card."""
    if "error" in r:
        return {"command": r["command"], "error": r["error"]}
    return {
        "command": r["command"],
        "attack_lines": r.get("attack_lines"),
        "n_episodes": r["n_episodes"],
        "steps_mean": r["steps_mean"], "steps_std": r["steps_std"],
        "reward_mean": r["reward_mean"], "reward_std": r["reward_std"],
        "episodes": [{k: e.get(k) for k in ("id", "chronic", "start", "seed", "steps", "reward", "attacks",
                                            "actions_applied", "game_over")} for e in r["episodes"]],
    }


def venv_chronics(venv) -> list:
    """The chronic folders a VecEnv cycles through (its config's list, else the dataset's)."""
    chronics = venv.config.get("chronics")
    if chronics:
        return [str(c) for c in chronics]
    ds = pathlib.Path(venv.config["dataset"]) / "chronics"
    return sorted(p.name for p in ds.iterdir() if p.is_dir())


def finish(args, venv, policy, algo: str, epochs: int, steps: int, wall: float, notes: str | None = None,
           generated: list | None = None) -> dict:
    """Export to ONNX, evaluate if asked, write the card (with `generated`, `generated_data`'s
    entry for the dataset, when there is one). Returns the card's paths and figures."""
    grid = pathlib.Path(resolve_dataset(args.dataset)).name
    if any(a.strip().endswith(".onnx") for a in str(args.adversary).split(",")):
        algo = f"adv_{algo}"  # adversarial training with a learned adversary
    model_id = args.model_id or f"{algo}-{grid}-{gtrxl.weights_digest(policy)}"
    meta = gtrxl.model_metadata(policy, obs_spec_hash=venv.obs_spec_hash, action_table_hash=venv.action_table_hash,
                                kind="protagonist", grid=grid, model_id=model_id)
    out = pathlib.Path(args.out) if args.out else pathlib.Path(args.run_dir) / "model.onnx"
    gtrxl.export_onnx(policy, out, meta)
    if isinstance(policy, gtrxl.GTrXLPolicy):
        gtrxl.write_sidecar(out)  # the daemon's fast path on safe grids (X.memory.onnx beside X.onnx)
    card_args = dict(metadata=meta, policy=policy, data=data_section(venv, args),
                     settings=dataclasses.asdict(args), steps=steps, epochs=epochs, wall_time_s=wall,
                     notes=notes or args.notes or None, generated_data=generated)
    # the card first (the Rust loader checks the card beside a model), the evaluation after
    gtrxl.write_card(out, evaluation={}, **card_args)
    evaluation = {}
    if args.eval_split:
        evaluation.update(cli_evaluation(out, args))
    if args.eval_chronics:
        trained_on = set(map(str, args.chronics)) if args.chronics else set(venv_chronics(venv))
        in_sample = all(str(c) in trained_on for c in args.eval_chronics)
        py_eval = {
            "episodes_are": ("whole chronics (from row 0) the training episodes were cut from" if in_sample
                             else "chronics not used in training"),
            "protocol": ("one episode per chronic, to the end of the chronic or game over; ONNX model through "
                         "onnxruntime, argmax over legal actions; adversary seed fixed per episode"),
        }
        for adv in args.eval_adversaries:
            cfg = env_config(args, adversary=adv, split="none")
            cfg.pop("chronics", None)
            cfg.pop("max_steps", None)
            cfg["seed"] = 12345
            name = pathlib.Path(adv).stem
            py_eval[f"adversary_{name}"] = evaluate_onnx(out, cfg, list(args.eval_chronics))
            py_eval[f"adversary_{name}_do_nothing_baseline"] = evaluate_onnx(None, cfg, list(args.eval_chronics))
        evaluation["python_env_whole_chronics"] = py_eval
    card = gtrxl.write_card(out, evaluation=evaluation, **card_args)
    return {"onnx": str(out), "card": str(card), "model_id": model_id, "evaluation": evaluation}


# ---------------------------------------------------------------------------------------------
# int8 quantization of an export (quantize.py, make_parity_fixture.py)
# ---------------------------------------------------------------------------------------------


def gridsentry_metadata(path) -> dict:
    import onnx

    return {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props
            if p.key.startswith("gridsentry.")}


def matmuls_of(model, prefixes) -> list[str]:
    """Names of the MatMul nodes whose weight initializer belongs to a module of `prefixes`
    (initializers are named after their state_dict keys: `embed.weight.T`, `a.weight+b.weight.T`)."""
    inits = {i.name for i in model.graph.initializer}
    out = []
    for n in model.graph.node:
        if n.op_type == "MatMul" and len(n.input) == 2 and n.input[1] in inits:
            keys = n.input[1].removesuffix(".T").split("+")
            if any(k.startswith(p + ".") for k in keys for p in prefixes):
                out.append(n.name)
    return out


def quantize_file(src, dst, per_channel: bool, reduce_range: bool, float32_layers: str = "") -> dict:
    """`quantize_dynamic` of src into dst (QInt8 weights), the MatMuls of the modules in
    `float32_layers` ("+"-separated state_dict prefixes) left float32; the source's
    metadata_props are kept (checked) and `gridsentry.quantization` added. Returns the settings
    as recorded."""
    import logging

    import onnx
    import onnxruntime as ort
    from onnxruntime.quantization import QuantType, quantize_dynamic

    model = onnx.load(str(src))
    for i, n in enumerate(model.graph.node):  # nodes_to_exclude works by node name
        n.name = n.name or f"{n.op_type}_{i}"
    prefixes = [p for p in float32_layers.split("+") if p and p != "none"]
    exclude = matmuls_of(model, prefixes)
    if prefixes and not exclude:
        raise SystemExit(f"{src}: no MatMul belongs to {float32_layers!r}")

    settings = {
        "function": "onnxruntime.quantization.quantize_dynamic",
        "weight_type": "QInt8",
        "activation_type": "QUInt8, quantized per call, one scale and zero point per tensor (dynamic)",
        "per_channel": bool(per_channel),
        "reduce_range": bool(reduce_range),
        "op_types": "onnxruntime's defaults for dynamic mode; MatMulConstBOnly (only MatMuls with a constant weight)",
        "float32_layers": prefixes,
        "float32_matmuls": len(exclude),
    }
    log = logging.getLogger()
    level = log.level
    log.setLevel(logging.ERROR)  # its advice to run shape-inference pre-processing: shapes are static here
    try:
        quantize_dynamic(model, str(dst), weight_type=QuantType.QInt8, per_channel=per_channel,
                         reduce_range=reduce_range, nodes_to_exclude=exclude)
    finally:
        log.setLevel(level)
    model = onnx.load(str(dst))
    props = {p.key: p.value for p in model.metadata_props}
    want = {p.key: p.value for p in onnx.load(str(src), load_external_data=False).metadata_props}
    for k, v in want.items():
        props.setdefault(k, v)  # (quantize_dynamic keeps them; this only guards against a change)
    props["gridsentry.quantization"] = (f"dynamic int8 (onnxruntime {ort.__version__} quantize_dynamic, QInt8 weights, "
                                        f"per_channel={per_channel}, reduce_range={reduce_range}"
                                        + (f", float32: {'+'.join(prefixes)}" if prefixes else "") + ")")
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, props)
    onnx.save(model, str(dst))
    got = gridsentry_metadata(dst)
    lost = {k: v for k, v in want.items() if k.startswith("gridsentry.") and got.get(k) != v}
    if lost:
        raise SystemExit(f"{dst}: metadata changed by quantization: {lost}")
    return settings
