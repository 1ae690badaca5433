"""The policy networks of gridsentry's protagonist / adversary, their ONNX export and model cards,
the rollout chunks GTrXL training runs on, and the memory sidecar of a GTrXL export.

This file is the one definition of the networks used by every training script (`ppo.py`,
`ppo_gtrxl.py`) and of the ONNX graph the Rust daemon runs (DESIGN.md §4).

Feed-forward net (PPO):
    obs → Linear 400 + ReLU → shared Linear 200 + ReLU → actor [200, 200] (ReLU) → A logits
                                                        → critic [200, 200] (ReLU) → 1

GTrXL net (TPPO, Parisotto et al. 2019, one block):
    h_t = ReLU(Linear_400(obs_t))
    x_t = LN1(h_t);  q_t = x_t Wq,  k_t = x_t Wk,  v_t = x_t Wv          (d_head each, no bias)
    attention of q_t over [valid memory slots, itself], score_j = q_t·k_j / sqrt(d_head) − slope·age_j
        age = 0 for the current step, 1 for the newest memory slot, 2 for the one before, …
        slope = exp(θ) > 0, θ a learned scalar initialised to ln(1/256) (`alibi_learned=False`
        keeps it fixed at `alibi_slope`)
    ȳ = Wo·attention + bo;   y = g1(h_t, ReLU(ȳ))                      (GRU-type gate)
    ē = MLP(LN2(y)) (400 → d_ff ReLU → 400);   e = g2(y, ReLU(ē))        (GRU-type gate)
    e (400) → shared 200 → actor [200, 200] / critic [200, 200], as the feed-forward net.
    GRU gate g(x, y) (x the residual stream, y the sublayer output):
        r = σ(Wr y + Ur x),  z = σ(Wz y + Uz x − b_g),  ĥ = tanh(Wg y + Ug (r ⊙ x)),
        g = (1 − z) ⊙ x + z ⊙ ĥ,   b_g a learned vector initialised to `gate_bias` = 2.0,
    so that the block starts close to the identity (the policy first learns as a Markov policy).

Memory: the ring keeps, per past step j, the attention KEY and VALUE of that step, k_j ‖ v_j
(D = 2·d_head values). LayerNorm acts per token and the memory is stop-gradient, so this is the
same as caching the hidden states h_j, but it costs O(M·d) per step instead of O(M·d²).

ONNX contract (history model, L = 1 layer, M slots, D = 2·d_head):
    inputs  obs f32[B, OBS], memory f32[B, 1, M, D] (chronological, newest LAST; slot i has
            age M − i), memory_len i64[B] (the LAST memory_len slots are valid; the others are
            masked out of the softmax, so any finite content gives the same outputs)
    outputs logits f32[B, A], value f32[B], memory_out f32[B, 1, D] (k_t ‖ v_t of this step:
            append it to the ring after the call)
Feed-forward models: input `obs`, outputs `logits`, `value`. Illegal actions are masked by the
caller, outside the graph.

Training uses `GTrXLPolicy.forward_sequence`: keys and values of a whole token sequence are
recomputed with the current weights, a causal window of M steps and an episode mask (no attention
across a reset); `GTrXLPolicy.step` runs one step from a ring exactly like the ONNX graph. The two
agree to float rounding (tools/tests/test_gtrxl.py).
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import math
import pathlib
import platform
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

NEG = -1.0e9  # score of a masked slot: exp(NEG − max) is exactly 0 in float32
MASKED_LOGIT = -1.0e8  # logit of an illegal action (finite, so entropies stay finite)


# ---------------------------------------------------------------------------------------------
# settings
# ---------------------------------------------------------------------------------------------


@dataclass
class NetConfig:
    """Sizes of the networks (defaults: the paper's)."""

    obs_size: int
    n_actions: int
    embed: int = 400
    """width of the observation embedding (and of the GTrXL residual stream)"""
    shared: int = 200
    actor: tuple = (200, 200)
    critic: tuple = (200, 200)
    # GTrXL only
    d_head: int = 128
    """width of the single attention head; memory_dim D = 2·d_head"""
    d_ff: int = 400
    """hidden width of the block's position-wise MLP"""
    memory_slots: int = 864
    """M: memory window in steps (the paper's 864 = one 3-day episode)"""
    gate_bias: float = 2.0
    """initial b_g of the GRU gates (Parisotto et al. 2019)"""
    alibi_slope: float = 1.0 / 256.0
    """initial (or fixed) recency slope of the ALiBi bias, per step of age"""
    alibi_learned: bool = True

    @property
    def memory_dim(self) -> int:
        return 2 * self.d_head

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["actor"], d["critic"] = list(self.actor), list(self.critic)
        return d

    @staticmethod
    def from_dict(d: dict) -> "NetConfig":
        d = dict(d)
        d["actor"], d["critic"] = tuple(d["actor"]), tuple(d["critic"])
        return NetConfig(**d)


def layer_init(layer: nn.Linear, std: float = math.sqrt(2), bias: float = 0.0) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


# ---------------------------------------------------------------------------------------------
# networks
# ---------------------------------------------------------------------------------------------


class ActorCriticHead(nn.Module):
    """shared Linear + ReLU, then actor MLP → logits and critic MLP → value."""

    def __init__(self, d_in: int, cfg: NetConfig):
        super().__init__()
        self.shared = layer_init(nn.Linear(d_in, cfg.shared))
        self.actor = nn.ModuleList()
        d = cfg.shared
        for w in cfg.actor:
            self.actor.append(layer_init(nn.Linear(d, w)))
            d = w
        self.actor_out = layer_init(nn.Linear(d, cfg.n_actions), std=0.01)
        self.critic = nn.ModuleList()
        d = cfg.shared
        for w in cfg.critic:
            self.critic.append(layer_init(nn.Linear(d, w)))
            d = w
        self.critic_out = layer_init(nn.Linear(d, 1), std=1.0)

    def forward(self, x: torch.Tensor):
        s = torch.relu(self.shared(x))
        a = s
        for lin in self.actor:
            a = torch.relu(lin(a))
        c = s
        for lin in self.critic:
            c = torch.relu(lin(c))
        return self.actor_out(a), self.critic_out(c).squeeze(-1)


class FeedForwardPolicy(nn.Module):
    kind_of_net = "feedforward"

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        self.embed = layer_init(nn.Linear(cfg.obs_size, cfg.embed))
        self.head = ActorCriticHead(cfg.embed, cfg)

    def forward(self, obs: torch.Tensor):
        return self.head(torch.relu(self.embed(obs)))

    def architecture(self) -> dict:
        c = self.cfg
        return {
            "type": "feedforward",
            "layers": f"obs {c.obs_size} -> {c.embed} ReLU -> shared {c.shared} ReLU -> actor "
            f"{list(c.actor)} ReLU -> {c.n_actions} logits / critic {list(c.critic)} ReLU -> 1",
            "parameters": sum(p.numel() for p in self.parameters()),
            "net": {k: v for k, v in c.to_dict().items() if k in FF_FIELDS},
        }


FF_FIELDS = ("obs_size", "n_actions", "embed", "shared", "actor", "critic")


class GRUGate(nn.Module):
    """g(x, y) of Parisotto et al. 2019 (x: residual stream, y: sublayer output)."""

    def __init__(self, d: int, gate_bias: float):
        super().__init__()
        self.wr = nn.Linear(d, d, bias=False)
        self.ur = nn.Linear(d, d, bias=False)
        self.wz = nn.Linear(d, d, bias=False)
        self.uz = nn.Linear(d, d, bias=False)
        self.wg = nn.Linear(d, d, bias=False)
        self.ug = nn.Linear(d, d, bias=False)
        self.bg = nn.Parameter(torch.full((d,), float(gate_bias)))

    def forward(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        r = torch.sigmoid(self.wr(y) + self.ur(x))
        z = torch.sigmoid(self.wz(y) + self.uz(x) - self.bg)
        h = torch.tanh(self.wg(y) + self.ug(r * x))
        return (1.0 - z) * x + z * h


class GTrXLPolicy(nn.Module):
    kind_of_net = "gtrxl"

    def __init__(self, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        e, d = cfg.embed, cfg.d_head
        self.embed = layer_init(nn.Linear(cfg.obs_size, e))
        self.ln1 = nn.LayerNorm(e)
        self.wq = nn.Linear(e, d, bias=False)
        self.wk = nn.Linear(e, d, bias=False)
        self.wv = nn.Linear(e, d, bias=False)
        self.wo = nn.Linear(d, e)
        self.gate1 = GRUGate(e, cfg.gate_bias)
        self.ln2 = nn.LayerNorm(e)
        self.ff1 = nn.Linear(e, cfg.d_ff)
        self.ff2 = nn.Linear(cfg.d_ff, e)
        self.gate2 = GRUGate(e, cfg.gate_bias)
        log_slope = torch.tensor(math.log(cfg.alibi_slope), dtype=torch.float32)
        if cfg.alibi_learned:
            self.log_slope = nn.Parameter(log_slope)
        else:
            self.register_buffer("log_slope", log_slope)
        self.head = ActorCriticHead(e, cfg)

    # -- pieces shared by both forwards ------------------------------------------------------

    @property
    def scale(self) -> float:
        return 1.0 / math.sqrt(self.cfg.d_head)

    def slope(self) -> torch.Tensor:
        return torch.exp(self.log_slope)

    def keys_values(self, obs: torch.Tensor):
        """h, q, k, v of tokens obs[..., OBS]."""
        h = torch.relu(self.embed(obs))
        x = self.ln1(h)
        return h, self.wq(x), self.wk(x), self.wv(x)

    def after_attention(self, h: torch.Tensor, att: torch.Tensor):
        y = self.gate1(h, torch.relu(self.wo(att)))
        e = self.gate2(y, torch.relu(self.ff2(torch.relu(self.ff1(self.ln2(y))))))
        return self.head(e)

    # -- inference: one step from a ring (the ONNX graph) ------------------------------------

    def step(self, obs: torch.Tensor, memory: torch.Tensor, memory_len: torch.Tensor):
        """obs [B, OBS], memory [B, 1, M, D] (newest last), memory_len [B] int →
        logits [B, A], value [B], memory_out [B, 1, D]."""
        d, m = self.cfg.d_head, memory.shape[2]
        h, q, k, v = self.keys_values(obs)
        idx = torch.arange(m, device=obs.device)
        valid = idx[None, :] >= (m - memory_len.long())[:, None]  # [B, M]
        mem = memory[:, 0]  # invalid slots: masked in the scores below (content must be finite)
        mk, mv = mem[..., :d], mem[..., d:]
        age = (m - idx).to(obs.dtype)  # slot i has age M − i
        s_mem = torch.matmul(mk, q[:, :, None])[..., 0] * self.scale - self.slope() * age
        s_mem = torch.where(valid, s_mem, torch.full((), NEG, dtype=obs.dtype))
        s_self = (q * k).sum(-1, keepdim=True) * self.scale
        w = torch.softmax(torch.cat([s_mem, s_self], dim=1), dim=1)
        att = torch.matmul(w[:, None, :m], mv)[:, 0] + w[:, m:] * v
        logits, value = self.after_attention(h, att)
        return logits, value, torch.cat([k, v], dim=-1)[:, None, :]

    def memory_of(self, obs: torch.Tensor) -> torch.Tensor:
        """k ‖ v of tokens obs[..., OBS] (what `step` appends to the ring for them)."""
        _, _, k, v = self.keys_values(obs)
        return torch.cat([k, v], dim=-1)

    # -- training: a sequence with the memory recomputed -------------------------------------

    def forward_sequence(self, obs: torch.Tensor, episode: torch.Tensor, n_query: int | None = None):
        """obs [B, T, OBS], episode [B, T] int (episode id of each token; < 0 = padding).

        Token t attends to itself and to the tokens j of the same episode with 1 ≤ t − j ≤ M;
        keys and values of the tokens other than the query itself are stop-gradient (the ring of
        the step-by-step forward). Returns logits [B, Q, A] and value [B, Q] for the last Q =
        n_query tokens (default: all)."""
        b, t_len, _ = obs.shape
        qn = t_len if n_query is None else n_query
        m = self.cfg.memory_slots
        h_all, _, k_all, v_all = self.keys_values(obs)
        h = h_all[:, t_len - qn :]
        x = self.ln1(h)
        q = self.wq(x)
        k_self, v_self = k_all[:, t_len - qn :], v_all[:, t_len - qn :]
        t_idx = torch.arange(t_len - qn, t_len, device=obs.device)
        j_idx = torch.arange(t_len, device=obs.device)
        age = t_idx[:, None] - j_idx[None, :]  # [Q, T]
        ep_q = episode[:, t_len - qn :]
        same = (episode[:, None, :] == ep_q[:, :, None]) & (ep_q[:, :, None] >= 0)  # [B, Q, T]
        valid = same & (age >= 1)[None] & (age <= m)[None]
        is_self = (age == 0)[None]
        s = torch.matmul(q, k_all.detach().transpose(1, 2)) * self.scale  # [B, Q, T]
        s = s - self.slope() * age.to(obs.dtype)[None]
        s = torch.where(valid, s, torch.full((), NEG, dtype=obs.dtype))
        s_self = (q * k_self).sum(-1) * self.scale  # [B, Q], with the gradient through k_t
        s = torch.where(is_self, s_self[:, :, None], s)
        w = torch.softmax(s, dim=-1)
        w_self = (w * is_self).sum(-1, keepdim=True)
        att = torch.matmul(w.masked_fill(is_self, 0.0), v_all.detach()) + w_self * v_self
        return self.after_attention(h, att)

    def architecture(self) -> dict:
        c = self.cfg
        return {
            "type": "gtrxl",
            "layers": f"obs {c.obs_size} -> {c.embed} ReLU -> 1 GTrXL block (pre-LN, single-head "
            f"attention d_head {c.d_head} over M={c.memory_slots} memory slots of k||v, ALiBi recency "
            f"bias, GRU gates b_g={c.gate_bias}, MLP {c.embed}-{c.d_ff}-{c.embed}) -> {c.embed} -> shared "
            f"{c.shared} ReLU -> actor {list(c.actor)} ReLU -> {c.n_actions} logits / critic "
            f"{list(c.critic)} ReLU -> 1",
            "memory": {
                "layers": 1,
                "slots": c.memory_slots,
                "dim": c.memory_dim,
                "entry": "k_t || v_t (LN1(h_t) Wk, LN1(h_t) Wv), chronological, newest last",
            },
            "alibi": {
                "slope": float(self.slope().detach()),
                "learned": c.alibi_learned,
                "rule": "score_j -= slope * age_j; age 0 = current step, 1 = newest slot",
            },
            "parameters": sum(p.numel() for p in self.parameters()),
            "net": c.to_dict(),
        }


def make_policy(kind_of_net: str, cfg: NetConfig) -> nn.Module:
    if kind_of_net == "feedforward":
        return FeedForwardPolicy(cfg)
    if kind_of_net == "gtrxl":
        return GTrXLPolicy(cfg)
    raise ValueError(f"unknown network {kind_of_net!r}")


# ---------------------------------------------------------------------------------------------
# masked actions and the ring used during rollouts
# ---------------------------------------------------------------------------------------------


def masked_logits(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Logits with illegal actions (mask False) set to MASKED_LOGIT."""
    return torch.where(mask, logits, torch.full((), MASKED_LOGIT, dtype=logits.dtype))


class Ring:
    """The caller's side of the ONNX memory contract, for B envs at once (torch tensors)."""

    def __init__(self, batch: int, slots: int, dim: int):
        self.memory = torch.zeros(batch, 1, slots, dim)
        self.length = torch.zeros(batch, dtype=torch.long)

    def append(self, memory_out: torch.Tensor):
        """memory_out [B, 1, D]: shift every ring one slot to the left, newest last."""
        self.memory = torch.cat([self.memory[:, :, 1:], memory_out[:, :, None, :]], dim=2)
        self.length = torch.clamp(self.length + 1, max=self.memory.shape[2])

    def clear(self, which):
        self.length[torch.as_tensor(which, dtype=torch.bool)] = 0


# ---------------------------------------------------------------------------------------------
# ONNX export (hand-built graph: explicit ops, opset 18, no exporter version quirks)
# ---------------------------------------------------------------------------------------------

OPSET = 18


class _Graph:
    """Initializers holding parameters are named after them: `<state_dict key>` (vectors),
    `<key>.T` (Linear weights, stored transposed) or `<key1>+<key2>+….T` (bias-free Linear weights
    that multiply the same input, fused into one MatMul: the column-concatenation of their
    transposes, in that order), so `load_onnx_weights` can read them back."""

    def __init__(self, policy: nn.Module):
        from onnx import helper, numpy_helper

        self.h, self.nh = helper, numpy_helper
        self.nodes, self.inits, self.n = [], [], 0
        self.param_names = {id(p): k for k, p in policy.named_parameters()}
        self.param_names.update({id(b): k for k, b in policy.named_buffers()})
        self.done = {}

    def name(self, base: str) -> str:
        self.n += 1
        return f"{base}_{self.n}"

    def const(self, value, base="c", dtype=np.float32) -> str:
        name = self.name(base)
        self.inits.append(self.nh.from_array(np.asarray(value, dtype=dtype), name))
        return name

    def param(self, t: torch.Tensor, transpose: bool = False) -> str:
        key = self.param_names[id(t)] + (".T" if transpose else "")
        if key not in self.done:
            arr = t.detach().numpy()
            self.inits.append(self.nh.from_array(np.ascontiguousarray(arr.T if transpose else arr, np.float32), key))
            self.done[key] = key
        return key

    def fused_param(self, lins) -> str:
        """`<key1>+<key2>+….T`: [in, Σ out] = [W1ᵀ | W2ᵀ | …] of bias-free Linears."""
        key = "+".join(self.param_names[id(lin.weight)] for lin in lins) + ".T"
        if key not in self.done:
            arr = np.concatenate([lin.weight.detach().numpy().T for lin in lins], axis=1)
            self.inits.append(self.nh.from_array(np.ascontiguousarray(arr, np.float32), key))
            self.done[key] = key
        return key

    def cols(self, x: str, start: int, end: int) -> str:
        """x[:, start:end] of a [B, N] tensor."""
        return self.op("Slice", [x, self.const([start], "s", np.int64), self.const([end], "e", np.int64),
                                 self.const([1], "ax", np.int64)])

    def split(self, x: str, sizes) -> list[str]:
        """x [B, Σ sizes] cut into [B, size] pieces along axis 1 (one Split node)."""
        outs = [self.name("split") for _ in sizes]
        self.nodes.append(self.h.make_node("Split", [x, self.const(list(sizes), "sizes", np.int64)], outs, axis=1))
        return outs

    def fused_matmul(self, x: str, lins) -> str:
        """x [W1ᵀ | W2ᵀ | …] of bias-free Linears: their outputs side by side, in one MatMul."""
        assert all(lin.bias is None for lin in lins)
        return self.op("MatMul", [x, self.fused_param(lins)])

    def op(self, op_type: str, inputs, out: str | None = None, **attrs) -> str:
        out = out or self.name(op_type.lower())
        self.nodes.append(self.h.make_node(op_type, list(inputs), [out], **attrs))
        return out

    def linear(self, x: str, lin: nn.Linear, out: str | None = None) -> str:
        y = self.op("MatMul", [x, self.param(lin.weight, transpose=True)], None if lin.bias is not None else out)
        if lin.bias is not None:
            y = self.op("Add", [y, self.param(lin.bias)], out)
        return y

    def layernorm(self, x: str, ln: nn.LayerNorm) -> str:
        return self.op(
            "LayerNormalization",
            [x, self.param(ln.weight), self.param(ln.bias)],
            axis=-1,
            epsilon=float(ln.eps),
        )

    def gate(self, x: str, y: str, g: GRUGate) -> str:
        # Three MatMuls instead of six: y [Wr|Wz|Wg] and x [Ur|Uz] (Ug multiplies r ⊙ x, which
        # needs r first). r and z are one Add, one Sub (of 0 ‖ b_g, folded by ORT at load) and
        # one Sigmoid over 2·d columns.
        d = g.wr.out_features
        y_rz, y_g = self.split(self.fused_matmul(y, [g.wr, g.wz, g.wg]), [2 * d, d])
        rz = self.op("Add", [y_rz, self.fused_matmul(x, [g.ur, g.uz])])
        zero_bg = self.op("Concat", [self.const(np.zeros(d), "zeros"), self.param(g.bg)], axis=0)
        r, z = self.split(self.op("Sigmoid", [self.op("Sub", [rz, zero_bg])]), [d, d])
        hh = self.op("Tanh", [self.op("Add", [y_g, self.linear(self.op("Mul", [r, x]), g.ug)])])
        one_minus_z = self.op("Sub", [self.const(1.0, "one"), z])
        return self.op("Add", [self.op("Mul", [one_minus_z, x]), self.op("Mul", [z, hh])])

    def head(self, x: str, head: ActorCriticHead):
        s = self.op("Relu", [self.linear(x, head.shared)])
        a = s
        for lin in head.actor:
            a = self.op("Relu", [self.linear(a, lin)])
        self.linear(a, head.actor_out, "logits")
        c = s
        for lin in head.critic:
            c = self.op("Relu", [self.linear(c, lin)])
        v = self.linear(c, head.critic_out)
        self.op("Squeeze", [v, self.const([1], "ax", np.int64)], "value")


def to_onnx(policy: nn.Module, metadata: dict):
    """The onnx.ModelProto of `policy` (FeedForwardPolicy or GTrXLPolicy) with metadata props."""
    import onnx
    from onnx import TensorProto as T

    policy = policy.eval()
    cfg: NetConfig = policy.cfg
    g = _Graph(policy)
    h = g.h
    inputs = [h.make_tensor_value_info("obs", T.FLOAT, ["B", cfg.obs_size])]
    outputs = [
        h.make_tensor_value_info("logits", T.FLOAT, ["B", cfg.n_actions]),
        h.make_tensor_value_info("value", T.FLOAT, ["B"]),
    ]
    with torch.no_grad():
        if isinstance(policy, FeedForwardPolicy):
            g.head(g.op("Relu", [g.linear("obs", policy.embed)]), policy.head)
        elif isinstance(policy, GTrXLPolicy):
            m, d, dd = cfg.memory_slots, cfg.d_head, cfg.memory_dim
            inputs += [
                h.make_tensor_value_info("memory", T.FLOAT, ["B", 1, m, dd]),
                h.make_tensor_value_info("memory_len", T.INT64, ["B"]),
            ]
            outputs.append(h.make_tensor_value_info("memory_out", T.FLOAT, ["B", 1, dd]))
            hid = g.op("Relu", [g.linear("obs", policy.embed)])
            x = g.layernorm(hid, policy.ln1)
            # one MatMul for q, k and v: x [Wq|Wk|Wv] = q ‖ (k ‖ v), the last part being this
            # step's memory entry
            q, kv = g.split(g.fused_matmul(x, [policy.wq, policy.wk, policy.wv]), [d, dd])
            # valid slots: i >= M − memory_len
            thr = g.op("Unsqueeze", [g.op("Sub", [g.const(m, "M", np.int64), "memory_len"]), g.const([1], "ax", np.int64)])
            valid = g.op("GreaterOrEqual", [g.const(np.arange(m)[None, :], "slot", np.int64), thr])  # [B, M]
            # Invalid slots are masked in the scores only (their softmax weight is exactly 0), not
            # zeroed: zeroing [M, D] costs more than the rest of the attention. Their content must
            # be finite, which the caller's ring guarantees (zeros, or older finite entries).
            # The ring is never sliced into its k and v halves: ORT would copy both halves (a
            # Split of [M, D], the single most expensive node). The scores multiply the whole
            # rows by q padded with zeros on the v half, and the attention output keeps only
            # the v half of w·memory.
            mem = g.op("Squeeze", ["memory", g.const([1], "ax", np.int64)])  # [B, M, D]
            ax2 = g.const([2], "ax", np.int64)
            q_pad = g.op("Pad", [q, g.const([0, 0, 0, dd - d], "pad", np.int64)])  # [B, D] = q ‖ 0
            s_mem = g.op("Squeeze", [g.op("MatMul", [mem, g.op("Unsqueeze", [q_pad, ax2])]), ax2])  # [B, M]
            s_mem = g.op("Mul", [s_mem, g.const(policy.scale, "scale")])
            slope = float(policy.slope())
            # slope·age computed in float32 exactly as torch does in `step`
            bias = (torch.tensor(slope) * (m - torch.arange(m)).float()).numpy()
            alibi = "alibi_bias"  # slope·(M − i); slope = alibi_bias[M − 1]
            g.inits.append(g.nh.from_array(bias.astype(np.float32), alibi))
            s_mem = g.op("Sub", [s_mem, alibi])
            s_mem = g.op("Where", [valid, s_mem, g.const(NEG, "neg")])
            # q·k_t as (q ‖ 0)·(k_t ‖ v_t): k and v are never cut apart
            s_self = g.op("ReduceSum", [g.op("Mul", [q_pad, kv]), g.const([1], "ax", np.int64)], keepdims=1)
            s_self = g.op("Mul", [s_self, g.const(policy.scale, "scale")])
            w = g.op("Softmax", [g.op("Concat", [s_mem, s_self], axis=1)], axis=1)
            ax1 = g.const([1], "ax", np.int64)
            w_mem, w_self = g.split(w, [m, 1])
            att_kv = g.op("Squeeze", [g.op("MatMul", [g.op("Unsqueeze", [w_mem, ax1]), mem]), ax1])  # [B, D]
            att_kv = g.op("Add", [att_kv, g.op("Mul", [w_self, kv])])  # w·(k ‖ v) over memory and self
            att = g.cols(att_kv, d, dd)  # the v half
            y = g.gate(hid, g.op("Relu", [g.linear(att, policy.wo)]), policy.gate1)
            ff = g.linear(g.op("Relu", [g.linear(g.layernorm(y, policy.ln2), policy.ff1)]), policy.ff2)
            e = g.gate(y, g.op("Relu", [ff]), policy.gate2)
            g.head(e, policy.head)
            g.op("Unsqueeze", [kv, ax1], "memory_out")
        else:
            raise TypeError(f"cannot export {type(policy).__name__}")
    graph = h.make_graph(g.nodes, f"gridsentry_{policy.kind_of_net}", inputs, outputs, g.inits)
    model = h.make_model(graph, opset_imports=[h.make_opsetid("", OPSET)], producer_name="gridsentry-train")
    model.ir_version = 8
    h.set_model_props(model, {k: str(v) for k, v in metadata.items()})
    onnx.checker.check_model(model)
    return model


def model_metadata(policy: nn.Module, *, obs_spec_hash: str, action_table_hash: str | None, kind: str,
                   grid: str, model_id: str, attack_lines=None) -> dict:
    """The `gridsentry.*` metadata props of an exported model. An adversary (logits over its
    attackable lines, no action table: `action_table_hash` None) carries `gridsentry.attack_lines`
    instead, as tests/fixtures/policy/adversary_linear.onnx."""
    if kind not in ("protagonist", "adversary"):
        raise ValueError(f"kind must be protagonist or adversary, got {kind!r}")
    if action_table_hash is None and kind == "protagonist":
        raise ValueError("a protagonist needs its action table hash")
    cfg: NetConfig = policy.cfg
    meta = {"gridsentry.obs_spec_hash": obs_spec_hash}
    if action_table_hash is not None:
        meta["gridsentry.action_table"] = action_table_hash
    meta.update({
        "gridsentry.n_actions": cfg.n_actions,
        "gridsentry.kind": kind,
        "gridsentry.grid": grid,
        "gridsentry.model_id": model_id,
    })
    if isinstance(policy, GTrXLPolicy):
        meta["gridsentry.memory_layers"] = 1
        meta["gridsentry.memory_slots"] = cfg.memory_slots
        meta["gridsentry.memory_dim"] = cfg.memory_dim
    if kind == "adversary":
        if not attack_lines:
            raise ValueError("an adversary needs attack_lines")
        meta["gridsentry.attack_lines"] = ",".join(attack_lines)
    return meta


def load_onnx_weights(policy: nn.Module, path) -> nn.Module:
    """Copies the weights of an ONNX file written by `export_onnx` into `policy` (same NetConfig)."""
    import onnx
    from onnx import numpy_helper

    inits = {i.name: numpy_helper.to_array(i) for i in onnx.load(str(path)).graph.initializer}
    state = policy.state_dict()
    for name in [n for n in inits if "+" in n and n.endswith(".T")]:  # fused weights, split back
        at = 0
        for key in name[: -len(".T")].split("+"):
            width = state[key].shape[0]  # out_features
            inits[key + ".T"] = inits[name][:, at : at + width]
            at += width
        if at != inits[name].shape[1]:
            raise ValueError(f"{path}: fused initializer {name} has {inits[name].shape[1]} columns, not {at}")
    for key in state:
        if key == "log_slope":
            alibi = inits["alibi_bias"]
            state[key] = torch.tensor(math.log(float(alibi[-1])), dtype=torch.float32)
        elif key + ".T" in inits:
            state[key] = torch.from_numpy(inits[key + ".T"].T.copy())
        elif key in inits:
            state[key] = torch.from_numpy(inits[key].copy()).reshape(state[key].shape)
        else:
            raise KeyError(f"{path}: no initializer for {key}")
    policy.load_state_dict(state)
    return policy


def export_onnx(policy: nn.Module, path, metadata: dict) -> pathlib.Path:
    import onnx

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(to_onnx(policy, metadata), str(path))
    return path


def weights_digest(policy: nn.Module) -> str:
    hsh = hashlib.sha256()
    for k, v in sorted(policy.state_dict().items()):
        hsh.update(k.encode())
        hsh.update(v.detach().cpu().numpy().tobytes())
    return hsh.hexdigest()[:12]


# ---------------------------------------------------------------------------------------------
# model card
# ---------------------------------------------------------------------------------------------


def software_versions() -> dict:
    import onnx
    import onnxruntime

    out = {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "onnx": onnx.__version__,
        "onnxruntime": onnxruntime.__version__,
    }
    try:
        import gridsentry

        out["gridsentry"] = gridsentry.__version__
    except Exception:  # pragma: no cover
        pass
    commit = checkout_commit()
    if commit is not None:
        out["git"] = commit
    return out


def checkout_commit() -> str | None:
    """The repository's HEAD (short), with "+dirty" when tracked files have changes; None outside
    a git work tree or without git."""
    import subprocess

    root = pathlib.Path(__file__).resolve().parents[2]

    def git(*a):
        return subprocess.run(["git", "-C", str(root), *a], capture_output=True, text=True, timeout=10)

    try:
        head = git("rev-parse", "--short", "HEAD")
        if head.returncode != 0:
            return None
        status = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.TimeoutExpired):
        return None
    if status.returncode != 0:
        return head.stdout.strip() + "+unknown-status"
    return head.stdout.strip() + ("+dirty" if status.stdout.strip() else "")


def write_card(onnx_path, *, metadata: dict, policy: nn.Module, data: dict, settings: dict,
               steps: int, epochs: int, wall_time_s: float, evaluation: dict | None = None,
               notes: str | None = None, generated_data: list | None = None) -> pathlib.Path:
    """JSON model card beside the .onnx (same stem, .json). `evaluation`: measured figures only;
    `generated_data`: train_common.generated_data's entry for a dataset git does not track."""
    onnx_path = pathlib.Path(onnx_path)
    card = {
        "model_id": metadata["gridsentry.model_id"],
        "kind": metadata["gridsentry.kind"],
        "grid": metadata["gridsentry.grid"],
        "obs_spec_hash": metadata["gridsentry.obs_spec_hash"],
        "action_table_hash": metadata.get("gridsentry.action_table"),
        "n_actions": int(metadata["gridsentry.n_actions"]),
        "onnx": {
            "file": onnx_path.name,
            "opset": OPSET,
            "inputs": ["obs f32[B,OBS]"]
            + (["memory f32[B,1,M,D]", "memory_len i64[B]"] if isinstance(policy, GTrXLPolicy) else []),
            "outputs": ["logits f32[B,A]", "value f32[B]"]
            + (["memory_out f32[B,1,D]"] if isinstance(policy, GTrXLPolicy) else []),
            "metadata": {k: str(v) for k, v in metadata.items()},
        },
        "architecture": policy.architecture(),
        "data": data,
        "settings": settings,
        "steps": int(steps),
        "epochs": int(epochs),
        "wall_time_s": round(float(wall_time_s), 1),
        "evaluation": evaluation or {},
        "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "software": software_versions(),
    }
    if "gridsentry.attack_lines" in metadata:
        card["attack_lines"] = metadata["gridsentry.attack_lines"].split(",")
    if notes:
        card["notes"] = notes
    if generated_data:
        card["generated_data"] = generated_data
    out = onnx_path.with_suffix(".json")
    out.write_text(json.dumps(card, indent=2) + "\n")
    return out


# ---------------------------------------------------------------------------------------------
# training on chunks of a rollout (ppo_gtrxl.py, distill_gtrxl.py)
# ---------------------------------------------------------------------------------------------


def net_config(args, venv, memory_slots: int | None = None) -> NetConfig:
    """The network of `args` (this file's Args, or any with the same network fields) on `venv`'s
    observation and action sizes; `memory_slots` overrides args.memory_slots."""
    return NetConfig(
        obs_size=venv.obs_size, n_actions=venv.n_actions, embed=args.embed, shared=args.shared,
        actor=tuple(args.actor), critic=tuple(args.critic), d_head=args.d_head, d_ff=args.d_ff,
        memory_slots=args.memory_slots if memory_slots is None else memory_slots,
        gate_bias=args.gate_bias, alibi_slope=args.alibi_slope, alibi_learned=args.alibi_learned,
    )


def chunk_plan(n_envs: int, t_len: int, chunk_len: int, num_minibatches: int):
    """The training sequences of a rollout of `t_len` steps per env: (chunk, chunks) with chunk the
    steps per sequence (`chunk_len`, 0 = the whole rollout) and chunks the (env, start) of each."""
    chunk = chunk_len or t_len
    if t_len % chunk:
        raise SystemExit("chunk_len must divide num_steps")
    n_chunks = n_envs * (t_len // chunk)
    if n_chunks % num_minibatches:
        raise SystemExit(f"num_minibatches must divide the {n_chunks} chunks")
    return chunk, [(e, s) for e in range(n_envs) for s in range(0, t_len, chunk)]


def chunk_tokens(seq: torch.Tensor, chunks, m: int, chunk: int) -> torch.Tensor:
    """[N, M+T, ...] token sequences → [C, M+chunk, ...]: chunk (e, s) is seq[e, s : s + M + chunk],
    its `chunk` steps with the M tokens before them as context."""
    return torch.stack([seq[e, s : s + m + chunk] for e, s in chunks])


def chunk_steps(x: torch.Tensor, chunks, chunk: int) -> torch.Tensor:
    """[T, N, ...] per-step rollout tensors → [C, chunk, ...], aligned with `chunk_tokens`."""
    return torch.stack([x[s : s + chunk, e] for e, s in chunks])


def rebuild_ring(policy, ctx_obs: torch.Tensor, ctx_ep: torch.Tensor, ep_id: torch.Tensor) -> Ring:
    """The ring of each env from its context with the current weights: k ‖ v of the context tokens,
    the trailing ones of the current episode valid."""
    n, m, _ = ctx_obs.shape
    ring = Ring(n, m, policy.cfg.memory_dim)
    with torch.no_grad():
        ring.memory = policy.memory_of(ctx_obs)[:, None]
    ring.length = (ctx_ep == ep_id[:, None]).sum(1)
    return ring


# ---------------------------------------------------------------------------------------------
# the memory sidecar X.memory.onnx: obs -> memory_out of a history model (memory_sidecar.py)
# ---------------------------------------------------------------------------------------------

SIDECAR_KIND = "memory"


def sidecar_path(model) -> pathlib.Path:
    """Where the daemon looks for a model's sidecar: X.onnx -> X.memory.onnx."""
    model = pathlib.Path(model)
    return model.with_name(model.stem + ".memory.onnx")


def _session(path):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def _dims(value_info) -> list:
    return [d.dim_value or d.dim_param for d in value_info.type.tensor_type.shape.dim]


def extract(model_path):
    """The subgraph obs -> memory_out of a history model (an onnx.ModelProto), with the sidecar's
    metadata."""
    import onnx
    from onnx import utils as onnx_utils

    model_path = pathlib.Path(model_path)
    model = onnx.load(str(model_path))
    inputs = {i.name for i in model.graph.input}
    outputs = {o.name for o in model.graph.output}
    missing = [n for n in ("obs", "memory", "memory_len") if n not in inputs] + (
        [] if "memory_out" in outputs else ["memory_out (output)"])
    if missing:
        raise ValueError(f"{model_path}: not a history model of DESIGN.md §4 (missing {', '.join(missing)})")
    sub = onnx_utils.Extractor(model).extract_model(["obs"], ["memory_out"])
    used = {name for node in sub.graph.node for name in node.input}
    needs = sorted(used & (inputs - {"obs"}))
    if needs:
        raise ValueError(f"{model_path}: memory_out depends on {needs}, not on obs alone")
    meta = {p.key: p.value for p in model.metadata_props}
    if "gridsentry.memory_dim" not in meta:
        raise ValueError(f"{model_path}: metadata gridsentry.memory_dim is missing")
    meta["gridsentry.kind"] = SIDECAR_KIND
    meta["gridsentry.memory_of"] = model_path.name
    meta["gridsentry.memory_of_sha256"] = hashlib.sha256(model_path.read_bytes()).hexdigest()
    del sub.metadata_props[:]
    for k, v in meta.items():
        sub.metadata_props.add(key=k, value=str(v))
    sub.producer_name = "gridsentry memory_sidecar.py"
    sub.graph.name = f"{model.graph.name or 'policy'}_memory"
    onnx.checker.check_model(sub)
    return sub


def verify(model_path, sidecar_path_, n: int, seed: int = 0) -> dict:
    """memory_out of the sidecar vs the full model on `n` random observations (and random rings)."""
    full, side = _session(model_path), _session(sidecar_path_)
    shapes = {i.name: i.shape for i in full.get_inputs()}
    obs_size = shapes["obs"][1]
    _, layers, slots, dim = shapes["memory"]
    rng = np.random.default_rng(seed)
    worst = 0.0
    for k in range(n):
        obs = rng.standard_normal((1, obs_size)).astype(np.float32) * (1.0 + k % 4)
        memory = rng.standard_normal((1, layers, slots, dim)).astype(np.float32)
        length = np.array([int(rng.integers(0, slots + 1))], np.int64)
        want = full.run(["memory_out"], {"obs": obs, "memory": memory, "memory_len": length})[0]
        got = side.run(["memory_out"], {"obs": obs})[0]
        if got.shape != want.shape:
            raise ValueError(f"sidecar memory_out shape {got.shape}, the model's {want.shape}")
        if not np.array_equal(got.view(np.uint32), want.view(np.uint32)):
            worst = max(worst, float(np.max(np.abs(got - want))))
    if worst > 0:
        raise ValueError(f"{sidecar_path_}: memory_out differs from {model_path}'s (up to {worst:g}); not written")
    return {"observations": n, "bit_identical": True}


def write_sidecar(model_path, out=None, check: int = 64, seed: int = 0) -> pathlib.Path:
    """Extract, verify, write X.memory.onnx (atomically: nothing is left behind on a failure)."""
    import onnx
    import tempfile

    out = pathlib.Path(out) if out else sidecar_path(model_path)
    sub = extract(model_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=out.parent, suffix=".onnx", delete=False) as tmp:
        tmp_path = pathlib.Path(tmp.name)
    try:
        onnx.save(sub, str(tmp_path))
        verify(model_path, tmp_path, check, seed)
        tmp_path.chmod(0o644)
        tmp_path.replace(out)
    finally:
        tmp_path.unlink(missing_ok=True)
    return out
