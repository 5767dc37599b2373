//! Progress display: a spinner per pipeline stage on stderr, shown only on a
//! terminal and only when the stage runs longer than a moment.

use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// One running stage; finish it with [`Stage::done`].
pub struct Stage {
    bar: ProgressBar,
    start: Instant,
    quiet: bool,
}

impl Stage {
    /// Starts a stage called `msg`. Nothing is drawn when `quiet` or when
    /// stderr is not a terminal; the spinner appears only after about a second.
    pub fn start(msg: &str, quiet: bool) -> Stage {
        let target = if quiet {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        };
        let bar = ProgressBar::with_draw_target(None, target);
        bar.set_style(
            ProgressStyle::with_template("{spinner} {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar.set_message(msg.to_string());
        // A steady tick after a short delay: quick stages never draw.
        let b = bar.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(800));
            if !b.is_finished() {
                b.enable_steady_tick(Duration::from_millis(120));
            }
        });
        Stage {
            bar,
            start: Instant::now(),
            quiet,
        }
    }

    /// Ends the stage and returns its wall time in seconds.
    pub fn done(self) -> f64 {
        let secs = self.start.elapsed().as_secs_f64();
        self.bar.finish_and_clear();
        let _ = self.quiet;
        secs
    }
}
