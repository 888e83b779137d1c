//! The paper's metrics (§5.1, docs/method.md §5).

/// `RMSE = sqrt(mean_j (m_j - f_j)²)`. Returns NaN for empty input.
pub fn rmse(predicted: &[f64], truth: &[f64]) -> f64 {
    let n = predicted.len().min(truth.len());
    (predicted
        .iter()
        .zip(truth)
        .map(|(m, f)| (m - f) * (m - f))
        .sum::<f64>()
        / n as f64)
        .sqrt()
}

/// `WRMSE = sqrt(mean_j ((m_j - f_j) · (max f - f_j) / (max f - min f))²)`: errors where the
/// vibration is low count most. A constant truth (max = min) gives weights 0 and WRMSE 0.
pub fn wrmse(predicted: &[f64], truth: &[f64]) -> f64 {
    let n = predicted.len().min(truth.len());
    let max = truth.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = truth.iter().copied().fold(f64::INFINITY, f64::min);
    let range = max - min;
    if range <= 0.0 {
        return 0.0;
    }
    (predicted
        .iter()
        .zip(truth)
        .map(|(m, f)| {
            let e = (m - f) * (max - f) / range;
            e * e
        })
        .sum::<f64>()
        / n as f64)
        .sqrt()
}

/// Mean and sample standard deviation (`n - 1` in the denominator; 0 for one value).
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrmse_weights_errors_by_how_low_the_vibration_is() {
        let truth = [1.0, 2.0, 3.0];
        // error 1 at the lowest point counts fully, at the highest not at all
        assert!((wrmse(&[2.0, 2.0, 3.0], &truth) - (1.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert_eq!(wrmse(&[1.0, 2.0, 4.0], &truth), 0.0);
        assert!((rmse(&[2.0, 2.0, 3.0], &truth) - (1.0f64 / 3.0).sqrt()).abs() < 1e-15);
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m, 2.5);
        assert!((s - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
    }
}
