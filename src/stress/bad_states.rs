//! Bad initial states on the 2-D dam break: two overlapping blocks, a jittered lattice
//! (0.25 spacings, the block inset by a spacing), and one particle placed half a spacing inside the left wall.

use super::{CaseContext, Finding, StressError, Trial};
use adasph_runtime::HostData;

pub fn run(ctx: &CaseContext<'_>) -> Result<Vec<Finding>, StressError> {
    let end = if ctx.options.quick { 0.03 } else { 0.1 };
    let mut found = Vec::new();
    let trial = |scene| Trial::cpu_until(scene, end);

    // The second block covers the upper half of the first, shifted by a third of a spacing.
    let base = ctx.scene("dam_break_2d.json", &[], 2.0)?;
    let dx = base.particle_spacing;
    let (lo, hi) = (base.fluid[0].min, base.fluid[0].max);
    let second = format!(
        "fluid[1]={{\"min\": [{}, {}], \"max\": [{}, {}]}}",
        lo[0] + dx / 3.0,
        0.5 * (lo[1] + hi[1]),
        hi[0] - dx,
        hi[1]
    );
    let overlapping = ctx.scene("dam_break_2d.json", &[second], 2.0)?;
    let o = trial(overlapping)
        .run(|_| Ok(()))
        .map_err(ctx.failed("overlapping blocks"))?;
    found.push(ctx.finding("overlapping blocks", "half the block twice", &o));

    // Inset, so that no jittered particle comes within half a spacing of a wall.
    let jittered = ctx.scene(
        "dam_break_2d.json",
        &["fluid[0].jitter=0.25".into(), "fluid[0].sampling=\"inset\"".into()],
        2.0,
    )?;
    let o = trial(jittered)
        .run(|_| Ok(()))
        .map_err(ctx.failed("jittered lattice"))?;
    found.push(ctx.finding("jittered lattice", "0.25 dx", &o));

    // The particle nearest the left wall at mid-height, moved half a spacing into it.
    let scene = ctx.scene("dam_break_2d.json", &[], 2.0)?;
    let (wall_x, mid_y) = (scene.fluid[0].min[0], 0.5 * (lo[1] + hi[1]));
    let o = trial(scene)
        .run(|sim| {
            let mut x = sim.download("x")?.as_real().unwrap_or(&[]).to_vec();
            let nearest = (0..x.len() / 2)
                .min_by(|&a, &b| {
                    let d = |k: usize| (x[2 * k] - wall_x).powi(2) + (x[2 * k + 1] - mid_y).powi(2);
                    d(a).total_cmp(&d(b))
                })
                .unwrap_or(0);
            x[2 * nearest] = wall_x - 0.5 * dx;
            sim.upload("x", &HostData::Vec(x))
        })
        .map_err(ctx.failed("particle in a wall"))?;
    found.push(ctx.finding("particle in a wall", "0.5 dx deep", &o));
    Ok(found)
}
