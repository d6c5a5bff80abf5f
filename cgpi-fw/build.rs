//! Puts the selected board's memory layout on the linker path as `memory.x`
//! (cortex-m-rt's `link.x` includes it).
use std::{env, fs, path::PathBuf};

fn main() {
    let board = if env::var_os("CARGO_FEATURE_BOARD_NUCLEO_F446RE").is_some() {
        "memory-nucleo-f446re.x"
    } else {
        "memory-qemu.x"
    };
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::copy(board, out.join("memory.x")).expect("copy the memory layout");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory-qemu.x");
    println!("cargo:rerun-if-changed=memory-nucleo-f446re.x");
    println!("cargo:rerun-if-changed=build.rs");
}
