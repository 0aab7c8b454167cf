//! A long run: 20,000 steps of the settled 2-D tank (gravity ramped in over 0.2 s). Drift of
//! the free surface (in spacings), of the kinetic energy and of the mass, from the end of
//! the first quarter of the run to its end.

use super::report::{Curve, StressReport};
use super::{CaseContext, Finding, Stop, StressError, Trial};
use adasph_runtime::BackendSelector;

pub const STEPS: u64 = 20_000;
pub const QUICK_STEPS: u64 = 400;

pub fn run(ctx: &CaseContext<'_>, report: &mut StressReport) -> Result<Vec<Finding>, StressError> {
    let steps = if ctx.options.quick { QUICK_STEPS } else { STEPS };
    let scene = ctx.scene("tank_2d.json", &[], 1.0)?;
    let dx = scene.particle_spacing;
    let o = Trial {
        scene,
        selector: BackendSelector::Cpu,
        stop: Stop::Steps(steps),
        every: 50,
    }
    .run(|_| Ok(()))
    .map_err(ctx.failed("long run"))?;
    let mut f = ctx.finding("long run", format!("{steps} steps"), &o);
    if let (Some(reference), Some(last)) = (o.samples.get(o.samples.len() / 4), o.samples.last()) {
        f.metrics
            .push(("surface_drift_dx", (last.surface - reference.surface) / dx));
        f.metrics.push(("kinetic_reference_J", reference.kinetic));
        f.metrics.push(("kinetic_end_J", last.kinetic));
    }
    let mut curve = Curve::new(ctx.combination);
    let stride = (o.samples.len() / 400).max(1);
    curve.points = o.samples.iter().step_by(stride).map(|s| (s.time, s.kinetic)).collect();
    report.long_run_curves.push(curve);
    Ok(vec![f])
}
