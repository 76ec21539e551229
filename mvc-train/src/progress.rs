//! Progress of the long commands (training, data generation, the demo, Table 1): a live bar
//! on a terminal, and plain lines in a log. When stdout is not a terminal (a CI log, `nohup`,
//! a pipe), [`bar`] prints one line to stdout every [`LINE_PERCENT`] percent instead,
//!
//! ```text
//! train: 1500/5000 (30%) loss 0.0831 | elapsed 00:02:05, ETA 00:04:52
//! ```
//!
//! with the bar's message (e.g. the losses) after the count. The lines come from an indicatif
//! draw target, so code that takes a [`ProgressBar`] (`inc`, `set_position`, `set_message`,
//! `finish`) works unchanged either way.

use std::io::{IsTerminal, Write};
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle, TermLike};

/// A line every this many percent when stdout is not a terminal.
pub const LINE_PERCENT: u64 = 5;

/// Separates the fields of the line template (never in a message).
const SEP: char = '\u{1f}';

/// A progress bar of `len` steps named `what`: live on stderr when stdout is a terminal,
/// lines on stdout otherwise (see the module docs).
pub fn bar(len: u64, what: &str) -> ProgressBar {
    if std::io::stdout().is_terminal() {
        let bar = ProgressBar::new(len);
        if let Ok(style) = ProgressStyle::with_template(
            "{prefix:>8} [{bar:30}] {pos}/{len} {msg} elapsed {elapsed_precise} ETA {eta_precise}",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_prefix(what.to_string());
        bar
    } else {
        lines(len, what, Box::new(Stdout))
    }
}

/// Ends a bar of [`bar`]: clears it from a terminal; in a log, prints its last line (100%)
/// if a draw has not already.
pub fn finish(bar: &ProgressBar) {
    if std::io::stdout().is_terminal() {
        bar.finish_and_clear();
    } else {
        bar.finish();
    }
}

/// A bar that prints [`LINE_PERCENT`] lines to `out` (see [`bar`]).
fn lines(len: u64, what: &str, out: Box<dyn Sink>) -> ProgressBar {
    let term = LineTerm {
        what: what.to_string(),
        last: Mutex::new(None),
        out,
    };
    let bar = ProgressBar::with_draw_target(
        Some(len),
        ProgressDrawTarget::term_like_with_hz(Box::new(term), 4),
    );
    let template = [
        "{pos}",
        "{len}",
        "{elapsed_precise}",
        "{eta_precise}",
        "{msg}",
    ]
    .join(&SEP.to_string());
    if let Ok(style) = ProgressStyle::with_template(&template) {
        bar.set_style(style);
    }
    bar
}

/// Where the lines go (stdout, or a buffer in tests).
trait Sink: Send + Sync + std::fmt::Debug {
    /// Writes one line.
    fn line(&self, text: &str);
}

#[derive(Debug)]
struct Stdout;

impl Sink for Stdout {
    fn line(&self, text: &str) {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{text}");
        let _ = out.flush();
    }
}

/// The draw target of a line-mode bar: each draw is the template's fields; a line is
/// written when the position reaches the next [`LINE_PERCENT`] step (and at the end).
#[derive(Debug)]
struct LineTerm {
    what: String,
    /// The last step printed (`percent / LINE_PERCENT`).
    last: Mutex<Option<u64>>,
    out: Box<dyn Sink>,
}

impl LineTerm {
    fn draw(&self, text: &str) {
        let f: Vec<&str> = text.split(SEP).collect();
        let [pos, len, elapsed, eta, msg] = f[..] else {
            return;
        };
        let (Ok(pos), Ok(len)) = (pos.trim().parse::<u64>(), len.trim().parse::<u64>()) else {
            return;
        };
        if len == 0 {
            return;
        }
        let percent = pos.min(len) * 100 / len;
        let step = percent / LINE_PERCENT;
        let Ok(mut last) = self.last.lock() else {
            return;
        };
        if last.is_some_and(|l| l >= step) {
            return;
        }
        *last = Some(step);
        let msg = msg.trim();
        let msg = if msg.is_empty() {
            String::new()
        } else {
            format!(" {msg}")
        };
        self.out.line(&format!(
            "{}: {pos}/{len} ({percent}%){msg} | elapsed {}, ETA {}",
            self.what,
            elapsed.trim(),
            eta.trim()
        ));
    }
}

impl TermLike for LineTerm {
    fn width(&self) -> u16 {
        u16::MAX
    }
    fn move_cursor_up(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn move_cursor_down(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn move_cursor_right(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn move_cursor_left(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn write_line(&self, s: &str) -> std::io::Result<()> {
        self.draw(s);
        Ok(())
    }
    fn write_str(&self, s: &str) -> std::io::Result<()> {
        self.draw(s);
        Ok(())
    }
    fn clear_line(&self) -> std::io::Result<()> {
        Ok(())
    }
    fn flush(&self) -> std::io::Result<()> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::time::Duration;

    #[derive(Debug, Default, Clone)]
    struct Buffer(Arc<Mutex<Vec<String>>>);

    impl Sink for Buffer {
        fn line(&self, text: &str) {
            self.0.lock().unwrap().push(text.to_string());
        }
    }

    #[test]
    fn lines_every_few_percent_with_the_message_and_times() {
        let buf = Buffer::default();
        let bar = lines(1000, "train", Box::new(buf.clone()));
        for i in 0..1000 {
            bar.set_message(format!("loss {:.3}", 1.0 / (i + 1) as f32));
            bar.inc(1);
            if i % 100 == 0 {
                // Let the draw rate limit pass now and then, as a slow loop would.
                std::thread::sleep(Duration::from_millis(260));
            }
        }
        bar.finish();
        let lines = buf.0.lock().unwrap().clone();
        assert!(
            (5..=100 / LINE_PERCENT as usize + 1).contains(&lines.len()),
            "{lines:?}"
        );
        let last = lines.last().unwrap();
        assert!(
            last.starts_with("train: 1000/1000 (100%) loss 0.001 | elapsed "),
            "{last}"
        );
        assert!(last.contains("ETA"), "{last}");
        // Percentages only go up.
        let pct: Vec<u64> = lines
            .iter()
            .map(|l| l.split(['(', '%']).nth(1).unwrap().parse().unwrap())
            .collect();
        assert!(pct.windows(2).all(|w| w[0] < w[1]), "{pct:?}");
    }
}
