//! Where an estimate is computed: on the current mini-batch (method §3, the default), on a
//! running window of the last `K` mini-batches, or once per epoch on the whole training set.
//! The ECE family takes it as `estimator_params = { scope = "…", window = K }`; the loss
//! session ([`crate::loss::LossSession`]) keeps the window and the per-epoch estimate.

use crate::params::ParamError;

/// The most mini-batches a running window may hold.
pub const MAX_WINDOW: usize = 100_000;

/// The most bins a binned estimator may use.
pub const MAX_BINS: usize = 100_000;

/// Where `U` is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scope {
    /// On the current mini-batch alone (method §3; the default).
    #[default]
    Batch,
    /// On the current mini-batch and the `batches − 1` before it, pooled: each sample with
    /// the probabilities the model gave it when its batch was trained on.
    Window {
        /// `K`, the number of mini-batches pooled (≥ 1; 1 is [`Scope::Batch`]).
        batches: usize,
    },
    /// Once at the start of every epoch, on the whole training set (the model's current
    /// probabilities, dropout off, against the noisy labels); every step of the epoch uses it.
    Epoch,
}

impl Scope {
    /// The name recipes use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Batch => "batch",
            Self::Window { .. } => "window",
            Self::Epoch => "epoch",
        }
    }
}

/// The parameters the ECE family shares (`estimator_params`).
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EceParams {
    /// `batch` (default), `window` or `epoch`.
    #[serde(default)]
    pub scope: Option<String>,
    /// `K` for `scope = "window"` (default 16).
    #[serde(default)]
    pub window: Option<usize>,
    /// The number of bins (where the estimator has bins).
    #[serde(default)]
    pub bins: Option<usize>,
}

/// The window a `scope = "window"` has when `window` is not given.
pub const DEFAULT_WINDOW: usize = 16;

impl EceParams {
    /// Check the values: the scope, and `bins` against `default_bins` (`None`: the estimator
    /// has no bins, and `bins` is rejected).
    pub fn check(&self, default_bins: Option<usize>) -> Result<(Scope, usize), ParamError> {
        let scope = match self.scope.as_deref().unwrap_or("batch") {
            "batch" => Scope::Batch,
            "epoch" => Scope::Epoch,
            "window" => {
                let k = self.window.unwrap_or(DEFAULT_WINDOW);
                if !(1..=MAX_WINDOW).contains(&k) {
                    return Err(ParamError::param(
                        "window",
                        format!("`window` must be in 1..={MAX_WINDOW} mini-batches, got {k}"),
                    ));
                }
                Scope::Window { batches: k }
            }
            other => {
                return Err(ParamError::param(
                    "scope",
                    format!(
                        "unknown scope `{}`; expected `batch`, `window` or `epoch`",
                        crate::params::clip(other)
                    ),
                ))
            }
        };
        if self.window.is_some() && !matches!(scope, Scope::Window { .. }) {
            return Err(ParamError::param(
                "window",
                "`window` applies only to `scope = \"window\"`",
            ));
        }
        let bins = match (default_bins, self.bins) {
            (None, Some(_)) => {
                return Err(ParamError::param(
                    "bins",
                    "this estimator chooses its number of bins itself; `bins` does not apply",
                ))
            }
            (None, None) => 0,
            (Some(d), None) => d,
            (Some(_), Some(b)) if (1..=MAX_BINS).contains(&b) => b,
            (Some(_), Some(b)) => {
                return Err(ParamError::param(
                    "bins",
                    format!("`bins` must be in 1..={MAX_BINS}, got {b}"),
                ))
            }
        };
        Ok((scope, bins))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<EceParams, ParamError> {
        crate::params::params_from_table(&s.parse::<toml::Table>().unwrap())
    }

    #[test]
    fn scopes_parse_and_bad_values_name_their_key() {
        assert_eq!(
            parse("").unwrap().check(Some(15)).unwrap(),
            (Scope::Batch, 15)
        );
        assert_eq!(
            parse("scope = \"window\"")
                .unwrap()
                .check(Some(15))
                .unwrap(),
            (Scope::Window { batches: 16 }, 15)
        );
        assert_eq!(
            parse("scope = \"window\"\nwindow = 4\nbins = 10")
                .unwrap()
                .check(Some(15))
                .unwrap(),
            (Scope::Window { batches: 4 }, 10)
        );
        assert_eq!(
            parse("scope = \"epoch\"").unwrap().check(None).unwrap(),
            (Scope::Epoch, 0)
        );
        let key = |s: &str, bins| parse(s).unwrap().check(bins).unwrap_err().key.to_string();
        assert_eq!(key("scope = \"trial\"", Some(15)), "params.scope");
        assert_eq!(key("window = 4", Some(15)), "params.window");
        assert_eq!(
            key("scope = \"window\"\nwindow = 0", Some(15)),
            "params.window"
        );
        assert_eq!(key("bins = 0", Some(15)), "params.bins");
        assert_eq!(key("bins = 10", None), "params.bins");
        assert!(parse("scop = \"epoch\"").is_err());
    }
}
