//! Compiles the C++ side of the TetGen and CGAL bridges against Debian's packages.
//!
//! The C++ code is always optimised: CGAL is 20-40x slower at -O0, and each CGAL
//! translation unit is expensive to compile, so they are few and rarely change.

use std::path::Path;

const APT_FIX: &str =
    "sudo apt-get install -y libtet1.5-dev libcgal-dev libgmp-dev libmpfr-dev libboost-dev libhdf5-dev";

fn require_header(header: &str, package: &str) {
    let found = [
        "/usr/include",
        "/usr/include/x86_64-linux-gnu",
        "/usr/include/aarch64-linux-gnu",
        "/usr/local/include",
    ]
    .iter()
    .any(|dir| Path::new(dir).join(header).exists());
    if !found {
        eprintln!(
            "\n\ntomomesh needs the header <{header}> from the Debian package `{package}`, \
             which is not installed.\nFix: {APT_FIX}\n\n"
        );
        std::process::exit(1);
    }
}

fn main() {
    require_header("tetgen.h", "libtet1.5-dev");
    require_header("CGAL/version.h", "libcgal-dev");
    require_header("gmp.h", "libgmp-dev");
    require_header("mpfr.h", "libmpfr-dev");
    require_header("boost/version.hpp", "libboost-dev");
    require_header("hdf5/serial/hdf5.h", "libhdf5-dev");

    for path in [
        "cpp/bridge/common/guard.h",
        "cpp/bridge/tetgen/bridge.h",
        "cpp/bridge/tetgen/bridge.cpp",
        "cpp/bridge/cgal/bridge.h",
        "cpp/bridge/cgal/bridge.cpp",
        "cpp/bridge/cgal/remesh.cpp",
        "src/mesh/tetgen/ffi.rs",
        "src/surface/cgal/ffi.rs",
    ] {
        println!("cargo:rerun-if-changed={path}");
    }

    cxx_build::bridge("src/mesh/tetgen/ffi.rs")
        .file("cpp/bridge/tetgen/bridge.cpp")
        .include("cpp/bridge")
        .std("c++17")
        .define("TETLIBRARY", None)
        .opt_level(2)
        .debug(false)
        .warnings(false)
        .compile("tomomesh_tetgen");
    println!("cargo:rustc-link-lib=dylib=tet");

    cxx_build::bridge("src/surface/cgal/ffi.rs")
        .file("cpp/bridge/cgal/bridge.cpp")
        .file("cpp/bridge/cgal/remesh.cpp")
        .include("cpp/bridge")
        .std("c++17")
        .define("CGAL_DISABLE_ROUNDING_MATH_CHECK", None)
        .define("NDEBUG", None)
        .opt_level(2)
        .debug(false)
        .warnings(false)
        .compile("tomomesh_cgal");
    println!("cargo:rustc-link-lib=dylib=gmp");
    println!("cargo:rustc-link-lib=dylib=mpfr");

    // The shared library's soname changes with each breaking version (0.x: the minor),
    // as cpp/capi/CMakeLists.txt installs it.
    let major = std::env::var("CARGO_PKG_VERSION_MAJOR").unwrap_or_default();
    let minor = std::env::var("CARGO_PKG_VERSION_MINOR").unwrap_or_default();
    let abi = if major == "0" {
        format!("0.{minor}")
    } else {
        major
    };
    println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libtomomesh.so.{abi}");
}
