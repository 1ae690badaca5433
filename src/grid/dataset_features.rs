//! The grid2op features a dataset folder asks for (its `config.py` classes and keys, its extra
//! files), checked against what gridsentry implements: a dataset that needs a feature we do not
//! implement is refused at load time with an error naming it. Also reads the dataset's own
//! opponent settings. `config.py` is Python; only its top-level assignments are read, with a
//! small evaluator for literals (numbers, strings, lists, dicts, `*`/`+`/`-`, names assigned
//! earlier at top level), which is what grid2op's shipped configs use.

use std::collections::HashMap;
use std::path::Path;

use super::GridError;

/// A value of `config.py`, as far as the evaluator understands it.
#[derive(Clone, Debug, PartialEq)]
pub enum ConfigValue {
    Number(f64),
    Str(String),
    Bool(bool),
    None,
    /// A name that no top-level assignment defines (an imported class, for instance).
    Name(String),
    List(Vec<ConfigValue>),
    Dict(Vec<(String, ConfigValue)>),
    /// Something the evaluator does not understand (a call, a comprehension, ...).
    Unparsed(String),
}

impl ConfigValue {
    fn as_f64(&self) -> Option<f64> {
        match self {
            ConfigValue::Number(v) => Some(*v),
            _ => None,
        }
    }
    /// The class name of a `*_class` entry (None for Python's `None`).
    fn class_name(&self) -> Option<&str> {
        match self {
            ConfigValue::Name(n) => Some(n.rsplit('.').next().unwrap_or(n)),
            _ => None,
        }
    }
    fn get(&self, key: &str) -> Option<&ConfigValue> {
        match self {
            ConfigValue::Dict(entries) => entries.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }
}

/// The `config = {...}` dict of a grid2op `config.py`, its entries in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetConfig {
    pub entries: Vec<(String, ConfigValue)>,
}

impl DatasetConfig {
    pub fn parse(text: &str, path: &str) -> Result<DatasetConfig, GridError> {
        let mut vars: HashMap<String, ConfigValue> = HashMap::new();
        for (name, expr) in top_level_assignments(text) {
            let value = Evaluator::new(&expr, &vars).value();
            vars.insert(name, value);
        }
        match vars.remove("config") {
            Some(ConfigValue::Dict(entries)) => Ok(DatasetConfig { entries }),
            Some(other) => Err(GridError::invalid(
                path,
                format!("`config` is not a dict literal ({other:?})"),
            )),
            None => Err(GridError::invalid(path, "no top-level `config = {...}`")),
        }
    }

    pub fn get(&self, key: &str) -> Option<&ConfigValue> {
        self.entries.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }
}

/// The top-level `name = expression` statements (expression possibly over several lines).
fn top_level_assignments(text: &str) -> Vec<(String, String)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        i += 1;
        if line.starts_with(|c: char| c.is_whitespace()) {
            continue;
        }
        let Some((lhs, rhs)) = line.split_once('=') else {
            continue;
        };
        let name = lhs.trim();
        if name.is_empty()
            || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            || name.starts_with(|c: char| c.is_ascii_digit())
            || rhs.starts_with('=')
        {
            continue;
        }
        let mut expr = strip_comment(rhs).to_string();
        while depth(&expr) > 0 && i < lines.len() {
            expr.push('\n');
            expr.push_str(strip_comment(lines[i]));
            i += 1;
        }
        out.push((name.to_string(), expr));
    }
    out
}

/// The line without a trailing `# comment` (a `#` inside a string literal is kept).
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    for (k, c) in line.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), _) if c == q => quote = None,
            (None, '#') => return &line[..k],
            _ => {}
        }
    }
    line
}

/// Open brackets minus closed ones, outside string literals.
fn depth(text: &str) -> i32 {
    let mut quote: Option<char> = None;
    let mut d = 0;
    for c in text.chars() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), _) if c == q => quote = None,
            (None, '[' | '{' | '(') => d += 1,
            (None, ']' | '}' | ')') => d -= 1,
            _ => {}
        }
    }
    d
}

#[derive(Clone, Debug, PartialEq)]
enum Token {
    Num(f64),
    Str(String),
    Ident(String),
    Punct(char),
}

struct Evaluator<'a> {
    tokens: Vec<Token>,
    at: usize,
    vars: &'a HashMap<String, ConfigValue>,
    text: &'a str,
}

impl<'a> Evaluator<'a> {
    fn new(text: &'a str, vars: &'a HashMap<String, ConfigValue>) -> Evaluator<'a> {
        Evaluator {
            tokens: tokenize(text).unwrap_or_default(),
            at: 0,
            vars,
            text,
        }
    }

    /// The whole expression's value, `Unparsed` when it is not a literal expression.
    fn value(mut self) -> ConfigValue {
        if self.tokens.is_empty() {
            return ConfigValue::Unparsed(self.text.trim().to_string());
        }
        match self.expr() {
            Some(v) if self.at == self.tokens.len() => v,
            _ => ConfigValue::Unparsed(self.text.trim().to_string()),
        }
    }

    fn peek(&self) -> Option<&Token> {
        self.tokens.get(self.at)
    }
    fn eat(&mut self, c: char) -> bool {
        if self.peek() == Some(&Token::Punct(c)) {
            self.at += 1;
            true
        } else {
            false
        }
    }

    fn expr(&mut self) -> Option<ConfigValue> {
        let mut left = self.product()?;
        loop {
            let sign = if self.eat('+') {
                1.0
            } else if self.eat('-') {
                -1.0
            } else {
                return Some(left);
            };
            let right = self.product()?;
            left = ConfigValue::Number(left.as_f64()? + sign * right.as_f64()?);
        }
    }

    fn product(&mut self) -> Option<ConfigValue> {
        let mut left = self.atom()?;
        loop {
            let divide = if self.eat('*') {
                false
            } else if self.eat('/') {
                true
            } else {
                return Some(left);
            };
            let right = self.atom()?.as_f64()?;
            let l = left.as_f64()?;
            left = ConfigValue::Number(if divide { l / right } else { l * right });
        }
    }

    fn atom(&mut self) -> Option<ConfigValue> {
        let token = self.peek()?.clone();
        self.at += 1;
        match token {
            Token::Num(v) => Some(ConfigValue::Number(v)),
            Token::Str(s) => Some(ConfigValue::Str(s)),
            Token::Ident(name) => Some(match name.as_str() {
                "None" => ConfigValue::None,
                "True" => ConfigValue::Bool(true),
                "False" => ConfigValue::Bool(false),
                _ => self
                    .vars
                    .get(&name)
                    .cloned()
                    .unwrap_or(ConfigValue::Name(name)),
            }),
            Token::Punct('-') => Some(ConfigValue::Number(-self.atom()?.as_f64()?)),
            Token::Punct('(') => {
                let v = self.expr()?;
                self.eat(')').then_some(v)
            }
            Token::Punct('[') => {
                let mut items = Vec::new();
                while !self.eat(']') {
                    items.push(self.expr()?);
                    if !self.eat(',') && self.peek() != Some(&Token::Punct(']')) {
                        return None;
                    }
                }
                Some(ConfigValue::List(items))
            }
            Token::Punct('{') => {
                let mut entries = Vec::new();
                while !self.eat('}') {
                    let ConfigValue::Str(key) = self.atom()? else {
                        return None;
                    };
                    if !self.eat(':') {
                        return None;
                    }
                    let start = self.at;
                    let value = match self.expr() {
                        Some(v) if matches!(self.peek(), Some(Token::Punct(',' | '}'))) => v,
                        _ => {
                            self.at = start;
                            self.skip_value()?
                        }
                    };
                    entries.push((key, value));
                    if !self.eat(',') && self.peek() != Some(&Token::Punct('}')) {
                        return None;
                    }
                }
                Some(ConfigValue::Dict(entries))
            }
            Token::Punct(_) => None,
        }
    }
}

impl Evaluator<'_> {
    /// Skip one dict value the evaluator does not understand (up to the `,` or `}` that ends it),
    /// kept as `Unparsed` so that only the keys that need it refuse the dataset.
    fn skip_value(&mut self) -> Option<ConfigValue> {
        let mut depth = 0i32;
        let mut shown = Vec::new();
        while let Some(token) = self.peek() {
            match token {
                Token::Punct(',' | '}') if depth == 0 => break,
                Token::Punct('[' | '{' | '(') => depth += 1,
                Token::Punct(']' | '}' | ')') => depth -= 1,
                _ => {}
            }
            shown.push(match token {
                Token::Num(v) => v.to_string(),
                Token::Str(s) => format!("{s:?}"),
                Token::Ident(n) => n.clone(),
                Token::Punct(c) => c.to_string(),
            });
            self.at += 1;
        }
        (self.peek().is_some() && !shown.is_empty()).then(|| ConfigValue::Unparsed(shown.join(" ")))
    }
}

fn tokenize(text: &str) -> Option<Vec<Token>> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c.is_whitespace() {
            i += 1;
        } else if c == '"' || c == '\'' {
            let end = chars[i + 1..].iter().position(|&d| d == c)? + i + 1;
            out.push(Token::Str(chars[i + 1..end].iter().collect()));
            i = end + 1;
        } else if c.is_ascii_digit()
            || (c == '.' && chars.get(i + 1).is_some_and(char::is_ascii_digit))
        {
            let start = i;
            while i < chars.len()
                && (chars[i].is_ascii_digit()
                    || chars[i] == '.'
                    || chars[i] == '_'
                    || matches!(chars[i], 'e' | 'E')
                    || (matches!(chars[i], '+' | '-') && matches!(chars[i - 1], 'e' | 'E')))
            {
                i += 1;
            }
            let s: String = chars[start..i].iter().filter(|&&d| d != '_').collect();
            out.push(Token::Num(s.parse().ok()?));
        } else if c.is_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len()
                && (chars[i].is_alphanumeric() || chars[i] == '_' || chars[i] == '.')
            {
                i += 1;
            }
            out.push(Token::Ident(chars[start..i].iter().collect()));
        } else if "[]{}(),:*+-/".contains(c) {
            out.push(Token::Punct(c));
            i += 1;
        } else {
            return None;
        }
    }
    Some(out)
}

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
    pub lines_attacked: Vec<String>,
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
    ("gamerules_class", &["DefaultRules"]),
    ("chronics_class", &["Multifolder", "MultifolderWithCache"]),
    (
        "grid_value_class",
        &[
            "GridStateFromFileWithForecasts",
            "GridStateFromFile",
            // Only where its drawn maintenance is certainly empty (generated_maintenance).
            DRAWN_MAINTENANCE,
        ],
    ),
    (
        "opponent_class",
        &[
            "RandomLineOpponent",
            "WeightedRandomOpponent",
            "GeometricOpponent",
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

/// Whether the dataset's `config.py` has grid2op draw each scenario's maintenance at reset from
/// `maintenance_meta.json` (its `grid_value_class` is `GridStateFromFileWithForecastsWithMaintenance`).
pub fn draws_maintenance(dir: &Path) -> Result<bool, GridError> {
    Ok(read_config(dir)?.is_some_and(|(config, _)| {
        config
            .get("grid_value_class")
            .and_then(ConfigValue::class_name)
            == Some(DRAWN_MAINTENANCE)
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
    if config
        .get("grid_value_class")
        .and_then(ConfigValue::class_name)
        == Some(DRAWN_MAINTENANCE)
    {
        for chronic in scenario_folders(dir)? {
            super::generated_maintenance::check_empty(&chronic)?;
        }
    }
    opponent_from(&config, &shown).map(|_| ())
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
    let strings = |key: &str| -> Result<Vec<String>, GridError> {
        match kwargs.and_then(|k| k.get(key)) {
            None => Ok(Vec::new()),
            Some(ConfigValue::List(items)) => items
                .iter()
                .map(|v| match v {
                    ConfigValue::Str(s) => Ok(s.clone()),
                    other => Err(bad(format!("{key}: {other:?} is not a line name"))),
                })
                .collect(),
            Some(other) => Err(bad(format!("{key} = {other:?} is not a list"))),
        }
    };
    let lines_attacked = strings("lines_attacked")?;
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
        OpponentKind::Geometric => Some(geometric_from(kwargs, &bad)?),
        _ => None,
    };
    Ok(Some(OpponentConfig {
        kind,
        geometric,
        lines_attacked,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluates_top_level_names_products_and_nested_literals() {
        let text = "from grid2op.Opponent import X\n\
                    try:\n    from a import B\nexcept ImportError:\n    B = C\n\
                    lines = [\n    \"a_b_1\",  # first\n    'c_d_2',\n]\n\
                    cooldown = 12 * 24  # one day\n\
                    per_ts = (\n    0.5  # comment\n)\n\
                    config = {\n    \"backend\": grid2op.Backend.PandaPowerBackend,\n    \
                    \"cooldown\": cooldown,\n    \"kw\": {\"lines\": lines, \"x\": -1.5e1},\n    \
                    \"per_ts\": per_ts,\n    \"none\": None,\n    \"call\": f(1),\n}\n";
        let c = DatasetConfig::parse(text, "config.py").expect("parses");
        assert_eq!(
            c.get("backend"),
            Some(&ConfigValue::Name(
                "grid2op.Backend.PandaPowerBackend".into()
            ))
        );
        assert_eq!(c.get("cooldown"), Some(&ConfigValue::Number(288.0)));
        assert_eq!(c.get("per_ts"), Some(&ConfigValue::Number(0.5)));
        assert_eq!(c.get("none"), Some(&ConfigValue::None));
        assert!(matches!(c.get("call"), Some(ConfigValue::Unparsed(_))));
        let kw = c.get("kw").expect("kw");
        assert_eq!(
            kw.get("lines"),
            Some(&ConfigValue::List(vec![
                ConfigValue::Str("a_b_1".into()),
                ConfigValue::Str("c_d_2".into())
            ]))
        );
        assert_eq!(kw.get("x"), Some(&ConfigValue::Number(-15.0)));
    }
}
