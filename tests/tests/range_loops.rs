//! Range loops that read arrays at their loop variable. The CPU backend runs such an
//! innermost loop without a bounds check per read when its whole range lies within the arrays
//! it reads, and as written otherwise; both must compute what the loop says:
//!
//! - window sums over ranges inside the arrays, ending exactly at their end, and empty ones
//!   starting past it, against direct sums;
//! - a range past the end of an array whose loop breaks before reaching it (the checked copy
//!   runs, and nothing fails);
//! - a range past the end that reads there: the launch fails with the kernel's panic, as a
//!   checked read does, and the output column stays in the set.

use adasph_backends::create_backend;
use adasph_runtime::{Backend, BackendError, BackendSelector, BufferId, HostData, ParamValue, RuntimeError, kernel};
use adasph_tests::{download_real, download_u32, make_set};

/// Sums of `a` and of `b` over the window `i + offset .. i + offset + width`.
#[kernel]
pub fn window_sum(
    a: Array<Real>,
    b: Array<u32>,
    offset: Param<u32>,
    width: Param<u32>,
    sum: Out<Real>,
    count: Out<u32>,
) {
    let mut s = 0.0;
    let mut n = 0u32;
    for k in i + offset..i + offset + width {
        s += a[k];
        n += b[k];
    }
    sum[i] = s;
    count[i] = n;
}

/// The sum of `a` from i up to its first negative entry, or up to `end`.
#[kernel]
pub fn sum_until_negative(a: Array<Real>, end: Param<u32>, sum: Out<Real>) {
    let mut s = 0.0;
    for k in i..end {
        if a[k] < 0.0 {
            break;
        }
        s += a[k];
    }
    sum[i] = s;
}

const N: usize = 6;

fn upload(backend: &mut dyn Backend, data: HostData) -> BufferId {
    let id = backend.alloc(data.elem_type(), data.len(backend.dim())).unwrap();
    backend.upload(id, &data).unwrap();
    id
}

fn window(
    backend: &mut dyn Backend,
    set: &adasph_runtime::ParticleSet,
    (a, b): (BufferId, BufferId),
    offset: u32,
    width: u32,
) -> Result<(), RuntimeError> {
    adasph_runtime::KernelLaunch::new(&window_sum, set)
        .buffer("a", a)
        .buffer("b", b)
        .param("offset", ParamValue::U32(offset))
        .param("width", ParamValue::U32(width))
        .run(backend)
        .map(|_| ())
}

#[test]
fn range_loops_read_what_they_say_and_fail_past_the_end() {
    for sel in [BackendSelector::Cpu, BackendSelector::CpuF64] {
        for dim in [2, 3] {
            let mut backend = create_backend(sel, dim).unwrap();
            let backend = backend.as_mut();
            let set = make_set(
                backend,
                "points",
                &[
                    ("sum", HostData::Real(vec![0.0; N])),
                    ("count", HostData::U32(vec![0; N])),
                ],
            );
            let values: Vec<f64> = (0..10).map(|k| 0.5 + k as f64 * 1.25).collect();
            let flags: Vec<u32> = (0..10).map(|k| k % 3).collect();
            let arrays = (
                upload(backend, HostData::Real(values.clone())),
                upload(backend, HostData::U32(flags.clone())),
            );

            // Windows inside the arrays; offset 4 and width 1 end exactly at the last element
            // (particle 5 reads element 9); offset 12 starts past the end with width 0.
            for (offset, width) in [(0u32, 3u32), (2, 2), (4, 1), (0, 0), (12, 0)] {
                window(backend, &set, arrays, offset, width).unwrap();
                let sums = download_real(backend, set.buffer("sum").unwrap());
                let counts = download_u32(backend, set.buffer("count").unwrap());
                for i in 0..N {
                    let range = i + offset as usize..i + (offset + width) as usize;
                    let want: f64 = range.clone().map(|k| values[k]).sum();
                    let want_count: u32 = range.map(|k| flags[k]).sum();
                    assert!(
                        (sums[i] - want).abs() <= 1e-5 * want.abs(),
                        "{sel} {dim}-D ({offset}, {width}) sum[{i}]"
                    );
                    assert_eq!(counts[i], want_count, "{sel} {dim}-D ({offset}, {width}) count[{i}]");
                }
            }

            // Past the end: particle 5 would read element 10 of 10.
            match window(backend, &set, arrays, 4, 2) {
                Err(RuntimeError::Backend(BackendError::BadLaunch { kernel, message })) => {
                    assert_eq!(kernel, "window_sum");
                    assert!(message.contains("panicked"), "{sel} {dim}-D: {message}");
                }
                other => panic!("{sel} {dim}-D: a read past the array's end gave {other:?}"),
            }
            assert_eq!(
                download_real(backend, set.buffer("sum").unwrap()).len(),
                N,
                "{sel} {dim}-D"
            );

            // A range past the end whose loop stops at a negative entry before it.
            let mut stops = values.clone();
            stops[8] = -1.0;
            let stops_id = upload(backend, HostData::Real(stops));
            adasph_runtime::KernelLaunch::new(&sum_until_negative, &set)
                .buffer("a", stops_id)
                .param("end", ParamValue::U32(40))
                .run(backend)
                .unwrap_or_else(|e| panic!("{sel} {dim}-D: sum_until_negative: {e}"));
            let sums = download_real(backend, set.buffer("sum").unwrap());
            for (i, s) in sums.iter().enumerate() {
                let want: f64 = values[i..8].iter().sum();
                assert!(
                    (s - want).abs() <= 1e-5 * want,
                    "{sel} {dim}-D sum_until_negative[{i}]: {s} vs {want}"
                );
            }
        }
    }
}
