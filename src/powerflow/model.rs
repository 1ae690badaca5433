//! From a network and its topology to the solvable electrical model: which busbars are energised,
//! island detection, bus types (slack / PV / PQ), the specified injections and the bus admittance
//! matrix (Ybus, CSC with sorted rows).

use num_complex::Complex64 as C;

use crate::grid::{Busbar, Network, Topology};

/// Elements that are cut off from the slack's island. Any of them makes the case unsolvable in the
/// grid2op sense (a game over), so the power flow refuses to solve and reports them.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct IslandReport {
    /// Electrical buses (grid2op numbering: busbar 2 of sub s is s + n_sub) outside the main island.
    pub buses: Vec<usize>,
    pub branches: Vec<usize>,
    pub gens: Vec<usize>,
    pub loads: Vec<usize>,
    pub shunts: Vec<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BusType {
    Slack,
    Pv,
    Pq,
}

/// Compressed sparse column matrix of complex values with sorted row indices.
#[derive(Clone, Debug, Default)]
pub struct CscComplex {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
    pub values: Vec<C>,
}

impl CscComplex {
    /// y = A x
    pub fn mul_vec(&self, x: &[C], y: &mut [C]) {
        y.iter_mut().for_each(|v| *v = C::new(0.0, 0.0));
        assert!(x.len() >= self.n, "mul_vec: x shorter than the matrix");
        for (bounds, &xk) in self.col_ptr.windows(2).zip(x).take(self.n) {
            let (rows, vals) = (
                &self.row_idx[bounds[0]..bounds[1]],
                &self.values[bounds[0]..bounds[1]],
            );
            for (&r, &a) in rows.iter().zip(vals) {
                y[r] += a * xk;
            }
        }
    }
}

/// The solvable model of one topology: compact bus numbering over the energised buses of the
/// slack's island.
#[derive(Clone, Debug)]
pub struct BusModel {
    /// Compact bus → electrical node (sub + (busbar−1)·n_sub).
    pub node_of_bus: Vec<usize>,
    /// Electrical node → compact bus.
    pub bus_of_node: Vec<Option<usize>>,
    /// Nominal kV per bus (NaN where the data give none; only kV/A results use it).
    pub vn_kv: Vec<f64>,
    pub bus_type: Vec<BusType>,
    pub slack: usize,
    /// Bus indices of PV+PQ (sorted) and PQ (sorted).
    pub pvpq: Vec<usize>,
    pub pq: Vec<usize>,
    /// Compact (from, to) buses of each energised branch; None when the branch is out.
    pub branch_buses: Vec<Option<(usize, usize)>>,
    pub gen_bus: Vec<Option<usize>>,
    pub load_bus: Vec<Option<usize>>,
    pub shunt_bus: Vec<Option<usize>>,
    pub storage_bus: Vec<Option<usize>>,
    pub ybus: CscComplex,
    /// (Yff, Yft, Ytf, Ytt) of every branch, computed once per model.
    pub branch_y: Vec<[C; 4]>,
    /// Voltage magnitude setpoint per bus (1.0 on PQ buses).
    pub v_set: Vec<f64>,
    /// Reference angle of the slack bus (radians).
    pub slack_angle: f64,
    pub slack_gen: usize,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ModelError {
    #[error("the grid is split: {0:?} are not connected to the slack")]
    Islanded(IslandReport),
    #[error("the slack generator is disconnected")]
    NoSlack,
}

struct UnionFind(Vec<usize>);

impl UnionFind {
    fn find(&mut self, mut a: usize) -> usize {
        while self.0[a] != a {
            self.0[a] = self.0[self.0[a]];
            a = self.0[a];
        }
        a
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra] = rb;
        }
    }
}

/// The electrical node of each injection (generator, load, shunt): None when it is out of service
/// or on no busbar. `in_service_at` gives (in service, substation).
fn injection_nodes<T>(
    net: &Network,
    elements: &[T],
    bars: &[Busbar],
    in_service_at: impl Fn(&T) -> (bool, usize),
) -> Vec<Option<usize>> {
    assert_eq!(
        elements.len(),
        bars.len(),
        "topology does not match the network"
    );
    elements
        .iter()
        .zip(bars)
        .map(|(e, &bar)| match in_service_at(e) {
            (true, sub) => net.bus_index(sub, bar),
            (false, _) => None,
        })
        .collect()
}

impl BusModel {
    pub fn build(net: &Network, topo: &Topology) -> Result<BusModel, ModelError> {
        let n_sub = net.n_sub();
        let n_node = 2 * n_sub;
        let node = |sub: usize, bar: Busbar| net.bus_index(sub, bar);

        let branch_nodes: Vec<Option<(usize, usize)>> = net
            .branches
            .iter()
            .enumerate()
            .map(|(i, b)| {
                if !b.in_service {
                    return None;
                }
                match (
                    node(b.from_sub, topo.branch_or[i]),
                    node(b.to_sub, topo.branch_ex[i]),
                ) {
                    (Some(f), Some(t)) => Some((f, t)),
                    _ => None,
                }
            })
            .collect();
        let gen_node = injection_nodes(net, &net.gens, &topo.gens, |g| (g.in_service, g.sub));
        let load_node = injection_nodes(net, &net.loads, &topo.load, |l| (l.in_service, l.sub));
        let shunt_node = injection_nodes(net, &net.shunts, &topo.shunt, |s| (s.in_service, s.sub));
        let storage_node =
            injection_nodes(net, &net.storages, &topo.storage, |s| (s.in_service, s.sub));

        let slack_gen = net
            .gens
            .iter()
            .enumerate()
            .find(|(i, g)| g.is_slack && gen_node[*i].is_some())
            .map(|(i, _)| i)
            .ok_or(ModelError::NoSlack)?;
        let slack_node = gen_node[slack_gen].ok_or(ModelError::NoSlack)?;

        let mut uf = UnionFind((0..n_node).collect());
        let mut used = vec![false; n_node];
        for &(f, t) in branch_nodes.iter().flatten() {
            uf.union(f, t);
            used[f] = true;
            used[t] = true;
        }
        for &n in gen_node
            .iter()
            .chain(&load_node)
            .chain(&shunt_node)
            .chain(&storage_node)
            .flatten()
        {
            used[n] = true;
        }
        let main = uf.find(slack_node);
        let mut in_main = vec![false; n_node];
        let mut report = IslandReport::default();
        for n in 0..n_node {
            if !used[n] {
                continue;
            }
            if uf.find(n) == main {
                in_main[n] = true;
            } else {
                report.buses.push(n);
            }
        }
        if !report.buses.is_empty() {
            let outside = |n: &Option<usize>| n.is_some_and(|n| !in_main[n]);
            report.branches = indices(branch_nodes.iter().map(|b| b.map(|(f, _)| f)), outside);
            report.gens = indices(gen_node.iter().copied(), outside);
            report.loads = indices(load_node.iter().copied(), outside);
            report.shunts = indices(shunt_node.iter().copied(), outside);
            return Err(ModelError::Islanded(report));
        }

        // Compact order: substation by substation, busbar 1 before busbar 2. Moving a whole
        // substation to the other busbar then keeps the Ybus pattern (and its factorisation).
        let node_of_bus: Vec<usize> = (0..n_sub)
            .flat_map(|s| [s, s + n_sub])
            .filter(|&n| in_main[n])
            .collect();
        let mut bus_of_node = vec![None; n_node];
        for (b, &n) in node_of_bus.iter().enumerate() {
            bus_of_node[n] = Some(b);
        }
        let nb = node_of_bus.len();
        let compact = |n: Option<usize>| n.and_then(|n| bus_of_node[n]);
        let branch_buses: Vec<Option<(usize, usize)>> = branch_nodes
            .iter()
            .map(|b| b.map(|(f, t)| (bus_of_node[f].unwrap_or(0), bus_of_node[t].unwrap_or(0))))
            .collect();
        let gen_bus: Vec<Option<usize>> = gen_node.iter().map(|&n| compact(n)).collect();
        let load_bus: Vec<Option<usize>> = load_node.iter().map(|&n| compact(n)).collect();
        let shunt_bus: Vec<Option<usize>> = shunt_node.iter().map(|&n| compact(n)).collect();
        let storage_bus: Vec<Option<usize>> = storage_node.iter().map(|&n| compact(n)).collect();
        let vn_kv: Vec<f64> = node_of_bus
            .iter()
            .map(|&n| {
                let s = &net.substations[n % n_sub];
                if s.vn_known { s.vn_kv } else { f64::NAN }
            })
            .collect();

        let slack = bus_of_node[slack_node].ok_or(ModelError::NoSlack)?;
        let mut bus_type = vec![BusType::Pq; nb];
        let mut v_set = vec![1.0; nb];
        let mut v_given = vec![false; nb];
        for (i, g) in net.gens.iter().enumerate() {
            if let Some(b) = gen_bus[i]
                && g.voltage_control
            {
                if bus_type[b] == BusType::Pq {
                    bus_type[b] = BusType::Pv;
                }
                if !v_given[b] {
                    v_set[b] = g.v_pu;
                    v_given[b] = true;
                }
            }
        }
        // The slack's own setpoint wins at its bus.
        bus_type[slack] = BusType::Slack;
        v_set[slack] = net.gens[slack_gen].v_pu;
        let pvpq: Vec<usize> = (0..nb).filter(|&b| bus_type[b] != BusType::Slack).collect();
        let pq: Vec<usize> = (0..nb).filter(|&b| bus_type[b] == BusType::Pq).collect();

        let branch_y: Vec<[C; 4]> = net.branches.iter().map(|b| b.admittances()).collect();
        let ybus = assemble_ybus(net, nb, &branch_buses, &shunt_bus, &branch_y);
        Ok(BusModel {
            node_of_bus,
            bus_of_node,
            vn_kv,
            bus_type,
            slack,
            pvpq,
            pq,
            branch_buses,
            gen_bus,
            load_bus,
            shunt_bus,
            storage_bus,
            ybus,
            branch_y,
            v_set,
            slack_angle: net.reference_angle_deg.to_radians(),
            slack_gen,
        })
    }

    pub fn n_bus(&self) -> usize {
        self.node_of_bus.len()
    }

    /// Re-read the voltage setpoints and the reference angle (they change with every scenario
    /// row; the rest of the model depends only on the topology and the branch data).
    pub fn refresh_setpoints(&mut self, net: &Network) {
        self.v_set.iter_mut().for_each(|v| *v = 1.0);
        // The first voltage-controlling generator of a bus sets its voltage: in reverse order
        // it is the last to write.
        for (i, g) in net.gens.iter().enumerate().rev() {
            if let Some(b) = self.gen_bus[i]
                && g.voltage_control
            {
                self.v_set[b] = g.v_pu;
            }
        }
        self.v_set[self.slack] = net.gens[self.slack_gen].v_pu;
        self.slack_angle = net.reference_angle_deg.to_radians();
    }

    /// A fingerprint of everything besides the topology that the model is built from: element
    /// statuses and placement, branch and shunt parameters, generator roles.
    pub fn structure_fingerprint(net: &Network) -> u64 {
        // FNV-1a steps over 64-bit words: cheap, and collisions only cost a stale model if two
        // different structures hash alike, which the word-wise mixing makes negligible here.
        let mut h = crate::hash::Fnv1a::default();
        let mut mix = |w: u64| h.word(w);
        mix(net.substations.len() as u64);
        mix(net.base_mva.to_bits());
        for b in &net.branches {
            mix(((b.from_sub as u64) << 32) ^ (b.to_sub as u64) ^ (u64::from(b.in_service) << 63));
            for v in [b.r_pu, b.x_pu, b.b_pu, b.g_pu, b.tap, b.shift_deg] {
                mix(v.to_bits());
            }
        }
        for s in &net.shunts {
            mix((s.sub as u64) ^ (u64::from(s.in_service) << 63));
            mix(s.p_mw.to_bits());
            mix(s.q_mvar.to_bits());
        }
        for g in &net.gens {
            mix((g.sub as u64)
                ^ (u64::from(g.in_service) << 63)
                ^ (u64::from(g.voltage_control) << 62)
                ^ (u64::from(g.is_slack) << 61));
        }
        for l in &net.loads {
            mix((l.sub as u64) ^ (u64::from(l.in_service) << 63));
        }
        for s in &net.storages {
            mix((s.sub as u64) ^ (u64::from(s.in_service) << 62));
        }
        h.finish()
    }

    /// Specified complex injections per bus in pu (PV generators contribute P only; the slack's P
    /// is ignored by the solver).
    pub fn specified_injections(&self, net: &Network, sbus: &mut Vec<C>) {
        sbus.clear();
        sbus.resize(self.n_bus(), C::new(0.0, 0.0));
        let base = net.base_mva;
        for (i, g) in net.gens.iter().enumerate() {
            if let Some(b) = self.gen_bus[i] {
                let q = if self.bus_type[b] == BusType::Pq {
                    g.q_mvar
                } else {
                    0.0
                };
                sbus[b] += C::new(g.p_mw, q) / base;
            }
        }
        for (i, l) in net.loads.iter().enumerate() {
            if let Some(b) = self.load_bus[i] {
                sbus[b] -= C::new(l.p_mw, l.q_mvar) / base;
            }
        }
        for (i, s) in net.storages.iter().enumerate() {
            if let Some(b) = self.storage_bus[i] {
                sbus[b] -= C::new(s.p_mw, 0.0) / base;
            }
        }
    }
}

fn indices(
    items: impl Iterator<Item = Option<usize>>,
    pred: impl Fn(&Option<usize>) -> bool,
) -> Vec<usize> {
    items
        .enumerate()
        .filter(|(_, n)| pred(n))
        .map(|(i, _)| i)
        .collect()
}

/// Ybus in CSC form. Each column's entries are collected in a fixed order (the diagonal's zero,
/// then every branch's in branch order, then every shunt's), sorted stably by row and summed
/// per row in that order, into one flat buffer (a topology change builds a new Ybus).
fn assemble_ybus(
    net: &Network,
    nb: usize,
    branch_buses: &[Option<(usize, usize)>],
    shunt_bus: &[Option<usize>],
    branch_y: &[[C; 4]],
) -> CscComplex {
    let mut start = vec![1usize; nb + 1];
    for &(f, t) in branch_buses.iter().flatten() {
        start[f] += 2;
        start[t] += 2;
    }
    for &b in shunt_bus.iter().flatten() {
        start[b] += 1;
    }
    // Counts to offsets: start[c] = first slot of column c, start[nb] = all entries.
    let mut offset = 0;
    for s in start.iter_mut().take(nb) {
        let count = *s;
        *s = offset;
        offset += count;
    }
    start[nb] = offset;
    let mut entries = vec![(0usize, C::new(0.0, 0.0)); offset];
    let mut next = start[..nb].to_vec();
    let mut put = |col: usize, row: usize, v: C| {
        entries[next[col]] = (row, v);
        next[col] += 1;
    };
    for b in 0..nb {
        put(b, b, C::new(0.0, 0.0));
    }
    for (i, y) in branch_y.iter().enumerate() {
        let Some((f, t)) = branch_buses[i] else {
            continue;
        };
        let [yff, yft, ytf, ytt] = *y;
        put(f, f, yff);
        put(t, f, yft);
        put(f, t, ytf);
        put(t, t, ytt);
    }
    for (i, s) in net.shunts.iter().enumerate() {
        if let Some(b) = shunt_bus[i] {
            put(b, b, C::new(s.p_mw, -s.q_mvar) / net.base_mva);
        }
    }
    let mut col_ptr = Vec::with_capacity(nb + 1);
    let mut row_idx = Vec::with_capacity(offset);
    let mut values = Vec::with_capacity(offset);
    col_ptr.push(0);
    for c in 0..nb {
        let col = &mut entries[start[c]..start[c + 1]];
        col.sort_by_key(|&(r, _)| r);
        let first = row_idx.len();
        for &(r, v) in col.iter() {
            if row_idx.len() > first && row_idx.last() == Some(&r) {
                if let Some(last) = values.last_mut() {
                    *last += v;
                }
            } else {
                row_idx.push(r);
                values.push(v);
            }
        }
        col_ptr.push(row_idx.len());
    }
    CscComplex {
        n: nb,
        col_ptr,
        row_idx,
        values,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The previous assembly (one list per column), kept as the reference.
    fn assemble_ybus_by_column_lists(
        net: &Network,
        nb: usize,
        branch_buses: &[Option<(usize, usize)>],
        shunt_bus: &[Option<usize>],
        branch_y: &[[C; 4]],
    ) -> CscComplex {
        // Column lists of (row, value), merged per column.
        let mut cols: Vec<Vec<(usize, C)>> = vec![Vec::new(); nb];
        for b in 0..nb {
            cols[b].push((b, C::new(0.0, 0.0)));
        }
        for (i, y) in branch_y.iter().enumerate() {
            let Some((f, t)) = branch_buses[i] else {
                continue;
            };
            let [yff, yft, ytf, ytt] = *y;
            cols[f].push((f, yff));
            cols[t].push((f, yft));
            cols[f].push((t, ytf));
            cols[t].push((t, ytt));
        }
        for (i, s) in net.shunts.iter().enumerate() {
            if let Some(b) = shunt_bus[i] {
                cols[b].push((b, C::new(s.p_mw, -s.q_mvar) / net.base_mva));
            }
        }
        let mut col_ptr = Vec::with_capacity(nb + 1);
        let mut row_idx = Vec::new();
        let mut values = Vec::new();
        col_ptr.push(0);
        for col in &mut cols {
            col.sort_by_key(|&(r, _)| r);
            for &(r, v) in col.iter() {
                if row_idx.len() > *col_ptr.last().unwrap_or(&0) && row_idx.last() == Some(&r) {
                    if let Some(last) = values.last_mut() {
                        *last += v;
                    }
                } else {
                    row_idx.push(r);
                    values.push(v);
                }
            }
            col_ptr.push(row_idx.len());
        }
        CscComplex {
            n: nb,
            col_ptr,
            row_idx,
            values,
        }
    }

    /// The flat assembly gives the column-list assembly's Ybus bit for bit (same entries, same
    /// order of summation), for every unitary topology of the sandbox grid's substations.
    #[test]
    fn flat_ybus_assembly_is_bit_identical() {
        let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data");
        let ds = crate::grid::grid2op::load(&root.join("l2rpn_case14_sandbox")).expect("dataset");
        let env = crate::env::Env::new(ds).expect("env");
        let net = &env.base;
        let mut checked = 0;
        for sub in 0..env.layout.n_sub {
            for buses in crate::env::action_table::unitary_topologies(&env.layout, sub, true) {
                let mut topo = net.initial_topology.clone();
                for (k, p) in env.layout.sub_positions(sub).enumerate() {
                    let bar = if buses[k] == 2 {
                        Busbar::Two
                    } else {
                        Busbar::One
                    };
                    match env.layout.element_at[p] {
                        crate::grid::SubElement::BranchOr(l) => topo.branch_or[l] = bar,
                        crate::grid::SubElement::BranchEx(l) => topo.branch_ex[l] = bar,
                        crate::grid::SubElement::Gen(g) => topo.gens[g] = bar,
                        crate::grid::SubElement::Load(l) => topo.load[l] = bar,
                        crate::grid::SubElement::Storage(k) => topo.storage[k] = bar,
                    }
                }
                let Ok(model) = BusModel::build(net, &topo) else {
                    continue;
                };
                let nb = model.n_bus();
                let want = assemble_ybus_by_column_lists(
                    net,
                    nb,
                    &model.branch_buses,
                    &model.shunt_bus,
                    &model.branch_y,
                );
                assert_eq!(
                    model.ybus.col_ptr, want.col_ptr,
                    "substation {sub} {buses:?}"
                );
                assert_eq!(
                    model.ybus.row_idx, want.row_idx,
                    "substation {sub} {buses:?}"
                );
                let bits = |v: &[C]| {
                    v.iter()
                        .map(|c| (c.re.to_bits(), c.im.to_bits()))
                        .collect::<Vec<_>>()
                };
                assert_eq!(
                    bits(&model.ybus.values),
                    bits(&want.values),
                    "substation {sub} {buses:?}"
                );
                checked += 1;
            }
        }
        assert!(checked > 100, "only {checked} topologies built");
    }
}
