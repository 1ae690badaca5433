//! The env config (a JSON object from Python) as one serde type: unknown keys are refused, `null`
//! means the key is absent, and an error names the key it is about. The table options are the
//! root crate's `TableOptions`, the parameters its `Parameters`, the adversary names its
//! `AdversaryKind`; what needs the loaded dataset (chronic names, line names, files) is checked
//! by `Core::new`.

use serde::Deserialize;
use serde::de::DeserializeOwned;
use serde_json::{Map, Value};

/// The keys of a `gridsentry.Env` / `VecEnv` config (see tools/py/README.md).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    pub dataset: Option<String>,
    pub chronics: Option<Vec<ChronicSel>>,
    pub episodes: Option<String>,
    pub episode_length: Option<usize>,
    pub max_steps: Option<usize>,
    pub adversary: Option<OneOrMany>,
    pub adversary_weights: Option<Vec<f64>>,
    pub schedule: Option<String>,
    pub attack_duration: Option<usize>,
    pub attack_lines: Option<Vec<String>>,
    pub seed: Option<u64>,
    /// `TableOptions` plus `drop_game_overs` (see [`table_options`]).
    pub table: Option<Map<String, Value>>,
    pub action_table: Option<String>,
    pub thermal_limits: Option<Vec<f64>>,
    /// Overrides of `env::Parameters` (see [`parameters`]).
    pub parameters: Option<Map<String, Value>>,
    /// The daemon whose decisions `expert_action` returns (see `expert::ExpertSpec`).
    pub expert: Option<crate::expert::ExpertSpec>,
}

/// A chronic by folder name or by index.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum ChronicSel {
    Index(usize),
    Name(String),
}

/// `adversary`: one name or a list drawn per episode.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

/// A configuration error: the message names the key.
pub fn bad<T>(key: &str, msg: impl std::fmt::Display) -> Result<T, String> {
    Err(format!("config[{key:?}]: {msg}"))
}

/// `map` as `T` (every field optional, unknown ones refused). On an error, each key is tried
/// alone so that the message names the one at fault.
fn from_map<T: DeserializeOwned>(map: &Map<String, Value>, prefix: &str) -> Result<T, String> {
    serde_json::from_value(Value::Object(map.clone())).or_else(|whole| {
        for (k, v) in map {
            let one = Map::from_iter([(k.clone(), v.clone())]);
            if let Err(e) = serde_json::from_value::<T>(Value::Object(one)) {
                return bad(&format!("{prefix}{k}"), e);
            }
        }
        bad(prefix.trim_end_matches('.'), whole)
    })
}

impl EnvConfig {
    pub fn from_value(config: &Value) -> Result<EnvConfig, String> {
        let Some(map) = config.as_object() else {
            return Err(format!("config: expected a dict, got {config}"));
        };
        from_map(map, "")
    }
}

/// The `table` options (`TableOptions`, its defaults for missing keys) and the sample states
/// `(chronic, row)` of its game-over filter (`drop_game_overs`).
pub fn table_options(
    map: &Map<String, Value>,
) -> Result<
    (
        gridsentry::env::action_table::TableOptions,
        Vec<(usize, usize)>,
    ),
    String,
> {
    let mut map = map.clone();
    let samples = match map.remove("drop_game_overs") {
        None | Some(Value::Null) => Vec::new(),
        Some(x) => serde_json::from_value::<Vec<(usize, usize)>>(x.clone()).or_else(|_| {
            bad(
                "table.drop_game_overs",
                format!("expected a list of [chronic index, row] pairs, got {x}"),
            )
        })?,
    };
    let opts: gridsentry::env::action_table::TableOptions = from_map(&map, "table.")?;
    if let Some(s) = opts
        .redispatch_steps
        .iter()
        .find(|mw| !(mw.is_finite() && **mw > 0.0))
    {
        return bad(
            "table.redispatch_steps",
            format!("{s} is not a positive number of MW"),
        );
    }
    Ok((opts, samples))
}

/// `env::Parameters` with the given overrides (grid2op's defaults for the rest). Each override
/// is checked alone first, so that an error names its field.
pub fn parameters(user: &Map<String, Value>) -> Result<gridsentry::env::Parameters, String> {
    use gridsentry::env::Parameters;
    let defaults = serde_json::to_value(Parameters::default()).map_err(|e| e.to_string())?;
    let mut merged = defaults.as_object().cloned().unwrap_or_default();
    for (k, x) in user {
        if !merged.contains_key(k) {
            let known: Vec<&str> = merged.keys().map(String::as_str).collect();
            return bad(
                "parameters",
                format!("unknown key {k:?} (known: {})", known.join(", ")),
            );
        }
        let mut one = defaults.as_object().cloned().unwrap_or_default();
        one.insert(k.clone(), x.clone());
        if let Err(e) = serde_json::from_value::<Parameters>(Value::Object(one)) {
            return bad(&format!("parameters.{k}"), e);
        }
        merged.insert(k.clone(), x.clone());
    }
    serde_json::from_value(Value::Object(merged)).or_else(|e| bad("parameters", e))
}
