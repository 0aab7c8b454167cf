//! The neighbour search against a brute-force O(n^2) search, as exact sets of pairs, on
//! every backend, in 2-D and 3-D.

use adasph_backends::test_backend;
use adasph_runtime::{Backend, BackendSelector, NeighborBuffers};
use adasph_solvers::neighbors::{CellGrid, NeighborSearch};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

mod common;
use common::make_set;

fn download_u32(backend: &mut dyn Backend, id: adasph_runtime::BufferId) -> Vec<u32> {
    backend.download(id).unwrap().as_u32().unwrap().to_vec()
}

/// Whether (a, b) is a neighbour pair, evaluated in the backend's precision exactly as the
/// kernel does: r = x_a - x_b, r.r < h_ab^2, h_ab = (h_a + h_b) / 2. Also returns whether
/// the pair is within rounding of the threshold.
fn brute_pair(f64_math: bool, dim: usize, xa: &[f64], xb: &[f64], ha: f64, hb: f64) -> (bool, bool) {
    if f64_math {
        let mut d2 = 0.0f64;
        for k in 0..dim {
            let r = xa[k] - xb[k];
            d2 += r * r;
        }
        let hab = 0.5 * (ha + hb);
        let t = hab * hab;
        (d2 < t, (d2 - t).abs() <= 1e-12 * t)
    } else {
        let mut d2 = 0.0f32;
        for k in 0..dim {
            let r = xa[k] as f32 - xb[k] as f32;
            d2 += r * r;
        }
        let hab = 0.5f32 * (ha as f32 + hb as f32);
        let t = hab * hab;
        (d2 < t, (d2 - t).abs() <= 1e-5 * t)
    }
}

struct Outcome {
    pairs: usize,
    borderline_differences: usize,
}

/// Run the search and compare with brute force on the (reordered) downloaded set.
/// With `hash_only`, cells are looked up in the hash table even where the grid is small
/// enough for the dense table.
fn check(
    sel: BackendSelector,
    dim: u32,
    (lo, hi): ([f64; 3], [f64; 3]),
    x: &[f64],
    h: &[f64],
    hash_only: bool,
) -> Option<Outcome> {
    let mut backend = test_backend(sel, dim)?;
    let b = backend.as_mut();
    let n = h.len();
    let mut set = make_set(b, x, h);
    let mut search = NeighborSearch::new(dim, lo, hi);
    if hash_only {
        search = search.hash_only();
    }
    let NeighborBuffers { offsets, list } = search.update(b, &mut set).unwrap();
    if let Some(grid) = search.cells().grid().filter(|_| n > 0) {
        let small = grid.cell_count() <= adasph_solvers::neighbors::cell_structure::DENSE_CELLS_PER_PARTICLE * n;
        assert_eq!(
            search.cells().uses_dense_table(),
            small && !hash_only,
            "{sel}: the dense table is used where the grid is small"
        );
    }
    let xs = set.download(b, "x").unwrap().as_real().unwrap().to_vec();
    let hs = set.download(b, "h").unwrap().as_real().unwrap().to_vec();
    let offsets = download_u32(b, offsets);
    let list = download_u32(b, list);
    let d = dim as usize;
    assert!(offsets.len() > n, "offsets hold n + 1 entries");
    assert_eq!(offsets[0], 0);

    // The reordering is a permutation of the input (as multisets of (x, h)).
    let key = |xs: &[f64], hs: &[f64], i: usize| {
        let mut v: Vec<u32> = xs[i * d..(i + 1) * d].iter().map(|&c| (c as f32).to_bits()).collect();
        v.push((hs[i] as f32).to_bits());
        v
    };
    let mut before: Vec<Vec<u32>> = (0..n).map(|i| key(x, h, i)).collect();
    let mut after: Vec<Vec<u32>> = (0..n).map(|i| key(&xs, &hs, i)).collect();
    before.sort();
    after.sort();
    assert_eq!(before, after, "{sel}: sorting lost or duplicated particles");

    // Particles are in Morton order of their cells.
    if n > 0 {
        let h_max = hs.iter().cloned().fold(f64::MIN, f64::max);
        let grid = CellGrid::new(dim, lo, hi, h_max).unwrap();
        let morton = |c: [u32; 3]| {
            let mut k = 0u64;
            for bit in 0..16 {
                for (a, &ca) in c.iter().enumerate().take(d) {
                    k |= (((ca >> bit) & 1) as u64) << (bit * d + a);
                }
            }
            k
        };
        let keys: Vec<u64> = (0..n).map(|i| morton(grid.cell_of(&xs[i * d..(i + 1) * d]))).collect();
        assert!(
            keys.windows(2).all(|w| w[0] <= w[1]),
            "{sel}: particles are not sorted by cell"
        );
    }

    let f64_math = sel == BackendSelector::CpuF64;
    let mut pairs = 0;
    let mut borderline_differences = 0;
    for i in 0..n {
        let got: Vec<u32> = {
            let mut v = list[offsets[i] as usize..offsets[i + 1] as usize].to_vec();
            v.sort();
            v
        };
        let mut dedup = got.clone();
        dedup.dedup();
        assert_eq!(dedup.len(), got.len(), "{sel}: particle {i} lists a neighbour twice");
        for j in 0..n {
            let (is_pair, borderline) = brute_pair(
                f64_math,
                d,
                &xs[i * d..(i + 1) * d],
                &xs[j * d..(j + 1) * d],
                hs[i],
                hs[j],
            );
            let listed = got.binary_search(&(j as u32)).is_ok();
            if is_pair != listed {
                // Only a GPU's fused multiply-add may decide a pair at the threshold differently.
                assert!(
                    borderline && sel == BackendSelector::Gpu,
                    "{sel} {dim}-D: pair ({i}, {j}) brute force {is_pair}, listed {listed}"
                );
                borderline_differences += 1;
            }
            pairs += is_pair as usize;
        }
    }
    assert!(borderline_differences <= pairs / 1000 + 2);
    search.release(b);
    Some(Outcome {
        pairs,
        borderline_differences,
    })
}

fn on_all_backends(dim: u32, lo: [f64; 3], hi: [f64; 3], x: &[f64], h: &[f64], expect_pairs: Option<usize>) {
    for sel in BackendSelector::ALL {
        for hash_only in [false, true] {
            if let Some(out) = check(sel, dim, (lo, hi), x, h, hash_only) {
                if let Some(p) = expect_pairs {
                    assert_eq!(out.pairs, p, "{sel} {dim}-D: pair count");
                }
                eprintln!(
                    "{sel} {dim}-D{}: {} particles, {} pairs, {} borderline",
                    if hash_only { ", hash table only" } else { "" },
                    h.len(),
                    out.pairs,
                    out.borderline_differences
                );
            }
        }
    }
}

fn lattice(dim: u32, per_axis: usize, spacing: f64, offset: f64) -> Vec<f64> {
    let mut x = Vec::new();
    let total = per_axis.pow(dim);
    for k in 0..total {
        let mut rest = k;
        for _ in 0..dim {
            x.push(offset + (rest % per_axis) as f64 * spacing);
            rest /= per_axis;
        }
    }
    x
}

const UNIT_LO: [f64; 3] = [0.0; 3];
const UNIT_HI: [f64; 3] = [1.0; 3];

#[test]
fn uniform_lattice_matches_brute_force() {
    for dim in [2, 3] {
        let per_axis = if dim == 2 { 30 } else { 10 };
        let x = lattice(dim, per_axis, 0.1, 0.05);
        let h = vec![0.25; per_axis.pow(dim)];
        on_all_backends(dim, [0.0; 3], [3.0, 3.0, 1.0], &x, &h, None);
    }
}

#[test]
fn random_points_match_brute_force() {
    let mut rng = SmallRng::seed_from_u64(7);
    for dim in [2u32, 3] {
        let n = 1500;
        let x: Vec<f64> = (0..n * dim as usize).map(|_| rng.random::<f64>()).collect();
        let h: Vec<f64> = (0..n).map(|_| 0.05 + 0.05 * rng.random::<f64>()).collect();
        on_all_backends(dim, UNIT_LO, UNIT_HI, &x, &h, None);
    }
}

#[test]
fn one_to_eight_spread_of_support_matches_brute_force() {
    let mut rng = SmallRng::seed_from_u64(11);
    for dim in [2u32, 3] {
        let n = 1200;
        let x: Vec<f64> = (0..n * dim as usize).map(|_| rng.random::<f64>()).collect();
        // log-uniform between 0.02 and 0.16
        let h: Vec<f64> = (0..n).map(|_| 0.02 * 8f64.powf(rng.random::<f64>())).collect();
        on_all_backends(dim, UNIT_LO, UNIT_HI, &x, &h, None);
    }
}

#[test]
fn all_particles_in_one_cell_are_mutual_neighbours() {
    let mut rng = SmallRng::seed_from_u64(3);
    for dim in [2u32, 3] {
        let n = 150;
        let x: Vec<f64> = (0..n * dim as usize)
            .map(|_| 0.5 + 0.01 * rng.random::<f64>())
            .collect();
        let h = vec![0.3; n];
        on_all_backends(dim, UNIT_LO, UNIT_HI, &x, &h, Some(n * n));
    }
}

#[test]
fn points_exactly_on_cell_faces_match_brute_force() {
    // Spacing 1/16 and support 1/8 are exact in f32: every other point lies on a face of
    // the cells (size 1/8), and pairs at exactly distance h are excluded (|r| < h).
    for dim in [2u32, 3] {
        let per_axis = if dim == 2 { 17 } else { 9 };
        let x = lattice(dim, per_axis, 0.0625, 0.0);
        let h = vec![0.125; per_axis.pow(dim)];
        // Each interior point: itself, 2d axis neighbours at 1/16, and the diagonals at
        // sqrt(2)/16 (2-D: 4; 3-D: 12) and, in 3-D, sqrt(3)/16 (8); 1/8 is excluded.
        on_all_backends(dim, UNIT_LO, UNIT_HI, &x, &h, None);
    }
}

#[test]
fn one_particle_is_its_own_neighbour() {
    for dim in [2u32, 3] {
        let x = vec![0.3; dim as usize];
        on_all_backends(dim, UNIT_LO, UNIT_HI, &x, &[0.1], Some(1));
    }
}

#[test]
fn no_particles_give_an_empty_list() {
    for dim in [2u32, 3] {
        for sel in BackendSelector::ALL {
            let Some(mut backend) = test_backend(sel, dim) else {
                continue;
            };
            let b = backend.as_mut();
            let mut set = make_set(b, &[], &[]);
            let mut search = NeighborSearch::new(dim, UNIT_LO, UNIT_HI);
            let nb = search.update(b, &mut set).unwrap();
            let offsets = download_u32(b, nb.offsets);
            assert_eq!(offsets[0], 0, "{sel}");
            assert_eq!(search.stats().pairs, 0);
        }
    }
}

#[test]
fn particles_outside_the_domain_keep_exact_neighbour_sets() {
    // Clamped into the boundary cells, they still find exactly their neighbours.
    let mut rng = SmallRng::seed_from_u64(5);
    for dim in [2u32, 3] {
        let n = 600;
        let x: Vec<f64> = (0..n * dim as usize)
            .map(|_| -0.4 + 1.8 * rng.random::<f64>())
            .collect();
        let h: Vec<f64> = (0..n).map(|_| 0.08 + 0.04 * rng.random::<f64>()).collect();
        on_all_backends(dim, UNIT_LO, UNIT_HI, &x, &h, None);
    }
}

#[test]
fn lattice_neighbour_counts_equal_the_analytic_count() {
    // An interior point of a lattice with spacing 1/16 and h = 1/8 has 1 + 4 + 4 = 9 (2-D)
    // or 1 + 6 + 12 + 8 = 27 (3-D) neighbours: independent of any brute force.
    for dim in [2u32, 3] {
        let per_axis = 7;
        let x = lattice(dim, per_axis, 0.0625, 0.25);
        let h = vec![0.125; per_axis.pow(dim)];
        for sel in BackendSelector::ALL {
            let Some(mut backend) = test_backend(sel, dim) else {
                continue;
            };
            let b = backend.as_mut();
            let mut set = make_set(b, &x, &h);
            let mut search = NeighborSearch::new(dim, UNIT_LO, UNIT_HI);
            let nb = search.update(b, &mut set).unwrap();
            let xs = set.download(b, "x").unwrap().as_real().unwrap().to_vec();
            let offsets = download_u32(b, nb.offsets);
            let d = dim as usize;
            let want = if dim == 2 { 9 } else { 27 };
            let mut interior = 0;
            for i in 0..per_axis.pow(dim) {
                let p = &xs[i * d..(i + 1) * d];
                let inside = p.iter().all(|&c| c > 0.25 + 0.01 && c < 0.25 + 6.0 * 0.0625 - 0.01);
                if inside {
                    interior += 1;
                    assert_eq!(offsets[i + 1] - offsets[i], want, "{sel} {dim}-D: particle at {p:?}");
                }
            }
            assert_eq!(interior, 5usize.pow(dim));
        }
    }
}
