//! The observed order of convergence of an error over resolutions.

/// The least-squares slope p of log(error) = c - p log(n) over (n, error) pairs: the error
/// falls like n^-p. `None` with fewer than two points or a non-positive error.
pub fn observed_order(points: &[(f64, f64)]) -> Option<f64> {
    if points.len() < 2 || points.iter().any(|&(n, e)| !(n > 0.0 && e > 0.0 && e.is_finite())) {
        return None;
    }
    let xs: Vec<f64> = points.iter().map(|p| p.0.ln()).collect();
    let ys: Vec<f64> = points.iter().map(|p| p.1.ln()).collect();
    let k = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / k, ys.iter().sum::<f64>() / k);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    (sxx > 0.0).then(|| -sxy / sxx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn second_order_error_has_order_two() {
        let p = observed_order(&[(10.0, 1.0), (20.0, 0.25), (40.0, 0.0625)]).unwrap();
        assert!((p - 2.0).abs() < 1e-12, "{p}");
        assert_eq!(observed_order(&[(10.0, 1.0)]), None);
        assert_eq!(observed_order(&[(10.0, 1.0), (20.0, 0.0)]), None);
    }
}
