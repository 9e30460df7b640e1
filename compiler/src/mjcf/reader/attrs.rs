//! Typed access to one element's attributes, with errors that name the
//! file, line, element and attribute.

use roxmltree::Node;

use crate::error::{Error, Result};

/// Where an element comes from: its file (an `<include>` has its own) and node.
#[derive(Clone, Copy)]
pub(super) struct El<'a> {
    pub file: &'a str,
    pub text: &'a str,
    pub node: Node<'a, 'a>,
}

/// A tri-state `limited`-style attribute (MuJoCo's `auto` resolved later).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Tri {
    False,
    True,
    Auto,
}

impl<'a> El<'a> {
    pub fn tag(&self) -> &'a str {
        self.node.tag_name().name()
    }

    /// 1-based line of the element's start.
    pub fn line(&self) -> u32 {
        let pos = self.node.range().start.min(self.text.len());
        // Lines are counted directly so that no Document handle is needed.
        let line = self.text.as_bytes()[..pos].iter().filter(|&&b| b == b'\n').count() + 1;
        u32::try_from(line).unwrap_or(u32::MAX)
    }

    pub fn err(&self, attribute: Option<&str>, message: impl Into<String>) -> Error {
        Error::Mjcf {
            file: self.file.to_string(),
            line: self.line(),
            element: self.tag().to_string(),
            attribute: attribute.map(str::to_string),
            message: message.into(),
        }
    }

    pub fn get(&self, name: &str) -> Option<&'a str> {
        self.node.attributes().find(|a| a.name() == name).map(|a| a.value())
    }

    pub fn has(&self, name: &str) -> bool {
        self.get(name).is_some()
    }

    /// Every attribute must be in `known` (read) or `dropped` (accepted and
    /// ignored because it cannot change physics).
    pub fn check(&self, known: &[&str], dropped: &[&str]) -> Result<()> {
        for a in self.node.attributes() {
            let n = a.name();
            if a.namespace().is_some() || !(known.contains(&n) || dropped.contains(&n)) {
                return Err(self.err(Some(n), "unknown or unsupported attribute"));
            }
        }
        Ok(())
    }

    /// Rejects `name` when present (an attribute MuJoCo knows but the IR cannot hold).
    pub fn reject(&self, name: &str, why: &str) -> Result<()> {
        if self.has(name) {
            return Err(self.err(Some(name), why.to_string()));
        }
        Ok(())
    }

    pub fn string(&self, name: &str) -> Option<String> {
        self.get(name).map(str::to_string)
    }

    /// At most `max` numbers: parsing stops at the first one too many, so
    /// an attribute holding millions of numbers costs nothing to refuse.
    fn numbers(&self, name: &str, value: &str, max: usize, what: &str) -> Result<Vec<f64>> {
        let mut out = Vec::new();
        for t in value.split_ascii_whitespace() {
            if out.len() == max {
                return Err(self.err(Some(name), format!("expected {what}, got '{}'", shown(value))));
            }
            match t.parse::<f64>() {
                Ok(v) if v.is_finite() => out.push(v),
                Ok(_) => return Err(self.err(Some(name), format!("'{}' is not a finite number", shown(t)))),
                Err(_) => return Err(self.err(Some(name), format!("bad number '{}'", shown(t)))),
            }
        }
        Ok(out)
    }

    pub fn f64(&self, name: &str) -> Result<Option<f64>> {
        let Some(v) = self.get(name) else { return Ok(None) };
        let n = self.numbers(name, v, 1, "one number")?;
        match n.as_slice() {
            [x] => Ok(Some(*x)),
            _ => Err(self.err(Some(name), format!("expected one number, got '{}'", shown(v)))),
        }
    }

    /// Exactly `N` numbers.
    pub fn vec<const N: usize>(&self, name: &str) -> Result<Option<[f64; N]>> {
        let Some(v) = self.get(name) else { return Ok(None) };
        let what = format!("{N} numbers");
        let n = self.numbers(name, v, N, &what)?;
        let arr: [f64; N] = n.try_into().map_err(|_| self.err(Some(name), format!("expected {what}, got '{}'", shown(v))))?;
        Ok(Some(arr))
    }

    /// One to `dst.len()` numbers overwriting the start of `dst` (MuJoCo keeps
    /// the remaining entries, e.g. `friction="0.7"`). Returns whether present.
    pub fn partial(&self, name: &str, dst: &mut [f64]) -> Result<bool> {
        let Some(v) = self.get(name) else { return Ok(false) };
        // MuJoCo accepts an empty value and keeps every entry.
        let n = self.numbers(name, v, dst.len(), &format!("at most {} numbers", dst.len()))?;
        dst[..n.len()].copy_from_slice(&n);
        Ok(true)
    }

    /// Exactly `n` numbers (`what` says where the size comes from), or
    /// none: MuJoCo takes an empty value as absent.
    pub fn exact_or_empty(&self, name: &str, n: usize, what: &str) -> Result<Option<Vec<f64>>> {
        let Some(v) = self.get(name) else { return Ok(None) };
        let expected = || format!("expected {n} numbers ({what})");
        let got = self.numbers(name, v, n, &expected())?;
        match got.len() {
            0 => Ok(None),
            k if k == n => Ok(Some(got)),
            k => Err(self.err(Some(name), format!("{}, got {k}", expected()))),
        }
    }

    pub fn int(&self, name: &str) -> Result<Option<i64>> {
        let Some(v) = self.get(name) else { return Ok(None) };
        v.trim().parse::<i64>().map(Some).map_err(|_| self.err(Some(name), format!("bad integer '{}'", shown(v))))
    }

    /// An integer in `lo..=hi`, converted to `T`.
    pub fn int_in<T: TryFrom<i64>>(&self, name: &str, lo: i64, hi: i64) -> Result<Option<T>> {
        let Some(v) = self.int(name)? else { return Ok(None) };
        if v < lo || v > hi {
            return Err(self.err(Some(name), format!("{v} is out of range {lo}..={hi}")));
        }
        T::try_from(v).map(Some).map_err(|_| self.err(Some(name), format!("{v} is out of range")))
    }

    pub fn keyword<T: Copy>(&self, name: &str, table: &[(&str, T)]) -> Result<Option<T>> {
        let Some(v) = self.get(name) else { return Ok(None) };
        match table.iter().find(|(k, _)| *k == v) {
            Some((_, t)) => Ok(Some(*t)),
            None => {
                let names: Vec<&str> = table.iter().map(|(k, _)| *k).collect();
                Err(self.err(Some(name), format!("unknown or unsupported value '{}' (expected one of: {})", shown(v), names.join(", "))))
            }
        }
    }

    pub fn bool(&self, name: &str) -> Result<Option<bool>> {
        self.keyword(name, &[("true", true), ("false", false)])
    }

    pub fn tri(&self, name: &str) -> Result<Option<Tri>> {
        self.keyword(name, &[("false", Tri::False), ("true", Tri::True), ("auto", Tri::Auto)])
    }
}

/// An attribute value as quoted in a message: whole when short, else its
/// start (a value can be megabytes long).
pub(super) fn shown(v: &str) -> std::borrow::Cow<'_, str> {
    const MAX: usize = 64;
    if v.len() <= MAX {
        return v.into();
    }
    let mut end = MAX;
    while !v.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}... ({} bytes)", &v[..end], v.len()).into()
}
