//! The extension finds libmujoco.so.3.17.0 in the `mujoco` package installed beside it
//! (site-packages/locoref/_native.abi3.so → site-packages/mujoco/); `locoref/__init__.py`
//! also loads it explicitly before importing the extension.
fn main() {
    println!("cargo:rustc-link-arg-cdylib=-Wl,-rpath,$ORIGIN/../mujoco");
    println!("cargo:rerun-if-changed=build.rs");
}
