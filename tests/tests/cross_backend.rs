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
//!   rho0 dx^d sum_k W(|k| dx, H), with W written here from Dehnen & Aly's Table 1; `w`,
//!   `grad_w` and `dw_dh` against derivatives of that W.
//! - `every_kernel_on_random_inputs` sweeps every other kernel of the registry with random
//!   inputs (norm-wise bounds, see `sweep_bounds`); kernels it cannot feed (index arrays,
//!   scatter targets) must be listed in `DEDICATED` with the test that covers them.
//!
//! Run with `--nocapture` to see the adapter and the largest deviations.

use adasph_runtime::{
    Backend, BackendSelector, BufferId, ElemType, HostData, KernelLaunch, KernelMeta, NeighborBuffers, ParamKind,
    ParamMeta, ParamValue, ParticleSet, SdfPrimitive, SdfScene, SphKernelKind, kernel,
};
use adasph_solvers::boundary::{BoundaryModel, ParticleBoundary, WallOptions};
use adasph_solvers::density::density;
use adasph_solvers::neighbors::cell_structure::{
    EMPTY_BUCKET, hash_cells, mark_runs, write_buckets, write_cells, write_dense_cells,
};
use adasph_solvers::neighbors::grid::{cell_keys, max_support};
use adasph_solvers::neighbors::neighbor_list::{compact_neighbors, max_count, neighbor_cells, neighbor_pass};
use adasph_solvers::neighbors::{CellGrid, NeighborSearch};
use adasph_tests::{
    NeighborFixture, Outputs, Particles, Rng, Tolerance, all_kernels, cross_backend, download_real, download_u32,
    lattice, lattice_sum, make_set, neighbors_on_cpu_f64, positive_sum_bound, random_exact_particles, reference_dw_dh,
    reference_grad_w_over_r, reference_w, reference_w_integral, upload_u32,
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
    KernelLaunch::new(&density, &set)
        .neighbors(None, nb)
        .run(backend)
        .unwrap();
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
            out.real(
                format!("rho {kind:?} H={ratio}dx"),
                &rho,
                positive_sum_bound(fx.max_neighbors()),
            );
        }
    }
    out
});

cross_backend!(density_of_random_particles, |backend: &mut dyn Backend,
                                             dim|
 -> Outputs {
    // Random positions, masses and supports (a spread of 1 to 2): no lattice symmetry hides a
    // difference in the order of summation.
    let mut out = Outputs::new();
    let (n, h_lo, h_hi) = if dim == 2 {
        (3000, 0.03, 0.06)
    } else {
        (3000, 0.08, 0.16)
    };
    let fx = neighbors_on_cpu_f64(&random_exact_particles(dim, n, h_lo, h_hi, 17 + dim as u64));
    for kind in SPH_KINDS {
        backend.set_sph_kernel(kind);
        let rho = run_density(backend, &fx);
        assert!(
            rho.iter().all(|r| r.is_finite() && *r > 0.0),
            "{}: density not positive",
            backend.selector()
        );
        out.real(format!("rho {kind:?}"), &rho, positive_sum_bound(fx.max_neighbors()));
    }
    out
});

cross_backend!(max_support_reduction, |backend: &mut dyn Backend, dim| -> Outputs {
    // Sizes around the workgroup size (64) and its square, the maximum at the first, the last
    // or a random element; one set of negative values (the identity of max is not 0).
    let mut out = Outputs::new();
    let mut maxima = Vec::new();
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
            maxima.push(got.as_real().unwrap());
            set.free(backend);
        }
    }
    out.real("max_support of 30 sets", &maxima, Tolerance::EXACT);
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

/// One launch of `neighbor_pass`: the candidate pass into rows of `width` entries and a
/// spill slot (stride `width + 1`) when `offsets_and_list` is `None`, else the list pass.
#[allow(clippy::too_many_arguments)]
fn neighbor_pass_launch(
    backend: &mut dyn Backend,
    set: &ParticleSet,
    grid: &CellGrid,
    uniform_support: f64,
    tables: [BufferId; 4],
    cells: usize,
    width: u32,
    count: BufferId,
    rows: BufferId,
    offsets_and_list: Option<(BufferId, BufferId)>,
) {
    let dummy = alloc_u32(backend, 1);
    let (offsets, list) = offsets_and_list.unwrap_or((dummy, rows));
    let [run_start, run_rank, cell_begin, around] = tables;
    KernelLaunch::new(&neighbor_pass, set)
        .buffer("target_x", set.buffer("x").unwrap())
        .buffer("target_h", set.buffer("h").unwrap())
        .buffer("run_start", run_start)
        .buffer("run_rank", run_rank)
        .buffer("cell_begin", cell_begin)
        .buffer("around", around)
        .buffer("offsets", offsets)
        .u32("cells", cells as u32)
        .u32("width", width)
        .u32("write_list", offsets_and_list.is_some() as u32)
        .vec("origin", grid.origin)
        .vec("cell_size", grid.cell_extent)
        .vec("grid_max", grid.grid_max)
        .real("reach_squared", (grid.cell_size * 1.0001).powi(2))
        .real("uniform_support", uniform_support)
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
        .vec("cell_size", grid.cell_extent)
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
    out.host("gather x", &xs, Tolerance::EXACT)
        .host("gather h", &hs, Tolerance::EXACT);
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
    out.ints("exclusive_scan.total", &[cells as u32])
        .ints("exclusive_scan.out", &ranks);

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
        assert!(
            sorted[a..b].iter().all(|&k| k == ckey[c]),
            "{sel}: cell {c} holds other keys"
        );
    }
    out.ints("write_cells.cell_begin", &begin)
        .ints("write_cells.cell_key", &ckey);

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
    out.ints("sort_by_key.hash", &hash_sorted)
        .ints("sort_by_key.cell_by_hash", &by_hash_v);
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
        let host = hash_sorted
            .iter()
            .position(|&h| h as usize == b)
            .map_or(EMPTY_BUCKET, |k| k as u32);
        assert_eq!(first, host, "{sel}: write_buckets, bucket {b}");
    }
    out.ints("write_buckets.bucket_begin", &bucket_begin);

    // neighbor_cells: the occupied cells around every occupied cell.
    let stride = if dim == 2 { 9 } else { 27 };
    // From the hash table (`dense` None) or from the dense table.
    let around_cells = |backend: &mut dyn Backend, dense: Option<BufferId>, around: BufferId| {
        KernelLaunch::new(&neighbor_cells, &set)
            .count(cells)
            .buffer("x", set.buffer("x").unwrap())
            .buffer("cell_begin", cell_begin)
            .buffer("cell_key", cell_key)
            .buffer("cell_hash_sorted", hash)
            .buffer("cell_by_hash", by_hash)
            .buffer("bucket_begin", buckets)
            .buffer("dense", dense.unwrap_or(cell_key))
            .vec("origin", grid.origin)
            .vec("cell_size", grid.cell_extent)
            .vec("grid_max", grid.grid_max)
            .u32("wrap", grid.wrap_mask())
            .u32("shift", shift)
            .u32("cells", cells as u32)
            .u32("by_cell", 1)
            .u32("use_dense", dense.is_some() as u32)
            .buffer("around", around)
            .run(backend)
            .unwrap();
    };
    let around = alloc_u32(backend, stride * cells);
    around_cells(backend, None, around);
    let around_v = download_u32(backend, around)[..stride * cells].to_vec();
    for c in 0..cells {
        let own = grid.cell_of(sp.pos(begin[c] as usize));
        for k in 0..stride {
            let offset = [k % 3, (k / 3) % 3, k / 9].map(|o| o as i64 - 1);
            let mut at = [0u32; 3];
            let mut inside = true;
            for a in 0..dim as usize {
                let v = own[a] as i64 + offset[a];
                inside &= v >= 0 && v <= grid.grid_max[a] as i64;
                at[a] = v.max(0) as u32;
            }
            let want = if inside {
                let key = host_morton(dim, at);
                ckey.iter().position(|&k| k == key).unwrap_or(cells) as u32
            } else {
                cells as u32
            };
            assert_eq!(
                around_v[stride * c + k],
                want,
                "{sel}: neighbor_cells, cell {c}, offset {k}"
            );
        }
    }
    out.ints("neighbor_cells.around", &around_v);

    // write_dense_cells, then neighbor_cells from the dense table: the same cells.
    let grid_cells = grid.cell_count();
    let dense = alloc_u32(backend, grid_cells);
    backend.fill(dense, ParamValue::U32(cells as u32)).unwrap();
    KernelLaunch::new(&write_dense_cells, &set)
        .count(cells)
        .buffer("x", set.buffer("x").unwrap())
        .buffer("cell_begin", cell_begin)
        .vec("origin", grid.origin)
        .vec("cell_size", grid.cell_extent)
        .vec("grid_max", grid.grid_max)
        .buffer("dense", dense)
        .run(backend)
        .unwrap();
    let dense_v = download_u32(backend, dense)[..grid_cells].to_vec();
    let extent = [0, 1, 2].map(|a| grid.grid_max[a] as usize + 1);
    for (at, &cell) in dense_v.iter().enumerate() {
        let c = [
            at % extent[0],
            (at / extent[0]) % extent[1],
            at / (extent[0] * extent[1]),
        ]
        .map(|v| v as u32);
        let want = ckey.iter().position(|&k| k == host_morton(dim, c)).unwrap_or(cells) as u32;
        assert_eq!(cell, want, "{sel}: write_dense_cells at {c:?}");
    }
    out.ints("write_dense_cells.dense", &dense_v);
    let around_dense = alloc_u32(backend, stride * cells);
    around_cells(backend, Some(dense), around_dense);
    assert_eq!(
        download_u32(backend, around_dense)[..stride * cells],
        around_v[..],
        "{sel}: neighbor_cells from the dense table"
    );

    // neighbor_pass into rows wide enough, scan, compact_neighbors; then the list pass,
    // which must write the same list; then rows too narrow, which keep the first entries.
    let tables = [run_start, run_rank, cell_begin, around];
    let count = alloc_u32(backend, n);
    let width = 256u32;
    let rows = alloc_u32(backend, n * (width as usize + 1));
    neighbor_pass_launch(backend, &set, &grid, 0.0, tables, cells, width, count, rows, None);
    let counts = download_u32(backend, count)[..n].to_vec();
    out.ints("neighbor_pass.count (candidate pass)", &counts);
    let most = KernelLaunch::new(&max_count, &set)
        .buffer("count", count)
        .run(backend)
        .unwrap();
    assert_eq!(most.as_u32(), counts.iter().copied().max(), "{sel}: max_count");
    assert!(
        counts.iter().all(|&c| c <= width),
        "{sel}: rows of {width} suffice here"
    );
    let offsets = alloc_u32(backend, n + 1);
    let pairs = backend.exclusive_scan(count, offsets, n).unwrap() as usize;
    let compacted = alloc_u32(backend, pairs);
    KernelLaunch::new(&compact_neighbors, &set)
        .buffer("count", count)
        .buffer("rows", rows)
        .buffer("offsets", offsets)
        .u32("width", width)
        .buffer("list", compacted)
        .run(backend)
        .unwrap();
    let list = alloc_u32(backend, pairs);
    neighbor_pass_launch(
        backend,
        &set,
        &grid,
        0.0,
        tables,
        cells,
        0,
        count,
        rows,
        Some((offsets, list)),
    );
    let offs = download_u32(backend, offsets)[..n + 1].to_vec();
    let lst = download_u32(backend, list)[..pairs].to_vec();
    assert_eq!(
        download_u32(backend, count)[..n],
        counts[..],
        "{sel}: the two passes count alike"
    );
    assert_eq!(
        download_u32(backend, compacted)[..pairs],
        lst[..],
        "{sel}: compacted rows and the list pass agree"
    );
    let narrow = 4u32;
    neighbor_pass_launch(backend, &set, &grid, 0.0, tables, cells, narrow, count, rows, None);
    assert_eq!(
        download_u32(backend, count)[..n],
        counts[..],
        "{sel}: narrow rows count alike"
    );
    let rows_v = download_u32(backend, rows);
    for i in 0..n {
        let keep = counts[i].min(narrow) as usize;
        let from = offs[i] as usize;
        assert_eq!(
            rows_v[i * (narrow as usize + 1)..][..keep],
            lst[from..from + keep],
            "{sel}: narrow row of {i}"
        );
    }
    out.ints("neighbor_pass.offsets", &offs)
        .ints("neighbor_pass.list", &lst);

    let brute = brute_force(&sp);
    for (i, want) in brute.iter().enumerate() {
        let mut got = lst[offs[i] as usize..offs[i + 1] as usize].to_vec();
        got.sort();
        assert_eq!(&got, want, "{sel} {dim}-D: neighbours of sorted particle {i}");
    }

    // Every support alike (the smallest, exact on the binary grid): the pass that skips
    // forming h_ij finds the brute-force neighbours of that support.
    let h_u = sp.h.iter().copied().fold(f64::INFINITY, f64::min);
    set.fill(backend, "h", ParamValue::Real(h_u)).unwrap();
    neighbor_pass_launch(backend, &set, &grid, h_u, tables, cells, width, count, rows, None);
    let uniform_counts = download_u32(backend, count);
    let uniform_rows = download_u32(backend, rows);
    let brute_uniform = brute_force(&Particles {
        h: vec![h_u; n],
        ..sp.clone()
    });
    for (i, want) in brute_uniform.iter().enumerate() {
        let mut got = uniform_rows[i * (width as usize + 1)..][..uniform_counts[i] as usize].to_vec();
        got.sort();
        assert_eq!(
            &got, want,
            "{sel} {dim}-D: neighbours of sorted particle {i}, uniform support"
        );
    }
    eprintln!(
        "cell_structure_kernels {sel} {dim}-D: {n} particles, {cells} cells, {table_size} buckets, {pairs} pairs, \
         {:.1} neighbours on average",
        pairs as f64 / n as f64
    );
    out
});

cross_backend!(particle_boundary_terms_from_cells, |backend: &mut dyn Backend,
                                                    dim|
 -> Outputs {
    // A tank of boundary particles around random fluid particles: the boundary terms summed
    // straight from the boundary's cells, equal on every backend and to the host's
    // brute-force sums (the independent kernel functions) over every pair within h_ib.
    let mut out = Outputs::new();
    let sel = backend.selector();
    let tank = SdfPrimitive::Box {
        center: [0.5; 3],
        half_extents: [0.5; 3],
        inverted: true,
    };
    // Fluid supports up to the boundary's (the boundary's cells are one support wide); one
    // particle has the boundary's support, so that the fluid's cells can be the boundary's.
    let h_wall = 0.1;
    let mut p = random_exact_particles(dim, 1200, 0.0625, h_wall, 81);
    // The fixture rounds 0.1 up to 410 units; the largest fluid support must be h_wall.
    for h in &mut p.h {
        *h = h.min(409.0 * adasph_tests::EXACT_UNIT);
    }
    p.h[0] = h_wall;
    let n = p.len();
    let (grid_lo, grid_hi) = ([-0.5; 3], [1.5; 3]);
    // Boundary cells looked up per fluid particle, then per fluid cell of a shared grid.
    for (sph, shared) in SPH_KINDS.into_iter().flat_map(|k| [(k, false), (k, true)]) {
        backend.set_sph_kernel(sph);
        let options = WallOptions {
            fluid_grid: shared.then_some((grid_lo, grid_hi)),
            ..WallOptions::default()
        };
        let mut wall = ParticleBoundary::with_options(
            backend,
            std::slice::from_ref(&tank),
            &[],
            dim,
            [0.0; 3],
            [1.0; 3],
            0.05,
            h_wall,
            RHO0,
            &options,
        )
        .unwrap();
        let mut fluid = make_set(
            backend,
            "fluid",
            &[
                ("x", HostData::Vec(p.x.clone())),
                ("h", HostData::Real(p.h.clone())),
                ("boundary_density", HostData::Real(vec![0.0; n])),
                ("boundary_gradient", HostData::Vec(vec![0.0; n * dim as usize])),
            ],
        );
        let mut search = NeighborSearch::new(dim, grid_lo, grid_hi);
        if shared {
            search.update(backend, &mut fluid).unwrap();
            wall.update(backend, &fluid, Some(search.cells())).unwrap();
        } else {
            wall.update(backend, &fluid, None).unwrap();
        }
        assert_eq!(wall.around_by_cell(), shared, "{sel}: boundary cells per fluid cell");
        let mode = if shared { "per cell" } else { "per particle" };
        let fx = fluid.download(backend, "x").unwrap().as_real().unwrap().to_vec();
        let fh = fluid.download(backend, "h").unwrap().as_real().unwrap().to_vec();
        let rho_b = fluid
            .download(backend, "boundary_density")
            .unwrap()
            .as_real()
            .unwrap()
            .to_vec();
        let gradient = fluid
            .download(backend, "boundary_gradient")
            .unwrap()
            .as_real()
            .unwrap()
            .to_vec();
        let bx = wall.set().download(backend, "x").unwrap().as_real().unwrap().to_vec();
        let bh = wall.set().download(backend, "h").unwrap().as_real().unwrap().to_vec();
        let psi = wall.set().download(backend, "psi").unwrap().as_real().unwrap().to_vec();
        let d = dim as usize;
        let mut near = 0;
        for i in 0..n {
            let (mut rho, mut grad, mut scale) = (0.0, vec![0.0; d], 0.0);
            for b in 0..bh.len() {
                let r: Vec<f64> = (0..d).map(|a| fx[i * d + a] - bx[b * d + a]).collect();
                let len = r.iter().map(|c| c * c).sum::<f64>().sqrt();
                let hib = 0.5 * (fh[i] + bh[b]);
                let w = psi[b] * reference_w(sph, dim, len, hib);
                let g = psi[b] * reference_grad_w_over_r(sph, dim, len, hib);
                rho += w;
                scale += w.abs() + (g * len).abs();
                for a in 0..d {
                    grad[a] += g * r[a];
                }
            }
            near += (scale > 0.0) as usize;
            let tol = Tolerance {
                rel: 0.0,
                abs: 1e-4 * scale + 1e-12,
            };
            assert!(
                tol.allows(rho_b[i], rho),
                "{sel} {sph:?} {mode}: boundary density of {i}: {} vs {rho}",
                rho_b[i]
            );
            for a in 0..d {
                assert!(
                    tol.allows(gradient[i * d + a], grad[a]),
                    "{sel} {sph:?} {mode}: boundary gradient of {i}, axis {a}: {} vs {}",
                    gradient[i * d + a],
                    grad[a]
                );
            }
        }
        assert!(near > n / 10, "{sel}: only {near} fluid particles near the wall");
        let (f, g) = sweep_bounds(&rho_b);
        out.real_with(format!("{sph:?} {mode} boundary_density"), &rho_b, f, g);
        let (f, g) = sweep_bounds(&gradient);
        out.real_with(format!("{sph:?} {mode} boundary_gradient"), &gradient, f, g);
        search.release(backend);
        fluid.free(backend);
        wall.release(backend);
    }
    out
});

cross_backend!(no_slip_wall_friction_from_cells, |backend: &mut dyn Backend,
                                                  dim|
 -> Outputs {
    // A tank of boundary particles moving at a prescribed velocity around random fluid
    // particles with random velocities: the ghost velocities (`wall_ghost_velocity`, the
    // fluid's Shepard average mirrored about the wall velocity) and the friction
    // (`particle_boundary_friction`) equal, on every backend, the host's brute-force sums
    // over every pair within h.
    let mut out = Outputs::new();
    let sel = backend.selector();
    let tank = SdfPrimitive::Box {
        center: [0.5; 3],
        half_extents: [0.5; 3],
        inverted: true,
    };
    let wall_velocity = [0.3, -0.2, 0.1];
    let h_wall = 0.1;
    let (nu, rho0) = (0.01, RHO0);
    let mut p = random_exact_particles(dim, 1200, 0.0625, h_wall, 82);
    // The fixture rounds 0.1 up to 410 units; the largest fluid support must be h_wall.
    for h in &mut p.h {
        *h = h.min(409.0 * adasph_tests::EXACT_UNIT);
    }
    // One particle with the wall's support: the fluid's cells are then the wall's
    // (`fluid_grid`), and the wall's cells are looked up per fluid cell (the per-particle
    // lookup is in `particle_boundary_terms_from_cells`).
    p.h[0] = h_wall;
    let n = p.len();
    let d = dim as usize;
    let mut rng = Rng::new(83);
    let v: Vec<f64> = (0..n * d).map(|_| 2.0 * rng.unit() - 1.0).collect();
    let rho: Vec<f64> = (0..n).map(|_| 900.0 + 200.0 * rng.unit()).collect();
    let options = WallOptions {
        friction: true,
        primitive_velocities: vec![wall_velocity],
        fluid_grid: Some(([-0.5; 3], [1.5; 3])),
        ..WallOptions::default()
    };
    let sph = SphKernelKind::CubicSpline;
    backend.set_sph_kernel(sph);
    let mut wall = ParticleBoundary::with_options(
        backend,
        std::slice::from_ref(&tank),
        &[],
        dim,
        [0.0; 3],
        [1.0; 3],
        0.05,
        h_wall,
        rho0,
        &options,
    )
    .unwrap();
    let mut fluid = make_set(
        backend,
        "fluid",
        &[
            ("x", HostData::Vec(p.x.clone())),
            ("h", HostData::Real(p.h.clone())),
            ("v", HostData::Vec(v)),
            ("rho", HostData::Real(rho)),
            ("a", HostData::Vec(vec![0.0; n * d])),
            ("boundary_density", HostData::Real(vec![0.0; n])),
            ("boundary_gradient", HostData::Vec(vec![0.0; n * d])),
        ],
    );
    let mut search = NeighborSearch::new(dim, [-0.5; 3], [1.5; 3]);
    search.update(backend, &mut fluid).unwrap();
    wall.update(backend, &fluid, Some(search.cells())).unwrap();
    assert!(wall.around_by_cell(), "{sel}: one grid for the fluid and the wall");
    wall.add_friction(backend, &fluid, search.cells(), nu, rho0).unwrap();
    let real = |set: &ParticleSet, backend: &mut dyn Backend, f: &str| {
        set.download(backend, f).unwrap().as_real().unwrap().to_vec()
    };
    let (fx, fh, fv, frho) = (
        real(&fluid, backend, "x"),
        real(&fluid, backend, "h"),
        real(&fluid, backend, "v"),
        real(&fluid, backend, "rho"),
    );
    let a = real(&fluid, backend, "a");
    let (bx, bh, psi) = (
        real(wall.set(), backend, "x"),
        real(wall.set(), backend, "h"),
        real(wall.set(), backend, "psi"),
    );
    let ghost = real(wall.set(), backend, "v_ghost");
    let dist = |xa: &[f64], xb: &[f64]| -> (Vec<f64>, f64) {
        let r: Vec<f64> = (0..d).map(|k| xa[k] - xb[k]).collect();
        let len = r.iter().map(|c| c * c).sum::<f64>().sqrt();
        (r, len)
    };
    // Ghost velocities, brute force.
    let nb = bh.len();
    let mut want_ghost = vec![0.0; nb * d];
    let mut seen = 0;
    for b in 0..nb {
        let (mut num, mut den) = (vec![0.0; d], 0.0);
        for f in 0..n {
            let (_, len) = dist(&bx[b * d..(b + 1) * d], &fx[f * d..(f + 1) * d]);
            let w = reference_w(sph, dim, len, 0.5 * (bh[b] + fh[f]));
            den += w;
            for k in 0..d {
                num[k] += w * fv[f * d + k];
            }
        }
        seen += (den > 0.0) as usize;
        for k in 0..d {
            want_ghost[b * d + k] = if den > 0.0 {
                2.0 * wall_velocity[k] - num[k] / den
            } else {
                wall_velocity[k]
            };
            let tol = Tolerance { rel: 0.0, abs: 1e-4 };
            assert!(
                tol.allows(ghost[b * d + k], want_ghost[b * d + k]),
                "{sel}: ghost velocity of boundary particle {b}, axis {k}: {} vs {}",
                ghost[b * d + k],
                want_ghost[b * d + k]
            );
        }
    }
    assert!(
        seen > nb / 10,
        "{sel}: only {seen} of {nb} boundary particles see fluid"
    );
    // Friction, brute force (from the ghost velocities the backend computed).
    let mut near = 0;
    for i in 0..n {
        let (mut acc, mut scale) = (vec![0.0; d], 0.0);
        for b in 0..nb {
            let (_, len) = dist(&fx[i * d..(i + 1) * d], &bx[b * d..(b + 1) * d]);
            let hib = 0.5 * (fh[i] + bh[b]);
            let g = reference_grad_w_over_r(sph, dim, len, hib);
            let factor = psi[b] * nu * (1.0 / frho[i] + 1.0 / rho0) * g * len * len / (len * len + 0.0025 * hib * hib);
            for k in 0..d {
                let term = factor * (fv[i * d + k] - ghost[b * d + k]);
                acc[k] += term;
                scale += term.abs();
            }
        }
        near += (scale > 0.0) as usize;
        // f32: the factor's 1 / rho and the near-cancelling sum over the wall lose a few
        // digits (2.5e-4 of the sum of magnitudes seen).
        let relative = if sel == BackendSelector::CpuF64 { 1e-9 } else { 2e-3 };
        let tol = Tolerance {
            rel: 0.0,
            abs: relative * scale + 1e-12,
        };
        for k in 0..d {
            assert!(
                tol.allows(a[i * d + k], acc[k]),
                "{sel}: friction of {i}, axis {k}: {} vs {}",
                a[i * d + k],
                acc[k]
            );
        }
    }
    assert!(near > n / 10, "{sel}: only {near} fluid particles near the wall");
    let (f, g) = sweep_bounds(&ghost);
    out.real_with("v_ghost".to_string(), &ghost, f, g);
    let (f, g) = sweep_bounds(&a);
    out.real_with("friction".to_string(), &a, f, g);
    search.release(backend);
    fluid.free(backend);
    wall.release(backend);
    out
});

cross_backend!(neighbor_search_end_to_end, |backend: &mut dyn Backend,
                                            dim|
 -> Outputs {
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
            assert_eq!(
                (o, l, x),
                (&offs, &lst, &xs),
                "{sel}: a second update changed the sorted set"
            );
            continue;
        }
        assert_eq!(offs[n] as usize, stats.pairs, "{sel}: pairs");
        out.real("sorted x", &xs, Tolerance::EXACT);
        out.real(
            "sorted h",
            &download_real(backend, set.buffer("h").unwrap()),
            Tolerance::EXACT,
        );
        out.ints("offsets", &offs).ints("list", &lst);
        out.ints(
            "stats (particles, cells, table, pairs)",
            &[
                stats.particles,
                stats.occupied_cells,
                stats.hash_table_size,
                stats.pairs,
            ]
            .map(|v| v as i64),
        );
        out.real("stats cell_size", &[stats.cell_size], Tolerance::EXACT);
        eprintln!("neighbor_search_end_to_end {sel} {dim}-D, update {update}: {stats:?}");
        previous = Some((offs, lst, xs));
    }
    search.release(backend);
    set.free(backend);
    out
});

/// The scene's SPH kernel function and its derivatives at `r = x[i]` (a test-only kernel: not
/// part of the project, so not in the registry).
#[kernel]
pub fn sph_functions(x: Field<Vec>, h: Field<Real>, w_val: Out<Real>, grad_val: Out<Vec>, dw_dh_val: Out<Real>) {
    w_val[i] = w(x[i], h[i]);
    grad_val[i] = grad_w(x[i], h[i]);
    dw_dh_val[i] = dw_dh(x[i], h[i]);
}

/// `r` vectors with |r| / h spread over [0, 1.1], including r = 0 and |r| = h exactly.
fn sph_function_points(dim: u32) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Rng::new(1234 + dim as u64);
    let d = dim as usize;
    let n = 2000;
    let mut x = Vec::with_capacity(n * d);
    let mut h = Vec::with_capacity(n);
    for k in 0..n {
        let hk = (64 + rng.below(64)) as f64 / 1024.0;
        let q = match k {
            0 => 0.0,
            1 => 1.0,
            2 => 0.5,
            _ => 1.1 * rng.unit(),
        };
        // A random direction (the x axis for |r| = h), scaled to |r| = q h and rounded to f32.
        let mut dir: Vec<f64> = (0..d).map(|_| rng.unit() - 0.5).collect();
        if k == 1 {
            dir = (0..d).map(|c| if c == 0 { 1.0 } else { 0.0 }).collect();
        }
        let norm = dir.iter().map(|c| c * c).sum::<f64>().sqrt().max(1e-12);
        x.extend(dir.iter().map(|c| ((c / norm * q * hk) as f32) as f64));
        h.push(hk);
    }
    (x, h)
}

/// The kernel functions on one backend, scaled to be O(1): W h^d, grad W h^(d+1), dW/dh h^(d+1).
fn sph_function_values(backend: &mut dyn Backend, kind: SphKernelKind) -> [Vec<f64>; 3] {
    let dim = backend.dim();
    let (x, h) = sph_function_points(dim);
    let n = h.len();
    let set = make_set(
        backend,
        "points",
        &[
            ("x", HostData::Vec(x)),
            ("h", HostData::Real(h.clone())),
            ("w_val", HostData::Real(vec![0.0; n])),
            ("grad_val", HostData::Vec(vec![0.0; n * dim as usize])),
            ("dw_dh_val", HostData::Real(vec![0.0; n])),
        ],
    );
    backend.set_sph_kernel(kind);
    KernelLaunch::new(&sph_functions, &set).run(backend).unwrap();
    let get = |b: &mut dyn Backend, f: &str| set.download(b, f).unwrap().as_real().unwrap().to_vec();
    let d = dim as i32;
    let mut w = get(backend, "w_val");
    let mut g = get(backend, "grad_val");
    let mut s = get(backend, "dw_dh_val");
    for i in 0..n {
        w[i] *= h[i].powi(d);
        s[i] *= h[i].powi(d + 1);
        for c in &mut g[i * dim as usize..(i + 1) * dim as usize] {
            *c *= h[i].powi(d + 1);
        }
    }
    set.free(backend);
    [w, g, s]
}

/// Check scaled values against the test's own derivatives of Dehnen & Aly's W; returns the
/// largest absolute deviation of (W, grad W, dW/dh), which are O(1) after scaling.
fn check_sph_functions(sel: BackendSelector, dim: u32, kind: SphKernelKind, v: &[Vec<f64>; 3], tol: f64) -> [f64; 3] {
    let (x, h) = sph_function_points(dim);
    let d = dim as usize;
    let mut worst = [0.0f64; 3];
    for i in 0..h.len() {
        let r = &x[i * d..(i + 1) * d];
        let len = r.iter().map(|c| c * c).sum::<f64>().sqrt();
        let hd = h[i].powi(dim as i32);
        let want_w = reference_w(kind, dim, len, h[i]) * hd;
        let want_s = reference_dw_dh(kind, dim, len, h[i]) * hd * h[i];
        let gr = reference_grad_w_over_r(kind, dim, len, h[i]) * hd * h[i];
        let dev_w = (v[0][i] - want_w).abs();
        let dev_s = (v[2][i] - want_s).abs();
        let dev_g = (0..d).map(|c| (v[1][i * d + c] - gr * r[c]).abs()).fold(0.0, f64::max);
        // Within rounding of |r| = h the backends may decide the support either way.
        let near_edge = (len / h[i] - 1.0).abs() < 1e-6;
        let scale = |want: f64| tol * want.abs().max(1.0);
        if !near_edge {
            assert!(
                dev_w <= scale(want_w),
                "{sel} {dim}-D {kind:?}: W(|r| = {len}, h = {}) h^d = {}, want {want_w}",
                h[i],
                v[0][i]
            );
            assert!(
                dev_g <= scale(gr * len),
                "{sel} {dim}-D {kind:?}: grad W(|r| = {len}, h = {}) off by {dev_g}",
                h[i]
            );
            assert!(
                dev_s <= scale(want_s),
                "{sel} {dim}-D {kind:?}: dW/dh(|r| = {len}, h = {}) h^(d+1) = {}, want {want_s}",
                h[i],
                v[2][i]
            );
        }
        worst = [worst[0].max(dev_w), worst[1].max(dev_g), worst[2].max(dev_s)];
    }
    worst
}

fn sph_tolerance(sel: BackendSelector) -> f64 {
    if sel == BackendSelector::CpuF64 { 1e-9 } else { 2e-5 }
}

cross_backend!(sph_kernel_functions, |backend: &mut dyn Backend, dim| -> Outputs {
    // w, grad_w and dw_dh of the scene's kernel function, against the test's own formulas
    // (differentiated from Dehnen & Aly's w(q) here) and across backends.
    let mut out = Outputs::new();
    let sel = backend.selector();
    for kind in SPH_KINDS {
        let v = sph_function_values(backend, kind);
        let worst = check_sph_functions(sel, dim, kind, &v, sph_tolerance(sel));
        eprintln!(
            "sph_kernel_functions {sel} {dim}-D {kind:?}: max |deviation| from the reference (scaled by h^d, h^(d+1)): \
             W {:.2e}, grad W {:.2e}, dW/dh {:.2e}",
            worst[0], worst[1], worst[2]
        );
        // f32 against f64: 64 u of the output's largest magnitude (dW/dh and the polynomial
        // tails cancel, so an element's own magnitude is no measure of its rounding).
        let t = |data: &[f64]| {
            let scale = data.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            Tolerance {
                rel: 64.0 * adasph_tests::F32_UNIT_ROUNDOFF,
                abs: 64.0 * adasph_tests::F32_UNIT_ROUNDOFF * scale,
            }
        };
        out.real(format!("{kind:?} W h^d"), &v[0], t(&v[0]));
        out.real(format!("{kind:?} grad W h^(d+1)"), &v[1], t(&v[1]));
        out.real(format!("{kind:?} dW/dh h^(d+1)"), &v[2], t(&v[2]));
    }
    out
});

/// `sdf` and `sdf_grad` at `x[i]` (a test-only kernel, not in the registry).
#[kernel]
pub fn sdf_probe(x: Field<Vec>, distance: Out<Real>, gradient: Out<Vec>) {
    distance[i] = sdf(x[i]);
    gradient[i] = sdf_grad(x[i]);
}

cross_backend!(mesh_distance_grid, |backend: &mut dyn Backend, dim| -> Outputs {
    // A mesh's distance grid, plain and inverted, at points inside and beyond its box.
    let mut out = Outputs::new();
    if dim == 2 {
        return out;
    }
    let grid = mesh_grid();
    let SdfPrimitive::Grid(g) = &grid else { unreachable!() };
    let mut inverted = (**g).clone();
    inverted.inverted = true;
    let points = random_exact_particles(3, 3000, 0.1, 0.1, 91);
    let n = points.len();
    for (name, prim) in [
        ("grid", grid.clone()),
        ("inverted grid", SdfPrimitive::Grid(std::sync::Arc::new(inverted))),
    ] {
        backend.set_sdf(&SdfScene { primitives: vec![prim] }).unwrap();
        let set = make_set(
            backend,
            "points",
            &[
                ("x", HostData::Vec(points.x.clone())),
                ("distance", HostData::Real(vec![0.0; n])),
                ("gradient", HostData::Vec(vec![0.0; 3 * n])),
            ],
        );
        KernelLaunch::new(&sdf_probe, &set).run(backend).unwrap();
        let d = set.download(backend, "distance").unwrap().as_real().unwrap().to_vec();
        let g = set.download(backend, "gradient").unwrap().as_real().unwrap().to_vec();
        out.real(format!("{name} sdf"), &d, adasph_tests::F32_VS_F64);
        // The gradient is a difference of grid values over the spacing: f32 rounding of
        // values up to 0.3 gives 2 u 0.3 / (1/64) = 2.3e-6 on a unit vector.
        let gradient_bound = Tolerance {
            rel: adasph_tests::F32_VS_F64.rel,
            abs: 1e-5,
        };
        out.real(format!("{name} sdf_grad"), &g, gradient_bound);
        set.free(backend);
    }
    out
});

// ---------------------------------------------------------------------------------------
// Every kernel of the registry on every backend
// ---------------------------------------------------------------------------------------

/// Kernels whose inputs are index tables or that scatter to computed indices: only the host
/// code that launches them can build valid inputs, so each has a dedicated test (named
/// here) instead of the generic sweep. A new kernel with `Array<u32>`/`Array<i32>` or
/// `Scatter` parameters must be added here with its test, or
/// `every_kernel_is_swept_or_has_a_dedicated_test` fails.
const DEDICATED: &[(&str, &str)] = &[
    ("cell_keys", "cell_structure_kernels"),
    ("mark_runs", "cell_structure_kernels"),
    ("write_cells", "cell_structure_kernels"),
    ("hash_cells", "cell_structure_kernels"),
    ("write_buckets", "cell_structure_kernels"),
    ("neighbor_cells", "cell_structure_kernels"),
    ("write_dense_cells", "cell_structure_kernels"),
    ("neighbor_pass", "cell_structure_kernels"),
    ("compact_neighbors", "cell_structure_kernels"),
    ("particle_boundary_terms", "particle_boundary_terms_from_cells"),
    ("particle_boundary_friction", "no_slip_wall_friction_from_cells"),
    ("wall_ghost_velocity", "no_slip_wall_friction_from_cells"),
    // Covered on every backend by the solvers crate's tests.
    (
        "hash_collision_count",
        "run by every simulation step (the hash_collisions column); not yet compared across backends",
    ),
    ("shift_keys", "solvers/tests/multilevel_search.rs"),
    ("mark_level_runs", "solvers/tests/multilevel_search.rs"),
    ("write_level_cells", "solvers/tests/multilevel_search.rs"),
    ("own_level_cells", "solvers/tests/multilevel_search.rs"),
    ("hash_level_cells", "solvers/tests/multilevel_search.rs"),
    ("level_neighbor_cells", "solvers/tests/multilevel_search.rs"),
    ("pair_pass", "solvers/tests/multilevel_search.rs"),
    ("received_ranges", "solvers/tests/multilevel_search.rs"),
    ("list_lengths", "solvers/tests/multilevel_search.rs"),
    ("colliding_cells", "solvers/tests/multilevel_search.rs"),
    ("entries_equal", "solvers/tests/multilevel_search.rs"),
    ("successor_sources", "solvers/tests/adaptivity.rs"),
    ("place_children", "solvers/tests/adaptivity.rs"),
    // Constrained lists: brute force on every backend.
    ("violator_count", "solvers/tests/constrained_neighbors.rs"),
    ("reduce_violator_supports", "solvers/tests/constrained_neighbors.rs"),
];

/// A buffer's zero of element type `ty`.
fn zero_of(ty: ElemType) -> adasph_runtime::ParamValue {
    match ty {
        ElemType::Real => adasph_runtime::ParamValue::Real(0.0),
        ElemType::Vec => adasph_runtime::ParamValue::Vec([0.0; 3]),
        ElemType::U32 => adasph_runtime::ParamValue::U32(0),
        ElemType::I32 => adasph_runtime::ParamValue::I32(0),
    }
}

/// Whether the generic sweep can build inputs for `k`: fields, uniform values, pair columns
/// and `Real` or `Vec` arrays are filled with random values; index arrays and scatter
/// targets cannot be.
fn sweepable(k: &KernelMeta) -> bool {
    k.params.iter().all(|p| match p.kind {
        ParamKind::Scatter => false,
        ParamKind::Array => matches!(p.ty, ElemType::Real | ElemType::Vec),
        _ => true,
    })
}

#[test]
fn every_kernel_is_swept_or_has_a_dedicated_test() {
    let kernels = all_kernels();
    for k in &kernels {
        let dedicated = DEDICATED.iter().any(|(n, _)| *n == k.name);
        assert!(
            sweepable(k) || dedicated,
            "kernel `{}` has index-array or scatter parameters: give it a dedicated cross-backend test and list \
             it in DEDICATED (tests/tests/cross_backend.rs)",
            k.name
        );
    }
    for (name, _) in DEDICATED {
        assert!(
            kernels.iter().any(|k| k.name == *name),
            "DEDICATED names `{name}`, which is not a kernel"
        );
    }
}

/// FNV-1a: a seed from a name, the same on every backend and platform.
fn seed_of(parts: &[&str]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for p in parts {
        for b in p.bytes().chain([0]) {
            h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }
    h
}

/// `len` random values of `ty` (flattened), exact in f32: Real in [0.5, 1.5], Vec components
/// in [-1, 1] (multiples of 2^-12), u32 in 0..4, i32 in -2..=2.
fn random_column(ty: ElemType, len: usize, dim: u32, seed: u64) -> HostData {
    let mut rng = Rng::new(seed);
    let mut unit = |lo: i64, hi: i64| (lo + rng.below((hi - lo + 1) as u64) as i64) as f64 / 4096.0;
    match ty {
        ElemType::Real => HostData::Real((0..len).map(|_| unit(2048, 6144)).collect()),
        ElemType::Vec => HostData::Vec((0..len * dim as usize).map(|_| unit(-4096, 4096)).collect()),
        ElemType::U32 => HostData::U32((0..len).map(|_| (unit(0, 3) * 4096.0) as u32).collect()),
        ElemType::I32 => HostData::I32((0..len).map(|_| (unit(-2, 2) * 4096.0) as i32).collect()),
    }
}

fn random_param(ty: ElemType, seed: u64) -> ParamValue {
    let mut rng = Rng::new(seed);
    let mut unit = |lo: i64, hi: i64| (lo + rng.below((hi - lo + 1) as u64) as i64) as f64 / 4096.0;
    match ty {
        ElemType::Real => ParamValue::Real(unit(2048, 6144)),
        ElemType::Vec => ParamValue::Vec([unit(-4096, 4096), unit(-4096, 4096), unit(-4096, 4096)]),
        ElemType::U32 => ParamValue::U32(1 + rng.below(3) as u32),
        ElemType::I32 => ParamValue::I32(rng.below(5) as i32 - 2),
    }
}

/// The distance grid of an icosphere mesh on a dyadic lattice (spacing 1/64 from a multiple
/// of 1/64): for positions on the exact grid `(p - origin) / spacing` is exact in f32 and
/// f64, so every backend interpolates in the same cell (the gradient of a trilinear
/// interpolant jumps across cell faces).
fn mesh_grid() -> SdfPrimitive {
    let center = [0.625, 0.5, 0.375];
    let mesh = adasph_runtime::mesh::shapes::icosphere(center, 0.15, 3);
    let distance = adasph_runtime::mesh::MeshDistance::new(&mesh);
    let lo = center.map(|c| c - 0.25);
    let hi = center.map(|c| c + 0.25);
    let grid = adasph_runtime::SdfGrid::sample(lo, hi, 1.0 / 64.0, false, |p| distance.signed_distance(p)).unwrap();
    SdfPrimitive::Grid(std::sync::Arc::new(grid))
}

/// A scene boundary with every primitive kind (the distance grid in 3-D only), so that
/// `sdf` and `sdf_grad` are exercised.
fn sweep_sdf(dim: u32) -> SdfScene {
    let mut scene = sweep_primitives();
    if dim == 3 {
        scene.primitives.push(mesh_grid());
    }
    scene
}

fn sweep_primitives() -> SdfScene {
    SdfScene {
        primitives: vec![
            SdfPrimitive::Box {
                center: [0.5; 3],
                half_extents: [0.55; 3],
                inverted: true,
            },
            SdfPrimitive::Sphere {
                center: [0.3, 0.6, 0.5],
                radius: 0.15,
                inverted: false,
            },
            SdfPrimitive::Plane {
                point: [0.0, 0.1, 0.0],
                normal: [0.2, 1.0, 0.1],
            },
            SdfPrimitive::Cylinder {
                center: [0.7, 0.3, 0.5],
                axis: [0.0, 0.0, 1.0],
                radius: 0.1,
                half_length: 0.3,
                inverted: false,
            },
        ],
    }
}

/// The per-particle column of parameter `p` for the particles `ps` (positions, supports and
/// masses by name: `x`/`*_x`, `h`/`*_h`, `m`/`*_m`; `Out` zero; everything else random).
fn sweep_column(k: &KernelMeta, p: &ParamMeta, ps: &Particles, dim: u32) -> HostData {
    let n = ps.len();
    let is = |base: &str| p.name == base || p.name.ends_with(&format!("_{base}"));
    match (p.kind, p.ty) {
        (ParamKind::Out, ty) => zeros(ty, n, dim),
        (_, ElemType::Vec) if is("x") => HostData::Vec(ps.x.clone()),
        (_, ElemType::Real) if is("h") => HostData::Real(ps.h.clone()),
        (_, ElemType::Real) if is("m") => HostData::Real(ps.m.clone()),
        (_, ty) => random_column(ty, n, dim, seed_of(&[k.name, p.name, p.set.unwrap_or("")])),
    }
}

/// `len` zeros of `ty` (flattened).
fn zeros(ty: ElemType, len: usize, dim: u32) -> HostData {
    match ty {
        ElemType::Real => HostData::Real(vec![0.0; len]),
        ElemType::Vec => HostData::Vec(vec![0.0; len * dim as usize]),
        ElemType::U32 => HostData::U32(vec![0; len]),
        ElemType::I32 => HostData::I32(vec![0; len]),
    }
}

/// Host brute-force neighbours of every particle of `a` among the particles of `b`
/// (|x_a - x_b| < (h_a + h_b) / 2, in index order): the list of a second set.
fn cross_neighbors(a: &Particles, b: &Particles) -> (Vec<u32>, Vec<u32>) {
    let mut offsets = vec![0u32];
    let mut list = Vec::new();
    for i in 0..a.len() {
        for j in 0..b.len() {
            let d2: f64 = a.pos(i).iter().zip(b.pos(j)).map(|(p, q)| (p - q) * (p - q)).sum();
            let hij = 0.5 * (a.h[i] + b.h[j]);
            if d2 < hij * hij {
                list.push(j as u32);
            }
        }
        offsets.push(list.len() as u32);
    }
    (offsets, list)
}

/// Norm-wise bounds of the sweep, relative to the output's largest magnitude `scale`: a
/// kernel with random inputs may cancel (signed sums, differences of nearby values), so an
/// element's own magnitude is no measure of its rounding; the largest element's is.
/// f32 against f64: 1e-4 scale, the GPU against CPU f32: 1e-5 scale (the working bound).
/// A wrong expression on one backend is off by O(1) of the scale.
fn sweep_bounds(data: &[f64]) -> (Tolerance, Tolerance) {
    let scale = data.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-30);
    (
        Tolerance {
            rel: 64.0 * adasph_tests::F32_UNIT_ROUNDOFF,
            abs: 1e-4 * scale,
        },
        Tolerance {
            rel: 1e-5,
            abs: 1e-5 * scale,
        },
    )
}

cross_backend!(every_kernel_on_random_inputs, |backend: &mut dyn Backend,
                                               dim|
 -> Outputs {
    // Every kernel of the registry that the sweep can feed, with random inputs (exact in f32),
    // the neighbour list built once on cpu-f64, a second set with a host-built list, and an
    // SDF scene with every primitive; both SPH kernel functions.
    let mut out = Outputs::new();
    let sel = backend.selector();
    let own = neighbors_on_cpu_f64(&random_exact_particles(dim, 1500, 0.08, 0.12, 71));
    let other = random_exact_particles(dim, 800, 0.08, 0.12, 72);
    let (other_offsets, other_list) = cross_neighbors(&own.particles, &other);
    backend.set_sdf(&sweep_sdf(dim)).unwrap();
    let n = own.particles.len();
    let mut swept = Vec::new();
    for sph in SPH_KINDS {
        backend.set_sph_kernel(sph);
        for k in all_kernels()
            .into_iter()
            .filter(|k| sweepable(k) && !DEDICATED.iter().any(|(d, _)| *d == k.name))
        {
            let columns: Vec<(&str, HostData)> = k
                .params
                .iter()
                .filter(|p| p.set.is_none() && matches!(p.kind, ParamKind::Field | ParamKind::Out | ParamKind::InOut))
                .map(|p| (p.name, sweep_column(k, p, &own.particles, dim)))
                .collect();
            let set = make_set(backend, "fluid", &columns);
            let mut tags: Vec<&str> = k.params.iter().filter_map(|p| p.set).collect();
            tags.extend(k.neighbor_sets.iter().flatten());
            tags.sort();
            tags.dedup();
            let others: Vec<(&str, ParticleSet)> = tags
                .iter()
                .map(|&tag| {
                    let cols: Vec<(&str, HostData)> = k
                        .params
                        .iter()
                        .filter(|p| p.set == Some(tag))
                        .map(|p| (p.name, sweep_column(k, p, &other, dim)))
                        .collect();
                    let cols = if cols.is_empty() {
                        vec![("x", HostData::Vec(other.x.clone()))]
                    } else {
                        cols
                    };
                    (tag, make_set(backend, tag, &cols))
                })
                .collect();
            let mut launch = KernelLaunch::new(k, &set);
            let mut buffers = Vec::new();
            let mut pair_outputs = Vec::new();
            for p in k.params {
                match p.kind {
                    ParamKind::Param => {
                        launch = launch.param(p.name, random_param(p.ty, seed_of(&[k.name, p.name])));
                    }
                    ParamKind::Array => {
                        let data = random_column(p.ty, 4 * n.max(256), dim, seed_of(&[k.name, p.name]));
                        let id = backend.alloc(p.ty, data.len(dim)).unwrap();
                        backend.upload(id, &data).unwrap();
                        buffers.push(id);
                        launch = launch.buffer(p.name, id);
                    }
                    // Pair columns run parallel to the own neighbour list.
                    ParamKind::Pair => {
                        let data = random_column(p.ty, own.list.len(), dim, seed_of(&[k.name, p.name]));
                        let id = backend.alloc(p.ty, data.len(dim)).unwrap();
                        backend.upload(id, &data).unwrap();
                        buffers.push(id);
                        launch = launch.buffer(p.name, id);
                    }
                    ParamKind::PairOut => {
                        let id = backend.alloc(p.ty, own.list.len()).unwrap();
                        backend.fill(id, zero_of(p.ty)).unwrap();
                        pair_outputs.push((p.name, id));
                        buffers.push(id);
                        launch = launch.buffer(p.name, id);
                    }
                    _ => {}
                }
            }
            for (tag, s) in &others {
                launch = launch.other_set(tag, s);
            }
            for tag in k.neighbor_sets {
                let nb = match tag {
                    None => own.upload_list(backend),
                    Some(_) => NeighborBuffers {
                        offsets: upload_u32(backend, &other_offsets),
                        list: upload_u32(backend, &other_list),
                    },
                };
                buffers.extend([nb.offsets, nb.list]);
                launch = launch.neighbors(*tag, nb);
            }
            let reduced = launch
                .run(backend)
                .unwrap_or_else(|e| panic!("{sel} {dim}-D: `{}`: {e}", k.name));
            let label = |what: &str| format!("{} {sph:?} {what}", k.name);
            if let Some(r) = k.reduce {
                let v = reduced.as_real().map(|x| vec![x]).or_else(|| match &reduced {
                    adasph_runtime::ReduceValue::Vec(v) => Some(v.clone()),
                    _ => None,
                });
                match v {
                    Some(v) => {
                        // A sum is reduced in another order on each backend: (n - 1) u of the
                        // sum of |terms|, bounded here by n u of the largest-magnitude scale.
                        let order = if r.op == adasph_runtime::ReduceOp::Sum {
                            n as f64
                        } else {
                            1.0
                        };
                        let (f, g) = sweep_bounds(&v);
                        let widen = |t: Tolerance| Tolerance {
                            rel: t.rel.max(order * 2.0 * adasph_tests::F32_UNIT_ROUNDOFF),
                            abs: t.abs,
                        };
                        out.real_with(label("reduce"), &v, widen(f), widen(g));
                    }
                    None => {
                        out.reduced(label("reduce"), &reduced, Tolerance::EXACT);
                    }
                }
            }
            for p in k
                .params
                .iter()
                .filter(|p| matches!(p.kind, ParamKind::Out | ParamKind::InOut))
            {
                let data = set.download(backend, p.name).unwrap();
                match &data {
                    HostData::Real(v) | HostData::Vec(v) => {
                        let (f, g) = sweep_bounds(v);
                        out.real_with(label(p.name), v, f, g);
                    }
                    other => {
                        out.host(label(p.name), other, Tolerance::EXACT);
                    }
                }
            }
            for (name, id) in pair_outputs {
                match backend.download(id).unwrap() {
                    HostData::Real(v) | HostData::Vec(v) => {
                        let (f, g) = sweep_bounds(&v);
                        out.real_with(label(name), &v, f, g);
                    }
                    other => {
                        out.host(label(name), &other, Tolerance::EXACT);
                    }
                }
            }
            for id in buffers {
                backend.free(id);
            }
            for (_, s) in others {
                s.free(backend);
            }
            set.free(backend);
            if sph == SphKernelKind::WendlandC4 {
                swept.push(k.name);
            }
        }
    }
    eprintln!(
        "every_kernel_on_random_inputs {sel} {dim}-D: {} kernels: {swept:?}",
        swept.len()
    );
    out
});
