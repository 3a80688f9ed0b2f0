//! The JSON contract: reading inputs (with messages that name the item and
//! the reason) and writing outputs (numbers with enough digits to round-trip
//! `f64` exactly).
//!
//! Inputs are parsed by serde_json into a [`Value`] and then walked by hand,
//! so that a message can say `curve 3, point 7: expected a number, found a
//! string` rather than a serde path. [`Value`] is serde_json's tree with
//! arrays of floats and of points kept flat (8 bytes a coordinate, where
//! serde_json's tree takes a 32-byte value a coordinate and a heap block a
//! point), and the text is dropped once parsed (peak memory in
//! `BENCHMARKS.md`, "JSON inputs"). Python's `json` writes `NaN`,
//! `Infinity` and `-Infinity` for non-finite floats; they are accepted as
//! numbers here so that the library can reject them with the index of the
//! point (`curve 3, point 7: not a finite number`).

use super::error::{CliError, CliResult};

/// A parsed JSON value: serde_json's tree, except that an array of floats,
/// or of arrays that each hold the same number of floats (points), is kept
/// flat. A point then takes 8 bytes a coordinate instead of a 32-byte
/// `Value` a coordinate plus a heap block, and a document of points about
/// half its text's size. "Float" means a token with a fraction or an
/// exponent (`1.0`, `1e3`); arrays with integer tokens (`[1, 0, 0]`) stay
/// [`Value::Array`], so that every value prints as it was written.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `null`.
    Null,
    /// `true` or `false`.
    Bool(bool),
    /// A number as serde_json read it (integer or float).
    Number(serde_json::Number),
    /// A string.
    String(String),
    /// An array of values (not all floats, nor all rows of floats).
    Array(Vec<Value>),
    /// A non-empty array of floats.
    Floats(Vec<f64>),
    /// A non-empty array of `data.len() / width` rows of `width >= 1`
    /// floats each.
    FloatRows {
        /// Numbers per row.
        width: usize,
        /// The rows one after another.
        data: Vec<f64>,
    },
    /// An object; keys in sorted order, as serde_json's map keeps them.
    Object(Map),
}

/// The fields of a JSON object, sorted by key as serde_json's map keeps
/// them (so that messages list them in the same order), in one exactly
/// sized vector (a `BTreeMap` node holds room for 11 fields: 700 bytes for
/// the one field of a typical curve).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Map(Vec<(String, Value)>);

impl Map {
    /// The fields given, the last of a repeated key kept (as serde_json
    /// does; [`Doc::parse`] refuses repeated keys anyway).
    pub fn from_fields(mut fields: Vec<(String, Value)>) -> Map {
        // Stable: among equal keys the last given stays last.
        fields.sort_by(|a, b| a.0.cmp(&b.0));
        let mut out: Vec<(String, Value)> = Vec::with_capacity(fields.len());
        for f in fields {
            match out.last_mut() {
                Some(last) if last.0 == f.0 => *last = f,
                _ => out.push(f),
            }
        }
        out.shrink_to_fit();
        Map(out)
    }

    /// The value of `key`.
    pub fn get(&self, key: &str) -> Option<&Value> {
        self.0
            .binary_search_by(|(k, _)| k.as_str().cmp(key))
            .ok()
            .map(|i| &self.0[i].1)
    }

    /// Whether `key` is a field.
    pub fn contains_key(&self, key: &str) -> bool {
        self.get(key).is_some()
    }

    /// The keys, sorted.
    pub fn keys(&self) -> impl Iterator<Item = &String> {
        self.0.iter().map(|(k, _)| k)
    }
}

impl serde::Serialize for Map {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(self.0.iter().map(|(k, v)| (k, v)))
    }
}

impl Value {
    /// The field `key` of an object (`None` for other values).
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Object(m) => m.get(key),
            _ => None,
        }
    }

    /// The entries of an array that is neither [`Value::Floats`] nor
    /// [`Value::FloatRows`].
    pub fn as_array(&self) -> Option<&Vec<Value>> {
        match self {
            Value::Array(xs) => Some(xs),
            _ => None,
        }
    }

    /// Whether this is an array, of whatever entries.
    pub fn is_array(&self) -> bool {
        matches!(
            self,
            Value::Array(_) | Value::Floats(_) | Value::FloatRows { .. }
        )
    }

    /// The fields of an object.
    pub fn as_object(&self) -> Option<&Map> {
        match self {
            Value::Object(m) => Some(m),
            _ => None,
        }
    }

    /// A string's text.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }

    /// A non-negative integer token.
    pub fn as_u64(&self) -> Option<u64> {
        match self {
            Value::Number(n) => n.as_u64(),
            _ => None,
        }
    }
}

/// Compact JSON, as serde_json prints its own values.
impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let s = serde_json::to_string(self).map_err(|_| std::fmt::Error)?;
        f.write_str(&s)
    }
}

impl serde::Serialize for Value {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        match self {
            Value::Null => s.serialize_unit(),
            Value::Bool(b) => s.serialize_bool(*b),
            Value::Number(n) => n.serialize(s),
            Value::String(t) => s.serialize_str(t),
            Value::Array(xs) => xs.serialize(s),
            Value::Floats(xs) => xs.serialize(s),
            Value::FloatRows { width, data } => {
                let mut seq = s.serialize_seq(Some(data.len() / width))?;
                for row in data.chunks_exact(*width) {
                    seq.serialize_element(row)?;
                }
                seq.end()
            }
            Value::Object(m) => m.serialize(s),
        }
    }
}

impl<'de> serde::Deserialize<'de> for Value {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(ValueVisitor { unique: false })
    }
}

/// A [`Value`] read with `unique`: an object with a key twice is then the
/// error [`Doc::parse`]'s second pass gives, raised where it gives it
/// (after the repeated key).
#[derive(Clone, Copy)]
struct ValueSeed {
    unique: bool,
}

impl<'de> serde::de::DeserializeSeed<'de> for ValueSeed {
    type Value = Value;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        d.deserialize_any(ValueVisitor {
            unique: self.unique,
        })
    }
}

/// The error for a key given twice in an object.
fn duplicate_key<E: serde::de::Error>(k: &str) -> E {
    E::custom(format!("duplicate key \"{k}\""))
}

struct ValueVisitor {
    unique: bool,
}

/// The entries of an array read so far: flat while they allow it.
enum Entries {
    Empty,
    Floats(Vec<f64>),
    Rows(usize, Vec<f64>),
    Values(Vec<Value>),
}

impl Entries {
    fn push(self, v: Value) -> Entries {
        match (self, v) {
            (Entries::Empty, Value::Number(n)) if n.is_f64() => {
                Entries::Floats(vec![n.as_f64().expect("a float")])
            }
            (Entries::Empty, Value::Floats(row)) => Entries::Rows(row.len(), row),
            (Entries::Empty, v) => Entries::Values(vec![v]),
            (Entries::Floats(mut xs), Value::Number(n)) if n.is_f64() => {
                xs.push(n.as_f64().expect("a float"));
                Entries::Floats(xs)
            }
            (Entries::Rows(w, mut data), Value::Floats(row)) if row.len() == w => {
                data.extend_from_slice(&row);
                Entries::Rows(w, data)
            }
            (Entries::Values(mut xs), v) => {
                xs.push(v);
                Entries::Values(xs)
            }
            (flat, v) => {
                let mut xs = flat.into_values();
                xs.push(v);
                Entries::Values(xs)
            }
        }
    }

    /// The entries as values (for an array that turned out mixed).
    fn into_values(self) -> Vec<Value> {
        let float = |x: f64| Value::Number(serde_json::Number::from_f64(x).expect("finite"));
        match self {
            Entries::Empty => Vec::new(),
            Entries::Floats(xs) => xs.into_iter().map(float).collect(),
            Entries::Rows(w, data) => data
                .chunks_exact(w)
                .map(|r| Value::Floats(r.to_vec()))
                .collect(),
            Entries::Values(xs) => xs,
        }
    }

    /// The array, in exactly sized vectors (a vector grown by doubling
    /// holds up to twice the room it needs).
    fn into_value(self) -> Value {
        match self {
            Entries::Floats(mut xs) => {
                xs.shrink_to_fit();
                Value::Floats(xs)
            }
            Entries::Rows(width, mut data) => {
                data.shrink_to_fit();
                Value::FloatRows { width, data }
            }
            other => {
                let mut xs = other.into_values();
                xs.shrink_to_fit();
                Value::Array(xs)
            }
        }
    }
}

impl<'de> serde::de::Visitor<'de> for ValueVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("any valid JSON value")
    }

    fn visit_bool<E>(self, b: bool) -> Result<Value, E> {
        Ok(Value::Bool(b))
    }
    fn visit_i64<E>(self, n: i64) -> Result<Value, E> {
        Ok(Value::Number(n.into()))
    }
    fn visit_u64<E>(self, n: u64) -> Result<Value, E> {
        Ok(Value::Number(n.into()))
    }
    fn visit_f64<E>(self, x: f64) -> Result<Value, E> {
        Ok(serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number))
    }
    fn visit_str<E>(self, s: &str) -> Result<Value, E> {
        Ok(Value::String(s.to_string()))
    }
    fn visit_string<E>(self, s: String) -> Result<Value, E> {
        Ok(Value::String(s))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut a: A) -> Result<Value, A::Error> {
        let mut entries = Entries::Empty;
        let seed = ValueSeed {
            unique: self.unique,
        };
        while let Some(v) = a.next_element_seed(seed)? {
            entries = entries.push(v);
        }
        Ok(entries.into_value())
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut m: A) -> Result<Value, A::Error> {
        let mut fields: Vec<(String, Value)> = Vec::new();
        let seed = ValueSeed {
            unique: self.unique,
        };
        // Objects of many keys are checked through a set.
        let mut seen: Option<std::collections::HashSet<String>> = None;
        while let Some(k) = m.next_key::<String>()? {
            if self.unique {
                if seen.is_none() && fields.len() >= 16 {
                    seen = Some(fields.iter().map(|(f, _)| f.clone()).collect());
                }
                let repeated = match &mut seen {
                    Some(set) => !set.insert(k.clone()),
                    None => fields.iter().any(|(f, _)| *f == k),
                };
                if repeated {
                    return Err(duplicate_key(&k));
                }
            }
            let v = m.next_value_seed(seed)?;
            fields.push((k, v));
        }
        Ok(Value::Object(Map::from_fields(fields)))
    }
}

/// A parsed JSON input and the name of its source (a path or `<stdin>`).
#[derive(Debug)]
pub struct Doc {
    /// The file name used in messages.
    pub name: String,
    /// The top-level value.
    pub root: Value,
    /// Whether `NaN`/`Infinity` tokens were replaced by markers.
    nonfinite_markers: bool,
}

const NAN_MARK: &str = "\"N\"";
const INF_MARK: &str = "\"Infini\"";
const NEG_INF_MARK: &str = "\"-Infini\"";

/// Replaces the bare tokens `NaN`, `Infinity` and `-Infinity` outside
/// strings by string markers of the same length (so that line and column of
/// later parse errors stay right). Returns whether anything was replaced.
fn mark_nonfinite(text: &mut String) -> bool {
    // Same-length ASCII replacements: done in place, without a second copy
    // of the text.
    let mut bytes = std::mem::take(text).into_bytes();
    let mut marker = Marker::default();
    let end = bytes.len();
    marker.run(&mut bytes, 0, end);
    // Only ASCII was replaced by ASCII, so the text stays UTF-8.
    *text = String::from_utf8(bytes).expect("ASCII replacement keeps UTF-8");
    marker.marked
}

/// The state of [`mark_nonfinite`] between two pieces of a text read a
/// block at a time ([`Marked`]).
#[derive(Debug, Default)]
struct Marker {
    in_string: bool,
    escaped: bool,
    /// The byte before the next one (as replaced; 0 at the start).
    prev: u8,
    /// Whether anything was replaced.
    marked: bool,
}

/// The longest token replaced, and the byte after it that is looked at.
const MARK_LOOKAHEAD: usize = "-Infinity".len() + 1;

impl Marker {
    /// Marks the tokens starting in `bytes[from..limit]`, looking at most
    /// [`MARK_LOOKAHEAD`] bytes past each (the caller keeps that many
    /// bytes past `limit` unless `bytes` ends the text); returns where the
    /// next call starts (`limit`, or past a token that crosses it).
    fn run(&mut self, bytes: &mut [u8], from: usize, limit: usize) -> usize {
        let mut i = from;
        while i < limit {
            let b = bytes[i];
            if self.in_string {
                if self.escaped {
                    self.escaped = false;
                } else if b == b'\\' {
                    self.escaped = true;
                } else if b == b'"' {
                    self.in_string = false;
                }
                self.prev = b;
                i += 1;
                continue;
            }
            if b == b'"' {
                self.in_string = true;
                self.prev = b;
                i += 1;
                continue;
            }
            let rest = &bytes[i..];
            let prev = self.prev;
            let hit = [
                ("-Infinity", NEG_INF_MARK),
                ("Infinity", INF_MARK),
                ("NaN", NAN_MARK),
            ]
            .into_iter()
            .find(|(tok, _)| {
                rest.starts_with(tok.as_bytes())
                    && rest
                        .get(tok.len())
                        .is_none_or(|c| !c.is_ascii_alphanumeric())
                    && !prev.is_ascii_alphanumeric()
            });
            if let Some((tok, mark)) = hit {
                bytes[i..i + tok.len()].copy_from_slice(mark.as_bytes());
                i += tok.len();
                self.prev = b'"';
                self.marked = true;
            } else {
                self.prev = b;
                i += 1;
            }
        }
        i
    }
}

/// A JSON text read a block at a time as [`Doc::parse`] sees it: a leading
/// UTF-8 byte order mark dropped, `NaN` and the infinities marked
/// ([`mark_nonfinite`]), without the whole text in memory.
pub struct Marked<R> {
    inner: R,
    buf: Vec<u8>,
    /// `buf[start..ready]` is marked and not yet handed out; `buf[ready..end]`
    /// read and not yet marked.
    start: usize,
    ready: usize,
    end: usize,
    eof: bool,
    bom_checked: bool,
    marker: Marker,
}

impl<R: std::io::Read> Marked<R> {
    /// The text of `inner`, marked.
    pub fn new(inner: R) -> Self {
        Self::with_block(inner, 1 << 16)
    }

    /// As [`Marked::new`], reading `block` bytes at a time (more than
    /// [`MARK_LOOKAHEAD`]; small ones test the boundaries).
    fn with_block(inner: R, block: usize) -> Self {
        Marked {
            inner,
            buf: vec![0; block.max(2 * MARK_LOOKAHEAD)],
            start: 0,
            ready: 0,
            end: 0,
            eof: false,
            bom_checked: false,
            marker: Marker::default(),
        }
    }

    /// Whether a `NaN` or an infinity was marked so far (all of them once
    /// the text is read to its end).
    pub fn marked(&self) -> bool {
        self.marker.marked
    }
}

impl<R: std::io::Read> std::io::Read for Marked<R> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        loop {
            if self.start < self.ready {
                let n = out.len().min(self.ready - self.start);
                out[..n].copy_from_slice(&self.buf[self.start..self.start + n]);
                self.start += n;
                return Ok(n);
            }
            if self.eof && self.ready >= self.end {
                return Ok(0);
            }
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.ready -= self.start;
            self.start = 0;
            if !self.eof {
                let n = self.inner.read(&mut self.buf[self.end..])?;
                self.end += n;
                self.eof = n == 0;
            }
            if !self.bom_checked {
                if self.end < 3 && !self.eof {
                    continue;
                }
                self.bom_checked = true;
                if self.buf[..self.end].starts_with("\u{feff}".as_bytes()) {
                    self.start = 3;
                    self.ready = 3;
                }
            }
            let limit = if self.eof {
                self.end
            } else {
                self.end.saturating_sub(MARK_LOOKAHEAD)
            };
            if limit > self.ready {
                self.ready = self
                    .marker
                    .run(&mut self.buf[..self.end], self.ready, limit);
            }
        }
    }
}

impl Doc {
    /// Parses `text`; a syntax error names the line and column.
    pub fn parse(name: &str, mut text: String) -> CliResult<Doc> {
        if text.trim().is_empty() {
            return Err(CliError::input(format!(
                "{name}: empty input, expected JSON"
            )));
        }
        // A UTF-8 byte order mark (as some Windows editors write) is not
        // part of the JSON: dropped.
        if text.starts_with('\u{feff}') {
            text.drain(..'\u{feff}'.len_utf8());
        }
        let marked = mark_nonfinite(&mut text);
        let root: Value = serde_json::from_str(&text).map_err(|e| {
            CliError::input(format!(
                "{name}: invalid JSON at line {} column {}: {}",
                e.line(),
                e.column(),
                strip_position(&e.to_string())
            ))
        })?;
        // serde_json keeps the last of repeated keys; a second pass over
        // the text refuses them instead.
        serde_json::from_str::<NoDuplicates>(&text).map_err(|e| {
            CliError::input(format!(
                "{name}: invalid JSON at line {} column {}: {} (each key may appear once in an object)",
                e.line(),
                e.column(),
                strip_position(&e.to_string())
            ))
        })?;
        Ok(Doc {
            name: name.to_string(),
            root,
            nonfinite_markers: marked,
        })
    }

    /// This document's messages about another value (`root`).
    pub fn with_root(self, root: Value) -> Doc {
        Doc { root, ..self }
    }

    /// An error about this document at `at` (e.g. `curve 3`).
    pub fn err(&self, at: &str, message: impl AsRef<str>) -> CliError {
        if at.is_empty() {
            CliError::input(format!("{}: {}", self.name, message.as_ref()))
        } else {
            CliError::input(format!("{}: {at}: {}", self.name, message.as_ref()))
        }
    }

    /// The object at `v`, or an error naming `at`.
    pub fn object<'a>(&self, v: &'a Value, at: &str) -> CliResult<&'a Map> {
        v.as_object()
            .ok_or_else(|| self.err(at, format!("expected an object, found {}", kind(v))))
    }

    /// Rejects fields of `obj` not in `known` (typos would otherwise be
    /// silently ignored); `ignored` fields are accepted and skipped.
    pub fn check_fields(&self, obj: &Map, at: &str, known: &[&str], ignored: &[&str]) -> CliResult {
        for key in obj.keys() {
            if !known.contains(&key.as_str()) && !ignored.contains(&key.as_str()) {
                return Err(self.err(
                    at,
                    format!(
                        "unknown field \"{key}\" (expected {})",
                        known
                            .iter()
                            .map(|k| format!("\"{k}\""))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }

    /// A number (NaN and infinities from `NaN`/`Infinity` tokens included).
    pub fn number(&self, v: &Value, at: &str) -> CliResult<f64> {
        match v {
            Value::Number(n) => n
                .as_f64()
                .ok_or_else(|| self.err(at, "number out of range")),
            Value::String(s) if self.nonfinite_markers => match s.as_str() {
                "N" => Ok(f64::NAN),
                "Infini" => Ok(f64::INFINITY),
                "-Infini" => Ok(f64::NEG_INFINITY),
                _ => Err(self.err(at, "expected a number, found a string")),
            },
            other => Err(self.err(at, format!("expected a number, found {}", kind(other)))),
        }
    }

    /// A non-negative integer: an integer token, or a number with no
    /// fraction (`1e12`, `3.0`) below `2^64`, exactly. Larger whole numbers
    /// are more than any of the command's limits, and said so.
    pub fn count(&self, v: &Value, at: &str) -> CliResult<u64> {
        if let Some(n) = v.as_u64() {
            return Ok(n);
        }
        let not_integer = || {
            self.err(
                at,
                format!("expected a non-negative integer, found {}", short(v)),
            )
        };
        let Value::Number(n) = v else {
            return Err(not_integer());
        };
        match n.as_f64() {
            // Below 2^64 a whole f64 converts exactly.
            Some(f) if f >= 0.0 && f.fract() == 0.0 && f < 18_446_744_073_709_551_616.0 => {
                Ok(f as u64)
            }
            Some(f) if f.is_finite() && f > 0.0 && f.fract() == 0.0 => Err(self.err(
                at,
                format!(
                    "{} is more than any limit of the command (the largest count it reads is \
                     {})",
                    fmt_f64(f),
                    u64::MAX
                ),
            )),
            _ => Err(not_integer()),
        }
    }

    /// A string's text, or `None` for a number (the markers that stand for
    /// `NaN` and the infinities are numbers, not text).
    pub fn text<'a>(&self, v: &'a Value) -> Option<&'a str> {
        let s = v.as_str()?;
        let marker = |m: &str| m.trim_matches('"') == s;
        if self.nonfinite_markers && [NAN_MARK, INF_MARK, NEG_INF_MARK].into_iter().any(marker) {
            return None;
        }
        Some(s)
    }

    /// An array whose entries must be objects, or an error naming `at`.
    /// A flat array ([`Value::Floats`], [`Value::FloatRows`]) has no object
    /// to give: it is refused as its first entry `{item} 0` would be.
    pub fn objects<'a>(&self, v: &'a Value, at: &str, item: &str) -> CliResult<&'a [Value]> {
        match v {
            Value::Array(xs) => Ok(xs),
            Value::Floats(_) | Value::FloatRows { .. } => {
                let first = if matches!(v, Value::Floats(_)) {
                    "a number"
                } else {
                    "an array"
                };
                Err(self.err(
                    &format!("{item} 0"),
                    format!("expected an object, found {first}"),
                ))
            }
            _ => Err(self.err(at, format!("expected an array, found {}", kind(v)))),
        }
    }

    /// An array of numbers.
    pub fn numbers(&self, v: &Value, at: &str) -> CliResult<Vec<f64>> {
        match v {
            Value::Floats(xs) => Ok(xs.clone()),
            Value::FloatRows { .. } => {
                Err(self.err(&join(at, "entry 0"), "expected a number, found an array"))
            }
            Value::Array(xs) => xs
                .iter()
                .enumerate()
                .map(|(i, x)| self.number(x, &join(at, &format!("entry {i}"))))
                .collect(),
            _ => Err(self.err(at, format!("expected an array, found {}", kind(v)))),
        }
    }

    /// An array of points, each an array of numbers (`[lat, lon]` pairs
    /// converted to unit vectors with `latlon`). `item` names the entries in
    /// messages ("point", "control point").
    pub fn points(
        &self,
        v: &Value,
        at: &str,
        item: &str,
        latlon: bool,
    ) -> CliResult<Vec<Vec<f64>>> {
        let mut out = Vec::new();
        self.each_point(v, at, item, latlon, &mut |_, p| out.push(p.to_vec()))?;
        Ok(out)
    }

    /// An array of points as [`Doc::points`] reads it, kept flat: borrowed
    /// from the tree when it is already flat and no conversion is asked
    /// for, so that a large point set is not copied a point at a time.
    pub fn point_rows<'a>(
        &self,
        v: &'a Value,
        at: &str,
        item: &str,
        latlon: bool,
    ) -> CliResult<PointRows<'a>> {
        if let (Value::FloatRows { width, data }, false) = (v, latlon) {
            return Ok(PointRows {
                data: std::borrow::Cow::Borrowed(data),
                width: *width,
                ragged: None,
            });
        }
        let mut data = Vec::new();
        let mut width = None;
        let mut ragged = None;
        self.each_point(v, at, item, latlon, &mut |i, p| match width {
            None => {
                width = Some(p.len());
                data.extend_from_slice(p);
            }
            Some(w) if ragged.is_none() && p.len() != w => ragged = Some((i, p.len())),
            Some(_) if ragged.is_none() => data.extend_from_slice(p),
            Some(_) => {}
        })?;
        Ok(PointRows {
            data: std::borrow::Cow::Owned(data),
            width: width.unwrap_or(if latlon { 3 } else { 0 }),
            ragged,
        })
    }

    /// Calls `f(i, point)` on every point of an array of points, in order,
    /// after checking it (and converting `[lat, lon]` with `latlon`).
    fn each_point(
        &self,
        v: &Value,
        at: &str,
        item: &str,
        latlon: bool,
        f: &mut dyn FnMut(usize, &[f64]),
    ) -> CliResult {
        let here = |i: usize| join(at, &format!("{item} {i}"));
        let mut emit = |i: usize, coords: &[f64]| -> CliResult {
            if !latlon {
                f(i, coords);
                return Ok(());
            }
            if coords.len() != 2 {
                return Err(self.err(
                    &here(i),
                    format!(
                        "with --latlon a point is [latitude, longitude] in degrees, got {} numbers",
                        coords.len()
                    ),
                ));
            }
            let p = checked_latlon(coords[0], coords[1]).map_err(|m| self.err(&here(i), m))?;
            f(i, &p);
            Ok(())
        };
        let arr = match v {
            Value::FloatRows { width, data } => {
                for (i, row) in data.chunks_exact(*width).enumerate() {
                    emit(i, row)?;
                }
                return Ok(());
            }
            Value::Floats(_) => {
                return Err(self.err(&here(0), "expected an array of coordinates, found a number"))
            }
            Value::Array(xs) => xs,
            _ => return Err(self.err(at, format!("expected an array, found {}", kind(v)))),
        };
        let mut coords = Vec::new();
        for (i, p) in arr.iter().enumerate() {
            match p {
                Value::Array(xs) => {
                    coords.clear();
                    for x in xs {
                        // The location's text only for a message.
                        let c = match x {
                            Value::Number(n) => n.as_f64(),
                            _ => None,
                        };
                        coords.push(match c {
                            Some(c) => c,
                            None => self.number(x, &here(i))?,
                        });
                    }
                    emit(i, &coords)?;
                }
                Value::Floats(xs) => emit(i, xs)?,
                Value::FloatRows { .. } => {
                    return Err(self.err(&here(i), "expected a number, found an array"))
                }
                other => {
                    return Err(self.err(
                        &here(i),
                        format!("expected an array of coordinates, found {}", kind(other)),
                    ))
                }
            }
        }
        Ok(())
    }
}

/// A JSON input read in passes, never held whole (`average`'s, issue 24
/// item 5): a file, opened again for each pass; standard input redirected
/// from a file, read again from where it started; a pipe (or any input
/// that is not a regular file), copied on the first pass into an unlinked
/// temporary file, so that nothing is left behind. The first pass
/// ([`Input::open`]) checks what [`super::output::read_input`] and
/// [`Doc::parse`] check first, with their messages: UTF-8 text, not only
/// white space; and notes whether `NaN` or an infinity occurs.
pub struct Input {
    /// The name used in messages: the path, or `<stdin>`.
    pub name: String,
    file: std::fs::File,
    /// Where the text starts in `file`.
    start: u64,
    marked: bool,
}

/// The UTF-8 check and the white-space check of [`Input::open`] over a
/// text read a block at a time.
#[derive(Default)]
struct TextCheck {
    /// Bytes checked before `carry`.
    offset: usize,
    /// The start of a character split across two blocks.
    carry: Vec<u8>,
    /// Whether a character other than white space was seen.
    content: bool,
}

impl TextCheck {
    /// Checks the next `block` (`None`: the end); the error is
    /// [`std::str::Utf8Error`]'s message, counted from the text's start.
    fn feed(&mut self, block: Option<&[u8]>) -> Result<(), String> {
        let mut v = std::mem::take(&mut self.carry);
        v.extend_from_slice(block.unwrap_or_default());
        let valid = match std::str::from_utf8(&v) {
            Ok(t) => {
                self.content |= t.chars().any(|c| !c.is_whitespace());
                v.len()
            }
            Err(e) => {
                let ok = e.valid_up_to();
                let t = std::str::from_utf8(&v[..ok]).expect("valid up to here");
                self.content |= t.chars().any(|c| !c.is_whitespace());
                match (e.error_len(), block) {
                    (Some(n), _) => {
                        return Err(format!(
                            "invalid utf-8 sequence of {n} bytes from index {}",
                            self.offset + ok
                        ))
                    }
                    (None, None) => {
                        return Err(format!(
                            "incomplete utf-8 byte sequence from index {}",
                            self.offset + ok
                        ))
                    }
                    (None, Some(_)) => ok,
                }
            }
        };
        self.carry = v[valid..].to_vec();
        self.offset += valid;
        Ok(())
    }
}

impl Input {
    /// Opens `path` (`-` or `None`: standard input, refused when it is a
    /// terminal) and reads it through once (see [`Input`]).
    pub fn open(path: Option<&std::path::Path>) -> CliResult<Input> {
        use std::io::{IsTerminal, Read, Seek};
        let stdin = match path {
            None => {
                if std::io::stdin().is_terminal() {
                    return Err(CliError::input(
                        "no input: give a file, or - for standard input (see --help for the format)",
                    ));
                }
                true
            }
            Some(p) => p.as_os_str() == "-",
        };
        let name = match path {
            Some(p) if !stdin => p.display().to_string(),
            _ => "<stdin>".to_string(),
        };
        let cannot = |e: std::io::Error| CliError::input(format!("{name}: cannot read: {e}"));
        let mut file = if stdin {
            use std::os::fd::AsFd;
            std::fs::File::from(
                std::io::stdin()
                    .as_fd()
                    .try_clone_to_owned()
                    .map_err(cannot)?,
            )
        } else {
            std::fs::File::open(path.expect("a path")).map_err(cannot)?
        };
        let regular = file.metadata().is_ok_and(|m| m.is_file());
        let start = if regular {
            file.stream_position().unwrap_or(0)
        } else {
            0
        };
        let mut spool = if regular {
            None
        } else {
            Some(std::io::BufWriter::new(tempfile::tempfile().map_err(
                |e| CliError::runtime(format!("{name}: cannot make a temporary copy: {e}")),
            )?))
        };
        let mut check = TextCheck::default();
        let mut buf = vec![0u8; 1 << 16];
        let not_utf8 = |m: String| {
            if stdin {
                CliError::input(format!(
                    "{name}: cannot read: stream did not contain valid UTF-8"
                ))
            } else {
                CliError::input(format!("{name}: not UTF-8 text: {m}"))
            }
        };
        loop {
            let n = match file.read(&mut buf) {
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(cannot(e)),
            };
            if n == 0 {
                check.feed(None).map_err(not_utf8)?;
                break;
            }
            check.feed(Some(&buf[..n])).map_err(not_utf8)?;
            if let Some(s) = &mut spool {
                std::io::Write::write_all(s, &buf[..n]).map_err(|e| {
                    CliError::runtime(format!("{name}: cannot make a temporary copy: {e}"))
                })?;
            }
        }
        if !check.content {
            return Err(CliError::input(format!(
                "{name}: empty input, expected JSON"
            )));
        }
        if let Some(s) = spool {
            file = s.into_inner().map_err(|e| {
                CliError::runtime(format!("{name}: cannot make a temporary copy: {e}"))
            })?;
        }
        let mut input = Input {
            name: name.clone(),
            file,
            start,
            marked: false,
        };
        let mut text = input.pass()?;
        std::io::copy(&mut text, &mut std::io::sink()).map_err(cannot)?;
        input.marked = text.get_ref().marked();
        Ok(input)
    }

    /// The text from its start, as [`Doc::parse`] reads it ([`Marked`]),
    /// buffered again for serde_json, which reads a byte at a time.
    pub fn pass(&self) -> CliResult<std::io::BufReader<Marked<std::fs::File>>> {
        use std::io::Seek;
        let cannot =
            |e: std::io::Error| CliError::input(format!("{}: cannot read: {e}", self.name));
        let mut f = self.file.try_clone().map_err(cannot)?;
        f.seek(std::io::SeekFrom::Start(self.start))
            .map_err(cannot)?;
        Ok(std::io::BufReader::with_capacity(1 << 16, Marked::new(f)))
    }

    /// A document of no value that words messages about this input as
    /// [`Doc::parse`]'s would (`NaN` read as a number where it occurs).
    pub fn doc(&self) -> Doc {
        Doc {
            name: self.name.clone(),
            root: Value::Null,
            nonfinite_markers: self.marked,
        }
    }

    /// The message of [`Doc::parse`] for the error `e` of a pass that
    /// refuses a key given twice: a syntax error anywhere in the text wins
    /// over a repeated key (`Doc::parse` finds those first), so the text is
    /// read once more for it.
    pub fn parse_error(&self, e: serde_json::Error) -> CliError {
        let name = &self.name;
        let syntax = |e: &serde_json::Error| {
            CliError::input(format!(
                "{name}: invalid JSON at line {} column {}: {}",
                e.line(),
                e.column(),
                strip_position(&e.to_string())
            ))
        };
        if e.is_io() {
            return CliError::input(format!("{name}: cannot read: {e}"));
        }
        if !e.is_data() {
            return syntax(&e);
        }
        if let Ok(text) = self.pass() {
            if let Err(s) = serde_json::from_reader::<_, serde::de::IgnoredAny>(text) {
                if !s.is_data() && !s.is_io() {
                    return syntax(&s);
                }
            }
        }
        // The key given twice: where `Doc::parse` names it. A reader's
        // position after a key differs from a slice's by the white space
        // it has peeked at (a column either way), so the text is read
        // whole for this one message: the input's size, within the bound.
        let mut text = String::new();
        if let Ok(mut r) = self.pass() {
            if std::io::Read::read_to_string(&mut r, &mut text).is_ok() {
                if let Err(e) = serde_json::from_str::<NoDuplicates>(&text) {
                    return CliError::input(format!(
                        "{name}: invalid JSON at line {} column {}: {} (each key may appear once in an object)",
                        e.line(),
                        e.column(),
                        strip_position(&e.to_string())
                    ));
                }
            }
        }
        drop(text);
        CliError::input(format!(
            "{name}: invalid JSON at line {} column {}: {} (each key may appear once in an object)",
            e.line(),
            e.column(),
            strip_position(&e.to_string())
        ))
    }
}

/// What [`stream_field`] read around the streamed array.
#[derive(Debug, Default)]
pub struct Streamed {
    /// The document's value when it is not an object.
    pub not_object: Option<Value>,
    /// The top-level fields in order: the streamed field as `null` when it
    /// was an array, as its value when it was not.
    pub fields: Vec<(String, Value)>,
    /// Whether the field was an array, streamed.
    pub streamed: bool,
}

/// Reads a JSON document from `r` whose top-level object's field `key`
/// is an array, handing each entry of that array to `each` as it is read
/// (so the array is never held); the other fields are kept. With `unique`,
/// an object with a key twice is an error (see [`Input::parse_error`]). An
/// `Err` from `each` stops the reading.
pub fn stream_field<R: std::io::Read>(
    r: R,
    key: &str,
    unique: bool,
    each: &mut dyn FnMut(Value) -> Result<(), String>,
) -> Result<Streamed, serde_json::Error> {
    use serde::de::DeserializeSeed;
    let mut de = serde_json::Deserializer::from_reader(r);
    let top = TopSeed { key, unique, each }.deserialize(&mut de)?;
    de.end()?;
    Ok(top)
}

struct TopSeed<'a, 'f> {
    key: &'a str,
    unique: bool,
    each: &'f mut dyn FnMut(Value) -> Result<(), String>,
}

impl<'de> serde::de::DeserializeSeed<'de> for TopSeed<'_, '_> {
    type Value = Streamed;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Streamed, D::Error> {
        d.deserialize_any(self)
    }
}

/// A document that is not an object: its value, read as [`Value`].
fn not_object(v: Value) -> Streamed {
    Streamed {
        not_object: Some(v),
        ..Streamed::default()
    }
}

impl<'de> serde::de::Visitor<'de> for TopSeed<'_, '_> {
    type Value = Streamed;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("any valid JSON value")
    }
    fn visit_bool<E>(self, b: bool) -> Result<Streamed, E> {
        Ok(not_object(Value::Bool(b)))
    }
    fn visit_i64<E>(self, n: i64) -> Result<Streamed, E> {
        Ok(not_object(Value::Number(n.into())))
    }
    fn visit_u64<E>(self, n: u64) -> Result<Streamed, E> {
        Ok(not_object(Value::Number(n.into())))
    }
    fn visit_f64<E>(self, x: f64) -> Result<Streamed, E> {
        Ok(not_object(
            serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number),
        ))
    }
    fn visit_str<E>(self, s: &str) -> Result<Streamed, E> {
        Ok(not_object(Value::String(s.to_string())))
    }
    fn visit_unit<E>(self) -> Result<Streamed, E> {
        Ok(not_object(Value::Null))
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, a: A) -> Result<Streamed, A::Error> {
        let v = ValueVisitor {
            unique: self.unique,
        };
        Ok(not_object(serde::de::Visitor::visit_seq(v, a)?))
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut m: A) -> Result<Streamed, A::Error> {
        let mut out = Streamed::default();
        let seed = ValueSeed {
            unique: self.unique,
        };
        while let Some(k) = m.next_key::<String>()? {
            if self.unique && out.fields.iter().any(|(f, _)| *f == k) {
                return Err(duplicate_key(&k));
            }
            if k == self.key {
                let v = m.next_value_seed(FieldSeed {
                    unique: self.unique,
                    each: &mut *self.each,
                })?;
                out.streamed = v.is_none();
                out.fields.push((k, v.unwrap_or(Value::Null)));
            } else {
                let v = m.next_value_seed(seed)?;
                out.fields.push((k, v));
            }
        }
        Ok(out)
    }
}

/// The streamed field: `None` when it was an array (each entry handed
/// over), else its value.
struct FieldSeed<'f> {
    unique: bool,
    each: &'f mut dyn FnMut(Value) -> Result<(), String>,
}

impl<'de> serde::de::DeserializeSeed<'de> for FieldSeed<'_> {
    type Value = Option<Value>;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Option<Value>, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> serde::de::Visitor<'de> for FieldSeed<'_> {
    type Value = Option<Value>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("any valid JSON value")
    }
    fn visit_bool<E>(self, b: bool) -> Result<Option<Value>, E> {
        Ok(Some(Value::Bool(b)))
    }
    fn visit_i64<E>(self, n: i64) -> Result<Option<Value>, E> {
        Ok(Some(Value::Number(n.into())))
    }
    fn visit_u64<E>(self, n: u64) -> Result<Option<Value>, E> {
        Ok(Some(Value::Number(n.into())))
    }
    fn visit_f64<E>(self, x: f64) -> Result<Option<Value>, E> {
        Ok(Some(
            serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number),
        ))
    }
    fn visit_str<E>(self, s: &str) -> Result<Option<Value>, E> {
        Ok(Some(Value::String(s.to_string())))
    }
    fn visit_unit<E>(self) -> Result<Option<Value>, E> {
        Ok(Some(Value::Null))
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, m: A) -> Result<Option<Value>, A::Error> {
        let v = ValueVisitor {
            unique: self.unique,
        };
        Ok(Some(serde::de::Visitor::visit_map(v, m)?))
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut a: A) -> Result<Option<Value>, A::Error> {
        let seed = ValueSeed {
            unique: self.unique,
        };
        while let Some(v) = a.next_element_seed(seed)? {
            (self.each)(v).map_err(serde::de::Error::custom)?;
        }
        Ok(None)
    }
}

/// An array of points read flat by [`Doc::point_rows`].
#[derive(Debug, Clone, PartialEq)]
pub struct PointRows<'a> {
    /// The points' coordinates, one point after another (up to the first
    /// point of another length).
    pub data: std::borrow::Cow<'a, [f64]>,
    /// Coordinates per point (those of the first point; 0 for no point, 3
    /// with `--latlon`).
    pub width: usize,
    /// The first point whose number of coordinates differs from the first
    /// point's: its index and its number of coordinates.
    pub ragged: Option<(usize, usize)>,
}

/// A JSON value walked only to find an object with a key twice.
struct NoDuplicates;

impl<'de> serde::Deserialize<'de> for NoDuplicates {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NoDuplicatesVisitor)
    }
}

struct NoDuplicatesVisitor;

impl<'de> serde::de::Visitor<'de> for NoDuplicatesVisitor {
    type Value = NoDuplicates;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E>(self, _: bool) -> Result<NoDuplicates, E> {
        Ok(NoDuplicates)
    }
    fn visit_i64<E>(self, _: i64) -> Result<NoDuplicates, E> {
        Ok(NoDuplicates)
    }
    fn visit_u64<E>(self, _: u64) -> Result<NoDuplicates, E> {
        Ok(NoDuplicates)
    }
    fn visit_f64<E>(self, _: f64) -> Result<NoDuplicates, E> {
        Ok(NoDuplicates)
    }
    fn visit_str<E>(self, _: &str) -> Result<NoDuplicates, E> {
        Ok(NoDuplicates)
    }
    fn visit_unit<E>(self) -> Result<NoDuplicates, E> {
        Ok(NoDuplicates)
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut a: A) -> Result<NoDuplicates, A::Error> {
        while a.next_element::<NoDuplicates>()?.is_some() {}
        Ok(NoDuplicates)
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut m: A) -> Result<NoDuplicates, A::Error> {
        let mut keys = std::collections::HashSet::new();
        while let Some(k) = m.next_key::<String>()? {
            if !keys.insert(k.clone()) {
                return Err(duplicate_key(&k));
            }
            m.next_value::<NoDuplicates>()?;
        }
        Ok(NoDuplicates)
    }
}

/// The unit vector of `[lat, lon]` in degrees, or why it is not a place:
/// a latitude outside `[-90, 90]` or a non-finite longitude.
pub fn checked_latlon(lat: f64, lon: f64) -> Result<[f64; 3], String> {
    // Also refuses NaN.
    if !(-90.0..=90.0).contains(&lat) {
        return Err(format!("latitude {lat} lies outside [-90, 90] degrees"));
    }
    if !lon.is_finite() {
        return Err(format!("longitude {lon} is not a finite number"));
    }
    Ok(latlon_to_xyz(lat, lon))
}

/// `a, b`, or `b` when `a` is empty.
pub fn join(a: &str, b: &str) -> String {
    if a.is_empty() {
        b.to_string()
    } else {
        format!("{a}, {b}")
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) | Value::Floats(_) | Value::FloatRows { .. } => "an array",
        Value::Object(_) => "an object",
    }
}

fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 40 {
        format!("{}...", s.chars().take(37).collect::<String>())
    } else {
        s
    }
}

/// serde_json appends " at line L column C"; the caller prints them first.
fn strip_position(msg: &str) -> &str {
    msg.rfind(" at line ").map_or(msg, |i| &msg[..i])
}

/// Unit vector of latitude `lat` and longitude `lon`, in degrees:
/// `(cos lat cos lon, cos lat sin lon, sin lat)`. Non-finite input gives a
/// non-finite vector (which the library rejects with its index).
pub fn latlon_to_xyz(lat: f64, lon: f64) -> [f64; 3] {
    let (la, lo) = (lat.to_radians(), lon.to_radians());
    [la.cos() * lo.cos(), la.cos() * lo.sin(), la.sin()]
}

/// `[lat, lon]` in degrees of a point of `S^2` (normalised first).
pub fn xyz_to_latlon(p: &[f64]) -> [f64; 2] {
    let (x, y, z) = (p[0], p[1], p[2]);
    let lat = z.atan2(x.hypot(y)).to_degrees();
    let lon = if x == 0.0 && y == 0.0 {
        0.0
    } else {
        y.atan2(x).to_degrees()
    };
    [lat, lon]
}

// ---------------------------------------------------------------- output

/// A JSON value to write, with object fields in the order given (the
/// contract's order), and numbers written by serde_json's shortest
/// round-trip formatting.
#[derive(Debug, Clone, PartialEq)]
pub enum Out {
    /// A float (non-finite values are written as `null`).
    Num(f64),
    /// An integer.
    Int(u64),
    /// A string.
    Str(String),
    /// `true` or `false`.
    Bool(bool),
    /// An array.
    Arr(Vec<Out>),
    /// An object, fields in order.
    Obj(Vec<(&'static str, Out)>),
}

impl Out {
    /// An array of floats.
    pub fn nums(xs: &[f64]) -> Out {
        Out::Arr(xs.iter().map(|&x| Out::Num(x)).collect())
    }

    /// Writes `self` compactly.
    fn compact(&self, o: &mut String) {
        match self {
            Out::Num(x) => o.push_str(&fmt_f64(*x)),
            Out::Int(n) => o.push_str(&n.to_string()),
            Out::Bool(b) => o.push_str(if *b { "true" } else { "false" }),
            Out::Str(s) => o.push_str(&serde_json::to_string(s).expect("strings serialise")),
            Out::Arr(xs) => {
                o.push('[');
                for (i, x) in xs.iter().enumerate() {
                    if i > 0 {
                        o.push_str(", ");
                    }
                    x.compact(o);
                }
                o.push(']');
            }
            Out::Obj(fields) => {
                o.push('{');
                for (i, (k, v)) in fields.iter().enumerate() {
                    if i > 0 {
                        o.push_str(", ");
                    }
                    o.push('"');
                    o.push_str(k);
                    o.push_str("\": ");
                    v.compact(o);
                }
                o.push('}');
            }
        }
    }

    /// Length of the compact form, or `None` once it exceeds `limit`.
    fn compact_len(&self, limit: usize) -> Option<usize> {
        let len = match self {
            Out::Num(x) => fmt_f64(*x).len(),
            Out::Int(n) => n.to_string().len(),
            Out::Bool(b) => 4 + usize::from(!*b),
            Out::Str(s) => s.len() + 2,
            Out::Arr(xs) => {
                let mut n = 2 + 2 * xs.len().saturating_sub(1);
                for x in xs {
                    n += x.compact_len(limit.checked_sub(n)?)?;
                }
                n
            }
            Out::Obj(fields) => {
                let mut n = 2 + 2 * fields.len().saturating_sub(1);
                for (k, v) in fields {
                    n += k.len() + 4;
                    n += v.compact_len(limit.checked_sub(n)?)?;
                }
                n
            }
        };
        (len <= limit).then_some(len)
    }

    /// Writes `self` indented, each array or object on one line when it
    /// fits in `WIDTH` columns, else one entry per line.
    fn pretty(&self, o: &mut String, indent: usize, used: usize) {
        const WIDTH: usize = 100;
        let fits = WIDTH
            .checked_sub(indent.max(used))
            .and_then(|room| self.compact_len(room))
            .is_some();
        match self {
            Out::Arr(xs) if !fits && !xs.is_empty() => {
                o.push_str("[\n");
                for (i, x) in xs.iter().enumerate() {
                    push_indent(o, indent + 2);
                    x.pretty(o, indent + 2, indent + 2);
                    o.push_str(if i + 1 < xs.len() { ",\n" } else { "\n" });
                }
                push_indent(o, indent);
                o.push(']');
            }
            Out::Obj(fields) if !fits && !fields.is_empty() => {
                o.push_str("{\n");
                for (i, (k, v)) in fields.iter().enumerate() {
                    push_indent(o, indent + 2);
                    o.push('"');
                    o.push_str(k);
                    o.push_str("\": ");
                    v.pretty(o, indent + 2, indent + 2 + k.len() + 4);
                    o.push_str(if i + 1 < fields.len() { ",\n" } else { "\n" });
                }
                push_indent(o, indent);
                o.push('}');
            }
            _ => self.compact(o),
        }
    }

    /// `self` as [`Out::to_text`] lays it out when it starts at column
    /// `used` of a line indented by `indent` (no final newline): for writers
    /// that stream a document piece by piece.
    pub fn pretty_at(&self, indent: usize, used: usize) -> String {
        let mut o = String::new();
        self.pretty(&mut o, indent, used);
        o
    }

    /// The document as text, ending in a newline.
    pub fn to_text(&self) -> String {
        let mut o = String::new();
        self.pretty(&mut o, 0, 0);
        o.push('\n');
        o
    }

    /// Writes the document `{key: [item(0), ..., item(n - 1)], tail...}`
    /// to `w` byte for byte as [`Out::to_text`] lays it out, building one
    /// item at a time (never the array, nor the text of the whole
    /// document): for outputs of millions of items. [`ArrayDoc`] takes the
    /// items as they come.
    pub fn write_array_doc(
        w: &mut dyn std::io::Write,
        key: &'static str,
        n: usize,
        item: &mut dyn FnMut(usize) -> Out,
        tail: Vec<(&'static str, Out)>,
    ) -> std::io::Result<()> {
        let mut doc = ArrayDoc::new(w, key);
        for i in 0..n {
            doc.push(item(i))?;
        }
        doc.finish(tail)
    }
}

/// The document `{key: [items...], tail...}` written as its items come
/// ([`ArrayDoc::push`]), byte for byte as [`Out::to_text`] lays out the
/// whole: an array that fits on one line is held (a few items) and laid
/// out whole at [`ArrayDoc::finish`]; a longer one is written an item at a
/// time, so that a run of millions of averages, computed a chunk at a time,
/// never holds them all.
pub struct ArrayDoc<'w> {
    w: &'w mut dyn std::io::Write,
    key: &'static str,
    /// The items so far while the array may still fit on one line; `None`
    /// once it does not (the items are then written as they come).
    short: Option<Vec<Out>>,
    /// The compact length of the items held.
    len: usize,
    /// Items written (long layout).
    written: usize,
    /// Text not yet written.
    buf: String,
}

impl<'w> ArrayDoc<'w> {
    /// Widest array laid out on one line.
    const WIDTH: usize = 100;

    /// A document whose array is `key`, to be written to `w`.
    pub fn new(w: &'w mut dyn std::io::Write, key: &'static str) -> Self {
        ArrayDoc {
            w,
            key,
            short: Some(Vec::new()),
            len: 0,
            written: 0,
            buf: String::new(),
        }
    }

    /// The next item of the array.
    pub fn push(&mut self, item: Out) -> std::io::Result<()> {
        let Some(held) = &mut self.short else {
            return self.write_long(&item);
        };
        let fits = match item.compact_len(Self::WIDTH.saturating_sub(self.len)) {
            Some(l) => {
                self.len += l + 2;
                self.len <= Self::WIDTH
            }
            None => false,
        };
        held.push(item);
        if fits {
            return Ok(());
        }
        // As `pretty` expands an object and an array too long for a line.
        let held = self.short.take().expect("held items");
        self.buf = format!("{{\n  \"{}\": [\n", self.key);
        for item in &held {
            self.write_long(item)?;
        }
        Ok(())
    }

    fn write_long(&mut self, item: &Out) -> std::io::Result<()> {
        if self.written > 0 {
            self.buf.push_str(",\n");
        }
        push_indent(&mut self.buf, 4);
        item.pretty(&mut self.buf, 4, 4);
        self.written += 1;
        if self.buf.len() >= 1 << 16 {
            self.w.write_all(self.buf.as_bytes())?;
            self.buf.clear();
        }
        Ok(())
    }

    /// Ends the array, writes the `tail` fields after it and the rest of
    /// the document.
    pub fn finish(mut self, tail: Vec<(&'static str, Out)>) -> std::io::Result<()> {
        if let Some(held) = self.short.take() {
            let mut fields = vec![(self.key, Out::Arr(held))];
            fields.extend(tail);
            return self.w.write_all(Out::Obj(fields).to_text().as_bytes());
        }
        let o = &mut self.buf;
        o.push_str("\n  ]");
        for (k, v) in &tail {
            o.push_str(",\n  \"");
            o.push_str(k);
            o.push_str("\": ");
            v.pretty(o, 2, 2 + k.len() + 4);
        }
        o.push_str("\n}\n");
        self.w.write_all(self.buf.as_bytes())
    }
}

fn push_indent(o: &mut String, n: usize) {
    o.extend(std::iter::repeat_n(' ', n));
}

/// The shortest decimal that reads back as exactly `x` (serde_json's float
/// formatting); `null` for non-finite values, which JSON cannot hold.
pub fn fmt_f64(x: f64) -> String {
    if x.is_finite() {
        serde_json::to_string(&x).expect("finite floats serialise")
    } else {
        "null".to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Marking a block at a time ([`Marked`]) gives the bytes of marking
    /// the whole text ([`mark_nonfinite`], what [`Doc::parse`] does, after
    /// dropping a byte order mark), whatever the block size: tokens split
    /// across blocks, in strings, escaped quotes, next to letters.
    #[test]
    fn marked_blocks_mark_as_the_whole_text() {
        use rand::{Rng, SeedableRng};
        let pieces = [
            "NaN",
            "Infinity",
            "-Infinity",
            "NaNx",
            "xNaN",
            "\"NaN\"",
            "\"a\\\"NaN\"",
            ", ",
            "[",
            "]",
            "1.5",
            " ",
            "\n",
            "-",
            "Inf",
            "\u{e9}",
        ];
        let mut r = rand::rngs::StdRng::seed_from_u64(5);
        for case in 0..300 {
            let mut text = String::new();
            if case % 7 == 0 {
                text.push('\u{feff}');
            }
            for _ in 0..r.random_range(0..60) {
                text.push_str(pieces[r.random_range(0..pieces.len())]);
            }
            let mut whole = text.strip_prefix('\u{feff}').unwrap_or(&text).to_string();
            let marked = mark_nonfinite(&mut whole);
            for block in [2 * MARK_LOOKAHEAD, 23, 64, 1 << 16] {
                let mut m = Marked::with_block(text.as_bytes(), block);
                let mut out = Vec::new();
                std::io::Read::read_to_end(&mut m, &mut out).unwrap();
                assert_eq!(
                    String::from_utf8(out).unwrap(),
                    whole,
                    "{text:?}, blocks of {block}"
                );
                assert_eq!(m.marked(), marked, "{text:?}");
            }
        }
    }

    /// The UTF-8 check of a text read a block at a time words its error
    /// as `String::from_utf8` does for the whole text, at the same index.
    #[test]
    fn text_check_words_utf8_errors_as_the_whole_text() {
        let texts: [&[u8]; 5] = [
            b"{\"a\": \"\xc3\xa9\xc3\"}",
            b"[1, 2, \xff]",
            b"[\"\xe2\x82\xac\"] \xe2\x82",
            b"  \xe2\x82\xac  ",
            b"\t\n ",
        ];
        for t in texts {
            let want = String::from_utf8(t.to_vec()).err().map(|e| e.to_string());
            for block in 1..=t.len() {
                let mut c = TextCheck::default();
                let got = t
                    .chunks(block)
                    .try_for_each(|b| c.feed(Some(b)))
                    .and_then(|()| c.feed(None))
                    .err();
                assert_eq!(got, want, "{t:?}, blocks of {block}");
                if want.is_none() {
                    let text = std::str::from_utf8(t).unwrap();
                    assert_eq!(c.content, !text.trim().is_empty(), "{t:?}");
                }
            }
        }
    }

    /// The streamed layout is the whole tree's, byte for byte: short
    /// arrays (on one line), long ones, items that fit a line and items
    /// that do not, with and without a tail.
    #[test]
    fn write_array_doc_lays_out_as_to_text() {
        let item = |i: usize, wide: usize| {
            Out::Obj(vec![
                ("average", Out::nums(&vec![0.1 * i as f64; wide])),
                ("iterations", Out::Int(i as u64)),
                ("error", Out::Str("x".repeat(i % 3))),
            ])
        };
        for n in [0, 1, 2, 3, 7, 40] {
            for wide in [0, 1, 3, 12] {
                for tail in [false, true] {
                    let tail_fields = || {
                        if tail {
                            vec![("backend", Out::Str("cpu".into()))]
                        } else {
                            Vec::new()
                        }
                    };
                    let mut fields = vec![(
                        "averages",
                        Out::Arr((0..n).map(|i| item(i, wide)).collect()),
                    )];
                    fields.extend(tail_fields());
                    let whole = Out::Obj(fields).to_text();
                    let mut streamed = Vec::new();
                    Out::write_array_doc(
                        &mut streamed,
                        "averages",
                        n,
                        &mut |i| item(i, wide),
                        tail_fields(),
                    )
                    .unwrap();
                    assert_eq!(
                        String::from_utf8(streamed).unwrap(),
                        whole,
                        "n {n}, wide {wide}, tail {tail}"
                    );
                }
            }
        }
    }

    #[test]
    fn nonfinite_tokens_become_same_length_markers() {
        let text = r#"{"a": [NaN, -Infinity, Infinity], "b": "NaN"}"#;
        let mut marked = text.to_string();
        assert!(mark_nonfinite(&mut marked));
        assert_eq!(marked.len(), text.len());
        let doc = Doc::parse("x", text.to_string()).unwrap();
        let a = doc.numbers(doc.root.get("a").unwrap(), "").unwrap();
        assert!(a[0].is_nan() && a[1] == f64::NEG_INFINITY && a[2] == f64::INFINITY);
        assert_eq!(doc.root.get("b"), Some(&Value::String("NaN".into())));
    }

    #[test]
    fn parse_errors_name_line_and_column() {
        let e = Doc::parse("in.json", "{\n  \"points\": [1, ]\n}".into()).unwrap_err();
        assert!(
            e.message
                .starts_with("in.json: invalid JSON at line 2 column"),
            "{e}"
        );
    }

    #[test]
    fn floats_round_trip() {
        for x in [
            0.1,
            1.0 / 3.0,
            1e-300,
            5e-324,
            f64::MAX,
            -0.0,
            0.123_456_789_012_345_67,
        ] {
            let s = fmt_f64(x);
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{s}");
        }
    }

    #[test]
    fn pretty_keeps_short_arrays_on_one_line() {
        let v = Out::Obj(vec![
            ("a", Out::nums(&[1.0, 2.0])),
            ("b", Out::Arr((0..40).map(|i| Out::Int(i * 1000)).collect())),
        ]);
        let t = v.to_text();
        assert!(t.contains("\"a\": [1.0, 2.0]"), "{t}");
        assert!(t.contains("\"b\": [\n"), "{t}");
        let back: serde_json::Value = serde_json::from_str(&t).unwrap();
        assert_eq!(back["b"][39], 39000);
    }

    #[test]
    fn latlon_round_trips() {
        let p = latlon_to_xyz(30.0, -120.0);
        let [la, lo] = xyz_to_latlon(&p);
        assert!((la - 30.0).abs() < 1e-12 && (lo + 120.0).abs() < 1e-12);
    }

    /// Arrays of floats and of float rows are kept flat, others as they
    /// are; each prints exactly as serde_json's own tree of the same text.
    #[test]
    fn flat_arrays_print_as_serde_json_values() {
        let text = r#"{"a": [[1.0, 2.5], [3e0, -4.0]], "b": [0.5, 1e3], "c": [1, 2.0],
            "d": [[1.0], [2.0, 3.0]], "e": [], "f": [[1.0, 2.0], [3, 4.0]], "g": [[[0.5]]]}"#;
        let doc = Doc::parse("x", text.to_string()).unwrap();
        let theirs: serde_json::Value = serde_json::from_str(text).unwrap();
        let get = |k: &str| doc.root.get(k).unwrap();
        assert!(matches!(get("a"), Value::FloatRows { width: 2, data } if data.len() == 4));
        assert!(matches!(get("b"), Value::Floats(xs) if xs == &[0.5, 1000.0]));
        for k in ["c", "d", "e", "f", "g"] {
            assert!(matches!(get(k), Value::Array(_)), "{k}");
        }
        for k in ["a", "b", "c", "d", "e", "f", "g"] {
            assert_eq!(get(k).to_string(), theirs[k].to_string(), "{k}");
        }
        assert_eq!(doc.root.to_string(), theirs.to_string());
    }

    /// A flat array is read, and refused, with the messages of the same
    /// array written with integers (kept as values).
    #[test]
    fn flat_arrays_read_and_fail_as_values_do() {
        let read = |text: &str| {
            let doc = Doc::parse("x", text.to_string()).unwrap();
            let v = doc.root.get("p").unwrap();
            (
                doc.points(v, "set", "point", false).map_err(|e| e.message),
                doc.numbers(v, "w").map_err(|e| e.message),
                // As the readers of "batch" and "curves" walk their items.
                doc.objects(v, "\"p\"", "curve")
                    .and_then(|xs| {
                        xs.iter()
                            .enumerate()
                            .try_for_each(|(i, x)| doc.object(x, &format!("curve {i}")).map(|_| ()))
                    })
                    .map_err(|e| e.message),
                doc.points(v, "", "point", true).map_err(|e| e.message),
            )
        };
        for (flat, values) in [
            (
                r#"{"p": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]}"#,
                r#"{"p": [[1, 0, 0], [0, 1, 0]]}"#,
            ),
            (
                r#"{"p": [[91.0, 0.0], [0.0, 1.0]]}"#,
                r#"{"p": [[91, 0], [0, 1]]}"#,
            ),
            (r#"{"p": [1.0, 2.0]}"#, r#"{"p": [1, 2]}"#),
            (r#"{"p": [[1.0], [2.0, 1.0]]}"#, r#"{"p": [[1], [2, 1]]}"#),
        ] {
            assert_eq!(read(flat), read(values), "{flat}");
        }
    }

    proptest::proptest! {
        /// Any JSON value prints as serde_json's tree of the same text.
        #[test]
        fn values_print_as_serde_json_values(v in json_value()) {
            let text = v.to_string();
            let doc = Doc::parse("x", text.clone()).unwrap();
            proptest::prop_assert_eq!(doc.root.to_string(), text);
        }
    }

    fn json_value() -> impl proptest::strategy::Strategy<Value = serde_json::Value> {
        use proptest::prelude::*;
        let leaf = prop_oneof![
            Just(serde_json::Value::Null),
            any::<bool>().prop_map(serde_json::Value::Bool),
            any::<i64>().prop_map(|n| serde_json::json!(n)),
            (-1e6f64..1e6).prop_map(|x| serde_json::json!(x)),
            "[a-z]{0,3}".prop_map(serde_json::Value::String),
        ];
        leaf.prop_recursive(4, 64, 6, |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..6).prop_map(serde_json::Value::Array),
                prop::collection::vec((-1e6f64..1e6).prop_map(|x| serde_json::json!(x)), 1..4)
                    .prop_map(serde_json::Value::Array),
                prop::collection::btree_map("[a-c]{1,2}", inner, 0..4)
                    .prop_map(|m| serde_json::Value::Object(m.into_iter().collect())),
            ]
        })
    }
}
