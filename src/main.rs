//! The `adasph` command line.

mod run_command;

use adasph_backends::shader_translate;
use adasph_runtime::{BackendSelector, SphKernelKind, wgsl_module};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "adasph", version, about = "Spatially adaptive incompressible SPH")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

/// The scene `cargo run --release` runs without arguments: the 3-D dam break, coarser.
const DEFAULT_SCENE: &str = "scenes/dam_break_3d.json";

#[derive(Subcommand)]
enum Command {
    /// Run a scene: stats.csv, VTK frames, a PNG of the last frame and a checkpoint in --out.
    Run {
        /// The scene file (JSON).
        scene: PathBuf,
        /// cpu, cpu-f64 or gpu.
        #[arg(long, default_value = "cpu")]
        backend: BackendSelector,
        /// Output folder (default: out/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a scene key, e.g. --set solver.kind=wcsph (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Continue from a checkpoint written by an earlier run of the same scene.
        #[arg(long)]
        resume: Option<PathBuf>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Print the wall time of each kernel and primitive at the end (CPU backends).
        #[arg(long)]
        profile: bool,
    },
    /// The modules, kernels and fields a scene uses and its memory report, without running it.
    Info {
        scene: PathBuf,
        #[arg(long, default_value = "cpu")]
        backend: BackendSelector,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run the validation cases against the reference data: one line per case, resolution and
    /// measure; CSV series and a PNG per case in --out. Exits non-zero if a case misses its target.
    Validate {
        /// One coarse resolution per case instead of three.
        #[arg(long)]
        quick: bool,
        /// Output folder for the CSV series, summary.csv and the plots.
        #[arg(long, default_value = "out/validation")]
        out: PathBuf,
        /// The reference data folder (default: $ADASPH_REFS, else <repository>/../shared/refs).
        #[arg(long)]
        refs: Option<PathBuf>,
        /// cpu, cpu-f64 or gpu.
        #[arg(long, default_value = "cpu-f64")]
        backend: BackendSelector,
        /// Override a key of every case's scene (after the resolution's spacing), e.g.
        /// `adaptivity.alpha=64`; repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Run these particles per reference length instead of the case's three; repeatable.
        #[arg(long = "resolution", value_name = "N")]
        resolutions: Vec<u32>,
        /// Cases to run (default: all).
        cases: Vec<String>,
    },
    /// List every kernel with its data flow (fields read at i, at neighbours, written).
    Kernels,
    /// Numerical stability per solver and wall kind: CFL sweep, a long run, an impact, bad
    /// initial states, f32 against f64 (stress.csv, stress.md and plots in --out).
    Stress {
        /// One coarse, short variant of every case.
        #[arg(long)]
        quick: bool,
        #[arg(long, default_value = "out/stress")]
        out: PathBuf,
        /// The folder of the stress scenes.
        #[arg(long, default_value = "scenes/stress")]
        scenes: PathBuf,
    },
    /// Run time against error: every solver, tolerance, resolution and backend on the 2-D and
    /// 3-D dam breaks (bench.csv, bench.md and pareto.png in --out).
    Bench {
        /// Tiny scenes, short end times (about 1-2 minutes on 2 cores).
        #[arg(long)]
        quick: bool,
        #[arg(long, default_value = "out/bench")]
        out: PathBuf,
    },
    /// Optimise the split patterns of adaptive refinement (WK21) and compare them with the
    /// regular ones: the data file (default solvers/data/split_patterns.json from the
    /// repository) and patterns.md / patterns.csv (default out/patterns).
    Patterns {
        /// Folder for split_patterns.json, patterns.md and patterns.csv.
        #[arg(long)]
        out: Option<PathBuf>,
        /// 2 or 3 (default: both).
        #[arg(long)]
        dim: Option<u32>,
        /// wendland_c4 or cubic_spline (default: both).
        #[arg(long)]
        kernel: Option<String>,
        /// One number of children, 2 to 16 (default: all).
        #[arg(long)]
        n: Option<usize>,
    },
    /// Write every kernel's WGSL (2-D and 3-D) and its SPIR-V, MSL, HLSL and GLSL translations.
    Shaders {
        /// Output folder (created if missing).
        #[arg(long, default_value = "shaders")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Every command runs on a rayon worker, so the CPU backend's loops split from it
    // instead of waking the pool from outside (backends/src/cpu/host_thread.rs).
    adasph::backends::cpu::on_worker_thread(|| run(cli))
}

fn run(cli: Cli) -> ExitCode {
    let result = match cli.command {
        None => run_command::run(run_command::RunOptions {
            scene: PathBuf::from(DEFAULT_SCENE),
            backend: BackendSelector::Cpu,
            out: None,
            set: vec!["particle_radius=0.03".into()],
            resume: None,
            quiet: false,
            profile: false,
        }),
        Some(Command::Run {
            scene,
            backend,
            out,
            set,
            resume,
            quiet,
            profile,
        }) => run_command::run(run_command::RunOptions {
            scene,
            backend,
            out,
            set,
            resume,
            quiet,
            profile,
        }),
        Some(Command::Info { scene, backend, set }) => info(&scene, backend, &set),
        Some(Command::Validate {
            quick,
            out,
            refs,
            backend,
            set,
            resolutions,
            cases,
        }) => validate(adasph::validate::Options {
            quick,
            out,
            refs,
            backend,
            set,
            resolutions,
            cases,
        }),
        Some(Command::Kernels) => {
            print_kernels();
            Ok(())
        }
        Some(Command::Shaders { out }) => write_shaders(&out),
        Some(Command::Stress { quick, out, scenes }) => stress(quick, out, scenes),
        Some(Command::Bench { quick, out }) => bench(quick, out),
        Some(Command::Patterns { out, dim, kernel, n }) => patterns(out, dim, kernel, n),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("adasph: {e}");
            ExitCode::FAILURE
        }
    }
}

fn stress(quick: bool, out: PathBuf, scenes: PathBuf) -> Result<(), String> {
    let options = adasph::stress::StressOptions { quick, out, scenes };
    let report = adasph::stress::run(&options, &mut std::io::stdout()).map_err(|e| e.to_string())?;
    let unstable = report.findings.iter().filter(|f| !f.stable).count();
    println!(
        "{} findings, {unstable} unstable; table in {}",
        report.findings.len(),
        options.out.join("stress.md").display()
    );
    Ok(())
}

fn bench(quick: bool, out: PathBuf) -> Result<(), String> {
    let options = adasph::bench::BenchOptions { quick, out };
    let report = adasph::bench::run(&options, &mut std::io::stdout()).map_err(|e| e.to_string())?;
    let failed = report.rows.iter().filter(|r| !r.ok()).count();
    println!(
        "{} configurations, {failed} failed; bench.csv, bench.md and pareto.png in {}",
        report.rows.len(),
        options.out.display()
    );
    Ok(())
}

fn patterns(out: Option<PathBuf>, dim: Option<u32>, kernel: Option<String>, n: Option<usize>) -> Result<(), String> {
    let mut options = adasph::patterns::PatternsOptions {
        out,
        n,
        ..Default::default()
    };
    if let Some(d) = dim {
        options.dims = vec![d];
    }
    if let Some(name) = kernel {
        let k = adasph_solvers::split_patterns::kernel_from_name(&name)
            .ok_or_else(|| format!("--kernel {name}: expected wendland_c4 or cubic_spline"))?;
        options.kernels = vec![k];
    }
    let report = adasph::patterns::run(&options, &mut std::io::stdout()).map_err(|e| e.to_string())?;
    println!(
        "{} patterns into {}; patterns.md and patterns.csv in {}",
        report.rows.len(),
        report.data_file.display(),
        report.table_folder.display()
    );
    Ok(())
}

fn validate(options: adasph::validate::Options) -> Result<(), String> {
    let summary = adasph::validate::run(&options, &mut std::io::stdout()).map_err(|e| e.to_string())?;
    if summary.passes() {
        Ok(())
    } else {
        let missed: Vec<&str> = summary.cases.iter().filter(|c| !c.passes).map(|c| c.name).collect();
        Err(format!("validation: {} missed its target", missed.join(", ")))
    }
}

fn info(scene: &std::path::Path, backend: BackendSelector, set: &[String]) -> Result<(), String> {
    let s = adasph_runtime::scene::Scene::load(scene, set).map_err(|e| e.to_string())?;
    let sim = adasph_solvers::simulation::Simulation::new(s, backend).map_err(|e| e.to_string())?;
    println!(
        "scene {}: {} fluid particles, {} boundary particles",
        scene.display(),
        sim.particles(),
        sim.boundary_particles()
    );
    for (module, kernels) in sim.modules() {
        println!(
            "module {module}: {}",
            kernels.iter().map(|k| k.name).collect::<Vec<_>>().join(", ")
        );
    }
    println!("{}", sim.memory_report());
    Ok(())
}

fn print_kernels() {
    for k in adasph_solvers::kernels() {
        let names = |f: &dyn Fn(&adasph_runtime::ParamMeta) -> bool| {
            k.params
                .iter()
                .filter(|p| f(p))
                .map(|p| p.name)
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!("{} ({})", k.name, k.source);
        println!("  read at i:     {}", names(&|p| p.read_at_i));
        println!("  read at other: {}", names(&|p| p.read_at_other));
        println!("  written:       {}", names(&|p| p.written));
        println!(
            "  parameters:    {}",
            names(&|p| p.kind == adasph_runtime::ParamKind::Param)
        );
        if let Some(r) = k.reduce {
            println!("  reduction:     {:?} of {}", r.op, r.ty.dsl_name());
        }
        if !k.neighbor_sets.is_empty() {
            let sets: Vec<&str> = k.neighbor_sets.iter().map(|s| s.unwrap_or("own")).collect();
            println!("  neighbours:    {}", sets.join(", "));
        }
    }
}

fn write_shaders(out: &std::path::Path) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut count = 0;
    for k in adasph_solvers::kernels() {
        for dim in [2u32, 3] {
            let wgsl = wgsl_module::assemble(k, dim, SphKernelKind::WendlandC4);
            let t = shader_translate::translate(&wgsl).map_err(|e| format!("kernel `{}` ({dim}-D): {e}", k.name))?;
            let stem = format!("{}_{}d", k.name, dim);
            let files: [(&str, Vec<u8>); 5] = [
                ("wgsl", wgsl.into_bytes()),
                ("spv", shader_translate::spirv_bytes(&t.spirv)),
                ("metal", t.msl.into_bytes()),
                ("hlsl", t.hlsl.into_bytes()),
                ("comp.glsl", t.glsl.into_bytes()),
            ];
            for (ext, bytes) in files {
                let path = out.join(format!("{stem}.{ext}"));
                std::fs::write(&path, bytes).map_err(|e| format!("{}: {e}", path.display()))?;
                count += 1;
            }
        }
    }
    println!("wrote {count} files to {}", out.display());
    Ok(())
}
