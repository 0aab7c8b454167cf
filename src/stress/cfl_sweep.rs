//! CFL sweep: the 2-D dam break at CFL factors from 0.1 to 2.5 (dt_max stays the scene's
//! 5 ms, which only binds while the fluid is nearly at rest); the largest factor up to which
//! every run of the sweep is stable.

use super::report::{Curve, StressReport};
use super::{CaseContext, Finding, StressError, Trial};

pub const FACTORS: [f64; 9] = [0.1, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5];
pub const QUICK_FACTORS: [f64; 3] = [0.5, 1.5, 2.5];

pub fn run(ctx: &CaseContext<'_>, report: &mut StressReport) -> Result<Vec<Finding>, StressError> {
    let (factors, end): (&[f64], f64) = if ctx.options.quick {
        (&QUICK_FACTORS, 0.05)
    } else {
        (&FACTORS, 0.3)
    };
    let mut found = Vec::new();
    let mut largest_stable = None;
    let mut all_stable = true;
    let mut curve = Curve::new(ctx.combination);
    for &factor in factors {
        let scene = ctx.scene("dam_break_2d.json", &[format!("time.cfl={factor}")], 2.0)?;
        let o = Trial::cpu_until(scene, end)
            .run(|_| Ok(()))
            .map_err(ctx.failed("cfl sweep"))?;
        all_stable &= o.stable();
        if all_stable {
            largest_stable = Some(factor);
        }
        curve.points.push((factor, o.max_density_error_percent));
        found.push(ctx.finding("cfl sweep", format!("cfl {factor}"), &o));
    }
    report.cfl_curves.push(curve);
    report.largest_stable_cfl.push((ctx.combination, largest_stable));
    Ok(found)
}
