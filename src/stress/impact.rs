//! An impact: a 2-D block thrown at a wall at 20 m/s.

use super::{CaseContext, Finding, Stop, StressError, Trial};
use adasph_runtime::BackendSelector;

pub fn run(ctx: &CaseContext<'_>) -> Result<Vec<Finding>, StressError> {
    let end = if ctx.options.quick { 0.01 } else { 0.02 };
    let scene = ctx.scene("impact_2d.json", &[], 2.0)?;
    let o = Trial {
        scene,
        selector: BackendSelector::Cpu,
        stop: Stop::Time(end),
        every: u64::MAX,
    }
    .run(|_| Ok(()))
    .map_err(ctx.failed("impact"))?;
    let mut f = ctx.finding("impact", "20 m/s", &o);
    f.metrics.push(("min_dt_s", o.min_dt));
    Ok(vec![f])
}
