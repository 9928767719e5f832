//! Accuracy metrics: PSNR (peak 1.0 on values clamped to [0, 1]) and RMSE (unclamped).

/// PSNR in dB of a mean squared error with peak 1.0; infinite for zero error.
pub fn psnr_from_mse(mse: f64) -> f64 {
    if mse <= 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    }
}

/// Running sums for PSNR (clamped) and RMSE (unclamped) over colour pairs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ErrorSums {
    /// Sum of squared clamped differences.
    pub se_clamped: f64,
    /// Sum of squared unclamped differences.
    pub se: f64,
    /// Channel values summed.
    pub n: u64,
}

impl ErrorSums {
    /// Add one (estimate, truth) colour pair.
    pub fn add(&mut self, est: [f32; 3], truth: [f32; 3]) {
        for k in 0..3 {
            let d = f64::from(est[k]) - f64::from(truth[k]);
            let dc = f64::from(est[k].clamp(0.0, 1.0)) - f64::from(truth[k].clamp(0.0, 1.0));
            self.se += d * d;
            self.se_clamped += dc * dc;
        }
        self.n += 3;
    }

    /// Merge another set of sums.
    pub fn merge(&mut self, o: &ErrorSums) {
        self.se += o.se;
        self.se_clamped += o.se_clamped;
        self.n += o.n;
    }

    /// PSNR (peak 1.0, clamped values), dB; infinite when identical, NaN when empty.
    pub fn psnr_db(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            psnr_from_mse(self.se_clamped / self.n as f64)
        }
    }

    /// RMSE of the unclamped values; NaN when empty.
    pub fn rmse(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.se / self.n as f64).sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_values_give_infinite_psnr() {
        let mut s = ErrorSums::default();
        s.add([0.2, 0.4, 0.6], [0.2, 0.4, 0.6]);
        assert_eq!(s.psnr_db(), f64::INFINITY);
        assert_eq!(s.rmse(), 0.0);
    }

    #[test]
    fn a_constant_offset_gives_the_known_psnr() {
        // Offset 0.1 everywhere: MSE = 0.01, PSNR = 20 dB, RMSE = 0.1.
        let mut s = ErrorSums::default();
        for i in 0..100 {
            let v = 0.3 + 0.004 * i as f32;
            s.add([v + 0.1; 3], [v; 3]);
        }
        assert!((s.psnr_db() - 20.0).abs() < 1e-4, "{}", s.psnr_db());
        assert!((s.rmse() - 0.1).abs() < 1e-6);
    }

    #[test]
    fn psnr_clamps_and_rmse_does_not() {
        let mut s = ErrorSums::default();
        s.add([3.0, 1.0, 1.0], [1.0, 1.0, 1.0]);
        assert_eq!(s.psnr_db(), f64::INFINITY, "both clamp to 1");
        assert!((s.rmse() - (4.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }
}
