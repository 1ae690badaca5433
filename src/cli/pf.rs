//! `gridsentry pf PATH`: one power flow, printed as a table or as JSON, optionally timed.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use serde_json::{Value, json};

use crate::grid::{self, Network, grid2op};
use crate::powerflow::{AcOptions, Init, PfError, PowerFlow, Solution};

#[derive(clap::Args)]
pub struct PfArgs {
    /// A grid2op dataset folder (with grid.json) or a MATPOWER .m file.
    path: PathBuf,
    /// Solve the DC approximation instead of AC.
    #[arg(long)]
    dc: bool,
    /// Start from the bus voltages of a previous `pf --json` output.
    #[arg(long, value_name = "FILE")]
    warm_from: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// grid2op folders: keep the injections of grid.json instead of the first chronic row.
    #[arg(long)]
    no_chronics: bool,
    /// grid2op folders: which scenario folder under chronics/ (default: the first).
    #[arg(long)]
    chronic: Option<String>,
    /// grid2op folders: which row of the chronic.
    #[arg(long, default_value_t = 0)]
    row: usize,
    /// Newton-Raphson start: flat, dc or case (the voltages stored in a .m file).
    #[arg(long, value_parser = parse_init, default_value = "dc")]
    init: Init,
    /// Convergence tolerance on the power mismatch (pu).
    #[arg(long, default_value_t = 1e-8)]
    tol: f64,
    /// Newton-Raphson iterations before giving up (exit 2: not converged).
    #[arg(long, default_value_t = 10)]
    max_iter: usize,
    /// Also time N solves (flat start, warm start after +1 % injections, DC) and report medians.
    #[arg(long, value_name = "N")]
    repeat: Option<usize>,
}

fn parse_init(s: &str) -> Result<Init, String> {
    match s {
        "flat" => Ok(Init::Flat),
        "dc" => Ok(Init::Dc),
        "case" => Ok(Init::Case),
        other => Err(format!("unknown init {other:?} (flat, dc, case)")),
    }
}

/// Load PATH as a network with its injections set as `pf` documents.
pub fn load_network(
    path: &Path,
    no_chronics: bool,
    chronic: Option<&str>,
    row: usize,
) -> anyhow::Result<Network> {
    if grid2op::is_dataset(path) {
        let ds = grid2op::load(path)?;
        let mut net = ds.network;
        if !no_chronics {
            let folder = match chronic {
                Some(name) => ds
                    .chronics
                    .iter()
                    .find(|p| p.file_name().is_some_and(|f| f == name))
                    .cloned()
                    .with_context(|| format!("{}: no chronic named {name:?}", path.display()))?,
                None => ds.chronics.first().cloned().with_context(|| {
                    format!("{}: no chronics folder (use --no-chronics)", path.display())
                })?,
            };
            let inj = grid2op::Injections::read(&folder, &net, row)?;
            inj.apply(&mut net);
        }
        Ok(net)
    } else if path.extension().is_some_and(|e| e == "m") {
        Ok(grid::matpower::load(path)?)
    } else if path.is_dir() {
        bail!(
            "{}: not a grid2op dataset folder (no grid.json)",
            path.display()
        )
    } else if !path.exists() {
        bail!("{}: no such file or folder", path.display())
    } else {
        bail!(
            "{}: expected a grid2op dataset folder or a MATPOWER .m file",
            path.display()
        )
    }
}

fn read_warm_start(path: &Path) -> anyhow::Result<Vec<(usize, f64, f64)>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let v: Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let buses = v
        .get("buses")
        .and_then(Value::as_array)
        .with_context(|| format!("{}: no \"buses\" list", path.display()))?;
    buses
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let field = |k: &str| {
                b.get(k)
                    .and_then(Value::as_f64)
                    .filter(|x| x.is_finite())
                    .with_context(|| {
                        format!(
                            "{}: buses[{i}].{k} missing or not a finite number",
                            path.display()
                        )
                    })
            };
            let id = field("id")?;
            if id < 0.0 || id.fract() != 0.0 {
                bail!("{}: buses[{i}].id {id} is not a bus index", path.display());
            }
            Ok((id as usize, field("vm_pu")?, field("va_deg")?))
        })
        .collect()
}

pub fn run(args: &PfArgs) -> anyhow::Result<ExitCode> {
    let net = load_network(
        &args.path,
        args.no_chronics,
        args.chronic.as_deref(),
        args.row,
    )?;
    if !(args.tol.is_finite() && args.tol > 0.0) {
        bail!("--tol must be a positive number");
    }
    let topo = net.initial_topology.clone();
    let mut pf = PowerFlow::new();
    let mut opts = AcOptions {
        tol: args.tol,
        max_iter: args.max_iter,
        init: args.init,
        ..Default::default()
    };
    if let Some(file) = &args.warm_from {
        let voltages = read_warm_start(file)?;
        if let Some(&(bad, _, _)) = voltages.iter().find(|(id, _, _)| *id >= 2 * net.n_sub()) {
            bail!(
                "{}: bus id {bad} does not exist in this grid",
                file.display()
            );
        }
        pf.set_warm_start(&voltages);
        opts.init = Init::Warm;
    }
    let result = if args.dc {
        pf.solve_dc(&net, &topo)
    } else {
        pf.solve_ac(&net, &topo, &opts)
    };
    let solution = match result {
        Ok(s) => s,
        Err(err) => {
            let island = match &err {
                PfError::Model(crate::powerflow::ModelError::Islanded(r)) => {
                    serde_json::to_value(r)?
                }
                _ => Value::Null,
            };
            if args.json {
                let out = json!({"converged": false, "iterations": 0, "error": err.to_string(), "island": island});
                super::emit(&format!("{out}\n"));
            } else {
                eprintln!("{}: {err}", args.path.display());
            }
            return Ok(ExitCode::from(2));
        }
    };
    let timing = match args.repeat {
        Some(n) if n > 0 => Some(time_solves(&net, n, &opts)?),
        _ => None,
    };
    if args.json {
        let mut out = serde_json::to_value(&solution)?;
        // Element names come from the network (the solver's results carry ids only).
        for (key, names) in [
            (
                "branches",
                net.branches
                    .iter()
                    .map(|b| b.name.as_str())
                    .collect::<Vec<_>>(),
            ),
            ("gens", net.gens.iter().map(|g| g.name.as_str()).collect()),
        ] {
            if let Some(items) = out.get_mut(key).and_then(Value::as_array_mut) {
                for (item, name) in items.iter_mut().zip(names) {
                    if let Some(map) = item.as_object_mut() {
                        map.insert("name".into(), Value::from(name));
                    }
                }
            }
        }
        if let (Some(t), Some(map)) = (timing, out.as_object_mut()) {
            map.insert("timing".into(), t);
        }
        super::emit(&format!("{}\n", serde_json::to_string(&out)?));
    } else {
        let mut text = format_table(&net, &solution, args.dc);
        if let Some(t) = timing {
            text.push_str(&format!("timing: {}\n", serde_json::to_string_pretty(&t)?));
        }
        super::emit(&text);
    }
    Ok(if solution.converged {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Scale every load and every generator P setpoint (the warm-start perturbation of the benchmarks).
fn scale_injections(net: &mut Network, factor: f64) {
    for l in &mut net.loads {
        l.p_mw *= factor;
        l.q_mvar *= factor;
    }
    for g in &mut net.gens {
        g.p_mw *= factor;
    }
}

/// Solver-time medians over `n` solves with a persistent engine (symbolic analysis reused):
/// cold start (flat unless `--init` says otherwise; reported as `start`); warm start from the
/// previous solution with injections alternately ×1.01 and ×1; DC with the same alternation.
fn time_solves(net: &Network, n: usize, opts: &AcOptions) -> anyhow::Result<Value> {
    let topo = net.initial_topology.clone();
    let mut pf = PowerFlow::new();
    let start = if opts.init == Init::Dc {
        Init::Flat
    } else {
        opts.init
    };
    let flat_opts = AcOptions {
        init: start,
        ..*opts
    };
    let first = pf.solve_ac(net, &topo, &flat_opts)?;
    let first_ms = first.solver_seconds * 1e3;
    let mut flat = Vec::with_capacity(n);
    let mut flat_iters = 0;
    let mut flat_converged = true;
    for _ in 0..n {
        let s = pf.solve_ac(net, &topo, &flat_opts)?;
        flat_iters = s.iterations;
        flat_converged &= s.converged;
        flat.push(s.solver_seconds * 1e3);
    }
    let up = {
        let mut up = net.clone();
        scale_injections(&mut up, 1.01);
        up
    };
    let warm_opts = AcOptions {
        init: Init::Warm,
        ..*opts
    };
    let mut warm = Vec::with_capacity(n);
    let mut warm_iters = Vec::with_capacity(n);
    for k in 0..n {
        let case = if k % 2 == 0 { &up } else { net };
        let s: Solution = pf.solve_ac(case, &topo, &warm_opts)?;
        warm_iters.push(s.iterations as f64);
        warm.push(s.solver_seconds * 1e3);
    }
    let mut dc = Vec::with_capacity(n);
    for k in 0..n {
        let case = if k % 2 == 0 { &up } else { net };
        dc.push(pf.solve_dc(case, &topo)?.solver_seconds * 1e3);
    }
    Ok(json!({
        "start": start,
        "flat_ms_median": median(&mut flat),
        "flat_converged": flat_converged,
        "warm_ms_median": median(&mut warm),
        "dc_ms_median": median(&mut dc),
        "first_flat_ms": first_ms,
        "flat_iterations": flat_iters,
        "warm_iterations_median": median(&mut warm_iters),
        "n": n,
        "linear_solver": pf.linear_solver_kind(),
        "jacobian": pf.jacobian_sizes().map(|(n, nnz, lu)| json!({"unknowns": n, "nnz": nnz, "factor_nnz": lu})),
        "stats": pf.stats,
    }))
}

fn format_table(net: &Network, s: &Solution, dc: bool) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} — {} power flow: {} in {} iterations (max mismatch {:.2e} pu)",
        net.name,
        if dc { "DC" } else { "AC" },
        if s.converged {
            "converged"
        } else {
            "NOT converged"
        },
        s.iterations,
        s.max_mismatch
    );
    let _ = writeln!(
        out,
        "\n{:>5} {:>10} {:>10} {:>10}",
        "bus", "V (pu)", "θ (deg)", "V (kV)"
    );
    for b in &s.buses {
        let _ = writeln!(
            out,
            "{:>5} {:>10.5} {:>10.4} {:>10.3}",
            b.id, b.vm_pu, b.va_deg, b.v_kv
        );
    }
    let _ = writeln!(
        out,
        "\n{:>4} {:<14} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>8}",
        "id", "branch", "P or MW", "Q or MVAr", "I or A", "P ex MW", "Q ex MVAr", "I ex A", "rho"
    );
    for b in &s.branches {
        let rho = b
            .rho
            .map(|r| format!("{r:.4}"))
            .unwrap_or_else(|| "-".into());
        if !b.connected {
            let _ = writeln!(
                out,
                "{:>4} {:<14} {:>10}",
                b.id, net.branches[b.id].name, "(out)"
            );
            continue;
        }
        let _ = writeln!(
            out,
            "{:>4} {:<14} {:>10.3} {:>10.3} {:>10.2} {:>10.3} {:>10.3} {:>10.2} {:>8}",
            b.id,
            net.branches[b.id].name,
            b.p_or_mw,
            b.q_or_mvar,
            b.a_or_a,
            b.p_ex_mw,
            b.q_ex_mvar,
            b.a_ex_a,
            rho
        );
    }
    let _ = writeln!(
        out,
        "\n{:>4} {:<14} {:>10} {:>10}",
        "id", "generator", "P MW", "Q MVAr"
    );
    for g in &s.gens {
        let _ = writeln!(
            out,
            "{:>4} {:<14} {:>10.3} {:>10.3}",
            g.id, net.gens[g.id].name, g.p_mw, g.q_mvar
        );
    }
    out
}
