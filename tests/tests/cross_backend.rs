//! Every kernel of the project on every backend: one body per test, instantiated for
//! `cpu-f64`, `cpu` and `gpu` by `cross_backend!` (tests/src/lib.rs).
//!
//! - Floating-point kernels run over the same particles and the same neighbour list (built
//!   once on `cpu-f64` and uploaded unchanged), so every backend sums in the same order:
//!   GPU and CPU f32 agree within 1e-5 relative (1e-6 absolute near zero), CPU f32 and CPU
//!   f64 within the f32 bound each output states (`positive_sum_bound` for the density).
//! - The neighbour-search kernels run on particles of an exact binary grid (`EXACT_UNIT`),
//!   where every backend must produce the same integers: keys, run marks, cell tables,
//!   hashes, buckets, counts and lists are compared exactly, and also against host-side
//!   computations written here.
//! - The density of a lattice's interior particles is checked on every backend against
//!   rho0 dx^d sum_k W(|k| dx, H), with W written here from Dehnen & Aly's Table 1.
//!
//! Run with `--nocapture` to see the adapter and the largest deviations.

use adasph_runtime::{
    Backend, BufferId, ElemType, HostData, KernelLaunch, NeighborBuffers, ParamValue, ParticleSet, SphKernelKind,
};
use adasph_solvers::density::density;
use adasph_solvers::neighbors::cell_structure::{EMPTY_BUCKET, hash_cells, mark_runs, write_buckets, write_cells};
use adasph_solvers::neighbors::grid::{cell_keys, max_support};
use adasph_solvers::neighbors::neighbor_list::neighbor_pass;
use adasph_solvers::neighbors::{CellGrid, NeighborSearch};
use adasph_tests::{
    NeighborFixture, Outputs, Particles, Rng, Tolerance, cross_backend, download_real, download_u32, lattice,
    lattice_sum, make_set, neighbors_on_cpu_f64, positive_sum_bound, random_exact_particles, reference_w_integral,
};

const SPH_KINDS: [SphKernelKind; 2] = [SphKernelKind::WendlandC4, SphKernelKind::CubicSpline];
const RHO0: f64 = 1000.0;

/// Allowed deviation of an interior lattice particle's density from rho0 dx^d sum W.
const LATTICE_DENSITY_TOLERANCE: f64 = 0.005;

/// Run the density kernel over the fixture's particles with the fixture's neighbour list.
fn run_density(backend: &mut dyn Backend, fx: &NeighborFixture) -> Vec<f64> {
    let p = &fx.particles;
    let set = make_set(
        backend,
        "fluid",
        &[
            ("x", HostData::Vec(p.x.clone())),
            ("m", HostData::Real(p.m.clone())),
            ("h", HostData::Real(p.h.clone())),
            ("rho", HostData::Real(vec![0.0; p.len()])),
        ],
    );
    let nb = fx.upload_list(backend);
    KernelLaunch::new(&density, &set).neighbors(None, nb).run(backend).unwrap();
    let rho = set.download(backend, "rho").unwrap().as_real().unwrap().to_vec();
    backend.free(nb.offsets);
    backend.free(nb.list);
    set.free(backend);
    rho
}

#[test]
fn reference_kernels_are_normalised() {
    // The test's own W (not the project's) integrates to 1: its constants are right.
    for kind in SPH_KINDS {
        for dim in [2, 3] {
            let integral = reference_w_integral(kind, dim);
            eprintln!("reference {kind:?} {dim}-D: integral of W = {integral:.12}");
            assert!((integral - 1.0).abs() < 1e-9, "{kind:?} {dim}-D: integral {integral}");
        }
    }
}

cross_backend!(density_on_a_lattice, |backend: &mut dyn Backend, dim| -> Outputs {
    let mut out = Outputs::new();
    let dx = 1.0 / 32.0;
    let per_axis = if dim == 2 { 48 } else { 14 };
    for kind in SPH_KINDS {
        // H = 2 dx and H = 3 dx (Wendland C4 with eta = H / (2.2 dx) = 0.9 and 1.36).
        for ratio in [2u32, 3] {
            let support = ratio as f64 * dx;
            let fx = neighbors_on_cpu_f64(&lattice(dim, per_axis, dx, support, RHO0));
            backend.set_sph_kernel(kind);
            let rho = run_density(backend, &fx);
            let sum = lattice_sum(kind, dim, dx, support);
            let expect = RHO0 * dx.powi(dim as i32) * sum;
            let p = &fx.particles;
            let (lo, hi) = (0.5 * dx + support, (per_axis as f64 - 0.5) * dx - support);
            let mut interior = 0;
            let mut worst: f64 = 0.0;
            for (i, &r) in rho.iter().enumerate() {
                if p.pos(i).iter().all(|&c| c >= lo - 1e-9 && c <= hi + 1e-9) {
                    interior += 1;
                    let dev = (r - expect).abs() / expect;
                    worst = worst.max(dev);
                    assert!(
                        dev <= LATTICE_DENSITY_TOLERANCE,
                        "{} {dim}-D {kind:?} H = {ratio} dx: particle {i} at {:?}: rho {r}, rho0 dx^d sum W = {expect}",
                        backend.selector(),
                        p.pos(i)
                    );
                }
            }
            let want_interior = (per_axis - 2 * ratio as usize).pow(dim);
            assert_eq!(interior, want_interior, "interior particles");
            eprintln!(
                "density_on_a_lattice {} {dim}-D {kind:?} H = {ratio} dx: {} particles, up to {} neighbours, \
                 dx^d sum W = {:.6}, interior rho / (rho0 dx^d sum W) - 1: max {worst:.3e}",
                backend.selector(),
                p.len(),
                fx.max_neighbors(),
                dx.powi(dim as i32) * sum
            );
            out.real(format!("rho {kind:?} H={ratio}dx"), &rho, positive_sum_bound(fx.max_neighbors()));
        }
    }
    out
});

cross_backend!(density_of_random_particles, |backend: &mut dyn Backend, dim| -> Outputs {
    // Random positions, masses and supports (a spread of 1 to 2): no lattice symmetry hides a
    // difference in the order of summation.
    let mut out = Outputs::new();
    let (n, h_lo, h_hi) = if dim == 2 { (3000, 0.03, 0.06) } else { (3000, 0.08, 0.16) };
    let fx = neighbors_on_cpu_f64(&random_exact_particles(dim, n, h_lo, h_hi, 17 + dim as u64));
    for kind in SPH_KINDS {
        backend.set_sph_kernel(kind);
        let rho = run_density(backend, &fx);
        assert!(rho.iter().all(|r| r.is_finite() && *r > 0.0), "{}: density not positive", backend.selector());
        out.real(format!("rho {kind:?}"), &rho, positive_sum_bound(fx.max_neighbors()));
    }
    out
});

cross_backend!(max_support_reduction, |backend: &mut dyn Backend, dim| -> Outputs {
    // Sizes around the workgroup size (64) and its square, the maximum at the first, the last
    // or a random element; one set of negative values (the identity of max is not 0).
    let mut out = Outputs::new();
    let mut rng = Rng::new(99);
    let d = dim as usize;
    for (case, &n) in [1usize, 2, 63, 64, 65, 1000, 4095, 4096, 4097, 5000].iter().enumerate() {
        for place in 0..3 {
            let negative = case == 5 && place == 2;
            let mut h: Vec<f64> = (0..n).map(|_| (1 + rng.below(2000)) as f64 / 4096.0).collect();
            let at = match place {
                0 => 0,
                1 => n - 1,
                _ => rng.below(n as u64) as usize,
            };
            h[at] = 2001.0 / 4096.0;
            if negative {
                h.iter_mut().for_each(|v| *v = -*v - 1.0);
                h[at] = -0.5;
            }
            let want = h.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let set = make_set(
                backend,
                "fluid",
                &[("h", HostData::Real(h)), ("x", HostData::Vec(vec![0.0; n * d]))],
            );
            let got = KernelLaunch::new(&max_support, &set).run(backend).unwrap();
            assert_eq!(
                got.as_real(),
                Some(want),
                "{} {dim}-D: max of {n} values (largest at {at})",
                backend.selector()
            );
            out.reduced(format!("max_support n={n} at={at}"), &got, Tolerance::EXACT);
            set.free(backend);
        }
    }
    out
});

/// The Morton key of cell coordinates, written independently of the kernels: bit b of axis a
/// goes to bit b * dim + a.
fn host_morton(dim: u32, c: [u32; 3]) -> u32 {
    let d = dim as usize;
    let mut key = 0u32;
    for bit in 0..(32 / d) {
        for (a, &ca) in c.iter().enumerate().take(d) {
            key |= ((ca >> bit) & 1) << (bit * d + a);
        }
    }
    key
}

fn alloc_u32(backend: &mut dyn Backend, len: usize) -> BufferId {
    backend.alloc(ElemType::U32, len.max(1)).unwrap()
}

/// Particles of the neighbour-search tests: about 25 neighbours each in 2-D and 3-D.
fn search_particles(dim: u32) -> Particles {
    if dim == 2 {
        random_exact_particles(2, 2500, 0.04, 0.08, 5)
    } else {
        random_exact_particles(3, 2500, 0.10, 0.20, 6)
    }
}

/// Brute-force neighbour sets (exact on the binary grid in any precision).
fn brute_force(p: &Particles) -> Vec<Vec<u32>> {
    (0..p.len())
        .map(|i| {
            (0..p.len() as u32)
                .filter(|&j| {
                    let j = j as usize;
                    let d2: f64 = p.pos(i).iter().zip(p.pos(j)).map(|(a, b)| (a - b) * (a - b)).sum();
                    let hij = 0.5 * (p.h[i] + p.h[j]);
                    d2 < hij * hij
                })
                .collect()
        })
        .collect()
}

/// One launch of `neighbor_pass` (the counting pass when `list` is `None`).
#[allow(clippy::too_many_arguments)]
fn neighbor_pass_launch(
    backend: &mut dyn Backend,
    set: &ParticleSet,
    grid: &CellGrid,
    tables: [BufferId; 5],
    shift: u32,
    cells: usize,
    count: BufferId,
    offsets_and_list: Option<(BufferId, BufferId)>,
) {
    let dummy = alloc_u32(backend, 1);
    let (offsets, list) = offsets_and_list.unwrap_or((dummy, dummy));
    let [cell_begin, cell_key, cell_hash_sorted, cell_by_hash, bucket_begin] = tables;
    KernelLaunch::new(&neighbor_pass, set)
        .buffer("target_x", set.buffer("x").unwrap())
        .buffer("target_h", set.buffer("h").unwrap())
        .buffer("cell_begin", cell_begin)
        .buffer("cell_key", cell_key)
        .buffer("cell_hash_sorted", cell_hash_sorted)
        .buffer("cell_by_hash", cell_by_hash)
        .buffer("bucket_begin", bucket_begin)
        .buffer("offsets", offsets)
        .vec("origin", grid.origin)
        .real("cell_size", grid.cell_size)
        .vec("grid_max", grid.grid_max)
        .u32("shift", shift)
        .u32("cells", cells as u32)
        .u32("write_list", offsets_and_list.is_some() as u32)
        .buffer("count", count)
        .buffer("list", list)
        .run(backend)
        .unwrap();
    backend.free(dummy);
}

cross_backend!(cell_structure_kernels, |backend: &mut dyn Backend, dim| -> Outputs {
    // The steps of `CellStructure::build` and `NeighborList::build`, kernel by kernel, with
    // every intermediate downloaded: equal on every backend, and equal to what the host
    // computes from the definitions.
    let mut out = Outputs::new();
    let sel = backend.selector();
    let p = search_particles(dim);
    let n = p.len();
    let d = dim as usize;
    let mut set = make_set(
        backend,
        "fluid",
        &[("x", HostData::Vec(p.x.clone())), ("h", HostData::Real(p.h.clone()))],
    );

    // max_support -> the grid.
    let h_max = KernelLaunch::new(&max_support, &set).run(backend).unwrap();
    out.reduced("max_support", &h_max, Tolerance::EXACT);
    let h_max = h_max.as_real().unwrap();
    assert_eq!(h_max, p.h.iter().cloned().fold(0.0, f64::max), "{sel}: max_support");
    let grid = CellGrid::new(dim, p.lo, p.hi, h_max).unwrap();

    // cell_keys.
    let keys = alloc_u32(backend, n);
    KernelLaunch::new(&cell_keys, &set)
        .vec("origin", grid.origin)
        .real("cell_size", grid.cell_size)
        .vec("grid_max", grid.grid_max)
        .buffer("key", keys)
        .run(backend)
        .unwrap();
    let key = download_u32(backend, keys);
    let host_keys: Vec<u32> = (0..n).map(|i| host_morton(dim, grid.cell_of(p.pos(i)))).collect();
    assert_eq!(key, host_keys, "{sel}: cell_keys against the host's Morton keys");
    out.ints("cell_keys.key", &key);

    // sort_by_key (a backend primitive): sorted, stable, a permutation.
    let perm = alloc_u32(backend, n);
    backend.sort_by_key(keys, perm, n, grid.key_bits()).unwrap();
    let sorted = download_u32(backend, keys);
    let perm_v = download_u32(backend, perm);
    let mut expect: Vec<(u32, u32)> = host_keys.iter().enumerate().map(|(i, &k)| (k, i as u32)).collect();
    expect.sort();
    assert_eq!(
        sorted.iter().zip(&perm_v).map(|(&k, &i)| (k, i)).collect::<Vec<_>>(),
        expect,
        "{sel}: stable sort by key"
    );
    out.ints("sort_by_key.keys", &sorted).ints("sort_by_key.perm", &perm_v);

    set.gather_all(backend, perm).unwrap();
    let xs = set.download(backend, "x").unwrap();
    let hs = set.download(backend, "h").unwrap();
    out.host("gather x", &xs, Tolerance::EXACT).host("gather h", &hs, Tolerance::EXACT);
    let sp = Particles {
        dim,
        x: xs.as_real().unwrap().to_vec(),
        h: hs.as_real().unwrap().to_vec(),
        m: vec![],
        lo: p.lo,
        hi: p.hi,
    };
    for (k, &i) in perm_v.iter().enumerate() {
        assert_eq!(sp.pos(k), p.pos(i as usize), "{sel}: gathered x[{k}]");
    }

    // mark_runs.
    let run_start = alloc_u32(backend, n + 1);
    KernelLaunch::new(&mark_runs, &set)
        .buffer("key", keys)
        .buffer("run_start", run_start)
        .run(backend)
        .unwrap();
    let starts = download_u32(backend, run_start)[..n].to_vec();
    let host_starts: Vec<u32> = (0..n).map(|i| (i == 0 || sorted[i - 1] != sorted[i]) as u32).collect();
    assert_eq!(starts, host_starts, "{sel}: mark_runs");
    out.ints("mark_runs.run_start", &starts);

    // exclusive_scan (a backend primitive).
    let run_rank = alloc_u32(backend, n + 1);
    let cells = backend.exclusive_scan(run_start, run_rank, n).unwrap() as usize;
    let ranks = download_u32(backend, run_rank);
    let mut acc = 0;
    for i in 0..n {
        assert_eq!(ranks[i], acc, "{sel}: exclusive_scan at {i}");
        acc += starts[i];
    }
    assert_eq!((cells as u32, ranks[n]), (acc, acc), "{sel}: scan total");
    out.ints("exclusive_scan.total", &[cells as u32]).ints("exclusive_scan.out", &ranks);

    // write_cells.
    let cell_begin = alloc_u32(backend, cells + 1);
    let cell_key = alloc_u32(backend, cells);
    KernelLaunch::new(&write_cells, &set)
        .buffer("key", keys)
        .buffer("run_start", run_start)
        .buffer("run_rank", run_rank)
        .buffer("cell_begin", cell_begin)
        .buffer("cell_key", cell_key)
        .run(backend)
        .unwrap();
    let begin = download_u32(backend, cell_begin)[..cells + 1].to_vec();
    let ckey = download_u32(backend, cell_key)[..cells].to_vec();
    assert_eq!((begin[0], begin[cells]), (0, n as u32), "{sel}: write_cells bounds");
    for c in 0..cells {
        let (a, b) = (begin[c] as usize, begin[c + 1] as usize);
        assert!(a < b, "{sel}: cell {c} is empty");
        assert!(sorted[a..b].iter().all(|&k| k == ckey[c]), "{sel}: cell {c} holds other keys");
    }
    out.ints("write_cells.cell_begin", &begin).ints("write_cells.cell_key", &ckey);

    // hash_cells.
    let table_size = (2 * cells).next_power_of_two().max(2);
    let table_bits = table_size.trailing_zeros();
    let shift = 32 - table_bits;
    let hash = alloc_u32(backend, cells);
    KernelLaunch::new(&hash_cells, &set)
        .count(cells)
        .buffer("cell_key", cell_key)
        .u32("shift", shift)
        .buffer("hash", hash)
        .run(backend)
        .unwrap();
    let hashes = download_u32(backend, hash)[..cells].to_vec();
    let host_hashes: Vec<u32> = ckey.iter().map(|&k| k.wrapping_mul(2_654_435_761) >> shift).collect();
    assert_eq!(hashes, host_hashes, "{sel}: hash_cells (Fibonacci hashing)");
    out.ints("hash_cells.hash", &hashes);

    // sort_by_key of the hashes, then write_buckets.
    let by_hash = alloc_u32(backend, cells);
    backend.sort_by_key(hash, by_hash, cells, table_bits).unwrap();
    let hash_sorted = download_u32(backend, hash)[..cells].to_vec();
    let by_hash_v = download_u32(backend, by_hash)[..cells].to_vec();
    out.ints("sort_by_key.hash", &hash_sorted).ints("sort_by_key.cell_by_hash", &by_hash_v);
    let buckets = alloc_u32(backend, table_size);
    backend.fill(buckets, ParamValue::U32(EMPTY_BUCKET)).unwrap();
    KernelLaunch::new(&write_buckets, &set)
        .count(cells)
        .buffer("hash", hash)
        .buffer("bucket_begin", buckets)
        .run(backend)
        .unwrap();
    let bucket_begin = download_u32(backend, buckets)[..table_size].to_vec();
    for (b, &first) in bucket_begin.iter().enumerate() {
        let host = hash_sorted.iter().position(|&h| h as usize == b).map_or(EMPTY_BUCKET, |k| k as u32);
        assert_eq!(first, host, "{sel}: write_buckets, bucket {b}");
    }
    out.ints("write_buckets.bucket_begin", &bucket_begin);

    // neighbor_pass: count, scan, fill.
    let tables = [cell_begin, cell_key, hash, by_hash, buckets];
    let count = alloc_u32(backend, n);
    neighbor_pass_launch(backend, &set, &grid, tables, shift, cells, count, None);
    let counts = download_u32(backend, count)[..n].to_vec();
    out.ints("neighbor_pass.count (counting pass)", &counts);
    let offsets = alloc_u32(backend, n + 1);
    let pairs = backend.exclusive_scan(count, offsets, n).unwrap() as usize;
    let list = alloc_u32(backend, pairs);
    neighbor_pass_launch(backend, &set, &grid, tables, shift, cells, count, Some((offsets, list)));
    let offs = download_u32(backend, offsets)[..n + 1].to_vec();
    let lst = download_u32(backend, list)[..pairs].to_vec();
    assert_eq!(download_u32(backend, count)[..n], counts[..], "{sel}: the two passes count alike");
    out.ints("neighbor_pass.offsets", &offs).ints("neighbor_pass.list", &lst);

    let brute = brute_force(&sp);
    for (i, want) in brute.iter().enumerate() {
        let mut got = lst[offs[i] as usize..offs[i + 1] as usize].to_vec();
        got.sort();
        assert_eq!(&got, want, "{sel} {dim}-D: neighbours of sorted particle {i}");
    }
    eprintln!(
        "cell_structure_kernels {sel} {dim}-D: {n} particles, {cells} cells, {table_size} buckets, {pairs} pairs, \
         {:.1} neighbours on average",
        pairs as f64 / n as f64
    );
    let _ = d;
    out
});

cross_backend!(neighbor_search_end_to_end, |backend: &mut dyn Backend, dim| -> Outputs {
    // `NeighborSearch::update` from the same unsorted particles: the same order, cells and
    // lists on every backend; a second update of the sorted set changes nothing.
    let mut out = Outputs::new();
    let sel = backend.selector();
    let p = search_particles(dim);
    let n = p.len();
    let mut set = make_set(
        backend,
        "fluid",
        &[("x", HostData::Vec(p.x.clone())), ("h", HostData::Real(p.h.clone()))],
    );
    let mut search = NeighborSearch::new(dim, p.lo, p.hi);
    let mut previous: Option<(Vec<u32>, Vec<u32>, Vec<f64>)> = None;
    for update in 0..2 {
        let NeighborBuffers { offsets, list } = search.update(backend, &mut set).unwrap();
        let stats = search.stats();
        let offs = download_u32(backend, offsets)[..n + 1].to_vec();
        let lst = download_u32(backend, list)[..stats.pairs].to_vec();
        let xs = download_real(backend, set.buffer("x").unwrap());
        if let Some((o, l, x)) = &previous {
            assert_eq!((o, l, x), (&offs, &lst, &xs), "{sel}: a second update changed the sorted set");
            continue;
        }
        assert_eq!(offs[n] as usize, stats.pairs, "{sel}: pairs");
        out.real("sorted x", &xs, Tolerance::EXACT);
        out.real("sorted h", &download_real(backend, set.buffer("h").unwrap()), Tolerance::EXACT);
        out.ints("offsets", &offs).ints("list", &lst);
        out.ints(
            "stats (particles, cells, table, pairs)",
            &[stats.particles, stats.occupied_cells, stats.hash_table_size, stats.pairs].map(|v| v as i64),
        );
        out.real("stats cell_size", &[stats.cell_size], Tolerance::EXACT);
        eprintln!("neighbor_search_end_to_end {sel} {dim}-D, update {update}: {stats:?}");
        previous = Some((offs, lst, xs));
    }
    search.release(backend);
    set.free(backend);
    out
});
