//! A small reader for the TOML data files of `assets/tasks/` and
//! `assets/catalogue/`. It walks a parsed table by hand instead of deriving
//! serde, so that every error can name the file and the full field path
//! (`variant[1].goal[0].d_min`) and unknown keys are rejected rather than
//! silently ignored.

use crate::error::{Error, Result};

/// A TOML table together with where it came from.
pub(crate) struct Table<'a> {
    pub file: &'a str,
    pub path: String,
    pub table: &'a toml::Table,
}

/// Parses `text` (from `file`) into its top-level table.
pub(crate) fn parse(text: &str, file: &str) -> Result<toml::Table> {
    text.parse::<toml::Table>().map_err(|e| Error::data(file, "(syntax)", e.message().to_string() + &line_of(text, e.span())))
}

fn line_of(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    match span {
        Some(r) => format!(" (line {})", text[..r.start.min(text.len())].matches('\n').count() + 1),
        None => String::new(),
    }
}

impl<'a> Table<'a> {
    /// The root table of a file.
    pub fn root(file: &'a str, table: &'a toml::Table) -> Self {
        Self { file, path: String::new(), table }
    }

    /// The dotted path of `key` in this table.
    pub fn field(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.path)
        }
    }

    /// An error about `key` of this table.
    pub fn err(&self, key: &str, message: impl Into<String>) -> Error {
        Error::data(self.file, self.field(key), message)
    }

    fn get(&self, key: &str) -> Result<&'a toml::Value> {
        self.table.get(key).ok_or_else(|| self.err(key, "missing"))
    }

    /// Rejects keys outside `known` (a typo must not silently fall back to a default).
    pub fn only(&self, known: &[&str]) -> Result<()> {
        for k in self.table.keys() {
            if !known.contains(&k.as_str()) {
                return Err(self.err(k, format!("unknown field (expected one of: {})", known.join(", "))));
            }
        }
        Ok(())
    }

    pub fn has(&self, key: &str) -> bool {
        self.table.contains_key(key)
    }

    pub fn str(&self, key: &str) -> Result<&'a str> {
        self.get(key)?.as_str().ok_or_else(|| self.err(key, "expected a string"))
    }

    /// A finite number (integers are accepted).
    pub fn f64(&self, key: &str) -> Result<f64> {
        let v = match self.get(key)? {
            toml::Value::Float(f) => *f,
            toml::Value::Integer(i) => *i as f64,
            _ => return Err(self.err(key, "expected a number")),
        };
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(key, "expected a finite number"))
        }
    }

    pub fn opt_f64(&self, key: &str) -> Result<Option<f64>> {
        if self.has(key) {
            self.f64(key).map(Some)
        } else {
            Ok(None)
        }
    }

    /// A non-negative integer that fits `u32`.
    pub fn u32(&self, key: &str) -> Result<u32> {
        match self.get(key)? {
            toml::Value::Integer(i) => u32::try_from(*i).map_err(|_| self.err(key, "expected a non-negative integer")),
            _ => Err(self.err(key, "expected an integer")),
        }
    }

    pub fn opt_u32(&self, key: &str) -> Result<Option<u32>> {
        if self.has(key) {
            self.u32(key).map(Some)
        } else {
            Ok(None)
        }
    }

    fn array(&self, key: &str) -> Result<&'a Vec<toml::Value>> {
        self.get(key)?.as_array().ok_or_else(|| self.err(key, "expected an array"))
    }

    pub fn str_list(&self, key: &str) -> Result<Vec<&'a str>> {
        self.array(key)?
            .iter()
            .enumerate()
            .map(|(i, v)| v.as_str().ok_or_else(|| Error::data(self.file, format!("{}[{i}]", self.field(key)), "expected a string")))
            .collect()
    }

    pub fn f64_list(&self, key: &str) -> Result<Vec<f64>> {
        self.array(key)?
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let x = match v {
                    toml::Value::Float(f) => *f,
                    toml::Value::Integer(n) => *n as f64,
                    _ => return Err(Error::data(self.file, format!("{}[{i}]", self.field(key)), "expected a number")),
                };
                if x.is_finite() {
                    Ok(x)
                } else {
                    Err(Error::data(self.file, format!("{}[{i}]", self.field(key)), "expected a finite number"))
                }
            })
            .collect()
    }

    /// A sub-table.
    pub fn table(&self, key: &str) -> Result<Table<'a>> {
        let t = self.get(key)?.as_table().ok_or_else(|| self.err(key, "expected a table"))?;
        Ok(Table { file: self.file, path: self.field(key), table: t })
    }

    /// An array of tables (`[[key]]`); missing means empty.
    pub fn tables(&self, key: &str) -> Result<Vec<Table<'a>>> {
        if !self.has(key) {
            return Ok(Vec::new());
        }
        self.array(key)?
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let path = format!("{}[{i}]", self.field(key));
                v.as_table()
                    .map(|t| Table { file: self.file, path: path.clone(), table: t })
                    .ok_or_else(|| Error::data(self.file, path, "expected a table"))
            })
            .collect()
    }
}
