//! The generated CPU density kernel (`#[kernel] density`, launched through the `Backend`
//! trait on `cpu` and `cpu-f64`) against a hand-written rayon loop of the same formula over
//! the same CSR neighbour list and the same sorted particle arrays.
//!
//! 3-D, 100,000 particles on a jittered lattice (spacing dx, jitter +-0.1 dx per axis),
//! support radius h = 2 dx, m = rho0 dx^3. The neighbour list is built once beforehand with
//! `NeighborSearch`. Run with `cargo bench -p adasph-solvers --bench density`; each case
//! prints one `density-bench:` line with the median of the measured samples.

use adasph_backends::create_backend;
use adasph_runtime::{
    Backend, BackendSelector, ElemType, FieldPlan, HostData, KernelLaunch, NeighborBuffers, ParticleSet, SVec, Scalar,
    SphKernelFn, WendlandC4,
};
use adasph_solvers::density::density;
use adasph_solvers::neighbors::NeighborSearch;
use criterion::{Criterion, criterion_group, criterion_main};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use std::cell::RefCell;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// Lattice cells per axis: 50 x 50 x 40 = 100,000 particles.
const CELLS: [usize; 3] = [50, 50, 40];
const DX: f64 = 0.02;
const RHO0: f64 = 1000.0;
/// Support radius in units of dx.
const H_OVER_DX: f64 = 2.0;
const JITTER: f64 = 0.1;
const SAMPLES: usize = 10;
/// Alternating generated / hand-written runs after criterion's measurement: their ratio of
/// medians is robust against load on the machine that drifts between two criterion runs.
const INTERLEAVED_ROUNDS: usize = 20;
/// Particles per rayon task of the hand-written loop (the CPU backend's chunk is 256 too).
const CHUNK: usize = 256;

/// Positions (flattened, 3 per particle) of the jittered lattice.
fn jittered_lattice() -> Vec<f64> {
    let mut rng = SmallRng::seed_from_u64(42);
    let n: usize = CELLS.iter().product();
    let mut x = Vec::with_capacity(3 * n);
    for k in 0..CELLS[2] {
        for j in 0..CELLS[1] {
            for i in 0..CELLS[0] {
                for c in [i, j, k] {
                    x.push((c as f64 + 0.5 + JITTER * (2.0 * rng.random::<f64>() - 1.0)) * DX);
                }
            }
        }
    }
    x
}

fn domain_hi() -> [f64; 3] {
    [CELLS[0] as f64 * DX, CELLS[1] as f64 * DX, CELLS[2] as f64 * DX]
}

/// The sorted particle arrays and the neighbour list, in plain vectors.
struct Plain<S> {
    x: Vec<[S; 3]>,
    h: Vec<S>,
    m: Vec<S>,
    offsets: Vec<u32>,
    list: Vec<u32>,
}

/// What an engineer would write by hand: rho_i = sum_j m_j W(x_i - x_j, (h_i + h_j) / 2),
/// chunks of particles in parallel, safe indexing.
fn hand_density<S: Scalar>(p: &Plain<S>, rho: &mut [S]) {
    let half = S::from_f64(0.5);
    let (x, h, m, offsets, list) = (&p.x[..], &p.h[..], &p.m[..], &p.offsets[..], &p.list[..]);
    rho.par_chunks_mut(CHUNK).enumerate().for_each(|(c, out)| {
        for (k, r) in out.iter_mut().enumerate() {
            let i = c * CHUNK + k;
            let xi = SVec(x[i]);
            let hi = h[i];
            let mut sum = S::ZERO;
            for &j in &list[offsets[i] as usize..offsets[i + 1] as usize] {
                let j = j as usize;
                sum += m[j] * WendlandC4::w::<S, 3>(xi - SVec(x[j]), half * (hi + h[j]));
            }
            *r = sum;
        }
    });
}

/// A benchmark's per-iteration times (one per criterion sample) and their median.
#[derive(Default)]
struct Samples(RefCell<Vec<f64>>);

impl Samples {
    fn record(&self, iters: u64, elapsed: Duration) {
        self.0.borrow_mut().push(elapsed.as_secs_f64() / iters as f64);
    }
    /// The median over the last `SAMPLES` records (criterion's measurement samples; the
    /// earlier ones are its warm-up); `None` when criterion's filter skipped the benchmark.
    fn median(&self) -> Option<f64> {
        let v = self.0.borrow();
        (!v.is_empty()).then(|| median(v[v.len().saturating_sub(SAMPLES)..].to_vec()))
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The 1-minute load average (the machine is shared; figures under load are slower).
fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".to_string())
}

fn time_once(f: impl FnOnce()) -> f64 {
    let t = Instant::now();
    f();
    t.elapsed().as_secs_f64()
}

fn to_s<S: Scalar>(v: &[f64]) -> Vec<S> {
    v.iter().map(|&a| S::from_f64(a)).collect()
}

fn download_real(b: &mut dyn Backend, set: &ParticleSet, name: &str) -> Vec<f64> {
    set.download(b, name).unwrap().as_real().unwrap().to_vec()
}

fn download_u32(b: &mut dyn Backend, id: adasph_runtime::BufferId) -> Vec<u32> {
    b.download(id).unwrap().as_u32().unwrap().to_vec()
}

fn bench_backend<S: Scalar>(c: &mut Criterion, sel: BackendSelector) {
    let mut backend = create_backend(sel, 3).expect("CPU backend");
    let b = backend.as_mut();
    let x = jittered_lattice();
    let n = x.len() / 3;
    let h = vec![H_OVER_DX * DX; n];
    let m = vec![RHO0 * DX.powi(3); n];

    let mut plan = FieldPlan::new("fluid");
    plan.add_module("density", &[&density]).unwrap();
    plan.initialise("x", ElemType::Vec).unwrap();
    plan.initialise("h", ElemType::Real).unwrap();
    plan.initialise("m", ElemType::Real).unwrap();
    plan.validate().unwrap();
    let mut set = ParticleSet::allocate(b, &plan, n).unwrap();
    set.upload(b, "x", &HostData::Vec(x)).unwrap();
    set.upload(b, "h", &HostData::Real(h)).unwrap();
    set.upload(b, "m", &HostData::Real(m)).unwrap();
    let mut search = NeighborSearch::new(3, [0.0; 3], domain_hi());
    let nb: NeighborBuffers = search.update(b, &mut set).unwrap();
    let pairs = search.stats().pairs;

    // The same (sorted) arrays and list, in plain vectors.
    let xs = download_real(b, &set, "x");
    let plain = Plain::<S> {
        x: xs
            .chunks(3)
            .map(|p| [S::from_f64(p[0]), S::from_f64(p[1]), S::from_f64(p[2])])
            .collect(),
        h: to_s(&download_real(b, &set, "h")),
        m: to_s(&download_real(b, &set, "m")),
        offsets: download_u32(b, nb.offsets),
        list: download_u32(b, nb.list),
    };

    let launch = KernelLaunch::new(&density, &set).neighbors(None, nb);
    let generated = Samples::default();
    let hand = Samples::default();
    let mut rho_hand = vec![S::ZERO; n];
    {
        let mut group = c.benchmark_group(format!("density/{sel}"));
        group
            .sample_size(SAMPLES)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(3));
        group.bench_function("generated", |bench| {
            bench.iter_custom(|iters| {
                let t = Instant::now();
                for _ in 0..iters {
                    black_box(launch.run(b).unwrap());
                }
                let e = t.elapsed();
                generated.record(iters, e);
                e
            })
        });
        group.bench_function("hand-written", |bench| {
            bench.iter_custom(|iters| {
                let t = Instant::now();
                for _ in 0..iters {
                    hand_density(black_box(&plain), &mut rho_hand);
                    black_box(&rho_hand);
                }
                let e = t.elapsed();
                hand.record(iters, e);
                e
            })
        });
        group.finish();
    }

    let (Some(tg), Some(th)) = (generated.median(), hand.median()) else {
        search.release(b);
        set.free(b);
        return;
    };
    let (mut ig, mut ih) = (Vec::new(), Vec::new());
    for _ in 0..INTERLEAVED_ROUNDS {
        ig.push(time_once(|| {
            black_box(launch.run(b).unwrap());
        }));
        ih.push(time_once(|| hand_density(black_box(&plain), &mut rho_hand)));
    }
    let (ig, ih) = (median(ig), median(ih));

    // Both compute the same numbers; interior particles (farther than h from every wall)
    // show the summation's accuracy at this resolution (h = 2 dx is few neighbours).
    let rho_gen = download_real(b, &set, "rho");
    let max_diff = rho_gen
        .iter()
        .zip(&rho_hand)
        .map(|(g, h)| (g - h.to_f64()).abs())
        .fold(0.0, f64::max);
    let hi = domain_hi();
    let reach = H_OVER_DX * DX;
    let interior: Vec<f64> = rho_gen
        .iter()
        .zip(xs.chunks(3))
        .filter(|(_, p)| (0..3).all(|k| p[k] > reach && p[k] < hi[k] - reach))
        .map(|(r, _)| r / RHO0)
        .collect();
    let mean = interior.iter().sum::<f64>() / interior.len() as f64;
    let max_err = interior.iter().map(|r| (r - 1.0).abs()).fold(0.0, f64::max);

    println!(
        "density-bench: backend={sel} n={n} pairs/particle={:.2} generated_median_ms={:.3} hand_median_ms={:.3} \
         ratio={:.3} interleaved: generated_ms={:.3} hand_ms={:.3} ratio={:.3} \
         max|rho_gen-rho_hand|/rho0={:.1e} interior_mean_rho/rho0={:.5} interior_max|rho/rho0-1|={:.2e} \
         rayon_threads={} loadavg={}",
        pairs as f64 / n as f64,
        tg * 1e3,
        th * 1e3,
        tg / th,
        ig * 1e3,
        ih * 1e3,
        ig / ih,
        max_diff / RHO0,
        mean,
        max_err,
        rayon::current_num_threads(),
        loadavg(),
    );
    search.release(b);
    set.free(b);
}

fn density_benches(c: &mut Criterion) {
    bench_backend::<f32>(c, BackendSelector::Cpu);
    bench_backend::<f64>(c, BackendSelector::CpuF64);
}

criterion_group!(benches, density_benches);
criterion_main!(benches);
