//! Gives every binary and test of the packages that link libtorch an rpath
//! to it, so they run without LD_LIBRARY_PATH. torch-sys reports where it
//! found libtorch as `DEP_TCH_LIBTORCH_LIB` to its direct dependents, which
//! is why each such package lists torch-sys next to tch. Shared by the root
//! package, nodes/agent and config via their `build =` keys.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(lib_dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib_dir}");
    }
}
