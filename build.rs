//! Gives every binary and test of the packages that link libtorch an rpath
//! to it, so they run without LD_LIBRARY_PATH: the root package (`boxpush
//! bench`'s yardstick) and nodes/agent (its tests' libtorch reference), via
//! their `build =` keys. torch-sys reports where it found libtorch as
//! `DEP_TCH_LIBTORCH_LIB` to its direct dependents (the root lists torch-sys
//! for that); a package that has tch only as a dev-dependency does not see
//! it, and takes `$LIBTORCH/lib`, where torch-sys looks first.

fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let lib_dir = std::env::var("DEP_TCH_LIBTORCH_LIB").ok().or_else(|| {
        std::env::var("LIBTORCH")
            .ok()
            .map(|root| format!("{root}/lib"))
    });
    if let Some(lib_dir) = lib_dir {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib_dir}");
    }
}
