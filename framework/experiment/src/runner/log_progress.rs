//! Progress for logs: when standard error is not a terminal (a cluster job's log, a pipe), a
//! progress bar draws nothing, so a run prints a plain line instead — every tenth of the
//! trials (at least every trial of a short run), and at least every 30 s while trials finish:
//! `progress: 12/60 trials (1 failed), 0.42 trials/s, about 1 min 54 s left`.

use std::time::Duration;

/// The longest a log waits for a line while trials finish.
pub const EVERY: Duration = Duration::from_secs(30);

/// When to print, and what.
#[derive(Debug, Clone)]
pub struct LogProgress {
    total: usize,
    done: usize,
    failed: usize,
    /// Print every `step` trials.
    step: usize,
    /// When the last line was printed (time since the start).
    last: Duration,
}

impl LogProgress {
    /// For a run of `total` trials.
    pub fn new(total: usize) -> Self {
        Self {
            total,
            done: 0,
            failed: 0,
            step: (total / 10).max(1),
            last: Duration::ZERO,
        }
    }

    /// A trial finished (`failed` or not), `elapsed` after the start: the line to print, if
    /// one is due (every `step` trials, the last one, or [`EVERY`] since the last line).
    pub fn finished(&mut self, failed: bool, elapsed: Duration) -> Option<String> {
        self.done += 1;
        self.failed += usize::from(failed);
        let due = self.done.is_multiple_of(self.step)
            || self.done == self.total
            || elapsed.saturating_sub(self.last) >= EVERY;
        if !due {
            return None;
        }
        self.last = elapsed;
        Some(self.line(elapsed))
    }

    fn line(&self, elapsed: Duration) -> String {
        let secs = elapsed.as_secs_f64();
        let rate = if secs > 0.0 {
            self.done as f64 / secs
        } else {
            0.0
        };
        let left = self.total - self.done;
        let eta = if left == 0 {
            "done".to_string()
        } else if rate > 0.0 {
            format!("about {} left", duration(left as f64 / rate))
        } else {
            "time left unknown".to_string()
        };
        format!(
            "progress: {}/{} {} ({} failed), {rate:.2} trials/s, {eta}",
            self.done,
            self.total,
            if self.total == 1 { "trial" } else { "trials" },
            self.failed
        )
    }
}

/// Seconds in words: `45 s`, `3 min 20 s`, `2 h 05 min`.
fn duration(secs: f64) -> String {
    let s = secs.round() as u64;
    match s {
        0..=59 => format!("{s} s"),
        60..=3599 => format!("{} min {} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_every_tenth_of_the_trials_and_every_30_s() {
        let mut p = LogProgress::new(100);
        let s = Duration::from_secs;
        // Trials 1–9 within 30 s: quiet; the 10th prints.
        for i in 1..10 {
            assert_eq!(p.finished(false, s(i)), None, "trial {i}");
        }
        assert_eq!(
            p.finished(true, s(10)).unwrap(),
            "progress: 10/100 trials (1 failed), 1.00 trials/s, about 1 min 30 s left"
        );
        // 30 s without a tenth: a line all the same.
        assert_eq!(p.finished(false, s(20)), None);
        assert!(p
            .finished(false, s(41))
            .unwrap()
            .starts_with("progress: 12/100"));
        let mut one = LogProgress::new(1);
        assert_eq!(
            one.finished(false, s(7200)).unwrap(),
            "progress: 1/1 trial (0 failed), 0.00 trials/s, done"
        );
        assert_eq!(duration(7500.0), "2 h 05 min");
    }
}
