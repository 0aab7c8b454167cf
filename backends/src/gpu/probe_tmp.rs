#![cfg(test)]
use super::shaders::*;
use super::*;
use std::time::Instant;

fn time(b: &mut GpuBackend, what: &str, reps: usize, mut f: impl FnMut(&mut GpuBackend)) {
    let sync = b.gpu.storage_buffer("s", 16).unwrap();
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        b.gpu.read(&sync, 0, 4).unwrap();
        let t = Instant::now();
        f(b);
        b.gpu.read(&sync, 0, 4).unwrap();
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!("{what}: {:.2} ms", best * 1e3);
}

#[test]
fn probe_kernels() {
    let Ok(mut b) = GpuBackend::new(3) else { return };
    let n = 1_000_000u32;
    let keys = b.alloc(ElemType::U32, n as usize).unwrap();
    b.upload(keys, &HostData::U32((0..n).map(|x| x.wrapping_mul(2654435761) >> 2).collect())).unwrap();
    let kb = b.buf(keys).unwrap().buf.clone();
    let kt = b.gpu.storage_buffer("kt", (n * 4) as u64).unwrap();
    let pt = b.gpu.storage_buffer("pt", (n * 4) as u64).unwrap();
    let pt2 = b.gpu.storage_buffer("pt2", (n * 4) as u64).unwrap();
    let noks = std::fs::read_to_string("/tmp/scatter_noks.wgsl").unwrap();
    for round in 0..2 {
    for (name, src) in [("ks", SORT_SCATTER_SRC), ("noks", noks.as_str())] {
        let (bits, k) = (4u32, 16u32);
        let radix = 1 << bits;
        let hp = b.gpu.build_pipe("h", &geometry_with(SORT_HIST_SRC, k, radix), &[true, false], false).unwrap();
        let sp = b.gpu.build_pipe("s", &geometry_with(src, k, radix), &[true, true, true, false, false], false).unwrap();
        let block = 64 * k;
        let blocks = n.div_ceil(block);
        let hist = b.gpu.storage_buffer("h", (blocks * radix * 4) as u64).unwrap();
        let offs = b.gpu.storage_buffer("o", (blocks * radix * 4) as u64).unwrap();
        let u = words(&[n, 0, radix - 1, blocks, 1, 0, 0, 0]);
        let u2 = words(&[n, 0, radix - 1, blocks, 0, 0, 0, 0]);
        time(&mut b, &format!("{round} {name}: hist"), 6, |b| b.gpu.dispatch(&hp, &u, &[&kb, &hist], blocks).unwrap());
        b.encode_scan(&hist, &offs, blocks * radix, 0).unwrap();
        time(&mut b, &format!("{round} {name}: scatter first"), 6, |b| b.gpu.dispatch(&sp, &u, &[&kb, &pt2, &offs, &kt, &pt], blocks).unwrap());
        time(&mut b, &format!("{round} {name}: scatter"), 6, |b| b.gpu.dispatch(&sp, &u2, &[&kb, &pt2, &offs, &kt, &pt], blocks).unwrap());
    }
    }
}
