use adasph_backends::test_backend;
use adasph_runtime::{Backend, BackendSelector, ElemType, HostData, ParamValue};
use std::time::Instant;

#[test]
fn probe() {
    let mut b = test_backend(BackendSelector::Gpu, 3).unwrap();
    let n = 1_000_000;
    let a = b.alloc(ElemType::U32, n + 1).unwrap();
    let o = b.alloc(ElemType::U32, n + 1).unwrap();
    let p = b.alloc(ElemType::U32, n + 1).unwrap();
    b.upload(a, &HostData::U32((0..n as u32 + 1).map(|x| x.wrapping_mul(2654435761)).collect())).unwrap();
    let _ = b.exclusive_scan(a, o, 1).unwrap();
    for _ in 0..3 {
        let t = Instant::now();
        let _ = b.exclusive_scan(a, o, 1).unwrap();
        println!("tiny scan (readback latency) {:.2} ms", t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        for _ in 0..10 { b.fill(o, ParamValue::U32(3)).unwrap(); }
        let _ = b.exclusive_scan(a, p, 1).unwrap();
        println!("10 fills 1M {:.2} ms", t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        for _ in 0..10 { b.gather(a, a, o, n).unwrap(); }
        let _ = b.exclusive_scan(a, p, 1).unwrap();
        println!("10 gathers 1M {:.2} ms", t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let _ = b.exclusive_scan(a, o, n).unwrap();
        println!("scan 1M {:.2} ms", t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let _ = b.exclusive_scan(a, o, 16000).unwrap();
        println!("scan 16k {:.2} ms", t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        b.sort_by_key(a, p, n, 4).unwrap();
        let _ = b.exclusive_scan(a, o, 1).unwrap();
        println!("sort 1 pass 1M {:.2} ms", t.elapsed().as_secs_f64() * 1e3);
    }
}
