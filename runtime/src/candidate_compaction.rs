//! The candidate loop of a neighbour search, eight (AVX2) or sixteen (AVX-512) candidates at
//! a time.
//!
//! The code generator (macros/src/emit_rust.rs, `ForRange`) recognises an innermost loop of
//! exactly this form, the rows pass of `neighbor_pass`:
//!
//! ```text
//! for j in start..end {
//!     let r = xi - x[j];                 // or min_image(xi - x[j], period)
//!     list[min(slot, spill)] = j;
//!     slot += select(dot(r, r) < bound, 1u32, 0u32);
//! }
//! ```
//!
//! and on the x86-64-v3 and x86-64-v4 copies of an f32, 3-D, non-periodic body runs
//! [`append_within`] instead. The loop is branch-free but serial (one candidate per
//! iteration, its store at a data-dependent slot), which no compiler vectorises: about 15
//! cycles per candidate on the benchmark. Here each group of candidates is loaded with three
//! loads, de-interleaved, tested in one compare and its accepted indices packed in a register
//! and stored at once. The memory the loop leaves is the same, to the bit: the accepted
//! indices at `slot ..`, and at the final slot the last candidate where it was rejected (every
//! candidate is written there before the test decides whether the slot advances).
//!
//! The AVX2 loop rewrites up to eight slots from `slot` on with what they held where the
//! loop writes fewer: the slots up to `spill` belong to the invocation, since the loop as
//! written writes all of them when every candidate is accepted (a kernel whose rows overlap
//! would race in its scalar form too).

use crate::cpu_launch::{KernelCopy, ScatterU32};
use crate::scalar::{Scalar, ScalarKind};
use crate::svec::SVec;

/// Run the candidate loop over `start .. end` with AVX2 (`X86_64V3`) or AVX-512 (`X86_64V4`),
/// returning the final `slot`; or
/// `None` where this copy, scalar, dimension or range does not allow it (the caller then
/// runs the loop as written). `bound` is compared with `dot(r, r)` as `<`.
///
/// # Safety
/// `copy` is `X86_64V3` or `X86_64V4` only on a CPU with its features, as for the kernel
/// body copies (`KernelCopy::runs_here`; `CpuBackend` never runs a copy the CPU lacks). Checking here
/// would cost a load and a branch per cell of the search.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub unsafe fn append_within<S: Scalar, const D: usize>(
    copy: KernelCopy,
    x: &[SVec<S, D>],
    xi: SVec<S, D>,
    bound: S,
    (start, end): (u32, u32),
    slot: u32,
    spill: u32,
    list: &ScatterU32<'_>,
) -> Option<u32> {
    let vector = matches!(copy, KernelCopy::X86_64V3 | KernelCopy::X86_64V4);
    if !vector || !matches!(S::KIND, ScalarKind::F32) || D != 3 || end as usize > x.len() {
        return None;
    }
    #[cfg(target_arch = "x86_64")]
    {
        let point = [
            xi.0[0].to_f64() as f32,
            xi.0[1].to_f64() as f32,
            xi.0[2].to_f64() as f32,
        ];
        // SAFETY: S is f32 and D is 3, so `x` is `end` or more `[f32; 3]` in a row
        // (`SVec` is `repr(transparent)`).
        let coords = unsafe { std::slice::from_raw_parts(x.as_ptr() as *const f32, 3 * x.len()) };
        let bound = bound.to_f64() as f32;
        let search = Search { coords, spill, list };
        // SAFETY: this CPU has the features of `copy` (the caller's contract).
        Some(unsafe {
            if copy == KernelCopy::X86_64V4 {
                append_within_avx512(&search, point, bound, (start, end), slot)
            } else {
                append_within_avx2(&search, point, bound, (start, end), slot)
            }
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (xi, bound, start, slot, spill, list);
        None
    }
}

/// One particle's search: the candidates' coordinates (x, y, z of each in a row), its spill
/// slot and the list. Its position and bound travel as arguments, in registers: read from
/// this struct in memory with wide loads, they stalled on the scalar stores that wrote them
/// (a failed store forwarding per cell: a quarter of `neighbor_pass`'s samples).
#[cfg(target_arch = "x86_64")]
struct Search<'a, 'b> {
    coords: &'a [f32],
    spill: u32,
    list: &'a ScatterU32<'b>,
}

#[cfg(target_arch = "x86_64")]
impl<'a, 'b> Search<'a, 'b> {
    #[inline(always)]
    fn parts(&self) -> (&'a [f32], u32, &'a ScatterU32<'b>) {
        (self.coords, self.spill, self.list)
    }
}

/// The loop as written, for candidates `start .. end` (a group the vector path cannot store).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn append_scalar(search: &Search<'_, '_>, point: [f32; 3], bound: f32, (start, end): (u32, u32), mut slot: u32) -> u32 {
    let (coords, spill, list) = search.parts();
    for j in start..end {
        let k = 3 * j as usize;
        let r = [point[0] - coords[k], point[1] - coords[k + 1], point[2] - coords[k + 2]];
        list.store(slot.min(spill), j);
        slot += ((r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) < bound) as u32;
    }
    slot
}

/// Lane k of the x, y or z register (c = 0, 1, 2) takes float 3k + c of the 48 loaded: through
/// the first permute from the first two registers where 3k + c < 32, else through the second
/// from the third (`_mm512_permutex2var_ps` picks from 32 floats at a time).
#[cfg(target_arch = "x86_64")]
const fn lane_picks() -> [[i32; 16]; 6] {
    let mut picks = [[0; 16]; 6];
    let mut c = 0;
    while c < 3 {
        let mut k = 0;
        while k < 16 {
            let f = 3 * k as i32 + c as i32;
            if f < 32 {
                picks[2 * c][k] = f;
                picks[2 * c + 1][k] = k as i32;
            } else {
                picks[2 * c + 1][k] = 16 + f - 32;
            }
            k += 1;
        }
        c += 1;
    }
    picks
}
#[cfg(target_arch = "x86_64")]
static LANE_PICKS: [[i32; 16]; 6] = lane_picks();

/// The mask of the loaded floats `from .. from + 16` among the first `floats`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn load_mask(floats: u32, from: u32) -> u16 {
    let k = floats.saturating_sub(from).min(16);
    ((1u32 << k) - 1) as u16
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512cd,avx512dq,avx512vl,avx2,avx,fma,bmi1,bmi2,popcnt")]
#[inline]
fn append_within_avx512(
    search: &Search<'_, '_>,
    point: [f32; 3],
    bound: f32,
    (start, end): (u32, u32),
    mut slot: u32,
) -> u32 {
    let (coords, spill, list) = search.parts();
    use std::arch::x86_64::*;
    // SAFETY: each row of LANE_PICKS is 16 i32.
    let pick = |row: usize| unsafe { _mm512_loadu_epi32(LANE_PICKS[row].as_ptr()) };
    let (x_first, x_second, y_first, y_second, z_first, z_second) =
        (pick(0), pick(1), pick(2), pick(3), pick(4), pick(5));
    let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    let (px, py, pz) = (
        _mm512_set1_ps(point[0]),
        _mm512_set1_ps(point[1]),
        _mm512_set1_ps(point[2]),
    );
    let limit = _mm512_set1_ps(bound);
    let stored = list.0.len();
    let mut s = start;
    while s < end {
        let n = (end - s).min(16);
        if slot.saturating_add(n) > spill || spill as usize >= stored {
            // Stores that `min(slot, spill)` or the list's end would redirect: as written.
            return append_scalar(search, point, bound, (s, end), slot);
        }
        let floats = 3 * n;
        // SAFETY: `s + n <= end <= coords.len() / 3`; masked-off lanes are not read.
        let (a, b, c) = unsafe {
            let base = coords.as_ptr().add(3 * s as usize);
            (
                _mm512_maskz_loadu_ps(load_mask(floats, 0), base),
                _mm512_maskz_loadu_ps(load_mask(floats, 16), base.add(16)),
                _mm512_maskz_loadu_ps(load_mask(floats, 32), base.add(32)),
            )
        };
        let dx = _mm512_sub_ps(
            px,
            _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, x_first, b), x_second, c),
        );
        let dy = _mm512_sub_ps(
            py,
            _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, y_first, b), y_second, c),
        );
        let dz = _mm512_sub_ps(
            pz,
            _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, z_first, b), z_second, c),
        );
        // dot(r, r) as `SVec::dot` sums it: (x^2 + y^2) + z^2, no fused multiply-add.
        let d2 = _mm512_add_ps(
            _mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)),
            _mm512_mul_ps(dz, dz),
        );
        let group = ((1u32 << n) - 1) as u16;
        let accepted = _mm512_mask_cmp_ps_mask::<_CMP_LT_OQ>(group, d2, limit);
        let indices = _mm512_add_epi32(_mm512_set1_epi32(s as i32), iota);
        // Compressed in a register, then a masked store: a compressing store to memory is
        // microcoded on AMD Zen 4 and 5 (a fifth of the pass's time).
        let count = (accepted as u32).count_ones();
        let packed = _mm512_maskz_compress_epi32(accepted, indices);
        // SAFETY: `slot + count <= slot + n <= spill < stored`: the accepted indices land in
        // the list. The atomics are plain u32 in memory; no other iteration writes this
        // particle's slots.
        unsafe {
            let at = list.0.as_ptr().add(slot as usize) as *mut i32;
            _mm512_mask_storeu_epi32(at, ((1u32 << count) - 1) as u16, packed);
        }
        slot += count;
        if accepted & (1 << (n - 1)) == 0 {
            // The loop writes each candidate at the current slot: a rejected last one stays.
            list.store(slot, s + n - 1);
        }
        s += n;
    }
    slot
}

/// Lane k of `COMPRESS_PICKS[m]` is the k-th set bit of the 8-bit mask m (0 past the last).
#[cfg(target_arch = "x86_64")]
const fn compress_picks() -> [u64; 256] {
    let mut picks = [0u64; 256];
    let mut m = 0;
    while m < 256 {
        let (mut lane, mut k) = (0, 0);
        while lane < 8 {
            if m & (1 << lane) != 0 {
                picks[m] |= (lane as u64) << (8 * k);
                k += 1;
            }
            lane += 1;
        }
        m += 1;
    }
    picks
}
#[cfg(target_arch = "x86_64")]
static COMPRESS_PICKS: [u64; 256] = compress_picks();

/// The same loop eight candidates at a time with AVX2 (the x86-64-v3 copy). AVX2 has no
/// compress: the accepted lanes' positions come from a 2 KB table indexed by the compare's
/// bitmask. Three loads of eight floats hold eight candidates' x, y, z interleaved; float
/// 3k + c sits in register (3k + c) / 8, so two blends gather one coordinate's eight floats
/// into one register and one permute puts them in order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx,fma,bmi1,bmi2,popcnt")]
#[inline]
fn append_within_avx2(
    search: &Search<'_, '_>,
    point: [f32; 3],
    bound: f32,
    (start, end): (u32, u32),
    mut slot: u32,
) -> u32 {
    let (coords, spill, list) = search.parts();
    use std::arch::x86_64::*;
    let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    // After the blends, lane p of coordinate c's register holds candidate (8r + p - c) / 3
    // for the register r with 8r + p = c (mod 3); these put candidate k at lane k.
    let order_x = _mm256_setr_epi32(0, 3, 6, 1, 4, 7, 2, 5);
    let order_y = _mm256_setr_epi32(1, 4, 7, 2, 5, 0, 3, 6);
    let order_z = _mm256_setr_epi32(2, 5, 0, 3, 6, 1, 4, 7);
    let (px, py, pz) = (
        _mm256_set1_ps(point[0]),
        _mm256_set1_ps(point[1]),
        _mm256_set1_ps(point[2]),
    );
    let limit = _mm256_set1_ps(bound);
    let stored = list.0.len();
    let candidates = (coords.len() / 3) as u32;
    let mut s = start;
    while s < end {
        let n = (end - s).min(8);
        if slot.saturating_add(8) > spill || spill as usize >= stored {
            // Fewer than eight slots before the spill slot, or a list ending before it: as
            // written.
            return append_scalar(search, point, bound, (s, end), slot);
        }
        // SAFETY: `s + n <= end <= candidates`: whole loads where eight candidates remain in
        // the array (lanes past `n` are read but never accepted), masked loads otherwise.
        let (a, b, c) = unsafe {
            let base = coords.as_ptr().add(3 * s as usize);
            if s + 8 <= candidates {
                (
                    _mm256_loadu_ps(base),
                    _mm256_loadu_ps(base.add(8)),
                    _mm256_loadu_ps(base.add(16)),
                )
            } else {
                let floats = _mm256_set1_epi32(3 * n as i32);
                let lanes = |from: i32| _mm256_cmpgt_epi32(floats, _mm256_add_epi32(iota, _mm256_set1_epi32(from)));
                (
                    _mm256_maskload_ps(base, lanes(0)),
                    _mm256_maskload_ps(base.add(8), lanes(8)),
                    _mm256_maskload_ps(base.add(16), lanes(16)),
                )
            }
        };
        let xs = _mm256_permutevar8x32_ps(_mm256_blend_ps::<0x24>(_mm256_blend_ps::<0x92>(a, b), c), order_x);
        let ys = _mm256_permutevar8x32_ps(_mm256_blend_ps::<0x49>(_mm256_blend_ps::<0x24>(a, b), c), order_y);
        let zs = _mm256_permutevar8x32_ps(_mm256_blend_ps::<0x92>(_mm256_blend_ps::<0x49>(a, b), c), order_z);
        let (dx, dy, dz) = (_mm256_sub_ps(px, xs), _mm256_sub_ps(py, ys), _mm256_sub_ps(pz, zs));
        // dot(r, r) as `SVec::dot` sums it: (x^2 + y^2) + z^2, no fused multiply-add.
        let d2 = _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
            _mm256_mul_ps(dz, dz),
        );
        let group = (1u32 << n) - 1;
        let accepted = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(d2, limit)) as u32 & group;
        let count = accepted.count_ones();
        let last = s + n - 1;
        let last_accepted = (accepted >> (n - 1)) & 1;
        let picks = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(COMPRESS_PICKS[accepted as usize] as i64));
        // The accepted indices in order, then the last candidate in every lane: where it was
        // rejected the loop leaves it at the slot after the accepted ones.
        let keep = _mm256_cmpgt_epi32(_mm256_set1_epi32(count as i32), iota);
        let packed = _mm256_blendv_epi8(
            _mm256_set1_epi32(last as i32),
            _mm256_add_epi32(picks, _mm256_set1_epi32(s as i32)),
            keep,
        );
        // The eight slots from `slot` on are the invocation's (see the module's notes): read
        // them, put the lanes the loop writes (`0 ..= count - last_accepted`) over them and
        // store all eight. A masked store instead costs more than the scalar loop on AMD Zen 3.
        let written = _mm256_cmpgt_epi32(_mm256_set1_epi32((count - last_accepted) as i32 + 1), iota);
        // SAFETY: `slot + 8 <= spill < stored`. The atomics are plain u32 in memory; no other
        // invocation reads or writes the slots up to `spill`.
        unsafe {
            let at = list.0.as_ptr().add(slot as usize) as *mut __m256i;
            let before = _mm256_loadu_si256(at);
            _mm256_storeu_si256(at, _mm256_blendv_epi8(before, packed, written));
        }
        slot += count;
        s += n;
    }
    slot
}
