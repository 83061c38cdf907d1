//! `trials.jsonl`: one JSON line per finished trial, appended and flushed as each trial ends,
//! so a crash or Ctrl-C keeps every finished trial. A line cut short by a crash is dropped
//! (and the file truncated back to its last complete line) when the journal is reopened.

use crate::record::TrialRecord;
use anyhow::Context;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The longest line a journal record may have (64 MiB; a record of 10 000 epochs has a few
/// MiB). A longer line is skipped with a warning without being held in memory.
pub const MAX_LINE_BYTES: usize = 64 << 20;

/// At most this many unreadable lines are named one by one in warnings; the rest are counted.
const NAMED_WARNINGS: usize = 10;

/// Read the complete records of a journal without changing it. An incomplete last line (left
/// by a crash), unreadable lines and repeated records of one trial (two runs on one folder)
/// are skipped with a warning.
pub fn read(path: &Path) -> anyhow::Result<Vec<TrialRecord>> {
    Ok(dedup(path, scan(path, Tail::Warn)?.records))
}

/// Every complete, readable record of a journal with its 1-based line number, repeats
/// included (what `usn merge` compares). An incomplete last line and unreadable lines are
/// skipped with a warning, as [`read`] does.
pub fn read_numbered(path: &Path) -> anyhow::Result<Vec<(usize, TrialRecord)>> {
    Ok(scan(path, Tail::Warn)?.records)
}

/// What [`scan`] says of an incomplete last line.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Tail {
    /// "ignoring" it (the file is left as it is).
    Warn,
    /// "dropping" it (the caller truncates the file to its complete lines).
    Drop,
}

/// What a journal holds.
struct Scan {
    /// Its readable records with their 1-based line numbers.
    records: Vec<(usize, TrialRecord)>,
    /// The length of its complete lines, in bytes (up to its last newline).
    complete: u64,
}

/// Read the journal at `path` line by line: only a regular file, never a line of more than
/// [`MAX_LINE_BYTES`] in memory. An incomplete last line is left out with a warning (as a
/// crash leaves one); one longer than any record is an error, since such a file is no
/// journal (and must not be truncated to make it one).
fn scan(path: &Path, tail: Tail) -> anyhow::Result<Scan> {
    use std::io::BufRead;
    let (file, _) = usn_core::files::open_regular(path, "a run's trials.jsonl")?;
    let mut reader = std::io::BufReader::with_capacity(1 << 20, file);
    let (mut records, mut line, mut unreadable) = (Vec::new(), Vec::new(), 0usize);
    let (mut number, mut complete, mut overlong) = (0usize, 0u64, false);
    let mut tail_len = 0u64;
    loop {
        let buf = reader
            .fill_buf()
            .with_context(|| format!("reading {}", path.display()))?;
        if buf.is_empty() {
            break;
        }
        let (piece, ends) = match buf.iter().position(|&b| b == b'\n') {
            Some(i) => (&buf[..i], true),
            None => (buf, false),
        };
        if !overlong && line.len() + piece.len() > MAX_LINE_BYTES {
            overlong = true;
            line = Vec::new();
        }
        if !overlong {
            line.extend_from_slice(piece);
        }
        tail_len += piece.len() as u64;
        let used = piece.len() + usize::from(ends);
        reader.consume(used);
        if ends {
            number += 1;
            complete += tail_len + 1;
            tail_len = 0;
            let bad = if overlong {
                Some(format!("longer than {MAX_LINE_BYTES} bytes"))
            } else {
                parse_line(&line)
                    .map(|r| records.extend(r.map(|r| (number, r))))
                    .err()
            };
            if let Some(e) = bad {
                unreadable += 1;
                if unreadable <= NAMED_WARNINGS {
                    eprintln!(
                        "warning: {}:{number}: ignoring an unreadable record ({})",
                        path.display(),
                        usn_core::text::printable(&e)
                    );
                }
            }
            line.clear();
            overlong = false;
        }
    }
    if unreadable > NAMED_WARNINGS {
        eprintln!(
            "warning: {}: ignoring {} more unreadable record(s)",
            path.display(),
            unreadable - NAMED_WARNINGS
        );
    }
    if tail_len > 0 {
        anyhow::ensure!(
            tail_len <= MAX_LINE_BYTES as u64,
            "{}: ends with {tail_len} bytes without a line end, more than any record has: this \
             is not a journal written by usn (move it away, or pass another output folder)",
            path.display()
        );
        eprintln!(
            "warning: {}: {} an incomplete last line ({tail_len} bytes) left by an interrupted run",
            path.display(),
            match tail {
                Tail::Warn => "ignoring",
                Tail::Drop => "dropping",
            }
        );
    }
    Ok(Scan { records, complete })
}

/// One line as a record (upgraded to the current form), or why it is unreadable.
fn parse_line(line: &[u8]) -> Result<Option<TrialRecord>, String> {
    let text = std::str::from_utf8(line).map_err(|e| format!("not UTF-8 text: {e}"))?;
    if text.trim().is_empty() {
        return Ok(None);
    }
    let mut r: TrialRecord = serde_json::from_str(text).map_err(|e| e.to_string())?;
    r.upgrade();
    Ok(Some(r))
}

/// `records` (from the journal at `path`), each result of a trial once.
fn dedup(path: &Path, numbered: Vec<(usize, TrialRecord)>) -> Vec<TrialRecord> {
    let mut records: Vec<TrialRecord> = Vec::new();
    let mut seen: std::collections::HashMap<String, Vec<usize>> = Default::default();
    let mut duplicates = 0usize;
    for (_, r) in numbered {
        let same_key = seen.entry(r.key.clone()).or_default();
        if same_key.iter().any(|&j| same_result(&records[j], &r)) {
            duplicates += 1;
        } else {
            same_key.push(records.len());
            records.push(r);
        }
    }
    if duplicates > 0 {
        eprintln!(
            "warning: {}: ignoring {duplicates} repeated record(s) of trials already recorded \
             (two runs wrote to this folder)",
            path.display()
        );
    }
    records
}

/// Whether two records of a trial hold the same result (only the wall-clock time may differ).
pub fn same_result(a: &TrialRecord, b: &TrialRecord) -> bool {
    TrialRecord {
        seconds: b.seconds,
        ..a.clone()
    } == *b
}

/// The append-only trial log of an output directory.
pub struct Journal {
    path: PathBuf,
    file: File,
}

impl Journal {
    /// Open (or create) the journal at `path` and read back its complete records.
    pub fn open(path: &Path) -> anyhow::Result<(Self, Vec<TrialRecord>)> {
        let records = if path.exists() {
            let scan = scan(path, Tail::Drop)?;
            let f = OpenOptions::new().write(true).open(path)?;
            if f.metadata()?.len() > scan.complete {
                f.set_len(scan.complete)
                    .with_context(|| format!("truncating {}", path.display()))?;
            }
            dedup(path, scan.records)
        } else {
            Vec::new()
        };
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        Ok((
            Self {
                path: path.to_path_buf(),
                file,
            },
            records,
        ))
    }

    /// Append one record as a single write of a whole line, then flush it to disk.
    pub fn append(&mut self, record: &TrialRecord) -> anyhow::Result<()> {
        let mut line = serde_json::to_string(record)?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .with_context(|| format!("appending to {}", self.path.display()))?;
        self.file
            .sync_data()
            .with_context(|| format!("syncing {}", self.path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::Status;

    /// A line written before records named their metric loads as scored by its mean return.
    #[test]
    fn records_from_before_metrics_load_as_return() {
        let old = r#"{"key":"k","experiment":"e","noise":"symmetric","noise_index":0,"epsilon":0.2,"method":"BC","method_index":0,"loss":"ce","seed":0,"status":"ok","flip_rate":0.2,"return_mean":187.5,"return_std":3.0,"returns":[185.0,190.0],"epochs":[{"epoch":1,"loss":0.5,"l_pos":0.5}],"seconds":1.0}"#;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trials.jsonl");
        std::fs::write(&path, format!("{old}\n")).unwrap();
        let records = read(&path).unwrap();
        assert_eq!(records.len(), 1);
        let r = &records[0];
        assert_eq!(
            (r.status, r.metric.as_str(), r.score),
            (Status::Ok, "return", Some(187.5))
        );
        assert_eq!(r.scores.get("return"), Some(&187.5));
        assert!(r.epochs[0].extra.is_empty());
    }
}
