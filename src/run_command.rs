//! `adasph run`: a scene to output files, with a progress bar and a summary.

use adasph_runtime::output::{
    Checkpoint, Picture, STEP_COLUMNS, StatsWriter, VtkArray, VtkSeries, clear_frames_from, clear_previous_run,
    render_picture,
};
use adasph_runtime::scene::Scene;
use adasph_runtime::{BackendSelector, HostData};
use adasph_solvers::simulation::{Simulation, StepStats};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub struct RunOptions {
    pub scene: PathBuf,
    pub backend: BackendSelector,
    pub out: Option<PathBuf>,
    pub set: Vec<String>,
    pub resume: Option<PathBuf>,
    pub quiet: bool,
    pub profile: bool,
}

fn vec_field(sim: &mut Simulation, name: &str) -> Result<Vec<f64>, String> {
    match sim.download(name).map_err(|e| e.to_string())? {
        HostData::Real(v) | HostData::Vec(v) => Ok(v),
        other => Err(format!("field `{name}` is not real-valued: {:?}", other.elem_type())),
    }
}

/// The speed of every particle from the flattened velocities.
fn speeds(v: &[f64], dim: usize) -> Vec<f64> {
    v.chunks(dim)
        .map(|c| c.iter().map(|x| x * x).sum::<f64>().sqrt())
        .collect()
}

fn write_frame(sim: &mut Simulation, series: &mut VtkSeries) -> Result<(), String> {
    let dim = sim.scene().dimension;
    let x = vec_field(sim, "x")?;
    let v = vec_field(sim, "v")?;
    let rho = vec_field(sim, "rho")?;
    let m = vec_field(sim, "m")?;
    let h = vec_field(sim, "h")?;
    let p = sim.pressure().map_err(|e| e.to_string())?;
    let mut arrays = vec![
        ("velocity", VtkArray::Vectors(&v)),
        ("density", VtkArray::Scalars(&rho)),
        ("pressure", VtkArray::Scalars(&p)),
        ("mass", VtkArray::Scalars(&m)),
        ("support", VtkArray::Scalars(&h)),
    ];
    // Adaptive scenes also show what drives the adaptation (the fields their modules have).
    let adaptive_fields: Vec<(&str, Vec<f64>)> = if sim.scene().adaptivity.is_some() {
        ["surface_distance", "target_mass", "blend"]
            .into_iter()
            .filter_map(|name| vec_field(sim, name).ok().map(|values| (name, values)))
            .collect()
    } else {
        Vec::new()
    };
    for (name, values) in &adaptive_fields {
        arrays.push((name, VtkArray::Scalars(values)));
    }
    series
        .write_frame(sim.time(), dim, &x, &arrays)
        .map_err(|e| e.to_string())?;
    Ok(())
}

fn write_picture(sim: &mut Simulation, path: &Path) -> Result<(), String> {
    let dim = sim.scene().dimension;
    let x = vec_field(sim, "x")?;
    let v = vec_field(sim, "v")?;
    // Adaptive scenes draw each particle with the spacing of its rest volume,
    // (m_i / rho0)^(1/d): the particle sizes show. Uniform ones keep half the spacing.
    let radii: Option<Vec<f64>> = if sim.scene().adaptivity.is_some() {
        let rho0 = sim.scene().rest_density;
        let m = vec_field(sim, "m")?;
        Some(m.iter().map(|m| 0.5 * (m / rho0).powf(1.0 / f64::from(dim))).collect())
    } else {
        None
    };
    let scene = sim.scene();
    let picture = Picture {
        dim,
        positions: &x,
        values: &speeds(&v, dim as usize),
        view_min: scene.domain.min,
        view_max: scene.domain.max,
        width: 1200,
        radius: Some(0.5 * scene.particle_spacing),
        radii: radii.as_deref(),
        range: None,
        colour_bar: true,
    };
    render_picture(path, &picture).map_err(|e| e.to_string())
}

/// frame_NNNNN.png beside the VTK frame of the same number.
fn frame_picture_path(out: &Path, index: usize) -> PathBuf {
    out.join(format!("frame_{index:05}.png"))
}

pub fn run(o: RunOptions) -> Result<(), String> {
    let scene = Scene::load(&o.scene, &o.set).map_err(|e| e.to_string())?;
    let stem = o
        .scene
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    let out = o.out.clone().unwrap_or_else(|| PathBuf::from("out").join(&stem));
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let end = scene.time.end;
    let frame_dt = 1.0 / scene.output.frame_rate;
    // The frame at or before time t: 0 at the start, the last frame on a resume.
    let frame_at = |t: f64| (t / frame_dt + 1e-9).floor() as usize;
    let (vtk, png, checkpoint_every) = (scene.output.vtk, scene.output.png, scene.output.checkpoint_every_frames);
    let png_frames = scene.output.png_frames;
    let mut sim = Simulation::new(scene, o.backend).map_err(|e| e.to_string())?;
    let stats_path = out.join("stats.csv");
    let mut series;
    let mut stats;
    if let Some(c) = &o.resume {
        let checkpoint = Checkpoint::read(c).map_err(|e| e.to_string())?;
        sim.restore(&checkpoint).map_err(|e| e.to_string())?;
        stats = StatsWriter::resume(&stats_path, STEP_COLUMNS, checkpoint.step as f64).map_err(|e| e.to_string())?;
        series = VtkSeries::resume(&out, "frame", sim.time()).map_err(|e| e.to_string())?;
        // Frames of an earlier run after the checkpoint are no longer listed: remove them.
        clear_frames_from(&out, "frame", frame_at(sim.time()) + 1).map_err(|e| e.to_string())?;
    } else {
        // Only now that the scene has loaded and the simulation is set up: a bad command
        // leaves an earlier run's files as they were.
        clear_previous_run(&out, "frame").map_err(|e| e.to_string())?;
        stats = StatsWriter::create(&stats_path, STEP_COLUMNS).map_err(|e| e.to_string())?;
        series = VtkSeries::new(&out, "frame");
        if vtk {
            write_frame(&mut sim, &mut series)?;
        }
        if png_frames {
            write_picture(&mut sim, &frame_picture_path(&out, 0))?;
        }
    }
    let mut frame_index = frame_at(sim.time());
    let mut next_frame = (sim.time() / frame_dt).floor() * frame_dt + frame_dt;
    let mut frames_written = 0u32;

    let bar = if o.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new((end * 1000.0).round() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} ms simulated  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let start = Instant::now();
    let first_step = sim.steps();
    let mut sums = (0.0, 0.0, 0.0, 0.0, 0u64);
    let mut last = StepStats::default();
    while sim.time() < end - 1e-12 {
        let s = match sim.step() {
            Ok(s) => s,
            Err(e) => {
                bar.abandon();
                return Err(format!("{e} (written so far: {})", out.display()));
            }
        };
        stats.write_row(&s.row()).map_err(|e| e.to_string())?;
        sums.0 += s.density_error_percent;
        sums.1 += s.solver_density_error_percent;
        sums.2 += s.pressure_iterations as f64;
        sums.3 += s.divergence_iterations as f64;
        sums.4 += 1;
        last = s;
        if sim.time() + 1e-12 >= next_frame {
            next_frame += frame_dt;
            if vtk {
                write_frame(&mut sim, &mut series)?;
            }
            frame_index += 1;
            if png_frames {
                write_picture(&mut sim, &frame_picture_path(&out, frame_index))?;
            }
            frames_written += 1;
            if checkpoint_every > 0 && frames_written.is_multiple_of(checkpoint_every) {
                let c = sim.checkpoint().map_err(|e| e.to_string())?;
                c.write(out.join("checkpoint.bin")).map_err(|e| e.to_string())?;
            }
        }
        let elapsed = start.elapsed().as_secs_f64().max(1e-9);
        bar.set_position((sim.time() * 1000.0).round() as u64);
        bar.set_message(format!(
            "t={:.3}s  {:.0} steps/s  {} particles  {}+{} it",
            sim.time(),
            (sim.steps() - first_step) as f64 / elapsed,
            s.particles,
            s.pressure_iterations,
            s.divergence_iterations
        ));
    }
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let c = sim.checkpoint().map_err(|e| e.to_string())?;
    c.write(out.join("checkpoint.bin")).map_err(|e| e.to_string())?;
    if png {
        write_picture(&mut sim, &out.join("final.png"))?;
    }
    let n = sums.4.max(1) as f64;
    println!("adasph run {}", o.scene.display());
    println!("  backend          {} ({})", o.backend, sim.backend().device_name());
    println!(
        "  particles        {} fluid, {} boundary",
        sim.particles(),
        sim.boundary_particles()
    );
    println!(
        "  simulated        {:.4} s in {} steps, wall {:.2} s ({:.1} steps/s)",
        sim.time(),
        sums.4,
        wall,
        n / wall.max(1e-9)
    );
    println!(
        "  density error    {:.4} % mean (solver's own: {:.4} %), last max {:.3} %",
        sums.0 / n,
        sums.1 / n,
        last.density_error_max_percent
    );
    println!(
        "  iterations       {:.2} pressure, {:.2} divergence (mean per step)",
        sums.2 / n,
        sums.3 / n
    );
    println!("  escaped          {}", last.escaped);
    println!("  fluid mass       {}", last.fluid_mass);
    let report = sim.memory_report();
    println!(
        "  memory           {} fields, {} bytes per particle",
        report.fields.len(),
        report.bytes_per_particle
    );
    println!(
        "  output           {} (stats.csv, {} frames, checkpoint.bin{})",
        out.display(),
        series.frames().len(),
        if png { ", final.png" } else { "" }
    );
    if o.profile {
        print_profile(sim.backend(), wall);
    }
    Ok(())
}

/// The operations that took at least 0.5 % of the wall time, slowest first.
fn print_profile(backend: &dyn adasph_runtime::Backend, wall: f64) {
    let times = backend.operation_times();
    if times.is_empty() {
        println!("  profile          not measured by this backend");
        return;
    }
    let total: f64 = times.iter().map(|t| t.seconds).sum();
    println!(
        "  profile          {:.2} s in kernels and primitives ({:.0} % of the wall time)",
        total,
        100.0 * total / wall.max(1e-9)
    );
    for t in times.iter().filter(|t| t.seconds >= 0.005 * wall) {
        println!(
            "    {:<32} {:>8.3} s {:>5.1} % {:>8} calls {:>9.1} us/call",
            t.name,
            t.seconds,
            100.0 * t.seconds / wall.max(1e-9),
            t.calls,
            1e6 * t.seconds / t.calls.max(1) as f64
        );
    }
}
