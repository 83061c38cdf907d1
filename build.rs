//! With the `gym` feature, binaries and tests find libpython through an rpath to the directory
//! that `usn-gym`'s build script found it in. Without the feature this does nothing.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if let Ok(dir) = std::env::var("DEP_USN_GYM_PYTHON_LIBDIR") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
