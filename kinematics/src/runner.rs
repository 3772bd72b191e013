//! Long work in independent units: the diagnosis' candidate fits, the self-calibration's Monte
//! Carlo trials, the stiffness studies' poses and the stiffness identification's leave-one-out
//! fits all go through one [`Runner`].
//!
//! The crate has no threads (it builds for wasm32): [`Sequential`] runs the units one after
//! another, and the server passes its own runner (`paracal::parallel::Threads`: scoped
//! threads, a job's cancel flag, the command line's progress bar). Whatever the runner,
//! [`map`] returns the results in unit order, so a study does not depend on how its units
//! were spread over threads, and a cancelled runner skips every unit not yet started:
//! cancellation takes effect between any two units of work.

use std::sync::Mutex;

/// Runs the units `0..n` of a batch.
pub trait Runner: Sync {
    /// Calls `unit(i)` once for each `i` in `0..n`, in any order and on any thread, and
    /// returns when all calls have returned. A unit whose call panicked may be missing from
    /// the batch (the runner's threads say so by leaving its result out).
    fn run(&self, n: usize, unit: &(dyn Fn(usize) + Sync));

    /// Whether the caller asked to stop: [`map`] skips the units not yet started.
    fn cancelled(&self) -> bool {
        false
    }
}

/// One unit after another, never cancelled.
pub struct Sequential;

impl Runner for Sequential {
    fn run(&self, n: usize, unit: &(dyn Fn(usize) + Sync)) {
        (0..n).for_each(unit);
    }
}

/// `f(0) .. f(n - 1)` through `runner`, in index order; `None` for a unit skipped because
/// the runner was cancelled, or lost with a worker that panicked.
pub fn map<T: Send>(
    runner: &dyn Runner,
    n: usize,
    f: &(dyn Fn(usize) -> T + Sync),
) -> Vec<Option<T>> {
    let slots: Vec<Mutex<Option<T>>> = (0..n).map(|_| Mutex::new(None)).collect();
    runner.run(n, &|i| {
        if runner.cancelled() {
            return;
        }
        let t = f(i);
        // The lock is only held to store a finished result, so it is never poisoned by `f`.
        if let Ok(mut slot) = slots[i].lock() {
            *slot = Some(t);
        }
    });
    slots
        .into_iter()
        .map(|s| s.into_inner().unwrap_or_else(|e| e.into_inner()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A runner that runs units in reverse order and cancels itself after `stop_after` units:
    /// `map` keeps the index order and skips what follows the cancel.
    struct ReverseStopping {
        done: AtomicUsize,
        stop_after: usize,
    }

    impl Runner for ReverseStopping {
        fn run(&self, n: usize, unit: &(dyn Fn(usize) + Sync)) {
            for i in (0..n).rev() {
                unit(i);
                self.done.fetch_add(1, Ordering::SeqCst);
            }
        }
        fn cancelled(&self) -> bool {
            self.done.load(Ordering::SeqCst) >= self.stop_after
        }
    }

    #[test]
    fn map_keeps_the_index_order_and_skips_units_after_a_cancel() {
        assert_eq!(
            map(&Sequential, 5, &|i| i * i),
            vec![Some(0), Some(1), Some(4), Some(9), Some(16)]
        );
        let r = ReverseStopping {
            done: AtomicUsize::new(0),
            stop_after: 2,
        };
        assert_eq!(
            map(&r, 5, &|i| i * 10),
            vec![None, None, None, Some(30), Some(40)]
        );
        assert!(map(&Sequential, 0, &|i| i).is_empty());
    }
}
