//! The rows pass of the neighbour search, written as a DSL kernel: the CPU backend's
//! x86-64-v3 and v4 copies run its candidate loop eight and sixteen at a time
//! (runtime/src/candidate_compaction.rs), the baseline copy as written. Every copy must leave the same counts and the same row
//! memory, and the counts must be the brute-force counts of candidates strictly within the
//! radius; rows narrower than some counts exercise the spill slot. The same kernel with
//! `<=` is not the recognised loop and must count the candidates at the radius too.

use adasph_backends::cpu::CpuBackend;
use adasph_runtime::cpu_launch::KernelCopy;
use adasph_runtime::{Backend, BufferId, HostData, KernelLaunch, ParamValue, ParticleSet, kernel};
use adasph_tests::{download_u32, make_set};

/// Candidates `begin[i] .. end[i]` within `radius` of particle i, in a row of `width`
/// entries and a spill slot per particle.
#[kernel]
pub fn close_rows(
    x: Field<Vec>,
    target_x: Array<Vec>,
    begin: Array<u32>,
    end: Array<u32>,
    width: Param<u32>,
    radius: Param<Real>,
    period: Param<Vec>,
    count: Out<u32>,
    list: Scatter<u32>,
) {
    let xi = x[i];
    let bound = radius * radius;
    let base = i * (width + 1u32);
    let spill = base + width;
    let mut slot = base;
    for j in begin[i]..end[i] {
        let r = min_image(xi - target_x[j], period);
        list[min(slot, spill)] = j;
        slot += select(dot(r, r) < bound, 1u32, 0u32);
    }
    count[i] = slot - base;
}

/// `close_rows` with `<=`: the loop the code generator does not replace.
#[kernel]
pub fn close_or_touching_rows(
    x: Field<Vec>,
    target_x: Array<Vec>,
    begin: Array<u32>,
    end: Array<u32>,
    width: Param<u32>,
    radius: Param<Real>,
    period: Param<Vec>,
    count: Out<u32>,
    list: Scatter<u32>,
) {
    let xi = x[i];
    let bound = radius * radius;
    let base = i * (width + 1u32);
    let spill = base + width;
    let mut slot = base;
    for j in begin[i]..end[i] {
        let r = min_image(xi - target_x[j], period);
        list[min(slot, spill)] = j;
        slot += select(dot(r, r) <= bound, 1u32, 0u32);
    }
    count[i] = slot - base;
}

const QUERIES: usize = 64;
const TARGETS: usize = 150;
const WIDTH: u32 = 6;
/// On a lattice of spacing 1/8 (exact in f32) every squared distance is a multiple of 1/64:
/// many candidates lie exactly at the radius 1/4.
const SPACING: f64 = 0.125;
const RADIUS: f64 = 0.25;

fn lattice(k: usize) -> [f64; 3] {
    [
        (k % 6) as f64 * SPACING,
        ((k / 6) % 5) as f64 * SPACING,
        (k / 30) as f64 * SPACING,
    ]
}

fn upload(backend: &mut dyn Backend, data: HostData) -> BufferId {
    let id = backend.alloc(data.elem_type(), data.len(backend.dim())).unwrap();
    backend.upload(id, &data).unwrap();
    id
}

/// Counts and row memory of `kernel` on the backend running `copy`.
fn rows(copy: KernelCopy, kernel: &'static adasph_runtime::KernelMeta) -> (Vec<u32>, Vec<u32>) {
    let mut backend = CpuBackend::<f32, 3>::new().with_kernel_copy(copy);
    let backend: &mut dyn Backend = &mut backend;
    let queries: Vec<f64> = (0..QUERIES).flat_map(|k| lattice(3 * k % TARGETS)).collect();
    let set: ParticleSet = make_set(
        backend,
        "queries",
        &[
            ("x", HostData::Vec(queries)),
            ("count", HostData::U32(vec![0; QUERIES])),
        ],
    );
    let targets = upload(backend, HostData::Vec((0..TARGETS).flat_map(lattice).collect()));
    let (begin, end): (Vec<u32>, Vec<u32>) = (0..QUERIES).map(window).unzip();
    let list = upload(backend, HostData::U32(vec![u32::MAX; QUERIES * (WIDTH as usize + 1)]));
    KernelLaunch::new(kernel, &set)
        .buffer("target_x", targets)
        .buffer("begin", upload(backend, HostData::U32(begin)))
        .buffer("end", upload(backend, HostData::U32(end)))
        .param("width", ParamValue::U32(WIDTH))
        .param("radius", ParamValue::Real(RADIUS))
        .buffer("list", list)
        .run(backend)
        .unwrap();
    (
        download_u32(backend, set.buffer("count").unwrap()),
        download_u32(backend, list),
    )
}

/// Query k's candidates: a window of 0 to 47 lattice points (up to three groups of 16)
/// around its own.
fn window(k: usize) -> (u32, u32) {
    let (at, len) = (3 * k % TARGETS, (k * 5) % 48);
    let begin = at.saturating_sub(len / 2);
    (begin as u32, (begin + len).min(TARGETS) as u32)
}

/// The brute-force count of candidates of query k within (`touching`: or at) the radius.
fn brute_force(k: usize, touching: bool) -> u32 {
    let q = lattice(3 * k % TARGETS);
    let (b, e) = window(k);
    (b..e)
        .filter(|&j| {
            let t = lattice(j as usize);
            let d2: f64 = (0..3).map(|a| (q[a] - t[a]).powi(2)).sum();
            if touching {
                d2 <= RADIUS * RADIUS
            } else {
                d2 < RADIUS * RADIUS
            }
        })
        .count() as u32
}

#[test]
fn every_copy_writes_the_rows_the_loop_says() {
    let copies: Vec<KernelCopy> = KernelCopy::ALL.into_iter().filter(|c| c.runs_here()).collect();
    for copy in [KernelCopy::X86_64V3, KernelCopy::X86_64V4] {
        if !copies.contains(&copy) {
            eprintln!(
                "note: this CPU lacks {}; its candidate loop is not tested here",
                copy.name()
            );
        }
    }
    for (kernel, touching) in [(&close_rows, false), (&close_or_touching_rows, true)] {
        let (counts, memory) = rows(KernelCopy::Baseline, kernel);
        let want: Vec<u32> = (0..QUERIES).map(|k| brute_force(k, touching)).collect();
        assert_eq!(counts, want, "{}: counts against brute force", kernel.name);
        assert!(counts.iter().filter(|&&c| c > WIDTH).count() > 15, "rows that spill");
        assert!(
            counts.iter().filter(|&&c| c > 0 && c <= WIDTH).count() > 15,
            "rows that do not"
        );
        for &copy in &copies[1..] {
            let (c, m) = rows(copy, kernel);
            assert_eq!(c, counts, "{}: counts of {}", kernel.name, copy.name());
            assert_eq!(m, memory, "{}: row memory of {}", kernel.name, copy.name());
        }
    }
}
