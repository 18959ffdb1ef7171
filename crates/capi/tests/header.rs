//! The committed C header `include/sinew.h` is what cbindgen makes of the
//! crate today. `SINEW_BLESS=1 cargo test -p sinew-capi --test header`
//! rewrites it.

use std::path::Path;

#[test]
fn header_is_up_to_date() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(dir)
        .with_config(config)
        .generate()
        .expect("cbindgen failed")
        .write(&mut generated);
    let generated = String::from_utf8(generated).expect("UTF-8 header");
    let path = dir.join("include/sinew.h");
    if std::env::var_os("SINEW_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("write include/sinew.h");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != generated {
        let line = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .map_or(
                committed.lines().count().min(generated.lines().count()),
                |i| i,
            )
            + 1;
        panic!(
            "crates/capi/include/sinew.h is out of date (first difference at line {line}); \
             regenerate it with `SINEW_BLESS=1 cargo test -p sinew-capi --test header` and commit it"
        );
    }
}
