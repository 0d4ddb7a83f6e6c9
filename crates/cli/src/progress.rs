//! Progress on stderr for work that takes real time (a headless run lasts as long as its
//! script): a bar when stderr is a terminal, else a plain line every [`PLAIN_EVERY_S`], so a
//! log or CI output shows the run is alive without filling up with redraws.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Work planned to last longer than this shows progress, s; shorter work ends before anyone
/// wonders.
pub const SHOW_AFTER_S: f64 = 2.0;

/// The interval of the plain progress lines when stderr is not a terminal, s.
pub const PLAIN_EVERY_S: f64 = 5.0;

/// Runs `work` on this thread while another shows its progress against `planned_s` of real
/// time (`what` names it, e.g. "clem sim"), when `planned_s` exceeds [`SHOW_AFTER_S`].
pub fn while_running<T>(what: &str, planned_s: f64, work: impl FnOnce() -> T) -> T {
    // A NaN plan shows nothing, as a short one.
    if planned_s.is_nan() || planned_s <= SHOW_AFTER_S {
        return work();
    }
    let (done_tx, done_rx) = mpsc::channel::<()>();
    std::thread::scope(|scope| {
        scope.spawn(move || show(what, planned_s, &done_rx));
        let out = work();
        drop(done_tx);
        out
    })
}

/// Shows the progress until `done` disconnects.
fn show(what: &str, planned_s: f64, done: &mpsc::Receiver<()>) {
    let start = Instant::now();
    if std::io::stderr().is_terminal() {
        let bar = ProgressBar::new((planned_s * 1e3) as u64);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "{what} {{bar:40}} {{elapsed}} of about {planned_s:.0} s"
            ))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        while done.recv_timeout(Duration::from_millis(100)) == Err(mpsc::RecvTimeoutError::Timeout)
        {
            bar.set_position(start.elapsed().as_millis() as u64);
        }
        bar.finish_and_clear();
    } else {
        while done.recv_timeout(Duration::from_secs_f64(PLAIN_EVERY_S))
            == Err(mpsc::RecvTimeoutError::Timeout)
        {
            eprintln!(
                "{what}: {:.0} s of about {planned_s:.1} s (real time; --fast runs a script on \
                 a simulated clock)",
                start.elapsed().as_secs_f64()
            );
        }
    }
}
