//! One kernel source, three backends: a scheme written once in the DSL runs as a rayon loop
//! (f64 and f32) and as a WGSL compute kernel, over the same particles and the same
//! neighbour order, and the results agree to f32 rounding.
//!
//! cargo run --release --example backends_agree

use adasph::prelude::*;
use adasph::runtime::ReduceValue;
use std::time::Instant;

/// Tait equation of state (Becker & Teschner 2007, eq. 6 with gamma = 7), clamped at zero.
#[func]
fn tait_pressure(rho: Real, rho0: Real, stiffness: Real) -> Real {
    let ratio = rho / rho0;
    let r2 = ratio * ratio;
    let r7 = r2 * r2 * r2 * ratio;
    max(stiffness * (r7 - 1.0), 0.0)
}

/// p_i from rho_i.
#[kernel]
fn pressure(rho: Field<Real>, rho0: Param<Real>, stiffness: Param<Real>, p: Out<Real>) {
    p[i] = tait_pressure(rho[i], rho0, stiffness);
}

/// The symmetric pressure acceleration a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W_ij.
#[kernel]
fn pressure_acceleration(x: Field<Vec>, m: Field<Real>, h: Field<Real>, rho: Field<Real>, p: Field<Real>, a: Out<Vec>) {
    let mut acc = vec_zero();
    for j in neighbors() {
        let hij = 0.5 * (h[i] + h[j]);
        acc -= m[j] * (p[i] / (rho[i] * rho[i]) + p[j] / (rho[j] * rho[j])) * grad_w(x[i] - x[j], hij);
    }
    a[i] = acc;
}

/// The largest acceleration magnitude.
#[kernel(reduce = max)]
fn max_acceleration(a: Field<Vec>) -> Real {
    length(a[i])
}

/// One backend's results: its selector, densities and accelerations (flattened).
struct Run {
    selector: BackendSelector,
    rho: Vec<f64>,
    a: Vec<f64>,
}

const N_AXIS: usize = 24;
const DX: f64 = 0.02;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // A jittered block of water: N_AXIS^3 particles, spacing DX, support 2 DX.
    let n = N_AXIS.pow(3);
    let mut x = Vec::with_capacity(3 * n);
    for k in 0..n {
        let (a, b, c) = (k % N_AXIS, (k / N_AXIS) % N_AXIS, k / (N_AXIS * N_AXIS));
        let jitter = |s: usize| 0.1 * DX * (((k * 7919 + s * 104729) % 1000) as f64 / 1000.0 - 0.5);
        x.extend([
            a as f64 * DX + jitter(0),
            b as f64 * DX + jitter(1),
            c as f64 * DX + jitter(2),
        ]);
    }
    let rho0 = 1000.0;
    let h = vec![2.0 * DX; n];
    let m = vec![rho0 * DX.powi(3); n];

    let mut plan = FieldPlan::new("fluid");
    for (name, ty) in [("x", ElemType::Vec), ("h", ElemType::Real), ("m", ElemType::Real)] {
        plan.initialise(name, ty)?;
    }
    plan.add_module(
        "example",
        &[
            &adasph::solvers::density::density,
            &pressure,
            &pressure_acceleration,
            &max_acceleration,
        ],
    )?;
    plan.validate()?;

    // Sort the particles and build the neighbour list once, on the f64 reference backend.
    let mut reference = create_backend(BackendSelector::CpuF64, 3)?;
    let mut set = ParticleSet::allocate(reference.as_mut(), &plan, n)?;
    set.upload(reference.as_mut(), "x", &HostData::Vec(x))?;
    set.upload(reference.as_mut(), "h", &HostData::Real(h))?;
    set.upload(reference.as_mut(), "m", &HostData::Real(m))?;
    let lo = [-0.1; 3];
    let hi = [N_AXIS as f64 * DX + 0.1; 3];
    let mut search = NeighborSearch::new(3, lo, hi);
    let nb = search.update(reference.as_mut(), &mut set)?;
    let sorted: Vec<(&str, HostData)> = ["x", "h", "m"]
        .iter()
        .map(|f| Ok((*f, set.download(reference.as_mut(), f)?)))
        .collect::<Result<_, RuntimeError>>()?;
    // The search's buffers have spare capacity: keep the n + 1 offsets and the pairs.
    let pairs = search.stats().pairs;
    let offsets = HostData::U32(reference.download(nb.offsets)?.as_u32().unwrap_or_default()[..n + 1].to_vec());
    let list = HostData::U32(reference.download(nb.list)?.as_u32().unwrap_or_default()[..pairs].to_vec());
    println!(
        "{} particles, {} neighbour pairs ({:.1} per particle)",
        n,
        pairs,
        pairs as f64 / n as f64
    );
    println!("{}", plan.memory_report(n, 4, 3));

    let mut results: Vec<Run> = Vec::new();
    for sel in BackendSelector::ALL {
        let mut backend = match create_backend(sel, 3) {
            Ok(b) => b,
            Err(e) => {
                println!("{sel}: skipped ({e})");
                continue;
            }
        };
        let b = backend.as_mut();
        let set = ParticleSet::allocate(b, &plan, n)?;
        for (name, data) in &sorted {
            set.upload(b, name, data)?;
        }
        let nb = NeighborBuffers {
            offsets: b.alloc(ElemType::U32, n + 1)?,
            list: b.alloc(ElemType::U32, pairs)?,
        };
        b.upload(nb.offsets, &offsets)?;
        b.upload(nb.list, &list)?;

        let start = Instant::now();
        KernelLaunch::new(&adasph::solvers::density::density, &set)
            .neighbors(None, nb)
            .run(b)?;
        KernelLaunch::new(&pressure, &set)
            .real("rho0", rho0)
            .real("stiffness", 1.0e5)
            .run(b)?;
        KernelLaunch::new(&pressure_acceleration, &set)
            .neighbors(None, nb)
            .run(b)?;
        let a_max = match KernelLaunch::new(&max_acceleration, &set).run(b)? {
            ReduceValue::Real(v) => v,
            other => return Err(format!("unexpected reduction {other:?}").into()),
        };
        let elapsed = start.elapsed();
        let rho = set.download(b, "rho")?.as_real().unwrap_or_default().to_vec();
        let a = set.download(b, "a")?.as_real().unwrap_or_default().to_vec();
        println!(
            "{sel:>7}: {:<40} 4 kernels in {:>8.2} ms, max |a| = {a_max:.6}",
            b.device_name(),
            elapsed.as_secs_f64() * 1e3
        );
        results.push(Run { selector: sel, rho, a });
    }

    // Agreement: every backend against f64, and GPU against CPU f32.
    let deviation = |u: &[f64], v: &[f64], scale: f64| {
        u.iter()
            .zip(v)
            .map(|(a, b)| (a - b).abs() / scale)
            .fold(0.0f64, f64::max)
    };
    let scale_of = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let reference = &results[0];
    let (rho_scale, a_scale) = (scale_of(&reference.rho), scale_of(&reference.a));
    for r in &results[1..] {
        println!(
            "{:>7} vs cpu-f64: density {:.2e}, acceleration {:.2e} (relative to the largest value)",
            r.selector,
            deviation(&r.rho, &reference.rho, rho_scale),
            deviation(&r.a, &reference.a, a_scale)
        );
    }
    if let [_, cpu, gpu] = &results[..] {
        println!(
            "    gpu vs cpu:     density {:.2e}, acceleration {:.2e}",
            deviation(&gpu.rho, &cpu.rho, rho_scale),
            deviation(&gpu.a, &cpu.a, a_scale)
        );
    }
    Ok(())
}
