//! The comparison of regular and optimised patterns: patterns.csv and patterns.md.

use adasph_runtime::SphKernelKind;
use adasph_solvers::split_patterns::kernel_name;
use std::fmt::Write;

/// One split: the lattice density errors of both patterns.
#[derive(Clone, Debug)]
pub struct PatternRow {
    pub dim: u32,
    pub kernel: SphKernelKind,
    pub n: usize,
    pub regular_mean: f64,
    pub regular_max: f64,
    pub optimised_mean: f64,
    pub optimised_max: f64,
    /// The start the optimised pattern came from (starts.rs order) and its LM iterations.
    pub best_start: usize,
    pub iterations: usize,
    pub seconds: f64,
}

pub const CSV_HEADER: &str = "dim,kernel,n,regular_mean_abs_error,regular_max_abs_error,optimised_mean_abs_error,optimised_max_abs_error,best_start,iterations,seconds";

pub fn csv(rows: &[PatternRow]) -> String {
    let mut s = format!("{CSV_HEADER}\n");
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{:.6e},{:.6e},{:.6e},{:.6e},{},{},{:.2}",
            r.dim,
            kernel_name(r.kernel),
            r.n,
            r.regular_mean,
            r.regular_max,
            r.optimised_mean,
            r.optimised_max,
            r.best_start,
            r.iterations,
            r.seconds
        );
    }
    s
}

/// One table per (dim, kernel), errors in percent.
pub fn markdown(rows: &[PatternRow], support_factor: f64) -> String {
    let mut s = String::from("# Split patterns: lattice density error after one split\n\n");
    let _ = writeln!(
        s,
        "|e| = |rho/rho0 - 1| at the children and the lattice particles they reach, support factor \
         {support_factor}, in percent (docs/split_patterns.md).\n"
    );
    let mut groups: Vec<(u32, SphKernelKind)> = Vec::new();
    for r in rows {
        if !groups.contains(&(r.dim, r.kernel)) {
            groups.push((r.dim, r.kernel));
        }
    }
    for (dim, kernel) in groups {
        let _ = writeln!(s, "## {dim}-D, {}\n", kernel_name(kernel));
        s.push_str("| n | regular mean | regular max | optimised mean | optimised max |\n");
        s.push_str("|---:|---:|---:|---:|---:|\n");
        for r in rows.iter().filter(|r| r.dim == dim && r.kernel == kernel) {
            let _ = writeln!(
                s,
                "| {} | {:.3} | {:.3} | {:.3} | {:.3} |",
                r.n,
                100.0 * r.regular_mean,
                100.0 * r.regular_max,
                100.0 * r.optimised_mean,
                100.0 * r.optimised_max
            );
        }
        s.push('\n');
    }
    s
}
