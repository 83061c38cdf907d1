//! `trials.jsonl`: one JSON line per finished trial, appended and flushed as each trial ends,
//! so a crash or Ctrl-C keeps every finished trial. A line cut short by a crash is dropped
//! (and the file truncated back to its last complete line) when the journal is reopened.

use crate::record::TrialRecord;
use anyhow::Context;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Read the complete records of a journal without changing it. An incomplete last line (left
/// by a crash), unreadable lines and repeated records of one trial (two runs on one folder)
/// are skipped with a warning.
pub fn read(path: &Path) -> anyhow::Result<Vec<TrialRecord>> {
    Ok(parse(path, &complete_text(path)?))
}

/// Every complete, readable record of a journal with its 1-based line number, repeats
/// included (what `usn merge` compares). An incomplete last line and unreadable lines are
/// skipped with a warning, as [`read`] does.
pub fn read_numbered(path: &Path) -> anyhow::Result<Vec<(usize, TrialRecord)>> {
    Ok(parse_numbered(path, &complete_text(path)?))
}

/// The complete lines of the journal at `path` (warning about an incomplete last one).
fn complete_text(path: &Path) -> anyhow::Result<Vec<u8>> {
    let mut text = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let complete = complete_len(&text);
    if complete < text.len() {
        eprintln!(
            "warning: {}: ignoring an incomplete last line ({} bytes) left by an interrupted run",
            path.display(),
            text.len() - complete
        );
        text.truncate(complete);
    }
    Ok(text)
}

/// The length of the complete lines at the start of `text` (up to its last newline).
fn complete_len(text: &[u8]) -> usize {
    text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1)
}

/// The readable records of `text` with their 1-based line numbers (unreadable lines are
/// skipped with a warning naming `path` and the line).
fn parse_numbered(path: &Path, text: &[u8]) -> Vec<(usize, TrialRecord)> {
    let mut out = Vec::new();
    for (i, line) in String::from_utf8_lossy(text).lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<TrialRecord>(line) {
            Ok(mut r) => {
                r.upgrade();
                out.push((i + 1, r));
            }
            Err(e) => eprintln!(
                "warning: {}:{}: ignoring an unreadable record ({e})",
                path.display(),
                i + 1
            ),
        }
    }
    out
}

/// The readable records of `text`, each result of a trial once.
fn parse(path: &Path, text: &[u8]) -> Vec<TrialRecord> {
    let mut records: Vec<TrialRecord> = Vec::new();
    let mut seen: std::collections::HashMap<String, Vec<usize>> = Default::default();
    let mut duplicates = 0usize;
    for (_, r) in parse_numbered(path, text) {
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
        let text = match std::fs::read(path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        };
        let complete = complete_len(&text);
        if complete < text.len() {
            eprintln!(
                "warning: {}: dropping an incomplete last line ({} bytes) left by an interrupted run",
                path.display(),
                text.len() - complete
            );
            let f = OpenOptions::new().write(true).open(path)?;
            f.set_len(complete as u64)
                .with_context(|| format!("truncating {}", path.display()))?;
        }
        let records = parse(path, &text[..complete]);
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
