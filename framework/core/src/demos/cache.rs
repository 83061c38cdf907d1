//! The demonstration cache: a set is stored under `<cache>/demos/<hash>/`, the hash being
//! SHA-256 of a canonical JSON description of what produced it (environment, expert and its
//! parameters, budget, seed, format version). A second run with the same description loads
//! the set instead of collecting it again.

use super::Demonstrations;
use anyhow::Context;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Bump when the on-disk layout or the collection procedure changes.
const FORMAT_VERSION: u32 = 1;

/// The cache key of a description (any serialisable value).
pub fn key(description: &serde_json::Value) -> String {
    let text = serde_json::json!({ "format": FORMAT_VERSION, "demos": description }).to_string();
    let digest = Sha256::digest(text.as_bytes());
    digest.iter().take(16).map(|b| format!("{b:02x}")).collect()
}

/// Where a set with this description lives in the cache.
pub fn path(cache_dir: &Path, description: &serde_json::Value) -> PathBuf {
    cache_dir.join("demos").join(key(description))
}

/// Whether the set was loaded from the cache or collected now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DemosOrigin {
    /// Read from the cache.
    Cached,
    /// Collected by this call (and stored).
    Collected,
}

/// Load the set from the cache, or produce it with `collect` and store it (atomically: a
/// crash never leaves a half-written entry behind).
pub fn load_or_collect(
    cache_dir: &Path,
    description: &serde_json::Value,
    collect: impl FnOnce() -> anyhow::Result<Demonstrations>,
) -> anyhow::Result<(Demonstrations, DemosOrigin, PathBuf)> {
    let dir = path(cache_dir, description);
    let parent = dir.parent().expect("cache entries have a parent");
    remove_stale_temporaries(parent);
    if dir.exists() {
        let problem = if Demonstrations::is_old_layout(&dir) {
            anyhow::anyhow!(
                "written before `terminated` and `truncated` were stored apart (the same \
                 transitions, from the same seed, are collected again)"
            )
        } else {
            match Demonstrations::load(&dir) {
                Ok(demos) => return Ok((demos, DemosOrigin::Cached, dir)),
                Err(e) => e,
            }
        };
        eprintln!(
            "note: the cached demonstrations in {} cannot be used ({problem:#}); collecting \
             them again",
            dir.display()
        );
        // Another process may have removed it first (and be collecting it again).
        match std::fs::remove_dir_all(&dir) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            other => other,
        }
        .with_context(|| {
            format!(
                "removing the unusable cache entry {} (delete that folder by hand)",
                dir.display()
            )
        })?;
    }
    let demos = collect()?;
    demos
        .check_finite()
        .context("the collected demonstrations cannot be used")?;
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let tmp = tempdir_in(parent)?;
    let stored = (|| {
        demos.save(&tmp)?;
        std::fs::write(
            tmp.join("description.json"),
            serde_json::to_string_pretty(description)? + "\n",
        )
        .with_context(|| format!("writing {}", tmp.join("description.json").display()))
    })();
    if let Err(e) = stored {
        std::fs::remove_dir_all(&tmp).ok();
        return Err(e.context(format!("storing demonstrations in {}", parent.display())));
    }
    if std::fs::rename(&tmp, &dir).is_err() {
        // Another process stored the same entry first; ours is identical.
        std::fs::remove_dir_all(&tmp).ok();
    }
    Ok((demos, DemosOrigin::Collected, dir))
}

/// Remove the temporary folders (`.tmp-<pid>-<i>-<host>`) that processes of this host no
/// longer running left in `parent` (a kill during collection). Those of running processes are
/// left alone, and so are other hosts' (a cache shared by a cluster's nodes: their process ids
/// mean nothing here). Names without a host (written before hosts were named) count as this
/// host's.
fn remove_stale_temporaries(parent: &Path) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    let host = host_name();
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(".tmp-") else {
            continue;
        };
        let mut parts = rest.splitn(3, '-');
        let pid = parts.next().and_then(|p| p.parse::<u32>().ok());
        let _index = parts.next();
        let mine = parts.next().is_none_or(|h| h == host);
        if let Some(pid) = pid {
            if mine && pid != std::process::id() && !process_is_running(pid) {
                std::fs::remove_dir_all(entry.path()).ok();
            }
        }
    }
}

/// Whether a process with this id runs on this machine (Linux: `/proc/<pid>`; elsewhere every
/// process is assumed to run, so nothing is removed).
fn process_is_running(pid: u32) -> bool {
    let proc = Path::new("/proc");
    !proc.is_dir() || proc.join(pid.to_string()).exists()
}

/// This machine's host name as temporary names carry it (`[A-Za-z0-9._]` only; Linux:
/// `/proc/sys/kernel/hostname`, else `$HOSTNAME`, else `host`). Process ids are unique only
/// on one host (every Kubernetes pod may be pid 1), so a cache that several machines share
/// names its temporaries by host and pid.
pub fn host_name() -> String {
    let raw = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    let clean: String = raw
        .trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if clean.is_empty() {
        "host".into()
    } else {
        clean
    }
}

/// A suffix no other writer of a shared cache uses at the same time: host, process and a
/// per-process counter (`<host>-<pid>-<n>`).
pub fn unique_suffix() -> String {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    format!(
        "{}-{}-{}",
        host_name(),
        std::process::id(),
        NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    )
}

fn tempdir_in(parent: &Path) -> anyhow::Result<PathBuf> {
    let host = host_name();
    for i in 0..1000u32 {
        let p = parent.join(format!(".tmp-{}-{i}-{host}", std::process::id()));
        if std::fs::create_dir(&p).is_ok() {
            return Ok(p);
        }
    }
    anyhow::bail!(
        "could not create a temporary folder in {}",
        parent.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demos::Budget;
    use crate::env::CartPole;
    use crate::expert::CartPoleHeuristic;

    #[test]
    fn second_call_reuses_the_stored_set() {
        let dir = tempfile::tempdir().unwrap();
        let desc = serde_json::json!({"env": "CartPole-v1", "steps": 300, "seed": 1});
        let collect = || {
            Demonstrations::collect(
                &mut CartPole::new(),
                &mut CartPoleHeuristic,
                "heuristic",
                Budget::Steps(300),
                1,
            )
        };
        let (a, src, _) = load_or_collect(dir.path(), &desc, collect).unwrap();
        assert_eq!(src, DemosOrigin::Collected);
        let (b, src, _) =
            load_or_collect(dir.path(), &desc, || panic!("must not collect again")).unwrap();
        assert_eq!(src, DemosOrigin::Cached);
        assert_eq!(a, b);
        assert_ne!(
            key(&desc),
            key(&serde_json::json!({"env": "CartPole-v1", "steps": 301, "seed": 1}))
        );
    }

    fn clean_set() -> Demonstrations {
        Demonstrations::collect(
            &mut CartPole::new(),
            &mut CartPoleHeuristic,
            "heuristic",
            Budget::Steps(300),
            1,
        )
        .unwrap()
    }

    /// Issue 10: a damaged or tampered cache entry used to train silently. Each damage below
    /// is detected on load and the set is collected again (and stored again), giving the
    /// clean set.
    #[test]
    fn a_damaged_entry_is_detected_and_collected_again() {
        let desc = serde_json::json!({"env": "CartPole-v1", "steps": 300, "seed": 1});
        let clean = clean_set();
        type Damage = fn(&Path);
        let damages: [(&str, Damage); 6] = [
            ("flipped bytes in states.npy", |d| {
                let p = d.join("states.npy");
                let mut b = std::fs::read(&p).unwrap();
                let i = b.len() - 5;
                b[i] ^= 0x40;
                std::fs::write(&p, b).unwrap();
            }),
            ("a NaN in states.npy", |d| {
                let p = d.join("states.npy");
                let mut b = std::fs::read(&p).unwrap();
                let i = b.len() - 4;
                b[i..].copy_from_slice(&f32::NAN.to_le_bytes());
                std::fs::write(&p, b).unwrap();
            }),
            ("states and next_states swapped", |d| {
                std::fs::rename(d.join("states.npy"), d.join("x")).unwrap();
                std::fs::rename(d.join("next_states.npy"), d.join("states.npy")).unwrap();
                std::fs::rename(d.join("x"), d.join("next_states.npy")).unwrap();
            }),
            ("num_actions 2 → 3 in meta.json", |d| {
                let p = d.join("meta.json");
                let t = std::fs::read_to_string(&p).unwrap();
                assert!(t.contains("\"num_actions\": 2"));
                std::fs::write(&p, t.replace("\"num_actions\": 2", "\"num_actions\": 3")).unwrap();
            }),
            ("meta.json deleted", |d| {
                std::fs::remove_file(d.join("meta.json")).unwrap()
            }),
            ("the checksum removed", |d| {
                let p = d.join("meta.json");
                let mut m: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
                m.as_object_mut().unwrap().remove("checksum");
                std::fs::write(&p, m.to_string()).unwrap();
            }),
        ];
        for (what, damage) in damages {
            let dir = tempfile::tempdir().unwrap();
            let (_, _, entry) = load_or_collect(dir.path(), &desc, || Ok(clean_set())).unwrap();
            damage(&entry);
            assert!(Demonstrations::load(&entry).is_err(), "{what}: loaded");
            let mut collected = false;
            let (again, src, _) = load_or_collect(dir.path(), &desc, || {
                collected = true;
                Ok(clean_set())
            })
            .unwrap();
            assert!(collected && src == DemosOrigin::Collected, "{what}");
            assert_eq!(again, clean, "{what}");
            // Stored again: the next call loads it.
            let (_, src, _) =
                load_or_collect(dir.path(), &desc, || panic!("{what}: not stored")).unwrap();
            assert_eq!(src, DemosOrigin::Cached, "{what}");
        }
    }

    /// The race of two writers, made deterministic: while this call collects, "another
    /// process" (the nested call) stores the same entry. The rename of ours then fails, ours
    /// is dropped, and one whole entry is left, with no temporary folder.
    #[test]
    fn a_writer_that_loses_the_race_leaves_the_winners_entry() {
        let dir = tempfile::tempdir().unwrap();
        let desc = serde_json::json!({"env": "CartPole-v1", "steps": 300, "seed": 1});
        let (ours, src, entry) = load_or_collect(dir.path(), &desc, || {
            let (theirs, src, _) = load_or_collect(dir.path(), &desc, || Ok(clean_set()))?;
            assert_eq!(src, DemosOrigin::Collected);
            Ok(theirs)
        })
        .unwrap();
        assert_eq!(src, DemosOrigin::Collected);
        let names: Vec<String> = std::fs::read_dir(dir.path().join("demos"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, [key(&desc)], "temporaries left: {names:?}");
        assert_eq!(Demonstrations::load(&entry).unwrap(), ours);
    }

    #[test]
    fn temporaries_of_dead_processes_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let demos = dir.path().join("demos");
        // No process has a pid this large (Linux caps pids at 2^22).
        let stale = demos.join(".tmp-4294967-0");
        let stale_here = demos.join(format!(".tmp-4294967-1-{}", host_name()));
        // Another host's collection in progress on a shared cache: its pid means nothing here.
        let other_host = demos.join(".tmp-4294967-2-another.node");
        let mine = demos.join(format!(".tmp-{}-7-{}", std::process::id(), host_name()));
        for d in [&stale, &stale_here, &other_host, &mine] {
            std::fs::create_dir_all(d).unwrap();
        }
        let desc = serde_json::json!({"env": "CartPole-v1", "steps": 300, "seed": 1});
        load_or_collect(dir.path(), &desc, || Ok(clean_set())).unwrap();
        assert!(
            !stale.exists() && !stale_here.exists(),
            "a dead process's temporary folder was kept"
        );
        assert!(
            other_host.exists(),
            "another host's temporary folder was removed"
        );
        assert!(
            mine.exists(),
            "a running process's temporary folder was removed"
        );
    }

    #[test]
    fn non_finite_collected_states_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let desc = serde_json::json!({"nan": true});
        let err = load_or_collect(dir.path(), &desc, || {
            let mut d = clean_set();
            let mut row = d.states.row(1).into_owned();
            row[3] = f32::INFINITY;
            d.states.set_row(1, &row);
            Ok(d)
        })
        .unwrap_err();
        assert!(format!("{err:#}").contains("non-finite"), "{err:#}");
    }
}
