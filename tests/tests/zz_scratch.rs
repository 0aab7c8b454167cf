use adasph_runtime::{kernel, SphKernelKind, wgsl_module::assemble, KernelMeta};
use adasph_backends::shader_translate::validate;

#[kernel]
pub fn sel_flex(flag: Field<u32>, out: Out<u32>) {
    out[i] = select(flag[i] > 0u32, 1u32, 0u32);
}


#[kernel]
pub fn flex_div(a: Field<i32>, out: Out<i32>) {
    let n = 0;
    out[i] = a[i] / n;
}
fn show(m: &KernelMeta) {
    for d in [2, 3] {
        let s = assemble(m, d, SphKernelKind::WendlandC4);
        match validate(&s) {
            Ok(_) => println!("{} {}D: valid", m.name, d),
            Err(e) => println!("{} {}D: INVALID {e}", m.name, d),
        }
    }
    println!("--- body of {}:\n{}", m.name, m.wgsl_body);
}

#[test]
fn scratch() {
    for m in [&sel_flex, &flex_div] {
        show(m);
    }
}
