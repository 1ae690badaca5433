//! The Python-independent part of the bindings: the config (a JSON object), one environment with
//! its action table, observation encoder and chronic cycle, and the action mask. Everything here
//! returns `Err(String)` for the caller to turn into a Python exception; nothing panics on user data.

use std::path::{Path, PathBuf};

use serde_json::{Map, Value};

use gridsentry::env::action_table::{ActionTable, CompiledTable, TableAction, TableOptions};
use gridsentry::env::encoding::{ObsSpec, spec_for};
use gridsentry::env::opponent::{Opponent, Policy, Schedule};
use gridsentry::env::split::{self, Episode, Split};
use gridsentry::env::{Action, Env, Observation, Parameters, StepResult};
use gridsentry::grid::grid2op;
use gridsentry::policy::OnnxModel;
use gridsentry::policy::adversary::LearnedAdversary;

pub use gridsentry::env::opponent::DEFAULT_ATTACK_LINES;

/// The default `episode_length` of `episodes`: the paper's 864 steps (3 days at 5 minutes), as
/// `gridsentry scenarios` and `gridsentry eval`.
pub const EPISODE_LENGTH: usize = 864;

/// The dataset used when the config names none, relative to the working directory.
pub const DEFAULT_DATASET: &str = "data/l2rpn_case14_sandbox";

const KEYS: [&str; 15] = [
    "dataset",
    "chronics",
    "episodes",
    "episode_length",
    "max_steps",
    "adversary",
    "adversary_weights",
    "schedule",
    "attack_duration",
    "attack_lines",
    "seed",
    "table",
    "action_table",
    "thermal_limits",
    "parameters",
];
const TABLE_KEYS: [&str; 5] = [
    "add_alone_line",
    "drop_reference",
    "reconnections",
    "redispatch_steps",
    "drop_game_overs",
];

/// A configuration error: the message names the key.
fn bad<T>(key: &str, msg: impl std::fmt::Display) -> Result<T, String> {
    Err(format!("config[{key:?}]: {msg}"))
}

fn as_usize(v: &Value, key: &str) -> Result<usize, String> {
    match v.as_u64() {
        Some(x) => usize::try_from(x).or_else(|_| bad(key, format!("{x} is too large"))),
        None => bad(key, format!("expected a non-negative integer, got {v}")),
    }
}

fn as_bool(v: &Value, key: &str) -> Result<bool, String> {
    v.as_bool()
        .map_or_else(|| bad(key, format!("expected true or false, got {v}")), Ok)
}

fn as_str<'a>(v: &'a Value, key: &str) -> Result<&'a str, String> {
    v.as_str()
        .map_or_else(|| bad(key, format!("expected a string, got {v}")), Ok)
}

/// SplitMix64 finaliser: decorrelates derived seeds (per env of a VecEnv, per episode).
pub fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

const NOT_RUNNING: &str = "the episode is over (or was never started): call reset";

/// Which chronic a reset asks for.
pub enum ChronicRef {
    Next,
    Index(usize),
    Name(String),
    /// A split episode: its chronic, start row and length (max_steps capped by the config's).
    Episode(Episode),
}

/// What the Python side reports per step (no Python objects: built with the GIL released).
pub struct StepOut {
    pub reward: f64,
    pub done: bool,
    pub result: StepResult,
    pub attack_started: bool,
    /// Set when the step ended an episode: (Σ score, Σ reward, survived steps, steps).
    pub episode_end: Option<EpisodeEnd>,
    /// The episode's adversary (index into `Core::adversaries`), read before any auto-reset.
    pub adversary: usize,
    /// The split episode (global id of `env::split`) this step belongs to, if any.
    pub episode: Option<usize>,
}

/// One adversary an episode may be played against.
pub enum AdversaryKind {
    None,
    /// Uniform over the connected attackable lines (`opponent::Policy::Random`).
    Random,
    /// `policy::adversary::LearnedAdversary`: the best-scored connected attackable line.
    Learned(Box<LearnedAdversary>),
}

pub struct AdversaryChoice {
    /// "none", "random" or the model's absolute path (what the config and the infos show).
    pub label: String,
    pub kind: AdversaryKind,
}

#[derive(Clone, Copy, Debug, Default)]
pub struct EpisodeEnd {
    pub score: f64,
    pub reward: f64,
    pub survived: usize,
    pub steps: usize,
}

/// One environment as the bindings see it.
pub struct Core {
    pub env: Env,
    pub spec: ObsSpec,
    pub table: ActionTable,
    pub table_actions: Vec<Action>,
    /// Table entries that pass grid2op's ambiguity rules (independent of the state).
    compiled: CompiledTable,
    /// Dataset chronic indices this env cycles through.
    pub chronics: Vec<usize>,
    cycle: usize,
    pub max_steps: Option<usize>,
    pub seed: u64,
    episodes: u64,
    attack_duration: usize,
    /// The adversaries episodes are drawn among (`adversary` in the config) and their cumulative
    /// weights; one element = every episode against it.
    pub adversaries: Vec<AdversaryChoice>,
    cum_weights: Vec<f64>,
    /// The scheduled opponent (attackable lines + schedule) put in the env for an episode whose
    /// adversary is not "none".
    opponent: Option<Opponent>,
    /// This episode's adversary (index into `adversaries`).
    pub current_adversary: usize,
    /// The split's episodes this env samples from (`episodes` in the config), or None.
    pub episode_list: Option<Vec<Episode>>,
    /// A seeded permutation of `episode_list` walked by `reset(Next)`, reshuffled when used up.
    order: Vec<usize>,
    order_pos: usize,
    shuffles: u64,
    /// The split episode being played (global id), None for a reset by chronic.
    pub episode: Option<usize>,
    /// The normalised config (absolute dataset path): what pickling stores.
    pub config: Value,
    pub chronic: Option<usize>,
    ep: EpisodeEnd,
}

/// Step `env` with `action` against this episode's adversary (a learned one scores the lines from
/// the observation before the step, as `gridsentry episode` does).
fn step_env(
    env: &mut Env,
    adversary: &mut AdversaryKind,
    action: &Action,
) -> Result<StepResult, String> {
    match adversary {
        AdversaryKind::Learned(adv) => {
            let obs = env.observation().clone();
            let mut failed: Option<String> = None;
            let mut choose = |candidates: &[usize]| match adv.scores(&obs) {
                Ok(scores) => adv.pick(&scores, candidates),
                Err(e) => {
                    failed = Some(e.to_string());
                    None
                }
            };
            let r = env
                .step_with(action, Some(&mut choose))
                .map_err(|e| e.to_string());
            if let Some(e) = failed {
                return Err(format!("learned adversary: {e}"));
            }
            r
        }
        _ => env.step(action).map_err(|e| e.to_string()),
    }
}

/// Parse `adversary` (a name or a list of names) and `adversary_weights`.
fn parse_adversaries(
    v: Option<&Value>,
    weights: Option<&Value>,
    cwd: &Path,
) -> Result<(Vec<String>, Vec<f64>, Value), String> {
    let single = |x: &Value| -> Result<String, String> {
        let s = as_str(x, "adversary")?;
        if s == "none" || s == "random" {
            return Ok(s.to_string());
        }
        if s.ends_with(".onnx") {
            let p = PathBuf::from(s);
            let p = if p.is_absolute() { p } else { cwd.join(p) };
            return Ok(p.to_string_lossy().into_owned());
        }
        bad(
            "adversary",
            format!("expected \"none\", \"random\" or a learned adversary .onnx file, got {s:?}"),
        )
    };
    let (names, normal) = match v {
        None => (vec!["none".to_string()], None),
        Some(Value::Array(items)) => {
            if items.is_empty() {
                return bad("adversary", "an empty list");
            }
            let names = items.iter().map(single).collect::<Result<Vec<_>, _>>()?;
            let normal = Value::Array(names.iter().cloned().map(Value::from).collect());
            (names, Some(normal))
        }
        Some(x) => {
            let name = single(x)?;
            (vec![name.clone()], Some(Value::from(name)))
        }
    };
    let w = match weights {
        None => vec![1.0; names.len()],
        Some(Value::Array(items)) => {
            if items.len() != names.len() {
                return bad(
                    "adversary_weights",
                    format!("{} weights for {} adversaries", items.len(), names.len()),
                );
            }
            items
                .iter()
                .map(|x| match x.as_f64() {
                    Some(f) if f.is_finite() && f >= 0.0 => Ok(f),
                    _ => bad("adversary_weights", format!("{x} is not a number ≥ 0")),
                })
                .collect::<Result<Vec<_>, _>>()?
        }
        Some(x) => return bad("adversary_weights", format!("expected a list, got {x}")),
    };
    if w.iter().sum::<f64>() <= 0.0 {
        return bad("adversary_weights", "the weights sum to 0");
    }
    Ok((names, w, normal.unwrap_or(Value::from("none"))))
}

/// The `table` options and the sample states `(chronic, row)` of its game-over filter.
fn parse_table(v: &Value) -> Result<(TableOptions, Vec<(usize, usize)>), String> {
    let mut opts = TableOptions::default();
    let mut samples = Vec::new();
    let Some(map) = v.as_object() else {
        return bad("table", format!("expected a dict, got {v}"));
    };
    for (k, x) in map {
        let key = format!("table.{k}");
        match k.as_str() {
            "add_alone_line" => opts.add_alone_line = as_bool(x, &key)?,
            "drop_reference" => opts.drop_reference = as_bool(x, &key)?,
            "reconnections" => opts.reconnections = as_bool(x, &key)?,
            "redispatch_steps" => {
                let Some(items) = x.as_array() else {
                    return bad(&key, format!("expected a list of MW steps, got {x}"));
                };
                opts.redispatch_steps = items
                    .iter()
                    .map(|s| match s.as_f64() {
                        Some(mw) if mw.is_finite() && mw > 0.0 => Ok(mw),
                        _ => bad(&key, format!("{s} is not a positive number of MW")),
                    })
                    .collect::<Result<_, _>>()?;
            }
            "drop_game_overs" => {
                let pairs = x.as_array().map(|items| {
                    items
                        .iter()
                        .map(|p| match p.as_array().map(Vec::as_slice) {
                            Some([c, r]) => Some((c.as_u64()? as usize, r.as_u64()? as usize)),
                            _ => None,
                        })
                        .collect::<Option<Vec<_>>>()
                });
                match pairs.flatten() {
                    Some(p) => samples = p,
                    None => {
                        return bad(
                            &key,
                            format!("expected a list of [chronic index, row] pairs, got {x}"),
                        );
                    }
                }
            }
            other => {
                return bad(
                    "table",
                    format!("unknown key {other:?} (known: {})", TABLE_KEYS.join(", ")),
                );
            }
        }
    }
    Ok((opts, samples))
}

/// Check that a loaded table fits the grid (so `to_action` cannot index out of range).
fn check_table(table: &ActionTable, env: &Env) -> Result<(), String> {
    let lay = &env.layout;
    if table.grid != env.base.name {
        return Err(format!(
            "the table is for grid {:?}, the dataset is {:?}",
            table.grid, env.base.name
        ));
    }
    for (k, a) in table.actions.iter().enumerate() {
        let ok = match a {
            TableAction::DoNothing => true,
            TableAction::SetSubstation { sub, buses } => {
                *sub < lay.n_sub
                    && buses.len() == lay.sub_info[*sub]
                    && buses.iter().all(|b| (-1..=2).contains(b))
            }
            TableAction::Reconnect { line } => *line < lay.n_line,
            TableAction::Redispatch { generator, mw } => *generator < lay.n_gen && mw.is_finite(),
        };
        if !ok {
            return Err(format!("entry {k} ({a:?}) does not fit the grid"));
        }
    }
    Ok(())
}

fn parse_parameters(v: &Value) -> Result<Parameters, String> {
    let Some(user) = v.as_object() else {
        return bad("parameters", format!("expected a dict, got {v}"));
    };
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
        // Check each override alone first, so that an error names its field.
        let mut one = defaults.as_object().cloned().unwrap_or_default();
        one.insert(k.clone(), x.clone());
        if let Err(e) = serde_json::from_value::<Parameters>(Value::Object(one)) {
            return bad(&format!("parameters.{k}"), e);
        }
        merged.insert(k.clone(), x.clone());
    }
    serde_json::from_value(Value::Object(merged)).or_else(|e| bad("parameters", e))
}

impl Core {
    /// Build from a config object (see README.md for the keys). `cwd` resolves a relative dataset.
    pub fn new(config: &Value, cwd: &Path) -> Result<Core, String> {
        let Some(map) = config.as_object() else {
            return Err(format!("config: expected a dict, got {config}"));
        };
        for k in map.keys() {
            if !KEYS.contains(&k.as_str()) {
                return bad(k, format!("unknown key (known: {})", KEYS.join(", ")));
            }
        }
        let get = |k: &str| map.get(k).filter(|v| !v.is_null());
        let mut normal: Map<String, Value> = map.clone();

        let dataset = match get("dataset") {
            Some(v) => PathBuf::from(as_str(v, "dataset")?),
            None => PathBuf::from(DEFAULT_DATASET),
        };
        let dataset = if dataset.is_absolute() {
            dataset
        } else {
            cwd.join(dataset)
        };
        if !grid2op::is_dataset(&dataset) {
            return bad(
                "dataset",
                format!("{} is not a grid2op dataset folder", dataset.display()),
            );
        }
        normal.insert(
            "dataset".into(),
            Value::from(dataset.to_string_lossy().into_owned()),
        );
        let ds = grid2op::load(&dataset).or_else(|e| bad("dataset", e))?;
        let names: Vec<String> = ds
            .chronics
            .iter()
            .map(|p| {
                p.file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default()
            })
            .collect();
        let chronics: Vec<usize> = match get("chronics") {
            None => (0..names.len()).collect(),
            Some(Value::Array(items)) => items
                .iter()
                .map(|x| match x {
                    Value::String(s) => names
                        .iter()
                        .position(|n| n == s)
                        .map_or_else(|| bad("chronics", format!("no chronic named {s:?}")), Ok),
                    _ => {
                        let i = as_usize(x, "chronics")?;
                        if i < names.len() {
                            Ok(i)
                        } else {
                            bad(
                                "chronics",
                                format!("index {i} out of range ({} chronics)", names.len()),
                            )
                        }
                    }
                })
                .collect::<Result<_, _>>()?,
            Some(v) => return bad("chronics", format!("expected a list, got {v}")),
        };
        if chronics.is_empty() {
            return bad(
                "chronics",
                format!("no chronic selected ({} in the dataset)", names.len()),
            );
        }
        let max_steps = match get("max_steps") {
            None => None,
            Some(v) => match as_usize(v, "max_steps")? {
                0 => return bad("max_steps", "must be at least 1"),
                m => Some(m),
            },
        };
        let seed = match get("seed") {
            None => 0,
            Some(v) => v.as_u64().map_or_else(
                || bad("seed", format!("expected an integer ≥ 0, got {v}")),
                Ok,
            )?,
        };
        let (table_opts, samples) = match get("table") {
            None => (TableOptions::default(), vec![]),
            Some(v) => parse_table(v)?,
        };
        let table_file = match get("action_table") {
            None => None,
            Some(_) if get("table").is_some() => {
                return bad("action_table", "give either \"table\" or \"action_table\"");
            }
            Some(v) => {
                let path = PathBuf::from(as_str(v, "action_table")?);
                let path = if path.is_absolute() {
                    path
                } else {
                    cwd.join(path)
                };
                normal.insert(
                    "action_table".into(),
                    Value::from(path.to_string_lossy().into_owned()),
                );
                Some(path)
            }
        };

        let mut env = Env::new(ds).or_else(|e| bad("dataset", e))?;
        if let Some(v) = get("parameters") {
            env.params = parse_parameters(v)?;
        }
        if let Some(v) = get("thermal_limits") {
            let limits: Vec<f64> = match v.as_array() {
                Some(items) => items
                    .iter()
                    .map(|x| {
                        x.as_f64().map_or_else(
                            || bad("thermal_limits", format!("{x} is not a number")),
                            Ok,
                        )
                    })
                    .collect::<Result<_, _>>()?,
                None => return bad("thermal_limits", format!("expected a list, got {v}")),
            };
            env.set_thermal_limits(&limits)
                .or_else(|e| bad("thermal_limits", e))?;
        }

        let (adv_names, adv_weights, adv_normal) =
            parse_adversaries(get("adversary"), get("adversary_weights"), cwd)?;
        if get("adversary_weights").is_some() {
            normal.insert("adversary_weights".into(), Value::from(adv_weights.clone()));
        }
        normal.insert("adversary".into(), adv_normal);
        let schedule_name = match get("schedule") {
            None => "paper",
            Some(v) => as_str(v, "schedule")?,
        };
        if !["paper", "grid2op"].contains(&schedule_name) {
            return bad(
                "schedule",
                format!("expected \"paper\" or \"grid2op\", got {schedule_name:?}"),
            );
        }
        let attack_duration = match get("attack_duration") {
            None => None,
            Some(v) => match as_usize(v, "attack_duration")? {
                0 => return bad("attack_duration", "must be at least 1"),
                d => Some(d),
            },
        };
        let attack_names: Vec<String> = match get("attack_lines") {
            None => DEFAULT_ATTACK_LINES.iter().map(|s| s.to_string()).collect(),
            Some(Value::Array(items)) => items
                .iter()
                .map(|x| as_str(x, "attack_lines").map(str::to_string))
                .collect::<Result<_, _>>()?,
            Some(v) => return bad("attack_lines", format!("expected a list of names, got {v}")),
        };
        let spec = spec_for(&env.base.name, &env.layout, &env.gens);
        let mut duration = 0;
        let mut opponent = None;
        let mut adversaries = Vec::with_capacity(adv_names.len());
        let attacking = adv_names.iter().any(|n| n != "none");
        let mut lines = Vec::new();
        if attacking {
            lines = attack_names
                .iter()
                .map(|n| {
                    env.base.branch_index(n).map_or_else(
                        || bad("attack_lines", format!("no powerline named {n:?}")),
                        Ok,
                    )
                })
                .collect::<Result<Vec<usize>, String>>()?;
            if lines.is_empty() {
                return bad("attack_lines", "no line to attack");
            }
            let schedule = if schedule_name == "grid2op" {
                match Schedule::grid2op_default() {
                    Schedule::Budget {
                        attack_cooldown,
                        attack_duration: d,
                        budget_per_ts,
                        init_budget,
                    } => Schedule::Budget {
                        attack_cooldown,
                        attack_duration: attack_duration.unwrap_or(d),
                        budget_per_ts,
                        init_budget,
                    },
                    other => other,
                }
            } else {
                match Schedule::paper_default() {
                    Schedule::Periodic {
                        first,
                        every,
                        duration: d,
                    } => Schedule::Periodic {
                        first,
                        every,
                        duration: attack_duration.unwrap_or(d),
                    },
                    other => other,
                }
            };
            duration = match schedule {
                Schedule::Budget {
                    attack_duration, ..
                } => attack_duration,
                Schedule::Periodic { duration, .. } => duration,
            };
            opponent = Some(Opponent::new(lines.clone(), schedule, Policy::Random, seed));
        }
        for name in &adv_names {
            let kind = match name.as_str() {
                "none" => AdversaryKind::None,
                "random" => AdversaryKind::Random,
                path => {
                    let p = Path::new(path);
                    if !p.is_file() {
                        return bad("adversary", format!("{path}: no such file"));
                    }
                    // The model's own list of attackable lines, when it names one, must be ours
                    // (the logits are in that order).
                    let model = OnnxModel::load(p, None).or_else(|e| bad("adversary", e))?;
                    if let Some(names) = model.meta("gridsentry.attack_lines") {
                        let theirs: Vec<&str> = names.split(',').collect();
                        if theirs != attack_names.iter().map(String::as_str).collect::<Vec<_>>() {
                            return bad(
                                "adversary",
                                format!(
                                    "{path}: the model attacks [{names}], the config's attack_lines are [{}]",
                                    attack_names.join(",")
                                ),
                            );
                        }
                    }
                    drop(model);
                    let adv = LearnedAdversary::load(p, spec.clone(), lines.clone(), None)
                        .or_else(|e| bad("adversary", e))?;
                    AdversaryKind::Learned(Box::new(adv))
                }
            };
            adversaries.push(AdversaryChoice {
                label: name.clone(),
                kind,
            });
        }
        let mut cum_weights = Vec::with_capacity(adv_weights.len());
        let mut acc = 0.0;
        for w in &adv_weights {
            acc += w;
            cum_weights.push(acc);
        }
        env.opponent = opponent.clone();

        let episode_length = match get("episode_length") {
            None => None,
            Some(_) if get("episodes").is_none() => {
                return bad("episode_length", "only with \"episodes\"");
            }
            Some(v) => match as_usize(v, "episode_length")? {
                0 => return bad("episode_length", "must be at least 1"),
                n => Some(n),
            },
        };
        let episode_list = match get("episodes") {
            None => None,
            Some(v) => {
                let which = as_str(v, "episodes")?;
                let split_of = match which {
                    "all" => None,
                    other => Some(Split::parse(other).map_or_else(
                        || {
                            bad(
                                "episodes",
                                format!("expected \"train\", \"validation\", \"test\" or \"all\", got {other:?}"),
                            )
                        },
                        Ok,
                    )?),
                };
                let length = episode_length.unwrap_or(EPISODE_LENGTH);
                normal.insert("episode_length".into(), Value::from(length));
                let list: Vec<Episode> =
                    split::episodes(&env.chronics, length, split::BadChronics::Fail)
                        .or_else(|e| bad("episodes", e.to_string()))?
                        .episodes
                        .into_iter()
                        .filter(|e| split_of.is_none_or(|s| e.split == s))
                        .filter(|e| chronics.contains(&e.chronic))
                        .collect();
                if list.is_empty() {
                    return bad(
                        "episodes",
                        format!(
                            "no {which} episode of {length} steps in the chronics selected (the split of \
                             src/env/split.rs cuts episodes at rows 0, {length}, …)"
                        ),
                    );
                }
                Some(list)
            }
        };

        let table = match table_file {
            Some(path) => {
                let text = std::fs::read_to_string(&path)
                    .or_else(|e| bad("action_table", format!("{}: {e}", path.display())))?;
                let table: ActionTable = serde_json::from_str(&text).or_else(|e| {
                    bad(
                        "action_table",
                        format!("{}: not an action table: {e}", path.display()),
                    )
                })?;
                check_table(&table, &env)
                    .or_else(|e| bad("action_table", format!("{}: {e}", path.display())))?;
                table
            }
            None => {
                let mut table = ActionTable::build(&env.base, &env.layout, &env.gens, &table_opts);
                if !samples.is_empty() {
                    if let Some(&(c, _)) = samples.iter().find(|(c, _)| *c >= env.chronics.len()) {
                        return bad(
                            "table.drop_game_overs",
                            format!("chronic index {c} out of range"),
                        );
                    }
                    // The filter must not see the adversary (simulate ignores it anyway).
                    let opponent = env.opponent.take();
                    let removed = table.drop_game_overs(&mut env, &samples);
                    env.opponent = opponent;
                    removed.or_else(|e| bad("table.drop_game_overs", e))?;
                }
                table
            }
        };
        let compiled = CompiledTable::new(table.clone(), &env.layout, &env.gens);
        let table_actions = compiled.actions.clone();
        Ok(Core {
            env,
            spec,
            table,
            table_actions,
            compiled,
            chronics,
            cycle: 0,
            max_steps,
            seed,
            episodes: 0,
            attack_duration: duration,
            adversaries,
            cum_weights,
            opponent,
            current_adversary: 0,
            order: Vec::new(),
            order_pos: episode_list.as_ref().map_or(0, Vec::len),
            shuffles: 0,
            episode_list,
            episode: None,
            config: Value::Object(normal),
            chronic: None,
            ep: EpisodeEnd::default(),
        })
    }

    /// The next split episode of the seeded permutation (reshuffled when it is used up).
    fn next_episode(&mut self) -> Option<Episode> {
        let n = self.episode_list.as_ref()?.len();
        if self.order_pos >= n || self.order.len() != n {
            self.order = (0..n).collect();
            let base = mix(self.seed ^ 0x5EED_5EED_0000_0001, self.shuffles);
            for i in (1..n).rev() {
                let j = (mix(base, i as u64) % (i as u64 + 1)) as usize;
                self.order.swap(i, j);
            }
            self.shuffles += 1;
            self.order_pos = 0;
        }
        let k = self.order[self.order_pos];
        self.order_pos += 1;
        self.episode_list.as_ref().map(|l| l[k].clone())
    }

    /// The split episode with this global id, among the configured ones.
    pub fn find_episode(&self, id: usize) -> Result<Episode, String> {
        let Some(list) = self.episode_list.as_ref() else {
            return Err("reset(episode=…) needs the \"episodes\" config key".into());
        };
        list.iter().find(|e| e.id == id).cloned().ok_or_else(|| {
            format!(
                "episode {id} is not one of the {} configured episodes (ids {:?})",
                list.len(),
                list.iter().map(|e| e.id).collect::<Vec<_>>()
            )
        })
    }

    /// Draw this episode's adversary (seeded) and put its opponent in the env.
    fn pick_adversary(&mut self, seed: u64) {
        let k = if self.adversaries.len() <= 1 {
            0
        } else {
            let total = self.cum_weights.last().copied().unwrap_or(1.0);
            let u = (mix(seed, 0xADE5_A000_0000_0001) >> 11) as f64 / (1u64 << 53) as f64 * total;
            self.cum_weights
                .iter()
                .position(|&c| u < c)
                .unwrap_or(self.adversaries.len() - 1)
        };
        self.current_adversary = k;
        self.env.opponent = match self.adversaries[k].kind {
            AdversaryKind::None => None,
            _ => self.opponent.clone(),
        };
    }

    /// Dataset chronic folder names.
    pub fn chronic_name(&self, i: usize) -> String {
        self.env
            .chronics
            .get(i)
            .and_then(|p| p.file_name())
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// Start the chronic cycle at position `k` (VecEnv spreads its envs over the chronics).
    pub fn set_cycle(&mut self, k: usize) {
        self.cycle = k;
    }

    pub fn reset(
        &mut self,
        chronic: ChronicRef,
        start: usize,
        seed: Option<u64>,
    ) -> Result<(), String> {
        let mut start = start;
        let mut max_steps = self.max_steps;
        let mut episode = None;
        let chronic = match chronic {
            ChronicRef::Next if self.episode_list.is_some() => match self.next_episode() {
                Some(e) => ChronicRef::Episode(e),
                None => ChronicRef::Next,
            },
            other => other,
        };
        let idx = match chronic {
            ChronicRef::Episode(e) => {
                start = e.start;
                max_steps = Some(self.max_steps.map_or(e.length, |m| m.min(e.length)));
                episode = Some(e.id);
                e.chronic
            }
            ChronicRef::Next => {
                let i = self.chronics[self.cycle % self.chronics.len()];
                self.cycle = (self.cycle + 1) % self.chronics.len();
                i
            }
            ChronicRef::Index(i) => {
                if i >= self.env.chronics.len() {
                    return Err(format!(
                        "chronic index {i} out of range ({} chronics)",
                        self.env.chronics.len()
                    ));
                }
                i
            }
            ChronicRef::Name(name) => (0..self.env.chronics.len())
                .find(|&i| self.chronic_name(i) == name)
                .ok_or_else(|| format!("no chronic named {name:?}"))?,
        };
        let seed = seed.unwrap_or_else(|| mix(self.seed, self.episodes));
        self.episodes += 1;
        self.chronic = None;
        self.episode = None;
        self.pick_adversary(seed);
        self.env
            .reset(idx, start, max_steps, seed)
            .map_err(|e| e.to_string())?;
        self.chronic = Some(idx);
        self.episode = episode;
        self.ep = EpisodeEnd::default();
        Ok(())
    }

    pub fn encode_current(&self, out: &mut [f32]) -> Result<(), String> {
        self.spec.encode(self.env.observation(), out)
    }

    /// Check an action id against the table.
    pub fn check_id(&self, id: i64) -> Result<usize, String> {
        usize::try_from(id)
            .ok()
            .filter(|&i| i < self.table_actions.len())
            .ok_or_else(|| {
                format!(
                    "action id {id} out of range (the table has {} actions)",
                    self.table_actions.len()
                )
            })
    }

    pub fn parse_action(&self, value: &Value) -> Result<Action, String> {
        Action::from_grid2op(value, &self.env.layout, &self.env.base).map_err(|e| e.to_string())
    }

    /// Forget the episode count and use a new base seed (episode k resets the opponent with
    /// `mix(seed, k)`).
    pub fn reseed(&mut self, seed: u64) {
        self.seed = seed;
        self.episodes = 0;
        self.shuffles = 0;
        self.order_pos = self.episode_list.as_ref().map_or(0, Vec::len);
    }

    /// One step with a parsed action. Err(usage) when no episode is running.
    pub fn step(&mut self, action: &Action) -> Result<StepOut, String> {
        if self.chronic.is_none() || self.env.is_done() {
            return Err(NOT_RUNNING.into());
        }
        let adv = &mut self.adversaries[self.current_adversary].kind;
        let r = step_env(&mut self.env, adv, action)?;
        Ok(self.account(r))
    }

    /// One step with table action `id` (checked by the caller or here).
    pub fn step_id(&mut self, id: usize) -> Result<StepOut, String> {
        let n = self.table_actions.len();
        let Some(action) = self.table_actions.get(id) else {
            return Err(format!(
                "action id {id} out of range (the table has {n} actions)"
            ));
        };
        if self.chronic.is_none() || self.env.is_done() {
            return Err(NOT_RUNNING.into());
        }
        let adv = &mut self.adversaries[self.current_adversary].kind;
        let r = step_env(&mut self.env, adv, action)?;
        Ok(self.account(r))
    }

    fn account(&mut self, r: StepResult) -> StepOut {
        self.ep.steps += 1;
        self.ep.reward += r.reward;
        self.ep.score += r.score;
        if r.obs.is_some() {
            self.ep.survived += 1;
        }
        let attack_started = r.info.opponent_attack_line.is_some()
            && r.info.opponent_attack_duration == self.attack_duration;
        StepOut {
            reward: r.reward,
            done: r.done,
            attack_started,
            episode_end: r.done.then_some(self.ep),
            adversary: self.current_adversary,
            episode: self.episode,
            result: r,
        }
    }

    /// Whether each table action would be legal now (and is not a no-op reconnection).
    pub fn action_mask(&self, out: &mut [bool]) {
        self.compiled.legal_mask(&self.env, out);
    }

    /// `action_mask` for an observation given from outside (same rules).
    pub fn action_mask_for(&self, obs: &gridsentry::env::Observation, out: &mut [bool]) {
        self.compiled
            .legal_mask_for(obs, &self.env.params, &self.env.layout, out);
    }
}

/// Returns the values of a raw observation field, or None when it is absent.
pub type FieldSource<'a> = dyn FnMut(&str) -> Result<Option<Vec<f64>>, String> + 'a;

/// Build an `Observation` from named raw vectors (the encoder's inputs); `get` returns the
/// values of a field or None when absent.
pub fn observation_from(get: &mut FieldSource<'_>) -> Result<Observation, String> {
    let mut need = |k: &str| -> Result<Vec<f64>, String> {
        get(k)?.ok_or_else(|| format!("raw observation: missing {k:?}"))
    };
    let ints = |k: &str, v: Vec<f64>| -> Result<Vec<i32>, String> {
        v.iter()
            .enumerate()
            .map(|(i, &x)| {
                if x.fract() == 0.0 && x.abs() < 1e9 {
                    Ok(x as i32)
                } else {
                    Err(format!("raw observation: {k}[{i}] = {x} is not an integer"))
                }
            })
            .collect()
    };
    let mut o = Observation {
        rho: need("rho")?,
        p_or: need("p_or")?,
        gen_p: need("gen_p")?,
        gen_q: need("gen_q")?,
        load_p: need("load_p")?,
        load_q: need("load_q")?,
        actual_dispatch: need("actual_dispatch")?,
        target_dispatch: need("target_dispatch")?,
        ..Default::default()
    };
    o.line_status = need("line_status")?.iter().map(|&x| x != 0.0).collect();
    o.topo_vect = ints("topo_vect", need("topo_vect")?)?;
    o.timestep_overflow = ints("timestep_overflow", need("timestep_overflow")?)?;
    o.time_before_cooldown_line = ints(
        "time_before_cooldown_line",
        need("time_before_cooldown_line")?,
    )?;
    o.time_before_cooldown_sub = ints(
        "time_before_cooldown_sub",
        need("time_before_cooldown_sub")?,
    )?;
    Ok(o)
}
