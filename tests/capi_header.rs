//! The committed C header is what cbindgen makes from `src/capi` now, so the header
//! C and C++ users compile against never drifts from the library.
//! `TOMOMESH_BLESS=1 cargo test --test capi_header` rewrites it.

use std::path::Path;

#[test]
fn the_committed_c_header_is_current() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(root.join("cpp/capi/cbindgen.toml")).unwrap();
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_src(root.join("src/capi/mod.rs"))
        .with_config(config)
        .generate()
        .expect("cbindgen parses src/capi")
        .write(&mut generated);
    let path = root.join("cpp/capi/include/tomomesh.h");
    if std::env::var_os("TOMOMESH_BLESS").is_some() {
        std::fs::write(&path, &generated).unwrap();
        return;
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{} is not what cbindgen makes from src/capi; run `TOMOMESH_BLESS=1 cargo test --test capi_header` and commit it",
        path.display()
    );
    let text = String::from_utf8(generated).unwrap();
    for function in [
        "tomomesh_job_new",
        "tomomesh_job_mesh_volume",
        "tomomesh_mesh_view",
        "tomomesh_last_error",
    ] {
        assert!(text.contains(&format!("{function}(")), "{function} missing");
    }
}
