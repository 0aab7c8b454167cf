//! The `adasph` command line.

use adasph_backends::shader_translate;
use adasph_runtime::{SphKernelKind, wgsl_module};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "adasph", version, about = "Spatially adaptive incompressible SPH")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List every kernel with its data flow (fields read at i, at neighbours, written).
    Kernels,
    /// Write every kernel's WGSL (2-D and 3-D) and its SPIR-V, MSL, HLSL and GLSL translations.
    Shaders {
        /// Output folder (created if missing).
        #[arg(long, default_value = "shaders")]
        out: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Kernels => {
            print_kernels();
            Ok(())
        }
        Command::Shaders { out } => write_shaders(&out),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("adasph: {e}");
            ExitCode::FAILURE
        }
    }
}

fn print_kernels() {
    for k in adasph_solvers::kernels() {
        let names = |f: &dyn Fn(&adasph_runtime::ParamMeta) -> bool| {
            k.params.iter().filter(|p| f(p)).map(|p| p.name).collect::<Vec<_>>().join(", ")
        };
        println!("{} ({})", k.name, k.source);
        println!("  read at i:     {}", names(&|p| p.read_at_i));
        println!("  read at other: {}", names(&|p| p.read_at_other));
        println!("  written:       {}", names(&|p| p.written));
        println!("  parameters:    {}", names(&|p| p.kind == adasph_runtime::ParamKind::Param));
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
