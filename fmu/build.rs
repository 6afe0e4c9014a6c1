//! Link settings of the FMI library that depend on the target: on macOS the library's install
//! name is `@rpath/agvfmu.dylib`, not the build folder's path, which the linker would write into
//! the binary otherwise.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("macos") {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-install_name,@rpath/agvfmu.dylib");
    }
}
