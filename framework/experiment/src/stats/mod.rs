//! Statistics for comparing methods across seeds (method §7).
//!
//! - [`anova`]: one-way ANOVA across groups (F statistic, degrees of freedom, p-value).
//! - [`tukey`]: Tukey's HSD (Tukey–Kramer for unequal group sizes) for every pair of groups.
//! - [`spearman`]: Spearman rank correlation with average ranks for ties.
//! - [`distributions`]: the F and studentized range distributions behind the p-values.
//!
//! Paired statistics, power and headroom (method §9):
//!
//! - [`paired_t`]: the paired t-test; [`wilcoxon`]: the Wilcoxon signed-rank test;
//!   [`holm`]: Holm–Bonferroni over one cell's comparisons; [`bootstrap`]: the seeded
//!   percentile bootstrap interval of the mean paired difference.
//! - [`student`]: Student's t and the noncentral t distribution; [`power`]: the power,
//!   minimum detectable difference and seeds needed of the paired t-test.
//! - [`compare`]: one comparison of two methods over the seeds both finished;
//!   [`verdict`]: the cell's headroom and the verdict on each comparison.
//!
//! Reference values come from an independent implementation (scipy.stats `f_oneway`,
//! `tukey_hsd`, `spearmanr`, `studentized_range`; `tests/fixtures/make_stats_fixture.py`) and
//! are checked in `tests/stats_fixture.rs`; those of method §9 (scipy.stats `ttest_rel`,
//! `wilcoxon`, `bootstrap`, statsmodels `multipletests`, `TTestPower`;
//! `tests/fixtures/make_paired_fixture.py`) in `tests/paired_fixture.rs`.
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
pub mod bootstrap;
mod centred;
pub mod compare;
pub mod distributions;
pub mod holm;
pub mod paired_t;
pub mod power;
pub mod spearman;
pub mod student;
pub mod tukey;
pub mod verdict;
pub mod wilcoxon;

#[cfg(test)]
mod invariance_tests;
