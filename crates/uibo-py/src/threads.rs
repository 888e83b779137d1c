//! `uibo.set_num_threads` / `uibo.get_num_threads`: the threads uibo's parallel work uses.
//!
//! Every long call of the module runs through [`run`]: the GIL is released and the work runs
//! inside uibo's own rayon pool when a thread count was set (faer and the batched predictions
//! take their parallelism from the current rayon pool), else in rayon's global pool (one thread
//! per core). Results do not depend on the count. `python/uibo/__init__.py` registers the same two
//! functions with threadpoolctl, so `threadpool_limits(1)` limits uibo as it limits BLAS.

use std::sync::{Arc, Mutex};

use pyo3::prelude::*;

use crate::errors::{Error, Result, extract_usize};

/// Most threads one may ask for.
const MAX_THREADS: usize = 1024;

/// The pool of a `set_num_threads(n)`; `None`: rayon's global pool.
static POOL: Mutex<Option<Arc<rayon::ThreadPool>>> = Mutex::new(None);

fn pool() -> Option<Arc<rayon::ThreadPool>> {
    POOL.lock().ok().and_then(|p| p.clone())
}

/// Runs `work` with the GIL released, in uibo's pool (see the [module docs](self)).
pub(crate) fn run<T: Send>(py: Python<'_>, work: impl FnOnce() -> T + Send) -> T {
    let pool = pool();
    py.detach(move || match pool {
        Some(p) => p.install(work),
        None => work(),
    })
}

/// Sets the number of threads of uibo's parallel work.
///
/// It applies to every later call of the package (fits, predictions, suggestions, the experiment
/// runner's default ``jobs``), from any Python thread. ``threadpoolctl.threadpool_limits`` sets
/// it too (user API ``"uibo"``). Results do not depend on it.
///
/// Parameters
/// ----------
/// n : int or None, default=None
///     Number of threads, at most 1024; ``None`` or 0 restores the default, one per core.
///
/// Raises
/// ------
/// InvalidInputError
///     ``n`` is negative or more than 1024.
///
/// See Also
/// --------
/// get_num_threads : The current number.
///
/// Examples
/// --------
/// >>> import uibo
/// >>> uibo.set_num_threads(1)
/// >>> uibo.get_num_threads()
/// 1
/// >>> uibo.set_num_threads(None)
#[pyfunction]
#[pyo3(signature = (n=None))]
pub(crate) fn set_num_threads(n: Option<&Bound<'_, PyAny>>) -> Result<()> {
    let n = match n.filter(|o| !o.is_none()) {
        Some(o) => extract_usize(o, "n")?,
        None => 0,
    };
    if n > MAX_THREADS {
        return Err(Error::Value(format!(
            "n = {n} threads is more than {MAX_THREADS}"
        )));
    }
    let new = if n == 0 {
        None
    } else {
        Some(Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .thread_name(|i| format!("uibo-{i}"))
                .build()
                .map_err(|e| Error::Value(format!("cannot start {n} threads: {e}")))?,
        ))
    };
    let mut slot = POOL
        .lock()
        .map_err(|_| Error::Value("the thread settings are poisoned".into()))?;
    *slot = new;
    Ok(())
}

/// Returns the number of threads uibo's parallel work uses now.
///
/// Returns
/// -------
/// int
///     The count of :func:`set_num_threads`, else the number of cores.
///
/// See Also
/// --------
/// set_num_threads : Changes it.
///
/// Examples
/// --------
/// >>> import uibo
/// >>> uibo.get_num_threads() >= 1
/// True
#[pyfunction]
pub(crate) fn get_num_threads() -> usize {
    match pool() {
        Some(p) => p.current_num_threads(),
        None => rayon::current_num_threads(),
    }
}

/// The number of threads a call of this module sees inside its work (for the tests).
#[pyfunction]
pub(crate) fn _threads_in_a_call(py: Python<'_>) -> usize {
    run(py, rayon::current_num_threads)
}
