//! Adaptivity's passes on a real particle set, on every backend: merging and sharing move
//! mass and momentum without losing any (host sums in f64), splitting places the children at
//! the pattern's offsets with its mass fractions and the support that follows their mass, the
//! surface distance matches the geometric distance to a block's free faces, and a sizing
//! function supplied by the caller (here a DSL kernel of this file) drives the passes.

use adasph_backends::test_backend;
use adasph_runtime::scene::{AdaptivitySpec, SplitPatternChoice};
use adasph_runtime::sph_kernel::w_of;
use adasph_runtime::{
    Backend, BackendSelector, ElemType, FieldPlan, HostData, KernelLaunch, KernelMeta, ParamValue, ParticleSet,
    RuntimeError, SVec, SphKernelKind, kernel,
};
use adasph_solvers::adaptivity::surface_distance::{CENTROID_FRACTION, flat_surface_centroid_offset, spray_neighbors};
use adasph_solvers::adaptivity::{Adaptivity, SizingContext, SizingFunction, SurfaceDistanceSizing};
use adasph_solvers::neighbors::NeighborSearch;
use adasph_solvers::simulation::lattice_mass;
use adasph_solvers::split_patterns::{PatternKind, pattern_table};

/// target_i = m_i * (left_ratio if x_i < split_x else right_ratio).
#[kernel]
pub fn target_by_region(
    x: Field<Vec>,
    m: Field<Real>,
    split_x: Param<Real>,
    left_ratio: Param<Real>,
    right_ratio: Param<Real>,
    target_mass: Out<Real>,
) {
    target_mass[i] = m[i] * select(component(x[i], 0) < split_x, left_ratio, right_ratio);
}

/// A caller's sizing function: a fixed mass ratio on either side of a plane.
struct RegionSizing {
    split_x: f64,
    left_ratio: f64,
    right_ratio: f64,
}

impl RegionSizing {
    /// Every particle's target is its own mass: nothing adapts.
    fn keep() -> Self {
        RegionSizing {
            split_x: 1e9,
            left_ratio: 1.0,
            right_ratio: 1.0,
        }
    }
}

impl SizingFunction for RegionSizing {
    fn name(&self) -> &'static str {
        "region"
    }
    fn kernels(&self) -> Vec<&'static KernelMeta> {
        vec![&target_by_region]
    }
    fn compute(&mut self, backend: &mut dyn Backend, ctx: &SizingContext<'_>) -> Result<(), RuntimeError> {
        KernelLaunch::new(&target_by_region, ctx.fluid)
            .real("split_x", self.split_x)
            .real("left_ratio", self.left_ratio)
            .real("right_ratio", self.right_ratio)
            .run(backend)?;
        Ok(())
    }
}

const SPACING: f64 = 0.01;
const REST_DENSITY: f64 = 1000.0;

struct Setup {
    backend: Box<dyn Backend>,
    fluid: ParticleSet,
    search: NeighborSearch,
    adaptivity: Adaptivity,
    mass: f64,
    h: f64,
}

/// An `nx` x `ny` lattice at SPACING, moving with a velocity that varies per particle (so
/// that momentum conservation is not trivially true), with the adaptivity module of `sizing`.
/// `adaptivity.transfer_steps` of the lattice tests: a merge drains over about ten passes.
const TRANSFER_STEPS: u32 = 10;

fn setup(sel: BackendSelector, nx: usize, ny: usize, sizing: Box<dyn SizingFunction>) -> Option<Setup> {
    let mut backend = test_backend(sel, 2)?;
    let b = backend.as_mut();
    let h = 2.0 * SPACING;
    let mass = lattice_mass(SphKernelKind::WendlandC4, 2, SPACING, h, REST_DENSITY);
    let spec = AdaptivitySpec {
        split_pattern: SplitPatternChoice::Regular,
        transfer_steps: TRANSFER_STEPS,
        ..AdaptivitySpec::default()
    };
    let adaptivity = Adaptivity::new(b, &spec, sizing, SphKernelKind::WendlandC4, 2.0, REST_DENSITY, mass, h).unwrap();
    let mut plan = FieldPlan::new("fluid");
    for (name, ty) in [
        ("x", ElemType::Vec),
        ("v", ElemType::Vec),
        ("m", ElemType::Real),
        ("h", ElemType::Real),
        ("rho", ElemType::Real),
        ("boundary_density", ElemType::Real),
    ] {
        plan.initialise(name, ty).unwrap();
    }
    for (name, _) in adaptivity.initial_fields() {
        plan.initialise(name, ElemType::Real).unwrap();
    }
    plan.add_module("adaptivity", &adaptivity.kernels()).unwrap();
    plan.validate().unwrap();
    let n = nx * ny;
    let fluid = ParticleSet::allocate_with_capacity(b, &plan, n, n).unwrap();
    let mut x = Vec::new();
    let mut v = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            x.extend_from_slice(&[(i as f64 + 0.5) * SPACING, (j as f64 + 0.5) * SPACING]);
            v.extend_from_slice(&[0.1 + 0.01 * i as f64, -0.02 * j as f64]);
        }
    }
    fluid.upload(b, "x", &HostData::Vec(x)).unwrap();
    fluid.upload(b, "v", &HostData::Vec(v)).unwrap();
    fluid.upload(b, "m", &HostData::Real(vec![mass; n])).unwrap();
    fluid.upload(b, "h", &HostData::Real(vec![h; n])).unwrap();
    fluid.fill(b, "rho", ParamValue::Real(REST_DENSITY)).unwrap();
    // No walls.
    fluid.fill(b, "boundary_density", ParamValue::Real(0.0)).unwrap();
    for (name, value) in adaptivity.initial_fields() {
        fluid.fill(b, name, ParamValue::Real(value)).unwrap();
    }
    let lo = [-1.0, -1.0, 0.0];
    let hi = [2.0, 2.0, 0.0];
    Some(Setup {
        backend,
        fluid,
        search: NeighborSearch::new(2, lo, hi),
        adaptivity,
        mass,
        h,
    })
}

fn real(set: &ParticleSet, b: &mut dyn Backend, name: &str) -> Vec<f64> {
    set.download(b, name).unwrap().as_real().unwrap().to_vec()
}

/// (total mass, total momentum), summed in f64 in a fixed order.
fn totals(set: &ParticleSet, b: &mut dyn Backend) -> (f64, [f64; 2]) {
    let m = real(set, b, "m");
    let v = real(set, b, "v");
    let mut order: Vec<usize> = (0..m.len()).collect();
    order.sort_by(|a, c| m[*a].total_cmp(&m[*c]));
    let mut mass = 0.0;
    let mut p = [0.0; 2];
    for k in order {
        mass += m[k];
        p[0] += m[k] * v[2 * k];
        p[1] += m[k] * v[2 * k + 1];
    }
    (mass, p)
}

fn pass(s: &mut Setup) -> adasph_solvers::adaptivity::AdaptStats {
    let b = s.backend.as_mut();
    let nb = s.search.update(b, &mut s.fluid).unwrap();
    s.adaptivity.adapt(b, &mut s.fluid, nb, &mut |_, _| Ok(())).unwrap()
}

/// Relative rounding allowance of a backend's scalar.
fn tolerance(sel: BackendSelector) -> f64 {
    if sel == BackendSelector::CpuF64 { 1e-12 } else { 2e-6 }
}

#[test]
fn merging_removes_particles_and_conserves_mass_and_momentum() {
    for sel in BackendSelector::ALL {
        // Every particle wants 8 times its mass: all are merge candidates.
        let sizing = RegionSizing {
            split_x: 1e9,
            left_ratio: 8.0,
            right_ratio: 8.0,
        };
        let Some(mut s) = setup(sel, 20, 20, Box::new(sizing)) else {
            continue;
        };
        let (m0, p0) = totals(&s.fluid, s.backend.as_mut());
        let n0 = s.fluid.len();
        let (mut merges, mut drains) = (0, 0);
        for k in 0..150 {
            let st = pass(&mut s);
            merges += st.merges as usize;
            drains += st.drains as usize;
            assert_eq!(st.splits, 0, "{sel}");
            // Mass moves gradually: no particle is removed before it has drained.
            if k < TRANSFER_STEPS as usize / 2 {
                assert_eq!(st.merges, 0, "{sel}: pass {k}");
            }
        }
        assert!(drains > merges, "{sel}: {drains} drains, {merges} merges");
        let (m1, p1) = totals(&s.fluid, s.backend.as_mut());
        let tol = tolerance(sel);
        assert!(merges > 20, "{sel}: {merges} merges");
        assert!(s.fluid.len() < n0, "{sel}: {} of {n0}", s.fluid.len());
        assert!(((m1 - m0) / m0).abs() <= tol, "{sel}: mass {m0} -> {m1}");
        for k in 0..2 {
            assert!(
                (p1[k] - p0[k]).abs() <= tol * 10.0 * p0[k].abs().max(1e-3),
                "{sel}: momentum {p0:?} -> {p1:?}"
            );
        }
        // Mass went to neighbours: the largest particle grew, none was lost.
        let m = real(&s.fluid, s.backend.as_mut(), "m");
        assert!(m.iter().all(|&x| x > 0.0), "{sel}");
        assert!(m.iter().cloned().fold(0.0, f64::max) > 1.5 * s.mass, "{sel}");
        // Every support follows its mass, except that a merge candidate's never shrinks
        // (a draining particle keeps its neighbourhood), and none is below that of half the
        // finest mass.
        let h = real(&s.fluid, s.backend.as_mut(), "h");
        let heaviest = s.h * (m.iter().cloned().fold(0.0, f64::max) / s.mass).sqrt();
        for (mi, hi) in m.iter().zip(&h) {
            let want = s.h * (mi.max(0.5 * s.mass) / s.mass).sqrt();
            assert!(*hi >= want * (1.0 - 1e-5), "{sel}: h {hi} for m {mi}, want {want}");
            assert!(
                *hi <= heaviest * (1.0 + 1e-5),
                "{sel}: h {hi} above the heaviest's {heaviest}"
            );
        }
        eprintln!("{sel}: {merges} merges, {n0} -> {} particles", s.fluid.len());
    }
}

#[test]
fn sharing_moves_the_excess_to_smaller_neighbours() {
    for sel in BackendSelector::ALL {
        // Left half 30 % too heavy (share), right half 25 % too light (receivers): the
        // givers offer more than the receivers next to them lack.
        let sizing = RegionSizing {
            split_x: 0.1,
            left_ratio: 1.0 / 1.3,
            right_ratio: 1.0 / 0.75,
        };
        let Some(mut s) = setup(sel, 20, 10, Box::new(sizing)) else {
            continue;
        };
        let (m0, p0) = totals(&s.fluid, s.backend.as_mut());
        let st = pass(&mut s);
        assert_eq!(st.splits + st.merges, 0, "{sel}: {st:?}");
        // Only the givers next to the plane reach receivers (support 2 spacings).
        assert!(st.shares >= 10, "{sel}: {st:?}");
        let (m1, p1) = totals(&s.fluid, s.backend.as_mut());
        let tol = tolerance(sel);
        assert!(((m1 - m0) / m0).abs() <= tol, "{sel}: mass {m0} -> {m1}");
        for k in 0..2 {
            assert!((p1[k] - p0[k]).abs() <= tol * 10.0 * p0[k].abs().max(1e-3), "{sel}");
        }
        let x = real(&s.fluid, s.backend.as_mut(), "x");
        let m = real(&s.fluid, s.backend.as_mut(), "m");
        let giver_target = s.mass / 1.3;
        let receiver_target = s.mass / 0.75;
        let mut gave = 0;
        for (k, mk) in m.iter().enumerate() {
            if x[2 * k] < 0.1 {
                // A giver keeps at least its target and gives at most its excess.
                assert!(
                    *mk >= giver_target * (1.0 - 1e-6) && *mk <= s.mass * (1.0 + 1e-6),
                    "{sel}: giver mass {mk}"
                );
                gave += (*mk < s.mass * (1.0 - 1e-6)) as usize;
            } else {
                // A receiver gains, but never beyond its target.
                assert!(*mk >= s.mass * (1.0 - 1e-6), "{sel}: a receiver lost mass: {mk}");
                assert!(
                    *mk <= receiver_target * (1.0 + 1e-6),
                    "{sel}: a receiver overshot: {mk}"
                );
            }
        }
        // Every giver that lost a visible part of its mass is counted (givers two columns
        // from the plane give amounts below the 1e-6 resolution of this check).
        assert!(
            gave >= 10 && gave <= st.shares as usize,
            "{sel}: {gave} of {}",
            st.shares
        );
    }
}

/// A 6 x 5 lattice whose left column wants a quarter of its mass: lambda = 4, four children
/// each.
fn left_column_splits(sel: BackendSelector) -> Option<Setup> {
    let sizing = RegionSizing {
        split_x: SPACING,
        left_ratio: 0.25,
        right_ratio: 1.0,
    };
    setup(sel, 6, 5, Box::new(sizing))
}

#[test]
fn splitting_places_children_by_the_pattern() {
    let table = pattern_table(PatternKind::Regular, 2, SphKernelKind::WendlandC4, 2.0).unwrap();
    for sel in BackendSelector::ALL {
        let Some(mut s) = left_column_splits(sel) else {
            continue;
        };
        let (m0, p0) = totals(&s.fluid, s.backend.as_mut());
        let x_before = real(&s.fluid, s.backend.as_mut(), "x");
        let st = pass(&mut s);
        assert_eq!(st.splits, 5, "{sel}: {st:?}");
        assert_eq!(s.fluid.len(), 30 + 5 * 3, "{sel}");
        let (m1, p1) = totals(&s.fluid, s.backend.as_mut());
        let tol = tolerance(sel);
        assert!(((m1 - m0) / m0).abs() <= tol, "{sel}: mass {m0} -> {m1}");
        for k in 0..2 {
            assert!((p1[k] - p0[k]).abs() <= tol * 10.0 * p0[k].abs().max(1e-3), "{sel}");
        }
        // Every parent of the left column appears as its 4 children at x_p + h o_c.
        let x = real(&s.fluid, s.backend.as_mut(), "x");
        let m = real(&s.fluid, s.backend.as_mut(), "m");
        let h = real(&s.fluid, s.backend.as_mut(), "h");
        let blend = real(&s.fluid, s.backend.as_mut(), "blend");
        let first = 4 * 3 / 2 - 1;
        let parents: Vec<[f64; 2]> = (0..30)
            .map(|k| [x_before[2 * k], x_before[2 * k + 1]])
            .filter(|p| p[0] < SPACING)
            .collect();
        assert_eq!(parents.len(), 5);
        for p in &parents {
            for c in 0..4 {
                let o = &table.offsets[2 * (first + c)..2 * (first + c) + 2];
                let want = [p[0] + s.h * o[0], p[1] + s.h * o[1]];
                let found = (0..s.fluid.len())
                    .find(|&k| (x[2 * k] - want[0]).abs() < 1e-6 && (x[2 * k + 1] - want[1]).abs() < 1e-6);
                let k = found.unwrap_or_else(|| panic!("{sel}: no child at {want:?}"));
                let mc = s.mass * table.mass_fractions[first + c];
                assert!(
                    (m[k] - mc).abs() <= 1e-6 * s.mass,
                    "{sel}: child mass {} want {mc}",
                    m[k]
                );
                // A child starts with the support of its mass, h_f (m_c / m_f)^(1/2) (floored
                // at half the finest mass), and blending.
                let own = s.h * (mc.max(0.5 * s.mass) / s.mass).sqrt();
                assert!(
                    (h[k] - own).abs() <= 1e-5 * own,
                    "{sel}: child support {} want {own}",
                    h[k]
                );
                assert_eq!(blend[k], 1.0, "{sel}: a child starts blending");
            }
        }
        // Over the blend the children keep the support of their mass, their blend weight
        // falls linearly (half-way after half the blend), and none splits again while it
        // blends (this sizing asks every left particle for a quarter of its mass, so they
        // would).
        for pass_number in 1..BLEND_STEPS {
            let st = pass(&mut s);
            assert_eq!(st.splits, 0, "{sel}: a blending child split in pass {pass_number}");
            if pass_number == BLEND_STEPS / 2 {
                let m = real(&s.fluid, s.backend.as_mut(), "m");
                let h = real(&s.fluid, s.backend.as_mut(), "h");
                let blend = real(&s.fluid, s.backend.as_mut(), "blend");
                let x = real(&s.fluid, s.backend.as_mut(), "x");
                // The 20 children, and the 5 neighbours of the next column (blending.rs).
                let children: Vec<usize> = (0..s.fluid.len())
                    .filter(|&k| blend[k] > 0.0 && x[2 * k] < SPACING)
                    .collect();
                assert_eq!(children.len(), 20, "{sel}");
                assert_eq!(blend.iter().filter(|&&b| b > 0.0).count(), 25, "{sel}");
                for k in children {
                    assert!((blend[k] - 0.5).abs() <= 1e-6, "{sel}: blend {}", blend[k]);
                    let own = s.h * (m[k].max(0.5 * s.mass) / s.mass).sqrt();
                    let want = own;
                    assert!(
                        (h[k] - want).abs() <= 1e-5 * want,
                        "{sel}: support {} want {want}",
                        h[k]
                    );
                }
            }
        }
    }
}

/// A particle whose support is above that of its mass and which is no merge candidate (here
/// the whole lattice's, at 1.6 times, every particle kept) shrinks it by the factor
/// 1 - 1 / (d `transfer_steps`) per pass down to that of its mass, not at once: a drained
/// particle that stops draining would otherwise multiply its own term m W(0, h) by 1.6^d in
/// one pass (in the 3-D double dam break such a particle, then split, sent its children off
/// at 17 m/s).
#[test]
fn a_held_support_shrinks_gradually_to_that_of_its_mass() {
    for sel in BackendSelector::ALL {
        let Some(mut s) = setup(sel, 8, 8, Box::new(RegionSizing::keep())) else {
            continue;
        };
        let n = s.fluid.len();
        s.fluid
            .upload(s.backend.as_mut(), "h", &HostData::Real(vec![1.6 * s.h; n]))
            .unwrap();
        let factor = 1.0 - 1.0 / (2.0 * TRANSFER_STEPS as f64);
        let mut want = 1.6 * s.h;
        for pass_number in 0..12 {
            let st = pass(&mut s);
            assert_eq!(st.splits + st.merges + st.shares, 0, "{sel}: {st:?}");
            want = (want * factor).max(s.h);
            for hk in real(&s.fluid, s.backend.as_mut(), "h") {
                assert!(
                    (hk - want).abs() <= 1e-5 * want,
                    "{sel}: pass {pass_number}: h {hk}, want {want}"
                );
            }
        }
        assert_eq!(want, s.h, "{sel}: 1.6 x 0.95^10 < 1");
    }
}

/// A parent whose support is still above that of its mass places its children by the support
/// of its mass, h(m_p) o_c: the patterns are optimised for it.
#[test]
fn a_parent_with_a_held_support_splits_by_the_support_of_its_mass() {
    let table = pattern_table(PatternKind::Regular, 2, SphKernelKind::WendlandC4, 2.0).unwrap();
    for sel in BackendSelector::ALL {
        let Some(mut s) = left_column_splits(sel) else {
            continue;
        };
        s.fluid
            .upload(s.backend.as_mut(), "h", &HostData::Real(vec![1.5 * s.h; 30]))
            .unwrap();
        let x_before = real(&s.fluid, s.backend.as_mut(), "x");
        assert_eq!(pass(&mut s).splits, 5, "{sel}");
        let x = real(&s.fluid, s.backend.as_mut(), "x");
        let first = 4 * 3 / 2 - 1;
        for p in (0..30).filter(|&k| x_before[2 * k] < SPACING) {
            for c in 0..4 {
                let o = &table.offsets[2 * (first + c)..2 * (first + c) + 2];
                let want = [x_before[2 * p] + s.h * o[0], x_before[2 * p + 1] + s.h * o[1]];
                assert!(
                    (0..s.fluid.len())
                        .any(|k| (x[2 * k] - want[0]).abs() < 1e-6 && (x[2 * k + 1] - want[1]).abs() < 1e-6),
                    "{sel}: no child at {want:?}"
                );
            }
        }
    }
}

/// rho_i = sum_j m_j W(x_i - x_j, (h_i + h_j) / 2) over every pair, self included: the
/// brute-force O(n^2) sum.
fn summed_density(set: &ParticleSet, b: &mut dyn Backend) -> Vec<f64> {
    let (x, m, h) = (real(set, b, "x"), real(set, b, "m"), real(set, b, "h"));
    (0..m.len())
        .map(|i| {
            (0..m.len())
                .map(|j| {
                    let r = SVec::<f64, 2>([x[2 * i] - x[2 * j], x[2 * i + 1] - x[2 * j + 1]]);
                    m[j] * w_of::<f64, 2>(SphKernelKind::WendlandC4, r, 0.5 * (h[i] + h[j]))
                })
                .sum()
        })
        .collect()
}

#[test]
fn split_density_jumps_are_blended_out() {
    for sel in BackendSelector::ALL {
        let Some(mut s) = left_column_splits(sel) else {
            continue;
        };
        // The step's densities, distinct per particle: the blend must not start from them but
        // from the density summed at the pass (the block's free edges sum less than rho0).
        let before: Vec<f64> = (0..30).map(|k| REST_DENSITY * (1.0 + 1e-3 * k as f64)).collect();
        s.fluid
            .upload(s.backend.as_mut(), "rho", &HostData::Real(before))
            .unwrap();
        let x_before = real(&s.fluid, s.backend.as_mut(), "x");
        let summed_before = summed_density(&s.fluid, s.backend.as_mut());
        let parents: Vec<usize> = (0..30).filter(|&k| x_before[2 * k] < SPACING).collect();
        assert_eq!(pass(&mut s).splits, 5, "{sel}");
        let b = s.backend.as_mut();
        let (x, blend) = (real(&s.fluid, b, "x"), real(&s.fluid, b, "blend"));
        // What each particle summed before the split: a child its parent's density (the
        // nearest parent position), a kept particle its own (it is at its old position).
        let origin: Vec<usize> = (0..s.fluid.len())
            .map(|k| {
                let d2 = |q: usize| (x[2 * k] - x_before[2 * q]).powi(2) + (x[2 * k + 1] - x_before[2 * q + 1]).powi(2);
                (0..30).min_by(|&a, &c| d2(a).total_cmp(&d2(c))).unwrap()
            })
            .collect();
        let reference: Vec<f64> = origin.iter().map(|&q| summed_before[q]).collect();
        // Blending: the 20 children and every kept particle within a support of a parent.
        let mut blending_kept = 0;
        for k in 0..s.fluid.len() {
            let to_parent = parents
                .iter()
                .map(|&q| ((x[2 * k] - x_before[2 * q]).powi(2) + (x[2 * k + 1] - x_before[2 * q + 1]).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            if x[2 * k] > SPACING && to_parent < 0.98 * s.h {
                assert_eq!(
                    blend[k], 1.0,
                    "{sel}: a neighbour of a split at {to_parent} does not blend"
                );
                blending_kept += 1;
            }
            if x[2 * k] > SPACING && to_parent > 1.02 * s.h {
                assert_eq!(blend[k], 0.0, "{sel}: a particle {to_parent} from every split blends");
            }
        }
        // The next column's 5 (one spacing and the diagonal, 0.71 h, from a parent).
        assert_eq!(blending_kept, 5, "{sel}");
        // First summation after the split: the jump is hidden in full. Then it fades by
        // 1 / blend_steps per pass: rho = rho_sum + beta (rho_pre - rho_sum_first).
        let first = summed_density(&s.fluid, b);
        let tol = 10.0 * tolerance(sel) * REST_DENSITY;
        for pass_number in 0..3 {
            let b = s.backend.as_mut();
            // The summation as if the particles had moved since: a change the blend must pass
            // on in full (blending the density instead, beta rho_pre + (1 - beta) rho_sum,
            // would pass on 1 - beta of it).
            let sum: Vec<f64> = (0..first.len())
                .map(|k| first[k] + pass_number as f64 * (1.0 + (k % 3) as f64))
                .collect();
            s.fluid.upload(b, "rho", &HostData::Real(sum.clone())).unwrap();
            s.adaptivity.blend_density(b, &s.fluid).unwrap();
            let (rho, blend) = (real(&s.fluid, b, "rho"), real(&s.fluid, b, "blend"));
            for k in 0..rho.len() {
                let want = if blend[k] > 0.0 {
                    assert!(
                        (blend[k] - (1.0 - pass_number as f64 / BLEND_STEPS as f64)).abs() < 1e-6,
                        "{sel}"
                    );
                    sum[k] + blend[k] * (reference[k] - first[k])
                } else {
                    sum[k]
                };
                assert!(
                    (rho[k] - want).abs() <= tol,
                    "{sel} pass {pass_number}: rho {} want {want}",
                    rho[k]
                );
            }
            // The jump is real: the split moved the summed density of some child or neighbour
            // by more than 0.5 % (the regular 2-D pattern of 4 errs by up to 4.8 %).
            if pass_number == 0 {
                let jump = (0..rho.len())
                    .filter(|&k| blend[k] > 0.0)
                    .map(|k| (first[k] - reference[k]).abs())
                    .fold(0.0, f64::max);
                assert!(jump > 5.0, "{sel}: largest jump {jump}");
            }
            // Keep the rho of the blend (the next pass's neighbours would start from it), and
            // advance the blend; the children do not split again while they blend.
            assert_eq!(pass(&mut s).splits, 0, "{sel}");
        }
    }
}

/// `adaptivity.blend_steps` (its default).
const BLEND_STEPS: u32 = 30;

/// The surface-distance sizing of the lattice tests, with one particle size everywhere (the
/// distance alone is checked).
fn uniform_surface_sizing() -> SurfaceDistanceSizing {
    let h = 2.0 * SPACING;
    SurfaceDistanceSizing {
        finest_mass: lattice_mass(SphKernelKind::WendlandC4, 2, SPACING, h, REST_DENSITY),
        finest_spacing: SPACING,
        finest_support: h,
        coarsening_distance: 1e9,
        grading: 0.25,
        spacing_ratio_max: 1.0,
        distance_max: 0.2,
        centroid_offset: CENTROID_FRACTION * flat_surface_centroid_offset(SphKernelKind::WendlandC4, 2, 2.0),
        spray_neighbors: spray_neighbors(2, 2.0),
    }
}

/// One neighbour search, density summation and adaptation pass; the positions and surface
/// distances after it.
fn sum_and_adapt(s: &mut Setup) -> (Vec<f64>, Vec<f64>) {
    let b = s.backend.as_mut();
    let nb = s.search.update(b, &mut s.fluid).unwrap();
    KernelLaunch::new(&adasph_solvers::density::density, &s.fluid)
        .neighbors(None, nb)
        .run(b)
        .unwrap();
    s.adaptivity.adapt(b, &mut s.fluid, nb, &mut |_, _| Ok(())).unwrap();
    let x = real(&s.fluid, s.backend.as_mut(), "x");
    let d = real(&s.fluid, s.backend.as_mut(), "surface_distance");
    (x, d)
}

#[test]
fn surface_distance_is_the_distance_to_the_free_faces() {
    for sel in BackendSelector::ALL {
        let (nx, ny) = (30, 30);
        let Some(mut s) = setup(sel, nx, ny, Box::new(uniform_surface_sizing())) else {
            continue;
        };
        // The summed density of a block in free space: below the rest density at its faces.
        let (x, d) = sum_and_adapt(&mut s);
        let side = nx as f64 * SPACING;
        let mut worst: f64 = 0.0;
        for k in 0..d.len() {
            let (px, py) = (x[2 * k], x[2 * k + 1]);
            let face = px.min(py).min(side - px).min(side - py);
            // Surface particles are the outer layer(s), half a spacing inside the face.
            worst = worst.max((d[k] - (face - 0.5 * SPACING).max(0.0)).abs());
        }
        // Relaxation along neighbour links overestimates the straight distance by at most
        // a fraction of the support; the surface layer is up to two spacings thick.
        assert!(worst <= 2.0 * SPACING + 1e-6, "{sel}: worst deviation {worst}");
        let centre = (0..d.len()).map(|k| d[k]).fold(0.0, f64::max);
        assert!(
            (centre - (0.5 * side - 0.5 * SPACING)).abs() <= 2.0 * SPACING,
            "{sel}: centre {centre}"
        );
    }
}

/// Spray is surface: a lone droplet and a pair above the block (their neighbour centroids on
/// or between themselves, so the centroid test alone misses them) have distance 0, and the
/// block's own distances stay those of its faces.
#[test]
fn lone_droplets_and_pairs_are_surface_particles() {
    for sel in BackendSelector::ALL {
        let (nx, ny) = (20, 20);
        let Some(mut s) = setup(sel, nx, ny, Box::new(uniform_surface_sizing())) else {
            continue;
        };
        let b = s.backend.as_mut();
        let side = nx as f64 * SPACING;
        // The top row's first three particles leave the block: one alone, two as a pair.
        let mut x = real(&s.fluid, b, "x");
        let top = (ny - 1) * nx;
        let spray = [
            [0.3 * side, side + 6.0 * SPACING],
            [0.7 * side, side + 6.0 * SPACING],
            [0.7 * side + SPACING, side + 6.0 * SPACING],
        ];
        for (k, p) in spray.iter().enumerate() {
            x[2 * (top + k)] = p[0];
            x[2 * (top + k) + 1] = p[1];
        }
        s.fluid.upload(b, "x", &HostData::Vec(x)).unwrap();
        let (x, d) = sum_and_adapt(&mut s);
        let mut found = 0;
        for k in 0..d.len() {
            let p = [x[2 * k], x[2 * k + 1]];
            if spray
                .iter()
                .any(|q| (q[0] - p[0]).abs() < 1e-6 && (q[1] - p[1]).abs() < 1e-6)
            {
                found += 1;
                assert_eq!(d[k], 0.0, "{sel}: spray at ({}, {}) has distance {}", p[0], p[1], d[k]);
            }
        }
        assert_eq!(found, 3, "{sel}");
        let centre = d.iter().copied().fold(0.0, f64::max);
        assert!(
            (centre - (0.5 * side - 0.5 * SPACING)).abs() <= 2.0 * SPACING,
            "{sel}: centre {centre}"
        );
    }
}

/// Inside a block of mixed masses that the pressure solve left under-dense, the density and
/// centroid tests alone take particles for surface particles (a 3-D double dam break split
/// 664 particles in one pass for it); their neighbourhood has no free side, so they are not.
#[test]
fn an_under_dense_interior_of_mixed_masses_is_not_a_surface() {
    for sel in BackendSelector::ALL {
        let (nx, ny) = (30, 30);
        let Some(mut s) = setup(sel, nx, ny, Box::new(uniform_surface_sizing())) else {
            continue;
        };
        let b = s.backend.as_mut();
        // Every fourth column of the lattice four times heavier: the centroid of a particle
        // beside one lies towards it.
        let mut m = real(&s.fluid, b, "m");
        for (k, mk) in m.iter_mut().enumerate() {
            if (k % nx) % 4 == 1 {
                *mk *= 4.0;
            }
        }
        s.fluid.upload(b, "m", &HostData::Real(m)).unwrap();
        // Under-dense everywhere, as DFSPH's non-negative pressures can leave a region.
        s.fluid.fill(b, "rho", ParamValue::Real(0.85 * REST_DENSITY)).unwrap();
        let nb = s.search.update(b, &mut s.fluid).unwrap();
        s.adaptivity.adapt(b, &mut s.fluid, nb, &mut |_, _| Ok(())).unwrap();
        let x = real(&s.fluid, s.backend.as_mut(), "x");
        let d = real(&s.fluid, s.backend.as_mut(), "surface_distance");
        let side = nx as f64 * SPACING;
        let (mut interior, mut faces) = (0, 0);
        for k in 0..d.len() {
            let (px, py) = (x[2 * k], x[2 * k + 1]);
            let face = px.min(py).min(side - px).min(side - py);
            if face > 4.0 * SPACING {
                interior += 1;
                assert!(
                    d[k] > 2.0 * SPACING,
                    "{sel}: interior particle at ({px}, {py}) has distance {}",
                    d[k]
                );
            } else if face < SPACING && d[k] == 0.0 {
                faces += 1;
            }
        }
        assert!(interior > 400, "{sel}: {interior} interior particles");
        // Most of the outer layer still is the surface (80 of its 116 particles; beside a
        // heavy column the centroid, and so the free cone, tilts onto a neighbour in the row).
        assert!(
            faces >= 2 * (nx - 4),
            "{sel}: {faces} surface particles in the outer layer"
        );
    }
}

#[test]
fn particle_sets_grow_shrink_and_regather_within_their_capacity() {
    for sel in BackendSelector::ALL {
        let Some(mut backend) = test_backend(sel, 2) else {
            continue;
        };
        let b = backend.as_mut();
        let mut plan = FieldPlan::new("fluid");
        plan.initialise("x", ElemType::Vec).unwrap();
        plan.initialise("m", ElemType::Real).unwrap();
        let mut set = ParticleSet::allocate_with_capacity(b, &plan, 3, 4).unwrap();
        assert_eq!((set.len(), set.capacity()), (3, 4));
        set.upload(b, "x", &HostData::Vec(vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]))
            .unwrap();
        set.upload(b, "m", &HostData::Real(vec![1.0, 2.0, 3.0])).unwrap();
        // Downloads give the particles, not the capacity.
        assert_eq!(set.download(b, "m").unwrap(), HostData::Real(vec![1.0, 2.0, 3.0]));
        // Particle 0 removed, particle 2 duplicated: 3 -> 4 particles in one gather.
        let perm = b.alloc(ElemType::U32, 4).unwrap();
        b.upload(perm, &HostData::U32(vec![1, 2, 2, 1])).unwrap();
        set.gather_all_into(b, perm, 4).unwrap();
        assert_eq!(set.len(), 4);
        assert_eq!(set.download(b, "m").unwrap(), HostData::Real(vec![2.0, 3.0, 3.0, 2.0]));
        assert_eq!(
            set.download(b, "x").unwrap(),
            HostData::Vec(vec![2.0, 3.0, 4.0, 5.0, 4.0, 5.0, 2.0, 3.0])
        );
        // Past the capacity: an error, nothing changed; reserve keeps the values.
        assert!(matches!(
            set.set_len(5),
            Err(RuntimeError::OverCapacity {
                want: 5,
                capacity: 4,
                ..
            })
        ));
        set.reserve(b, 10).unwrap();
        assert_eq!(set.capacity(), 10);
        assert_eq!(set.download(b, "m").unwrap(), HostData::Real(vec![2.0, 3.0, 3.0, 2.0]));
        set.set_len(2).unwrap();
        assert_eq!(set.download(b, "m").unwrap(), HostData::Real(vec![2.0, 3.0]));
    }
}

#[test]
fn the_adaptive_dam_break_keeps_its_mass_while_it_adapts() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/dam_break_adaptive_2d.json");
    for sel in BackendSelector::ALL {
        // a/dx = 20 (the scene is a/dx = 60): seconds, and stable for these steps.
        let scene = adasph_runtime::scene::Scene::load(
            &path,
            &[
                "particle_spacing=0.0028575".to_string(),
                "time.dt_max=0.001".to_string(),
                "adaptivity.initial_sampling=uniform".to_string(),
                "adaptivity.transfer_steps=10".to_string(),
                "adaptivity.every=1".to_string(),
            ],
        )
        .unwrap();
        let Some(backend) = test_backend(sel, 2) else {
            continue;
        };
        let mut sim = adasph_solvers::simulation::Simulation::with_backend(scene, backend).unwrap();
        let m0 = sim.fluid_mass().unwrap();
        let n0 = sim.particles();
        let (mut merges, mut shares) = (0, 0);
        for _ in 0..40 {
            let st = sim.step().unwrap();
            merges += st.adapt.merges;
            shares += st.adapt.shares;
            assert_eq!(st.escaped, 0, "{sel}");
            assert!(st.levels >= 1, "{sel}");
            assert!(
                st.adapt.min_mass > 0.0 && st.adapt.max_mass >= st.adapt.min_mass,
                "{sel}"
            );
            let drift = ((st.fluid_mass - m0) / m0).abs();
            assert!(drift <= 1e-6, "{sel}: step {}: mass drift {drift:e}", st.step);
        }
        assert!(merges > 0, "{sel}: the interior coarsens");
        assert!(sim.particles() < n0, "{sel}: {} of {n0}", sim.particles());
        eprintln!(
            "{sel}: {n0} -> {} particles, {merges} merges, {shares} shares",
            sim.particles()
        );
    }
}

#[test]
fn a_periodic_box_at_rest_keeps_its_mass_while_it_coarsens() {
    // Regression: a merging particle whose only receiver sat at the edge of its support had
    // a weight sum of 1e-38 in f32; the giver was removed and the receiver took nothing
    // (0.24 % of the mass lost in the second pass). No surface, so every particle coarsens.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/validation/taylor_green.json");
    let sets: Vec<String> = [
        "boundary.method=sdf",
        "adaptivity.alpha=16",
        "kernel=wendland_c4",
        "fluid[0].velocity=[0.0,0.0]",
        "solver.kind=wcsph",
        "adaptivity.initial_sampling=uniform",
        "adaptivity.transfer_steps=5",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for sel in BackendSelector::ALL {
        let scene = adasph_runtime::scene::Scene::load(&path, &sets).unwrap();
        let Some(backend) = test_backend(sel, 2) else {
            continue;
        };
        let mut sim = adasph_solvers::simulation::Simulation::with_backend(scene, backend).unwrap();
        let m0 = sim.fluid_mass().unwrap();
        let n0 = sim.particles();
        let mut merges = 0;
        for _ in 0..24 {
            let st = sim.step().unwrap();
            merges += st.adapt.merges;
            let drift = ((st.fluid_mass - m0) / m0).abs();
            assert!(drift <= 1e-6, "{sel}: step {}: mass drift {drift:e}", st.step);
        }
        assert!(merges > 200, "{sel}: {merges} merges");
        assert!(sim.particles() < n0, "{sel}");
    }
}

#[test]
fn the_adaptive_double_dam_break_keeps_its_mass_and_energy_bound_in_3d() {
    // The shipped scene (spacing 0.02, alpha = 1000) at spacing 0.04: two levels, splits from
    // the first pass. Until drained particles shrank their supports gradually (commit.rs
    // `relax_support`), this run diverged at step 77 (kinetic energy 5,114 J at step 78).
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/double_dam_break_adaptive_3d.json");
    for sel in BackendSelector::ALL {
        let scene = adasph_runtime::scene::Scene::load(&path, &["particle_spacing=0.04".to_string()]).unwrap();
        let Some(backend) = test_backend(sel, 3) else {
            continue;
        };
        let mut sim = adasph_solvers::simulation::Simulation::with_backend(scene, backend).unwrap();
        let m0 = sim.fluid_mass().unwrap();
        // Energy bound: the columns (0.8 m high) release at most M g 0.4 m of potential energy.
        let released = m0 * 9.81 * 0.4;
        let (mut splits, mut merges, mut levels) = (0, 0, 0);
        for _ in 0..90 {
            let st = sim.step().unwrap();
            splits += st.adapt.splits;
            merges += st.adapt.merges;
            levels = levels.max(st.levels);
            assert_eq!(st.escaped, 0, "{sel}: step {}", st.step);
            let drift = ((st.fluid_mass - m0) / m0).abs();
            assert!(drift <= 1e-6, "{sel}: step {}: mass drift {drift:e}", st.step);
            assert!(
                st.kinetic_energy <= released,
                "{sel}: step {}: kinetic energy {} J above the {released} J released",
                st.step,
                st.kinetic_energy
            );
        }
        assert!(splits > 0 && merges > 0, "{sel}: {splits} splits, {merges} merges");
        assert!(levels >= 2, "{sel}: {levels} levels");
        eprintln!(
            "{sel}: {} particles at t = {:.3} s, {splits} splits, {merges} merges",
            sim.particles(),
            sim.time()
        );
    }
}

/// (momentum, kinetic energy) in f64, and the velocities.
fn momentum_energy(set: &ParticleSet, b: &mut dyn Backend) -> ([f64; 2], f64, Vec<f64>) {
    let m = real(set, b, "m");
    let v = real(set, b, "v");
    let (mut p, mut e) = ([0.0; 2], 0.0);
    for k in 0..m.len() {
        p[0] += m[k] * v[2 * k];
        p[1] += m[k] * v[2 * k + 1];
        e += 0.5 * m[k] * (v[2 * k] * v[2 * k] + v[2 * k + 1] * v[2 * k + 1]);
    }
    (p, e, v)
}

#[test]
fn light_particles_beside_light_ones_are_carried_without_growing_oscillations() {
    for sel in BackendSelector::ALL {
        let Some(mut s) = setup(sel, 12, 12, Box::new(RegionSizing::keep())) else {
            continue;
        };
        let b = s.backend.as_mut();
        // A 4 x 4 block of drained particles (0.06 and 0.17 of the lattice mass, their
        // supports kept, as in the dam break onto a sphere at alpha = 1000) moving in a
        // checkerboard of +-1 m/s against the lattice's flow: each light particle's
        // neighbours move against it.
        let n = s.fluid.len();
        let mut m = vec![s.mass; n];
        let mut v = real(&s.fluid, b, "v");
        let mut light = Vec::new();
        for j in 4..8 {
            for i in 4..8 {
                let k = j * 12 + i;
                let sign = if (i + j) % 2 == 0 { 1.0 } else { -1.0 };
                m[k] = s.mass * if sign > 0.0 { 0.06 } else { 0.17 };
                v[2 * k] += sign;
                light.push((k, sign));
            }
        }
        s.fluid.upload(b, "m", &HostData::Real(m)).unwrap();
        s.fluid.upload(b, "v", &HostData::Vec(v)).unwrap();
        // A lattice particle of support h weighs support_mass_density h^2: weight 1.
        let support_mass_density = s.mass / (s.h * s.h);
        let nb = s.search.update(b, &mut s.fluid).unwrap();
        // The search sorts the set: find the block again by position.
        let x = real(&s.fluid, b, "x");
        let at = |i: usize, j: usize| {
            (0..n)
                .find(|&k| {
                    (x[2 * k] - (i as f64 + 0.5) * SPACING).abs() < 1e-6
                        && (x[2 * k + 1] - (j as f64 + 0.5) * SPACING).abs() < 1e-6
                })
                .unwrap()
        };
        let block: Vec<(usize, f64)> = light.iter().map(|&(k, sign)| (at(k % 12, k / 12), sign)).collect();
        let far = at(0, 11);
        let (p0, e0, v0) = momentum_energy(&s.fluid, b);
        // The block's checkerboard mode: the mean of sign * (v_x - v_x of the lattice flow).
        let mode = |v: &[f64]| {
            block
                .iter()
                .map(|&(k, sign)| sign * (v[2 * k] - v0[2 * k] + sign))
                .sum::<f64>()
                / block.len() as f64
        };
        let mut last_mode = mode(&v0);
        let mut last_energy = e0;
        assert!((last_mode - 1.0).abs() < 1e-6, "{sel}: {last_mode}");
        let tol = tolerance(sel);
        for step in 0..10 {
            s.adaptivity
                .carry_draining(b, &s.fluid, nb, support_mass_density)
                .unwrap();
            let (p, e, v) = momentum_energy(&s.fluid, b);
            for a in 0..2 {
                assert!(
                    (p[a] - p0[a]).abs() <= 10.0 * tol * p0[a].abs().max(1e-3),
                    "{sel}: step {step} momentum {p0:?} -> {p:?}"
                );
            }
            // A pair exchange only dissipates: the kinetic energy never grows.
            assert!(
                e <= last_energy * (1.0 + tol),
                "{sel}: step {step} energy {last_energy} -> {e}"
            );
            // The mode decays and never reverses (the earlier carry flipped and grew it).
            let now = mode(&v);
            assert!(
                now >= -tol && now < last_mode,
                "{sel}: step {step} mode {last_mode} -> {now}"
            );
            // Particles with no light neighbour keep their velocity exactly.
            assert_eq!((v[2 * far], v[2 * far + 1]), (v0[2 * far], v0[2 * far + 1]), "{sel}");
            last_mode = now;
            last_energy = e;
        }
        assert!(last_mode < 0.2, "{sel}: mode {last_mode} after 10 carries");
        eprintln!("{sel}: checkerboard mode 1 -> {last_mode:.4}, energy {e0:.6} -> {last_energy:.6}");
    }
}
