//! The Python-independent part of the bindings: the config (a JSON object), one environment with
//! its action table, observation encoder and chronic cycle, and the action mask. Everything here
//! returns `Err(String)` for the caller to turn into a Python exception; nothing panics on user data.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde_json::{Map, Value};

use crate::config::{ChronicSel, EnvConfig, OneOrMany, bad};
use crate::expert::DaemonExpert;

use gridsentry::env::action_table::{ActionTable, CompiledTable, TableOptions};
use gridsentry::env::encoding::{ObsSpec, spec_for};
use gridsentry::env::opponent::{AdversaryKind as AdversarySpec, Opponent, Policy, Schedule};
use gridsentry::env::split::{self, Episode, Split};
use gridsentry::env::stored_tables;
use gridsentry::env::weighted_opponent::dataset_opponent;
use gridsentry::env::{Action, Env, Observation, StepResult};
use gridsentry::grid::{dataset_features, grid2op};
use gridsentry::policy::OnnxModel;
use gridsentry::policy::adversary::LearnedAdversary;

pub use gridsentry::env::opponent::DEFAULT_ATTACK_LINES;

/// The default `episode_length` of `episodes`: the paper's 864 steps (3 days at 5 minutes), as
/// `gridsentry scenarios` and `gridsentry eval`.
pub const EPISODE_LENGTH: usize = 864;

/// The dataset used when the config names none, relative to the working directory.
pub const DEFAULT_DATASET: &str = "data/l2rpn_case14_sandbox";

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
const EXPERT_PANICKED: &str = "expert: an earlier decision panicked";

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
    /// The dataset's own opponent (its config.py: `gridsentry eval --adversary dataset`).
    Dataset,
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
    /// The adversaries episodes are drawn among (`adversary` in the config) and their cumulative
    /// weights; one element = every episode against it.
    pub adversaries: Vec<AdversaryChoice>,
    cum_weights: Vec<f64>,
    /// The scheduled opponent (attackable lines + schedule) put in the env for an episode whose
    /// adversary is "random" or learned.
    opponent: Option<Opponent>,
    /// The dataset's own opponent, for an episode whose adversary is "dataset".
    dataset_opponent: Option<Opponent>,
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
    /// The seed of the episode being played (its adversary's draws: `gridsentry eval` gives
    /// episode `id` the seed `--seed` + `id`), None before the first reset.
    pub episode_seed: Option<u64>,
    ep: EpisodeEnd,
    /// The `expert` config's daemon (`expert::DaemonExpert`), asked on every step played; in a
    /// mutex because a pyclass is `Sync` and the agent's speculation channel is not.
    pub expert: Option<Mutex<DaemonExpert>>,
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

/// `adversary` (a name or a list of names, each read by the root crate's `AdversaryKind`) and
/// `adversary_weights`: the labels (a learned model's path made absolute), the weights and the
/// normalised config value.
fn parse_adversaries(
    v: Option<&OneOrMany>,
    weights: Option<&[f64]>,
    cwd: &Path,
) -> Result<(Vec<String>, Vec<f64>, Value), String> {
    let single = |s: &str| -> Result<String, String> {
        match AdversarySpec::parse(s) {
            Ok(AdversarySpec::None) => Ok("none".to_string()),
            Ok(AdversarySpec::Random) => Ok("random".to_string()),
            Ok(AdversarySpec::Learned(path)) => {
                let p = PathBuf::from(path);
                let p = if p.is_absolute() { p } else { cwd.join(p) };
                Ok(p.to_string_lossy().into_owned())
            }
            Ok(AdversarySpec::Dataset) => Ok("dataset".to_string()),
            Err(_) => bad(
                "adversary",
                format!(
                    "expected \"none\", \"random\", \"dataset\" or a learned adversary .onnx \
                     file, got {s:?}"
                ),
            ),
        }
    };
    let (names, normal) = match v {
        None => (vec!["none".to_string()], None),
        Some(OneOrMany::Many(items)) => {
            if items.is_empty() {
                return bad("adversary", "an empty list");
            }
            let names = items
                .iter()
                .map(|s| single(s))
                .collect::<Result<Vec<_>, _>>()?;
            let normal = Value::Array(names.iter().cloned().map(Value::from).collect());
            (names, Some(normal))
        }
        Some(OneOrMany::One(x)) => {
            let name = single(x)?;
            (vec![name.clone()], Some(Value::from(name)))
        }
    };
    let w = match weights {
        None => vec![1.0; names.len()],
        Some(items) => {
            if items.len() != names.len() {
                return bad(
                    "adversary_weights",
                    format!("{} weights for {} adversaries", items.len(), names.len()),
                );
            }
            if let Some(x) = items.iter().find(|f| !(f.is_finite() && **f >= 0.0)) {
                return bad("adversary_weights", format!("{x} is not a number ≥ 0"));
            }
            items.to_vec()
        }
    };
    if w.iter().sum::<f64>() <= 0.0 {
        return bad("adversary_weights", "the weights sum to 0");
    }
    Ok((names, w, normal.unwrap_or(Value::from("none"))))
}

impl Core {
    /// Build from a config object (see README.md for the keys). `cwd` resolves a relative dataset.
    pub fn new(config: &Value, cwd: &Path) -> Result<Core, String> {
        let cfg = EnvConfig::from_value(config)?;
        let mut normal: Map<String, Value> = config.as_object().cloned().unwrap_or_default();

        let dataset = PathBuf::from(cfg.dataset.as_deref().unwrap_or(DEFAULT_DATASET));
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
        let chronics: Vec<usize> = match &cfg.chronics {
            None => (0..names.len()).collect(),
            Some(items) => items
                .iter()
                .map(|x| match x {
                    ChronicSel::Name(s) => names
                        .iter()
                        .position(|n| n == s)
                        .map_or_else(|| bad("chronics", format!("no chronic named {s:?}")), Ok),
                    &ChronicSel::Index(i) => {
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
        };
        if chronics.is_empty() {
            return bad(
                "chronics",
                format!("no chronic selected ({} in the dataset)", names.len()),
            );
        }
        let max_steps = match cfg.max_steps {
            Some(0) => return bad("max_steps", "must be at least 1"),
            m => m,
        };
        let seed = cfg.seed.unwrap_or(0);
        let (table_opts, samples) = match &cfg.table {
            None => (TableOptions::default(), vec![]),
            Some(map) => crate::config::table_options(map)?,
        };
        let table_file = match &cfg.action_table {
            None => None,
            Some(_) if cfg.table.is_some() => {
                return bad("action_table", "give either \"table\" or \"action_table\"");
            }
            Some(v) => {
                let path = PathBuf::from(v);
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
        if let Some(map) = &cfg.parameters {
            env.params = crate::config::parameters(map)?;
        }
        if let Some(limits) = &cfg.thermal_limits {
            env.set_thermal_limits(limits)
                .or_else(|e| bad("thermal_limits", e))?;
        }

        let (adv_names, adv_weights, adv_normal) = parse_adversaries(
            cfg.adversary.as_ref(),
            cfg.adversary_weights.as_deref(),
            cwd,
        )?;
        if cfg.adversary_weights.is_some() {
            normal.insert("adversary_weights".into(), Value::from(adv_weights.clone()));
        }
        normal.insert("adversary".into(), adv_normal);
        let schedule_name = cfg.schedule.as_deref().unwrap_or("paper");
        let schedule = Schedule::named(schedule_name, cfg.attack_duration).or_else(|_| {
            bad(
                "schedule",
                format!("expected \"paper\" or \"grid2op\", got {schedule_name:?}"),
            )
        })?;
        if cfg.attack_duration == Some(0) {
            return bad("attack_duration", "must be at least 1");
        }
        let attack_names: Vec<String> = match &cfg.attack_lines {
            None => DEFAULT_ATTACK_LINES.iter().map(|s| s.to_string()).collect(),
            Some(names) => names.clone(),
        };
        let spec = spec_for(&env.base.name, &env.layout, &env.gens);
        let mut opponent = None;
        let mut adversaries = Vec::with_capacity(adv_names.len());
        let attacking = adv_names.iter().any(|n| n != "none" && n != "dataset");
        let dataset_opponent = if adv_names.iter().any(|n| n == "dataset") {
            let config = dataset_features::opponent(&dataset)
                .or_else(|e| bad("adversary", e))?
                .map_or_else(
                    || {
                        bad(
                            "adversary",
                            format!(
                                "\"dataset\": {} declares no opponent in its config.py",
                                dataset.display()
                            ),
                        )
                    },
                    Ok,
                )?;
            Some(
                dataset_opponent(&config, &env.base, seed)
                    .or_else(|e| bad("adversary", format!("\"dataset\": {e}")))?,
            )
        } else {
            None
        };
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
            opponent = Some(Opponent::new(lines.clone(), schedule, Policy::Random, seed));
        }
        for name in &adv_names {
            let kind = match name.as_str() {
                "none" => AdversaryKind::None,
                "random" => AdversaryKind::Random,
                "dataset" => AdversaryKind::Dataset,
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

        let episode_length = match cfg.episode_length {
            None => None,
            Some(_) if cfg.episodes.is_none() => {
                return bad("episode_length", "only with \"episodes\"");
            }
            Some(0) => return bad("episode_length", "must be at least 1"),
            n => n,
        };
        let episode_list = match &cfg.episodes {
            None => None,
            Some(which) => {
                let which = which.as_str();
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
                // The one check of a table against its grid, the stored tables' own.
                stored_tables::parse_checked(
                    &env.base.name,
                    &text,
                    &env.layout,
                    &env.gens,
                    &env.storage,
                )
                .or_else(|e| bad("action_table", format!("{}: {e}", path.display())))?
            }
            // Neither "table" nor "action_table": the grid's stored reduced table when it has
            // one (the 36-bus grids), the table the Rust side's agents use
            // (`node::setup::action_table`); else the enumeration from `table`'s options.
            None => match cfg
                .table
                .is_none()
                .then(|| {
                    stored_tables::stored(&env.base.name, &env.layout, &env.gens, &env.storage)
                })
                .flatten()
            {
                Some(stored) => stored.or_else(|e| bad("action_table", e.to_string()))?,
                None => {
                    let mut table =
                        ActionTable::build(&env.base, &env.layout, &env.gens, &table_opts);
                    if !samples.is_empty() {
                        if let Some(&(c, _)) =
                            samples.iter().find(|(c, _)| *c >= env.chronics.len())
                        {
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
            },
        };
        let compiled = CompiledTable::new(table.clone(), &env.layout, &env.gens, &env.storage);
        let table_actions = compiled.actions.clone();
        let expert = match cfg.expert {
            None => None,
            Some(spec) => {
                let spec = spec.normalised(cwd);
                normal.insert(
                    "expert".into(),
                    serde_json::to_value(&spec).or_else(|e| bad("expert", e))?,
                );
                Some(Mutex::new(DaemonExpert::new(
                    &env, &dataset, &table, &spec,
                )?))
            }
        };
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
            adversaries,
            cum_weights,
            opponent,
            dataset_opponent,
            current_adversary: 0,
            order: Vec::new(),
            order_pos: episode_list.as_ref().map_or(0, Vec::len),
            shuffles: 0,
            episode_list,
            episode: None,
            config: Value::Object(normal),
            chronic: None,
            episode_seed: None,
            ep: EpisodeEnd::default(),
            expert,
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
            AdversaryKind::Dataset => self.dataset_opponent.clone(),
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
        self.episode_seed = None;
        self.pick_adversary(seed);
        self.env
            .reset(idx, start, max_steps, seed)
            .map_err(|e| e.to_string())?;
        self.chronic = Some(idx);
        self.episode = episode;
        self.episode_seed = Some(seed);
        self.ep = EpisodeEnd::default();
        if let Some(e) = &mut self.expert {
            e.get_mut().map_err(|_| EXPERT_PANICKED)?.reset();
        }
        Ok(())
    }

    /// Err(usage) when no episode is running (before the first reset, or after the end of one).
    pub fn running(&self) -> Result<(), String> {
        if self.chronic.is_none() || self.env.is_done() {
            return Err(NOT_RUNNING.into());
        }
        Ok(())
    }

    /// The `expert` config's label of the current state (None without one): the table index the
    /// daemon applies here, decided once per step. Err(usage), the daemon not asked, when no
    /// episode is running.
    pub fn daemon_expert_action(&mut self) -> Option<Result<usize, String>> {
        if self.expert.is_some()
            && let Err(e) = self.running()
        {
            return Some(Err(e));
        }
        let expert = self.expert.as_mut()?;
        let (episode, step) = (self.episodes, self.env.current_step());
        Some(match expert.get_mut() {
            Ok(e) => Ok(e.choose(&self.env, episode, step)),
            Err(_) => Err(EXPERT_PANICKED.into()),
        })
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
        self.ready_to_step()?;
        let adv = &mut self.adversaries[self.current_adversary].kind;
        let r = step_env(&mut self.env, adv, action)?;
        Ok(self.account(r))
    }

    /// One step with table action `id` (checked by the caller or here).
    pub fn step_id(&mut self, id: usize) -> Result<StepOut, String> {
        let n = self.table_actions.len();
        if id >= n {
            return Err(format!(
                "action id {id} out of range (the table has {n} actions)"
            ));
        }
        self.ready_to_step()?;
        let adv = &mut self.adversaries[self.current_adversary].kind;
        let r = step_env(&mut self.env, adv, &self.table_actions[id])?;
        Ok(self.account(r))
    }

    /// Err(usage) when no episode is running; else the expert (if any) has seen this state.
    fn ready_to_step(&mut self) -> Result<(), String> {
        self.running()?;
        match self.daemon_expert_action() {
            Some(Err(e)) => Err(e),
            _ => Ok(()),
        }
    }

    fn account(&mut self, r: StepResult) -> StepOut {
        self.ep.steps += 1;
        self.ep.reward += r.reward;
        self.ep.score += r.score;
        if r.obs.is_some() {
            self.ep.survived += 1;
        }
        let attack_started = r.info.opponent_attack_started;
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
        self.compiled.legal_mask_for(
            obs,
            &self.env.params,
            &self.env.rules,
            &self.env.layout,
            out,
        );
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
