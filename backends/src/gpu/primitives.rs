//! Fill, gather, exclusive scan, radix sort and reductions on the GPU.
//!
//! - Exclusive scan (u32, wrapping), reduce-then-scan: `scan_reduce` writes the total of
//!   every block of `SCAN_BLOCK` values; the block totals are scanned recursively the same
//!   way (as many levels as needed; 1,000,000 values need two); `scan_down` then scans each
//!   block from its scanned offset (each thread sums its consecutive values, the thread sums
//!   are scanned by raking in workgroup memory, each thread writes its prefixes). The top
//!   level is a single block, whose total is the scan's total: one readback.
//! - Radix sort: LSD, `SORT_DIGIT_BITS` (8) bits per pass, `ceil(key_bits / 8)` passes
//!   (the last digit masked to the remaining bits), ping-ponging keys and permutation between
//!   the caller's buffers and scratch (copied back after an odd number of passes). Each
//!   pass: `sort_hist` counts the digits of every block of `SORT_BLOCK` keys, stored
//!   digit-major; the exclusive scan above turns the counts into the first output position of
//!   every (digit, block); `sort_scatter` ranks every key within its block stably (each
//!   thread owns consecutive keys and counts them in its own column of 16-bit counters in
//!   workgroup memory; a scan of each digit's row over the threads gives each thread its
//!   positions) and writes key and permutation there. The first pass reads the identity
//!   permutation instead of a buffer. No atomics.
//! - Reductions: `REDUCE_BLOCK` values per workgroup and pass (coalesced loads, then a
//!   raking combination in a fixed order), passes repeated until one value is left, which is
//!   read back.
//!
//! The geometry favours CPU drivers such as lavapipe, which pay per invocation and per
//! barrier: many values per thread and at most three barriers per kernel.

use super::shaders::{
    ELEMENTWISE_BLOCK, REDUCE_BLOCK, SCAN_BLOCK, SORT_BLOCK, SORT_DIGIT_BITS, SORT_RADIX, identity_bits,
};
use super::{GpuBackend, GpuBuf, Internal, elem_bytes, elem_words, to_u32, words};
use adasph_runtime::{BackendError, BufferId, ElemType, ParamValue, ReduceOp};

impl GpuBackend {
    pub(super) fn fill_impl(&mut self, id: BufferId, b: &GpuBuf, value: ParamValue) -> Result<(), BackendError> {
        if value.elem_type() != b.ty {
            return Err(BackendError::TypeMismatch {
                buffer: id,
                have: b.ty,
                want: value.elem_type(),
            });
        }
        let stride = elem_words(b.ty, self.dim) as u32;
        let pattern = match value {
            ParamValue::Real(x) => [(x as f32).to_bits(), 0, 0, 0],
            ParamValue::U32(x) => [x, 0, 0, 0],
            ParamValue::I32(x) => [x as u32, 0, 0, 0],
            ParamValue::Vec(v) => {
                let z = if self.dim == 3 { (v[2] as f32).to_bits() } else { 0 };
                [(v[0] as f32).to_bits(), (v[1] as f32).to_bits(), z, 0]
            }
        };
        let n_words = to_u32(b.len * stride as usize, "a fill")?;
        if n_words == 0 {
            return Ok(());
        }
        let pipe = self.internal(Internal::Fill)?;
        let u = words(&[n_words, stride, 0, 0, pattern[0], pattern[1], pattern[2], pattern[3]]);
        self.gpu
            .dispatch(&pipe, &u, &[&b.buf], n_words.div_ceil(ELEMENTWISE_BLOCK))
    }

    pub(super) fn gather_impl(
        &mut self,
        src: BufferId,
        perm: BufferId,
        dst: BufferId,
        n: usize,
    ) -> Result<(), BackendError> {
        let s = self.buf(src)?.clone();
        let p = self.typed(perm, ElemType::U32, n)?;
        let d = self.typed(dst, s.ty, n)?;
        if src == dst || perm == dst {
            return Err(BackendError::Unsupported(format!(
                "gather into {dst:?}, which is also its {} (gather needs a separate destination)",
                if src == dst { "source" } else { "permutation" }
            )));
        }
        let n = to_u32(n, "a gather")?;
        if n == 0 {
            return Ok(());
        }
        let stride = elem_words(s.ty, self.dim) as u32;
        let src_len = to_u32(s.len, "a gather source")?;
        let pipe = self.internal(Internal::Gather)?;
        let u = words(&[n, stride, src_len, 0]);
        self.gpu
            .dispatch(&pipe, &u, &[&s.buf, &p.buf, &d.buf], n.div_ceil(ELEMENTWISE_BLOCK))
    }

    fn iota(&mut self, buf: &wgpu::Buffer, n: u32) -> Result<(), BackendError> {
        let pipe = self.internal(Internal::Iota)?;
        self.gpu
            .dispatch(&pipe, &words(&[n, 0, 0, 0]), &[buf], n.div_ceil(ELEMENTWISE_BLOCK))
    }

    /// Record an exclusive scan of `src[0..n]` into `dst[0..n]` (`n > 0`, distinct buffers)
    /// with scratch level `level` onwards (reduce-then-scan: block totals, their scan one
    /// level up, then each block scanned from its offset). Returns the buffer that holds the
    /// total at index 0.
    pub(super) fn encode_scan(
        &mut self,
        src: &wgpu::Buffer,
        dst: &wgpu::Buffer,
        n: u32,
        level: usize,
    ) -> Result<wgpu::Buffer, BackendError> {
        let blocks = n.div_ceil(SCAN_BLOCK);
        if self.scratch.scan_levels.len() <= level {
            self.scratch.scan_levels.resize_with(level + 1, Default::default);
        }
        let bytes = u64::from(blocks) * 4;
        let sums = Self::scratch(
            &self.gpu,
            &mut self.scratch.scan_levels[level].0,
            bytes,
            "adasph scan sums",
        )?;
        let down = self.internal(Internal::ScanDown)?;
        if blocks == 1 {
            self.gpu
                .dispatch(&down, &words(&[n, 1, 0, 0]), &[src, src, dst, &sums], 1)?;
            return Ok(sums);
        }
        let reduce = self.internal(Internal::ScanReduce)?;
        self.gpu
            .dispatch(&reduce, &words(&[n, blocks, 0, 0]), &[src, &sums], blocks)?;
        let scanned = Self::scratch(
            &self.gpu,
            &mut self.scratch.scan_levels[level].1,
            bytes,
            "adasph scan sums scanned",
        )?;
        let total = self.encode_scan(&sums, &scanned, blocks, level + 1)?;
        self.gpu
            .dispatch(&down, &words(&[n, blocks, 1, 0]), &[src, &scanned, dst, &sums], blocks)?;
        Ok(total)
    }

    pub(super) fn scan_impl(&mut self, input: BufferId, output: BufferId, n: usize) -> Result<u32, BackendError> {
        let inp = self.typed(input, ElemType::U32, n)?;
        let out = self.typed(output, ElemType::U32, n)?;
        let n32 = to_u32(n, "a scan")?;
        if n == 0 {
            if out.len > 0 {
                self.gpu.write(&out.buf, 0, &0u32.to_le_bytes())?;
            }
            return Ok(0);
        }
        let src = if input == output {
            // The block scan reads and writes distinct bindings: scan a copy.
            let copy = Self::scratch(
                &self.gpu,
                &mut self.scratch.scan_input,
                u64::from(n32) * 4,
                "adasph scan input",
            )?;
            self.gpu
                .encoder()
                .copy_buffer_to_buffer(&inp.buf, 0, &copy, 0, u64::from(n32) * 4);
            copy
        } else {
            inp.buf.clone()
        };
        let total_buf = self.encode_scan(&src, &out.buf, n32, 0)?;
        if out.len > n {
            self.gpu
                .encoder()
                .copy_buffer_to_buffer(&total_buf, 0, &out.buf, u64::from(n32) * 4, 4);
        }
        let bytes = self.gpu.read(&total_buf, 0, 4)?;
        Ok(u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]))
    }

    pub(super) fn sort_impl(
        &mut self,
        keys: BufferId,
        perm: BufferId,
        n: usize,
        key_bits: u32,
    ) -> Result<(), BackendError> {
        let k = self.typed(keys, ElemType::U32, n)?;
        let p = self.typed(perm, ElemType::U32, n)?;
        if keys == perm {
            return Err(BackendError::Unsupported(format!(
                "sort_by_key with keys and permutation in the same buffer {keys:?}"
            )));
        }
        let n = to_u32(n, "a sort")?;
        if n == 0 {
            return Ok(());
        }
        let bits = key_bits.min(32);
        let passes = bits.div_ceil(SORT_DIGIT_BITS);
        if passes == 0 || n == 1 {
            return self.iota(&p.buf, n);
        }
        let blocks = n.div_ceil(SORT_BLOCK);
        let bytes = u64::from(n) * 4;
        let hist_bytes = u64::from(blocks) * u64::from(SORT_RADIX) * 4;
        let kt = Self::scratch(&self.gpu, &mut self.scratch.sort_keys, bytes, "adasph sort keys")?;
        let pt = Self::scratch(&self.gpu, &mut self.scratch.sort_perm, bytes, "adasph sort perm")?;
        let hist = Self::scratch(
            &self.gpu,
            &mut self.scratch.sort_hist,
            hist_bytes,
            "adasph sort histogram",
        )?;
        let offsets = Self::scratch(
            &self.gpu,
            &mut self.scratch.sort_hist_scanned,
            hist_bytes,
            "adasph sort offsets",
        )?;
        let hist_pipe = self.internal(Internal::SortHist)?;
        let scatter_pipe = self.internal(Internal::SortScatter)?;
        for pass in 0..passes {
            let (kin, kout, pin, pout) = if pass % 2 == 0 {
                (&k.buf, &kt, &p.buf, &pt)
            } else {
                (&kt, &k.buf, &pt, &p.buf)
            };
            let shift = pass * SORT_DIGIT_BITS;
            let digit_bits = (bits - shift).min(SORT_DIGIT_BITS);
            let mask = (1u32 << digit_bits) - 1;
            let first = u32::from(pass == 0);
            let u = words(&[n, shift, mask, blocks, first, 0, 0, 0]);
            self.gpu.dispatch(&hist_pipe, &u, &[kin, &hist], blocks)?;
            self.encode_scan(&hist, &offsets, blocks * SORT_RADIX, 0)?;
            self.gpu
                .dispatch(&scatter_pipe, &u, &[kin, pin, &offsets, kout, pout], blocks)?;
        }
        if passes % 2 == 1 {
            let enc = self.gpu.encoder();
            enc.copy_buffer_to_buffer(&kt, 0, &k.buf, 0, bytes);
            enc.copy_buffer_to_buffer(&pt, 0, &p.buf, 0, bytes);
        }
        Ok(())
    }

    /// The scratch buffer that a reduction kernel writes `n` values of `ty` into.
    pub(super) fn reduce_out(&mut self, ty: ElemType, n: u32) -> Result<wgpu::Buffer, BackendError> {
        let bytes = u64::from(n) * elem_bytes(ty, self.dim) as u64;
        Self::scratch(&self.gpu, &mut self.scratch.reduce_out, bytes, "adasph reduce_out")
    }

    /// Reduce `src[0..n]` (`n > 0`) on the device and read back the bytes of the result.
    pub(super) fn reduce_device(
        &mut self,
        src: wgpu::Buffer,
        n: u32,
        op: ReduceOp,
        ty: ElemType,
    ) -> Result<Vec<u8>, BackendError> {
        let elem = elem_bytes(ty, self.dim) as u64;
        let pipe = self.internal(Internal::Reduce(op, ty))?;
        let ident = identity_bits(op, ty);
        let mut cur = src;
        let mut m = n;
        let mut flip = false;
        while m > 1 {
            let groups = m.div_ceil(REDUCE_BLOCK);
            let slot = if flip {
                &mut self.scratch.reduce_b
            } else {
                &mut self.scratch.reduce_a
            };
            let dst = Self::scratch(&self.gpu, slot, u64::from(groups) * elem, "adasph reduce partials")?;
            self.gpu
                .dispatch(&pipe, &words(&[m, groups, ident, 0]), &[&cur, &dst], groups)?;
            cur = dst;
            m = groups;
            flip = !flip;
        }
        self.gpu.read(&cur, 0, elem)
    }
}
