//! Integration tests that launch the real `etcosim` binary and processes.

#[test]
fn binary_is_available() {
    let exe = env!("CARGO_BIN_EXE_etcosim");
    assert!(std::path::Path::new(exe).exists(), "{exe}");
}
