//! TIFF stacks: multi-page files (ImageJ ones, over 4 GB too) and folders of slices,
//! read with their voxel size; multi-page output with ImageJ metadata.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use ndarray::{Array3, Axis};
use tiff::decoder::{ifd::Value, Decoder, DecodingResult, Limits};
use tiff::encoder::{colortype, Rational, TiffEncoder};
use tiff::tags::{ResolutionUnit, Tag};

use super::{check_allocation, Scan};
use crate::error::{Error, Result};
use crate::model::AnyVolume;

const FIX_TYPE: &str = "convert the stack to 8-bit, 16-bit unsigned or 32-bit float greyscale (e.g. in Fiji: Image > Type)";

/// One decoded page.
enum Page {
    U8(Vec<u8>),
    U16(Vec<u16>),
    U32(Vec<u32>),
    F32(Vec<f32>),
}

fn tiff_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::input(
        path,
        format!("cannot decode TIFF: {e}"),
        "check that the file is a complete, uncorrupted TIFF",
    )
}

fn open_decoder(path: &Path) -> Result<Decoder<BufReader<File>>> {
    let file = File::open(path).map_err(|e| {
        Error::input(
            path,
            format!("cannot open: {e}"),
            "check the path and its permissions",
        )
    })?;
    let file_len = file.metadata().map(|m| m.len()).unwrap_or(0);
    // Large reads: the strips of a page are contiguous in most stacks.
    Decoder::new(BufReader::with_capacity(READ_BUFFER_BYTES, file))
        .map(|d| d.with_limits(limits(file_len)))
        .map_err(|e| tiff_error(path, e))
}

const READ_BUFFER_BYTES: usize = 1 << 20;

/// How much the decoder may allocate for a file of `file_len` bytes: no tag value
/// or stored strip can be longer than the file, and no page can expand beyond what
/// compression allows (LZW at most about 2 700 times; deflate about 1 000).
fn limits(file_len: u64) -> Limits {
    let file = usize::try_from(file_len).unwrap_or(usize::MAX);
    let mut limits = Limits::default();
    limits.ifd_value_size = file.max(1024);
    limits.intermediate_buffer_size = file.max(1024);
    limits.decoding_buffer_size = file.saturating_mul(4096);
    limits
}

/// ImageJ metadata from the first page: `(images, spacing z, unit)`.
struct ImageJInfo {
    images: Option<usize>,
    spacing: Option<f64>,
    unit: Option<String>,
}

fn imagej_info(description: Option<&str>) -> ImageJInfo {
    let mut info = ImageJInfo {
        images: None,
        spacing: None,
        unit: None,
    };
    let Some(text) = description.filter(|d| d.starts_with("ImageJ=")) else {
        return info;
    };
    for line in text.lines() {
        if let Some((k, v)) = line.split_once('=') {
            match k.trim() {
                "images" => info.images = v.trim().parse().ok(),
                "spacing" => info.spacing = v.trim().parse().ok(),
                "unit" => info.unit = Some(v.trim().to_string()),
                _ => {}
            }
        }
    }
    info
}

/// Millimetres per unit, for the units ImageJ writes.
fn mm_per_unit(unit: &str) -> Option<f64> {
    match unit.trim().trim_matches('\\') {
        "mm" | "millimeter" | "millimetre" => Some(1.0),
        "um" | "µm" | "u" | "micron" | "microns" | "micrometer" | "micrometre" | "\\u00B5m" => {
            Some(1e-3)
        }
        "nm" => Some(1e-6),
        "cm" => Some(10.0),
        "m" | "meter" | "metre" => Some(1000.0),
        "inch" | "in" => Some(25.4),
        _ => None,
    }
}

fn rational(v: Option<Value>) -> Option<f64> {
    match v? {
        Value::Rational(n, d) if d != 0 && n != 0 => Some(f64::from(n) / f64::from(d)),
        _ => None,
    }
}

fn ascii(v: Option<Value>) -> Option<String> {
    match v? {
        Value::Ascii(s) => Some(s),
        _ => None,
    }
}

/// Voxel size `(x, y, z)` in mm from the resolution tags and ImageJ's description.
fn voxel_size(decoder: &mut Decoder<BufReader<File>>, info: &ImageJInfo) -> Option<[f64; 3]> {
    let xres = rational(decoder.find_tag(Tag::XResolution).ok()?)?;
    let yres = rational(decoder.find_tag(Tag::YResolution).ok().flatten()).unwrap_or(xres);
    let unit_scale = match &info.unit {
        Some(u) => mm_per_unit(u)?,
        None => match decoder
            .find_tag_unsigned::<u16>(Tag::ResolutionUnit)
            .ok()
            .flatten()
        {
            Some(3) => 10.0,  // pixels per centimetre
            Some(2) => 25.4,  // pixels per inch
            _ => return None, // no absolute unit: the default 72 dpi means nothing
        },
    };
    let sx = unit_scale / xres;
    let sy = unit_scale / yres;
    let sz = info.spacing.map(|s| s * unit_scale).unwrap_or(sx);
    Some([sx, sy, sz])
}

/// Decodes the decoder's current page into `buffer` (reused from page to page, so
/// that a stack costs one page's allocation beyond itself).
fn read_page(
    decoder: &mut Decoder<BufReader<File>>,
    path: &Path,
    index: usize,
    buffer: &mut DecodingResult,
) -> Result<()> {
    let color = decoder.colortype().map_err(|e| tiff_error(path, e))?;
    let format = decoder
        .find_tag_unsigned::<u16>(Tag::SampleFormat)
        .ok()
        .flatten()
        .unwrap_or(1);
    match (color, format) {
        (tiff::ColorType::Gray(8), 1)
        | (tiff::ColorType::Gray(16), 1)
        | (tiff::ColorType::Gray(32), 1 | 3) => {}
        (c, f) => {
            let kind = match f {
                2 => "signed integer",
                3 => "float",
                _ => "unsigned",
            };
            return Err(Error::input(
                path,
                format!("page {index} has unsupported pixels: {c:?}, {kind}"),
                FIX_TYPE,
            ));
        }
    }
    decoder
        .read_image_to_buffer(buffer)
        .map_err(|e| tiff_error(path, format!("page {index}: {e}")))?;
    Ok(())
}

/// The pages read so far, one after the other in one buffer of their type.
#[derive(Default)]
struct Stack {
    samples: Option<Page>,
    pages: usize,
}

impl Stack {
    /// Appends a decoded page; `expected_pages` sizes the buffer at the first one.
    fn push(&mut self, path: &Path, page: &DecodingResult, expected_pages: usize) -> Result<()> {
        let mixed = || Error::input(path, "pages have different sample types", FIX_TYPE);
        macro_rules! append {
            ($variant:ident, $page:expr) => {{
                let samples = self.samples.get_or_insert_with(|| {
                    Page::$variant(Vec::with_capacity(expected_pages.max(1) * $page.len()))
                });
                match samples {
                    Page::$variant(all) => all.extend_from_slice($page),
                    _ => return Err(mixed()),
                }
            }};
        }
        match page {
            DecodingResult::U8(v) => append!(U8, v),
            DecodingResult::U16(v) => append!(U16, v),
            DecodingResult::U32(v) => append!(U32, v),
            DecodingResult::F32(v) => append!(F32, v),
            _ => {
                return Err(Error::input(
                    path,
                    format!("page {} decoded to an unsupported sample type", self.pages),
                    FIX_TYPE,
                ))
            }
        }
        self.pages += 1;
        Ok(())
    }

    fn into_volume(self, path: &Path, ny: usize, nx: usize) -> Result<AnyVolume> {
        let shape = (self.pages, ny, nx);
        let wrong = || Error::input(path, "the pages do not hold whole images", FIX_TYPE);
        Ok(match self.samples {
            Some(Page::U8(v)) => {
                AnyVolume::U8(Array3::from_shape_vec(shape, v).map_err(|_| wrong())?)
            }
            Some(Page::U16(v)) => {
                AnyVolume::U16(Array3::from_shape_vec(shape, v).map_err(|_| wrong())?)
            }
            Some(Page::U32(v)) => {
                AnyVolume::U32(Array3::from_shape_vec(shape, v).map_err(|_| wrong())?)
            }
            Some(Page::F32(v)) => {
                AnyVolume::F32(Array3::from_shape_vec(shape, v).map_err(|_| wrong())?)
            }
            None => {
                return Err(Error::input(
                    path,
                    "the file holds no image",
                    "give a TIFF with at least one page",
                ))
            }
        })
    }
}

pub(super) fn read_tiff_stack(path: &Path) -> Result<Scan> {
    let mut decoder = open_decoder(path)?;
    let (w, h) = decoder.dimensions().map_err(|e| tiff_error(path, e))?;
    let (nx, ny) = (w as usize, h as usize);
    let description = ascii(decoder.find_tag(Tag::ImageDescription).ok().flatten());
    let info = imagej_info(description.as_deref());
    let voxel = voxel_size(&mut decoder, &info);
    let file_len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    if let Some(images) = info.images {
        let bytes = (images as u64).saturating_mul((nx * ny) as u64 * 4);
        check_allocation(path, bytes, "the stack")?;
    }
    let mut expected_pages = 1;
    let mut stack = Stack::default();
    let mut buffer = DecodingResult::U8(Vec::new());
    loop {
        let index = stack.pages;
        let (pw, ph) = decoder.dimensions().map_err(|e| tiff_error(path, e))?;
        if (pw, ph) != (w, h) {
            return Err(Error::input(
                path,
                format!("page {index} is {pw}x{ph} but page 0 is {w}x{h}"),
                "all pages of a stack must have the same size",
            ));
        }
        read_page(&mut decoder, path, index, &mut buffer)?;
        if index == 0 {
            // Uncompressed pages fill the file: its length says how many to make
            // room for (ImageJ's header says it exactly).
            let page_bytes = buffer.as_buffer(0).as_bytes().len().max(1) as u64;
            expected_pages = info
                .images
                .unwrap_or(usize::MAX)
                .min((file_len / page_bytes) as usize + 1);
        }
        stack.push(path, &buffer, expected_pages)?;
        if !decoder.more_images() {
            break;
        }
        decoder
            .next_image()
            .map_err(|e| tiff_error(path, format!("after page {index}: {e}")))?;
    }
    // ImageJ writes stacks over 4 GB with one page header: the other pages follow the
    // first contiguously, uncompressed.
    if let Some(images) = info.images.filter(|&n| n > 1 && stack.pages == 1) {
        stack = read_imagej_contiguous(path, images, nx, ny, stack, file_len)?;
    }
    Ok(Scan {
        data: stack.into_volume(path, ny, nx)?,
        voxel_size: voxel,
        path: path.to_path_buf(),
        format: "multi-page TIFF",
    })
}

fn read_imagej_contiguous(
    path: &Path,
    images: usize,
    nx: usize,
    ny: usize,
    first: Stack,
    file_len: u64,
) -> Result<Stack> {
    let first = first
        .samples
        .ok_or_else(|| tiff_error(path, "no first page"))?;
    let mut decoder = open_decoder(path)?;
    let compression = decoder
        .find_tag_unsigned::<u16>(Tag::Compression)
        .ok()
        .flatten()
        .unwrap_or(1);
    if compression != 1 {
        return Err(Error::input(
            path,
            "ImageJ stack with one page header is compressed",
            "save the stack uncompressed from ImageJ",
        ));
    }
    let offsets = decoder
        .get_tag_u64_vec(Tag::StripOffsets)
        .map_err(|e| tiff_error(path, e))?;
    let start = *offsets
        .first()
        .ok_or_else(|| tiff_error(path, "no strip offsets"))?;
    let bytes_per = match &first {
        Page::U8(_) => 1,
        Page::U16(_) => 2,
        Page::U32(_) | Page::F32(_) => 4,
    };
    let page_bytes = (nx as u64)
        .saturating_mul(ny as u64)
        .saturating_mul(bytes_per);
    let needed = start.saturating_add(page_bytes.saturating_mul(images as u64));
    if needed > file_len {
        return Err(Error::input(
            path,
            format!("ImageJ header declares {images} images ({needed} bytes) but the file has {file_len} bytes: it is truncated"),
            "copy the file again, or fix images= in its description",
        ));
    }
    let big_endian = matches!(decoder.byte_order(), tiff::tags::ByteOrder::BigEndian);
    let mut file = File::open(path)
        .map_err(|e| Error::input(path, format!("cannot open: {e}"), "check permissions"))?;
    file.seek(SeekFrom::Start(start))
        .map_err(|e| tiff_error(path, e))?;
    let mut reader = BufReader::new(file);
    let mut buf = vec![0u8; page_bytes as usize];
    let mut stack = Stack::default();
    for _ in 0..images {
        reader
            .read_exact(&mut buf)
            .map_err(|e| tiff_error(path, e))?;
        let page = match bytes_per {
            1 => DecodingResult::U8(buf.clone()),
            2 => DecodingResult::U16(super::decode_u16(&buf, big_endian)),
            _ if matches!(first, Page::U32(_)) => {
                DecodingResult::U32(super::decode_u32(&buf, big_endian))
            }
            _ => DecodingResult::F32(super::decode_f32(&buf, big_endian)),
        };
        stack.push(path, &page, images)?;
    }
    Ok(stack)
}

/// Splits a file name into text and number runs, for natural ordering.
fn natural_key(name: &str) -> Vec<(String, u64)> {
    let mut key = Vec::new();
    let mut text = String::new();
    let mut chars = name.chars().peekable();
    while let Some(&c) = chars.peek() {
        if c.is_ascii_digit() {
            let mut digits = String::new();
            while let Some(&d) = chars.peek().filter(|d| d.is_ascii_digit()) {
                digits.push(d);
                chars.next();
            }
            key.push((
                std::mem::take(&mut text),
                digits.parse().unwrap_or(u64::MAX),
            ));
        } else {
            text.push(c.to_ascii_lowercase());
            chars.next();
        }
    }
    key.push((text, 0));
    key
}

pub(super) fn read_slice_folder(dir: &Path) -> Result<Scan> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        Error::input(
            dir,
            format!("cannot list the folder: {e}"),
            "check its permissions",
        )
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .filter(|p| {
            matches!(
                p.extension()
                    .and_then(|e| e.to_str())
                    .map(str::to_ascii_lowercase)
                    .as_deref(),
                Some("tif" | "tiff")
            )
        })
        .collect();
    if files.is_empty() {
        return Err(Error::input(
            dir,
            "the folder holds no .tif or .tiff slices",
            "point to the folder of numbered TIFF slices",
        ));
    }
    files.sort_by_cached_key(|p| natural_key(&p.file_name().unwrap_or_default().to_string_lossy()));
    let mut stack = Stack::default();
    let mut buffer = DecodingResult::U8(Vec::new());
    let mut first_dims = None;
    let mut voxel = None;
    for (i, file) in files.iter().enumerate() {
        let mut decoder = open_decoder(file)?;
        let dims = decoder.dimensions().map_err(|e| tiff_error(file, e))?;
        match first_dims {
            None => {
                first_dims = Some(dims);
                check_allocation(
                    dir,
                    files.len() as u64 * u64::from(dims.0) * u64::from(dims.1) * 4,
                    "the stack",
                )?;
                let description = ascii(decoder.find_tag(Tag::ImageDescription).ok().flatten());
                voxel = voxel_size(&mut decoder, &imagej_info(description.as_deref()));
            }
            Some(d) if d != dims => {
                return Err(Error::input(
                    file,
                    format!(
                        "slice {i} is {}x{} but the first slice ({}) is {}x{}",
                        dims.0,
                        dims.1,
                        files[0].display(),
                        d.0,
                        d.1
                    ),
                    "all slices of a folder must have the same size; remove stray files",
                ))
            }
            _ => {}
        }
        read_page(&mut decoder, file, 0, &mut buffer)?;
        stack.push(file, &buffer, files.len())?;
    }
    let (w, h) = first_dims.expect("at least one slice");
    let data = stack.into_volume(dir, h as usize, w as usize)?;
    Ok(Scan {
        data,
        voxel_size: voxel,
        path: dir.to_path_buf(),
        format: "folder of TIFF slices",
    })
}

/// Sample types tomomesh writes to TIFF.
pub trait TiffSample: Copy + Send + Sync + 'static {
    #[doc(hidden)]
    fn write_page<W: std::io::Write + Seek>(
        enc: &mut TiffEncoder<W, tiff::encoder::TiffKindBig>,
        w: u32,
        h: u32,
        data: &[Self],
        description: &str,
        res: Rational,
    ) -> tiff::TiffResult<()>;
}

macro_rules! tiff_sample {
    ($t:ty, $color:ty) => {
        impl TiffSample for $t {
            fn write_page<W: std::io::Write + Seek>(
                enc: &mut TiffEncoder<W, tiff::encoder::TiffKindBig>,
                w: u32,
                h: u32,
                data: &[Self],
                description: &str,
                res: Rational,
            ) -> tiff::TiffResult<()> {
                let mut image = enc.new_image::<$color>(w, h)?;
                image.resolution(ResolutionUnit::None, res);
                if !description.is_empty() {
                    image
                        .encoder()
                        .write_tag(Tag::ImageDescription, description)?;
                }
                image.write_data(data)
            }
        }
    };
}
tiff_sample!(u8, colortype::Gray8);
tiff_sample!(u16, colortype::Gray16);
tiff_sample!(u32, colortype::Gray32);
tiff_sample!(f32, colortype::Gray32Float);

/// Writes a multi-page (BigTIFF) stack with ImageJ metadata: voxel size in mm.
pub fn write_tiff_stack<T: TiffSample>(
    path: &Path,
    data: &Array3<T>,
    spacing: [f64; 3],
) -> Result<()> {
    let (nz, ny, nx) = data.dim();
    let description = format!(
        "ImageJ=1.53t\nimages={nz}\nslices={nz}\nunit=mm\nspacing={}\nloop=false\n",
        spacing[2]
    );
    // Pixels per mm as a rational with 1e-6 relative precision.
    let den = 1_000_000u32;
    let res = Rational {
        n: ((1.0 / spacing[0]) * f64::from(den)).round().max(1.0) as u32,
        d: den,
    };
    crate::shared::write_atomic(path, |out| {
        let to_io = |e: tiff::TiffError| std::io::Error::other(e.to_string());
        let mut enc = TiffEncoder::new_big(out).map_err(to_io)?;
        for (z, slice) in data.axis_iter(Axis(0)).enumerate() {
            let page: Vec<T> = slice.iter().copied().collect();
            T::write_page(
                &mut enc,
                nx as u32,
                ny as u32,
                &page,
                if z == 0 { &description } else { "" },
                Rational { n: res.n, d: res.d },
            )
            .map_err(to_io)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::natural_key;

    #[test]
    fn natural_order_puts_numbers_in_value_order() {
        let mut names = vec!["s10.tif", "s2.tif", "s1.tif", "S3.tif"];
        names.sort_by_key(|n| natural_key(n));
        assert_eq!(names, vec!["s1.tif", "s2.tif", "S3.tif", "s10.tif"]);
    }
}
