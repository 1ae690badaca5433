//! The grid2op features a dataset folder asks for (its `config.py` classes and keys, its extra
//! files), checked against what gridsentry implements: a dataset that needs a feature we do not
//! implement is refused at load time with an error naming it. Also reads the dataset's own
//! opponent settings and game rules.

use std::path::Path;

use super::GridError;
use super::config_py::{ConfigValue, DatasetConfig};

/// The grid2op opponent classes gridsentry reproduces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OpponentKind {
    /// `RandomLineOpponent`: uniform over the connected attackable lines.
    RandomLine,
    /// `WeightedRandomOpponent`: a uniform delay in the attack period, then a rho-weighted line.
    WeightedRandom,
    /// `GeometricOpponent`: geometric waiting times and durations drawn at reset, a line weighted
    /// by its rho rank (`env::geometric_opponent`).
    Geometric,
    /// `GeometricOpponentMultiArea`: one geometric opponent per area, attacks combined
    /// (`env::multi_area_opponent`).
    GeometricMultiArea,
}

/// GeometricOpponent's arguments (`kwargs_opponent`, in hours; grid2op's defaults when missing).
#[derive(Clone, Debug, PartialEq)]
pub struct GeometricConfig {
    pub attack_every_xxx_hour: f64,
    pub average_attack_duration_hour: f64,
    pub minimum_attack_duration_hour: f64,
    pub pmax_pmin_ratio: f64,
}

/// A dataset's own opponent, from its `config.py` (grid2op's defaults where a key is missing).
#[derive(Clone, Debug, PartialEq)]
pub struct OpponentConfig {
    pub kind: OpponentKind,
    /// Every attackable line (GeometricOpponentMultiArea: the areas' lines, area after area).
    pub lines_attacked: Vec<String>,
    /// GeometricOpponentMultiArea: the attackable lines of each area (empty for the others).
    pub area_lines: Vec<Vec<String>>,
    /// WeightedRandomOpponent: rho of each attackable line is divided by this (ones when empty).
    pub rho_normalization: Vec<f64>,
    /// WeightedRandomOpponent: the attack falls uniformly within this many steps.
    pub attack_period: usize,
    pub attack_cooldown: usize,
    pub attack_duration: usize,
    pub budget_per_ts: f64,
    pub init_budget: f64,
    /// GeometricOpponent's arguments (None for the other opponents).
    pub geometric: Option<GeometricConfig>,
}

/// Keys of `config.py` and what gridsentry accepts for them.
const ACCEPTED_ANY: [&str; 8] = [
    // The power flow is gridsentry's own, whatever the backend.
    "backend",
    // The agent's action set: actions outside what gridsentry implements are refused one by
    // one when they are parsed.
    "action_class",
    // What the agent observes: gridsentry's observation is its own.
    "observation_class",
    "thermal_limits",
    // Extra rewards are informational in grid2op: they do not change the trajectory.
    "other_rewards",
    // The operator's alarm (l2rpn_icaps_2021) feeds the alarm score only: left out.
    "has_attention_budget",
    "attention_budget_class",
    "kwargs_attention_budget",
];

/// The (key, accepted class names) pairs: any other class is refused.
const ACCEPTED_CLASSES: [(&str, &[&str]); 7] = [
    // AlarmReward: without alarms (gridsentry's actions raise none) it is grid2op's 0 / +1 / -1
    // (env::reward::DatasetReward).
    ("reward_class", &["RedispReward", "AlarmReward"]),
    // RulesByArea: the line and substation maxima per area (env::rules).
    ("gamerules_class", &["DefaultRules", "RulesByArea"]),
    ("chronics_class", &["Multifolder", "MultifolderWithCache"]),
    (
        "grid_value_class",
        &[
            "GridStateFromFileWithForecasts",
            "GridStateFromFile",
            // Maintenance drawn at reset (grid::generated_maintenance).
            DRAWN_MAINTENANCE,
        ],
    ),
    (
        "opponent_class",
        &[
            "RandomLineOpponent",
            "WeightedRandomOpponent",
            "GeometricOpponent",
            "GeometricOpponentMultiArea",
            "BaseOpponent",
        ],
    ),
    (
        "opponent_budget_class",
        &["BaseActionBudget", "NeverAttackBudget"],
    ),
    ("opponent_action_class", &["PowerlineSetAction"]),
];

const OPPONENT_NUMBERS: [&str; 4] = [
    "opponent_attack_cooldown",
    "opponent_attack_duration",
    "opponent_budget_per_ts",
    "opponent_init_budget",
];

/// `kwargs_opponent` keys of the opponents gridsentry reproduces.
const OPPONENT_ARGUMENTS: [&str; 7] = [
    "lines_attacked",
    // WeightedRandomOpponent
    "rho_normalization",
    "attack_period",
    // GeometricOpponent
    "attack_every_xxx_hour",
    "average_attack_duration_hour",
    "minimum_attack_duration_hour",
    "pmax_pmin_ratio",
];

/// The dataset's `reward_class` (None when it has no `config.py` or names none).
pub fn reward_class(dir: &Path) -> Result<Option<String>, GridError> {
    Ok(read_config(dir)?.and_then(|(config, _)| {
        config
            .get("reward_class")
            .and_then(ConfigValue::class_name)
            .map(String::from)
    }))
}

/// Dataset files that ask for features gridsentry does not implement.
const UNSUPPORTED_FILES: [(&str, &str); 1] = [(
    "init_state.json",
    "an initial state other than the first chronic row",
)];

/// The chronics class that draws each scenario's maintenance from its `maintenance_meta.json`.
pub const DRAWN_MAINTENANCE: &str = "GridStateFromFileWithForecastsWithMaintenance";

/// Refuse a dataset folder whose `config.py` or files need a grid2op feature gridsentry does not
/// implement; the error names the feature. A folder without `config.py` passes.
pub fn check(dir: &Path) -> Result<(), GridError> {
    for (file, feature) in UNSUPPORTED_FILES {
        let path = dir.join(file);
        if path.exists() {
            return Err(GridError::invalid(
                path.display(),
                format!("this dataset uses {feature}, which gridsentry does not implement"),
            ));
        }
    }
    let Some((config, shown)) = read_config(dir)? else {
        return Ok(());
    };
    let refuse = |key: &str, what: String| {
        Err(GridError::invalid(
            &shown,
            format!(
                "config key {key:?}: {what}; gridsentry does not implement this grid2op feature, \
                 so it refuses the dataset rather than run it differently from grid2op"
            ),
        ))
    };
    for (key, value) in &config.entries {
        let key = key.as_str();
        if ACCEPTED_ANY.contains(&key) {
            continue;
        }
        if let Some((_, names)) = ACCEPTED_CLASSES.iter().find(|(k, _)| *k == key) {
            match value {
                ConfigValue::None => continue,
                v => match v.class_name() {
                    Some(name) if names.contains(&name) => continue,
                    Some(name) => return refuse(key, format!("class {name}")),
                    None => return refuse(key, format!("value {v:?}")),
                },
            }
        }
        match key {
            "volagecontroler_class" | "voltagecontroler_class" | "names_chronics_to_grid" => {
                if *value != ConfigValue::None {
                    return refuse(key, format!("{value:?} (only None is implemented)"));
                }
            }
            k if OPPONENT_NUMBERS.contains(&k) => {
                if value.as_f64().is_none_or(|v| !v.is_finite() || v < 0.0) {
                    return refuse(key, format!("{value:?} is not a non-negative number"));
                }
            }
            "data_feeding_kwargs" => {
                if let Err(what) = feeding_kwargs(value) {
                    return refuse(key, what);
                }
            }
            "kwargs_opponent" => {
                let ConfigValue::Dict(entries) = value else {
                    return refuse(key, format!("{value:?} is not a dict"));
                };
                for (k, _) in entries {
                    if !OPPONENT_ARGUMENTS.contains(&k.as_str()) {
                        return refuse(key, format!("opponent argument {k:?}"));
                    }
                }
            }
            _ => return refuse(key, format!("{value:?}")),
        }
    }
    if let Some(rules) = config.get("gamerules_class")
        && let Err(what) = areas_of(rules)
    {
        return refuse("gamerules_class", what);
    }
    if grid_value_class(&config) == Some(DRAWN_MAINTENANCE) {
        for chronic in scenario_folders(dir)? {
            super::generated_maintenance::MaintenanceRules::read(
                &chronic.join("maintenance_meta.json"),
            )?;
        }
    }
    opponent_from(&config, &shown).map(|_| ())
}

/// The chronics class, named directly (`grid_value_class`) or in `data_feeding_kwargs`.
fn grid_value_class(config: &DatasetConfig) -> Option<&str> {
    config
        .get("grid_value_class")
        .or_else(|| config.get("data_feeding_kwargs")?.get("gridvalueClass"))
        .and_then(ConfigValue::class_name)
}

/// `data_feeding_kwargs`: the chronics class (one of those `grid_value_class` accepts) and the
/// forecast horizons in minutes, `h_forecast`, of which gridsentry uses the first.
fn feeding_kwargs(value: &ConfigValue) -> Result<(), String> {
    let ConfigValue::Dict(entries) = value else {
        return Err(format!("{value:?} is not a dict"));
    };
    for (k, v) in entries {
        match k.as_str() {
            "gridvalueClass" => {
                let accepted = ACCEPTED_CLASSES
                    .iter()
                    .find(|(key, _)| *key == "grid_value_class")
                    .map_or(&[][..], |(_, names)| *names);
                match v.class_name() {
                    Some(name) if accepted.contains(&name) => {}
                    _ => return Err(format!("chronics class {v:?}")),
                }
            }
            "h_forecast" => {
                horizons_of(v)?;
            }
            other => return Err(format!("chronics argument {other:?}")),
        }
    }
    Ok(())
}

/// The forecast horizons of `h_forecast`: positive whole minutes, increasing.
fn horizons_of(value: &ConfigValue) -> Result<Vec<usize>, String> {
    let ConfigValue::List(items) = value else {
        return Err(format!("h_forecast = {value:?} is not a list"));
    };
    let mut out = Vec::with_capacity(items.len());
    for item in items {
        match item.as_f64() {
            Some(h)
                if h >= 1.0 && h.fract() == 0.0 && out.last().is_none_or(|&l| (h as usize) > l) =>
            {
                out.push(h as usize);
            }
            _ => {
                return Err(format!(
                    "h_forecast: {item:?} is not a whole number of minutes above the previous one"
                ));
            }
        }
    }
    if out.is_empty() {
        return Err("h_forecast is empty".into());
    }
    Ok(out)
}

/// The areas of a `RulesByArea([[sub, ...], ...])` call (None for `DefaultRules`).
fn areas_of(rules: &ConfigValue) -> Result<Option<Vec<Vec<usize>>>, String> {
    let ConfigValue::Call(name, args) = rules else {
        return Ok(None);
    };
    let [ConfigValue::List(areas)] = args.as_slice() else {
        return Err(format!("{name} expects one list of areas, got {args:?}"));
    };
    areas
        .iter()
        .map(|area| match area {
            ConfigValue::List(subs) => subs
                .iter()
                .map(|s| match s.as_f64() {
                    Some(v) if v >= 0.0 && v.fract() == 0.0 => Ok(v as usize),
                    _ => Err(format!("{name}: {s:?} is not a substation id")),
                })
                .collect(),
            other => Err(format!(
                "{name}: area {other:?} is not a list of substation ids"
            )),
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

/// Whether the dataset's chronics class (`grid_value_class`, or `data_feeding_kwargs`'s
/// `gridvalueClass`) draws each scenario's maintenance at reset from `maintenance_meta.json`
/// (`generated_maintenance`).
pub fn draws_maintenance(dir: &Path) -> Result<bool, GridError> {
    Ok(read_config(dir)?
        .is_some_and(|(config, _)| grid_value_class(&config) == Some(DRAWN_MAINTENANCE)))
}

/// The areas of the dataset's `RulesByArea` game rules (None: grid2op's `DefaultRules`).
pub fn rule_areas(dir: &Path) -> Result<Option<Vec<Vec<usize>>>, GridError> {
    let Some((config, shown)) = read_config(dir)? else {
        return Ok(None);
    };
    match config.get("gamerules_class") {
        Some(rules) => areas_of(rules).map_err(|what| GridError::invalid(&shown, what)),
        None => Ok(None),
    }
}

/// How many forecast rows the chronics hold per row (`len(h_forecast)`; 1 without the key).
pub fn forecast_horizons(dir: &Path) -> Result<usize, GridError> {
    Ok(forecast_horizon_minutes(dir)?.map_or(1, |m| m.len()))
}

/// The config's `h_forecast` minutes (None where it lists none: one horizon, the next step).
pub fn forecast_horizon_minutes(dir: &Path) -> Result<Option<Vec<usize>>, GridError> {
    let Some((config, shown)) = read_config(dir)? else {
        return Ok(None);
    };
    match config
        .get("data_feeding_kwargs")
        .and_then(|k| k.get("h_forecast"))
    {
        Some(h) => horizons_of(h)
            .map(Some)
            .map_err(|what| GridError::invalid(&shown, what)),
        None => Ok(None),
    }
}

/// The config's `thermal_limits` list (None when it has none), in grid2op's float32.
pub fn thermal_limits(dir: &Path) -> Result<Option<Vec<f64>>, GridError> {
    let Some((config, shown)) = read_config(dir)? else {
        return Ok(None);
    };
    let Some(value) = config.get("thermal_limits") else {
        return Ok(None);
    };
    let ConfigValue::List(items) = value else {
        return Err(GridError::invalid(
            &shown,
            "thermal_limits: expected a list [ ... ]",
        ));
    };
    items
        .iter()
        .map(|v| {
            v.as_f64()
                .map(|x| f64::from(x as f32))
                .filter(|x| x.is_finite() && *x > 0.0)
                .ok_or_else(|| {
                    GridError::invalid(
                        &shown,
                        format!("thermal_limits: {v:?} is not a positive number"),
                    )
                })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

/// The scenario folders under `dir/chronics` (none when it has no such folder).
fn scenario_folders(dir: &Path) -> Result<Vec<std::path::PathBuf>, GridError> {
    let chronics = dir.join("chronics");
    let io = |error| GridError::Io {
        path: chronics.display().to_string(),
        error,
    };
    match std::fs::read_dir(&chronics) {
        Ok(entries) => {
            let mut out = Vec::new();
            for e in entries {
                let p = e.map_err(io)?.path();
                if p.is_dir() {
                    out.push(p);
                }
            }
            out.sort();
            Ok(out)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(io(e)),
    }
}

fn read_config(dir: &Path) -> Result<Option<(DatasetConfig, String)>, GridError> {
    let path = dir.join("config.py");
    if !path.is_file() {
        return Ok(None);
    }
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(&path).map_err(|error| GridError::Io {
        path: shown.clone(),
        error,
    })?;
    Ok(Some((DatasetConfig::parse(&text, &shown)?, shown)))
}

/// The dataset's own opponent (None when its config declares none, or a do-nothing one).
pub fn opponent(dir: &Path) -> Result<Option<OpponentConfig>, GridError> {
    match read_config(dir)? {
        Some((config, shown)) => opponent_from(&config, &shown),
        None => Ok(None),
    }
}

fn opponent_from(config: &DatasetConfig, shown: &str) -> Result<Option<OpponentConfig>, GridError> {
    let kind = match config
        .get("opponent_class")
        .and_then(ConfigValue::class_name)
    {
        Some("RandomLineOpponent") => OpponentKind::RandomLine,
        Some("WeightedRandomOpponent") => OpponentKind::WeightedRandom,
        Some("GeometricOpponent") => OpponentKind::Geometric,
        Some("GeometricOpponentMultiArea") => OpponentKind::GeometricMultiArea,
        _ => return Ok(None),
    };
    if config
        .get("opponent_budget_class")
        .and_then(ConfigValue::class_name)
        == Some("NeverAttackBudget")
    {
        return Ok(None);
    }
    let bad = |what: String| GridError::invalid(shown, format!("opponent: {what}"));
    // grid2op's defaults (MakeEnv/get_default_env_kwargs.py).
    let number = |key: &str, default: f64| -> Result<f64, GridError> {
        match config.get(key) {
            None => Ok(default),
            Some(v) => v
                .as_f64()
                .filter(|x| x.is_finite() && *x >= 0.0)
                .ok_or_else(|| bad(format!("{key} = {v:?} is not a non-negative number"))),
        }
    };
    let whole = |key: &str, default: f64| -> Result<usize, GridError> {
        let v = number(key, default)?;
        if v.fract() != 0.0 {
            return Err(bad(format!("{key} = {v} is not a whole number of steps")));
        }
        Ok(v as usize)
    };
    let kwargs = config.get("kwargs_opponent");
    let name_of = |key: &str, v: &ConfigValue| match v {
        ConfigValue::Str(s) => Ok(s.clone()),
        other => Err(bad(format!("{key}: {other:?} is not a line name"))),
    };
    // GeometricOpponentMultiArea: one list of lines per area.
    let mut area_lines: Vec<Vec<String>> = Vec::new();
    let strings = |key: &str, areas: &mut Vec<Vec<String>>| -> Result<Vec<String>, GridError> {
        match kwargs.and_then(|k| k.get(key)) {
            None => Ok(Vec::new()),
            Some(ConfigValue::List(items)) if kind == OpponentKind::GeometricMultiArea => {
                let mut names = Vec::new();
                for (a, v) in items.iter().enumerate() {
                    let ConfigValue::List(area) = v else {
                        return Err(bad(format!(
                            "{key}: area {a} is {v:?}, not a list of line names \
                             (GeometricOpponentMultiArea takes one list per area)"
                        )));
                    };
                    let area = area
                        .iter()
                        .map(|l| name_of(&format!("{key}[{a}]"), l))
                        .collect::<Result<Vec<String>, _>>()?;
                    if area.is_empty() {
                        return Err(bad(format!("{key}: area {a} has no line")));
                    }
                    names.extend(area.iter().cloned());
                    areas.push(area);
                }
                Ok(names)
            }
            Some(ConfigValue::List(items)) => items.iter().map(|v| name_of(key, v)).collect(),
            Some(other) => Err(bad(format!("{key} = {other:?} is not a list"))),
        }
    };
    let lines_attacked = strings("lines_attacked", &mut area_lines)?;
    let rho_normalization = match kwargs.and_then(|k| k.get("rho_normalization")) {
        None => Vec::new(),
        Some(ConfigValue::List(items)) => items
            .iter()
            .map(|v| {
                v.as_f64()
                    .filter(|x| x.is_finite() && *x > 0.0)
                    .ok_or_else(|| {
                        bad(format!("rho_normalization: {v:?} is not a positive number"))
                    })
            })
            .collect::<Result<_, _>>()?,
        Some(other) => return Err(bad(format!("rho_normalization = {other:?} is not a list"))),
    };
    if !rho_normalization.is_empty() && rho_normalization.len() != lines_attacked.len() {
        return Err(bad(format!(
            "rho_normalization has {} values for {} attackable lines",
            rho_normalization.len(),
            lines_attacked.len()
        )));
    }
    let attack_period = match kwargs.and_then(|k| k.get("attack_period")) {
        None => 12 * 24,
        Some(v) => match v.as_f64() {
            Some(p) if p >= 1.0 && p.fract() == 0.0 => p as usize,
            _ => {
                return Err(bad(format!(
                    "attack_period = {v:?} is not a positive whole number"
                )));
            }
        },
    };
    let geometric = match kind {
        OpponentKind::Geometric | OpponentKind::GeometricMultiArea => {
            Some(geometric_from(kwargs, &bad)?)
        }
        _ => None,
    };
    Ok(Some(OpponentConfig {
        kind,
        geometric,
        lines_attacked,
        area_lines,
        rho_normalization,
        attack_period,
        attack_cooldown: whole("opponent_attack_cooldown", 99999.0)?,
        attack_duration: whole("opponent_attack_duration", 0.0)?,
        budget_per_ts: number("opponent_budget_per_ts", 0.0)?,
        init_budget: number("opponent_init_budget", 0.0)?,
    }))
}

/// GeometricOpponent's arguments, refused where grid2op's `init` raises (OpponentError).
fn geometric_from(
    kwargs: Option<&ConfigValue>,
    bad: &dyn Fn(String) -> GridError,
) -> Result<GeometricConfig, GridError> {
    let hours = |key: &str, default: f64| -> Result<f64, GridError> {
        match kwargs.and_then(|k| k.get(key)) {
            None => Ok(default),
            Some(v) => v
                .as_f64()
                .filter(|x| x.is_finite() && *x >= 0.0)
                .ok_or_else(|| bad(format!("{key} = {v:?} is not a non-negative number"))),
        }
    };
    // grid2op's defaults (GeometricOpponent.init).
    let g = GeometricConfig {
        attack_every_xxx_hour: hours("attack_every_xxx_hour", 24.0)?,
        average_attack_duration_hour: hours("average_attack_duration_hour", 4.0)?,
        minimum_attack_duration_hour: hours("minimum_attack_duration_hour", 2.0)?,
        pmax_pmin_ratio: hours("pmax_pmin_ratio", 4.0)?,
    };
    if g.average_attack_duration_hour <= g.minimum_attack_duration_hour {
        return Err(bad(format!(
            "average_attack_duration_hour {} must exceed minimum_attack_duration_hour {} \
             (grid2op's GeometricOpponent refuses it)",
            g.average_attack_duration_hour, g.minimum_attack_duration_hour
        )));
    }
    if g.attack_every_xxx_hour <= g.average_attack_duration_hour {
        return Err(bad(format!(
            "attack_every_xxx_hour {} must exceed average_attack_duration_hour {} \
             (grid2op's GeometricOpponent refuses it)",
            g.attack_every_xxx_hour, g.average_attack_duration_hour
        )));
    }
    if g.pmax_pmin_ratio <= 0.0 {
        return Err(bad(format!(
            "pmax_pmin_ratio = {} is not a positive number",
            g.pmax_pmin_ratio
        )));
    }
    Ok(g)
}
