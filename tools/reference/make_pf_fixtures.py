#!/usr/bin/env python3
"""Generate power-flow reference fixtures for gridsentry (tests/fixtures/pf/*.json).

Run from the repository root with the project venv:

    .venv/bin/python tools/reference/make_pf_fixtures.py            # all fixtures
    .venv/bin/python tools/reference/make_pf_fixtures.py --only case14 sandbox_split_4_0

Versions this was written for (see tools/requirements.txt): grid2op 1.12.6, lightsim2grid 1.2.0,
pandapower 3.5.6, PYPOWER 5.1.21, matpowercaseframes 2.1.1, numpy 2.4.6, Python 3.11.7.

Everything is deterministic: no random numbers are used except grid2op's env.reset(seed=0), and the
solvers are deterministic Newton-Raphson methods. Floats are written with Python's json default repr
(shortest repr that round-trips a float64), so the files hold full float64 precision.

Fixture families
----------------
1. MATPOWER cases `case14`, `case118`, `case300` (data/matpower/<case>.m)
   parsed with matpowercaseframes -> PYPOWER ppc dict -> pypower.runpf, AC Newton (PF_ALG=1),
   ENFORCE_Q_LIMS=0, PF_TOL=1e-12 (looser only if needed; the value used is written in "source"),
   PF_MAX_IT=30, initial point = the case's VM/VA (and VG for PV/ref buses), as PYPOWER does.
   ids: bus/branch/gen id = 0-based row index in the file's bus/branch/gen matrix.
   Branch flows = PF/QF (origin = F_BUS) and PT/QT (extremity = T_BUS) in MW/MVAr.
   a_or_a / a_ex_a = sqrt(p^2+q^2) / (sqrt(3) * vm_pu * BASE_KV) * 1000 (A); null when BASE_KV == 0
   (all of MATPOWER case14 has BASE_KV = 0). Out-of-service branches/gens get zeros.
   Angles are PYPOWER's (degrees; the reference bus keeps its case VA).
   Gen P/Q: PYPOWER's pfsoln values (slack P goes to the first gen at the ref bus, Q at a bus is
   shared between its gens in proportion to their Q ranges -- see the README).

2. grid2op `l2rpn_case14_sandbox` (and, as an extra, `rte_case14_realistic`) at row 0 of the first
   chronic: data/<env>/grid.json loaded with pandapower.from_json, injections of row 0 applied
   (float32 read, then float64), gen vm_pu = prod_v_kV / vn_kv(bus), then
   pp.runpp(algorithm="nr", init="dc", calculate_voltage_angles=True, max_iteration=30,
   tolerance_mva=1e-11, enforce_q_lims=False, distributed_slack=False, numba=False,
   check_connectivity=True).
   Branch ids in grid2op order: pandapower line rows 0..14, then trafo rows (ids 15..19).
   Lines: or = from, ex = to. Trafos: or = hv, ex = lv. Currents = pandapower i_*_ka * 1000.
   rho = a_or_a / thermal_limit (env.get_thermal_limit()).
   Cross-check: grid2op + LightSimBackend, env.reset(seed=0, options={"time serie id": 0}),
   max |a_or(pandapower) - obs.a_or| stored as "crosscheck_lightsim_max_abs_a_or_diff".

3. Bus splits `sandbox_split_<sub>_<k>`: same row-0 injections; busbar 2 of sub s = new pandapower
   bus with index s + 14 (same vn_kv); elements whose local_topo value is 2 are moved there.
   local_topo is in grid2op's local order (obs.sub_info / *_to_sub_pos). Cross-checked against
   LightSimBackend: after the reset, a grid2op set_bus action for that substation is applied to the
   backend directly (backend.apply_action + runpf), so the injections stay those of row 0.
   The islanding one gets "converged": false, "expect": "islanded" and the island's content, and is
   cross-checked by env.step(action) giving done=True with an exception.

4. `sandbox_0000_steps.json`: grid2op + LightSimBackend, reset(seed=0, options={"time serie id": 0})
   then 5 do-nothing steps; rho, a_or, gen_p, gen_q, v_or, reward per t (float32 cast to float).
"""
import argparse
import json
import math
import os
import sys
import warnings

import numpy as np

warnings.filterwarnings("ignore")

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
DATA = os.path.join(ROOT, "data")
OUT = os.path.join(ROOT, "tests", "fixtures", "pf")

SQRT3 = math.sqrt(3.0)


def f(x):
    """float64 -> python float (json-safe); NaN -> None."""
    x = float(x)
    return None if math.isnan(x) else x


def write(name, obj):
    os.makedirs(OUT, exist_ok=True)
    path = os.path.join(OUT, name + ".json")
    with open(path, "w") as fh:
        json.dump(obj, fh, indent=1, allow_nan=False)
        fh.write("\n")
    print("wrote", os.path.relpath(path, ROOT))


# --------------------------------------------------------------------------------------------------
# 1. MATPOWER cases with PYPOWER
# --------------------------------------------------------------------------------------------------
def matpower_fixture(case):
    from matpowercaseframes import CaseFrames
    from pypower.ppoption import ppoption
    from pypower.runpf import runpf
    from pypower import idx_bus as IB, idx_gen as IG, idx_brch as IR
    import pypower

    path = os.path.join(DATA, "matpower", case + ".m")
    cf = CaseFrames(path)
    ppc = {
        "version": "2",
        "baseMVA": float(cf.baseMVA),
        "bus": cf.bus.to_numpy(dtype=float).copy(),
        "gen": cf.gen.to_numpy(dtype=float).copy(),
        "branch": cf.branch.to_numpy(dtype=float).copy(),
    }
    nb, ng, nl = ppc["bus"].shape[0], ppc["gen"].shape[0], ppc["branch"].shape[0]
    bus_in = ppc["bus"].copy()

    res = None
    used_tol = None
    for tol in (1e-12, 1e-11, 1e-10):
        opt = ppoption(PF_ALG=1, PF_TOL=tol, PF_MAX_IT=30, ENFORCE_Q_LIMS=0, VERBOSE=0, OUT_ALL=0)
        r, success = runpf({k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in ppc.items()}, opt)
        if success:
            res, used_tol = r, tol
            break
    if res is None:
        raise RuntimeError(case + ": PYPOWER did not converge")

    bus, gen, br = res["bus"], res["gen"], res["branch"]
    assert bus.shape[0] == nb and gen.shape[0] == ng and br.shape[0] == nl
    assert np.array_equal(bus[:, IB.BUS_I], bus_in[:, IB.BUS_I]), "bus order changed"
    bus_row = {int(b): i for i, b in enumerate(bus[:, IB.BUS_I])}

    buses = [{"id": i, "vm_pu": f(bus[i, IB.VM]), "va_deg": f(bus[i, IB.VA])} for i in range(nb)]

    def amps(p, q, row):
        kv = bus[row, IB.BASE_KV]
        if kv == 0:
            return None
        return f(math.hypot(p, q) / (SQRT3 * bus[row, IB.VM] * kv) * 1000.0)

    branches = []
    for k in range(nl):
        if br[k, IR.BR_STATUS] == 0:
            branches.append({"id": k, "p_or_mw": 0.0, "q_or_mvar": 0.0, "a_or_a": 0.0,
                             "p_ex_mw": 0.0, "q_ex_mvar": 0.0, "a_ex_a": 0.0})
            continue
        fr, to = bus_row[int(br[k, IR.F_BUS])], bus_row[int(br[k, IR.T_BUS])]
        pf, qf, pt, qt = br[k, IR.PF], br[k, IR.QF], br[k, IR.PT], br[k, IR.QT]
        branches.append({"id": k, "p_or_mw": f(pf), "q_or_mvar": f(qf), "a_or_a": amps(pf, qf, fr),
                         "p_ex_mw": f(pt), "q_ex_mvar": f(qt), "a_ex_a": amps(pt, qt, to)})
    gens = []
    for g in range(ng):
        on = gen[g, IG.GEN_STATUS] > 0
        gens.append({"id": g, "p_mw": f(gen[g, IG.PG]) if on else 0.0,
                     "q_mvar": f(gen[g, IG.QG]) if on else 0.0})

    # the worst remaining mismatch, recomputed independently of PYPOWER's own check
    from pypower.ext2int import ext2int
    from pypower.makeYbus import makeYbus
    from pypower.makeSbus import makeSbus
    ri = ext2int({k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in res.items()
                  if k in ("version", "baseMVA", "bus", "gen", "branch")})
    Ybus, _, _ = makeYbus(ri["baseMVA"], ri["bus"], ri["branch"])
    V = ri["bus"][:, IB.VM] * np.exp(1j * np.deg2rad(ri["bus"][:, IB.VA]))
    Sbus = makeSbus(ri["baseMVA"], ri["bus"], ri["gen"])
    mis = V * np.conj(Ybus @ V) - Sbus
    pq_pv = ri["bus"][:, IB.BUS_TYPE] != 3
    max_mis_p = float(np.max(np.abs(mis.real[pq_pv])))
    max_mis_q = float(np.max(np.abs(mis.imag[ri["bus"][:, IB.BUS_TYPE] == 1])))

    write(case, {
        "case": case,
        "source": ("PYPOWER %s runpf on data/matpower/%s.m parsed with matpowercaseframes: AC Newton "
                   "(PF_ALG=1), ENFORCE_Q_LIMS=0, PF_TOL=%g, PF_MAX_IT=30, start from the case VM/VA "
                   "(VG at gen buses); ids are 0-based row indices of the bus/branch/gen matrices; "
                   "currents = sqrt(P^2+Q^2)/(sqrt(3)*VM*BASE_KV)*1000 A, null if BASE_KV=0"
                   % (getattr(pypower, "__version__", "5.1.21"), case, used_tol)),
        "converged": True,
        "base_mva": ppc["baseMVA"],
        "pf_tol": used_tol,
        "max_abs_mismatch_pu": {"p_non_slack": max_mis_p, "q_pq": max_mis_q},
        "buses": buses,
        "branches": branches,
        "gens": gens,
    })


# --------------------------------------------------------------------------------------------------
# 2./3. grid2op grids with pandapower
# --------------------------------------------------------------------------------------------------
ENVS = {
    "l2rpn_case14_sandbox": "0000",
    "rte_case14_realistic": "000",
}
N_SUB = 14


def read_row0(env_name, chronic, fname):
    import pandas as pd
    path = os.path.join(DATA, env_name, "chronics", chronic, fname + ".csv.bz2")
    df = pd.read_csv(path, sep=";", dtype=np.float32, nrows=1)
    return {c: float(np.float32(v)) for c, v in df.iloc[0].items()}


def make_net(env_name):
    """pandapower net with row-0 injections; element names set to grid2op's names."""
    import pandapower as pp
    net = pp.from_json(os.path.join(DATA, env_name, "grid.json"))
    chronic = ENVS[env_name]
    load_p = read_row0(env_name, chronic, "load_p")
    load_q = read_row0(env_name, chronic, "load_q")
    prod_p = read_row0(env_name, chronic, "prod_p")
    prod_v = read_row0(env_name, chronic, "prod_v")
    # grid.json has name = null for most elements: grid2op names them {type}_{bus}_{row index}
    load_names = ["load_%d_%d" % (int(b), i) for i, b in zip(net.load.index, net.load.bus)]
    gen_names = ["gen_%d_%d" % (int(b), i) for i, b in zip(net.gen.index, net.gen.bus)]
    for i, n in zip(net.load.index, load_names):
        net.load.at[i, "p_mw"] = load_p[n]
        net.load.at[i, "q_mvar"] = load_q[n]
    for i, n in zip(net.gen.index, gen_names):
        net.gen.at[i, "p_mw"] = prod_p[n]
        net.gen.at[i, "vm_pu"] = prod_v[n] / float(net.bus.at[int(net.gen.at[i, "bus"]), "vn_kv"])
    return net, load_names, gen_names


PP_KW = dict(algorithm="nr", init="dc", calculate_voltage_angles=True, max_iteration=30,
             tolerance_mva=1e-11, enforce_q_lims=False, distributed_slack=False, numba=False,
             check_connectivity=True)
PP_SRC = ('pp.runpp(net, algorithm="nr", init="dc", calculate_voltage_angles=True, max_iteration=30, '
          'tolerance_mva=1e-11, enforce_q_lims=False, distributed_slack=False, numba=False, '
          'check_connectivity=True)')


def run_pp(net):
    import pandapower as pp
    pp.runpp(net, **PP_KW)
    return bool(net.converged)


def collect_pp(net):
    buses = [{"id": int(b), "vm_pu": f(net.res_bus.at[b, "vm_pu"]), "va_deg": f(net.res_bus.at[b, "va_degree"])}
             for b in net.bus.index]
    branches = []
    k = 0
    for i in net.line.index:
        r = net.res_line.loc[i]
        branches.append({"id": k, "p_or_mw": f(r.p_from_mw), "q_or_mvar": f(r.q_from_mvar),
                         "a_or_a": f(r.i_from_ka * 1000.0), "p_ex_mw": f(r.p_to_mw),
                         "q_ex_mvar": f(r.q_to_mvar), "a_ex_a": f(r.i_to_ka * 1000.0)})
        k += 1
    for i in net.trafo.index:
        r = net.res_trafo.loc[i]
        branches.append({"id": k, "p_or_mw": f(r.p_hv_mw), "q_or_mvar": f(r.q_hv_mvar),
                         "a_or_a": f(r.i_hv_ka * 1000.0), "p_ex_mw": f(r.p_lv_mw),
                         "q_ex_mvar": f(r.q_lv_mvar), "a_ex_a": f(r.i_lv_ka * 1000.0)})
        k += 1
    gens = [{"id": int(g), "p_mw": f(net.res_gen.at[g, "p_mw"]), "q_mvar": f(net.res_gen.at[g, "q_mvar"])}
            for g in net.gen.index]
    return buses, branches, gens


def check_currents(net, branches):
    """max |i_ka*1000 - sqrt(p^2+q^2)/(sqrt3*vm*vn)*1000| (documents that both agree)."""
    worst = 0.0
    buses_or = list(net.line.from_bus) + list(net.trafo.hv_bus)
    buses_ex = list(net.line.to_bus) + list(net.trafo.lv_bus)
    for b, bo, be in zip(branches, buses_or, buses_ex):
        for p, q, a, bus in ((b["p_or_mw"], b["q_or_mvar"], b["a_or_a"], bo), (b["p_ex_mw"], b["q_ex_mvar"], b["a_ex_a"], be)):
            v = net.res_bus.at[bus, "vm_pu"] * net.bus.at[bus, "vn_kv"]
            worst = max(worst, abs(math.hypot(p, q) / (SQRT3 * v) * 1000.0 - a))
    return worst


_ENV_CACHE = {}


def get_env(env_name):
    if env_name not in _ENV_CACHE:
        import grid2op
        from lightsim2grid import LightSimBackend
        _ENV_CACHE[env_name] = grid2op.make(os.path.join(DATA, env_name), backend=LightSimBackend())
    return _ENV_CACHE[env_name]


def reset_env(env_name):
    env = get_env(env_name)
    idx = int(ENVS[env_name])
    obs = env.reset(seed=0, options={"time serie id": idx})
    return env, obs


def grid2op_fixture(env_name):
    net, load_names, gen_names = make_net(env_name)
    assert run_pp(net), env_name + " did not converge"
    buses, branches, gens = collect_pp(net)
    env, obs = reset_env(env_name)
    assert list(env.name_gen) == gen_names, (list(env.name_gen), gen_names)
    assert list(env.name_load) == load_names
    tl = [float(x) for x in env.get_thermal_limit()]
    for b, t in zip(branches, tl):
        b["rho"] = b["a_or_a"] / t
    a_pp = np.array([b["a_or_a"] for b in branches])
    gp_pp = np.array([g["p_mw"] for g in gens])
    diff_a = float(np.max(np.abs(a_pp - obs.a_or.astype(float))))
    diff_gp = float(np.max(np.abs(gp_pp - obs.gen_p.astype(float))))
    or_bus = [int(b) for b in net.line.from_bus] + [int(b) for b in net.trafo.hv_bus]
    v_or_pp = np.array([net.res_bus.at[b, "vm_pu"] * net.bus.at[b, "vn_kv"] for b in or_bus])
    diff_v = float(np.max(np.abs(v_or_pp - obs.v_or.astype(float))))
    assert diff_a < 1e-3 and diff_gp < 1e-3, (diff_a, diff_gp)
    slack = [int(g) for g in net.gen.index[net.gen.slack.astype(bool)]]
    write(env_name, {
        "case": env_name,
        "source": ("pandapower %s: from_json(data/%s/grid.json), row 0 of chronic %s applied "
                   "(load p_mw/q_mvar, gen p_mw; gen vm_pu = prod_v_kV / bus vn_kv; CSV values read as "
                   "float32 then cast to float64; columns matched to grid2op names load_{bus}_{i}/gen_{bus}_{i}), "
                   "then %s. Branch ids: line rows 0..%d then trafo rows; or = from/hv, ex = to/lv; "
                   "a_*_a = res i_*_ka * 1000; rho = a_or_a / thermal_limit"
                   % (pp_version(), env_name, ENVS[env_name], PP_SRC, len(net.line) - 1)),
        "converged": True,
        "chronic": ENVS[env_name],
        "row": 0,
        "slack_gen": slack,
        "thermal_limits": tl,
        "crosscheck_lightsim_max_abs_a_or_diff": diff_a,
        "crosscheck_lightsim_max_abs_gen_p_diff": diff_gp,
        "crosscheck_lightsim_max_abs_v_or_kv_diff": diff_v,
        "crosscheck_note": ("grid2op 1.12.6 + LightSimBackend 1.2.0, env.reset(seed=0, options={'time serie id': %d}); "
                            "obs values are float32; lightsim tolerance 1e-8 pu" % int(ENVS[env_name])),
        "max_abs_current_formula_diff_a": check_currents(net, branches),
        "buses": buses,
        "branches": branches,
        "gens": gens,
    })


def pp_version():
    import pandapower
    return pandapower.__version__


def sub_elements(env, sub):
    """grid2op's local order inside substation `sub`: list of (kind, id) at sub_pos 0..n-1."""
    n = int(env.sub_info[sub])
    slots = [None] * n
    for kind, to_sub, to_pos, count in (
            ("line_or", env.line_or_to_subid, env.line_or_to_sub_pos, env.n_line),
            ("line_ex", env.line_ex_to_subid, env.line_ex_to_sub_pos, env.n_line),
            ("gen", env.gen_to_subid, env.gen_to_sub_pos, env.n_gen),
            ("load", env.load_to_subid, env.load_to_sub_pos, env.n_load)):
        for i in range(count):
            if int(to_sub[i]) == sub:
                assert slots[int(to_pos[i])] is None
                slots[int(to_pos[i])] = (kind, i)
    assert all(s is not None for s in slots)
    # the rule of spec §1.4: line ends in line-id order, then gens, then loads
    expected_lines = sorted([s for s in slots if s[0].startswith("line")], key=lambda s: s[1])
    assert slots == expected_lines + [s for s in slots if s[0] == "gen"] + [s for s in slots if s[0] == "load"]
    return slots


def apply_split(net, sub, slots, local_topo):
    import pandapower as pp
    new_bus = sub + N_SUB
    pp.create_bus(net, vn_kv=float(net.bus.at[sub, "vn_kv"]), index=new_bus, name="sub_%d_busbar2" % sub)
    nline = len(net.line)
    for (kind, i), v in zip(slots, local_topo):
        if v != 2:
            continue
        if kind == "line_or":
            if i < nline:
                net.line.at[i, "from_bus"] = new_bus
            else:
                net.trafo.at[i - nline, "hv_bus"] = new_bus
        elif kind == "line_ex":
            if i < nline:
                net.line.at[i, "to_bus"] = new_bus
            else:
                net.trafo.at[i - nline, "lv_bus"] = new_bus
        elif kind == "gen":
            net.gen.at[i, "bus"] = new_bus
        elif kind == "load":
            net.load.at[i, "bus"] = new_bus
    return new_bus


def find_islands(net):
    """components of the bus graph (in-service lines/trafos) that do not contain the slack bus."""
    import networkx as nx
    g = nx.Graph()
    g.add_nodes_from(int(b) for b in net.bus.index)
    br_ends = []
    for i in net.line.index:
        br_ends.append((int(net.line.at[i, "from_bus"]), int(net.line.at[i, "to_bus"])))
    for i in net.trafo.index:
        br_ends.append((int(net.trafo.at[i, "hv_bus"]), int(net.trafo.at[i, "lv_bus"])))
    for a, b in br_ends:
        g.add_edge(a, b)
    slack_bus = int(net.gen.bus[net.gen.slack.astype(bool)].iloc[0])
    islands = []
    for comp in nx.connected_components(g):
        if slack_bus in comp:
            continue
        comp = set(comp)
        islands.append({
            "buses": sorted(comp),
            "gens": [int(i) for i in net.gen.index if int(net.gen.at[i, "bus"]) in comp],
            "loads": [int(i) for i in net.load.index if int(net.load.at[i, "bus"]) in comp],
            "branches": [k for k, (a, b) in enumerate(br_ends) if a in comp and b in comp],
        })
    return islands


# (sub, local_topo) ; k is the position in the list for that sub
SPLITS = {
    1: [[1, 2, 2, 1, 1, 2],        # bus1: ex0, or4, gen0     | bus2: or2, or3, load0
        [1, 1, 2, 2, 1, 2],        # bus1: ex0, or2, gen0     | bus2: or3, or4, load0
        [1, 1, 1, 1, 2, 1]],       # gen_1_0 alone on busbar 2 -> islanded (game over in grid2op)
    4: [[1, 1, 2, 2, 1],           # bus1: ex1, ex4, load3    | bus2: ex6, or17
        [1, 2, 1, 2, 2],           # bus1: ex1, ex6           | bus2: ex4, or17, load3
        [1, 1, 1, 2, 1]],          # or17 (trafo 4_5_17 HV end) alone on busbar 2: dangling, no island
    5: [[1, 1, 2, 2, 1, 2, 1],     # bus1: or7, or8, gen2, load4 | bus2: or9, ex17, gen3
        [2, 1, 1, 2, 2, 1, 2]],    # bus1: or8, or9, gen3     | bus2: or7, ex17, gen2, load4
    7: [[1, 2]],                   # gen_7_4 alone on busbar 2 -> islanded (game over in grid2op)
}


def split_fixture(sub, k, local_topo):
    env_name = "l2rpn_case14_sandbox"
    name = "sandbox_split_%d_%d" % (sub, k)
    env, obs = reset_env(env_name)
    slots = sub_elements(env, sub)
    assert len(slots) == len(local_topo)
    assert [int(x) for x in obs.sub_info] == [int(x) for x in env.sub_info]
    net, _, _ = make_net(env_name)
    apply_split(net, sub, slots, local_topo)
    islands = find_islands(net)
    elements = ["%s %d" % s for s in slots]
    act = env.action_space({"set_bus": {"substations_id": [(sub, np.array(local_topo, dtype=int))]}})
    # topo_vect check: the action sets exactly these positions
    pos0 = int(np.sum(env.sub_info[:sub]))
    base = {
        "case": name,
        "split": {"sub": sub, "local_topo": list(local_topo)},
        "split_elements": elements,
        "busbar2_bus_id": sub + N_SUB,
        "topo_vect_positions": list(range(pos0, pos0 + len(slots))),
        "chronic": "0000",
        "row": 0,
    }
    if islands:
        # grid2op: same action as an env.step -> game over
        obs2, r, done, info = env.step(act)
        exc = [type(e).__name__ + ": " + str(e) for e in info.get("exception", [])]
        assert done and exc, (done, exc)
        base.update({
            "source": ("pandapower %s net from data/l2rpn_case14_sandbox/grid.json with row-0 injections of chronic "
                       "0000, busbar-2 bus %d added and the elements marked 2 moved there; connectivity by graph "
                       "search over in-service lines/trafos from the slack bus. Not solved: grid2op treats any "
                       "island as a game over. Cross-checked with grid2op 1.12.6 + LightSimBackend: env.step(set_bus "
                       "action) after reset gives done=True" % (pp_version(), sub + N_SUB)),
            "converged": False,
            "expect": "islanded",
            "island": islands[0] if len(islands) == 1 else islands,
            "crosscheck_grid2op": {"done": bool(done), "exception": exc, "reward": f(r)},
        })
        write(name, base)
        return
    ok = run_pp(net)
    assert ok, name + " did not converge"
    buses, branches, gens = collect_pp(net)
    tl = [float(x) for x in env.get_thermal_limit()]
    for b, t in zip(branches, tl):
        b["rho"] = b["a_or_a"] / t
    # LightSim cross-check with row-0 injections: apply the topology to the backend directly
    bk = env.backend.copy()
    bk_act = env.backend.my_bk_act_class()
    bk_act += act
    bk.apply_action(bk_act)
    conv, exc = bk.runpf(is_dc=False)
    cross = {"converged": bool(conv), "exception": None if exc is None else str(exc)}
    if conv:
        p_or, q_or, v_or, a_or = bk.lines_or_info()
        gen_p, gen_q, gen_v = bk.generators_info()
        a_pp = np.array([b["a_or_a"] for b in branches])
        cross["max_abs_a_or_diff"] = float(np.max(np.abs(a_pp - a_or)))
        cross["max_abs_gen_p_diff"] = float(np.max(np.abs(np.array([g["p_mw"] for g in gens]) - gen_p)))
        topo = bk.get_topo_vect()
        cross["topo_vect_sub"] = [int(x) for x in topo[pos0:pos0 + len(slots)]]
        assert cross["topo_vect_sub"] == list(local_topo)
        assert cross["max_abs_a_or_diff"] < 1e-3, cross
    base.update({
        "source": ("pandapower %s: data/l2rpn_case14_sandbox/grid.json with row-0 injections of chronic 0000 "
                   "(as in l2rpn_case14_sandbox.json), new bus %d (busbar 2 of sub %d, same vn_kv) holding the "
                   "elements marked 2, then %s. Branch/gen ids and current/rho rules as in "
                   "l2rpn_case14_sandbox.json" % (pp_version(), sub + N_SUB, sub, PP_SRC)),
        "converged": True,
        "thermal_limits": tl,
        "crosscheck_lightsim": cross,
        "crosscheck_lightsim_max_abs_a_or_diff": cross.get("max_abs_a_or_diff"),
        "buses": buses,
        "branches": branches,
        "gens": gens,
    })
    write(name, base)


# --------------------------------------------------------------------------------------------------
# 4. grid2op steps
# --------------------------------------------------------------------------------------------------
def steps_fixture():
    import grid2op
    import lightsim2grid
    env, obs = reset_env("l2rpn_case14_sandbox")
    vec = lambda a: [float(x) for x in np.asarray(a)]
    steps = []

    def rec(t, o, r):
        steps.append({"t": t, "rho": vec(o.rho), "a_or": vec(o.a_or), "gen_p": vec(o.gen_p),
                      "gen_q": vec(o.gen_q), "v_or": vec(o.v_or), "reward": None if r is None else float(r)})

    rec(0, obs, None)
    for t in range(1, 6):
        obs, r, done, info = env.step(env.action_space({}))
        assert not done
        rec(t, obs, r)
    write("sandbox_0000_steps", {
        "case": "sandbox_0000_steps",
        "source": ("grid2op %s + lightsim2grid %s LightSimBackend: env = grid2op.make('data/l2rpn_case14_sandbox', "
                   "backend=LightSimBackend()); obs = env.reset(seed=0, options={'time serie id': 0}); then 5 "
                   "env.step(env.action_space({})) (do nothing). Values are grid2op float32 cast to float; "
                   "reward is RedispReward (null at t=0)" % (grid2op.__version__, lightsim2grid.__version__)),
        "name_gen": [str(x) for x in env.name_gen],
        "name_line": [str(x) for x in env.name_line],
        "thermal_limits": [float(x) for x in env.get_thermal_limit()],
        "steps": steps,
    })


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="*", help="fixture names to (re)generate")
    args = ap.parse_args()
    jobs = [(c, (lambda c=c: matpower_fixture(c))) for c in ("case14", "case118", "case300")]
    jobs += [(e, (lambda e=e: grid2op_fixture(e))) for e in ENVS]
    for sub, lst in SPLITS.items():
        for k, topo in enumerate(lst):
            jobs.append(("sandbox_split_%d_%d" % (sub, k), (lambda s=sub, k=k, t=topo: split_fixture(s, k, t))))
    jobs.append(("sandbox_0000_steps", steps_fixture))
    for name, job in jobs:
        if args.only and name not in args.only:
            continue
        job()


if __name__ == "__main__":
    sys.exit(main())
