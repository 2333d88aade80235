//! The engine's threads: a pool made for one piece of work and ended with it, for the walks
//! that share a large tree out between cores (a load's co-ordination numbers in
//! [`crate::plane`], the class sampler's counts in [`crate::classes`]).

/// `work` on a pool of threads made for it and ended with it (rayon's `build_scoped` joins
/// them before it returns), so that no thread of the engine outlives a call: a process that
/// forks afterwards (the command line draws a figure so) forks only the threads it knows of.
/// `None` if the threads could not be started (the caller then does the work on its own).
/// Rayon's parallel iterators inside `work` run on this pool, never on a global one.
pub fn in_own_pool<R: Send>(work: impl FnOnce() -> R + Send) -> Option<R> {
    rayon::ThreadPoolBuilder::new()
        .build_scoped(|thread| thread.run(), |pool| pool.install(work))
        .ok()
}

/// Elements below which a load's walk of the tree (the co-ordination numbers and hints) runs
/// on one thread: starting threads would cost more than they save.
pub const PARALLEL_FILL_ELEMENTS: usize = 1 << 18;
