//! An impact: a 2-D block thrown at a wall at 20 m/s.

use super::{CaseContext, Finding, StressError, Trial};

pub fn run(ctx: &CaseContext<'_>) -> Result<Vec<Finding>, StressError> {
    let end = if ctx.options.quick { 0.01 } else { 0.02 };
    let scene = ctx.scene("impact_2d.json", &[], 2.0)?;
    let o = Trial::cpu_until(scene, end)
        .run(|_| Ok(()))
        .map_err(ctx.failed("impact"))?;
    let mut f = ctx.finding("impact", "20 m/s", &o);
    f.metrics.push(("min_dt_s", o.min_dt));
    Ok(vec![f])
}
