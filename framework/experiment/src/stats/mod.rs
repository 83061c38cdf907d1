//! Statistics for comparing methods across seeds (method §7).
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
//! from zero within-group variance or beyond the f64 range, excluded empty groups — what
//! happened).
//!
//! ANOVA and Tukey's HSD do not depend on the offset or scale of the data: their sums of
//! squares are formed from values centred on one of them and rescaled by powers of two, so
//! `F`, `q` and the p-values for `x` and `a·x + b` agree to rounding wherever `a·x + b`
//! represents `x` (values near 1e±200 neither overflow nor underflow; an offset like 1e12 costs
//! no digits).

pub mod anova;
mod centred;
pub mod distributions;
pub mod spearman;
pub mod tukey;

#[cfg(test)]
mod invariance_tests;
