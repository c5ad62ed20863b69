//! The crate's one quantile rule, for every percentile it reports (the
//! optimality gap's, the simulator's and the benches' latencies, the fit's
//! bootstrap and recovery intervals): linear interpolation between order
//! statistics, Hyndman and Fan's type 7, NumPy's and R's default.

/// The `q`-quantile (0 ≤ q ≤ 1, clamped) of ascending `sorted` values:
/// the value at position q·(n − 1), linear between its two neighbours.
/// NaN for no values.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let Some(last) = sorted.len().checked_sub(1) else {
        return f64::NAN;
    };
    let at = q.clamp(0.0, 1.0) * last as f64;
    let (i, frac) = (at.floor() as usize, at - at.floor());
    match sorted.get(i + 1) {
        Some(&next) if frac > 0.0 => sorted[i] + frac * (next - sorted[i]),
        _ => sorted[i],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_between_order_statistics_as_numpy_does() {
        // numpy.quantile([1, 2, 4, 8], [0, 0.25, 0.5, 0.9, 1]) =
        // [1, 1.75, 3, 6.8, 8].
        let v = [1.0, 2.0, 4.0, 8.0];
        let got = [0.0, 0.25, 0.5, 0.9, 1.0].map(|q| quantile(&v, q));
        let want = [1.0, 1.75, 3.0, 6.8, 8.0];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{got:?}");
        }
        assert_eq!(quantile(&[5.0], 0.3), 5.0);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn a_quantile_outside_zero_to_one_is_the_minimum_or_the_maximum() {
        let v = [1.0, 2.0, 4.0, 8.0];
        assert_eq!((quantile(&v, -0.5), quantile(&v, 1.5)), (1.0, 8.0));
    }
}
