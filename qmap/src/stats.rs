//! Order statistics of samples: the one quantile helper of the workspace (benches,
//! reports and tests read medians and percentiles through it).
//!
//! A quantile `q ∈ [0, 1]` of `n` sorted values `v[0] ≤ … ≤ v[n−1]` is read at the
//! fractional rank `h = q·(n − 1)` under an explicit [`QuantileRule`], because callers
//! report under different conventions and each keeps its own numbers exactly:
//! linear interpolation between the neighbouring order statistics, their midpoint, the
//! nearest one, or the upper median `v[⌊q·n⌋]`. Values are ordered by `f64::total_cmp`.
//!
//! (`topo-graph` depends on no other workspace member, so its test harness keeps its own
//! upper median.)

/// How a quantile is read between order statistics (`h = q·(n − 1)`, `v` sorted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum QuantileRule {
    /// `v[⌊h⌋] + (h − ⌊h⌋)·(v[⌈h⌉] − v[⌊h⌋])`: linear interpolation between the order
    /// statistics (type 7 of Hyndman and Fan).
    Linear,
    /// `v[h]` when `h` is whole, else `(v[⌊h⌋] + v[⌈h⌉]) / 2`; at `q = ½` the textbook
    /// median (the mean of the two middle values when `n` is even).
    Midpoint,
    /// `v[round(h)]` (halves round away from zero): the nearest order statistic.
    Nearest,
    /// `v[min(⌊q·n⌋, n − 1)]`; at `q = ½` the upper median `v[n/2]`.
    Upper,
}

/// The `q`-quantile of already sorted values under `rule`; `None` when `sorted` is empty.
/// `q` is clamped to `[0, 1]` (a NaN `q` reads as 0). `O(1)`.
pub fn quantile_sorted(sorted: &[f64], q: f64, rule: QuantileRule) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let q = if q.is_nan() { 0.0 } else { q.clamp(0.0, 1.0) };
    let h = q * (n - 1) as f64;
    Some(match rule {
        QuantileRule::Linear => {
            let lo = h.floor() as usize;
            let hi = h.ceil() as usize;
            sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
        }
        QuantileRule::Midpoint => {
            let lo = h.floor() as usize;
            let hi = h.ceil() as usize;
            if lo == hi {
                sorted[lo]
            } else {
                0.5 * (sorted[lo] + sorted[hi])
            }
        }
        QuantileRule::Nearest => sorted[h.round() as usize],
        QuantileRule::Upper => sorted[((q * n as f64).floor() as usize).min(n - 1)],
    })
}

/// Sort `values` in place (by `f64::total_cmp`) and read the quantiles `qs` under
/// `rule`; `None` when `values` is empty. `O(n log n + |qs|)`.
pub fn quantiles_in_place<const K: usize>(
    values: &mut [f64],
    qs: [f64; K],
    rule: QuantileRule,
) -> Option<[f64; K]> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    Some(qs.map(|q| quantile_sorted(values, q, rule).unwrap_or(f64::NAN)))
}

/// The quantiles `qs` of `values` (a sorted copy) under `rule`; `None` when empty.
/// `O(n log n + |qs|)`.
pub fn quantiles<const K: usize>(
    values: &[f64],
    qs: [f64; K],
    rule: QuantileRule,
) -> Option<[f64; K]> {
    quantiles_in_place(&mut values.to_vec(), qs, rule)
}

/// The median of `values` under `rule` (`Midpoint`: the textbook median; `Upper`:
/// `v[n/2]`); `None` when empty. `O(n log n)`.
pub fn median(values: &[f64], rule: QuantileRule) -> Option<f64> {
    quantiles(values, [0.5], rule).map(|[m]| m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_on_even_and_odd_samples() {
        let even = [4.0, 1.0, 3.0, 2.0];
        let odd = [5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(median(&even, QuantileRule::Midpoint), Some(2.5));
        assert_eq!(median(&even, QuantileRule::Linear), Some(2.5));
        assert_eq!(median(&even, QuantileRule::Upper), Some(3.0));
        // h = 1.5 rounds away from zero
        assert_eq!(median(&even, QuantileRule::Nearest), Some(3.0));
        for rule in [
            QuantileRule::Linear,
            QuantileRule::Midpoint,
            QuantileRule::Nearest,
            QuantileRule::Upper,
        ] {
            assert_eq!(median(&odd, rule), Some(3.0), "{rule:?}");
            assert_eq!(median(&[], rule), None);
            assert_eq!(quantiles(&odd, [0.0, 1.0], rule), Some([1.0, 5.0]));
        }
        assert_eq!(
            quantiles(&even, [0.25, 0.75], QuantileRule::Linear),
            Some([1.75, 3.25])
        );
        assert_eq!(
            quantiles(&[1.0, 2.0, 3.0, 10.0, 20.0], [0.9], QuantileRule::Nearest),
            Some([20.0])
        );
    }

    #[test]
    fn in_place_sorts_the_sample() {
        let mut v = vec![3.0, 1.0, 2.0];
        assert_eq!(
            quantiles_in_place(&mut v, [0.5], QuantileRule::Upper),
            Some([2.0])
        );
        assert_eq!(v, [1.0, 2.0, 3.0]);
    }
}
