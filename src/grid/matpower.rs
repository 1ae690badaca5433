//! MATPOWER `.m` case files (format version 2): `mpc.baseMVA`, `mpc.bus`, `mpc.gen`, `mpc.branch`
//! and optional `mpc.bus_name`, read into a [`Network`] with MATPOWER's semantics (bus types decide
//! PV/slack, bus Gs/Bs become shunts, a zero tap means 1, RATE_A gives the thermal limit).

use std::collections::HashMap;
use std::path::Path;

use super::{Branch, BranchKind, Generator, GridError, Load, Network, Shunt, Substation};

/// A numeric matrix read from the file, with the line each row started on (for error messages).
struct Matrix {
    rows: Vec<Vec<f64>>,
    lines: Vec<usize>,
}

/// Parse a MATPOWER case file.
pub fn load(path: &Path) -> Result<Network, GridError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| GridError::Io {
        path: shown.clone(),
        error: source,
    })?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "case".to_string());
    parse(&text, &name, &shown)
}

/// Parse the text of a MATPOWER case; `path` is only used in error messages.
pub fn parse(text: &str, name: &str, path: &str) -> Result<Network, GridError> {
    let fields = split_assignments(text, path)?;
    let scalar = |key: &str| -> Result<f64, GridError> {
        let (value, line) = fields
            .get(key)
            .ok_or_else(|| GridError::invalid(path, format!("missing field mpc.{key}")))?;
        value
            .trim()
            .trim_end_matches(';')
            .trim()
            .parse::<f64>()
            .map_err(|_| {
                GridError::invalid(
                    path,
                    format!("line {line}: mpc.{key} is not a number: {value:?}"),
                )
            })
    };
    check_version(&fields, path)?;
    let base_mva = scalar("baseMVA")?;
    let matrix = |key: &str, min_cols: usize| -> Result<Matrix, GridError> {
        let (value, line) = fields
            .get(key)
            .ok_or_else(|| GridError::invalid(path, format!("missing field mpc.{key}")))?;
        parse_matrix(value, *line, key, min_cols, path)
    };
    let bus = matrix("bus", 13)?;
    let gen_rows = matrix("gen", 10)?;
    let branch = matrix("branch", 11)?;
    let bus_names = fields
        .get("bus_name")
        .map(|(value, _)| parse_cell_strings(value));

    let mut index_of_bus: HashMap<i64, usize> = HashMap::new();
    let mut substations = Vec::with_capacity(bus.rows.len());
    let mut loads = Vec::new();
    let mut shunts = Vec::new();
    let mut bus_type = Vec::with_capacity(bus.rows.len());
    let mut case_voltages = Vec::with_capacity(bus.rows.len());
    for (i, (row, line)) in bus.rows.iter().zip(&bus.lines).enumerate() {
        let id = row[0];
        if id.fract() != 0.0 || id <= 0.0 {
            return Err(GridError::invalid(
                path,
                format!("line {line}: mpc.bus row {i}: BUS_I {id} is not a positive integer"),
            ));
        }
        if index_of_bus.insert(id as i64, i).is_some() {
            return Err(GridError::invalid(
                path,
                format!("line {line}: mpc.bus row {i}: duplicate BUS_I {id}"),
            ));
        }
        let kind = row[1] as i64;
        if !(1..=4).contains(&kind) {
            return Err(GridError::invalid(
                path,
                format!(
                    "line {line}: mpc.bus row {i}: BUS_TYPE {} is not 1..4",
                    row[1]
                ),
            ));
        }
        bus_type.push(kind);
        case_voltages.push((row[7], row[8]));
        let name = bus_names
            .as_ref()
            .and_then(|n| n.get(i).cloned())
            .unwrap_or_else(|| format!("bus_{}", id as i64));
        let base_kv = if row[9] > 0.0 { row[9] } else { 1.0 };
        substations.push(Substation {
            name,
            vn_kv: base_kv,
            vn_known: row[9] > 0.0,
        });
        let isolated = kind == 4;
        if row[2] != 0.0 || row[3] != 0.0 {
            loads.push(Load {
                name: format!("load_{}", id as i64),
                sub: i,
                p_mw: row[2],
                q_mvar: row[3],
                in_service: !isolated,
            });
        }
        if row[4] != 0.0 || row[5] != 0.0 {
            shunts.push(Shunt {
                name: format!("shunt_{}", id as i64),
                sub: i,
                p_mw: row[4],
                q_mvar: -row[5],
                in_service: !isolated,
            });
        }
    }
    let lookup = |id: f64, what: &str, row: usize, line: usize| -> Result<usize, GridError> {
        index_of_bus.get(&(id as i64)).copied().ok_or_else(|| {
            GridError::invalid(
                path,
                format!("line {line}: mpc.{what} row {row}: bus {id} does not exist in mpc.bus"),
            )
        })
    };

    let mut gens = Vec::with_capacity(gen_rows.rows.len());
    let mut slack_taken = false;
    for (i, (row, line)) in gen_rows.rows.iter().zip(&gen_rows.lines).enumerate() {
        let sub = lookup(row[0], "gen", i, *line)?;
        let kind = bus_type[sub];
        let on = row[7] > 0.0 && kind != 4;
        let is_slack = on && kind == 3 && !slack_taken;
        slack_taken |= is_slack;
        gens.push(Generator {
            name: format!("gen_{}_{}", row[0] as i64, i),
            sub,
            p_mw: row[1],
            q_mvar: row[2],
            v_pu: row[5],
            voltage_control: kind == 2 || kind == 3,
            is_slack,
            pmin_mw: row[9],
            pmax_mw: row[8],
            qmin_mvar: row[4],
            qmax_mvar: row[3],
            in_service: on,
        });
    }
    if !slack_taken {
        return Err(GridError::invalid(
            path,
            "no in-service generator on a reference bus (BUS_TYPE 3)",
        ));
    }

    let reference_angle_deg = gens
        .iter()
        .find(|g| g.is_slack)
        .map(|g| case_voltages[g.sub].1)
        .unwrap_or(0.0);

    let mut branches = Vec::with_capacity(branch.rows.len());
    for (i, (row, line)) in branch.rows.iter().zip(&branch.lines).enumerate() {
        let from_sub = lookup(row[0], "branch", i, *line)?;
        let to_sub = lookup(row[1], "branch", i, *line)?;
        let tap = if row[8] == 0.0 { 1.0 } else { row[8] };
        let is_transformer = row[8] != 0.0 || row[9] != 0.0;
        let rate_a = row[5];
        let from_kv = substations[from_sub].vn_kv;
        let in_service = row[10] > 0.0 && bus_type[from_sub] != 4 && bus_type[to_sub] != 4;
        branches.push(Branch {
            name: format!("{}_{}_{}", row[0] as i64, row[1] as i64, i),
            kind: if is_transformer {
                BranchKind::Transformer
            } else {
                BranchKind::Line
            },
            from_sub,
            to_sub,
            r_pu: row[2],
            x_pu: row[3],
            b_pu: row[4],
            g_pu: 0.0,
            tap,
            shift_deg: row[9],
            thermal_limit_a: (rate_a > 0.0 && substations[from_sub].vn_known)
                .then(|| rate_a * 1000.0 / (3f64.sqrt() * from_kv)),
            in_service,
        });
    }

    let mut net = Network {
        name: name.to_string(),
        base_mva,
        substations,
        branches,
        gens,
        loads,
        shunts,
        storages: Vec::new(),
        initial_topology: super::Topology::default(),
        reference_angle_deg,
        case_voltages: Some(case_voltages),
    };
    net.initial_topology = net.default_topology();
    net.validate(path)?;
    Ok(net)
}

/// Split `mpc.KEY = VALUE;` statements (VALUE may span lines inside brackets or braces), dropping
/// `%` comments. Returns key → (value text, line number of the assignment).
/// Only the version-2 case format is read. A file without `mpc.version` is read as version 2
/// (the columns read here mean the same in both versions). Version 1 is refused: MATPOWER
/// converts it (`loadcase`, `idx_*`) before use, which this reader does not.
fn check_version(fields: &HashMap<String, (String, usize)>, path: &str) -> Result<(), GridError> {
    let Some((value, line)) = fields.get("version") else {
        return Ok(());
    };
    let text = value.trim().trim_end_matches(';').trim();
    let version = text
        .strip_prefix('\'')
        .and_then(|t| t.strip_suffix('\''))
        .or_else(|| text.strip_prefix('"').and_then(|t| t.strip_suffix('"')))
        .map(str::trim);
    match version {
        Some("2") => Ok(()),
        Some("1") => Err(GridError::invalid(
            path,
            format!(
                "line {line}: mpc.version = '1': the MATPOWER version-1 case format is not \
                 supported; convert the case to version 2 first (in MATPOWER: \
                 savecase('case_v2.m', loadcase('{path}')))"
            ),
        )),
        _ => Err(GridError::invalid(
            path,
            format!(
                "line {line}: mpc.version is {text:?}; only MATPOWER case format version '2' is \
                 supported"
            ),
        )),
    }
}

fn split_assignments(
    text: &str,
    path: &str,
) -> Result<HashMap<String, (String, usize)>, GridError> {
    let mut out = HashMap::new();
    let mut lines = text.lines().enumerate().peekable();
    while let Some((ln, raw)) = lines.next() {
        let line = strip_comment(raw).trim();
        let Some(rest) = line.strip_prefix("mpc.") else {
            continue;
        };
        let Some((key, value)) = rest.split_once('=') else {
            continue;
        };
        let key = key.trim().to_string();
        let mut value = value.trim().to_string();
        let depth = |v: &str| -> i64 {
            v.chars()
                .map(|c| match c {
                    '[' | '{' => 1,
                    ']' | '}' => -1,
                    _ => 0,
                })
                .sum()
        };
        let mut open = depth(&value);
        while open > 0 {
            let Some((_, next)) = lines.next() else {
                return Err(GridError::invalid(
                    path,
                    format!("line {}: mpc.{key}: bracket never closed", ln + 1),
                ));
            };
            let next = strip_comment(next);
            open += depth(next);
            value.push('\n');
            value.push_str(next);
        }
        out.insert(key, (value, ln + 1));
    }
    Ok(out)
}

fn strip_comment(line: &str) -> &str {
    // '%' inside a quoted string (bus names) is kept.
    let mut in_quote = false;
    for (i, c) in line.char_indices() {
        match c {
            '\'' => in_quote = !in_quote,
            '%' if !in_quote => return &line[..i],
            _ => {}
        }
    }
    line
}

fn parse_matrix(
    value: &str,
    first_line: usize,
    key: &str,
    min_cols: usize,
    path: &str,
) -> Result<Matrix, GridError> {
    let start = value.find('[').ok_or_else(|| {
        GridError::invalid(
            path,
            format!("line {first_line}: mpc.{key} is not a matrix"),
        )
    })?;
    let end = value.rfind(']').filter(|&end| end > start).ok_or_else(|| {
        GridError::invalid(path, format!("line {first_line}: mpc.{key}: missing ']'"))
    })?;
    let body = &value[start + 1..end];
    let mut rows = Vec::new();
    let mut lines = Vec::new();
    let mut line_no = first_line;
    for physical in body.split('\n') {
        for (k, chunk) in physical.split(';').enumerate() {
            let chunk = chunk.replace("...", " ");
            let tokens: Vec<&str> = chunk
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|t| !t.is_empty())
                .collect();
            if tokens.is_empty() {
                continue;
            }
            let mut row = Vec::with_capacity(tokens.len());
            for t in tokens {
                let v = parse_number(t).ok_or_else(|| {
                    GridError::invalid(
                        path,
                        format!(
                            "line {line_no}: mpc.{key} row {}: {t:?} is not a number",
                            rows.len()
                        ),
                    )
                })?;
                row.push(v);
            }
            if row.len() < min_cols {
                return Err(GridError::invalid(
                    path,
                    format!(
                        "line {line_no}: mpc.{key} row {} has {} columns, at least {min_cols} needed",
                        rows.len(),
                        row.len()
                    ),
                ));
            }
            if let Some(bad) = row.iter().position(|v| v.is_nan()) {
                return Err(GridError::invalid(
                    path,
                    format!(
                        "line {line_no}: mpc.{key} row {} column {}: NaN",
                        rows.len(),
                        bad + 1
                    ),
                ));
            }
            let _ = k;
            rows.push(row);
            lines.push(line_no);
        }
        line_no += 1;
    }
    if rows.is_empty() {
        return Err(GridError::invalid(
            path,
            format!("line {first_line}: mpc.{key} is empty"),
        ));
    }
    Ok(Matrix { rows, lines })
}

fn parse_number(token: &str) -> Option<f64> {
    match token {
        "Inf" | "inf" => Some(f64::INFINITY),
        "-Inf" | "-inf" => Some(f64::NEG_INFINITY),
        "NaN" | "nan" => Some(f64::NAN),
        _ => token.parse::<f64>().ok(),
    }
}

fn parse_cell_strings(value: &str) -> Vec<String> {
    let mut names = Vec::new();
    let mut rest = value;
    while let Some(start) = rest.find('\'') {
        let after = &rest[start + 1..];
        let Some(end) = after.find('\'') else { break };
        names.push(after[..end].trim().to_string());
        rest = &after[end + 1..];
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "function mpc = tiny\nmpc.version = '2';\nmpc.baseMVA = 100;\n\
        mpc.bus = [\n 1 3 0 0 0 0 1 1 0 135 1 1.1 0.9;\n 2 1 50 10 0 5 1 1 0 135 1 1.1 0.9; % load\n];\n\
        mpc.gen = [\n 1 0 0 300 -300 1.02 100 1 250 10 0 0 0 0 0 0 0 0 0 0 0;\n];\n\
        mpc.branch = [\n 1 2 0.01 0.1 0.02 250 250 250 0 0 1 -360 360;\n];\n";

    #[test]
    fn parses_a_small_case() {
        let net = parse(TINY, "tiny", "tiny.m").expect("valid case");
        assert_eq!(net.substations.len(), 2);
        assert_eq!(net.loads.len(), 1);
        assert_eq!(net.shunts.len(), 1);
        assert_eq!(net.shunts[0].q_mvar, -5.0);
        assert!(net.gens[0].is_slack);
        assert_eq!(net.branches[0].tap, 1.0);
    }

    /// MATPOWER's version-1 case format is refused naming the line, not read as version 2;
    /// any other version text too. No `mpc.version` reads as version 2, as before.
    #[test]
    fn version_1_is_refused() {
        let v1 = TINY.replace("mpc.version = '2';", "mpc.version = '1';");
        let msg = parse(&v1, "tiny", "tiny.m")
            .expect_err("version 1")
            .to_string();
        assert!(
            msg.contains("tiny.m")
                && msg.contains("line 2")
                && msg.contains("mpc.version = '1'")
                && msg.contains("version-1 case format is not supported"),
            "{msg}"
        );
        let v1_double = TINY.replace("mpc.version = '2';", "mpc.version = \"1\";");
        assert!(parse(&v1_double, "tiny", "tiny.m").is_err());
        for other in ["'3'", "2", "'two'"] {
            let bad = TINY.replace("mpc.version = '2';", &format!("mpc.version = {other};"));
            let msg = parse(&bad, "tiny", "tiny.m")
                .expect_err("unknown version")
                .to_string();
            assert!(
                msg.contains("only MATPOWER case format version '2'"),
                "{other}: {msg}"
            );
        }
        let none = TINY.replace("mpc.version = '2';\n", "");
        assert_eq!(
            parse(&none, "tiny", "tiny.m").expect("no version field"),
            parse(TINY, "tiny", "tiny.m").expect("version 2")
        );
    }

    #[test]
    fn unknown_bus_is_named() {
        let bad = TINY.replace(" 1 2 0.01", " 1 7 0.01");
        let err = parse(&bad, "tiny", "tiny.m").expect_err("bus 7 does not exist");
        let msg = err.to_string();
        assert!(
            msg.contains("tiny.m") && msg.contains("mpc.branch") && msg.contains("bus 7"),
            "{msg}"
        );
    }

    #[test]
    fn non_number_is_named() {
        let bad = TINY.replace("50 10", "5x0 10");
        let msg = parse(&bad, "tiny", "tiny.m")
            .expect_err("bad token")
            .to_string();
        assert!(msg.contains("mpc.bus") && msg.contains("5x0"), "{msg}");
    }

    #[test]
    fn missing_matrix_is_named() {
        let bad = TINY.replace("mpc.gen", "mpc.gxn");
        let msg = parse(&bad, "tiny", "tiny.m")
            .expect_err("no gen")
            .to_string();
        assert!(msg.contains("missing field mpc.gen"), "{msg}");
    }

    #[test]
    fn closing_bracket_before_opening_is_an_error() {
        let bad = TINY.replace("mpc.gen = [\n", "mpc.gen = ] [;\nmpc.gxn = [\n");
        let msg = parse(&bad, "tiny", "tiny.m")
            .expect_err("] [ is no matrix")
            .to_string();
        assert!(msg.contains("mpc.gen: missing ']'"), "{msg}");
    }
}
