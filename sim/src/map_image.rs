//! Map images as `map_server` reads them: PGM (P2/P5, 8 or 16 bit), PPM (P3/P6, the colour
//! channels averaged) and PNG (grey, grey + alpha, RGB, RGBA, palette; 1-16 bit).
//!
//! Every format decodes to one grey value per pixel (the mean of the colour channels, on the
//! image's own scale `0..=maxval`) and whether the pixel is transparent (alpha below full).
//! The format is recognised by the file's first bytes, not its name.

/// A decoded map image: grey values on `0..=maxval`, top row first.
#[derive(Debug, Clone)]
pub struct MapImage {
    /// Pixels along x.
    pub width: usize,
    /// Pixels along y.
    pub height: usize,
    /// Full-scale value (255 for 8-bit images).
    pub maxval: u16,
    /// Mean of the colour channels per pixel (alpha not included), row-major, top row first.
    pub grey: Vec<f32>,
    /// Per pixel: alpha below full scale (only images with an alpha channel have any).
    pub transparent: Vec<bool>,
    /// What the file was (`PGM P5`, `PPM P6`, `PNG RGBA 8-bit`, ...), for messages.
    pub format: String,
}

const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";
/// Largest image accepted (pixels): 2^28, far above any building map.
const MAX_PIXELS: usize = 1 << 28;

/// Decodes PGM, PPM or PNG bytes; the error says what was found and what is accepted.
pub fn decode(b: &[u8]) -> Result<MapImage, String> {
    if b.starts_with(PNG_MAGIC) {
        return decode_png(b);
    }
    if b.len() >= 2 && b[0] == b'P' && matches!(b[1], b'2' | b'3' | b'5' | b'6') {
        return decode_pnm(b);
    }
    let what = if b.len() >= 2 && b[0] == b'P' && b[1].is_ascii_digit() {
        format!("a Netpbm file of type P{}", b[1] as char)
    } else if b.starts_with(b"BM") {
        "a BMP file".to_string()
    } else if b.starts_with(b"\xff\xd8") {
        "a JPEG file".to_string()
    } else if b.is_empty() {
        "an empty file".to_string()
    } else {
        "an unknown format".to_string()
    };
    Err(format!(
        "unsupported image: {what} (expected PGM P2/P5, PPM P3/P6 or PNG)"
    ))
}

/// Binary (P5/P6) and ASCII (P2/P3) Netpbm grey and colour maps, 8 or 16 bit.
fn decode_pnm(b: &[u8]) -> Result<MapImage, String> {
    let (ascii, channels, kind) = match b[1] {
        b'2' => (true, 1, "PGM"),
        b'5' => (false, 1, "PGM"),
        b'3' => (true, 3, "PPM"),
        _ => (false, 3, "PPM"),
    };
    let mut pos = 2;
    let mut header = [0usize; 3];
    for (k, slot) in header.iter_mut().enumerate() {
        *slot = read_number(b, &mut pos)
            .ok_or_else(|| format!("bad header: missing {}", ["width", "height", "maxval"][k]))?;
    }
    let [width, height, maxval] = header;
    if width == 0 || height == 0 {
        return Err(format!("empty image {width}x{height}"));
    }
    if maxval == 0 || maxval > 65535 {
        return Err(format!("maxval {maxval} out of range 1..=65535"));
    }
    let n = width
        .checked_mul(height)
        .filter(|n| *n < MAX_PIXELS)
        .ok_or("image too large")?;
    let samples = n * channels;
    let mut grey = Vec::with_capacity(n);
    let mut acc = 0u32;
    let mut push = |i: usize, v: usize| {
        acc += v as u32;
        if (i + 1).is_multiple_of(channels) {
            grey.push(acc as f32 / channels as f32);
            acc = 0;
        }
    };
    if ascii {
        for i in 0..samples {
            let v = read_number(b, &mut pos)
                .ok_or_else(|| format!("truncated: {i} of {samples} samples present"))?;
            if v > maxval {
                return Err(format!("sample {i} = {v} exceeds maxval {maxval}"));
            }
            push(i, v);
        }
    } else {
        // Exactly one whitespace byte separates the header from the raster.
        pos += 1;
        let bps = if maxval > 255 { 2 } else { 1 };
        let data = b.get(pos..).unwrap_or(&[]);
        if data.len() < samples * bps {
            return Err(format!(
                "truncated: {} of {} raster bytes present",
                data.len(),
                samples * bps
            ));
        }
        for i in 0..samples {
            let v = if bps == 1 {
                data[i] as usize
            } else {
                u16::from_be_bytes([data[2 * i], data[2 * i + 1]]) as usize
            };
            push(i, v.min(maxval));
        }
    }
    Ok(MapImage {
        width,
        height,
        maxval: maxval as u16,
        grey,
        transparent: vec![false; n],
        format: format!("{kind} P{}", b[1] as char),
    })
}

/// PNG through the `png` crate: palettes and sub-byte depths expanded, 16 bit kept.
fn decode_png(b: &[u8]) -> Result<MapImage, String> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(b));
    dec.set_transformations(png::Transformations::EXPAND);
    let mut reader = dec.read_info().map_err(|e| format!("bad PNG: {e}"))?;
    let size = reader
        .output_buffer_size()
        .ok_or("PNG too large to decode")?;
    let mut buf = vec![0u8; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("bad PNG: {e}"))?;
    let (width, height) = (info.width as usize, info.height as usize);
    let n = width
        .checked_mul(height)
        .filter(|n| *n < MAX_PIXELS && *n > 0)
        .ok_or_else(|| format!("unusable PNG size {width}x{height}"))?;
    use png::{BitDepth, ColorType};
    let (colour, alpha) = match info.color_type {
        ColorType::Grayscale => (1, false),
        ColorType::GrayscaleAlpha => (1, true),
        ColorType::Rgb => (3, false),
        ColorType::Rgba => (3, true),
        ColorType::Indexed => return Err("PNG palette was not expanded".into()),
    };
    let wide = info.bit_depth == BitDepth::Sixteen;
    let maxval: u16 = if wide { 65535 } else { 255 };
    let channels = colour + alpha as usize;
    let bps = if wide { 2 } else { 1 };
    let sample = |row: &[u8], i: usize| -> u32 {
        if wide {
            u16::from_be_bytes([row[2 * i], row[2 * i + 1]]) as u32
        } else {
            row[i] as u32
        }
    };
    let mut grey = Vec::with_capacity(n);
    let mut transparent = Vec::with_capacity(n);
    for y in 0..height {
        let row = &buf[y * info.line_size..y * info.line_size + width * channels * bps];
        for x in 0..width {
            let base = x * channels;
            let sum: u32 = (0..colour).map(|c| sample(row, base + c)).sum();
            grey.push(sum as f32 / colour as f32);
            transparent.push(alpha && sample(row, base + colour) < maxval as u32);
        }
    }
    let kind = match (colour, alpha) {
        (1, false) => "grey",
        (1, true) => "grey + alpha",
        (3, false) => "RGB",
        _ => "RGBA",
    };
    Ok(MapImage {
        width,
        height,
        maxval,
        grey,
        transparent,
        format: format!("PNG {kind} {}-bit", if wide { 16 } else { 8 }),
    })
}

/// Skips whitespace and `#` comments, then reads a decimal number.
fn read_number(b: &[u8], pos: &mut usize) -> Option<usize> {
    loop {
        match b.get(*pos)? {
            c if c.is_ascii_whitespace() => *pos += 1,
            b'#' => {
                while *b.get(*pos)? != b'\n' {
                    *pos += 1;
                }
            }
            _ => break,
        }
    }
    let start = *pos;
    while b.get(*pos).is_some_and(|c| c.is_ascii_digit()) {
        *pos += 1;
    }
    std::str::from_utf8(&b[start..*pos]).ok()?.parse().ok()
}

/// Encodes 8-bit grey pixels (top row first) as PNG (grey, or RGB / RGBA with the grey in
/// every colour channel and opaque alpha): for tests and map conversion.
pub fn encode_png(width: usize, height: usize, grey: &[u8], channels: u8) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
        enc.set_color(match channels {
            1 => png::ColorType::Grayscale,
            2 => png::ColorType::GrayscaleAlpha,
            3 => png::ColorType::Rgb,
            _ => png::ColorType::Rgba,
        });
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::High);
        let mut w = enc.write_header().expect("in-memory PNG header");
        let data: Vec<u8> = grey
            .iter()
            .flat_map(|&g| {
                let c = match channels {
                    1 => vec![g],
                    2 => vec![g, 255],
                    3 => vec![g, g, g],
                    _ => vec![g, g, g, 255],
                };
                c.into_iter()
            })
            .collect();
        w.write_image_data(&data).expect("in-memory PNG data");
    }
    out
}

/// Encodes 8-bit RGBA pixels (top row first, 4 bytes each) as PNG: for tests.
pub fn encode_rgba_png(width: usize, height: usize, rgba: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().expect("in-memory PNG header");
        w.write_image_data(rgba).expect("in-memory PNG data");
    }
    out
}
