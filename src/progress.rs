//! A one-line progress bar on stderr for long commands (`grasplab dataset`, `synth`, `eval`).
//!
//! The bar is redrawn in place only when stderr is a terminal, so logs and pipes stay clean;
//! [`Progress::finish`] always prints one final line, so a log still says how long it took. No
//! crate: a bar that redraws one line needs nothing beyond `std::io::IsTerminal`.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// Width of the bar in characters.
const BAR_WIDTH: usize = 30;
/// The least time between two redraws (a terminal is slow to repaint).
const REDRAW_EVERY: Duration = Duration::from_millis(100);

/// A progress bar over `total` steps of something (`what`, plural: "scenes").
#[derive(Debug)]
pub struct Progress {
    what: String,
    total: usize,
    done: usize,
    started: Instant,
    last_draw: Option<Instant>,
    live: bool,
}

impl Progress {
    /// A bar that draws live when stderr is a terminal.
    pub fn new(what: &str, total: usize) -> Self {
        Self::with_live(what, total, std::io::stderr().is_terminal())
    }

    /// A bar that draws live or not, whatever stderr is (for tests and for `--quiet`).
    pub fn with_live(what: &str, total: usize, live: bool) -> Self {
        Self { what: what.to_string(), total, done: 0, started: Instant::now(), last_draw: None, live }
    }

    /// Sets the steps done so far and redraws (at most every 100 ms, and always at the end).
    pub fn set(&mut self, done: usize) {
        self.done = done.min(self.total);
        if !self.live {
            return;
        }
        let now = Instant::now();
        if self.done < self.total && self.last_draw.is_some_and(|t| now - t < REDRAW_EVERY) {
            return;
        }
        self.last_draw = Some(now);
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "\r{}", self.line());
        let _ = err.flush();
    }

    /// One more step done.
    pub fn inc(&mut self) {
        self.set(self.done + 1);
    }

    /// The bar as text: `[#####     ] 12/40 scenes, 3 s, about 7 s left`.
    pub fn line(&self) -> String {
        let filled = (self.done * BAR_WIDTH).checked_div(self.total).unwrap_or(BAR_WIDTH);
        let elapsed = self.started.elapsed().as_secs_f64();
        let left = if self.done > 0 && self.done < self.total {
            format!(", about {:.0} s left", elapsed / self.done as f64 * (self.total - self.done) as f64)
        } else {
            String::new()
        };
        format!(
            "[{}{}] {}/{} {}, {:.0} s{left}",
            "#".repeat(filled),
            " ".repeat(BAR_WIDTH - filled),
            self.done,
            self.total,
            self.what,
            elapsed
        )
    }

    /// Ends the bar: the final line, always printed.
    pub fn finish(self) {
        let end = if self.live { "\r" } else { "" };
        eprintln!("{end}{}", self.line());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line_shows_the_share_done() {
        let mut p = Progress::with_live("scenes", 4, false);
        assert!(p.line().starts_with(&format!("[{}] 0/4 scenes", " ".repeat(BAR_WIDTH))));
        p.inc();
        p.set(2);
        let line = p.line();
        assert!(line.starts_with(&format!("[{}{}] 2/4 scenes", "#".repeat(15), " ".repeat(15))), "{line}");
        assert!(line.contains("left"), "{line}");
        p.set(9);
        assert!(p.line().starts_with(&format!("[{}] 4/4 scenes", "#".repeat(BAR_WIDTH))));
        assert!(Progress::with_live("scenes", 0, false).line().contains("0/0"));
    }
}
