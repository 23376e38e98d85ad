//! Fuzzing of every reader: valid files of each format (volumes, the meshes
//! `compare` reads, job files) mutated at random (bit flips, interesting words,
//! truncation, insertion, repeated chunks, absurd numbers in text). Every mutant
//! must be read or refused with an error; none may panic or allocate more than its
//! declared sizes allow.
//!
//! A few hundred cases per format run in CI, the same ones each time; a longer run
//! on new mutants (debug build: overflow checks on):
//! `TOMOMESH_FUZZ_RANDOM=1 PROPTEST_CASES=20000 cargo test --test fuzz_readers`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ndarray::Array3;
use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use tomomesh::export::{read_mesh, write_format, MeshFormat};
use tomomesh::io::{read_volume, Endian, RawSpec, ReadOptions};
use tomomesh::model::{FaceTag, SampleFace, TagTable, TetMesh};
use tomomesh::pipeline::JobConfig;

/// The largest single allocation this thread asked for since the last reset, to hold
/// readers to their declared-size checks (per thread: the tests run side by side).
struct LargestAllocation;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn record(size: usize) {
    // Without a destructor the slot lives as long as its thread; after it is gone
    // (thread exit) there is nothing to record.
    let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
}

fn reset_largest() {
    LARGEST.with(|l| l.set(0));
}

fn largest() -> usize {
    LARGEST.with(Cell::get)
}

// SAFETY: forwards every call to the system allocator unchanged; only records sizes.
unsafe impl GlobalAlloc for LargestAllocation {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        record(layout.size());
        System.alloc(layout)
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        record(layout.size());
        System.alloc_zeroed(layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        record(new_size);
        System.realloc(ptr, layout, new_size)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static ALLOCATOR: LargestAllocation = LargestAllocation;

/// What a mutant of `len` bytes may allocate at once: a compressed page may expand
/// (LZW at most about 2 700 times), nothing else beyond the file. The floor is the
/// TIFF decoder's own cap on its first directory, read before any limit can be set.
fn allocation_bound(len: usize) -> usize {
    (257 << 20).max(4096 * len)
}

#[derive(Debug, Clone)]
enum Mutation {
    FlipBit(Index, u8),
    SetByte(Index, u8),
    /// An interesting 32-bit word, little- or big-endian.
    SetWord(Index, u32, bool),
    Truncate(Index),
    Insert(Index, Vec<u8>),
    RepeatChunk(Index, Index, u8),
    /// A number in a text format replaced by an absurd one.
    AbsurdNumber(Index, &'static str),
}

const WORDS: [u32; 9] = [
    0,
    1,
    0xff,
    0xffff,
    0x1_0000,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_fffe,
    0xffff_ffff,
];
const NUMBERS: [&str; 9] = [
    "0",
    "-1",
    "4294967297",
    "18446744073709551617",
    "99999999999999999999999",
    "1e308",
    "-1e308",
    "nan",
    "inf",
];

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<Index>(), 0u8..8).prop_map(|(i, b)| Mutation::FlipBit(i, b)),
        (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Mutation::SetByte(i, b)),
        (
            any::<Index>(),
            prop::sample::select(&WORDS[..]),
            any::<bool>()
        )
            .prop_map(|(i, w, be)| Mutation::SetWord(i, w, be)),
        any::<Index>().prop_map(Mutation::Truncate),
        (any::<Index>(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(i, b)| Mutation::Insert(i, b)),
        (any::<Index>(), any::<Index>(), 1u8..4)
            .prop_map(|(i, l, n)| Mutation::RepeatChunk(i, l, n)),
        (any::<Index>(), prop::sample::select(&NUMBERS[..]))
            .prop_map(|(i, n)| Mutation::AbsurdNumber(i, n)),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    if bytes.is_empty() {
        return;
    }
    let len = bytes.len();
    match m {
        Mutation::FlipBit(i, b) => bytes[i.index(len)] ^= 1 << b,
        Mutation::SetByte(i, v) => bytes[i.index(len)] = *v,
        Mutation::SetWord(i, w, big) => {
            let word = if *big {
                w.to_be_bytes()
            } else {
                w.to_le_bytes()
            };
            let at = i.index(len);
            for (k, b) in word.iter().enumerate().filter(|(k, _)| at + k < len) {
                bytes[at + k] = *b;
            }
        }
        Mutation::Truncate(i) => bytes.truncate(i.index(len)),
        Mutation::Insert(i, b) => {
            let at = i.index(len + 1);
            bytes.splice(at..at, b.iter().copied());
        }
        Mutation::RepeatChunk(i, l, n) => {
            let at = i.index(len);
            let chunk = bytes[at..(at + 1 + l.index(256)).min(len)].to_vec();
            for _ in 0..*n {
                bytes.splice(at..at, chunk.iter().copied());
            }
        }
        Mutation::AbsurdNumber(i, n) => {
            let from = i.index(len);
            let Some(start) = bytes[from..].iter().position(u8::is_ascii_digit) else {
                return;
            };
            let start = from + start;
            let end = bytes[start..]
                .iter()
                .position(|b| !(b.is_ascii_digit() || *b == b'.'))
                .map_or(len, |e| start + e);
            bytes.splice(start..end, n.bytes());
        }
    }
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300)
}

/// The same mutants on every run (CI), unless `TOMOMESH_FUZZ_RANDOM` is set (the
/// longer runs, which should look where no run looked before).
fn runner() -> TestRunner {
    let config = Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    };
    if std::env::var_os("TOMOMESH_FUZZ_RANDOM").is_some() {
        TestRunner::new(config)
    } else {
        TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
    }
}

/// Mutates `seed` (written as `name` in a folder of its own) and calls `read` on
/// every mutant; `companions` are written beside it unchanged (an XDMF's `.h5`).
fn fuzz(name: &str, seed: &[u8], companions: &[(String, Vec<u8>)], read: impl Fn(&Path) -> bool) {
    let dir = tempfile::tempdir().unwrap();
    for (file, bytes) in companions {
        std::fs::write(dir.path().join(file), bytes).unwrap();
    }
    let path = dir.path().join(name);
    assert!(
        {
            std::fs::write(&path, seed).unwrap();
            read(&path)
        },
        "the unmutated {name} must read"
    );
    let mut runner = runner();
    let result = runner.run(&prop::collection::vec(mutation(), 1..6), |mutations| {
        let mut bytes = seed.to_vec();
        for m in &mutations {
            apply(&mut bytes, m);
        }
        std::fs::write(&path, &bytes).unwrap();
        reset_largest();
        read(&path);
        let largest = largest();
        prop_assert!(
            largest <= allocation_bound(bytes.len()),
            "{name}: {} bytes allocated at once for a file of {} bytes",
            largest,
            bytes.len()
        );
        Ok(())
    });
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
}

fn volume_reads(path: &Path) -> bool {
    read_volume(path, &ReadOptions::default()).is_ok()
}

fn volume() -> Array3<u16> {
    Array3::from_shape_fn((6, 7, 9), |(z, y, x)| (z * 5000 + y * 300 + x * 20) as u16)
}

fn bytes_of(write: impl FnOnce(&Path)) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seed");
    write(&path);
    std::fs::read(&path).unwrap()
}

#[test]
fn tiff_stacks_of_every_sample_type() {
    let v = volume();
    let spacing = [0.1, 0.1, 0.2];
    let seeds = [
        (
            "u8.tif",
            bytes_of(|p| {
                tomomesh::io::write_tiff_stack(p, &v.mapv(|x| (x >> 8) as u8), spacing).unwrap()
            }),
        ),
        (
            "u16.tif",
            bytes_of(|p| tomomesh::io::write_tiff_stack(p, &v, spacing).unwrap()),
        ),
        (
            "f32.tif",
            bytes_of(|p| tomomesh::io::write_tiff_stack(p, &v.mapv(f32::from), spacing).unwrap()),
        ),
    ];
    for (name, seed) in &seeds {
        fuzz(name, seed, &[], volume_reads);
    }
}

/// Classic TIFFs with compressed strips, the decompressors' size claims included.
#[test]
fn compressed_tiffs() {
    use tiff::encoder::{colortype::Gray16, compression::DeflateLevel, Compression, TiffEncoder};
    let v = volume();
    let (nz, ny, nx) = v.dim();
    for (name, compression) in [
        ("lzw.tif", Compression::Lzw),
        ("deflate.tif", Compression::Deflate(DeflateLevel::Fast)),
        ("packbits.tif", Compression::Packbits),
    ] {
        let seed = bytes_of(|p| {
            let file = std::fs::File::create(p).unwrap();
            let mut enc = TiffEncoder::new(file)
                .unwrap()
                .with_compression(compression);
            for z in 0..nz {
                let page: Vec<u16> = v.index_axis(ndarray::Axis(0), z).iter().copied().collect();
                enc.write_image::<Gray16>(nx as u32, ny as u32, &page)
                    .unwrap();
            }
        });
        fuzz(name, &seed, &[], volume_reads);
    }
}

#[test]
fn npy_and_npz_arrays() {
    use ndarray_npy::{NpzWriter, WriteNpyExt};
    let v = volume();
    let npy = bytes_of(|p| v.write_npy(std::fs::File::create(p).unwrap()).unwrap());
    let npy_f32 = bytes_of(|p| {
        v.mapv(f32::from)
            .write_npy(std::fs::File::create(p).unwrap())
            .unwrap()
    });
    let npz = bytes_of(|p| {
        let mut w = NpzWriter::new(std::fs::File::create(p).unwrap());
        w.add_array("volume", &v).unwrap();
        w.finish().unwrap();
    });
    let npz_deflated = bytes_of(|p| {
        use std::io::Write;
        let mut w = zip::ZipWriter::new(std::fs::File::create(p).unwrap());
        let options = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated);
        w.start_file("volume.npy", options).unwrap();
        w.write_all(&npy).unwrap();
        w.finish().unwrap();
    });
    fuzz("u16.npy", &npy, &[], volume_reads);
    fuzz("deflated.npz", &npz_deflated, &[], volume_reads);
    fuzz("f32.npy", &npy_f32, &[], volume_reads);
    fuzz("v.npz", &npz, &[], volume_reads);
}

/// Raw files with a mutated body and any dimensions, header size and sample type.
#[test]
fn raw_volumes_with_any_spec() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.raw");
    let mut runner = runner();
    let dim = prop_oneof![Just(0usize), 1usize..20, Just(usize::MAX), Just(1 << 40)];
    let spec = (
        [dim.clone(), dim.clone(), dim],
        prop::sample::select(vec!["u8", "u16", "f32", "i32", ""]),
        any::<bool>(),
        prop_oneof![0u64..64, Just(u64::MAX), Just(1 << 62)],
        0usize..3000,
    );
    runner
        .run(&spec, |(dims, dtype, big, header_bytes, len)| {
            std::fs::write(&path, vec![7u8; len]).unwrap();
            let spec = RawSpec {
                dims,
                dtype: dtype.to_string(),
                endian: if big { Endian::Big } else { Endian::Little },
                header_bytes,
            };
            reset_largest();
            let _ = read_volume(&path, &ReadOptions { raw: Some(spec) });
            prop_assert!(largest() <= allocation_bound(len));
            Ok(())
        })
        .unwrap();
}

/// Two regions in a cube of six tets, every face tagged as the exports tag them.
fn small_mesh() -> &'static TetMesh {
    static MESH: OnceLock<TetMesh> = OnceLock::new();
    MESH.get_or_init(|| {
        let points: Vec<[f64; 3]> = (0..8)
            .map(|i| [(i & 1) as f64, ((i >> 1) & 1) as f64, (i >> 2) as f64])
            .map(|[x, y, z]| [x * 4.0, y * 4.0, z * 4.0])
            .collect();
        let mut tets: Vec<[u32; 4]> = vec![
            [0, 1, 3, 7],
            [0, 3, 2, 7],
            [0, 2, 6, 7],
            [0, 6, 4, 7],
            [0, 4, 5, 7],
            [0, 5, 1, 7],
        ];
        let tet_region = vec![1, 1, 1, 2, 2, 2];
        let mut mesh = TetMesh {
            points,
            ..TetMesh::default()
        };
        for t in &mut tets {
            mesh.tets = vec![*t];
            if mesh.tet_volume(0) < 0.0 {
                t.swap(2, 3);
            }
        }
        let mut owners: std::collections::BTreeMap<[u32; 3], Vec<u32>> = Default::default();
        for (t, tet) in tets.iter().enumerate() {
            for skip in 0..4 {
                let mut f: Vec<u32> = (0..4).filter(|&k| k != skip).map(|k| tet[k]).collect();
                f.sort_unstable();
                owners
                    .entry([f[0], f[1], f[2]])
                    .or_default()
                    .push(tet_region[t]);
            }
        }
        let mut faces = Vec::new();
        let mut tags = Vec::new();
        for (face, regions) in owners {
            let z = face.map(|v| mesh.points[v as usize][2]);
            let tag = match regions.as_slice() {
                [a, b] if a != b => FaceTag::Interface(2),
                [_, _] => continue,
                [r] => {
                    let part = if z.iter().all(|&z| z == 4.0) {
                        SampleFace::Top
                    } else if z.iter().all(|&z| z == 0.0) {
                        SampleFace::Bottom
                    } else {
                        SampleFace::Lateral
                    };
                    part.tag_of(*r)
                }
                _ => unreachable!(),
            };
            faces.push(face);
            tags.push(tag);
        }
        let table = TagTable::new(&tet_region, &tags);
        mesh.face_tag = tags.iter().map(|t| table.face_id(*t).unwrap()).collect();
        mesh.faces = faces;
        mesh.tets = tets;
        mesh.tet_region = tet_region;
        mesh.tags = table;
        mesh
    })
}

fn written(format: MeshFormat, name: &str) -> Vec<(String, Vec<u8>)> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    write_format(small_mesh(), format, &path).unwrap();
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
        .iter()
        .map(|p| {
            let file = p.file_name().unwrap().to_string_lossy().into_owned();
            (file, std::fs::read(p).unwrap())
        })
        .collect()
}

#[test]
fn the_meshes_compare_reads() {
    for (format, name) in [
        (MeshFormat::Msh22, "m.msh"),
        (MeshFormat::Msh41, "m.msh"),
        (MeshFormat::Msh41Binary, "m.msh"),
        (MeshFormat::Vtu, "m.vtu"),
        (MeshFormat::Abaqus, "m.inp"),
        (MeshFormat::Medit, "m.mesh"),
        (MeshFormat::Xdmf, "m.xdmf"),
    ] {
        let files = written(format, name);
        let (main, rest): (Vec<_>, Vec<_>) = files.into_iter().partition(|(f, _)| f == name);
        // The HDF5 file is read by libhdf5, which is not hardened against corrupted
        // files; only the XDMF's XML is mutated.
        fuzz(name, &main[0].1, &rest, |p| read_mesh(p).is_ok());
    }
}

#[test]
fn job_files() {
    let seed = JobConfig::default().to_toml();
    fuzz("job.toml", seed.as_bytes(), &[], |p| {
        JobConfig::from_file(p).is_ok()
    });
}

/// Mutants that once got past a reader, kept as they were found: each is refused
/// with an input error naming the file, without a large allocation.
#[test]
fn mutants_found_by_the_fuzzer_are_refused() {
    use ndarray_npy::WriteNpyExt;
    let dir = tempfile::tempdir().unwrap();
    let v = volume();
    let mut npy = Vec::new();
    v.write_npy(&mut npy).unwrap();
    // Format version 1 -> 3: the 16-bit header length and the first bytes of the
    // header read as a 32-bit length of 662 MB.
    let mut version3 = npy.clone();
    version3[6] = 3;
    // A Gmsh 2.2 element line with a negative tag count.
    let mut msh = written(MeshFormat::Msh22, "m.msh").remove(0).1;
    let text = String::from_utf8(msh.clone()).unwrap();
    let at = text.find("$Elements\n").unwrap() + "$Elements\n".len();
    let line = text[at..].lines().nth(1).unwrap().to_string();
    let mut fields: Vec<&str> = line.split(' ').collect();
    fields[2] = "-3";
    msh = text.replacen(&line, &fields.join(" "), 1).into_bytes();
    // A classic TIFF whose first directory claims four million values for a tag.
    let mut tiff = bytes_of(|p| {
        use tiff::encoder::{colortype::Gray16, TiffEncoder};
        let mut enc = TiffEncoder::new(std::fs::File::create(p).unwrap()).unwrap();
        enc.write_image::<Gray16>(3, 2, &[1, 2, 3, 4, 5, 6])
            .unwrap();
    });
    let ifd = u32::from_le_bytes(tiff[4..8].try_into().unwrap()) as usize;
    tiff[ifd + 2 + 4..ifd + 2 + 8].copy_from_slice(&0x0040_0001u32.to_le_bytes());
    for (name, bytes) in [
        ("v3.npy", version3),
        ("negative_tags.msh", msh),
        ("long_tag.tif", tiff),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, &bytes).unwrap();
        reset_largest();
        let error = if name.ends_with(".msh") {
            read_mesh(&path).map(|_| ()).unwrap_err()
        } else {
            read_volume(&path, &ReadOptions::default())
                .map(|_| ())
                .unwrap_err()
        };
        assert_eq!(error.code(), 3, "{name}: {error}");
        assert!(error.to_string().contains(name), "{error}");
        assert!(
            largest() <= allocation_bound(bytes.len()),
            "{name}: {} bytes",
            largest()
        );
    }
    // Raw dimensions whose byte count overflows.
    let raw = dir.path().join("v.raw");
    std::fs::write(&raw, [0u8; 16]).unwrap();
    let spec = RawSpec {
        dims: [1 << 31, 1 << 31, 2],
        dtype: "u16".into(),
        endian: Endian::Little,
        header_bytes: 0,
    };
    let error = read_volume(&raw, &ReadOptions { raw: Some(spec) }).unwrap_err();
    assert!(
        error.to_string().contains("larger than any file"),
        "{error}"
    );
}
