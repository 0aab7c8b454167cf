//! The DSL's compile errors, pinned: every case in tests/compile_fail/ is one kernel or
//! helper with exactly one error, and its .stderr is the message the macro reports
//! (regenerate with `TRYBUILD=overwrite`, then read every diff).

#[test]
fn compile_fail() {
    let t = trybuild::TestCases::new();
    t.compile_fail("compile_fail/*.rs");
}
