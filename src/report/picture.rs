//! RGB pictures for the HTML report: a pixel buffer, one colour per region, and
//! PNG encoding to the base64 text a data URI carries.

use base64::Engine;

use crate::error::{Error, Result};
use crate::model::{TagTable, MATRIX_LABEL, OUTSIDE_LABEL};

/// An 8-bit RGB picture, rows from the top.
#[derive(Debug, Clone)]
pub struct Picture {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

pub type Rgb = [u8; 3];

impl Picture {
    pub fn new(width: usize, height: usize, fill: Rgb) -> Picture {
        Picture {
            width,
            height,
            rgb: fill.repeat(width * height),
        }
    }

    pub fn get(&self, x: usize, y: usize) -> Rgb {
        let i = 3 * (y * self.width + x);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    pub fn set(&mut self, x: usize, y: usize, colour: Rgb) {
        let i = 3 * (y * self.width + x);
        self.rgb[i..i + 3].copy_from_slice(&colour);
    }

    /// The picture as a PNG file, base64-encoded (for `data:image/png;base64,`).
    pub fn to_png_base64(&self) -> Result<String> {
        let mut bytes = Vec::new();
        let failed = |e: png::EncodingError| Error::internal(format!("a report picture: {e}"));
        {
            let mut encoder = png::Encoder::new(&mut bytes, self.width as u32, self.height as u32);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header().map_err(failed)?;
            writer.write_image_data(&self.rgb).map_err(failed)?;
            writer.finish().map_err(failed)?;
        }
        Ok(base64::engine::general_purpose::STANDARD.encode(bytes))
    }
}

/// `a` scaled by `k` (0..1 darkens).
pub fn shade(a: Rgb, k: f64) -> Rgb {
    a.map(|c| (c as f64 * k).round().clamp(0.0, 255.0) as u8)
}

/// `a` and `b` mixed, `t` of `b`.
pub fn mix(a: Rgb, b: Rgb, t: f64) -> Rgb {
    [0, 1, 2].map(|i| (a[i] as f64 * (1.0 - t) + b[i] as f64 * t).round() as u8)
}

/// The colour of each region, the same in the slices and the mesh view: the matrix
/// light grey, pores dark blue, the ITZ orange, particles each their own hue.
#[derive(Debug, Clone, Copy, Default)]
pub struct Palette {
    pub first_pore: Option<u32>,
    pub itz: Option<u32>,
}

pub const MATRIX_COLOUR: Rgb = [196, 196, 190];
pub const PORE_COLOUR: Rgb = [30, 50, 150];
pub const ITZ_COLOUR: Rgb = [245, 150, 30];

impl Palette {
    pub fn of(tags: &TagTable) -> Palette {
        Palette {
            first_pore: tags.first_pore(),
            itz: tags.itz(),
        }
    }

    pub fn colour(&self, label: u32) -> Rgb {
        match label {
            OUTSIDE_LABEL => [0, 0, 0],
            MATRIX_LABEL => MATRIX_COLOUR,
            l if Some(l) == self.itz => ITZ_COLOUR,
            l if self.first_pore.is_some_and(|f| l >= f) => PORE_COLOUR,
            // Golden-ratio hues: neighbouring labels (similar sizes) far apart.
            l => hsv((l as f64 * 0.618_033_988_749_895).fract(), 0.65, 0.92),
        }
    }
}

fn hsv(h: f64, s: f64, v: f64) -> Rgb {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - f * s), v * (1.0 - (1.0 - f) * s));
    let (r, g, b) = match i as i64 % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r, g, b].map(|c| (c * 255.0).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_picture_encodes_as_a_png_that_decodes_to_its_pixels() {
        let mut picture = Picture::new(3, 2, [255, 255, 255]);
        picture.set(2, 1, [10, 20, 30]);
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(picture.to_png_base64().unwrap())
            .unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .unwrap();
        let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut pixels).unwrap();
        assert_eq!((info.width, info.height), (3, 2));
        assert_eq!(&pixels[15..18], &[10, 20, 30]);
        assert_eq!(&pixels[0..3], &[255, 255, 255]);
    }

    #[test]
    fn regions_get_distinct_colours() {
        let palette = Palette {
            first_pore: Some(40),
            itz: Some(60),
        };
        let particles: std::collections::HashSet<Rgb> =
            (2..40).map(|l| palette.colour(l)).collect();
        assert_eq!(particles.len(), 38);
        assert!(!particles.contains(&MATRIX_COLOUR));
        assert_eq!(palette.colour(45), PORE_COLOUR);
        assert_eq!(palette.colour(60), ITZ_COLOUR);
    }
}
