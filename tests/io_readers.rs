//! Volume readers on files made here: every supported layout reads back exactly, and
//! every broken one gives an error that names the file and the problem.

use std::io::Write;
use std::path::Path;

use ndarray::Array3;
use tiff::encoder::{colortype, Rational, TiffEncoder};
use tiff::tags::{ResolutionUnit, Tag};
use tomomesh::io::{read_volume, write_tiff_stack, Endian, RawSpec, ReadOptions};
use tomomesh::model::AnyVolume;

fn ramp<T>(shape: (usize, usize, usize), f: impl Fn(usize) -> T) -> Array3<T> {
    Array3::from_shape_fn(shape, |(z, y, x)| f((z * shape.1 + y) * shape.2 + x))
}

fn read(path: &Path) -> tomomesh::io::Scan {
    read_volume(path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn read_err(path: &Path, options: &ReadOptions) -> String {
    let e = read_volume(path, options).expect_err("must fail");
    assert!(matches!(e, tomomesh::Error::Input { .. }), "{e}");
    e.to_string()
}

#[test]
fn multipage_tiff_roundtrip_u8_u16_f32_with_voxel_size() {
    let dir = tempfile::tempdir().unwrap();
    let shape = (5, 7, 9);
    let a8 = ramp(shape, |i| (i % 251) as u8);
    let a16 = ramp(shape, |i| (i * 97 % 65521) as u16);
    let af = ramp(shape, |i| i as f32 * 0.25 - 3.0);
    write_tiff_stack(&dir.path().join("a8.tif"), &a8, [0.02, 0.02, 0.05]).unwrap();
    write_tiff_stack(&dir.path().join("a16.tif"), &a16, [0.1; 3]).unwrap();
    write_tiff_stack(&dir.path().join("af.tiff"), &af, [0.3; 3]).unwrap();
    let s8 = read(&dir.path().join("a8.tif"));
    assert!(matches!(&s8.data, AnyVolume::U8(a) if *a == a8));
    let v = s8.voxel_size.unwrap();
    assert!(
        (v[0] - 0.02).abs() < 1e-7 && (v[2] - 0.05).abs() < 1e-12,
        "{v:?}"
    );
    assert!(matches!(&read(&dir.path().join("a16.tif")).data, AnyVolume::U16(a) if *a == a16));
    assert!(matches!(&read(&dir.path().join("af.tiff")).data, AnyVolume::F32(a) if *a == af));
}

/// An ImageJ-style stack in microns, with LZW compression, written with the tiff crate.
#[test]
fn imagej_micron_stack_gives_voxel_size_in_mm() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ij.tif");
    let mut file = std::fs::File::create(&path).unwrap();
    let mut enc = TiffEncoder::new(&mut file)
        .unwrap()
        .with_compression(tiff::encoder::Compression::Lzw);
    for z in 0..3u16 {
        let mut img = enc.new_image::<colortype::Gray16>(4, 2).unwrap();
        img.resolution(ResolutionUnit::None, Rational { n: 1, d: 40 }); // 40 um per pixel
        if z == 0 {
            img.encoder()
                .write_tag(
                    Tag::ImageDescription,
                    "ImageJ=1.54f\nimages=3\nslices=3\nunit=micron\nspacing=50.0\n",
                )
                .unwrap();
        }
        img.write_data(&[z; 8]).unwrap();
    }
    drop(file);
    let s = read(&path);
    assert_eq!(s.data.shape(), [3, 2, 4]);
    let v = s.voxel_size.unwrap();
    assert!(
        (v[0] - 0.04).abs() < 1e-12 && (v[1] - 0.04).abs() < 1e-12 && (v[2] - 0.05).abs() < 1e-12,
        "{v:?}"
    );
    let AnyVolume::U16(a) = s.data else { panic!() };
    assert_eq!(a[[2, 1, 3]], 2);
}

/// ImageJ writes stacks over 4 GB with a single page header (first in the file),
/// followed by all pages back to back.
#[test]
fn imagej_single_header_stack_reads_every_page() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big_style.tif");
    let (w, h, n) = (3u32, 2u32, 4u32);
    let page = w * h * 2;
    let description = format!("ImageJ=1.54f\nimages={n}\nslices={n}\nunit=mm\nspacing=0.5\n\0");
    let entry_count = 13u32;
    let ifd_offset = 8u32;
    let desc_offset = ifd_offset + 2 + 12 * entry_count + 4;
    let res_offset = desc_offset + description.len() as u32;
    let data_offset = res_offset + 8;
    let entries: Vec<(u16, u16, u32, u32)> = vec![
        (256, 4, 1, w),
        (257, 4, 1, h),
        (258, 3, 1, 16),
        (259, 3, 1, 1),
        (262, 3, 1, 1),
        (270, 2, description.len() as u32, desc_offset),
        (273, 4, 1, data_offset),
        (277, 3, 1, 1),
        (278, 4, 1, h),
        (279, 4, 1, page),
        (282, 5, 1, res_offset),
        (283, 5, 1, res_offset),
        (296, 3, 1, 1),
    ];
    let mut bytes = Vec::new();
    bytes.extend_from_slice(b"II*\0");
    bytes.extend_from_slice(&ifd_offset.to_le_bytes());
    bytes.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for (tag, ty, count, value) in entries {
        bytes.extend_from_slice(&tag.to_le_bytes());
        bytes.extend_from_slice(&ty.to_le_bytes());
        bytes.extend_from_slice(&count.to_le_bytes());
        bytes.extend_from_slice(&value.to_le_bytes());
    }
    bytes.extend_from_slice(&0u32.to_le_bytes());
    bytes.extend_from_slice(description.as_bytes());
    bytes.extend_from_slice(&4u32.to_le_bytes()); // 4 pixels per mm
    bytes.extend_from_slice(&1u32.to_le_bytes());
    assert_eq!(bytes.len() as u32, data_offset);
    for i in 0..(w * h * n) as u16 {
        bytes.extend_from_slice(&i.to_le_bytes());
    }
    std::fs::write(&path, &bytes).unwrap();
    let s = read(&path);
    assert_eq!(s.data.shape(), [4, 2, 3]);
    let AnyVolume::U16(a) = &s.data else { panic!() };
    assert_eq!(a[[3, 1, 2]], 23);
    assert_eq!(s.voxel_size.unwrap(), [0.25, 0.25, 0.5]);

    // The same file with its last page cut short.
    let cut = dir.path().join("cut.tif");
    std::fs::write(&cut, &bytes[..bytes.len() - 5]).unwrap();
    let msg = read_err(&cut, &ReadOptions::default());
    assert!(
        msg.contains("cut.tif") && msg.contains("truncated"),
        "{msg}"
    );
}

#[test]
fn slice_folder_in_natural_order() {
    let dir = tempfile::tempdir().unwrap();
    for i in [1usize, 2, 10, 3] {
        let slice = Array3::from_elem((1, 3, 4), i as u16);
        write_tiff_stack(&dir.path().join(format!("slice_{i}.tif")), &slice, [0.1; 3]).unwrap();
    }
    std::fs::write(dir.path().join("notes.txt"), "ignored").unwrap();
    let s = read(dir.path());
    let AnyVolume::U16(a) = s.data else { panic!() };
    let order: Vec<u16> = (0..4).map(|z| a[[z, 0, 0]]).collect();
    assert_eq!(order, vec![1, 2, 3, 10]);
    assert!(s.voxel_size.is_some());
}

#[test]
fn slices_of_different_sizes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    write_tiff_stack(
        &dir.path().join("s1.tif"),
        &Array3::<u8>::zeros((1, 3, 4)),
        [0.1; 3],
    )
    .unwrap();
    write_tiff_stack(
        &dir.path().join("s2.tif"),
        &Array3::<u8>::zeros((1, 3, 5)),
        [0.1; 3],
    )
    .unwrap();
    let msg = read_err(dir.path(), &ReadOptions::default());
    assert!(
        msg.contains("s2.tif") && msg.contains("5x3") && msg.contains("same size"),
        "{msg}"
    );
}

#[test]
fn truncated_tiff_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.tif");
    write_tiff_stack(&path, &ramp((6, 16, 16), |i| i as u16), [0.1; 3]).unwrap();
    let len = std::fs::metadata(&path).unwrap().len();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..(len / 2) as usize]).unwrap();
    let msg = read_err(&path, &ReadOptions::default());
    assert!(msg.contains("t.tif") && msg.contains("fix:"), "{msg}");
}

#[test]
fn unsupported_sample_type_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("i16.tif");
    let mut enc = TiffEncoder::new(std::fs::File::create(&path).unwrap()).unwrap();
    enc.write_image::<colortype::GrayI16>(4, 3, &[0i16; 12])
        .unwrap();
    let msg = read_err(&path, &ReadOptions::default());
    assert!(
        msg.contains("i16.tif") && msg.contains("unsupported"),
        "{msg}"
    );
}

/// Label volumes with more particles than u16 holds are written as u32 and read
/// back exactly.
#[test]
fn u32_label_stacks_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("u32.tif");
    let labels = ramp((2, 3, 4), |i| 70_000 + i as u32);
    write_tiff_stack(&path, &labels, [0.1; 3]).unwrap();
    assert!(matches!(read(&path).data, AnyVolume::U32(ref b) if *b == labels));
}

#[test]
fn npy_and_npz_read_back() {
    use ndarray_npy::{NpzWriter, WriteNpyExt};
    let dir = tempfile::tempdir().unwrap();
    let a = ramp((3, 4, 5), |i| i as u16);
    let f = ramp((3, 4, 5), |i| i as f32 / 7.0);
    a.write_npy(std::fs::File::create(dir.path().join("a.npy")).unwrap())
        .unwrap();
    let mut npz = NpzWriter::new(std::fs::File::create(dir.path().join("v.npz")).unwrap());
    npz.add_array("volume", &f).unwrap();
    npz.add_array("mask", &a).unwrap();
    npz.finish().unwrap();
    assert!(matches!(read(&dir.path().join("a.npy")).data, AnyVolume::U16(ref b) if *b == a));
    let s = read(&dir.path().join("v.npz"));
    assert!(matches!(s.data, AnyVolume::F32(ref b) if *b == f));
    // No voxel size in NumPy files: it must be given.
    let e = s.grid(None).unwrap_err().to_string();
    assert!(
        e.contains("voxel size is unknown") && e.contains("`voxel_size`"),
        "{e}"
    );
    assert_eq!(s.grid(Some(0.2)).unwrap().spacing, [0.2; 3]);
    // A 2D array is refused with the reason.
    ndarray::Array2::<u8>::zeros((3, 3))
        .write_npy(std::fs::File::create(dir.path().join("flat.npy")).unwrap())
        .unwrap();
    let msg = read_err(&dir.path().join("flat.npy"), &ReadOptions::default());
    assert!(msg.contains("dimensions"), "{msg}");
}

#[test]
fn raw_files_need_and_check_their_dimensions() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.raw");
    let values: Vec<u16> = (0..24).collect();
    let mut f = std::fs::File::create(&path).unwrap();
    for v in &values {
        f.write_all(&v.to_be_bytes()).unwrap();
    }
    drop(f);
    let spec = |dims| ReadOptions {
        raw: Some(RawSpec {
            dims,
            dtype: "u16".into(),
            endian: Endian::Big,
            header_bytes: 0,
        }),
    };
    let s = read_volume(&path, &spec([2, 3, 4])).unwrap();
    let AnyVolume::U16(a) = s.data else { panic!() };
    assert_eq!(a[[1, 2, 3]], 23);
    let msg = read_err(&path, &spec([2, 3, 5]));
    assert!(
        msg.contains("v.raw") && msg.contains("48 bytes") && msg.contains("60 bytes"),
        "{msg}"
    );
    let msg = read_err(&path, &ReadOptions::default());
    assert!(msg.contains("`dims`"), "{msg}");
    let bad = ReadOptions {
        raw: Some(RawSpec {
            dims: [2, 3, 4],
            dtype: "i64".into(),
            endian: Endian::Little,
            header_bytes: 0,
        }),
    };
    assert!(read_err(&path, &bad).contains("unsupported raw sample type"));
}

#[test]
fn a_failed_write_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.bin");
    let err = tomomesh::shared::write_atomic(&path, |w| {
        w.write_all(b"partial")?;
        Err(std::io::Error::other("disk full"))
    })
    .unwrap_err();
    assert!(matches!(err, tomomesh::Error::Output { .. }), "{err}");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "no partial or temporary file"
    );
}
