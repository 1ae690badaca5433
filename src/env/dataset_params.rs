//! A dataset's own game parameters, read as grid2op 1.12.6 reads them
//! (`MakeEnv/get_default_env_kwargs.py`): the "competition" level of `difficulty_levels.json`
//! (else its highest numbered level), else `parameters.json`, else grid2op's defaults. Keys that
//! change a trajectory in a way gridsentry does not implement are refused with an error naming
//! the key.

use std::path::Path;

use serde_json::Value;

use super::environment::Parameters;
use crate::grid::GridError;

/// Keys that do not change a trajectory on the grids gridsentry loads: the alarm and alert
/// windows (they only feed the alarm and alert scores).
const NO_EFFECT: [&str; 3] = ["ALARM_BEST_TIME", "ALARM_WINDOW_SIZE", "ALERT_TIME_WINDOW"];

/// Keys whose grid2op default is the only value gridsentry implements, with that default (the
/// storage ones are `redispatch`'s constants).
const DEFAULT_ONLY: [(&str, Fixed); 12] = [
    ("INIT_STORAGE_CAPACITY", Fixed::Float(0.5)),
    ("ACTIVATE_STORAGE_LOSS", Fixed::Bool(true)),
    (
        "LIMIT_INFEASIBLE_CURTAILMENT_STORAGE_ACTION",
        Fixed::Bool(false),
    ),
    ("IGNORE_MIN_UP_DOWN_TIME", Fixed::Bool(true)),
    ("ALLOW_DISPATCH_GEN_SWITCH_OFF", Fixed::Bool(true)),
    ("ENV_DC", Fixed::Bool(false)),
    ("FORECAST_DC", Fixed::Bool(false)),
    ("ENV_DOES_REDISPATCHING", Fixed::Bool(true)),
    ("STOP_EP_IF_GEN_BREAK_CONSTRAINTS", Fixed::Bool(false)),
    ("IGNORE_INITIAL_STATE_TIME_SERIE", Fixed::Bool(false)),
    ("MAX_SIMULATE_PER_STEP", Fixed::Int(-1)),
    ("MAX_SIMULATE_PER_EPISODE", Fixed::Int(-1)),
];

#[derive(Clone, Copy, Debug, PartialEq)]
enum Fixed {
    Bool(bool),
    Int(i64),
    Float(f64),
}

/// The parameters of the dataset folder `dir` (grid2op's defaults when it sets none).
pub fn load(dir: &Path) -> Result<Parameters, GridError> {
    let levels = dir.join("difficulty_levels.json");
    if levels.is_file() {
        let (doc, shown) = read_json(&levels)?;
        let Value::Object(map) = &doc else {
            return Err(GridError::invalid(&shown, "expected an object of levels"));
        };
        let level = match map.get("competition") {
            Some(level) => level,
            None => map
                .iter()
                .filter_map(|(k, v)| k.parse::<i64>().ok().map(|n| (n, v)))
                .max_by_key(|(n, _)| *n)
                .map(|(_, v)| v)
                .ok_or_else(|| {
                    GridError::invalid(&shown, "no \"competition\" level and no numbered level")
                })?,
        };
        return from_json(level, &shown);
    }
    let params = dir.join("parameters.json");
    if params.is_file() {
        let (doc, shown) = read_json(&params)?;
        return from_json(&doc, &shown);
    }
    Ok(Parameters::default())
}

fn read_json(path: &Path) -> Result<(Value, String), GridError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|error| GridError::Io {
        path: shown.clone(),
        error,
    })?;
    let doc = serde_json::from_str(&text)
        .map_err(|e| GridError::invalid(&shown, format!("not valid JSON: {e}")))?;
    Ok((doc, shown))
}

/// grid2op's `Parameters.init_from_dict` on top of the defaults.
pub fn from_json(doc: &Value, shown: &str) -> Result<Parameters, GridError> {
    let Value::Object(map) = doc else {
        return Err(GridError::invalid(
            shown,
            "parameters: expected a JSON object",
        ));
    };
    let mut p = Parameters::default();
    for (key, value) in map {
        let bad = |what: &str| {
            GridError::invalid(shown, format!("parameter {key}: {value} is not {what}"))
        };
        let int = || -> Result<i64, GridError> {
            value
                .as_i64()
                .or_else(|| {
                    value
                        .as_f64()
                        .filter(|v| v.fract() == 0.0)
                        .map(|v| v as i64)
                })
                .ok_or_else(|| bad("a whole number"))
        };
        let count = || -> Result<i32, GridError> {
            i32::try_from(int()?)
                .ok()
                .filter(|v| *v >= 0)
                .ok_or_else(|| bad("a non-negative whole number"))
        };
        // grid2op stores the thresholds as float32.
        let ratio = || -> Result<f64, GridError> {
            value
                .as_f64()
                .filter(|v| v.is_finite() && *v >= 0.0)
                .map(|v| f64::from(v as f32))
                .ok_or_else(|| bad("a non-negative number"))
        };
        let flag = || -> Result<bool, GridError> { bool_of(value).ok_or_else(|| bad("a boolean")) };
        match key.as_str() {
            "NO_OVERFLOW_DISCONNECTION" => p.no_overflow_disconnection = flag()?,
            "NB_TIMESTEP_OVERFLOW_ALLOWED" | "NB_TIMESTEP_POWERFLOW_ALLOWED" => {
                p.nb_timestep_overflow_allowed = count()?
            }
            "NB_TIMESTEP_RECONNECTION" => p.nb_timestep_reconnection = count()?,
            "NB_TIMESTEP_COOLDOWN_LINE" | "NB_TIMESTEP_LINE_STATUS_REMODIF" => {
                p.nb_timestep_cooldown_line = count()?
            }
            "NB_TIMESTEP_COOLDOWN_SUB" | "NB_TIMESTEP_TOPOLOGY_REMODIF" => {
                p.nb_timestep_cooldown_sub = count()?
            }
            "HARD_OVERFLOW_THRESHOLD" => p.hard_overflow_threshold = ratio()?,
            "SOFT_OVERFLOW_THRESHOLD" => p.soft_overflow_threshold = ratio()?,
            "MAX_SUB_CHANGED" => p.max_sub_changed = count()? as usize,
            "MAX_LINE_STATUS_CHANGED" => p.max_line_status_changed = count()? as usize,
            k if NO_EFFECT.contains(&k) => {}
            k => match DEFAULT_ONLY.iter().find(|(name, _)| *name == k) {
                Some((_, fixed)) => {
                    let same = match fixed {
                        Fixed::Bool(b) => bool_of(value) == Some(*b),
                        Fixed::Int(n) => value.as_i64() == Some(*n),
                        Fixed::Float(x) => value.as_f64() == Some(*x),
                    };
                    if !same {
                        return Err(GridError::invalid(
                            shown,
                            format!(
                                "parameter {key} = {value}: gridsentry implements only grid2op's \
                                 default ({fixed:?}), so it refuses this dataset"
                            ),
                        ));
                    }
                }
                None => {
                    return Err(GridError::invalid(
                        shown,
                        format!(
                            "parameter {key} = {value}: not a grid2op 1.12.6 parameter that \
                             gridsentry implements"
                        ),
                    ));
                }
            },
        }
    }
    Ok(p)
}

/// grid2op's `Parameters._isok_txt`.
fn bool_of(value: &Value) -> Option<bool> {
    match value {
        Value::Bool(b) => Some(*b),
        Value::Number(n) => match n.as_i64() {
            Some(1) => Some(true),
            Some(0) => Some(false),
            _ => None,
        },
        Value::String(s) => match s.trim_matches('"') {
            "True" | "T" | "true" | "t" | "1" => Some(true),
            "False" | "F" | "false" | "f" | "0" => Some(false),
            _ => None,
        },
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_defaults_and_refuses_what_is_not_implemented() {
        let p = from_json(
            &serde_json::json!({"NB_TIMESTEP_RECONNECTION": 12, "HARD_OVERFLOW_THRESHOLD": 200,
                "NO_OVERFLOW_DISCONNECTION": "False", "ALARM_WINDOW_SIZE": 5,
                "IGNORE_MIN_UP_DOWN_TIME": true}),
            "p.json",
        )
        .expect("parses");
        assert_eq!(p.nb_timestep_reconnection, 12);
        assert_eq!(p.hard_overflow_threshold, 200.0);
        assert_eq!(p.nb_timestep_overflow_allowed, 2);
        let e = from_json(&serde_json::json!({"ENV_DC": true}), "p.json").expect_err("DC");
        assert!(e.to_string().contains("ENV_DC"), "{e}");
        let e = from_json(&serde_json::json!({"NO_SUCH_KEY": 1}), "p.json").expect_err("unknown");
        assert!(e.to_string().contains("NO_SUCH_KEY"), "{e}");
    }
}
