//! Statistics for comparing methods across seeds (SPEC §7).
//!
//! - [`anova`]: one-way ANOVA across groups (F statistic, degrees of freedom, p-value).
//! - [`tukey`]: Tukey's HSD (Tukey–Kramer for unequal group sizes) for every pair of groups.
//! - [`spearman`]: Spearman rank correlation with average ranks for ties.
//! - [`distributions`]: the F and studentized range distributions behind the p-values.
//!
//! Reference values come from an independent implementation (scipy.stats `f_oneway`,
//! `tukey_hsd`, `spearmanr`, `studentized_range`; `tests/fixtures/make_stats_fixture.py`) and
//! are checked in `tests/stats_fixture.rs`.
//!
//! Degenerate input never panics and never yields NaN: a quantity that is undefined is `None`,
//! and a `note` says why (or, for a result that is defined but special — an infinite statistic
//! from zero within-group variance, excluded empty groups — what happened).

pub mod anova;
pub mod distributions;
pub mod spearman;
pub mod tukey;
