//! Levenberg–Marquardt on the split objective (objective.rs): each step solves the damped
//! normal equations (J^T J + lambda (diag J^T J + eps I)) delta = -J^T r with faer's Cholesky
//! factorisation. The softmax logits have one free direction (adding a constant to every
//! logit changes nothing); the eps I term makes the system definite along it.

use super::objective::Objective;
use faer::linalg::solvers::Solve;
use faer::{Mat, Side};

/// When to stop.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub relative_decrease: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            max_iterations: 200,
            relative_decrease: 1e-10,
        }
    }
}

/// Where a run ended.
#[derive(Clone, Debug)]
pub struct Minimum {
    pub x: Vec<f64>,
    /// 1/2 the sum of squared residuals at x.
    pub cost: f64,
    pub iterations: usize,
}

/// Minimise `objective` from `start`. The cost never rises: a step is taken only if it lowers
/// the cost, so the result is at least as good as the start.
pub fn minimise(objective: &Objective, start: &[f64], settings: Settings) -> Minimum {
    let cols = objective.parameters();
    let rows = objective.residuals();
    let mut x = start.to_vec();
    let mut jac = Vec::new();
    let mut r = objective.evaluate(&x, Some(&mut jac));
    let mut cost = half_square_sum(&r);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut stalled = 0;
    while iterations < settings.max_iterations && lambda < 1e12 && cost > 0.0 {
        iterations += 1;
        let j = Mat::<f64>::from_fn(rows, cols, |a, b| jac[a * cols + b]);
        let residual = Mat::<f64>::from_fn(rows, 1, |a, _| r[a]);
        let normal = j.transpose() * &j;
        let gradient = j.transpose() * &residual;
        let mut accepted = false;
        while lambda < 1e12 {
            let damped = Mat::<f64>::from_fn(cols, cols, |a, b| {
                let v = normal[(a, b)];
                if a == b { v + lambda * (v + 1e-9) } else { v }
            });
            let Ok(llt) = damped.llt(Side::Lower) else {
                lambda *= 4.0;
                continue;
            };
            let delta = llt.solve(&gradient);
            let trial: Vec<f64> = (0..cols).map(|k| x[k] - delta[(k, 0)]).collect();
            let trial_r = objective.evaluate(&trial, None);
            let trial_cost = half_square_sum(&trial_r);
            if trial_cost.is_finite() && trial_cost < cost {
                let decrease = (cost - trial_cost) / cost;
                x = trial;
                cost = trial_cost;
                lambda = (lambda / 3.0).max(1e-12);
                accepted = true;
                stalled = if decrease < settings.relative_decrease {
                    stalled + 1
                } else {
                    0
                };
                break;
            }
            lambda *= 4.0;
        }
        if !accepted || stalled >= 3 {
            break;
        }
        r = objective.evaluate(&x, Some(&mut jac));
    }
    Minimum { x, cost, iterations }
}

fn half_square_sum(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}
