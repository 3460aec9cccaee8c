//! `include/vxs.h` must be what cbindgen generates from `src/lib.rs` today.
//!
//! Regenerate it with `VXS_BLESS=1 cargo test -p vxs-capi --test header`.

use std::path::Path;

#[test]
fn header_is_up_to_date() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).unwrap();
    let mut fresh = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen could not read src/lib.rs")
        .write(&mut fresh);
    let fresh = String::from_utf8(fresh).unwrap();
    let path = dir.join("include/vxs.h");
    if std::env::var_os("VXS_BLESS").is_some() {
        std::fs::write(&path, &fresh).unwrap();
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "capi/include/vxs.h is out of date with capi/src/lib.rs; regenerate it with\n    \
         VXS_BLESS=1 cargo test -p vxs-capi --test header\nand commit the result"
    );
}

#[test]
fn python_binding_knows_every_status() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let header = std::fs::read_to_string(dir.join("include/vxs.h")).unwrap();
    let python = std::fs::read_to_string(dir.join("python/vxs.py")).unwrap();
    let mut n = 0;
    for line in header.lines() {
        let line = line.trim();
        let Some((name, value)) = line.trim_end_matches(',').split_once(" = ") else {
            continue;
        };
        if !name.starts_with("VXS_") || name == "VXS_STATUS_MAX" {
            continue;
        }
        let entry = format!("\"{name}\": {value},");
        assert!(
            python.contains(&entry),
            "python/vxs.py's STATUS lacks {entry}"
        );
        n += 1;
    }
    assert!(n >= 20, "found only {n} statuses in vxs.h");
}
