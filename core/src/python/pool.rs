//! The thread pools the bindings run their parallel work in: `threads = 0` is rayon's
//! global pool (every core), `threads = n` a pool of `n` threads, built once per size and
//! shared by every object asking for that size (a render asks once per tile).
//!
//! Bottom of `python/` (see `layers.rs`); `tree.rs`, `integrator.rs` and
//! `reconstruction.rs` run their construction and every wave inside `Pool::install`.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// A `threads` argument, checked.
fn checked(threads: i64) -> PyResult<usize> {
    if threads < 0 {
        return Err(PyValueError::new_err(format!("threads must be >= 0 (0 = all cores), got {threads}")));
    }
    Ok(threads as usize)
}

/// The threads a `threads` argument means: all cores for 0 (rayon's global pool, which
/// `RAYON_NUM_THREADS` can limit), else `threads`.
pub(crate) fn thread_count(threads: i64) -> PyResult<usize> {
    let n = checked(threads)?;
    Ok(if n == 0 { rayon::current_num_threads() } else { n })
}

/// The pool of one object; `None` is rayon's global pool.
#[derive(Clone)]
pub(crate) struct Pool(Option<Arc<rayon::ThreadPool>>);

impl Pool {
    /// The pool of `threads` threads (0 = all cores), from the cache.
    pub(crate) fn get(threads: i64) -> PyResult<Pool> {
        let n = checked(threads)?;
        if n == 0 {
            return Ok(Pool(None));
        }
        static POOLS: OnceLock<Mutex<HashMap<usize, Arc<rayon::ThreadPool>>>> = OnceLock::new();
        let mut pools = POOLS.get_or_init(Default::default).lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = pools.get(&n) {
            return Ok(Pool(Some(p.clone())));
        }
        let p = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .thread_name(move |i| format!("lightcuts-{n}-{i}"))
            .build()
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start {n} threads: {e}")))?;
        let p = Arc::new(p);
        pools.insert(n, p.clone());
        Ok(Pool(Some(p)))
    }

    /// Runs `f` with its parallel loops on this pool's threads.
    pub(crate) fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.0 {
            Some(p) => p.install(f),
            None => f(),
        }
    }
}
