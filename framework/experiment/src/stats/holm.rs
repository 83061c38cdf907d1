//! Holm–Bonferroni adjustment of the p-values of one family of comparisons (method §9), as
//! statsmodels' `multipletests(p, method="holm")`.

/// Holm-adjusted p-values, in the order of `p`: with the `m` values sorted ascending,
/// `p̃_(i) = max_{j ≤ i} min(1, (m − j + 1) · p_(j))` (method §9).
///
/// `None` entries (an undefined test) are left out of the family and stay `None`; `m` counts
/// the defined ones. Ties get the same adjusted value whatever their order.
pub fn holm(p: &[Option<f64>]) -> Vec<Option<f64>> {
    let mut order: Vec<usize> = (0..p.len()).filter(|&i| p[i].is_some()).collect();
    order.sort_by(|&a, &b| p[a].unwrap().total_cmp(&p[b].unwrap()));
    let m = order.len();
    let mut out = vec![None; p.len()];
    let mut running = 0.0f64;
    for (j, &i) in order.iter().enumerate() {
        let scaled = ((m - j) as f64 * p[i].unwrap()).min(1.0);
        running = running.max(scaled);
        out[i] = Some(running);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// By hand: p = (0.01, 0.04, 0.03, 0.005), m = 4. Sorted 0.005, 0.01, 0.03, 0.04 times
    /// 4, 3, 2, 1: 0.02, 0.03, 0.06, 0.04 → running maximum 0.02, 0.03, 0.06, 0.06.
    #[test]
    fn known_answer() {
        let got = holm(&[Some(0.01), Some(0.04), Some(0.03), Some(0.005)]);
        let want = [0.03, 0.06, 0.06, 0.02];
        for (g, w) in got.iter().zip(want) {
            assert!((g.unwrap() - w).abs() < 1e-15, "{got:?}");
        }
    }

    #[test]
    fn undefined_tests_are_left_out_and_values_capped_at_one() {
        // m = 2: 0.2·2 = 0.4, then max(0.4, 0.5·1) = 0.5.
        let got = holm(&[Some(0.5), None, Some(0.2)]);
        assert_eq!(got, vec![Some(0.5), None, Some(0.4)]);
        // 0.6·2 = 1.2 → 1, then max(1, 0.7) = 1.
        assert_eq!(holm(&[Some(0.7), Some(0.6)]), vec![Some(1.0), Some(1.0)]);
        assert_eq!(holm(&[]), Vec::<Option<f64>>::new());
        assert_eq!(holm(&[None]), vec![None]);
    }
}
