//! The network model: substations with two busbars each, branches (lines and transformers in the
//! MATPOWER π convention), generators, loads, shunts and storage units, plus the per-element topology (which busbar
//! each element end sits on). Loaders for grid2op dataset folders and MATPOWER `.m` cases live in
//! the submodules; the power flow (`crate::powerflow`) only reads this model.

pub mod config_py;
pub mod dataset_features;
pub mod generated_maintenance;
pub mod grid2op;
pub mod matpower;
mod pandapower;
pub mod storage_charac;

use std::fmt;

/// Which busbar of its substation an element end sits on. `Disconnected` removes it from the grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Busbar {
    Disconnected,
    One,
    Two,
}

impl Busbar {
    /// grid2op's topo_vect value: 1, 2 or -1.
    pub fn to_topo(self) -> i32 {
        match self {
            Busbar::Disconnected => -1,
            Busbar::One => 1,
            Busbar::Two => 2,
        }
    }

    /// Parse a grid2op topo_vect value (1, 2, -1).
    pub fn from_topo(value: i32) -> Option<Busbar> {
        match value {
            1 => Some(Busbar::One),
            2 => Some(Busbar::Two),
            -1 => Some(Busbar::Disconnected),
            _ => None,
        }
    }
}

#[derive(Debug, PartialEq)]
pub struct Substation {
    pub name: String,
    /// Nominal voltage of both busbars (kV); the per-unit voltage base.
    pub vn_kv: f64,
    /// False when the data give no base voltage (MATPOWER BASE_KV = 0): per-unit results stay
    /// valid, but voltages in kV and currents in A are unknown (reported as null).
    pub vn_known: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BranchKind {
    Line,
    Transformer,
}

/// A π-model branch in per unit on the system base (MATPOWER convention): with ys = 1/(r + jx),
/// Yff = (ys + (g + jb)/2)/τ², Yft = −ys/(τ e^{−jφ}), Ytf = −ys/(τ e^{jφ}), Ytt = ys + (g + jb)/2.
/// The tap τ and shift φ sit on the origin side.
#[derive(Debug, PartialEq)]
pub struct Branch {
    pub name: String,
    pub kind: BranchKind,
    pub from_sub: usize,
    pub to_sub: usize,
    pub r_pu: f64,
    pub x_pu: f64,
    /// Total shunt susceptance (split half on each side).
    pub b_pu: f64,
    /// Total shunt conductance (split half on each side).
    pub g_pu: f64,
    pub tap: f64,
    pub shift_deg: f64,
    /// Thermal limit in A on the origin side, when the data define one.
    pub thermal_limit_a: Option<f64>,
    pub in_service: bool,
}

impl Branch {
    /// The four entries of the branch admittance matrix (Yff, Yft, Ytf, Ytt).
    pub fn admittances(&self) -> [num_complex::Complex64; 4] {
        use num_complex::Complex64 as C;
        let ys = C::new(1.0, 0.0) / C::new(self.r_pu, self.x_pu);
        let half_shunt = C::new(self.g_pu, self.b_pu) * 0.5;
        let tap = C::from_polar(self.tap, self.shift_deg.to_radians());
        let ytt = ys + half_shunt;
        let yff = ytt / (self.tap * self.tap);
        let yft = -ys / tap.conj();
        let ytf = -ys / tap;
        [yff, yft, ytf, ytt]
    }
}

#[derive(Debug, PartialEq)]
pub struct Generator {
    pub name: String,
    pub sub: usize,
    /// Active power setpoint (MW, production positive).
    pub p_mw: f64,
    /// Reactive injection (MVAr) used only when the generator does not control voltage.
    pub q_mvar: f64,
    /// Voltage setpoint (pu of the bus nominal voltage).
    pub v_pu: f64,
    /// Whether the generator holds its bus voltage (PV). MATPOWER generators on PQ buses do not.
    pub voltage_control: bool,
    pub is_slack: bool,
    pub pmin_mw: f64,
    pub pmax_mw: f64,
    pub qmin_mvar: f64,
    pub qmax_mvar: f64,
    pub in_service: bool,
}

#[derive(Debug, PartialEq)]
pub struct Load {
    pub name: String,
    pub sub: usize,
    /// Consumption (MW), positive when drawing power.
    pub p_mw: f64,
    pub q_mvar: f64,
    pub in_service: bool,
}

/// A storage unit (grid2op's `storage`): an element of its substation's topology whose active
/// power is a consumption (MW, positive when charging, negative when discharging), no reactive
/// power. Its energy and limits live with the environment (`env::storage`).
#[derive(Debug, PartialEq)]
pub struct Storage {
    pub name: String,
    pub sub: usize,
    pub p_mw: f64,
    pub in_service: bool,
}

/// A constant-admittance shunt, given by what it consumes at 1 pu (pandapower convention:
/// `q_mvar > 0` absorbs reactive power).
#[derive(Debug, PartialEq)]
pub struct Shunt {
    pub name: String,
    pub sub: usize,
    pub p_mw: f64,
    pub q_mvar: f64,
    pub in_service: bool,
}

/// Where every element end sits. Index `i` of each vector is element `i` of the network.
#[derive(Debug, Default, PartialEq, Eq, Hash)]
pub struct Topology {
    pub branch_or: Vec<Busbar>,
    pub branch_ex: Vec<Busbar>,
    pub gens: Vec<Busbar>,
    pub load: Vec<Busbar>,
    pub shunt: Vec<Busbar>,
    pub storage: Vec<Busbar>,
}

/// One element of a substation, in grid2op's local order (line origins and extremities by line id,
/// then generators, then loads, then storage units; shunts are not part of topo_vect).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SubElement {
    BranchOr(usize),
    BranchEx(usize),
    Gen(usize),
    Load(usize),
    Storage(usize),
}

#[derive(Debug, PartialEq)]
pub struct Network {
    pub name: String,
    pub base_mva: f64,
    pub substations: Vec<Substation>,
    pub branches: Vec<Branch>,
    pub gens: Vec<Generator>,
    pub loads: Vec<Load>,
    pub shunts: Vec<Shunt>,
    pub storages: Vec<Storage>,
    /// Topology on load: everything in service on busbar 1.
    pub initial_topology: Topology,
    /// Voltage angle of the slack bus (degrees); 0 for grid2op grids, the case's value for MATPOWER.
    pub reference_angle_deg: f64,
    /// Voltages stored in the case file per substation (|V| pu, angle deg), when it has them.
    pub case_voltages: Option<Vec<(f64, f64)>>,
}

/// A load-time error that names what is wrong and where.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    #[error("{path}: {error}")]
    Io {
        path: String,
        /// Not marked as the error's source: the message already includes it.
        error: std::io::Error,
    },
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
}

impl GridError {
    pub fn invalid(path: impl fmt::Display, message: impl Into<String>) -> GridError {
        GridError::Invalid {
            path: path.to_string(),
            message: message.into(),
        }
    }
}

impl Network {
    pub fn n_sub(&self) -> usize {
        self.substations.len()
    }

    /// The powerline (line or transformer) with this name.
    pub fn branch_index(&self, name: &str) -> Option<usize> {
        self.branches.iter().position(|b| b.name == name)
    }

    /// The electrical bus of busbar `bar` of substation `sub` (grid2op numbering: busbar 2 of sub s is
    /// bus s + n_sub).
    pub fn bus_index(&self, sub: usize, bar: Busbar) -> Option<usize> {
        match bar {
            Busbar::Disconnected => None,
            Busbar::One => Some(sub),
            Busbar::Two => Some(sub + self.n_sub()),
        }
    }

    /// Elements of substation `sub` in grid2op's local order.
    pub fn sub_elements(&self, sub: usize) -> Vec<SubElement> {
        let mut out = Vec::new();
        for (i, b) in self.branches.iter().enumerate() {
            if b.from_sub == sub {
                out.push(SubElement::BranchOr(i));
            }
            if b.to_sub == sub {
                out.push(SubElement::BranchEx(i));
            }
        }
        out.extend(
            self.gens
                .iter()
                .enumerate()
                .filter(|(_, g)| g.sub == sub)
                .map(|(i, _)| SubElement::Gen(i)),
        );
        out.extend(
            self.loads
                .iter()
                .enumerate()
                .filter(|(_, l)| l.sub == sub)
                .map(|(i, _)| SubElement::Load(i)),
        );
        out.extend(
            self.storages
                .iter()
                .enumerate()
                .filter(|(_, s)| s.sub == sub)
                .map(|(i, _)| SubElement::Storage(i)),
        );
        out
    }

    /// Topology with every in-service element on busbar 1 and out-of-service ones disconnected.
    pub fn default_topology(&self) -> Topology {
        let bar = |on: bool| {
            if on {
                Busbar::One
            } else {
                Busbar::Disconnected
            }
        };
        Topology {
            branch_or: self.branches.iter().map(|b| bar(b.in_service)).collect(),
            branch_ex: self.branches.iter().map(|b| bar(b.in_service)).collect(),
            gens: self.gens.iter().map(|g| bar(g.in_service)).collect(),
            load: self.loads.iter().map(|l| bar(l.in_service)).collect(),
            shunt: self.shunts.iter().map(|s| bar(s.in_service)).collect(),
            storage: self.storages.iter().map(|s| bar(s.in_service)).collect(),
        }
    }

    /// Put the elements of substation `sub` on the busbars given in grid2op's local order.
    pub fn set_substation_topology(
        &self,
        topo: &mut Topology,
        sub: usize,
        local: &[Busbar],
    ) -> Result<(), String> {
        let elements = self.sub_elements(sub);
        if elements.len() != local.len() {
            return Err(format!(
                "substation {sub} has {} elements, the topology gives {}",
                elements.len(),
                local.len()
            ));
        }
        for (el, &bar) in elements.iter().zip(local) {
            match *el {
                SubElement::BranchOr(i) => topo.branch_or[i] = bar,
                SubElement::BranchEx(i) => topo.branch_ex[i] = bar,
                SubElement::Gen(i) => topo.gens[i] = bar,
                SubElement::Load(i) => topo.load[i] = bar,
                SubElement::Storage(i) => topo.storage[i] = bar,
            }
        }
        Ok(())
    }

    /// Check internal consistency (indices in range, finite numbers). Loaders call it last.
    pub fn validate(&self, path: &str) -> Result<(), GridError> {
        let n_sub = self.n_sub();
        let bad = |what: String| Err(GridError::invalid(path, what));
        if !(self.base_mva.is_finite() && self.base_mva > 0.0) {
            return bad(format!("base MVA must be positive, got {}", self.base_mva));
        }
        for (i, s) in self.substations.iter().enumerate() {
            if !(s.vn_kv.is_finite() && s.vn_kv > 0.0) {
                return bad(format!(
                    "bus {i} ({}): nominal voltage {} kV",
                    s.name, s.vn_kv
                ));
            }
        }
        for (i, b) in self.branches.iter().enumerate() {
            if b.from_sub >= n_sub || b.to_sub >= n_sub {
                return bad(format!(
                    "branch {i} ({}): bus index {}/{} does not exist ({} buses)",
                    b.name, b.from_sub, b.to_sub, n_sub
                ));
            }
            let nums = [b.r_pu, b.x_pu, b.b_pu, b.g_pu, b.tap, b.shift_deg];
            if nums.iter().any(|v| !v.is_finite()) || b.tap == 0.0 {
                return bad(format!(
                    "branch {i} ({}): non-finite or zero-tap parameters",
                    b.name
                ));
            }
            if b.in_service && b.r_pu == 0.0 && b.x_pu == 0.0 {
                return bad(format!("branch {i} ({}): zero impedance", b.name));
            }
        }
        for (i, g) in self.gens.iter().enumerate() {
            if g.sub >= n_sub {
                return bad(format!(
                    "generator {i} ({}): bus index {} does not exist",
                    g.name, g.sub
                ));
            }
            if [g.p_mw, g.q_mvar, g.v_pu].iter().any(|v| !v.is_finite()) {
                return bad(format!("generator {i} ({}): non-finite setpoint", g.name));
            }
        }
        for (i, l) in self.loads.iter().enumerate() {
            if l.sub >= n_sub {
                return bad(format!(
                    "load {i} ({}): bus index {} does not exist",
                    l.name, l.sub
                ));
            }
            if !(l.p_mw.is_finite() && l.q_mvar.is_finite()) {
                return bad(format!("load {i} ({}): non-finite injection", l.name));
            }
        }
        for (i, s) in self.shunts.iter().enumerate() {
            if s.sub >= n_sub {
                return bad(format!(
                    "shunt {i} ({}): bus index {} does not exist",
                    s.name, s.sub
                ));
            }
            if !(s.p_mw.is_finite() && s.q_mvar.is_finite()) {
                return bad(format!("shunt {i} ({}): non-finite value", s.name));
            }
        }
        for (i, s) in self.storages.iter().enumerate() {
            if s.sub >= n_sub {
                return bad(format!(
                    "storage {i} ({}): bus index {} does not exist",
                    s.name, s.sub
                ));
            }
            if !s.p_mw.is_finite() {
                return bad(format!("storage {i} ({}): non-finite power", s.name));
            }
        }
        if !self.gens.iter().any(|g| g.is_slack && g.in_service) {
            return bad("no in-service slack generator".to_string());
        }
        Ok(())
    }
}

clone_reusing!(Substation {
    name,
    vn_kv,
    vn_known
});
clone_reusing!(Branch {
    name,
    kind,
    from_sub,
    to_sub,
    r_pu,
    x_pu,
    b_pu,
    g_pu,
    tap,
    shift_deg,
    thermal_limit_a,
    in_service,
});
clone_reusing!(Generator {
    name,
    sub,
    p_mw,
    q_mvar,
    v_pu,
    voltage_control,
    is_slack,
    pmin_mw,
    pmax_mw,
    qmin_mvar,
    qmax_mvar,
    in_service,
});
clone_reusing!(Load {
    name,
    sub,
    p_mw,
    q_mvar,
    in_service,
});
clone_reusing!(Shunt {
    name,
    sub,
    p_mw,
    q_mvar,
    in_service,
});
clone_reusing!(Storage {
    name,
    sub,
    p_mw,
    in_service,
});
clone_reusing!(Topology {
    branch_or,
    branch_ex,
    gens,
    load,
    shunt,
    storage,
});
clone_reusing!(Network {
    name,
    base_mva,
    substations,
    branches,
    gens,
    loads,
    shunts,
    storages,
    initial_topology,
    reference_angle_deg,
    case_voltages,
});
