//! The commented files in `scenarios/` are the built-ins: each one loads and
//! equals its built-in, and there is one file per built-in.

use etcosim_core::scenario::{BUILTINS, Scenario};
use std::path::PathBuf;

fn folder() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

#[test]
fn every_scenario_file_loads_and_equals_its_builtin() {
    for (name, _) in BUILTINS {
        let path = folder().join(format!("{name}.toml"));
        let loaded =
            Scenario::load(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(loaded, Scenario::builtin(name).unwrap(), "{name}");
        // The file is exactly what `etcosim scenarios show` prints.
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            Scenario::builtin(name).unwrap().to_toml(),
            "{name}: regenerate with `etcosim scenarios show {name} > scenarios/{name}.toml`"
        );
    }
}

#[test]
fn every_file_in_the_folder_is_a_builtin() {
    for entry in std::fs::read_dir(folder()).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        let stem = name.strip_suffix(".toml").unwrap_or_else(|| panic!("unexpected file {name}"));
        assert!(BUILTINS.iter().any(|(n, _)| *n == stem), "{name} is not a built-in");
    }
}

#[test]
fn a_file_that_exists_but_is_not_text_is_named_as_unreadable_not_unknown() {
    let dir = folder();
    let e = Scenario::load(dir.to_str().unwrap()).unwrap_err().to_string();
    assert!(e.contains("cannot be read"), "{e}");
    let path = std::env::temp_dir().join(format!("etcosim-core-{}-binary.toml", std::process::id()));
    std::fs::write(&path, [0x66, 0xff, 0xfe, 0x00, 0x80]).unwrap();
    let e = Scenario::load(path.to_str().unwrap()).unwrap_err().to_string();
    let _ = std::fs::remove_file(&path);
    assert!(e.contains("cannot be read") && e.contains("not UTF-8"), "{e}");
    let e = Scenario::load("/no/such/dir/x.toml").unwrap_err().to_string();
    assert!(e.contains("unknown scenario"), "{e}");
}
