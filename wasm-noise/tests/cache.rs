//! The compiled-module cache holds native code, so it only ever loads entries that carry a
//! valid tag under this installation's secret: tampered entries, another module's code under
//! this module's name, entries signed with another key and entries without a tag are
//! recompiled from the `.wasm` (and rewritten), never deserialised. Plugins that fail
//! validation are not cached.

use std::path::{Path, PathBuf};
use usn_core::batch::Labelled;
use usn_core::noise::{NoiseInput, NoiseModel};
use usn_core::obs::ObsSlice;
use usn_wasm_noise::native_reference::CounterSymmetric;
use usn_wasm_noise::{Limits, ModuleCache, WasmNoise};

fn symmetric_wat() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/noise-plugins/symmetric.wat")
}

/// A plugin that answers action 0 for every sample (its compiled code differs from the
/// symmetric plugin's).
const ZERO: &str = r#"(module
  (memory (export "memory") 1)
  (global $heap (mut i32) (i32.const 1024))
  (func (export "usn_abi_version") (result i32) (i32.const 1))
  (func (export "usn_alloc") (param $len i32) (result i32) (local $p i32)
    (local.set $p (global.get $heap))
    (global.set $heap (i32.and (i32.add (i32.add (local.get $p) (local.get $len)) (i32.const 7)) (i32.const -8)))
    (local.get $p))
  (func (export "usn_init") (param i32 i32 f32 i64 i32 i32) (result i32) (i32.const 0))
  (func (export "usn_noise_batch") (param $s i32) (param $n i32) (param $d i32) (param $a i32) (param $o i32) (param $f i64) (result i32)
    (memory.fill (local.get $o) (i32.const 0) (i32.shl (local.get $n) (i32.const 2)))
    (i32.const 0)))"#;

struct Data {
    states: Vec<f32>,
    actions: Vec<u32>,
}

impl Data {
    fn new() -> Self {
        let n = 2000;
        Self {
            states: (0..n * 3).map(|i| (i % 17) as f32 / 8.0 - 1.0).collect(),
            actions: (0..n as u32).map(|i| (i * 7 + 1) % 4).collect(),
        }
    }

    fn input(&self) -> NoiseInput<'_> {
        NoiseInput {
            samples: Labelled {
                states: ObsSlice::f32(&self.states, 3),
                labels: &self.actions,
                num_classes: 4,
            },
            epsilon: 0.4,
            seed: 11,
        }
    }
}

fn load(path: &Path, cache: &ModuleCache) -> WasmNoise {
    WasmNoise::load(path, b"{}".to_vec(), Limits::default(), Some(cache)).unwrap()
}

/// The one `.cwasm` entry in `dir`.
fn entry(dir: &Path) -> PathBuf {
    let entries = entries(dir);
    assert_eq!(entries.len(), 1, "{entries:?}");
    entries[0].clone()
}

/// Every file in `dir` (none if it does not exist).
fn entries(dir: &Path) -> Vec<PathBuf> {
    match std::fs::read_dir(dir) {
        Ok(r) => r.map(|e| e.unwrap().path()).collect(),
        Err(_) => vec![],
    }
}

/// The symmetric plugin gives its native reference's output, and says whether it came from the
/// cache.
fn check_symmetric(cache: &ModuleCache, data: &Data) -> bool {
    let p = load(&symmetric_wat(), cache);
    let reference = CounterSymmetric.corrupt(&data.input()).unwrap();
    assert_eq!(
        p.corrupt(&data.input()).unwrap(),
        reference,
        "wrong code ran"
    );
    p.from_cache()
}

#[test]
fn a_tampered_entry_is_recompiled_not_deserialised() {
    let dir = tempfile::tempdir().unwrap();
    let cache = ModuleCache::with_key_file(dir.path().join("wasm"), dir.path().join("key"));
    let data = Data::new();
    assert!(!check_symmetric(&cache, &data));
    assert!(check_symmetric(&cache, &data));
    let file = entry(cache.dir());
    let good = std::fs::read(&file).unwrap();
    // Flip bytes in the code, the tag, the header, and cut the file short.
    let n = good.len();
    let mut tampered: Vec<Vec<u8>> = [n / 2, n - 1, 40, 20, 0]
        .iter()
        .map(|&i| {
            let mut b = good.clone();
            b[i] ^= 0x5a;
            b
        })
        .collect();
    tampered.push(good[..n - 100].to_vec());
    tampered.push(vec![]);
    for (i, bytes) in tampered.iter().enumerate() {
        std::fs::write(&file, bytes).unwrap();
        assert!(
            !check_symmetric(&cache, &data),
            "tampered entry {i} was loaded"
        );
        // The entry was rewritten with a valid one.
        assert_eq!(
            std::fs::read(&file).unwrap(),
            good,
            "entry {i} not rewritten"
        );
        assert!(check_symmetric(&cache, &data));
    }
}

#[test]
fn another_modules_code_under_this_modules_name_is_not_run() {
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("key");
    let zero_wat = dir.path().join("zero.wat");
    std::fs::write(&zero_wat, ZERO).unwrap();
    let data = Data::new();
    // The zero plugin's entry, written by this installation (valid tag for *its* key).
    let zero_cache = ModuleCache::with_key_file(dir.path().join("zero"), &key);
    assert_eq!(
        load(&zero_wat, &zero_cache).corrupt(&data.input()).unwrap(),
        vec![0; 2000]
    );
    let zero_entry = std::fs::read(entry(zero_cache.dir())).unwrap();
    let cache = ModuleCache::with_key_file(dir.path().join("wasm"), &key);
    assert!(!check_symmetric(&cache, &data));
    let file = entry(cache.dir());
    let good = std::fs::read(&file).unwrap();
    // 1. The whole entry, tag included: the tag binds the entry's key, so it is rejected.
    // 2. Its serialized code alone, without header and tag (what a cache entry used to be).
    // 3. Its code behind this entry's header and tag.
    let mut spliced = good[..40].to_vec();
    spliced.extend_from_slice(&zero_entry[40..]);
    for (i, bytes) in [zero_entry.clone(), zero_entry[40..].to_vec(), spliced]
        .iter()
        .enumerate()
    {
        std::fs::write(&file, bytes).unwrap();
        assert!(
            !check_symmetric(&cache, &data),
            "case {i}: foreign code loaded"
        );
        assert_eq!(std::fs::read(&file).unwrap(), good);
    }
}

#[test]
fn an_entry_written_under_another_key_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let wasm = dir.path().join("wasm");
    let mine = ModuleCache::with_key_file(&wasm, dir.path().join("mine.key"));
    let theirs = ModuleCache::with_key_file(&wasm, dir.path().join("theirs.key"));
    let data = Data::new();
    assert!(!check_symmetric(&theirs, &data));
    assert!(check_symmetric(&theirs, &data));
    assert!(!check_symmetric(&mine, &data), "their entry was loaded");
    assert!(check_symmetric(&mine, &data));
    assert!(!check_symmetric(&theirs, &data), "my entry was loaded");
    assert_ne!(
        std::fs::read(dir.path().join("mine.key")).unwrap(),
        std::fs::read(dir.path().join("theirs.key")).unwrap()
    );
}

#[test]
fn without_a_usable_key_nothing_is_cached() {
    let dir = tempfile::tempdir().unwrap();
    let data = Data::new();
    // The key "file" is a folder; then a file of the wrong length.
    std::fs::write(dir.path().join("short.key"), b"0123").unwrap();
    for key in [dir.path().to_path_buf(), dir.path().join("short.key")] {
        let cache = ModuleCache::with_key_file(dir.path().join("wasm"), key);
        assert!(!check_symmetric(&cache, &data));
        assert!(!check_symmetric(&cache, &data));
        assert!(entries(cache.dir()).is_empty());
    }
    // A key file under a path that cannot be created.
    let cache = ModuleCache::with_key_file(
        dir.path().join("wasm"),
        dir.path().join("short.key/sub/key"),
    );
    assert!(!check_symmetric(&cache, &data));
    assert!(entries(cache.dir()).is_empty());
}

#[test]
fn a_key_is_created_once_and_a_planted_entry_is_not_trusted() {
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("config/usn/cache.key");
    let data = Data::new();
    // A repository arrives with its own `.usn-cache/wasm/<entry>` (here: a copy of a valid
    // entry made under another user's key).
    let other = ModuleCache::with_key_file(
        dir.path().join("repo/.usn-cache/wasm"),
        dir.path().join("other.key"),
    );
    assert!(!check_symmetric(&other, &data));
    let cache = ModuleCache::with_key_file(other.dir(), &key);
    assert!(!key.exists());
    assert!(!check_symmetric(&cache, &data), "planted entry loaded");
    assert_eq!(std::fs::read(&key).unwrap().len(), usn_wasm_noise::KEY_LEN);
    let first = std::fs::read(&key).unwrap();
    assert!(check_symmetric(&cache, &data));
    assert_eq!(std::fs::read(&key).unwrap(), first, "the key changed");
}

#[test]
fn plugins_that_fail_validation_are_not_cached() {
    let dir = tempfile::tempdir().unwrap();
    let cache = ModuleCache::with_key_file(dir.path().join("wasm"), dir.path().join("key"));
    let cases = [
        (
            "wrong ABI version",
            ZERO.replace("(i32.const 1))", "(i32.const 2))"),
        ),
        (
            "an import",
            ZERO.replacen("(memory", r#"(import "env" "f" (func)) (memory"#, 1),
        ),
        (
            "a missing export",
            ZERO.replace(r#"(export "usn_noise_batch")"#, ""),
        ),
        (
            "a trapping start",
            ZERO.replacen("(memory", "(start $s) (func $s unreachable) (memory", 1),
        ),
    ];
    for (what, text) in cases {
        let path = dir.path().join("bad.wat");
        std::fs::write(&path, &text).unwrap();
        assert!(
            WasmNoise::load(&path, vec![], Limits::default(), Some(&cache)).is_err(),
            "{what} accepted"
        );
        assert!(entries(cache.dir()).is_empty(), "{what}: cached");
    }
    // The valid plugin is cached, and nothing else is left in the folder.
    let path = dir.path().join("zero.wat");
    std::fs::write(&path, ZERO).unwrap();
    load(&path, &cache);
    entry(cache.dir());
}
