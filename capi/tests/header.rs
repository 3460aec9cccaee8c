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
