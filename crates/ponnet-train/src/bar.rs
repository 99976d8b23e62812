//! The one progress display of every long command: an animated bar on a terminal, plain
//! lines (done/total, rate, ETA) when stderr goes to a log or a pipe, where a bar would
//! draw nothing.

use std::io::{IsTerminal, Write};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Where [`Progress`] lines go when there is no terminal to draw a bar on.
pub type LineSink = Arc<Mutex<dyn Write + Send>>;

/// A log line at least this often while work goes on.
pub const LINE_INTERVAL: Duration = Duration::from_secs(10);

/// A log line at each of these shares of the total (and at the end).
pub const LINE_PERCENT_STEP: u64 = 10;

/// Progress of `len` steps of one long job. Cheap to update from any thread.
pub struct Progress {
    bar: ProgressBar,
    lines: Option<Lines>,
}

/// The log-line state of a [`Progress`] without a terminal.
struct Lines {
    sink: LineSink,
    what: String,
    interval: Duration,
    state: Mutex<LineState>,
}

struct LineState {
    start: Instant,
    /// The first position reported and when: the rate counts from it, so that a job resumed
    /// at step 236 does not claim 236 steps in its first millisecond.
    first: Option<(Instant, u64)>,
    last_line: Instant,
    /// The next share of the total (in percent) that prints a line.
    next_percent: u64,
    message: String,
}

/// A progress display in the project's one style, `what` as its prefix: a bar when stderr
/// is a terminal, a line every [`LINE_INTERVAL`] or [`LINE_PERCENT_STEP`] % otherwise, and
/// nothing when `show` is false.
pub fn bar(show: bool, len: u64, what: &str) -> Progress {
    if !show {
        return Progress::hidden();
    }
    if std::io::stderr().is_terminal() {
        return Progress::terminal(len, what);
    }
    Progress::lines(
        len,
        what,
        LINE_INTERVAL,
        Arc::new(Mutex::new(std::io::stderr())),
    )
}

impl Progress {
    /// Shows nothing (positions are still counted).
    pub fn hidden() -> Self {
        Self {
            bar: ProgressBar::hidden(),
            lines: None,
        }
    }

    /// An animated bar on stderr.
    pub fn terminal(len: u64, what: &str) -> Self {
        let bar = ProgressBar::new(len);
        if let Ok(style) = ProgressStyle::with_template(
            "{prefix:>14} [{bar:30}] {pos}/{len} {per_sec} ETA {eta} {msg}",
        ) {
            bar.set_style(style);
        }
        bar.set_prefix(what.to_string());
        Self { bar, lines: None }
    }

    /// Plain lines into `sink`: one at least every `interval` while work goes on, one at
    /// each [`LINE_PERCENT_STEP`] % of `len`, and one when finished.
    pub fn lines(len: u64, what: &str, interval: Duration, sink: LineSink) -> Self {
        let bar = ProgressBar::hidden();
        bar.set_length(len);
        let now = Instant::now();
        Self {
            bar,
            lines: Some(Lines {
                sink,
                what: what.to_string(),
                interval,
                state: Mutex::new(LineState {
                    start: now,
                    first: None,
                    last_line: now,
                    next_percent: LINE_PERCENT_STEP,
                    message: String::new(),
                }),
            }),
        }
    }

    /// Advances by `n` steps.
    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
        self.log(false);
    }

    /// Sets the steps done. A first position past the start (a resumed job) is where the
    /// rate starts counting, on a bar as in the lines.
    pub fn set_position(&self, pos: u64) {
        let resumed = self.bar.position() == 0 && pos > 1;
        self.bar.set_position(pos);
        if resumed {
            self.bar.tick();
            self.bar.reset_eta();
        }
        self.log(false);
    }

    /// The steps done.
    pub fn position(&self) -> u64 {
        self.bar.position()
    }

    /// A short note shown after the counts (a running loss, the DC rate).
    pub fn set_message(&self, msg: impl Into<String>) {
        let msg = msg.into();
        if let Some(lines) = &self.lines {
            lock(&lines.state).message = msg.clone();
        }
        self.bar.set_message(msg);
    }

    /// Ends the display: clears a bar, writes a closing line to a log.
    pub fn finish_and_clear(&self) {
        self.log(true);
        self.bar.finish_and_clear();
    }

    fn log(&self, last: bool) {
        let Some(lines) = &self.lines else { return };
        let (pos, len) = (self.bar.position(), self.bar.length().unwrap_or(0));
        let mut state = lock(&lines.state);
        let now = Instant::now();
        let (since, first_pos) = *state.first.get_or_insert((now, pos));
        let rate = steps_per_second(pos.saturating_sub(first_pos), now.duration_since(since));
        let percent = (pos * 100).checked_div(len).unwrap_or(100);
        let due = now.duration_since(state.last_line) >= lines.interval;
        if !(last || due || percent >= state.next_percent) {
            return;
        }
        state.last_line = now;
        // A line close below a step's share stands for it (no 9 % line then a 10 % one).
        state.next_percent =
            ((percent + LINE_PERCENT_STEP / 2) / LINE_PERCENT_STEP + 1) * LINE_PERCENT_STEP;
        let line = line(
            &lines.what,
            (pos, len, percent),
            rate,
            now.duration_since(state.start),
            &state.message,
            last,
        );
        drop(state);
        // A log that cannot be written to must not stop the work it reports on.
        let _ = writeln!(lock(&lines.sink), "{line}");
    }
}

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Progress")
            .field("position", &self.bar.position())
            .field("length", &self.bar.length())
            .field("lines", &self.lines.is_some())
            .finish()
    }
}

/// Steps per second over `steps` done in `span`; 0 where nothing is measured yet.
fn steps_per_second(steps: u64, span: Duration) -> f64 {
    let secs = span.as_secs_f64();
    if secs > 0.0 { steps as f64 / secs } else { 0.0 }
}

/// `what: done/total (p %), rate/s, ETA 1m 05s[, message]`, or the closing `… done in`
/// (`elapsed` since the display started).
fn line(
    what: &str,
    (pos, len, percent): (u64, u64, u64),
    rate: f64,
    elapsed: Duration,
    message: &str,
    last: bool,
) -> String {
    let secs = elapsed.as_secs_f64();
    let timing = if last {
        format!("done in {}", clock(secs))
    } else if rate > 0.0 {
        format!("ETA {}", clock(len.saturating_sub(pos) as f64 / rate))
    } else {
        "ETA ?".to_string()
    };
    let note = if message.is_empty() {
        String::new()
    } else {
        format!(", {message}")
    };
    format!("{what}: {pos}/{len} ({percent} %), {rate:.1}/s, {timing}{note}")
}

/// `3h 02m`, `4m 05s` or `7s`.
fn clock(secs: f64) -> String {
    let s = secs.round() as u64;
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m {:02}s", s / 60, s % 60),
        _ => format!("{}h {:02}m", s / 3600, s % 3600 / 60),
    }
}

/// A poisoned lock only means another thread panicked mid-line: keep reporting.
fn lock<T: ?Sized>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A [`LineSink`] the test can read back.
    fn sink() -> (LineSink, Arc<Mutex<Vec<u8>>>) {
        let buf = Arc::new(Mutex::new(Vec::new()));
        (buf.clone(), buf)
    }

    fn text(buf: &Arc<Mutex<Vec<u8>>>) -> String {
        String::from_utf8(buf.lock().unwrap().clone()).unwrap()
    }

    #[test]
    fn lines_come_at_each_tenth_and_at_the_end() {
        let (s, buf) = sink();
        let p = Progress::lines(200, "simulate", Duration::from_secs(3600), s);
        for _ in 0..200 {
            p.inc(1);
        }
        p.set_message("DC 50 %");
        p.finish_and_clear();
        let out = text(&buf);
        let lines: Vec<&str> = out.lines().collect();
        // 10 %, 20 %, …, 100 % and the closing line.
        assert_eq!(lines.len(), 11, "{out}");
        assert!(
            lines[0].starts_with("simulate: 20/200 (10 %), "),
            "{}",
            lines[0]
        );
        assert!(lines[0].contains("ETA "), "{}", lines[0]);
        assert!(
            lines[9].starts_with("simulate: 200/200 (100 %)"),
            "{}",
            lines[9]
        );
        assert!(
            lines[10].contains("done in ") && lines[10].ends_with(", DC 50 %"),
            "{}",
            lines[10]
        );
    }

    #[test]
    fn a_due_interval_prints_between_tenths() {
        let (s, buf) = sink();
        let p = Progress::lines(1000, "train", Duration::ZERO, s);
        p.set_position(3);
        p.set_position(4);
        let out = text(&buf);
        assert_eq!(out.lines().count(), 2, "{out}");
        assert!(
            out.lines()
                .nth(1)
                .unwrap()
                .starts_with("train: 4/1000 (0 %)"),
            "{out}"
        );
    }

    #[test]
    fn a_timed_line_just_below_a_tenth_stands_for_it() {
        let (s, buf) = sink();
        let p = Progress::lines(100, "simulate", Duration::ZERO, s);
        p.set_position(9); // due by time (interval 0): printed, and stands for 10 %
        let p = Progress {
            lines: p.lines.map(|mut l| {
                l.interval = Duration::from_secs(3600);
                l
            }),
            ..p
        };
        p.set_position(10);
        p.set_position(20);
        let out = text(&buf);
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines.len(), 2, "{out}");
        assert!(lines[1].starts_with("simulate: 20/100 (20 %)"), "{out}");
    }

    #[test]
    fn a_resumed_job_counts_its_rate_from_where_it_resumed() {
        let (s, buf) = sink();
        let p = Progress::lines(1000, "epoch 2/3", Duration::ZERO, s);
        p.set_position(500); // resumed here: no rate measured yet
        std::thread::sleep(Duration::from_millis(50));
        p.set_position(501);
        let out = text(&buf);
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines.len(), 2, "{out}");
        assert!(lines[0].contains(", 0.0/s, ETA ?"), "{out}");
        // One step in ≥ 50 ms: at most 20 steps a second, not 501 in the first moments.
        let rate: f64 = lines[1]
            .split(", ")
            .find_map(|f| f.strip_suffix("/s"))
            .and_then(|r| r.parse().ok())
            .unwrap_or_else(|| panic!("no rate in {}", lines[1]));
        assert!(rate > 0.0 && rate <= 20.0, "{out}");
    }

    #[test]
    fn clock_reads_like_a_person_would_write_it() {
        assert_eq!(clock(7.4), "7s");
        assert_eq!(clock(245.0), "4m 05s");
        assert_eq!(clock(10_920.0), "3h 02m");
    }

    #[test]
    fn hidden_and_terminal_bars_write_no_lines_but_count() {
        let p = Progress::hidden();
        p.inc(5);
        p.finish_and_clear();
        assert_eq!(p.position(), 5);
    }
}
