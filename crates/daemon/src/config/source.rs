//! The source text: parse errors with line:column, and locating keys for semantic errors.

use super::error::ConfigError;
use super::prelude::*;

pub(super) struct Source<'a> {
    pub(super) path: &'a Path,
    pub(super) text: &'a str,
    pub(super) keys: std::cell::OnceCell<Vec<KeyEntry>>,
}

/// A key (or table header) written in the file: its full dotted path and byte offset.
pub(super) struct KeyEntry {
    pub(super) path: String,
    pub(super) offset: usize,
}

impl<'a> Source<'a> {
    pub(super) fn new(path: &'a Path, text: &'a str) -> Self {
        Source {
            path,
            text,
            keys: std::cell::OnceCell::new(),
        }
    }

    pub(super) fn keys(&self) -> &[KeyEntry] {
        self.keys.get_or_init(|| scan_keys(self.text))
    }

    pub(super) fn parse<T: DeserializeOwned>(&self) -> Result<T, ConfigError> {
        toml::from_str(self.text).map_err(|e| self.parse_error(&e))
    }

    pub(super) fn parse_error(&self, error: &toml::de::Error) -> ConfigError {
        let offset = error.span().map(|s| s.start).unwrap_or(0);
        let (line, column) = line_column(self.text, offset);
        // The root table's span is the whole text; its only required key is `instruments`.
        let at_root = error.message().starts_with("missing field `instruments`");
        let field = error.span().filter(|_| !at_root).and_then(|_| {
            self.keys()
                .iter()
                .rev()
                .find(|k| k.offset <= offset)
                .map(|k| k.path.clone())
        });
        ConfigError::Parse {
            path: self.path.to_path_buf(),
            line,
            column,
            field,
            message: error.message().trim().replace('\n', "; "),
        }
    }

    /// A semantic error about `field` (dotted path), with the line of the field or of its
    /// nearest written ancestor.
    pub(super) fn invalid(&self, field: &str, message: String) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.to_path_buf(),
            line: self.line_of(field),
            field: field.to_string(),
            message,
        }
    }

    pub(super) fn line_of(&self, field: &str) -> Option<usize> {
        let keys = self.keys();
        let mut candidate = field.to_string();
        loop {
            let stripped = strip_indices(&candidate);
            let found = keys
                .iter()
                .find(|k| k.path == candidate)
                .or_else(|| keys.iter().find(|k| strip_indices(&k.path) == stripped));
            if let Some(k) = found {
                return Some(line_column(self.text, k.offset).0);
            }
            match candidate.rfind('.') {
                Some(dot) => candidate.truncate(dot),
                None => return None,
            }
        }
    }

    pub(super) fn positive(&self, table: &str, key: &str, value: f64) -> Result<(), ConfigError> {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(
                &format!("{table}.{key}"),
                format!("[{table}] {key} must be a positive number, got {value}"),
            ))
        }
    }

    pub(super) fn non_negative(
        &self,
        table: &str,
        key: &str,
        value: f64,
    ) -> Result<(), ConfigError> {
        if value.is_finite() && value >= 0.0 {
            Ok(())
        } else {
            Err(self.invalid(
                &format!("{table}.{key}"),
                format!("[{table}] {key} must be a number >= 0, got {value}"),
            ))
        }
    }
}

pub(super) fn strip_indices(path: &str) -> String {
    let mut out = String::with_capacity(path.len());
    let mut depth = 0;
    for c in path.chars() {
        match c {
            '[' => depth += 1,
            ']' => depth -= 1,
            _ if depth == 0 => out.push(c),
            _ => {}
        }
    }
    out
}

/// 1-based line and column (in characters) of a byte offset.
pub(super) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map(|i| i + 1).unwrap_or(0);
    let column = text[line_start..offset].chars().count() + 1;
    (line, column)
}

pub(super) enum Nest {
    Array,
    Inline(String),
}

/// Every key and table header of a TOML text with its full dotted path (`[[a]]` tables get
/// an index: `server.tokens[1].role`) and the byte offset where it is written. A tolerant
/// scanner: it never fails, and text it does not understand is skipped.
pub(super) fn scan_keys(text: &str) -> Vec<KeyEntry> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut header = String::new();
    let mut array_tables: HashMap<String, usize> = HashMap::new();
    let mut nest: Vec<Nest> = Vec::new();
    let mut last_key = String::new();
    let mut expect_key = true;
    let mut i = 0;
    let join = |a: &str, b: &str| {
        if a.is_empty() {
            b.to_string()
        } else {
            format!("{a}.{b}")
        }
    };
    while i < bytes.len() {
        let c = bytes[i];
        match c {
            b'\n' => {
                if nest.is_empty() {
                    expect_key = true;
                }
                i += 1;
            }
            b' ' | b'\t' | b'\r' => i += 1,
            b'#' => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'[' if nest.is_empty() && expect_key => {
                let start = i;
                let double = bytes.get(i + 1) == Some(&b'[');
                let mut j = i + if double { 2 } else { 1 };
                let (name, end) = read_key(text, &mut j, b']');
                i = end;
                while i < bytes.len() && bytes[i] == b']' {
                    i += 1;
                }
                header = if double {
                    let n = array_tables.entry(name.clone()).or_insert(0);
                    let path = format!("{name}[{n}]");
                    *n += 1;
                    path
                } else {
                    name
                };
                out.push(KeyEntry {
                    path: header.clone(),
                    offset: start,
                });
                expect_key = false;
            }
            _ if expect_key && c != b'}' && c != b',' => {
                let start = i;
                let mut j = i;
                let (name, end) = read_key(text, &mut j, b'=');
                i = (end + 1).min(bytes.len());
                let prefix = match nest.last() {
                    Some(Nest::Inline(p)) => p.clone(),
                    _ => header.clone(),
                };
                last_key = join(&prefix, &name);
                out.push(KeyEntry {
                    path: last_key.clone(),
                    offset: start,
                });
                expect_key = false;
            }
            b'"' | b'\'' => i = skip_string(bytes, i),
            b'[' => {
                nest.push(Nest::Array);
                i += 1;
            }
            b']' => {
                nest.pop();
                i += 1;
            }
            b'{' => {
                nest.push(Nest::Inline(last_key.clone()));
                expect_key = true;
                i += 1;
            }
            b'}' => {
                nest.pop();
                expect_key = false;
                i += 1;
            }
            b',' => {
                expect_key = matches!(nest.last(), Some(Nest::Inline(_)));
                i += 1;
            }
            _ => i += 1,
        }
    }
    out
}

/// Reads a (dotted, possibly quoted) key from `*j` up to `stop` (`=` or `]`); returns the
/// dotted key without quotes and the offset of `stop` (or of the end of the line).
pub(super) fn read_key(text: &str, j: &mut usize, stop: u8) -> (String, usize) {
    let bytes = text.as_bytes();
    let mut parts: Vec<String> = Vec::new();
    let mut current = String::new();
    while *j < bytes.len() {
        let c = bytes[*j];
        if c == stop || c == b'\n' {
            break;
        }
        match c {
            b'"' | b'\'' => {
                let end = skip_string(bytes, *j);
                let inner = &text[*j + 1..end.saturating_sub(1).max(*j + 1)];
                current.push_str(inner);
                *j = end;
            }
            b'.' => {
                parts.push(std::mem::take(&mut current));
                *j += 1;
            }
            b' ' | b'\t' => *j += 1,
            _ => {
                let ch_len = text[*j..].chars().next().map(char::len_utf8).unwrap_or(1);
                current.push_str(&text[*j..*j + ch_len]);
                *j += ch_len;
            }
        }
    }
    parts.push(current);
    (parts.join("."), *j)
}

/// The offset just past the string starting at `i` (basic, literal, or multi-line).
pub(super) fn skip_string(bytes: &[u8], i: usize) -> usize {
    let quote = bytes[i];
    let triple = bytes.len() >= i + 3 && bytes[i + 1] == quote && bytes[i + 2] == quote;
    let mut j = if triple { i + 3 } else { i + 1 };
    while j < bytes.len() {
        let c = bytes[j];
        if quote == b'"' && c == b'\\' {
            j += 2;
            continue;
        }
        if !triple && c == b'\n' {
            return j;
        }
        if c == quote {
            if !triple {
                return j + 1;
            }
            if bytes.len() >= j + 3 && bytes[j + 1] == quote && bytes[j + 2] == quote {
                return j + 3;
            }
        }
        j += 1;
    }
    bytes.len()
}
