//! grid2op dataset folders: `grid.json` (pandapower), `config.py` (thermal limits),
//! `prods_charac.csv` (generator characteristics), `storage_units_charac.csv` and `chronics/`.
//! Element order and names follow grid2op's PandaPowerBackend: lines then transformers as
//! "powerlines", generators in table order, the generator flagged `slack` (or an ext_grid) as
//! slack; busbar 2 of sub s is bus s + n_sub.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::pandapower::PandapowerNet;
use super::storage_charac::StorageCharacteristics;
use super::{Branch, BranchKind, Generator, GridError, Load, Network, Shunt, Storage, Substation};
use crate::env::chronics;

/// Generator data that grid2op reads from `prods_charac.csv`.
#[derive(Debug, PartialEq)]
pub struct GenCharacteristics {
    pub name: String,
    pub kind: String,
    pub pmin_mw: f64,
    pub pmax_mw: f64,
    pub max_ramp_up: f64,
    pub max_ramp_down: f64,
    pub min_up_time: f64,
    pub min_down_time: f64,
    pub marginal_cost: f64,
    pub startup_cost: f64,
    pub shutdown_cost: f64,
}

clone_reusing!(GenCharacteristics {
    name,
    kind,
    pmin_mw,
    pmax_mw,
    max_ramp_up,
    max_ramp_down,
    min_up_time,
    min_down_time,
    marginal_cost,
    startup_cost,
    shutdown_cost,
});

impl GenCharacteristics {
    pub fn redispatchable(&self) -> bool {
        matches!(self.kind.as_str(), "thermal" | "nuclear" | "hydro")
    }
    pub fn renewable(&self) -> bool {
        matches!(self.kind.as_str(), "wind" | "solar")
    }
}

/// A loaded grid2op dataset.
#[derive(Clone, Debug)]
pub struct Dataset {
    pub dir: PathBuf,
    pub network: Network,
    pub gen_characteristics: Vec<GenCharacteristics>,
    /// From `storage_units_charac.csv`, in the network's storage order (empty without storage).
    pub storage_characteristics: Vec<StorageCharacteristics>,
    /// Scenario folders under `chronics/`, sorted by name (grid2op's order).
    pub chronics: Vec<PathBuf>,
}

/// Whether `path` looks like a grid2op dataset folder.
pub fn is_dataset(path: &Path) -> bool {
    path.is_dir() && path.join("grid.json").is_file()
}

/// Where the powerlines' thermal limits (the denominators of every rho) come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ThermalLimitSource {
    /// The `"thermal_limits"` list of the dataset's `config.py`, as every grid2op dataset has
    /// it. A folder without `config.py` (grid2op refuses it too) or whose `config.py` has no
    /// such list is refused: grid.json's own ratings are not operating limits (on the case14
    /// datasets they are 40 to 1000 times higher, so rho would read near 0 on an overloaded grid).
    #[default]
    ConfigPy,
    /// Opt-in: `config.py`'s list when it has one, else grid.json's ratings (`max_i_ka` of the
    /// lines, `sn_mva / (√3 · vn_hv_kv)` of the transformers) — what grid2op's PandaPowerBackend
    /// uses when `config.py` has no `"thermal_limits"`. Logs a warning when it falls back.
    GridJsonFallback,
}

/// How [`load_with`] reads a dataset folder.
#[derive(Clone, Copy, Debug, Default)]
pub struct LoadOptions {
    pub thermal_limits: ThermalLimitSource,
}

/// Load a dataset folder; its thermal limits must come from `config.py` ([`ThermalLimitSource::ConfigPy`]).
pub fn load(dir: &Path) -> Result<Dataset, GridError> {
    load_with(dir, &LoadOptions::default())
}

/// The thermal limits of `config.py` applied to `network`'s powerlines (or, where `source`
/// allows it, grid.json's ratings kept with a warning).
fn apply_thermal_limits(
    dir: &Path,
    network: &mut Network,
    source: ThermalLimitSource,
) -> Result<(), GridError> {
    let config = dir.join("config.py");
    let cfg_shown = config.display().to_string();
    let limits = super::dataset_features::thermal_limits(dir)?;
    let Some(limits) = limits else {
        let missing = if config.is_file() {
            "config.py has no \"thermal_limits\" list"
        } else {
            "no config.py"
        };
        if source == ThermalLimitSource::GridJsonFallback {
            tracing::warn!(
                "{}: {missing}: the thermal limits are grid.json's ratings (max_i_ka of the lines, \
                 sn_mva of the transformers), as grid2op's PandaPowerBackend uses them",
                dir.display()
            );
            return Ok(());
        }
        return Err(GridError::invalid(
            dir.display(),
            format!(
                "{missing}, so the powerlines have no thermal limits (grid.json's ratings are not \
                 operating limits: rho would be far too small); add `\"thermal_limits\": [...]` \
                 with {} values in A (lines then transformers, grid2op's powerline order) to the \
                 dataset's config.py",
                network.branches.len()
            ),
        ));
    };
    if limits.len() != network.branches.len() {
        return Err(GridError::invalid(
            &cfg_shown,
            format!(
                "thermal_limits has {} values for {} powerlines",
                limits.len(),
                network.branches.len()
            ),
        ));
    }
    for (b, l) in network.branches.iter_mut().zip(limits) {
        b.thermal_limit_a = Some(l);
    }
    Ok(())
}

/// Load a dataset folder with explicit options (see [`LoadOptions`]).
pub fn load_with(dir: &Path, options: &LoadOptions) -> Result<Dataset, GridError> {
    super::dataset_features::check(dir)?;
    let grid_path = dir.join("grid.json");
    let shown = grid_path.display().to_string();
    let text = std::fs::read_to_string(&grid_path).map_err(|source| GridError::Io {
        path: shown.clone(),
        error: source,
    })?;
    let mut network = from_pandapower(&text, &shown)?;
    network.name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "grid".to_string());

    apply_thermal_limits(dir, &mut network, options.thermal_limits)?;

    let charac_path = dir.join("prods_charac.csv");
    let gen_characteristics = if charac_path.is_file() {
        let chars = read_prods_charac(&charac_path, &network)?;
        for (g, c) in network.gens.iter_mut().zip(&chars) {
            g.pmin_mw = c.pmin_mw;
            g.pmax_mw = c.pmax_mw;
        }
        chars
    } else {
        Vec::new()
    };

    let storage_characteristics = super::storage_charac::read(dir, &network)?;

    // No chronics/ is allowed (a grid without scenarios still gives power flows and a daemon);
    // the commands that need scenarios refuse it with `no_chronics`. One that cannot be read is
    // an error here.
    let chronics_dir = dir.join("chronics");
    let mut chronics: Vec<PathBuf> = match std::fs::read_dir(&chronics_dir) {
        Ok(entries) => entries
            .map(|e| {
                e.map(|e| e.path()).map_err(|source| GridError::Io {
                    path: chronics_dir.display().to_string(),
                    error: source,
                })
            })
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .filter(|p| p.is_dir())
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(source) => {
            return Err(GridError::Io {
                path: chronics_dir.display().to_string(),
                error: source,
            });
        }
    };
    chronics.sort();
    network.validate(&shown)?;
    Ok(Dataset {
        dir: dir.to_path_buf(),
        network,
        gen_characteristics,
        storage_characteristics,
        chronics,
    })
}

/// The error for a dataset folder without scenarios, for the commands that need them: names
/// its `chronics/` folder and whether it is missing or empty.
pub fn no_chronics(dir: &Path) -> GridError {
    let chronics = dir.join("chronics");
    let what = if chronics.is_dir() {
        "has no scenario folders"
    } else if chronics.exists() {
        "is not a folder"
    } else {
        "is missing"
    };
    GridError::invalid(
        chronics.display(),
        format!(
            "{what}: this command needs the dataset's scenarios (one folder per scenario under \
             chronics/, each with load_p, load_q and prod_p tables)"
        ),
    )
}

/// The injections of one chronic row, in the network's element order.
#[derive(Clone, Debug, PartialEq)]
pub struct Injections {
    pub load_p: Vec<f64>,
    pub load_q: Vec<f64>,
    pub prod_p: Vec<f64>,
    /// Voltage setpoints in kV, when the chronic has `prod_v`.
    pub prod_v_kv: Option<Vec<f64>>,
}

impl Injections {
    /// Read row `row` of a scenario folder.
    pub fn read(chronic: &Path, net: &Network, row: usize) -> Result<Injections, GridError> {
        let table = |stem: &str, required: bool| -> Result<Option<chronics::Table>, GridError> {
            match chronics::find_table(chronic, stem) {
                Some(p) => chronics::read_table(&p, Some(row.saturating_add(1))).map(Some),
                None if required => Err(GridError::invalid(
                    chronic.display().to_string(),
                    format!("missing {stem}.csv or {stem}.csv.bz2"),
                )),
                None => Ok(None),
            }
        };
        let load_names: Vec<String> = net.loads.iter().map(|l| l.name.clone()).collect();
        let gen_names: Vec<String> = net.gens.iter().map(|g| g.name.clone()).collect();
        let pick = |t: &chronics::Table, names: &[String], stem: &str| {
            t.row_by_names(row, names, stem).map_err(|m| {
                GridError::invalid(
                    chronic.join(format!("{stem}.csv*")).display().to_string(),
                    m,
                )
            })
        };
        let lp = table("load_p", true)?;
        let lq = table("load_q", true)?;
        let pp = table("prod_p", true)?;
        let pv = table("prod_v", false)?;
        let (Some(lp), Some(lq), Some(pp)) = (lp, lq, pp) else {
            return Err(GridError::invalid(
                chronic.display().to_string(),
                "missing chronics tables",
            ));
        };
        Ok(Injections {
            load_p: pick(&lp, &load_names, "load_p")?,
            load_q: pick(&lq, &load_names, "load_q")?,
            prod_p: pick(&pp, &gen_names, "prod_p")?,
            prod_v_kv: match pv {
                Some(t) => Some(pick(&t, &gen_names, "prod_v")?),
                None => None,
            },
        })
    }

    /// Set the network's load and generator setpoints from these injections.
    pub fn apply(&self, net: &mut Network) {
        for (l, (&p, &q)) in net
            .loads
            .iter_mut()
            .zip(self.load_p.iter().zip(&self.load_q))
        {
            l.p_mw = p;
            l.q_mvar = q;
        }
        for (g, &p) in net.gens.iter_mut().zip(&self.prod_p) {
            g.p_mw = p;
        }
        if let Some(v) = &self.prod_v_kv {
            for (g, &kv) in net.gens.iter_mut().zip(v) {
                g.v_pu = kv / net.substations[g.sub].vn_kv;
            }
        }
    }
}

/// A transformer's magnetising branch (iron losses `pfe_kw`, no-load current `i0_percent`) in
/// the π model, as lightsim2grid's pandapower-2 converter builds it (`get_trafo_param_pp2`):
/// pandapower's admittance `y = −j·pfe/S − sign(i0)·√((i0/100·Sn)² − pfe²)/S` (system base S,
/// transformer rating Sn, MW) over the square of the LV tap, then the T model (half the series
/// impedance on each side of `y`) turned into its π equivalent. Returns (r, x, g, b) in pu; the
/// series impedance is unchanged without a magnetising branch.
#[allow(clippy::too_many_arguments)]
fn magnetising(
    r: f64,
    x: f64,
    pfe_kw: f64,
    i0_percent: f64,
    sn_trafo: f64,
    sn: f64,
    lv_tap_sq: f64,
    parallel: f64,
) -> (f64, f64, f64, f64) {
    use num_complex::Complex64 as C;
    let pfe = pfe_kw * 1e-3;
    let b_real = pfe / sn;
    let b_img = ((i0_percent * 0.01 * sn_trafo).powi(2) - pfe * pfe)
        .max(0.0)
        .sqrt()
        / sn;
    let sign = if i0_percent > 0.0 {
        1.0
    } else if i0_percent < 0.0 {
        -1.0
    } else {
        0.0
    };
    let y = (C::new(-b_img * sign, -b_real) / lv_tap_sq) * parallel;
    if y == C::new(0.0, 0.0) {
        return (r, x, 0.0, 0.0);
    }
    let za = C::new(r, x) * 0.5;
    let zc = -C::i() / y;
    let z_sum = za * za + za * zc * 2.0;
    let zab = z_sum / zc;
    let zbc = z_sum / za;
    let h = C::new(2.0, 0.0) / zbc;
    (zab.re, zab.im, h.re, h.im)
}

/// Build the network from a pandapower JSON text with pandapower's per-unit conversion.
pub fn from_pandapower(text: &str, path: &str) -> Result<Network, GridError> {
    let pp = PandapowerNet::parse(text, path)?;
    let sn = pp.sn_mva;
    let bus = pp.table("bus")?;
    if bus.is_empty() {
        return Err(GridError::invalid(path, "table \"bus\" is empty"));
    }
    let mut lookup = HashMap::new();
    let mut substations = Vec::with_capacity(bus.len());
    for r in 0..bus.len() {
        lookup.insert(bus.index[r], r);
        substations.push(Substation {
            name: format!("sub_{}", bus.index[r]),
            vn_kv: bus.f64(r, "vn_kv")?,
            vn_known: true,
        });
        if !bus.bool_or(r, "in_service", true)? {
            return Err(GridError::invalid(
                path,
                format!(
                    "table \"bus\" row {}: out-of-service buses are not supported",
                    bus.index[r]
                ),
            ));
        }
    }

    let mut branches = Vec::new();
    let line = pp.table("line")?;
    // grid2op (PandaPowerBackend) takes the powerline names from the table when every row has one.
    let line_names = line.all_names();
    for r in 0..line.len() {
        let from = line.bus(r, "from_bus", &lookup)?;
        let to = line.bus(r, "to_bus", &lookup)?;
        let length = line.f64(r, "length_km")?;
        let parallel = line.f64_or(r, "parallel", 1.0)?;
        let vn = substations[from].vn_kv;
        let z_base = vn * vn / sn;
        let omega = 2.0 * std::f64::consts::PI * pp.f_hz;
        let max_i_ka = line.f64_or(r, "max_i_ka", f64::NAN)?;
        branches.push(Branch {
            // Otherwise "{from_bus}_{to_bus}_{id}" with pandapower bus indices.
            name: match &line_names {
                Some(names) => names[r].clone(),
                None => format!("{}_{}_{}", bus.index[from], bus.index[to], r),
            },
            kind: BranchKind::Line,
            from_sub: from,
            to_sub: to,
            r_pu: line.f64(r, "r_ohm_per_km")? * length / parallel / z_base,
            x_pu: line.f64(r, "x_ohm_per_km")? * length / parallel / z_base,
            b_pu: omega * line.f64_or(r, "c_nf_per_km", 0.0)? * 1e-9 * length * parallel * z_base,
            g_pu: line.f64_or(r, "g_us_per_km", 0.0)? * 1e-6 * length * parallel * z_base,
            tap: 1.0,
            shift_deg: 0.0,
            thermal_limit_a: max_i_ka.is_finite().then_some(max_i_ka * 1000.0),
            in_service: line.bool_or(r, "in_service", true)?,
        });
    }
    let n_line = line.len();
    let trafo = pp.table("trafo")?;
    let trafo_names = trafo.all_names();
    for r in 0..trafo.len() {
        let hv = trafo.bus(r, "hv_bus", &lookup)?;
        let lv = trafo.bus(r, "lv_bus", &lookup)?;
        let mut vn_hv = trafo.f64(r, "vn_hv_kv")?;
        let mut vn_lv = trafo.f64(r, "vn_lv_kv")?;
        let mut shift = trafo.f64_or(r, "shift_degree", 0.0)?;
        let tap_pos = trafo.f64_or(r, "tap_pos", f64::NAN)?;
        let tap_neutral = trafo.f64_or(r, "tap_neutral", f64::NAN)?;
        let step_percent = trafo.f64_or(r, "tap_step_percent", 0.0)?;
        let step_degree = trafo.f64_or(r, "tap_step_degree", 0.0)?;
        let side = trafo.str(r, "tap_side");
        let diff = if tap_pos.is_finite() && tap_neutral.is_finite() {
            tap_pos - tap_neutral
        } else {
            0.0
        };
        if diff != 0.0 {
            let phase_shifter = trafo.bool_or(r, "tap_phase_shifter", false)?;
            if step_degree != 0.0 && (step_percent != 0.0 || !phase_shifter) {
                return Err(GridError::invalid(
                    path,
                    format!(
                        "table \"trafo\" row {}: tap changers with both tap_step_percent and \
                         tap_step_degree are not supported",
                        trafo.index[r]
                    ),
                ));
            }
            let factor = 1.0 + diff * step_percent / 100.0;
            match side.as_deref() {
                Some("hv") => {
                    vn_hv *= factor;
                    shift += diff * step_degree;
                }
                Some("lv") => {
                    vn_lv *= factor;
                    shift -= diff * step_degree;
                }
                _ => {
                    return Err(GridError::invalid(
                        path,
                        format!(
                            "table \"trafo\" row {}: tap_pos differs from tap_neutral but tap_side is \
                             not \"hv\" or \"lv\"",
                            trafo.index[r]
                        ),
                    ));
                }
            }
        }
        let sn_trafo = trafo.f64(r, "sn_mva")?;
        let parallel = trafo.f64_or(r, "parallel", 1.0)?;
        let vk = trafo.f64(r, "vk_percent")?;
        let vkr = trafo.f64_or(r, "vkr_percent", 0.0)?;
        let bus_hv = substations[hv].vn_kv;
        let bus_lv = substations[lv].vn_kv;
        // pandapower: impedance on the LV side, scaled to the LV bus voltage and system base.
        let tap_lv = (vn_lv / bus_lv).powi(2) * sn;
        let z = vk / 100.0 / sn_trafo * tap_lv / parallel;
        let rr = vkr / 100.0 / sn_trafo * tap_lv / parallel;
        let x = z.signum() * (z * z - rr * rr).max(0.0).sqrt();
        let lv_tap_sq = (vn_lv / trafo.f64(r, "vn_lv_kv")?).powi(2);
        let (rr, x, g_pu, b_pu) = magnetising(
            rr,
            x,
            trafo.f64_or(r, "pfe_kw", 0.0)?,
            trafo.f64_or(r, "i0_percent", 0.0)?,
            sn_trafo,
            sn,
            lv_tap_sq,
            parallel,
        );
        let ratio = (vn_hv / vn_lv) / (bus_hv / bus_lv);
        let mut names = [bus.index[hv].to_string(), bus.index[lv].to_string()];
        names.sort();
        branches.push(Branch {
            name: match &trafo_names {
                Some(given) => given[r].clone(),
                None => format!("{}_{}_{}", names[0], names[1], r + n_line),
            },
            kind: BranchKind::Transformer,
            from_sub: hv,
            to_sub: lv,
            r_pu: rr,
            x_pu: x,
            b_pu,
            g_pu,
            tap: ratio,
            shift_deg: shift,
            thermal_limit_a: Some(sn_trafo * 1000.0 / (3f64.sqrt() * trafo.f64(r, "vn_hv_kv")?)),
            in_service: trafo.bool_or(r, "in_service", true)?,
        });
    }

    let mut gens = Vec::new();
    let gen_table = pp.table("gen")?;
    for r in 0..gen_table.len() {
        let sub = gen_table.bus(r, "bus", &lookup)?;
        let scaling = gen_table.f64_or(r, "scaling", 1.0)?;
        gens.push(Generator {
            name: gen_table
                .str(r, "name")
                .unwrap_or_else(|| format!("gen_{}_{}", bus.index[sub], r)),
            sub,
            p_mw: gen_table.f64(r, "p_mw")? * scaling,
            q_mvar: 0.0,
            v_pu: gen_table.f64(r, "vm_pu")?,
            voltage_control: true,
            is_slack: gen_table.bool_or(r, "slack", false)?,
            pmin_mw: gen_table.f64_or(r, "min_p_mw", f64::NEG_INFINITY)?,
            pmax_mw: gen_table.f64_or(r, "max_p_mw", f64::INFINITY)?,
            qmin_mvar: gen_table.f64_or(r, "min_q_mvar", f64::NEG_INFINITY)?,
            qmax_mvar: gen_table.f64_or(r, "max_q_mvar", f64::INFINITY)?,
            in_service: gen_table.bool_or(r, "in_service", true)?,
        });
    }
    let ext = pp.table("ext_grid")?;
    let mut reference_angle_deg = 0.0;
    for r in 0..ext.len() {
        let sub = ext.bus(r, "bus", &lookup)?;
        let first_slack = !gens.iter().any(|g| g.is_slack);
        if first_slack {
            reference_angle_deg = ext.f64_or(r, "va_degree", 0.0)?;
        }
        gens.push(Generator {
            name: ext
                .str(r, "name")
                .unwrap_or_else(|| format!("gen_{}_{}", bus.index[sub], gens.len())),
            sub,
            p_mw: 0.0,
            q_mvar: 0.0,
            v_pu: ext.f64_or(r, "vm_pu", 1.0)?,
            voltage_control: true,
            is_slack: first_slack,
            pmin_mw: f64::NEG_INFINITY,
            pmax_mw: f64::INFINITY,
            qmin_mvar: f64::NEG_INFINITY,
            qmax_mvar: f64::INFINITY,
            in_service: ext.bool_or(r, "in_service", true)?,
        });
    }
    let mut loads = Vec::new();
    let load = pp.table("load")?;
    for r in 0..load.len() {
        let sub = load.bus(r, "bus", &lookup)?;
        let scaling = load.f64_or(r, "scaling", 1.0)?;
        loads.push(Load {
            name: load
                .str(r, "name")
                .unwrap_or_else(|| format!("load_{}_{}", bus.index[sub], r)),
            sub,
            p_mw: load.f64(r, "p_mw")? * scaling,
            q_mvar: load.f64(r, "q_mvar")? * scaling,
            in_service: load.bool_or(r, "in_service", true)?,
        });
    }
    // Static generators are negative loads in pandapower (PQ injections).
    let sgen = pp.table("sgen")?;
    for r in 0..sgen.len() {
        let sub = sgen.bus(r, "bus", &lookup)?;
        let scaling = sgen.f64_or(r, "scaling", 1.0)?;
        loads.push(Load {
            name: sgen
                .str(r, "name")
                .unwrap_or_else(|| format!("sgen_{}_{}", bus.index[sub], r)),
            sub,
            p_mw: -sgen.f64(r, "p_mw")? * scaling,
            q_mvar: -sgen.f64_or(r, "q_mvar", 0.0)? * scaling,
            in_service: sgen.bool_or(r, "in_service", true)?,
        });
    }
    let mut shunts = Vec::new();
    let shunt = pp.table("shunt")?;
    for r in 0..shunt.len() {
        let sub = shunt.bus(r, "bus", &lookup)?;
        let step = shunt.f64_or(r, "step", 1.0)?;
        let vn = shunt.f64_or(r, "vn_kv", substations[sub].vn_kv)?;
        let v_ratio = (substations[sub].vn_kv / vn).powi(2);
        shunts.push(Shunt {
            name: shunt
                .str(r, "name")
                .unwrap_or_else(|| format!("shunt_{}_{}", bus.index[sub], r)),
            sub,
            p_mw: shunt.f64_or(r, "p_mw", 0.0)? * step * v_ratio,
            q_mvar: shunt.f64(r, "q_mvar")? * step * v_ratio,
            in_service: shunt.bool_or(r, "in_service", true)?,
        });
    }
    // Storage units: their power is the environment's (grid2op starts them at 0 MW), their
    // characteristics come from the dataset's storage_units_charac.csv (env::storage).
    let mut storages = Vec::new();
    let storage = pp.table("storage")?;
    for r in 0..storage.len() {
        let sub = storage.bus(r, "bus", &lookup)?;
        storages.push(Storage {
            name: storage
                .str(r, "name")
                .unwrap_or_else(|| format!("storage_{}_{}", bus.index[sub], r)),
            sub,
            p_mw: 0.0,
            in_service: storage.bool_or(r, "in_service", true)?,
        });
    }
    for name in ["trafo3w", "impedance", "dcline", "ward", "xward", "switch"] {
        let t = pp.table(name)?;
        if !t.is_empty() {
            return Err(GridError::invalid(
                path,
                format!(
                    "table {name:?} has {} rows; this element type is not supported yet",
                    t.len()
                ),
            ));
        }
    }
    if !gens.iter().any(|g| g.is_slack) {
        return Err(GridError::invalid(
            path,
            "no slack: no generator has slack=true and there is no ext_grid",
        ));
    }

    let mut net = Network {
        name: String::new(),
        base_mva: sn,
        substations,
        branches,
        gens,
        loads,
        shunts,
        storages,
        initial_topology: Default::default(),
        reference_angle_deg,
        case_voltages: None,
    };
    net.initial_topology = net.default_topology();
    Ok(net)
}

fn read_prods_charac(path: &Path, net: &Network) -> Result<Vec<GenCharacteristics>, GridError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| GridError::Io {
        path: shown.clone(),
        error: source,
    })?;
    let mut lines = chronics::numbered_lines(&text);
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| GridError::invalid(&shown, "empty file"))?
        .1
        .split(',')
        .map(str::trim)
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| GridError::invalid(&shown, format!("missing column {name:?}")))
    };
    let (c_name, c_type, c_pmin, c_pmax) = (col("name")?, col("type")?, col("Pmin")?, col("Pmax")?);
    let optional = |name: &str| header.iter().position(|h| *h == name);
    let extra = [
        "max_ramp_up",
        "max_ramp_down",
        "min_up_time",
        "min_down_time",
        "marginal_cost",
        "start_cost",
        "shut_down_cost",
    ]
    .map(optional);
    let mut by_name = HashMap::new();
    for (i, (line_no, line)) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != header.len() {
            return Err(GridError::invalid(
                &shown,
                format!(
                    "row {i} (line {line_no}): {} cells for {} columns",
                    cells.len(),
                    header.len()
                ),
            ));
        }
        let num = |c: usize, what: &str| -> Result<f64, GridError> {
            cells[c]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    GridError::invalid(
                        &shown,
                        format!(
                            "row {i} (line {line_no}) column {what:?}: {:?} is not a number",
                            cells[c]
                        ),
                    )
                })
        };
        let opt = |k: usize| -> Result<f64, GridError> {
            match extra[k] {
                // grid2op reads an empty ramp cell (wind and solar rows) as a ramp of 0.
                Some(c) if k < 2 && cells[c].is_empty() => Ok(0.0),
                Some(c) => num(c, header[c]),
                None => Ok(0.0),
            }
        };
        let c = GenCharacteristics {
            name: cells[c_name].to_string(),
            kind: cells[c_type].to_string(),
            pmin_mw: num(c_pmin, "Pmin")?,
            pmax_mw: num(c_pmax, "Pmax")?,
            max_ramp_up: opt(0)?,
            max_ramp_down: opt(1)?,
            min_up_time: opt(2)?,
            min_down_time: opt(3)?,
            marginal_cost: opt(4)?,
            startup_cost: opt(5)?,
            shutdown_cost: opt(6)?,
        };
        if c.pmin_mw > c.pmax_mw || c.pmax_mw < 0.0 {
            return Err(GridError::invalid(
                &shown,
                format!(
                    "generator {:?}: Pmin {} and Pmax {} (need 0 <= Pmax and Pmin <= Pmax)",
                    c.name, c.pmin_mw, c.pmax_mw
                ),
            ));
        }
        by_name.insert(c.name.clone(), c);
    }
    net.gens
        .iter()
        .map(|g| {
            by_name.remove(&g.name).ok_or_else(|| {
                GridError::invalid(&shown, format!("no row for generator {:?}", g.name))
            })
        })
        .collect()
}
