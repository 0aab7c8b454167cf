//! Neighbour-search build time per particle: `NeighborSearch::update` (support reduction,
//! Morton sort of the set, cells, hash table, counting pass, scan, list pass) on `cpu` and
//! on `gpu` (whatever adapter wgpu finds; on a machine without a GPU that is Mesa's
//! lavapipe, a CPU emulation of Vulkan, so its figures are not GPU speeds).
//!
//! 3-D, 10,000 and 100,000 particles on a jittered lattice (spacing dx, jitter +-0.1 dx per
//! axis), support radius h = 2 dx. Every measured update starts from the order the previous
//! one left (the steady state of a simulation, where particles move little per step); the
//! update ends with a 4-byte readback so that the GPU's queued work is included. Run with
//! `cargo bench -p adasph-solvers --bench neighbor_search`; each case prints one
//! `neighbor-bench:` line with the median of the measured samples.
//!
//! Supports spread 1:10 (`spread_benches`): a fine jittered lattice (spacing dx, h = 2 dx)
//! beside a coarse one (spacing 10 dx, h = 20 dx), 3-D, on `cpu`: the single-level search
//! (cells of max h) against `MultiLevelSearch` (Winchenbach & Kolb 2019), one
//! `neighbor-spread-bench:` line each.

use adasph_backends::{create_backend, test_backend};
use adasph_runtime::{Backend, BackendSelector, BufferId, ElemType, FieldPlan, HostData, ParticleSet};
use adasph_solvers::neighbors::{CellGrid, CellStructure, MultiLevelSearch, NeighborList, NeighborSearch};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::cell::RefCell;
use std::hint::black_box;
use std::time::{Duration, Instant};

const DX: f64 = 0.02;
const H_OVER_DX: f64 = 2.0;
const JITTER: f64 = 0.1;
const SAMPLES: usize = 10;
/// Repetitions of the (unmeasured by criterion) phase breakdown.
const PHASE_REPS: usize = 5;

/// Lattice cells per axis for about `n` particles: 10,000 = 25 x 20 x 20, 100,000 = 50 x 50 x 40.
fn cells_for(n: usize) -> [usize; 3] {
    match n {
        10_000 => [25, 20, 20],
        100_000 => [50, 50, 40],
        _ => {
            let a = (n as f64).cbrt().round() as usize;
            [a, a, a]
        }
    }
}

/// Positions (flattened, 3 per particle) of the jittered lattice, in lattice order.
fn jittered_lattice(cells: [usize; 3]) -> Vec<f64> {
    let mut rng = SmallRng::seed_from_u64(42);
    let mut x = Vec::with_capacity(3 * cells.iter().product::<usize>());
    for k in 0..cells[2] {
        for j in 0..cells[1] {
            for i in 0..cells[0] {
                for c in [i, j, k] {
                    x.push((c as f64 + 0.5 + JITTER * (2.0 * rng.random::<f64>() - 1.0)) * DX);
                }
            }
        }
    }
    x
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

/// Wait for everything queued so far (a no-op cost on the CPU backend).
fn sync(b: &mut dyn Backend, probe: BufferId) {
    black_box(b.download(probe).unwrap());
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

/// The two halves of an update timed apart (median of `PHASE_REPS`, seconds): the cell
/// structure (cell keys, sort by key, gather of every field, cells, hash table) and the
/// neighbour list (counting pass, scan, list pass), on the already sorted set.
fn phases(b: &mut dyn Backend, set: &mut ParticleSet, probe: BufferId, lo: [f64; 3], hi: [f64; 3]) -> (f64, f64) {
    let grid = CellGrid::new(3, lo, hi, H_OVER_DX * DX).unwrap();
    let mut cells = CellStructure::new();
    let mut list = NeighborList::new();
    let (mut tc, mut tl) = (Vec::new(), Vec::new());
    for _ in 0..PHASE_REPS {
        let t = Instant::now();
        cells.build(b, set, grid).unwrap();
        sync(b, probe);
        tc.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        black_box(list.build(b, set, &cells).unwrap());
        sync(b, probe);
        tl.push(t.elapsed().as_secs_f64());
    }
    cells.release(b);
    list.release(b);
    (median(tc), median(tl))
}

/// The 1-minute load average (the machine is shared; figures under load are slower).
fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "?".to_string())
}

fn bench_case(c: &mut Criterion, sel: BackendSelector, mut backend: Box<dyn Backend>, n: usize) {
    let b = backend.as_mut();
    let cells = cells_for(n);
    let x = jittered_lattice(cells);
    let n = x.len() / 3;
    let hi = [cells[0] as f64 * DX, cells[1] as f64 * DX, cells[2] as f64 * DX];

    let mut plan = FieldPlan::new("fluid");
    plan.initialise("x", ElemType::Vec).unwrap();
    plan.initialise("h", ElemType::Real).unwrap();
    let mut set = ParticleSet::allocate(b, &plan, n).unwrap();
    set.upload(b, "x", &HostData::Vec(x)).unwrap();
    set.upload(b, "h", &HostData::Real(vec![H_OVER_DX * DX; n])).unwrap();
    let probe = b.alloc(ElemType::U32, 1).unwrap();
    let mut search = NeighborSearch::new(3, [0.0; 3], hi);
    // The first update (lattice order -> Morton order) allocates the search's buffers and,
    // on the GPU, builds the pipelines; it is not measured.
    let t0 = Instant::now();
    search.update(b, &mut set).unwrap();
    sync(b, probe);
    let first = t0.elapsed().as_secs_f64();

    let samples = Samples::default();
    {
        let mut group = c.benchmark_group(format!("neighbor_search/{sel}"));
        group
            .sample_size(SAMPLES)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(if sel == BackendSelector::Gpu { 5 } else { 3 }));
        group.bench_function(format!("{n}"), |bench| {
            bench.iter_custom(|iters| {
                let t = Instant::now();
                for _ in 0..iters {
                    black_box(search.update(b, &mut set).unwrap());
                    sync(b, probe);
                }
                let e = t.elapsed();
                samples.record(iters, e);
                e
            })
        });
        group.finish();
    }
    if let Some(t) = samples.median() {
        let stats = search.stats();
        let (t_cells, t_list) = phases(b, &mut set, probe, [0.0; 3], hi);
        println!(
            "neighbor-bench: backend={sel} device=\"{}\" n={n} pairs/particle={:.2} cells={} median_ms={:.3} \
             ns/particle={:.1} (cell structure incl. sort {:.1} + neighbour list {:.1} ns/particle) \
             first_update_ms={:.1} loadavg={}",
            b.device_name(),
            stats.pairs as f64 / n as f64,
            stats.occupied_cells,
            t * 1e3,
            t * 1e9 / n as f64,
            t_cells * 1e9 / n as f64,
            t_list * 1e9 / n as f64,
            first * 1e3,
            loadavg(),
        );
    }
    search.release(b);
    b.free(probe);
    set.free(b);
}

fn neighbor_benches(c: &mut Criterion) {
    for n in [10_000, 100_000] {
        bench_case(
            c,
            BackendSelector::Cpu,
            create_backend(BackendSelector::Cpu, 3).unwrap(),
            n,
        );
    }
    for n in [10_000, 100_000] {
        match test_backend(BackendSelector::Gpu, 3) {
            Some(gpu) => bench_case(c, BackendSelector::Gpu, gpu, n),
            None => println!("neighbor-bench: backend=gpu n={n} skipped: no GPU adapter"),
        }
    }
}

/// A fine jittered lattice of `fine` cells per axis (spacing DX, h = 2 DX) in [0, fine DX]^3
/// and a coarse one (spacing 10 DX, h = 20 DX) beside it along x, twice as long.
fn fine_beside_coarse(fine: usize) -> (Vec<f64>, Vec<f64>, [f64; 3]) {
    let mut x = jittered_lattice([fine; 3]);
    let n_fine = x.len() / 3;
    let coarse = fine / 10;
    let side = fine as f64 * DX;
    for p in jittered_lattice([2 * coarse, coarse, coarse]).chunks(3) {
        x.extend_from_slice(&[side + 10.0 * p[0], 10.0 * p[1], 10.0 * p[2]]);
    }
    let n = x.len() / 3;
    let h = (0..n)
        .map(|p| H_OVER_DX * DX * if p < n_fine { 1.0 } else { 10.0 })
        .collect();
    (x, h, [3.0 * side, side, side])
}

/// The update of either search on the 1:10 configuration, measured like `bench_case`.
fn spread_case(c: &mut Criterion, multi: bool, fine: usize) {
    let mut backend = create_backend(BackendSelector::Cpu, 3).unwrap();
    let b = backend.as_mut();
    let (x, h, hi) = fine_beside_coarse(fine);
    let n = h.len();
    let mut plan = FieldPlan::new("fluid");
    plan.initialise("x", ElemType::Vec).unwrap();
    plan.initialise("h", ElemType::Real).unwrap();
    let mut set = ParticleSet::allocate(b, &plan, n).unwrap();
    set.upload(b, "x", &HostData::Vec(x)).unwrap();
    set.upload(b, "h", &HostData::Real(h)).unwrap();
    let mut single = NeighborSearch::new(3, [0.0; 3], hi);
    let mut multilevel = MultiLevelSearch::new(3, [0.0; 3], hi);
    let mut update = |b: &mut dyn Backend, set: &mut ParticleSet| {
        if multi {
            multilevel.update(b, set).unwrap()
        } else {
            single.update(b, set).unwrap()
        }
    };
    update(b, &mut set);
    let samples = Samples::default();
    let name = if multi { "multi-level" } else { "single-level" };
    {
        let mut group = c.benchmark_group("neighbor_search_spread_1_10/cpu");
        group
            .sample_size(SAMPLES)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(3));
        group.bench_function(format!("{name}/{n}"), |bench| {
            bench.iter_custom(|iters| {
                let t = Instant::now();
                for _ in 0..iters {
                    black_box(update(b, &mut set));
                }
                let e = t.elapsed();
                samples.record(iters, e);
                e
            })
        });
        group.finish();
    }
    if let Some(t) = samples.median() {
        let pairs = if multi {
            multilevel.stats().pairs
        } else {
            single.stats().pairs
        };
        println!(
            "neighbor-spread-bench: search={name} backend=cpu n={n} pairs/particle={:.2} median_ms={:.3} ns/particle={:.1} loadavg={}",
            pairs as f64 / n as f64,
            t * 1e3,
            t * 1e9 / n as f64,
            loadavg(),
        );
    }
    single.release(b);
    multilevel.release(b);
    set.free(b);
}

fn spread_benches(c: &mut Criterion) {
    for multi in [false, true] {
        spread_case(c, multi, 20);
    }
}

criterion_group!(benches, neighbor_benches, spread_benches);
criterion_main!(benches);
