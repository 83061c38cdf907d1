//! Recipe errors that name the file, the line, the key and what was expected.

use std::path::{Path, PathBuf};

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
            match i.line {
                Some(line) => writeln!(
                    f,
                    "  {}:{line}: `{}`: {}",
                    self.file.display(),
                    i.key,
                    i.message
                )?,
                None => writeln!(f, "  {}: `{}`: {}", self.file.display(), i.key, i.message)?,
            }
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

    /// The 1-based line of a byte offset (None for the empty span of a default value).
    pub(crate) fn line_of(&self, span: &std::ops::Range<usize>) -> Option<usize> {
        (span.end > 0).then(|| {
            self.source[..span.start.min(self.source.len())]
                .matches('\n')
                .count()
                + 1
        })
    }

    pub(crate) fn at(
        &mut self,
        span: &std::ops::Range<usize>,
        key: impl Into<String>,
        message: impl Into<String>,
    ) {
        let line = self.line_of(span);
        self.list.push(Issue {
            line,
            key: key.into(),
            message: message.into(),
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

    /// A TOML syntax or type error: toml's own message, with the line and the key read off
    /// the offending line.
    pub(crate) fn from_toml(file: &Path, source: &str, err: &toml::de::Error) -> RecipeError {
        let issues = Issues::new(file, source);
        let (line, key) = match err.span() {
            Some(span) => {
                let line = issues.line_of(&span);
                let text = source[..span.start.min(source.len())]
                    .rsplit('\n')
                    .next()
                    .unwrap_or("");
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
                (line, key)
            }
            None => (None, String::new()),
        };
        RecipeError {
            file: file.to_path_buf(),
            issues: vec![Issue {
                line,
                key,
                message: err.message().to_string(),
            }],
        }
    }
}
