//! The JSON contract: reading inputs (with messages that name the item and
//! the reason) and writing outputs (numbers with enough digits to round-trip
//! `f64` exactly).
//!
//! Inputs are parsed by serde_json into a [`Value`] and then walked by hand,
//! so that a message can say `curve 3, point 7: expected a number, found a
//! string` rather than a serde path. Python's `json` writes `NaN`,
//! `Infinity` and `-Infinity` for non-finite floats; they are accepted as
//! numbers here so that the library can reject them with the index of the
//! point (`curve 3, point 7: not a finite number`).

use serde_json::Value;

use super::error::{CliError, CliResult};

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
    let bytes = text.as_bytes();
    let mut out: Option<Vec<u8>> = None;
    let mut in_string = false;
    let mut escaped = false;
    let mut i = 0;
    let mut last = 0;
    while i < bytes.len() {
        let b = bytes[i];
        if in_string {
            if escaped {
                escaped = false;
            } else if b == b'\\' {
                escaped = true;
            } else if b == b'"' {
                in_string = false;
            }
            i += 1;
            continue;
        }
        if b == b'"' {
            in_string = true;
            i += 1;
            continue;
        }
        let rest = &bytes[i..];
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
                && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric())
        });
        if let Some((tok, mark)) = hit {
            let o = out.get_or_insert_with(|| Vec::with_capacity(bytes.len()));
            o.extend_from_slice(&bytes[last..i]);
            o.extend_from_slice(mark.as_bytes());
            i += tok.len();
            last = i;
        } else {
            i += 1;
        }
    }
    match out {
        Some(mut o) => {
            o.extend_from_slice(&bytes[last..]);
            // Only ASCII was replaced by ASCII, so the text stays UTF-8.
            *text = String::from_utf8(o).expect("ASCII replacement keeps UTF-8");
            true
        }
        None => false,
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

    /// An error about this document at `at` (e.g. `curve 3`).
    pub fn err(&self, at: &str, message: impl AsRef<str>) -> CliError {
        if at.is_empty() {
            CliError::input(format!("{}: {}", self.name, message.as_ref()))
        } else {
            CliError::input(format!("{}: {at}: {}", self.name, message.as_ref()))
        }
    }

    /// The object at `v`, or an error naming `at`.
    pub fn object<'a>(
        &self,
        v: &'a Value,
        at: &str,
    ) -> CliResult<&'a serde_json::Map<String, Value>> {
        v.as_object()
            .ok_or_else(|| self.err(at, format!("expected an object, found {}", kind(v))))
    }

    /// Rejects fields of `obj` not in `known` (typos would otherwise be
    /// silently ignored); `ignored` fields are accepted and skipped.
    pub fn check_fields(
        &self,
        obj: &serde_json::Map<String, Value>,
        at: &str,
        known: &[&str],
        ignored: &[&str],
    ) -> CliResult {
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

    /// A non-negative integer.
    pub fn count(&self, v: &Value, at: &str) -> CliResult<usize> {
        v.as_u64()
            .and_then(|n| usize::try_from(n).ok())
            .ok_or_else(|| {
                self.err(
                    at,
                    format!("expected a non-negative integer, found {}", short(v)),
                )
            })
    }

    /// An array, or an error naming `at`.
    pub fn array<'a>(&self, v: &'a Value, at: &str) -> CliResult<&'a Vec<Value>> {
        v.as_array()
            .ok_or_else(|| self.err(at, format!("expected an array, found {}", kind(v))))
    }

    /// An array of numbers.
    pub fn numbers(&self, v: &Value, at: &str) -> CliResult<Vec<f64>> {
        self.array(v, at)?
            .iter()
            .enumerate()
            .map(|(i, x)| self.number(x, &join(at, &format!("entry {i}"))))
            .collect()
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
        let arr = self.array(v, at)?;
        let mut out = Vec::with_capacity(arr.len());
        for (i, p) in arr.iter().enumerate() {
            let here = join(at, &format!("{item} {i}"));
            let coords = match p {
                Value::Array(xs) => xs
                    .iter()
                    .map(|x| self.number(x, &here))
                    .collect::<CliResult<Vec<f64>>>()?,
                other => {
                    return Err(self.err(
                        &here,
                        format!("expected an array of coordinates, found {}", kind(other)),
                    ))
                }
            };
            if latlon {
                if coords.len() != 2 {
                    return Err(self.err(
                        &here,
                        format!(
                            "with --latlon a point is [latitude, longitude] in degrees, got {} numbers",
                            coords.len()
                        ),
                    ));
                }
                let p = checked_latlon(coords[0], coords[1]).map_err(|m| self.err(&here, m))?;
                out.push(p.to_vec());
            } else {
                out.push(coords);
            }
        }
        Ok(out)
    }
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
                return Err(serde::de::Error::custom(format!("duplicate key \"{k}\"")));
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
        Value::Array(_) => "an array",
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

    #[test]
    fn nonfinite_tokens_become_same_length_markers() {
        let text = r#"{"a": [NaN, -Infinity, Infinity], "b": "NaN"}"#;
        let mut marked = text.to_string();
        assert!(mark_nonfinite(&mut marked));
        assert_eq!(marked.len(), text.len());
        let doc = Doc::parse("x", text.to_string()).unwrap();
        let a = doc.numbers(&doc.root["a"], "").unwrap();
        assert!(a[0].is_nan() && a[1] == f64::NEG_INFINITY && a[2] == f64::INFINITY);
        assert_eq!(doc.root["b"], Value::String("NaN".into()));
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
        let back: Value = serde_json::from_str(&t).unwrap();
        assert_eq!(back["b"][39], 39000);
    }

    #[test]
    fn latlon_round_trips() {
        let p = latlon_to_xyz(30.0, -120.0);
        let [la, lo] = xyz_to_latlon(&p);
        assert!((la - 30.0).abs() < 1e-12 && (lo + 120.0).abs() < 1e-12);
    }
}
