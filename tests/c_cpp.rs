//! The library as C and C++ users get it: installed by `cpp/capi/CMakeLists.txt` into a
//! prefix (from the libraries this test build made), the C example compiled with
//! `-Wall -Wextra -Werror` through pkg-config, the C++ conduction solver built with
//! `find_package(tomomesh)` and linked statically, both run on phantoms; their
//! outputs read back and checked against physics (exact homogeneous flux,
//! Hashin-Shtrikman bounds), backend crashes survived, and the C example run under
//! valgrind.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

mod common;

struct Installed {
    _dir: tempfile::TempDir,
    root: PathBuf,
    prefix: PathBuf,
}

fn run(command: &mut Command) -> Output {
    let out = command
        .output()
        .unwrap_or_else(|e| panic!("cannot run {command:?}: {e}"));
    assert!(
        out.status.success(),
        "{command:?} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The folder of this test binary, where cargo put `libtomomesh.so` and `.a` of the
/// same build.
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().to_path_buf();
    assert!(
        dir.join("libtomomesh.so").exists() && dir.join("libtomomesh.a").exists(),
        "no libtomomesh.so/.a beside {}: the lib target's crate-type lost cdylib or staticlib",
        exe.display()
    );
    dir
}

/// Installs the library into a temporary prefix once for every test of this file.
fn installed() -> &'static Installed {
    static INSTALLED: OnceLock<Installed> = OnceLock::new();
    INSTALLED.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().to_path_buf();
        let prefix = root.join("prefix");
        let build = root.join("build");
        let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("cpp/capi");
        run(Command::new("cmake")
            .arg("-S")
            .arg(&source)
            .arg("-B")
            .arg(&build)
            .arg(format!(
                "-DTOMOMESH_PREBUILT_DIR={}",
                library_dir().display()
            ))
            .arg(format!("-DCMAKE_INSTALL_PREFIX={}", prefix.display())));
        run(Command::new("cmake").arg("--build").arg(&build));
        run(Command::new("cmake").arg("--install").arg(&build));
        Installed {
            _dir: dir,
            root,
            prefix,
        }
    })
}

impl Installed {
    fn lib(&self) -> PathBuf {
        self.prefix.join("lib")
    }

    fn pkg_config(&self, args: &[&str]) -> Vec<String> {
        let out = run(Command::new("pkg-config")
            .args(args)
            .arg("tomomesh")
            .env("PKG_CONFIG_PATH", self.lib().join("pkgconfig")));
        String::from_utf8(out.stdout)
            .unwrap()
            .split_whitespace()
            .map(String::from)
            .collect()
    }

    /// The C example, built once.
    fn c_example(&self) -> PathBuf {
        static BUILT: OnceLock<PathBuf> = OnceLock::new();
        BUILT
            .get_or_init(|| {
                let exe = self.root.join("mesh_phantom");
                let source =
                    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/c/mesh_phantom.c");
                run(Command::new("cc")
                    .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic"])
                    .arg(&source)
                    .args(self.pkg_config(&["--cflags", "--libs"]))
                    .arg("-o")
                    .arg(&exe));
                exe
            })
            .clone()
    }

    /// The conduction solver, built once with CMake against the static library.
    fn conduction(&self) -> PathBuf {
        static BUILT: OnceLock<PathBuf> = OnceLock::new();
        BUILT
            .get_or_init(|| {
                let build = self.root.join("build-conduction");
                let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/cpp");
                run(Command::new("cmake")
                    .arg("-S")
                    .arg(&source)
                    .arg("-B")
                    .arg(&build)
                    .arg(format!("-DCMAKE_PREFIX_PATH={}", self.prefix.display()))
                    .arg("-DCMAKE_BUILD_TYPE=Release")
                    .arg("-DTOMOMESH_STATIC=ON"));
                run(Command::new("cmake").arg("--build").arg(&build));
                build.join("conduction")
            })
            .clone()
    }

    fn command(&self, exe: &Path) -> Command {
        let mut command = Command::new(exe);
        command
            .env("LD_LIBRARY_PATH", self.lib())
            .env_remove("TOMOMESH_CRASH_BACKEND");
        command
    }
}

/// A phantom scan on disk, made once per test that asks.
fn phantom_scan(dir: &Path, size: usize, seed: u64) -> PathBuf {
    let p = common::phantom(size, seed, false);
    tomomesh::pipeline::write_phantom(&p, dir).unwrap();
    dir.join("scan.tif")
}

/// Builds a C++17 program against the installed library with every warning an
/// error.
fn build_cpp(install: &Installed, source: &Path, exe: &Path) {
    run(Command::new("c++")
        .args(["-std=c++17", "-Wall", "-Wextra", "-Werror"])
        .arg(source)
        .args(install.pkg_config(&["--cflags", "--libs"]))
        .arg("-o")
        .arg(exe));
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn value_after(text: &str, label: &str) -> Vec<f64> {
    let line = text
        .lines()
        .find_map(|l| l.strip_prefix(label))
        .unwrap_or_else(|| panic!("no line '{label}' in:\n{text}"));
    line.split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect()
}

#[test]
fn the_install_has_headers_libraries_and_package_files() {
    let install = installed();
    for file in [
        "include/tomomesh/tomomesh.h",
        "include/tomomesh/tomomesh.hpp",
        "lib/libtomomesh.a",
        "lib/libtomomesh.so",
        "lib/libtomomesh.so.0.1",
        "lib/pkgconfig/tomomesh.pc",
        "lib/cmake/tomomesh/tomomeshConfig.cmake",
        "lib/cmake/tomomesh/tomomeshConfigVersion.cmake",
    ] {
        assert!(install.prefix.join(file).exists(), "{file} not installed");
    }
    let version = install.pkg_config(&["--modversion"]);
    assert_eq!(version, [env!("CARGO_PKG_VERSION")]);
    let cflags = install.pkg_config(&["--cflags"]);
    assert_eq!(
        cflags,
        [format!("-I{}/include/tomomesh", install.prefix.display())]
    );
    // Headers compile on their own as C and C++.
    for (compiler, flags, header) in [
        ("cc", &["-std=c99", "-x", "c"][..], "tomomesh.h"),
        ("c++", &["-std=c++17", "-x", "c++"][..], "tomomesh.hpp"),
        ("c++", &["-std=c++20", "-x", "c++"][..], "tomomesh.hpp"),
    ] {
        run(Command::new(compiler)
            .args(flags)
            .args(["-Wall", "-Wextra", "-Werror", "-fsyntax-only"])
            .args(&cflags)
            .arg(install.prefix.join("include/tomomesh").join(header)));
    }
}

#[test]
fn the_c_example_meshes_a_phantom_and_meshio_reads_its_file() {
    let install = installed();
    let exe = install.c_example();
    let dir = tempfile::tempdir().unwrap();
    let msh = dir.path().join("phantom.msh");
    let out = run(install.command(&exe).arg(&msh).arg("40").arg("7"));
    let text = stdout(&out);
    assert!(text.contains("bad key refused: yes"), "{text}");
    assert!(
        text.contains("first region: 1 matrix, top tag id: 1"),
        "{text}"
    );
    assert_eq!(value_after(&text, "stages: "), [6.0], "{text}");
    let tets = value_after(&text, "tets: ")[0];
    let regions = value_after(&text, "regions: ")[0];
    let script = r#"
import sys, meshio
m = meshio.read(sys.argv[1])
regions = set(int(r) for r in m.cell_data_dict["gmsh:physical"]["tetra"])
print(len(m.cells_dict["tetra"]), len(regions))
"#;
    let read = run(Command::new("python3").arg("-c").arg(script).arg(&msh));
    let counts: Vec<f64> = stdout(&read)
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(
        counts,
        [tets, regions],
        "meshio reads what the API returned"
    );
}

#[test]
fn a_crash_of_tetgen_or_cgal_is_a_backend_status_and_the_c_program_lives() {
    let install = installed();
    let exe = install.c_example();
    let dir = tempfile::tempdir().unwrap();
    for backend in ["TetGen", "CGAL"] {
        let msh = dir.path().join(format!("{backend}.msh"));
        let out = install
            .command(&exe)
            .arg(&msh)
            .arg("32")
            .env("TOMOMESH_CRASH_BACKEND", backend)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(5), "{backend}: {stderr}");
        assert!(stderr.contains("mesh failed (backend)"), "{stderr}");
        assert!(
            stderr.contains(&format!("{backend} crashed (SIGSEGV")),
            "{stderr}"
        );
        assert!(!msh.exists(), "no file from a failed run");
    }
}

#[test]
fn the_conduction_solver_is_exact_for_one_phase_and_within_bounds_for_two() {
    let install = installed();
    let exe = install.conduction();
    let dir = tempfile::tempdir().unwrap();
    let scan = phantom_scan(dir.path(), 56, 7);
    let solve = |args: &[&str]| {
        let out = run(install.command(&exe).arg(&scan).args(args));
        stdout(&out)
    };
    let relative = |k: f64, exact: f64| ((k - exact) / exact).abs();

    // One phase: the linear temperature is in the P1 space, so the flow is the
    // analytic one of the meshed solid, k A / H with A = V / H, up to the tilt of
    // the lateral facets (corners on the cylinder, not one above the other), which
    // breaks the insulated side's zero flux at second order: about 1e-6 here.
    let homogeneous = solve(&["--k-matrix", "2", "--k-aggregate", "2"]);
    let k = value_after(&homogeneous, "effective conductivity: ")[0];
    assert!(
        relative(k, 2.0) < 1e-5,
        "cylinder, one phase: k_eff {k}\n{homogeneous}"
    );
    // In a box every side is a vertical plane: exact to the solver's tolerance.
    let boxed = solve(&[
        "--k-matrix",
        "2",
        "--k-aggregate",
        "2",
        "--set",
        "imaging.sample={ box = { min = [12.0, 12.0, 8.0], max = [36.0, 34.0, 38.0] } }",
    ]);
    let k = value_after(&boxed, "effective conductivity: ")[0];
    assert!(
        relative(k, 2.0) < 1e-9,
        "box, one phase: k_eff {k}\n{boxed}"
    );

    // Two phases, aggregates three times as conductive as the mortar (quartz in
    // cement paste): between the Hashin-Shtrikman bounds at the mesh's fractions.
    let two = solve(&[
        "--sieve-radius",
        "1.5",
        "--k-matrix",
        "1",
        "--k-aggregate",
        "3",
    ]);
    let k = value_after(&two, "effective conductivity: ")[0];
    let bounds = value_after(&two, "hashin-shtrikman bounds: ");
    let fraction = value_after(&two, "aggregate fraction: ")[0];
    assert!(fraction > 0.15 && fraction < 0.45, "{two}");
    assert!(bounds[0] < bounds[1], "{two}");
    assert!(
        bounds[0] <= k && k <= bounds[1],
        "k_eff {k} outside {bounds:?}\n{two}"
    );
    // What enters at the top leaves at the bottom.
    let flows: Vec<f64> = two
        .lines()
        .find_map(|l| l.strip_prefix("heat flow: top "))
        .map(|l| {
            l.split(", bottom ")
                .map(|v| v.trim().parse().unwrap())
                .collect()
        })
        .unwrap();
    assert!(relative(flows[1], flows[0]) < 1e-8, "{two}");
}

/// valgrind on the C example: no invalid access and no definite leak in the caller's
/// process; the children (TetGen, CGAL) leave with `_exit` by design, so only their
/// memory errors count, not what they did not free. valgrind rounds to nearest
/// whatever rounding mode is set, which breaks the interval arithmetic of CGAL's
/// filtered predicates: some surfaces then fail the intersection checks under
/// valgrind only (32^3 phantoms of seeds 5, 7 and 8 do today). The phantom is a
/// small one whose surfaces pass; pick another if a change of the imaging makes
/// this one fail here with "triangles still flip or intersect" and nowhere else.
#[test]
fn valgrind_finds_no_invalid_access_or_leak_in_the_c_example() {
    if Command::new("valgrind").arg("--version").output().is_err() {
        panic!("valgrind is not installed: .ci/install-deps installs it");
    }
    let install = installed();
    let exe = install.c_example();
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("vg.%p.log");
    let out = install
        .command(Path::new("valgrind"))
        .args([
            "--leak-check=full",
            "--errors-for-leak-kinds=definite",
            "--error-exitcode=99",
        ])
        .arg(format!("--log-file={}", log.display()))
        .arg(&exe)
        .arg(dir.path().join("vg.msh"))
        .args(["24", "7"])
        .output()
        .unwrap();
    let mut logs = String::new();
    for entry in std::fs::read_dir(dir.path()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "log") {
            logs.push_str(&std::fs::read_to_string(path).unwrap());
        }
    }
    assert!(out.status.success(), "valgrind: {}\n{logs}", out.status);
    for problem in [
        "Invalid read",
        "Invalid write",
        "Invalid free",
        "uninitialised",
        "Mismatched free",
    ] {
        assert!(!logs.contains(problem), "{problem}:\n{logs}");
    }
    assert!(dir.path().join("vg.msh").exists());
}

#[test]
fn the_readme_cpp_example_builds_and_runs() {
    let install = installed();
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let section = &readme[readme
        .find("## Use from C/C++")
        .expect("the README section")..];
    let code = section
        .split("```cpp\n")
        .nth(1)
        .and_then(|s| s.split("```").next())
        .expect("a C++ block in the section");
    let dir = tempfile::tempdir().unwrap();
    let source = dir.path().join("readme.cpp");
    std::fs::write(&source, code).unwrap();
    let exe = dir.path().join("readme");
    build_cpp(install, &source, &exe);
    let scan = phantom_scan(dir.path(), 40, 5);
    let out = run(install.command(&exe).arg(&scan).current_dir(dir.path()));
    let text = stdout(&out);
    assert!(text.contains(" tets; tet 0 in region "), "{text}");
    assert!(dir.path().join("mesh.msh").exists());
}

/// The C++ wrapper's cohesive view, from a program built against the installed
/// library: wedges on copies of one triangle, tets on their own copies (the
/// program checks them and exits non-zero otherwise), a bad choice refused.
#[test]
fn the_cpp_cohesive_view_splits_the_nodes() {
    let install = installed();
    let dir = tempfile::tempdir().unwrap();
    let exe = dir.path().join("cohesive_view");
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/cohesive_view.cpp");
    build_cpp(install, &source, &exe);
    let scan = phantom_scan(dir.path(), 40, 5);
    let out = run(install.command(&exe).arg(&scan).current_dir(dir.path()));
    let text = stdout(&out);
    let wedges = value_after(&text, "wedges");
    let nodes = value_after(&text, "nodes");
    assert!(wedges[0] > 100.0 && nodes[0] > nodes[1], "{text}");
}
