//! Progress bars on standard error for work that can take long (indicatif): the diagnosis'
//! candidate fits and the self-calibration's Monte Carlo trials.
//! None when `--quiet` is given or standard error is not a terminal (piped, redirected, in
//! CI), so scripts and `--json` output see nothing of it.

use std::io::IsTerminal;
use std::sync::Arc;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use paracal::parallel::Threads;

/// A bar for `what`, or None when it would not be seen.
pub fn bar(what: &str, quiet: bool) -> Option<ProgressBar> {
    if quiet || !std::io::stderr().is_terminal() {
        return None;
    }
    let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg}: {pos}/{len} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(what.to_string());
    // The spinner turns while a long unit (one candidate fit of 8,000 poses) runs.
    bar.enable_steady_tick(Duration::from_millis(200));
    Some(bar)
}

/// `threads` telling `bar` of each unit done. A work of several batches (the diagnosis'
/// steps) shows each batch from 0 to its length.
pub fn threads(threads: Threads, bar: &Option<ProgressBar>) -> Threads {
    match bar {
        Some(b) => {
            let b = b.clone();
            threads.with_progress(Arc::new(move |done, n| {
                b.set_length(n as u64);
                b.set_position(done as u64);
            }))
        }
        None => threads,
    }
}

/// Clears the bar once the work is done, so the report starts on a clean line.
pub fn finish(bar: Option<ProgressBar>) {
    if let Some(b) = bar {
        b.finish_and_clear();
    }
}
