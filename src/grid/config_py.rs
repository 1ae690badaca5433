//! A reader for grid2op's `config.py`: Python, of which only the top-level assignments are read,
//! with a small evaluator for literals (numbers, strings, lists, dicts, calls, `*`/`+`/`-`/`/`,
//! names assigned earlier at top level), which is what grid2op's shipped configs use.

use std::collections::HashMap;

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
    /// `Name(arg, ...)`: a class instantiated with positional literal arguments (grid2op's
    /// `RulesByArea([[...], ...])`).
    Call(String, Vec<ConfigValue>),
    /// Something the evaluator does not understand (keyword arguments, a comprehension, ...).
    Unparsed(String),
}

impl ConfigValue {
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            ConfigValue::Number(v) => Some(*v),
            _ => None,
        }
    }
    /// The class name of a `*_class` entry, or of the class a call instantiates (None for
    /// Python's `None`).
    pub fn class_name(&self) -> Option<&str> {
        match self {
            ConfigValue::Name(n) | ConfigValue::Call(n, _) => {
                Some(n.rsplit('.').next().unwrap_or(n))
            }
            _ => None,
        }
    }
    pub fn get(&self, key: &str) -> Option<&ConfigValue> {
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
            Token::Ident(name) if self.peek() == Some(&Token::Punct('(')) => {
                self.at += 1;
                let mut args = Vec::new();
                while !self.eat(')') {
                    args.push(self.expr()?);
                    if !self.eat(',') && self.peek() != Some(&Token::Punct(')')) {
                        return None;
                    }
                }
                Some(ConfigValue::Call(name, args))
            }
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
                    \"per_ts\": per_ts,\n    \"none\": None,\n    \"call\": f(1),\n    \"comp\": [x for x in y],\n}\n";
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
        assert_eq!(
            c.get("call"),
            Some(&ConfigValue::Call(
                "f".into(),
                vec![ConfigValue::Number(1.0)]
            ))
        );
        assert!(matches!(c.get("comp"), Some(ConfigValue::Unparsed(_))));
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
