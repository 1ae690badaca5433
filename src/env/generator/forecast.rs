//! The forecasts written beside generated scenarios and their error model.
//!
//! grid2op's `GridStateFromFileWithForecasts` reads `H` horizons per row (`h_forecast` in the
//! dataset's `config.py`; one, 5 minutes ahead, where it has none): row `t·H + h − 1` of
//! `*_forecasted.csv` is the forecast issued at t for t + h. Perfect forecasts copy row t + h (the
//! last row stands for the rows past the end). With error, every forecast value is the true value
//! times (1 + σ·√h·ε), ε independent standard normal draws, σ = `load_sigma` for `load_p` and
//! `load_q` and `prod_sigma` for `prod_p`; a generator's forecast is kept within [0, Pmax] for
//! renewables and [Pmin, Pmax] for the others (never pushed outside a limit that the true value
//! respects). Voltage set-points (`prod_v`) are set, not forecast: they stay perfect.
//!
//! [`ForecastError::FIELD`] is calibrated on the forecasts that the field's datasets ship
//! (measured by docs/SCENARIOS.md's script on `l2rpn_neurips_2020_track1`,
//! `l2rpn_wcci_2022_dev` and `rte_case14_realistic`): their 5-minute forecasts differ from the
//! next row by a relative error of standard deviation ≈ 0.01 for loads and for generation, with no
//! correlation from one step to the next. The growth with the horizon, √h, is that of
//! `l2rpn_idf_2023`'s 12-horizon load forecasts (measured σ 0.0226·√h for h = 1…12, its
//! `params_forecasts.json`'s `h_std_load`).

use super::{Rng, Tables};
use crate::grid::grid2op::GenCharacteristics;

/// Relative standard deviations of the forecast error (module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForecastError {
    pub load_sigma: f64,
    pub prod_sigma: f64,
}

impl ForecastError {
    pub const PERFECT: ForecastError = ForecastError {
        load_sigma: 0.0,
        prod_sigma: 0.0,
    };
    /// The error of the field's datasets' own 5-minute forecasts (module doc).
    pub const FIELD: ForecastError = ForecastError {
        load_sigma: 0.01,
        prod_sigma: 0.01,
    };

    pub fn is_perfect(&self) -> bool {
        self.load_sigma == 0.0 && self.prod_sigma == 0.0
    }
}

/// Perfect forecasts of `horizons` horizons: row `t·horizons + h − 1` holds row t + h (the last
/// row stands for the rows past the end).
pub fn ahead(t: &[Vec<f64>], horizons: usize) -> Vec<Vec<f64>> {
    let rows = t.len();
    (0..rows * horizons)
        .map(|k| t[(k / horizons + k % horizons + 1).min(rows - 1)].clone())
        .collect()
}

/// The horizon (1, 2, …) of forecast row `k` of a table of `horizons` horizons.
fn horizon_of(k: usize, horizons: usize) -> f64 {
    (k % horizons + 1) as f64
}

pub(super) struct Forecasts {
    pub load_p: Vec<Vec<f64>>,
    pub load_q: Vec<Vec<f64>>,
    pub prod_p: Vec<Vec<f64>>,
}

impl Forecasts {
    pub(super) fn of(
        t: &Tables,
        chars: &[GenCharacteristics],
        error: &ForecastError,
        horizons: usize,
        rng: &mut Rng,
    ) -> Forecasts {
        let mut f = Forecasts {
            load_p: ahead(&t.load_p, horizons),
            load_q: ahead(&t.load_q, horizons),
            prod_p: ahead(&t.prod_p, horizons),
        };
        if error.load_sigma > 0.0 {
            for table in [&mut f.load_p, &mut f.load_q] {
                for (k, row) in table.iter_mut().enumerate() {
                    let sigma = error.load_sigma * horizon_of(k, horizons).sqrt();
                    for v in row {
                        *v *= 1.0 + sigma * rng.normal();
                    }
                }
            }
        }
        if error.prod_sigma > 0.0 {
            for (k, row) in f.prod_p.iter_mut().enumerate() {
                let sigma = error.prod_sigma * horizon_of(k, horizons).sqrt();
                for (v, c) in row.iter_mut().zip(chars) {
                    let lo = if c.renewable() { 0.0 } else { c.pmin_mw };
                    let (lo, hi) = (lo.min(*v), c.pmax_mw.max(*v));
                    *v = (*v * (1.0 + sigma * rng.normal())).clamp(lo, hi);
                }
            }
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chars(kind: &str, pmin: f64, pmax: f64) -> GenCharacteristics {
        GenCharacteristics {
            name: "g".into(),
            kind: kind.into(),
            pmin_mw: pmin,
            pmax_mw: pmax,
            max_ramp_up: 0.0,
            max_ramp_down: 0.0,
            min_up_time: 0.0,
            min_down_time: 0.0,
            marginal_cost: 0.0,
            startup_cost: 0.0,
            shutdown_cost: 0.0,
        }
    }

    fn tables(rows: usize) -> Tables {
        Tables {
            load_p: (0..rows).map(|r| vec![100.0 + r as f64, -20.0]).collect(),
            load_q: (0..rows).map(|_| vec![30.0, 5.0]).collect(),
            prod_p: (0..rows).map(|_| vec![50.0, 99.0]).collect(),
            prod_v: None,
            maintenance: None,
        }
    }

    #[test]
    fn perfect_forecasts_are_the_next_row() {
        let t = tables(4);
        let g = [chars("solar", 0.0, 100.0), chars("thermal", 10.0, 100.0)];
        let f = Forecasts::of(&t, &g, &ForecastError::PERFECT, 1, &mut Rng::new(1));
        assert_eq!(f.load_p[0], t.load_p[1]);
        assert_eq!(f.load_p[3], t.load_p[3]);
        assert_eq!(f.prod_p, ahead(&t.prod_p, 1));
    }

    /// The error's measured relative standard deviation and lag-1 correlation match the model's,
    /// and limits hold.
    #[test]
    fn forecast_error_has_the_documented_spread_and_limits() {
        let rows = 20_000;
        let t = tables(rows);
        let g = [chars("solar", 0.0, 100.0), chars("thermal", 10.0, 100.0)];
        let err = ForecastError {
            load_sigma: 0.02,
            prod_sigma: 0.05,
        };
        let f = Forecasts::of(&t, &g, &err, 1, &mut Rng::new(3));
        let rel: Vec<f64> = (0..rows - 1)
            .map(|r| f.load_p[r][0] / t.load_p[r + 1][0] - 1.0)
            .collect();
        let n = rel.len() as f64;
        let mean = rel.iter().sum::<f64>() / n;
        let sd = (rel.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 0.001, "unbiased: {mean}");
        assert!((sd / 0.02 - 1.0).abs() < 0.05, "σ {sd}");
        let lag1 = rel
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / (n - 1.0)
            / (sd * sd);
        assert!(lag1.abs() < 0.05, "uncorrelated in time: {lag1}");
        // A negative load (an interconnection) keeps its sign and relative spread.
        assert!(f.load_p.iter().all(|r| r[1] < 0.0));
        for row in &f.prod_p {
            assert!((0.0..=100.0).contains(&row[0]));
            assert!((10.0..=100.0).contains(&row[1]), "{}", row[1]);
        }
        assert!(f.prod_p.iter().any(|r| r[1] == 100.0), "clamped at Pmax");
    }

    /// Several horizons: row t·H + h − 1 is the forecast for t + h (the last row past the end),
    /// and the error grows as √h.
    #[test]
    fn horizons_are_laid_out_as_grid2op_reads_them_and_the_error_grows_as_the_root() {
        let rows = 6;
        let t = tables(rows);
        let g = [chars("solar", 0.0, 100.0), chars("thermal", 10.0, 100.0)];
        let h = 3;
        let f = Forecasts::of(&t, &g, &ForecastError::PERFECT, h, &mut Rng::new(1));
        assert_eq!(f.load_p.len(), rows * h);
        assert_eq!(f.load_p[0], t.load_p[1]);
        assert_eq!(f.load_p[2], t.load_p[3]);
        assert_eq!(f.load_p[3 * h + 1], t.load_p[5]);
        assert_eq!(
            f.load_p[4 * h + 2],
            t.load_p[5],
            "past the end: the last row"
        );

        let rows = 20_000;
        let t = tables(rows);
        let err = ForecastError {
            load_sigma: 0.01,
            prod_sigma: 0.0,
        };
        let h = 4;
        let f = Forecasts::of(&t, &g, &err, h, &mut Rng::new(5));
        for k in 1..=h {
            let rel: Vec<f64> = (0..rows - h)
                .map(|r| f.load_p[r * h + k - 1][0] / t.load_p[r + k][0] - 1.0)
                .collect();
            let n = rel.len() as f64;
            let sd = (rel.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
            let want = 0.01 * (k as f64).sqrt();
            assert!(
                (sd / want - 1.0).abs() < 0.05,
                "horizon {k}: σ {sd}, want {want}"
            );
        }
    }
}
