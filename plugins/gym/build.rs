//! Records the linked CPython's version (checked against the venv's at run time) and its
//! library directory (an rpath, so that binaries find libpython without `LD_LIBRARY_PATH`).

fn main() {
    let cfg = pyo3_build_config::get();
    println!(
        "cargo:rustc-env=USN_GYM_LINKED_PYTHON={}.{}",
        cfg.version().major,
        cfg.version().minor
    );
    if let Some(dir) = cfg.lib_dir() {
        // For this package's own targets, and (as `DEP_USN_GYM_PYTHON_LIBDIR`) for dependents.
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
        println!("cargo:libdir={dir}");
    }
    println!("cargo:rerun-if-env-changed=PYO3_PYTHON");
    println!("cargo:rerun-if-env-changed=VIRTUAL_ENV");
}
