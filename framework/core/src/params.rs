//! Plugin parameters: a recipe's `params` tables deserialised into a plugin's typed parameters,
//! and [`ParamError`], the typed error every factory returns so that validation can point at
//! the recipe key the problem is about (no guessing from the message's words).

use serde::de::DeserializeOwned;

/// Which key of a recipe entry a parameter problem is about, relative to the entry (the
/// recipe adds the entry's own position, e.g. `noise[1].`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ParamKey {
    /// The entry's `params` table (the default).
    Params,
    /// One key inside `params` (`params.<name>`).
    Param(String),
    /// Another key of the entry (`path`, `sandbox`, `estimator_params`, …).
    Entry(&'static str),
}

impl ParamKey {
    /// The key relative to the entry when its parameters are the table called `table`
    /// (`params`, or `estimator_params` for an estimator's).
    pub fn in_table(&self, table: &str) -> String {
        match self {
            Self::Params => table.to_string(),
            Self::Param(name) => format!("{table}.{name}"),
            Self::Entry(key) => key.to_string(),
        }
    }
}

impl std::fmt::Display for ParamKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.in_table("params"))
    }
}

/// A rejected parameter: the key it is about and what was expected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamError {
    /// The key at fault.
    pub key: ParamKey,
    /// What is wrong and what was expected.
    pub message: String,
}

impl ParamError {
    /// A problem with the entry's `params` as a whole.
    pub fn params(message: impl Into<String>) -> Self {
        Self {
            key: ParamKey::Params,
            message: message.into(),
        }
    }

    /// A problem with `params.<name>`.
    pub fn param(name: &str, message: impl Into<String>) -> Self {
        Self {
            key: ParamKey::Param(name.to_string()),
            message: message.into(),
        }
    }

    /// A problem with another key of the entry (`path`, `sandbox`, …).
    pub fn entry(key: &'static str, message: impl Into<String>) -> Self {
        Self {
            key: ParamKey::Entry(key),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ParamError {}

/// A bare message is about the `params` table.
impl From<String> for ParamError {
    fn from(message: String) -> Self {
        Self::params(message)
    }
}

impl From<&str> for ParamError {
    fn from(message: &str) -> Self {
        Self::params(message)
    }
}

/// Deserialize plugin parameters from a TOML table, with serde's message on failure
/// (unknown keys and wrong types name the key).
pub fn params_from_table<T: DeserializeOwned>(table: &toml::Table) -> Result<T, ParamError> {
    toml::Value::Table(table.clone())
        .try_into::<T>()
        .map_err(|e| ParamError::params(e.message()))
}

/// Reject any parameter: `what` takes none.
pub fn no_params(what: &str, table: &toml::Table) -> Result<(), ParamError> {
    match table.keys().next() {
        None => Ok(()),
        Some(k) => Err(ParamError::param(
            k,
            format!("{what} takes no parameters, got `{k}`"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_their_key() {
        let mut t = toml::Table::new();
        t.insert("width".into(), toml::Value::Integer(1));
        let e = no_params("x", &t).unwrap_err();
        assert_eq!(e.key.to_string(), "params.width");
        assert_eq!(ParamError::from("bad").key, ParamKey::Params);
        assert_eq!(ParamError::entry("path", "m").key.to_string(), "path");
    }
}
