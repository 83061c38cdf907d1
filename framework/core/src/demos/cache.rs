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
    if Demonstrations::is_old_layout(&dir) {
        eprintln!(
            "note: {} was written before `terminated` and `truncated` were stored apart; \
             collecting it again (the same transitions, from the same seed)",
            dir.display()
        );
        std::fs::remove_dir_all(&dir)
            .with_context(|| format!("removing the old cache entry {}", dir.display()))?;
    }
    if dir.join("meta.json").exists() {
        let demos = Demonstrations::load(&dir)
            .with_context(|| format!("loading cached demonstrations from {}", dir.display()))?;
        return Ok((demos, DemosOrigin::Cached, dir));
    }
    let demos = collect()?;
    let parent = dir.parent().expect("cache entries have a parent");
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let tmp = tempdir_in(parent)?;
    demos.save(&tmp)?;
    std::fs::write(
        tmp.join("description.json"),
        serde_json::to_string_pretty(description)? + "\n",
    )?;
    if std::fs::rename(&tmp, &dir).is_err() {
        // Another process stored the same entry first; ours is identical.
        std::fs::remove_dir_all(&tmp).ok();
    }
    Ok((demos, DemosOrigin::Collected, dir))
}

fn tempdir_in(parent: &Path) -> anyhow::Result<PathBuf> {
    for i in 0..1000u32 {
        let p = parent.join(format!(".tmp-{}-{i}", std::process::id()));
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
}
