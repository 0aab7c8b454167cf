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
    b.upload(keys, &HostData::U32((0..n).map(|x| x.wrapping_mul(2654435761)).collect())).unwrap();
    let kb = b.buf(keys).unwrap().buf.clone();
    let blocks = n.div_ceil(SORT_BLOCK);
    let hist = b.gpu.storage_buffer("h", (blocks * 16 * 4) as u64).unwrap();
    let offs = b.gpu.storage_buffer("o", (blocks * 16 * 4) as u64).unwrap();
    let kt = b.gpu.storage_buffer("kt", (n * 4) as u64).unwrap();
    let pt = b.gpu.storage_buffer("pt", (n * 4) as u64).unwrap();
    let hp = b.internal(Internal::SortHist).unwrap();
    let sp = b.internal(Internal::SortScatter).unwrap();
    let fp = b.internal(Internal::Fill).unwrap();
    let u = words(&[n, 0, 15, blocks, 1, 0, 0, 0]);
    time(&mut b, "fill 1M", 3, |b| b.gpu.dispatch(&fp, &words(&[n, 1, 0, 0, 1, 1, 1, 1]), &[&kt], n.div_ceil(64)).unwrap());
    time(&mut b, "hist", 3, |b| b.gpu.dispatch(&hp, &u, &[&kb, &hist], blocks).unwrap());
    time(&mut b, "scan hist", 3, |b| { b.encode_scan(&hist, &offs, blocks * 16, 0).unwrap(); });
    time(&mut b, "scatter", 3, |b| b.gpu.dispatch(&sp, &u, &[&kb, &kb, &offs, &kt, &pt], blocks).unwrap());
    time(&mut b, "scan 1M", 3, |b| { b.encode_scan(&kb, &kt, n, 0).unwrap(); });
}
