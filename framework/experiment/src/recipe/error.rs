//! Recipe errors that name the file, the line, the key and what was expected.

use std::path::{Path, PathBuf};
use usn_core::params::{clip, clip_quoted};

/// The longest key, in characters, a problem names (keys are built from the recipe's own
/// names, clipped; this bounds what a plugin returns too).
pub const MAX_KEY_CHARS: usize = 200;

/// One problem in a recipe.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Issue {
    /// 1-based line (None when the key is missing altogether).
    pub line: Option<usize>,
    /// The key at fault, as a path (`methods[2].alpha`).
    pub key: String,
    /// What is wrong and what was expected.
    pub message: String,
}

/// Every problem found in a recipe; nothing runs while there is one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecipeError {
    /// The recipe file.
    pub file: PathBuf,
    /// The problems, in file order.
    pub issues: Vec<Issue>,
}

impl std::fmt::Display for RecipeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.issues.len();
        writeln!(
            f,
            "{}: {n} problem{} in the recipe:",
            self.file.display(),
            if n == 1 { "" } else { "s" }
        )?;
        for i in &self.issues {
            write!(f, "  {}", self.file.display())?;
            if let Some(line) = i.line {
                write!(f, ":{line}")?;
            }
            if !i.key.is_empty() {
                write!(f, ": `{}`", i.key)?;
            }
            writeln!(f, ": {}", i.message)?;
        }
        Ok(())
    }
}

impl std::error::Error for RecipeError {}

/// Collects issues while validating one file.
pub(crate) struct Issues<'a> {
    file: &'a Path,
    source: &'a str,
    pub(crate) list: Vec<Issue>,
}

impl<'a> Issues<'a> {
    pub(crate) fn new(file: &'a Path, source: &'a str) -> Self {
        Self {
            file,
            source,
            list: Vec::new(),
        }
    }

    /// The recipe file.
    pub(crate) fn file(&self) -> &'a Path {
        self.file
    }

    /// The 1-based line of a byte offset (None for the empty span of a default value).
    pub(crate) fn line_of(&self, span: &std::ops::Range<usize>) -> Option<usize> {
        (span.end > 0).then(|| {
            self.source.as_bytes()[..span.start.min(self.source.len())]
                .iter()
                .filter(|&&b| b == b'\n')
                .count()
                + 1
        })
    }

    /// Record a problem at `span` (`0..0`: no line). Whatever the key and the message quote
    /// of the user's text is clipped here, whoever wrote them (a plugin too): every quoted
    /// part to [`usn_core::params::MAX_QUOTED_CHARS`] characters, the message to
    /// [`usn_core::params::MAX_MESSAGE_CHARS`], the key to [`MAX_KEY_CHARS`], control
    /// characters (line breaks) escaped, so that each problem is one short line.
    pub(crate) fn at(
        &mut self,
        span: &std::ops::Range<usize>,
        key: impl Into<String>,
        message: impl Into<String>,
    ) {
        let line = self.line_of(span);
        let key = key.into();
        let key = if key.chars().count() > MAX_KEY_CHARS || key.chars().any(char::is_control) {
            let mut short: String = key
                .chars()
                .take(MAX_KEY_CHARS)
                .flat_map(|c| {
                    let escaped: Vec<char> = if c.is_control() {
                        c.escape_default().collect()
                    } else {
                        vec![c]
                    };
                    escaped
                })
                .collect();
            if key.chars().count() > MAX_KEY_CHARS {
                short.push('…');
            }
            short
        } else {
            key
        };
        self.list.push(Issue {
            line,
            key,
            message: clip_quoted(&message.into()),
        });
    }

    pub(crate) fn into_result<T>(mut self, value: impl FnOnce() -> T) -> Result<T, RecipeError> {
        if self.list.is_empty() {
            Ok(value())
        } else {
            self.list.sort_by_key(|i| i.line.unwrap_or(usize::MAX));
            Err(RecipeError {
                file: self.file.to_path_buf(),
                issues: self.list,
            })
        }
    }

    /// A TOML syntax error: the parser's message, with the line and the key read off the
    /// offending line.
    pub(crate) fn from_syntax(
        file: &Path,
        source: &str,
        err: &toml_edit::TomlError,
    ) -> RecipeError {
        let mut issues = Issues::new(file, source);
        let (span, key) = match err.span() {
            Some(span) => {
                let line = issues.line_of(&span);
                let start = floor_char_boundary(source, span.start);
                let text = source[..start].rsplit('\n').next().unwrap_or("");
                let key = text
                    .split('=')
                    .next()
                    .unwrap_or("")
                    .trim()
                    .trim_start_matches('[')
                    .trim_end_matches(']')
                    .to_string();
                let whole_line = line.and_then(|l| source.lines().nth(l - 1)).unwrap_or("");
                let key = if key.is_empty() {
                    whole_line
                        .split('=')
                        .next()
                        .unwrap_or("")
                        .trim()
                        .to_string()
                } else {
                    key
                };
                (span, clip(&key))
            }
            None => (0..0, String::new()),
        };
        let message = err.message().trim_end().replace('\n', "; ");
        issues.at(&span, key, message);
        issues.into_result(|| ()).unwrap_err()
    }

    /// A problem with the recipe as a whole (its size, its encoding), not with a key.
    pub(crate) fn whole(file: &Path, message: impl Into<String>) -> RecipeError {
        RecipeError {
            file: file.to_path_buf(),
            issues: vec![Issue {
                line: None,
                key: String::new(),
                message: message.into(),
            }],
        }
    }
}

/// The largest char boundary of `s` at or below `i`.
fn floor_char_boundary(s: &str, i: usize) -> usize {
    let mut i = i.min(s.len());
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// ` (did you mean `x`?)` when one of `candidates` is within a small edit distance of `name`
/// (at most a third of its length, at least 1: a typo, a swapped pair, a missing letter),
/// the closest first; empty otherwise.
pub(crate) fn did_you_mean<'a>(
    name: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> String {
    let limit = (name.chars().count() / 3).max(1);
    candidates
        .into_iter()
        .filter(|c| *c != name)
        .map(|c| (strsim::damerau_levenshtein(name, c), c))
        .filter(|(d, _)| *d <= limit)
        .min()
        .map_or(String::new(), |(_, c)| format!(" (did you mean `{c}`?)"))
}

#[cfg(test)]
mod suggestion_tests {
    use super::did_you_mean;

    #[test]
    fn close_names_are_suggested_and_far_ones_are_not() {
        let keys = ["rates", "kind", "params", "name"];
        assert_eq!(did_you_mean("rtaes", keys), " (did you mean `rates`?)");
        assert_eq!(did_you_mean("rate", keys), " (did you mean `rates`?)");
        assert_eq!(did_you_mean("paramz", keys), " (did you mean `params`?)");
        assert_eq!(did_you_mean("colour", keys), "");
        assert_eq!(did_you_mean("x", ["bc", "bcq"]), "");
        assert_eq!(
            did_you_mean("bcc", ["bc", "bcq", "cil"]),
            " (did you mean `bc`?)"
        );
    }
}
