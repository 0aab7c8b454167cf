//! f32 against f64 on the CPU for the same 2-D dam break: how far the statistics drift
//! apart over time (kinetic energy and surge front relative, mean compression in percentage
//! points), and when the kinetic energies first differ by more than 1 %.

use super::report::{Curve, StressReport};
use super::{CaseContext, Finding, Sample, Stop, StressError, Trial};
use adasph_runtime::BackendSelector;

/// `samples` linearly interpolated at `t` (clamped to their time range).
fn at(samples: &[Sample], t: f64, value: impl Fn(&Sample) -> f64) -> f64 {
    let k = samples.partition_point(|s| s.time < t);
    if k == 0 {
        return samples.first().map(&value).unwrap_or(f64::NAN);
    }
    let Some(b) = samples.get(k) else {
        return samples.last().map(&value).unwrap_or(f64::NAN);
    };
    let a = &samples[k - 1];
    let w = if b.time > a.time {
        (t - a.time) / (b.time - a.time)
    } else {
        1.0
    };
    value(a) + w * (value(b) - value(a))
}

pub fn run(ctx: &CaseContext<'_>, report: &mut StressReport) -> Result<Vec<Finding>, StressError> {
    let end = if ctx.options.quick { 0.05 } else { 0.3 };
    let scene = ctx.scene("dam_break_2d.json", &[], 2.0)?;
    let x0 = scene.fluid[0].max[0];
    let run = |selector| {
        Trial {
            scene: scene.clone(),
            selector,
            stop: Stop::Time(end),
            every: 1,
        }
        .run(|_| Ok(()))
        .map_err(ctx.failed("f32 vs f64"))
    };
    let single = run(BackendSelector::Cpu)?;
    let double = run(BackendSelector::CpuF64)?;
    let (mut kinetic, mut front, mut density) = (0.0f64, 0.0f64, 0.0f64);
    let mut first_percent = f64::NAN;
    let mut curve = Curve::new(ctx.combination);
    for s in &double.samples {
        let k32 = at(&single.samples, s.time, |q| q.kinetic);
        let rel = (k32 - s.kinetic).abs() / s.kinetic.max(1e-12);
        kinetic = kinetic.max(rel);
        if rel > 0.01 && first_percent.is_nan() {
            first_percent = s.time;
        }
        let travel = (s.front - x0).abs().max(1e-3 * scene.particle_spacing);
        front = front.max((at(&single.samples, s.time, |q| q.front) - s.front).abs() / travel);
        density =
            density.max((at(&single.samples, s.time, |q| q.density_error_percent) - s.density_error_percent).abs());
        curve.points.push((s.time, rel));
    }
    report.precision_curves.push(curve);
    // The f64 run is the reference trial of the finding; the f32 one's stability joins it.
    let mut f = ctx.finding("f32 vs f64", "cpu / cpu-f64", &double);
    f.stable &= single.stable();
    f.metrics.push(("kinetic_max_relative_difference", kinetic));
    f.metrics.push(("front_max_relative_difference", front));
    f.metrics.push(("density_error_max_difference_points", density));
    f.metrics.push(("kinetic_first_above_1_percent_s", first_percent));
    if let Some(d) = single.diverged {
        f.note = format!("f32: {d}");
    }
    Ok(vec![f])
}
