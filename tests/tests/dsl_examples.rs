//! Every worked example of docs/dsl.md, compiled as real kernels, so that the document
//! cannot rot:
//! - each ```rust block of the document must appear (up to whitespace) in this file;
//! - the WGSL shown in the document must be what the macro generates;
//! - the metadata the document describes (parameter kinds and types, read at i / read at
//!   another index / written, neighbour sets, SDF use, reductions) is checked here;
//! - every example's WGSL module validates with naga (2-D and 3-D, both SPH kernels);
//! - a few examples run on the generated f64 CPU code to check the semantics the document
//!   promises (j = i in the neighbour loop, `Out` starting at zero, `break`, wrapping
//!   integers, `normalize(0) = 0`, reductions, scatter, `#[func]` called from plain Rust).

#![allow(clippy::too_many_arguments)]

use adasph_runtime::cpu_launch::{CpuArg, NeighborCsr, OutCol, ScatterU32, as_atomic_u32};
use adasph_runtime::wgsl_module::assemble;
use adasph_runtime::{
    CpuLaunch, ElemType, KernelMeta, ParamKind, ParamMeta, ReduceMeta, ReduceOp, Reduced, SVec, SdfPrimitive, SdfScene,
    SphKernelFn, SphKernelKind, WendlandC4, func, kernel,
};

// ======================================================================= the examples
// (copied verbatim into docs/dsl.md; keep the two in step)

/// rho_i = sum_j m_j W(x_i - x_j, h_ij), with h_ij = (h_i + h_j) / 2 (the sum includes j = i).
#[kernel]
pub fn density(x: Field<Vec>, m: Field<Real>, h: Field<Real>, rho: Out<Real>) {
    let mut sum = 0.0;
    for j in neighbors() {
        sum += m[j] * w(x[i] - x[j], 0.5 * (h[i] + h[j]));
    }
    rho[i] = sum;
}

/// Tait equation of state, clamped at zero (no tension): p = k ((rho / rho0)^7 - 1)^+.
#[func]
pub fn tait(rho: Real, rho0: Real, k: Real) -> Real {
    k * max(powf(rho / rho0, 7.0) - 1.0, 0.0)
}

/// p_i from rho_i with the Tait equation.
#[kernel]
pub fn pressure(rho: Field<Real>, rho0: Param<Real>, k: Param<Real>, p: Out<Real>) {
    p[i] = tait(rho[i], rho0, k);
}

/// Symmetric pressure acceleration:
/// a_i -= sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad W(x_i - x_j, h_ij).
#[kernel]
pub fn pressure_accel(x: Field<Vec>, m: Field<Real>, h: Field<Real>, rho: Field<Real>, p: Field<Real>, a: InOut<Vec>) {
    let p_i = p[i] / (rho[i] * rho[i]);
    let mut acc = vec_zero();
    for j in neighbors() {
        let hij = 0.5 * (h[i] + h[j]);
        acc -= m[j] * (p_i + p[j] / (rho[j] * rho[j])) * grad_w(x[i] - x[j], hij);
    }
    a[i] += acc;
}

/// XSPH: v*_i = v_i + eps sum_j m_j / rho_ij (v_j - v_i) W_ij, rho_ij = (rho_i + rho_j) / 2.
#[kernel]
pub fn xsph(
    x: Field<Vec>,
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    eps: Param<Real>,
    v_smooth: Out<Vec>,
) {
    let mut dv = vec_zero();
    for j in neighbors() {
        let rho_ij = 0.5 * (rho[i] + rho[j]);
        dv += m[j] / rho_ij * (v[j] - v[i]) * w(x[i] - x[j], 0.5 * (h[i] + h[j]));
    }
    v_smooth[i] = v[i] + eps * dv;
}

/// Monaghan's artificial viscosity for approaching pairs (mu_ij < 0).
#[kernel]
pub fn artificial_viscosity(
    x: Field<Vec>,
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    alpha: Param<Real>,
    c: Param<Real>,
    a: InOut<Vec>,
) {
    let mut acc = vec_zero();
    for j in neighbors() {
        let xij = x[i] - x[j];
        let hij = 0.5 * (h[i] + h[j]);
        let mu = dot(v[i] - v[j], xij) / (length_squared(xij) + 0.01 * hij * hij);
        let visc = select(mu < 0.0, -alpha * c * hij * mu / (0.5 * (rho[i] + rho[j])), 0.0);
        acc -= m[j] * visc * grad_w(xij, hij);
    }
    a[i] += acc;
}

/// The grad-h factor of a variable support:
/// Omega_i = 1 + h_i / (DIM rho_i) sum_j m_j dW/dh(x_i - x_j, h_i).
#[kernel]
pub fn grad_h_factor(x: Field<Vec>, m: Field<Real>, h: Field<Real>, rho: Field<Real>, omega: Out<Real>) {
    let mut s = 0.0;
    for j in neighbors() {
        s += m[j] * dw_dh(x[i] - x[j], h[i]);
    }
    omega[i] = 1.0 + h[i] / (to_real(DIM) * rho[i]) * s;
}

/// Support radius for about n_h neighbours: h = cbrt(3 m n_h / (4 pi rho)) in 3-D,
/// sqrt(m n_h / (pi rho)) in 2-D, clamped to [h_min, h_max].
#[kernel]
pub fn support_radius(
    m: Field<Real>,
    rho: Field<Real>,
    n_h: Param<Real>,
    h_min: Param<Real>,
    h_max: Param<Real>,
    h: Out<Real>,
) {
    let v = m[i] * n_h / rho[i];
    let r = select(DIM == 2, sqrt(v / PI), powf(3.0 * v / (4.0 * PI), 1.0 / 3.0));
    h[i] = clamp(r, h_min, h_max);
}

/// Colour-field normal: normalize(sum_j m_j / rho_j grad W_ij); zero where the sum is zero.
#[kernel]
pub fn surface_normal(x: Field<Vec>, m: Field<Real>, h: Field<Real>, rho: Field<Real>, n: Out<Vec>) {
    let mut g = vec_zero();
    for j in neighbors() {
        g += m[j] / rho[j] * grad_w(x[i] - x[j], 0.5 * (h[i] + h[j]));
    }
    n[i] = normalize(g);
}

/// Temporal blending weight of a particle of age t: 1 - exp(-|t| / tau).
#[kernel]
pub fn blend_weight(age: Field<Real>, tau: Param<Real>, weight: Out<Real>) {
    weight[i] = 1.0 - exp(-abs(age[i]) / tau);
}

/// Symplectic Euler: v += dt (a + g), then x += dt v with the new v.
#[kernel]
pub fn integrate(x: InOut<Vec>, v: InOut<Vec>, a: Field<Vec>, g: Param<Vec>, dt: Param<Real>) {
    v[i] += dt * (a[i] + g);
    x[i] += dt * v[i];
}

/// The largest speed: one value for the whole particle set.
#[kernel(reduce = max)]
pub fn max_speed(v: Field<Vec>) -> Real {
    length(v[i])
}

/// The total kinetic energy.
#[kernel(reduce = sum)]
pub fn kinetic_energy(m: Field<Real>, v: Field<Vec>) -> Real {
    0.5 * m[i] * length_squared(v[i])
}

/// Akinci et al. 2012: the boundary's share of the density,
/// rho_i += sum_b psi_b W(x_i - x_b, h_ib), with the boundary particles' pseudo-masses psi_b.
#[kernel]
pub fn density_boundary(
    x: Field<Vec>,
    h: Field<Real>,
    xb: Field<Vec, Boundary>,
    hb: Field<Real, Boundary>,
    psi: Field<Real, Boundary>,
    rho: InOut<Real>,
) {
    let mut sum = 0.0;
    for b in neighbors_in(Boundary) {
        sum += psi[b] * w(x[i] - xb[b], 0.5 * (h[i] + hb[b]));
    }
    rho[i] += sum;
}

/// Fluid and boundary neighbours in one kernel: two neighbour sets.
#[kernel]
pub fn density_with_boundary(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    xb: Field<Vec, Boundary>,
    hb: Field<Real, Boundary>,
    psi: Field<Real, Boundary>,
    rho: Out<Real>,
) {
    for j in neighbors() {
        rho[i] += m[j] * w(x[i] - x[j], 0.5 * (h[i] + h[j]));
    }
    for b in neighbors_in(Boundary) {
        rho[i] += psi[b] * w(x[i] - xb[b], 0.5 * (h[i] + hb[b]));
    }
}

/// Push particles closer than r to the boundary back to distance r along the SDF gradient.
#[kernel]
pub fn sdf_project(x: InOut<Vec>, r: Param<Real>) {
    let d = sdf(x[i]);
    if d < r {
        x[i] += (r - d) * sdf_grad(x[i]);
    }
}

/// 1 if another particle is closer than r (the loop stops at the first one), else 0.
#[kernel]
pub fn has_close_neighbor(x: Field<Vec>, r: Param<Real>, close: Out<u32>) {
    for j in neighbors() {
        if j != i && length(x[i] - x[j]) < r {
            close[i] = 1;
            break;
        }
    }
}

/// Neighbour count (i included) and its relative deviation from a target count.
#[kernel]
pub fn neighbor_count(target: Param<u32>, count: Out<u32>, deviation: Out<Real>) {
    let mut n: u32 = 0;
    for j in neighbors() {
        n += 1;
    }
    count[i] = n;
    deviation[i] = (n as Real - target as Real) / to_real(target);
}

/// Distance to the nearest other particle by brute force over all particles (for tests).
#[kernel]
pub fn nearest_distance(x: Field<Vec>, d: Out<Real>) {
    let mut best = 1e30;
    for k in 0..particle_count() {
        if k == i {
            continue;
        }
        best = min(best, length(x[i] - x[k]));
    }
    d[i] = best;
}

/// Interleaved (Morton) cell key: 10 bits per axis of the cell index, DIM axes.
#[kernel]
pub fn cell_key(x: Field<Vec>, origin: Param<Vec>, cell: Param<Real>, key: Out<u32>) {
    let mut k = 0u32;
    for axis in 0..DIM {
        let c = to_u32(max(floor(component(x[i] - origin, axis) / cell), 0.0));
        let c = min(c, 1023);
        for bit in 0..10u32 {
            k |= ((c >> bit) & 1) << (bit * DIM + axis);
        }
    }
    key[i] = k;
}

/// With the particles sorted by key: start[key] = the first particle of each occupied cell.
#[kernel]
pub fn cell_start(key: Field<u32>, start: Scatter<u32>) {
    if i == 0 {
        start[key[i]] = i;
    } else if key[i] != key[i - 1] {
        start[key[i]] = i;
    }
}

/// The number of particles in particle i's cell, from the cell tables (`end` exclusive).
#[kernel]
pub fn cell_population(key: Field<u32>, start: Array<u32>, end: Array<u32>, count: Out<u32>) {
    count[i] = end[key[i]] - start[key[i]];
}

/// A multiplicative hash: the product wraps modulo 2^32 on both backends.
#[kernel]
pub fn hash(id: Field<u32>, hashed: Out<u32>) {
    hashed[i] = (id[i] * 2654435761u32) ^ (id[i] >> 16);
}

/// Store grad W_ij per pair of the list, for later kernels over the same list and positions.
#[kernel]
pub fn pair_gradients(x: Field<Vec>, h: Field<Real>, grad: PairOut<Vec>) {
    for j in neighbors() {
        grad[j] = grad_w(x[i] - x[j], 0.5 * (h[i] + h[j]));
    }
}

/// sum_j m_j grad W_ij from the stored pair gradients: no kernel evaluation, no positions.
#[kernel]
pub fn mass_gradient(m: Field<Real>, grad: Pair<Vec>, g: Out<Vec>) {
    let mut sum = vec_zero();
    for j in neighbors() {
        sum += m[j] * grad[j];
    }
    g[i] = sum;
}

// ============================================================================ checks

fn all_kernels() -> Vec<&'static KernelMeta> {
    vec![
        &density,
        &pressure,
        &pressure_accel,
        &xsph,
        &artificial_viscosity,
        &grad_h_factor,
        &support_radius,
        &surface_normal,
        &blend_weight,
        &integrate,
        &max_speed,
        &kinetic_energy,
        &density_boundary,
        &density_with_boundary,
        &sdf_project,
        &has_close_neighbor,
        &neighbor_count,
        &nearest_distance,
        &cell_key,
        &cell_start,
        &cell_population,
        &hash,
        &pair_gradients,
        &mass_gradient,
    ]
}

const DOC: &str = include_str!("../../docs/dsl.md");
const SOURCE: &str = include_str!("dsl_examples.rs");

fn squash(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The fenced blocks of the document whose info string is exactly `lang`.
fn blocks(lang: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur: Option<String> = None;
    for line in DOC.lines() {
        let t = line.trim_start();
        if let Some(c) = cur.as_mut() {
            if t.starts_with("```") {
                out.push(cur.take().expect("open block"));
            } else {
                c.push_str(line);
                c.push('\n');
            }
        } else if let Some(info) = t.strip_prefix("```") {
            if info.trim() == lang {
                cur = Some(String::new());
            } else if !info.trim().is_empty() {
                // another language: skip to its end
                cur = None;
            }
        }
    }
    out
}

#[test]
fn every_rust_block_of_the_document_is_compiled_here() {
    let src = squash(SOURCE);
    let rust = blocks("rust");
    assert!(
        rust.len() >= 20,
        "only {} ```rust blocks found in docs/dsl.md",
        rust.len()
    );
    for b in rust {
        assert!(
            src.contains(&squash(&b)),
            "this ```rust block of docs/dsl.md is not in tests/tests/dsl_examples.rs (mark it \
             ```rust,ignore if it is not meant to compile):\n{b}"
        );
    }
}

/// The text of the fenced block that follows the marker comment `<!-- marker -->`.
fn marked_block(marker: &str) -> String {
    let tag = format!("<!-- {marker} -->");
    let at = DOC.find(&tag).unwrap_or_else(|| panic!("docs/dsl.md has no `{tag}`"));
    let rest = &DOC[at + tag.len()..];
    let open = rest.find("```").expect("a fenced block after the marker");
    let body_start = open + rest[open..].find('\n').expect("fence line") + 1;
    let close = rest[body_start..].find("\n```").expect("closing fence");
    rest[body_start..body_start + close + 1].to_string()
}

#[test]
fn the_documented_wgsl_is_the_generated_wgsl() {
    assert_eq!(
        marked_block("wgsl_body: density"),
        density.wgsl_body,
        "the density body in docs/dsl.md is stale"
    );
    let module = assemble(&density, 3, SphKernelKind::WendlandC4);
    let excerpt = marked_block("wgsl_module_tail: density 3-D");
    assert!(
        module.ends_with(&excerpt),
        "the density module tail in docs/dsl.md is stale:\n{module}"
    );
    let module = assemble(&pressure, 3, SphKernelKind::WendlandC4);
    let excerpt = marked_block("wgsl_module_tail: pressure 3-D");
    assert!(
        module.ends_with(&excerpt),
        "the pressure module tail in docs/dsl.md is stale:\n{module}"
    );
    let f = marked_block("wgsl_func: tait");
    assert_eq!(
        format!("{}\n", tait::META.wgsl),
        f,
        "the tait WGSL in docs/dsl.md is stale"
    );
}

#[test]
fn every_example_validates_with_naga() {
    for k in all_kernels() {
        for dim in [2, 3] {
            for sph in [SphKernelKind::WendlandC4, SphKernelKind::CubicSpline] {
                let src = assemble(k, dim, sph);
                if let Err(e) = adasph_backends::shader_translate::validate(&src) {
                    panic!("{} ({dim}-D, {sph:?}): {e}\n{src}", k.name);
                }
            }
        }
    }
}

// ------------------------------------------------------------------------- metadata

use ElemType::{I32, Real as R, U32, Vec as V};
use ParamKind::{Array, Field, InOut, Out, Pair, PairOut, Param, Scatter};

/// (name, kind, type, set, read at i, read at another index, written)
type P = (
    &'static str,
    ParamKind,
    ElemType,
    Option<&'static str>,
    bool,
    bool,
    bool,
);

fn check(k: &KernelMeta, params: &[P], sets: &[Option<&str>], sdf: bool, reduce: Option<ReduceMeta>) {
    let want: Vec<ParamMeta> = params
        .iter()
        .map(|&(name, kind, ty, set, read_at_i, read_at_other, written)| ParamMeta {
            name,
            kind,
            ty,
            set,
            read_at_i,
            read_at_other,
            written,
        })
        .collect();
    assert_eq!(k.params, &want[..], "params of `{}`", k.name);
    assert_eq!(k.neighbor_sets, sets, "neighbour sets of `{}`", k.name);
    assert_eq!(k.uses_sdf, sdf, "uses_sdf of `{}`", k.name);
    assert_eq!(k.reduce, reduce, "reduce of `{}`", k.name);
    assert!(
        k.source.ends_with(&format!("::{}", k.name)),
        "source of `{}`: {}",
        k.name,
        k.source
    );
}

const T: bool = true;
const F: bool = false;
const OWN: &[Option<&str>] = &[None];

#[test]
fn metadata_is_what_the_document_says() {
    // The table of docs/dsl.md, section "What the macro emits".
    check(
        &density,
        &[
            ("x", Field, V, None, T, T, F),
            ("m", Field, R, None, F, T, F),
            ("h", Field, R, None, T, T, F),
            ("rho", Out, R, None, F, F, T),
        ],
        OWN,
        F,
        None,
    );
    check(
        &pressure,
        &[
            ("rho", Field, R, None, T, F, F),
            ("rho0", Param, R, None, F, F, F),
            ("k", Param, R, None, F, F, F),
            ("p", Out, R, None, F, F, T),
        ],
        &[],
        F,
        None,
    );
    assert_eq!(pressure.calls.len(), 1);
    assert_eq!(pressure.calls[0].name, "tait");
    check(
        &pressure_accel,
        &[
            ("x", Field, V, None, T, T, F),
            ("m", Field, R, None, F, T, F),
            ("h", Field, R, None, T, T, F),
            ("rho", Field, R, None, T, T, F),
            ("p", Field, R, None, T, T, F),
            ("a", InOut, V, None, T, F, T),
        ],
        OWN,
        F,
        None,
    );
    check(
        &integrate,
        &[
            ("x", InOut, V, None, T, F, T),
            ("v", InOut, V, None, T, F, T),
            ("a", Field, V, None, T, F, F),
            ("g", Param, V, None, F, F, F),
            ("dt", Param, R, None, F, F, F),
        ],
        &[],
        F,
        None,
    );
    check(
        &max_speed,
        &[("v", Field, V, None, T, F, F)],
        &[],
        F,
        Some(ReduceMeta {
            op: ReduceOp::Max,
            ty: R,
        }),
    );
    check(
        &kinetic_energy,
        &[("m", Field, R, None, T, F, F), ("v", Field, V, None, T, F, F)],
        &[],
        F,
        Some(ReduceMeta {
            op: ReduceOp::Sum,
            ty: R,
        }),
    );
    check(
        &density_boundary,
        &[
            ("x", Field, V, None, T, F, F),
            ("h", Field, R, None, T, F, F),
            ("xb", Field, V, Some("Boundary"), F, T, F),
            ("hb", Field, R, Some("Boundary"), F, T, F),
            ("psi", Field, R, Some("Boundary"), F, T, F),
            ("rho", InOut, R, None, T, F, T),
        ],
        &[Some("Boundary")],
        F,
        None,
    );
    check(
        &density_with_boundary,
        &[
            ("x", Field, V, None, T, T, F),
            ("m", Field, R, None, F, T, F),
            ("h", Field, R, None, T, T, F),
            ("xb", Field, V, Some("Boundary"), F, T, F),
            ("hb", Field, R, Some("Boundary"), F, T, F),
            ("psi", Field, R, Some("Boundary"), F, T, F),
            // `+=` on an Out reads it at i (its running value, starting at zero)
            ("rho", Out, R, None, T, F, T),
        ],
        &[None, Some("Boundary")],
        F,
        None,
    );
    check(
        &sdf_project,
        &[("x", InOut, V, None, T, F, T), ("r", Param, R, None, F, F, F)],
        &[],
        T,
        None,
    );
    check(
        &nearest_distance,
        &[("x", Field, V, None, T, T, F), ("d", Out, R, None, F, F, T)],
        &[],
        F,
        None,
    );
    check(
        &cell_start,
        &[
            ("key", Field, U32, None, T, T, F),
            ("start", Scatter, U32, None, F, F, T),
        ],
        &[],
        F,
        None,
    );
    check(
        &cell_population,
        &[
            ("key", Field, U32, None, T, F, F),
            ("start", Array, U32, None, F, T, F),
            ("end", Array, U32, None, F, T, F),
            ("count", Out, U32, None, F, F, T),
        ],
        &[],
        F,
        None,
    );
    check(
        &neighbor_count,
        &[
            ("target", Param, U32, None, F, F, F),
            ("count", Out, U32, None, F, F, T),
            ("deviation", Out, R, None, F, F, T),
        ],
        OWN,
        F,
        None,
    );
    // A `PairOut` counts as written, a `Pair` as read elsewhere (at the pair of i and j).
    check(
        &pair_gradients,
        &[
            ("x", Field, V, None, T, T, F),
            ("h", Field, R, None, T, T, F),
            ("grad", PairOut, V, None, F, F, T),
        ],
        OWN,
        F,
        None,
    );
    check(
        &mass_gradient,
        &[
            ("m", Field, R, None, F, T, F),
            ("grad", Pair, V, None, F, T, F),
            ("g", Out, V, None, F, F, T),
        ],
        OWN,
        F,
        None,
    );
    let _ = I32;
}

#[test]
fn bindings_follow_the_documented_order() {
    use adasph_runtime::wgsl_module::{BindingRole, bindings};
    let b: Vec<BindingRole> = bindings(&density_with_boundary).iter().map(|s| s.role).collect();
    assert_eq!(
        b,
        vec![
            BindingRole::Params,
            BindingRole::Arg(0),
            BindingRole::Arg(1),
            BindingRole::Arg(2),
            BindingRole::Arg(3),
            BindingRole::Arg(4),
            BindingRole::Arg(5),
            BindingRole::Arg(6),
            BindingRole::NeighborOffsets(0),
            BindingRole::NeighborList(0),
            BindingRole::NeighborOffsets(1),
            BindingRole::NeighborList(1),
        ]
    );
    let b: Vec<BindingRole> = bindings(&sdf_project).iter().map(|s| s.role).collect();
    assert_eq!(
        b,
        vec![
            BindingRole::Params,
            BindingRole::Arg(0),
            BindingRole::Sdf,
            BindingRole::SdfGrid
        ]
    );
    let b: Vec<BindingRole> = bindings(&kinetic_energy).iter().map(|s| s.role).collect();
    assert_eq!(
        b,
        vec![
            BindingRole::Params,
            BindingRole::Arg(0),
            BindingRole::Arg(1),
            BindingRole::ReduceOut
        ]
    );
}

// ------------------------------------------------------------------- running on the CPU

type S = f64;
type V3 = SVec<S, 3>;

fn v3(x: f64, y: f64, z: f64) -> V3 {
    SVec([x, y, z])
}

fn launch<'a>(
    n: usize,
    args: Vec<CpuArg<'a, S, 3>>,
    neighbors: Vec<NeighborCsr<'a>>,
    sdf: &'a SdfScene,
) -> CpuLaunch<'a, S, 3> {
    CpuLaunch {
        n,
        args,
        neighbors,
        sph_kernel: SphKernelKind::WendlandC4,
        sdf,
        periodic: false,
        copy: adasph_runtime::cpu_launch::KernelCopy::best(),
    }
}

/// [`launch`] with another SPH kernel function.
fn kernel_launch<'a>(
    sph_kernel: SphKernelKind,
    n: usize,
    args: Vec<CpuArg<'a, S, 3>>,
    neighbors: Vec<NeighborCsr<'a>>,
    sdf: &'a SdfScene,
) -> CpuLaunch<'a, S, 3> {
    CpuLaunch {
        sph_kernel,
        ..launch(n, args, neighbors, sdf)
    }
}

#[test]
fn examples_compute_what_the_document_says() {
    let none = SdfScene::default();
    // Three particles on a line; h = 1; particles 0-1 and 1-2 are neighbours, 0-2 are not.
    let x = [v3(0.0, 0.0, 0.0), v3(0.5, 0.0, 0.0), v3(1.0, 0.0, 0.0)];
    let m = [1.0, 2.0, 3.0];
    let h = [1.0, 1.0, 1.0];
    // CSR lists, each including the particle itself.
    let off = [0u32, 2, 5, 7];
    let list = [0u32, 1, 0, 1, 2, 1, 2];
    let nb = NeighborCsr::new(&off, &list, off.len() - 1);

    // density: the sum includes j = i
    let mut rho = [0.0; 3];
    {
        let ctx = launch(
            3,
            vec![
                CpuArg::Vec(&x),
                CpuArg::Real(&m),
                CpuArg::Real(&h),
                CpuArg::RealOut(OutCol::new(&mut rho)),
            ],
            vec![nb],
            &none,
        );
        assert_eq!((density.cpu_f64_3)(&ctx), Reduced::None);
    }
    let wk = |r: V3, h: f64| <WendlandC4 as SphKernelFn>::w::<f64, 3>(r, h);
    let want0 = m[0] * wk(x[0] - x[0], 1.0) + m[1] * wk(x[0] - x[1], 1.0);
    assert!((rho[0] - want0).abs() < 1e-12 * want0, "{} vs {want0}", rho[0]);

    // density_with_boundary: `rho[i] +=` on an Out starts at zero; no boundary neighbours here
    let mut rho2 = [7.0; 3];
    {
        let (boff, blist) = ([0u32, 0, 0, 0], []);
        let bnb = NeighborCsr::new(&boff, &blist, boff.len() - 1);
        let xb: [V3; 0] = [];
        let psi: [f64; 0] = [];
        let ctx = launch(
            3,
            vec![
                CpuArg::Vec(&x),
                CpuArg::Real(&m),
                CpuArg::Real(&h),
                CpuArg::Vec(&xb),
                CpuArg::Real(&psi),
                CpuArg::Real(&psi),
                CpuArg::RealOut(OutCol::new(&mut rho2)),
            ],
            vec![nb, bnb],
            &none,
        );
        (density_with_boundary.cpu_f64_3)(&ctx);
    }
    for k in 0..3 {
        assert!((rho2[k] - rho[k]).abs() < 1e-12 * rho[k]);
    }

    // has_close_neighbor with r = 0.6: all three have another particle at 0.5
    let mut close = [5u32; 3];
    {
        let ctx = launch(
            3,
            vec![
                CpuArg::Vec(&x),
                CpuArg::ParamReal(0.6),
                CpuArg::U32Out(OutCol::new(&mut close)),
            ],
            vec![nb],
            &none,
        );
        (has_close_neighbor.cpu_f64_3)(&ctx);
    }
    assert_eq!(close, [1, 1, 1]);
    let mut close = [5u32; 3];
    {
        let ctx = launch(
            3,
            vec![
                CpuArg::Vec(&x),
                CpuArg::ParamReal(0.4),
                CpuArg::U32Out(OutCol::new(&mut close)),
            ],
            vec![nb],
            &none,
        );
        (has_close_neighbor.cpu_f64_3)(&ctx);
    }
    assert_eq!(close, [0, 0, 0], "an Out that is not written stays zero");

    // neighbor_count counts i itself
    let (mut count, mut dev) = ([0u32; 3], [0.0; 3]);
    {
        let ctx = launch(
            3,
            vec![
                CpuArg::ParamU32(2),
                CpuArg::U32Out(OutCol::new(&mut count)),
                CpuArg::RealOut(OutCol::new(&mut dev)),
            ],
            vec![nb],
            &none,
        );
        (neighbor_count.cpu_f64_3)(&ctx);
    }
    assert_eq!(count, [2, 3, 2]);
    assert_eq!(dev, [0.0, 0.5, 0.0]);

    // nearest_distance: brute force over particle_count()
    let mut d = [0.0; 3];
    {
        let ctx = launch(
            3,
            vec![CpuArg::Vec(&x), CpuArg::RealOut(OutCol::new(&mut d))],
            vec![],
            &none,
        );
        (nearest_distance.cpu_f64_3)(&ctx);
    }
    assert_eq!(d, [0.5, 0.5, 0.5]);

    // surface_normal of an isolated particle: normalize(0) = 0
    let mut n = [v3(9.0, 9.0, 9.0)];
    {
        let (o, l) = ([0u32, 1], [0u32]);
        let ctx = launch(
            1,
            vec![
                CpuArg::Vec(&x[..1]),
                CpuArg::Real(&m[..1]),
                CpuArg::Real(&h[..1]),
                CpuArg::Real(&[1000.0]),
                CpuArg::VecOut(OutCol::new(&mut n)),
            ],
            vec![NeighborCsr::new(&o, &l, o.len() - 1)],
            &none,
        );
        (surface_normal.cpu_f64_3)(&ctx);
    }
    assert_eq!(n[0], v3(0.0, 0.0, 0.0));

    // reductions
    let v = [v3(1.0, 0.0, 0.0), v3(0.0, -3.0, 4.0), v3(0.0, 2.0, 0.0)];
    let ctx = launch(3, vec![CpuArg::Vec(&v)], vec![], &none);
    assert_eq!((max_speed.cpu_f64_3)(&ctx), Reduced::Real(5.0));
    let ctx = launch(3, vec![CpuArg::Real(&m), CpuArg::Vec(&v)], vec![], &none);
    assert_eq!(
        (kinetic_energy.cpu_f64_3)(&ctx),
        Reduced::Real(0.5 * 1.0 + 0.5 * 2.0 * 25.0 + 0.5 * 3.0 * 4.0)
    );

    // wrapping integer arithmetic
    let id = [0u32, 1, 3, 70000];
    let mut hashed = [0u32; 4];
    {
        let ctx = launch(
            4,
            vec![CpuArg::U32(&id), CpuArg::U32Out(OutCol::new(&mut hashed))],
            vec![],
            &none,
        );
        (hash.cpu_f64_3)(&ctx);
    }
    for k in 0..4 {
        assert_eq!(hashed[k], id[k].wrapping_mul(2654435761) ^ (id[k] >> 16));
    }

    // cell_key: 3-D interleaving, cell (1, 0, 1) -> bits 0 and 2
    let mut key = [0u32; 2];
    {
        let p = [v3(1.5, 0.5, 1.5), v3(-4.0, 0.5, 0.5)];
        let ctx = launch(
            2,
            vec![
                CpuArg::Vec(&p),
                CpuArg::ParamVec(v3(0.0, 0.0, 0.0)),
                CpuArg::ParamReal(1.0),
                CpuArg::U32Out(OutCol::new(&mut key)),
            ],
            vec![],
            &none,
        );
        (cell_key.cpu_f64_3)(&ctx);
    }
    assert_eq!(key, [0b101, 0], "a negative cell index clamps to 0");

    // cell_start: scatter at computed indices
    let sorted = [0u32, 0, 2, 2, 2, 3];
    let mut start = [u32::MAX; 4];
    {
        let ctx = launch(
            6,
            vec![
                CpuArg::U32(&sorted),
                CpuArg::U32Scatter(ScatterU32(as_atomic_u32(&mut start))),
            ],
            vec![],
            &none,
        );
        (cell_start.cpu_f64_3)(&ctx);
    }
    assert_eq!(start, [0, u32::MAX, 2, 5]);

    // sdf_project: a floor at y = 0 pushes a particle at y = 0.1 up to y = r = 0.25
    let floor = SdfScene {
        primitives: vec![SdfPrimitive::Plane {
            point: [0.0; 3],
            normal: [0.0, 1.0, 0.0],
        }],
    };
    let mut p = [v3(0.3, 0.1, 0.0), v3(0.0, 2.0, 0.0)];
    {
        let ctx = launch(
            2,
            vec![CpuArg::VecOut(OutCol::new(&mut p)), CpuArg::ParamReal(0.25)],
            vec![],
            &floor,
        );
        (sdf_project.cpu_f64_3)(&ctx);
    }
    assert!((p[0].0[1] - 0.25).abs() < 1e-15 && p[0].0[0] == 0.3);
    assert_eq!(p[1], v3(0.0, 2.0, 0.0));

    // a #[func] called from plain Rust
    assert_eq!(tait::<f64, 3, WendlandC4>(1000.0, 1000.0, 1e5), 0.0);
    assert_eq!(tait::<f64, 3, WendlandC4>(900.0, 1000.0, 1e5), 0.0);
    let p = tait::<f64, 3, WendlandC4>(1010.0, 1000.0, 1e5);
    assert!((p - 1e5 * (1.01f64.powf(7.0) - 1.0)).abs() < 1e-6);
}

/// `pair_gradients` then `mass_gradient` on the f64 CPU code: random particles with
/// supports of different sizes, a brute-force neighbour list in a shuffled order (the pair
/// slots follow the list, not the particle order), spare slots after the last pair, and both
/// SPH kernel functions. The pair values must be grad W(x_i - x_j, h_ij) of the reference
/// implementation (tests/src/lib.rs, Dehnen & Aly 2012) at their list position, the spare
/// slots must keep their values, and the sums must be the direct O(n^2) sums.
#[test]
fn pair_examples_compute_what_the_document_says() {
    use adasph_tests::{Rng, reference_grad_w_over_r};
    let none = SdfScene::default();
    let n = 200;
    let mut rng = Rng::new(2024);
    let x: Vec<V3> = (0..n).map(|_| v3(rng.unit(), rng.unit(), rng.unit())).collect();
    let h: Vec<f64> = (0..n).map(|_| 0.25 + 0.15 * rng.unit()).collect();
    let m: Vec<f64> = (0..n).map(|_| 0.5 + rng.unit()).collect();
    let dist = |a: V3, b: V3| (0..3).map(|k| (a.0[k] - b.0[k]).powi(2)).sum::<f64>().sqrt();
    let within = |a: usize, b: usize| dist(x[a], x[b]) < 0.5 * (h[a] + h[b]);

    // Brute-force CSR lists (j = i included), each shuffled.
    let mut off = vec![0u32];
    let mut list = Vec::new();
    for a in 0..n {
        let mut mine: Vec<u32> = (0..n).filter(|&b| within(a, b)).map(|b| b as u32).collect();
        for k in (1..mine.len()).rev() {
            mine.swap(k, rng.below(k as u64 + 1) as usize);
        }
        list.extend(mine);
        off.push(list.len() as u32);
    }
    let pairs = list.len();
    assert!(
        pairs > 10 * n,
        "{pairs} pairs: the fixture should give every particle neighbours"
    );
    let nb = NeighborCsr::new(&off, &list, off.len() - 1);

    let spare = 5;
    let sentinel = v3(7.0, -7.0, 7.0);
    for kind in [SphKernelKind::WendlandC4, SphKernelKind::CubicSpline] {
        // pair_gradients: one value per list position (and spare slots that no pair owns)
        let mut grad = vec![sentinel; pairs + spare];
        {
            let c = kernel_launch(
                kind,
                n,
                vec![
                    CpuArg::Vec(&x),
                    CpuArg::Real(&h),
                    CpuArg::VecOut(OutCol::new(&mut grad)),
                ],
                vec![nb],
                &none,
            );
            assert_eq!((pair_gradients.cpu_f64_3)(&c), Reduced::None);
        }
        let reference = |a: usize, b: usize| {
            let r = x[a] - x[b];
            let s = reference_grad_w_over_r(kind, 3, dist(x[a], x[b]), 0.5 * (h[a] + h[b]));
            SVec([s * r.0[0], s * r.0[1], s * r.0[2]])
        };
        let largest = (0..pairs).fold(0.0f64, |l, k| l.max(dist(grad[k], v3(0.0, 0.0, 0.0))));
        assert!(largest > 0.0);
        for a in 0..n {
            for pos in off[a] as usize..off[a + 1] as usize {
                let b = list[pos] as usize;
                let want = reference(a, b);
                let err = dist(grad[pos], want);
                assert!(
                    err <= 1e-12 * largest,
                    "{kind:?}: pair ({a}, {b}) at list position {pos}: {:?}, reference {want:?}",
                    grad[pos]
                );
                if a == b {
                    assert_eq!(grad[pos], v3(0.0, 0.0, 0.0), "grad W_ii = 0");
                }
            }
        }
        assert!(
            grad[pairs..].iter().all(|&g| g == sentinel),
            "slots that no pair owns keep their values"
        );

        // mass_gradient: sum_j m_j grad W_ij read back from the pair values
        let mut g = vec![sentinel; n];
        {
            let c = kernel_launch(
                kind,
                n,
                vec![
                    CpuArg::Real(&m),
                    CpuArg::Vec(&grad),
                    CpuArg::VecOut(OutCol::new(&mut g)),
                ],
                vec![nb],
                &none,
            );
            (mass_gradient.cpu_f64_3)(&c);
        }
        for (a, &got) in g.iter().enumerate() {
            // The direct O(n^2) sum over all particles, in particle order.
            let (mut want, mut magnitude) = (v3(0.0, 0.0, 0.0), 0.0);
            for (b, &mb) in m.iter().enumerate() {
                if within(a, b) {
                    let t = reference(a, b);
                    want += SVec([mb * t.0[0], mb * t.0[1], mb * t.0[2]]);
                    magnitude += mb * dist(t, v3(0.0, 0.0, 0.0));
                }
            }
            // Relative to sum_j m_j |grad W_ij|: the sum cancels, its terms do not.
            let err = dist(got, want);
            assert!(
                err <= 1e-12 * magnitude,
                "{kind:?}: particle {a}: {got:?}, direct sum {want:?} (|err| {err:e}, sum of |terms| {magnitude:e})"
            );
        }
    }
}
