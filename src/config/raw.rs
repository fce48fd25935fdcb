//! Reading the raw TOML: a parsed `toml::Table` is walked section by section with typed
//! getters, one per value shape, each describing what it allows so that every error can
//! say what was found and what was expected.
//!
//! This replaces raw serde structs mirroring the file (the usual two-stage pattern): serde's
//! `deny_unknown_fields` messages name neither the dotted key nor the nearest valid key,
//! while a [`Section`] records which keys its getters asked for and reports the rest
//! ([`Section::finish`]) with a did-you-mean suggestion. The shape of the file is still
//! written down in one place, `config::build`, as a list of getter calls with defaults.

use std::cell::RefCell;
use std::fmt::Write as _;
use std::rc::Rc;

use glam::Vec3;
use toml::{Table, Value};

use crate::error::{Error, Result};

/// Why a value was refused, before it is phrased for a key or an array element.
pub enum Problem {
    /// The TOML type does not fit (a string where a number belongs).
    WrongType,
    /// The type fits but the value does not: `shown` is the value as written, `why` the
    /// reason ("is out of range").
    Bad { shown: String, why: String },
}

impl Problem {
    fn bad(shown: impl Into<String>, why: impl Into<String>) -> Self {
        Problem::Bad {
            shown: shown.into(),
            why: why.into(),
        }
    }
}

/// What one value may be: its description for messages and its check.
pub trait Spec {
    type Out;
    /// The allowed values, as a noun phrase ("an integer from 1 to 16384").
    fn describe(&self) -> String;
    fn check(&self, value: &Value) -> std::result::Result<Self::Out, Problem>;
    /// A value as the file would write it (`0.5`, `"isotropic"`), for the reference.
    fn show(&self, value: &Self::Out) -> String;
}

/// A finite number (TOML float or integer) in an interval, stored as `f32`.
#[derive(Debug, Clone, Copy)]
pub struct Float {
    lo: f64,
    lo_open: bool,
    hi: f64,
    hi_open: bool,
    noun: &'static str,
    unit: &'static str,
}

impl Float {
    const fn new(lo: f64, lo_open: bool, hi: f64, hi_open: bool) -> Self {
        Float {
            lo,
            lo_open,
            hi,
            hi_open,
            noun: "a number",
            unit: "",
        }
    }
    /// `[lo, hi]`
    pub const fn closed(lo: f64, hi: f64) -> Self {
        Float::new(lo, false, hi, false)
    }
    /// `(lo, hi]`
    pub const fn open_closed(lo: f64, hi: f64) -> Self {
        Float::new(lo, true, hi, false)
    }
    /// `(lo, hi)`
    pub const fn open(lo: f64, hi: f64) -> Self {
        Float::new(lo, true, hi, true)
    }
    /// `>= lo` (no key is unbounded above now; kept for the description's tests).
    #[allow(dead_code)]
    pub const fn at_least(lo: f64) -> Self {
        Float::new(lo, false, f64::INFINITY, true)
    }
    /// Any finite number.
    pub const fn finite() -> Self {
        Float::new(f64::NEG_INFINITY, true, f64::INFINITY, true)
    }
    /// The unit named in messages: "a number of `unit` in ...".
    pub const fn unit(mut self, unit: &'static str) -> Self {
        self.unit = unit;
        self
    }
    /// What the number is, in messages: "`noun` in [0, 1]" (default "a number").
    pub const fn noun(mut self, noun: &'static str) -> Self {
        self.noun = noun;
        self
    }
}

impl Spec for Float {
    type Out = f32;

    fn show(&self, value: &f32) -> String {
        let v = *value as f64;
        if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
            format!("{value:e}")
        } else {
            format!("{value}")
        }
    }

    fn describe(&self) -> String {
        let noun = if self.unit.is_empty() {
            self.noun.to_string()
        } else {
            format!("{} of {}", self.noun, self.unit)
        };
        let (lo, hi) = (self.lo.is_finite(), self.hi.is_finite());
        match (lo, hi) {
            (false, false) => format!("a finite {}", noun.trim_start_matches("a ")),
            (true, false) => {
                let op = if self.lo_open { ">" } else { ">=" };
                format!("{noun} {op} {}", fmt_f64(self.lo))
            }
            (false, true) => {
                let op = if self.hi_open { "<" } else { "<=" };
                format!("{noun} {op} {}", fmt_f64(self.hi))
            }
            (true, true) => format!(
                "{noun} in {}{}, {}{}",
                if self.lo_open { "(" } else { "[" },
                fmt_f64(self.lo),
                fmt_f64(self.hi),
                if self.hi_open { ")" } else { "]" },
            ),
        }
    }

    fn check(&self, value: &Value) -> std::result::Result<f32, Problem> {
        let v = match value {
            Value::Float(f) => *f,
            Value::Integer(i) => *i as f64,
            _ => return Err(Problem::WrongType),
        };
        let shown = shown(value);
        if !v.is_finite() {
            return Err(Problem::bad(shown, "is not a finite number"));
        }
        // Check the value as it will be stored, so that 1e-50 does not pass `> 0`.
        let stored = v as f32;
        let s = f64::from(stored);
        // A closed end is the bound as written, so the f32 nearest it (0.01 is
        // 0.0099999998 as an f32) is inside.
        let above = if self.lo_open {
            s > self.lo
        } else {
            s >= self.lo || stored == self.lo as f32
        };
        let below = if self.hi_open {
            s < self.hi
        } else {
            s <= self.hi || stored == self.hi as f32
        };
        if v.abs() > f64::from(f32::MAX) {
            return Err(Problem::bad(shown, "is too large for a 32-bit float"));
        }
        if stored == 0.0 && v != 0.0 && !above {
            return Err(Problem::bad(
                shown,
                "rounds to 0 as a 32-bit float, which is out of range",
            ));
        }
        if !above || !below {
            return Err(Problem::bad(shown, "is out of range"));
        }
        Ok(stored)
    }
}

/// A TOML integer in `lo..=hi`, optionally a power of two.
#[derive(Debug, Clone, Copy)]
pub struct Int {
    lo: i64,
    hi: i64,
    pow2: bool,
}

impl Int {
    /// `lo..=hi`
    pub const fn range(lo: i64, hi: i64) -> Self {
        Int {
            lo,
            hi,
            pow2: false,
        }
    }
    /// `>= lo`
    pub const fn at_least(lo: i64) -> Self {
        Int::range(lo, i64::MAX)
    }
    /// A power of two in `lo..=hi`.
    pub const fn pow2(lo: i64, hi: i64) -> Self {
        Int { lo, hi, pow2: true }
    }
}

impl Spec for Int {
    type Out = i64;

    fn show(&self, value: &i64) -> String {
        value.to_string()
    }

    fn describe(&self) -> String {
        if self.pow2 {
            format!("a power of two from {} to {}", self.lo, self.hi)
        } else if self.hi == i64::MAX {
            format!("an integer >= {}", self.lo)
        } else {
            format!("an integer from {} to {}", self.lo, self.hi)
        }
    }

    fn check(&self, value: &Value) -> std::result::Result<i64, Problem> {
        let Value::Integer(i) = *value else {
            return Err(Problem::WrongType);
        };
        if i < self.lo || i > self.hi {
            return Err(Problem::bad(i.to_string(), "is out of range"));
        }
        if self.pow2 && !(i > 0 && (i & (i - 1)) == 0) {
            return Err(Problem::bad(i.to_string(), "is not a power of two"));
        }
        Ok(i)
    }
}

/// `true` or `false`.
pub struct Bool;

impl Spec for Bool {
    type Out = bool;

    fn show(&self, value: &bool) -> String {
        value.to_string()
    }

    fn describe(&self) -> String {
        "true or false".into()
    }

    fn check(&self, value: &Value) -> std::result::Result<bool, Problem> {
        match value {
            Value::Boolean(b) => Ok(*b),
            _ => Err(Problem::WrongType),
        }
    }
}

/// One string out of a fixed list, each naming a value of `T`.
pub struct Choice<T: 'static>(pub &'static [(&'static str, T)]);

impl<T: Copy + PartialEq> Spec for Choice<T> {
    type Out = T;

    fn show(&self, value: &T) -> String {
        let name = self
            .0
            .iter()
            .find(|(_, t)| t == value)
            .map_or("?", |(n, _)| n);
        format!("{name:?}")
    }

    fn describe(&self) -> String {
        let names: Vec<String> = self.0.iter().map(|(n, _)| format!("{n:?}")).collect();
        format!("one of {}", names.join(", "))
    }

    fn check(&self, value: &Value) -> std::result::Result<T, Problem> {
        let Value::String(s) = value else {
            return Err(Problem::WrongType);
        };
        if let Some((_, t)) = self.0.iter().find(|(n, _)| n == s) {
            return Ok(*t);
        }
        let names: Vec<&str> = self.0.iter().map(|(n, _)| *n).collect();
        let why = match nearest(s, &names) {
            Some(n) => format!("is not a valid choice (did you mean {n:?}?)"),
            None => "is not a valid choice".to_string(),
        };
        Err(Problem::bad(shown(value), why))
    }
}

/// A non-empty name of ASCII letters, digits, `_` and `-` (safe as a directory name).
pub struct Name;

impl Name {
    /// Whether `c` may appear in a name.
    pub fn allowed_char(c: char) -> bool {
        c.is_ascii_alphanumeric() || c == '_' || c == '-'
    }
}

impl Spec for Name {
    type Out = String;

    fn show(&self, value: &String) -> String {
        format!("{value:?}")
    }

    fn describe(&self) -> String {
        "a non-empty string of ASCII letters, digits, `_` and `-`".into()
    }

    fn check(&self, value: &Value) -> std::result::Result<String, Problem> {
        let Value::String(s) = value else {
            return Err(Problem::WrongType);
        };
        if s.is_empty() {
            return Err(Problem::bad(shown(value), "is empty"));
        }
        if let Some(c) = s.chars().find(|c| !Name::allowed_char(*c)) {
            return Err(Problem::bad(shown(value), format!("contains {c:?}")));
        }
        Ok(s.clone())
    }
}

/// A non-empty string, such as a file path.
pub struct Text;

impl Spec for Text {
    type Out = String;

    fn show(&self, value: &String) -> String {
        format!("{value:?}")
    }

    fn describe(&self) -> String {
        "a non-empty string".into()
    }

    fn check(&self, value: &Value) -> std::result::Result<String, Problem> {
        let Value::String(s) = value else {
            return Err(Problem::WrongType);
        };
        if s.is_empty() {
            return Err(Problem::bad(shown(value), "is empty"));
        }
        Ok(s.clone())
    }
}

/// A frame file-name pattern ([`crate::config::FramePattern`]); absent: `None`.
pub struct Pattern;

impl Spec for Pattern {
    type Out = Option<crate::config::FramePattern>;

    fn show(&self, value: &Self::Out) -> String {
        format!("{:?}", value.as_ref().map_or("", |p| p.text.as_str()))
    }

    fn describe(&self) -> String {
        "\"\" (frame_NNNN.png), or a relative path whose file name holds one frame number, `####` or `%04d`, and ends in .png or .exr, such as \"frames/snow.####.exr\"".into()
    }

    fn check(&self, value: &Value) -> std::result::Result<Self::Out, Problem> {
        let Value::String(s) = value else {
            return Err(Problem::WrongType);
        };
        if s.is_empty() {
            return Ok(None);
        }
        crate::config::FramePattern::parse(s)
            .map(Some)
            .map_err(|why| Problem::bad(shown(value), why))
    }
}

/// One TOML table being read: the getters record which keys they asked for, and
/// [`Section::finish`] reports any other key as unknown. An absent table reads as empty,
/// so every getter returns its default.
pub struct Section<'a> {
    /// Dotted path of this table ("" for the document, "snow.mix").
    path: String,
    table: Option<&'a Table>,
    known: Vec<&'static str>,
    /// Where every getter notes its key, when the schema is walked for the reference
    /// ([`Section::recording`]).
    log: Option<Log>,
}

/// One key as the schema reads it: its dotted path, what it allows and its default,
/// in the words of the error messages (the generated `docs/config.md` is made of them).
#[derive(Debug, Clone, PartialEq)]
pub struct KeyDoc {
    pub path: String,
    pub allowed: String,
    pub default: String,
}

/// The keys a schema walk met, in the order it met them.
pub type Log = Rc<RefCell<Vec<KeyDoc>>>;

impl<'a> Section<'a> {
    /// The whole document.
    pub fn root(table: &'a Table) -> Self {
        Section {
            path: String::new(),
            table: Some(table),
            known: Vec::new(),
            log: None,
        }
    }

    /// The whole document, with every getter noting its key, allowed values and
    /// default into `log` (the getters check and return as usual).
    pub fn recording(table: &'a Table, log: Log) -> Self {
        Section {
            log: Some(log),
            ..Section::root(table)
        }
    }

    /// Whether this walk records the schema (and so must not look at files).
    pub fn is_recording(&self) -> bool {
        self.log.is_some()
    }

    /// Notes `key` for the reference, when recording.
    fn note(&self, key: &str, allowed: String, default: String) {
        if let Some(log) = &self.log {
            log.borrow_mut().push(KeyDoc {
                path: self.key_path(key),
                allowed,
                default,
            });
        }
    }

    /// The dotted path of `key` in this table, as error locations name it.
    pub fn key_path(&self, key: &str) -> String {
        // A key is the user's text: a long one is cut for the message.
        let key = crate::error::clip(key);
        if self.path.is_empty() {
            key
        } else {
            format!("{}.{key}", self.path)
        }
    }

    /// An input error located at `key` of this table.
    pub fn error(&self, key: &str, message: impl Into<String>) -> Error {
        Error::key(self.key_path(key), message)
    }

    /// Whether the file sets `key` in this table; the key counts as known (valid)
    /// from then on, for the unknown-key suggestions.
    pub fn has(&mut self, key: &'static str) -> bool {
        self.known.push(key);
        self.table.is_some_and(|t| t.contains_key(key))
    }

    /// The value of `key` as the file wrote it (checked by the caller); the key
    /// counts as known.
    pub fn raw(&mut self, key: &'static str) -> Option<&'a Value> {
        self.value(key)
    }

    fn value(&mut self, key: &'static str) -> Option<&'a Value> {
        self.known.push(key);
        self.table.and_then(|t| t.get(key))
    }

    /// The sub-table `key` (`[camera]`, `[snow.dendrite]`, `mix = { ... }`).
    pub fn section(&mut self, key: &'static str) -> Result<Section<'a>> {
        let path = self.key_path(key);
        let table = match self.value(key) {
            None => None,
            Some(Value::Table(t)) => Some(t),
            Some(v) => {
                return Err(Error::key(
                    path,
                    format!("expected a table, found {}", found(v)),
                ))
            }
        };
        Ok(Section {
            path,
            table,
            known: Vec::new(),
            log: self.log.clone(),
        })
    }

    /// The tables of the array of tables `key` (`[[object]]`), each read as a section
    /// whose path is `key[i]`; none if the key is absent.
    pub fn tables(&mut self, key: &'static str) -> Result<Vec<Section<'a>>> {
        let path = self.key_path(key);
        match self.value(key) {
            None => Ok(Vec::new()),
            Some(Value::Array(items)) => items
                .iter()
                .enumerate()
                .map(|(i, v)| match v {
                    Value::Table(t) => Ok(Section {
                        path: format!("{path}[{i}]"),
                        table: Some(t),
                        known: Vec::new(),
                        log: self.log.clone(),
                    }),
                    v => Err(Error::key(
                        format!("{path}[{i}]"),
                        format!("expected a table, found {}", found(v)),
                    )),
                })
                .collect(),
            Some(v) => Err(Error::key(
                path,
                format!(
                    "expected an array of tables ([[{key}]]), found {}",
                    found(v)
                ),
            )),
        }
    }

    /// One value of `key`, or `default` if the key is absent.
    pub fn get<S: Spec>(&mut self, key: &'static str, default: S::Out, spec: &S) -> Result<S::Out> {
        self.note(key, spec.describe(), spec.show(&default));
        let Some(value) = self.value(key) else {
            return Ok(default);
        };
        spec.check(value).map_err(|p| {
            let desc = spec.describe();
            let message = match p {
                Problem::WrongType => format!("expected {desc}, found {}", found(value)),
                Problem::Bad { shown, why } => format!("{shown} {why}; allowed: {desc}"),
            };
            self.error(key, message)
        })
    }

    /// One value allowed by `spec`, or a non-empty array of at most `max` of them;
    /// `default` if the key is absent.
    pub fn list<S: Spec>(
        &mut self,
        key: &'static str,
        default: Vec<S::Out>,
        max: usize,
        spec: &S,
    ) -> Result<Vec<S::Out>> {
        // A list whose default is empty may be written empty.
        let min = usize::from(!default.is_empty());
        let desc = format!(
            "{0}, or an array of {min} to {max} of them",
            spec.describe()
        );
        let shown: Vec<String> = default.iter().map(|v| spec.show(v)).collect();
        let shown = match shown.as_slice() {
            [one] => one.clone(),
            many => format!("[{}]", many.join(", ")),
        };
        self.note(key, desc.clone(), shown);
        let Some(value) = self.value(key) else {
            return Ok(default);
        };
        let items: Vec<&Value> = match value {
            Value::Array(items) if (min..=max).contains(&items.len()) => items.iter().collect(),
            Value::Array(items) => {
                return Err(self.error(
                    key,
                    format!("an array of {} values; allowed: {desc}", items.len()),
                ))
            }
            v => vec![v],
        };
        let many = matches!(value, Value::Array(_));
        let mut out = Vec::with_capacity(items.len());
        for (i, item) in items.into_iter().enumerate() {
            let at = if many {
                format!("[{i}] = ")
            } else {
                String::new()
            };
            match spec.check(item) {
                Ok(x) => out.push(x),
                Err(Problem::WrongType) => {
                    return Err(
                        self.error(key, format!("expected {desc}, found {at}{}", found(item)))
                    )
                }
                Err(Problem::Bad { shown, why }) => {
                    return Err(self.error(key, format!("{at}{shown} {why}; allowed: {desc}")))
                }
            }
        }
        Ok(out)
    }

    /// A fixed-length array whose elements are named `names` (`[x, y, z]`), each
    /// allowed by `spec`; `default` if the key is absent.
    pub fn array<S: Spec, const N: usize>(
        &mut self,
        key: &'static str,
        names: [&str; N],
        default: [S::Out; N],
        spec: &S,
    ) -> Result<[S::Out; N]> {
        let desc = array_desc(&names, &spec.describe(), "");
        let shown: Vec<String> = default.iter().map(|v| spec.show(v)).collect();
        self.note(key, desc.clone(), format!("[{}]", shown.join(", ")));
        let Some(value) = self.value(key) else {
            return Ok(default);
        };
        let wrong = |f: String| self.error(key, format!("expected {desc}, found {f}"));
        let items = match value {
            Value::Array(items) if items.len() == N => items,
            v => return Err(wrong(found(v))),
        };
        let mut out = Vec::with_capacity(N);
        for (item, name) in items.iter().zip(names) {
            match spec.check(item) {
                Ok(x) => out.push(x),
                Err(Problem::WrongType) => return Err(wrong(format!("{name} = {}", found(item)))),
                Err(Problem::Bad { shown, why }) => {
                    return Err(self.error(key, format!("{name} = {shown} {why}; allowed: {desc}")))
                }
            }
        }
        match out.try_into() {
            Ok(arr) => Ok(arr),
            Err(_) => Err(wrong(found(value))),
        }
    }

    /// A point or direction `[x, y, z]`, each coordinate allowed by `spec`.
    pub fn vec3(&mut self, key: &'static str, default: [f32; 3], spec: &Float) -> Result<Vec3> {
        self.array(key, ["x", "y", "z"], default, spec)
            .map(Vec3::from_array)
    }

    /// A colour `[r, g, b]`, each channel allowed by `spec`.
    pub fn rgb(&mut self, key: &'static str, default: [f32; 3], spec: &Float) -> Result<Vec3> {
        self.array(key, ["r", "g", "b"], default, spec)
            .map(Vec3::from_array)
    }

    /// An inclusive range `[lo, hi]` (elements named `names`) with `lo <= hi`.
    pub fn pair<S: Spec>(
        &mut self,
        key: &'static str,
        names: [&str; 2],
        default: (S::Out, S::Out),
        spec: &S,
    ) -> Result<(S::Out, S::Out)>
    where
        S::Out: PartialOrd + std::fmt::Display,
    {
        let order = format!(", with {} <= {}", names[0], names[1]);
        let desc = array_desc(&names, &spec.describe(), &order);
        let result = self.array(key, names, [default.0, default.1], spec);
        if let Some(log) = &self.log {
            if let Some(last) = log.borrow_mut().last_mut() {
                last.allowed = desc.clone();
            }
        }
        let [lo, hi] = result?;
        if lo > hi {
            return Err(self.error(
                key,
                format!(
                    "{} = {lo} is greater than {} = {hi}; allowed: {desc}",
                    names[0], names[1]
                ),
            ));
        }
        Ok((lo, hi))
    }

    /// Report the first key of this table that no getter asked for.
    pub fn finish(&self) -> Result<()> {
        let Some(table) = self.table else {
            return Ok(());
        };
        let Some((key, value)) = table
            .iter()
            .find(|(k, _)| !self.known.contains(&k.as_str()))
        else {
            return Ok(());
        };
        let top = self.path.is_empty();
        let what = match (top, value) {
            (true, Value::Table(_)) => "unknown section",
            (true, _) => "unknown top-level key (keys belong in a section)",
            (false, _) => "unknown key",
        };
        let mut message = what.to_string();
        match nearest(key, &self.known) {
            Some(n) => {
                let _ = write!(message, "; did you mean `{n}`?");
            }
            None => {
                // A key asked for twice (`has`, then `get`) is listed once.
                let mut list: Vec<String> = Vec::new();
                for k in &self.known {
                    let k = format!("`{k}`");
                    if !list.contains(&k) {
                        list.push(k);
                    }
                }
                let noun = if top { "sections" } else { "keys" };
                let _ = write!(message, "; valid {noun}: {}", list.join(", "));
            }
        }
        Err(self.error(key, message))
    }
}

/// "an array [x, y, z], each a finite number" plus an optional tail.
fn array_desc(names: &[&str], elem: &str, tail: &str) -> String {
    format!("an array [{}], each {elem}{tail}", names.join(", "))
}

/// The value as the file wrote it, for "`0.0` is out of range".
fn shown(value: &Value) -> String {
    match value {
        Value::String(s) => format!("{:?}", truncate(s)),
        Value::Integer(i) => i.to_string(),
        Value::Float(f) => {
            let s = fmt_f64(*f);
            let plain = s.bytes().all(|b| b.is_ascii_digit() || b == b'-');
            if plain {
                format!("{s}.0")
            } else {
                s
            }
        }
        Value::Boolean(b) => b.to_string(),
        Value::Datetime(d) => d.to_string(),
        Value::Array(a) => format!("an array of {} element{}", a.len(), plural(a.len())),
        Value::Table(_) => "a table".into(),
    }
}

/// The type and value found, for "expected ..., found a string ("640")".
pub fn found(value: &Value) -> String {
    let s = shown(value);
    match value {
        Value::String(_) => format!("a string ({s})"),
        Value::Integer(_) => format!("an integer ({s})"),
        Value::Float(_) => format!("a float ({s})"),
        Value::Boolean(_) => format!("a boolean ({s})"),
        Value::Datetime(_) => format!("a date-time ({s})"),
        Value::Array(_) | Value::Table(_) => s,
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

fn truncate(s: &str) -> String {
    crate::error::clip_to(s, 40)
}

/// A number for messages: plain decimals for ordinary magnitudes, `1e7` style beyond.
pub fn fmt_f64(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.into()
    } else if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// The candidate nearest to `word` by edit distance, if it is close enough to be a
/// likely typo (about one edit per four characters, at least one).
pub fn nearest<'c>(word: &str, candidates: &[&'c str]) -> Option<&'c str> {
    // The distance is at least the difference in length, and the table it fills is
    // the product of the lengths: a word much longer than every candidate (a 10 MB
    // value) is compared with none, in no memory.
    candidates
        .iter()
        .filter(|c| {
            let (a, b) = (word.len(), c.len());
            a.abs_diff(b) <= 1 + a.max(b) / 4 && a <= MAX_SUGGEST_BYTES
        })
        .map(|c| (edit_distance(word, c), *c))
        .filter(|(d, c)| *d <= 1 + word.len().max(c.len()) / 4)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// Longest word [`nearest`] finds a suggestion for (a key or a choice is far shorter).
const MAX_SUGGEST_BYTES: usize = 256;

/// Optimal string alignment distance: insertions, deletions, substitutions and swaps
/// of neighbours each cost one.
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let w = b.len() + 1;
    let mut d = vec![0usize; (a.len() + 1) * w];
    for i in 0..=a.len() {
        for j in 0..=b.len() {
            d[i * w + j] = if i == 0 || j == 0 {
                i + j
            } else {
                let cost = usize::from(a[i - 1] != b[j - 1]);
                let mut best = (d[(i - 1) * w + j] + 1)
                    .min(d[i * w + j - 1] + 1)
                    .min(d[(i - 1) * w + j - 1] + cost);
                if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                    best = best.min(d[(i - 2) * w + j - 2] + 1);
                }
                best
            };
        }
    }
    d[a.len() * w + b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_typos() {
        assert_eq!(edit_distance("fovdeg", "fov_deg"), 1);
        assert_eq!(edit_distance("camrea", "camera"), 1);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("same", "same"), 0);
    }

    #[test]
    fn nearest_suggests_only_close_keys() {
        let keys = ["position", "target", "up", "fov_deg", "near", "far"];
        assert_eq!(nearest("fovdeg", &keys), Some("fov_deg"));
        assert_eq!(nearest("postion", &keys), Some("position"));
        assert_eq!(nearest("zoom", &keys), None);
        // A huge word is compared with nothing (no O(n*m) table).
        assert_eq!(nearest(&"a".repeat(10 << 20), &keys), None);
        assert_eq!(nearest(&"fov_deg".repeat(100), &keys), None);
    }

    #[test]
    fn descriptions_read_as_intervals() {
        let f = Float::open_closed(0.0, 179.0).unit("degrees");
        assert_eq!(f.describe(), "a number of degrees in (0, 179]");
        assert_eq!(Float::at_least(0.0).describe(), "a number >= 0");
        assert_eq!(Float::finite().describe(), "a finite number");
        assert_eq!(Float::closed(0.0, 1e6).describe(), "a number in [0, 1e6]");
        assert_eq!(
            Int::range(1, 16384).describe(),
            "an integer from 1 to 16384"
        );
        assert_eq!(Int::pow2(1, 512).describe(), "a power of two from 1 to 512");
    }

    #[test]
    fn shown_values_keep_their_toml_look() {
        assert_eq!(shown(&Value::Float(0.0)), "0.0");
        assert_eq!(shown(&Value::Float(-2.5)), "-2.5");
        assert_eq!(shown(&Value::Float(f64::NAN)), "nan");
        assert_eq!(shown(&Value::Float(1e300)), "1e300");
        assert_eq!(shown(&Value::Integer(7)), "7");
        assert_eq!(found(&Value::String("640".into())), "a string (\"640\")");
    }
}
