//! The host loop on one of rayon's worker threads.
//!
//! Called from a thread outside the pool, every parallel loop hands its work to the pool
//! and puts the caller to sleep until a worker wakes it: two thread switches per launch, on
//! top of a third thread competing for the cores. A time step makes about fifty launches,
//! many of them a few microseconds of work, so the switches showed: the 3-D dam break
//! (`scenes/dam_break_3d.json`, 2 threads) ran 5 to 9 % faster with its host loop on a
//! worker, where a launch splits its loop with the workers still spinning from the last one.

/// Runs `f` on a worker of a new rayon pool (sized as the global one would be: by
/// `RAYON_NUM_THREADS`, else the logical CPUs) and returns its result; where no pool can be
/// built, runs `f` on the calling thread. The workers get the main thread's usual 8 MiB of
/// stack.
pub fn on_worker_thread<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    match rayon::ThreadPoolBuilder::new().stack_size(8 << 20).build() {
        Ok(pool) => pool.install(f),
        Err(_) => f(),
    }
}
