//! Depth map files: 16-bit PNG (nerfstudio's millimetres) and NumPy `.npy` float32.

use std::path::Path;

use super::DepthEncoding;

pub fn encoding_for(path: &Path) -> Result<DepthEncoding, String> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("png") => Ok(DepthEncoding::Png16),
        Some("npy") => Ok(DepthEncoding::NpyF32),
        other => Err(format!("unsupported depth file type `{}`: use a 16-bit PNG or a float32 .npy", other.unwrap_or(""))),
    }
}

/// Raw depth values (before the scene's depth scale), row-major, checked against the view size.
pub fn decode(enc: DepthEncoding, bytes: &[u8], width: u32, height: u32) -> Result<Vec<f32>, String> {
    let (w, h, values) = match enc {
        DepthEncoding::Png16 => {
            let img = crate::decode::image(bytes).map_err(|e| format!("not a readable PNG: {e}"))?;
            if !matches!(img, image::DynamicImage::ImageLuma16(_)) {
                return Err(format!("a PNG depth map must be 16-bit greyscale, this one is {:?}", img.color()));
            }
            let g = img.to_luma16();
            (g.width(), g.height(), g.pixels().map(|p| p.0[0] as f32).collect())
        }
        DepthEncoding::NpyF32 => read_npy_f32(bytes)?,
    };
    if (w, h) == (width, height) {
        return Ok(values);
    }
    // A phone's LiDAR map is smaller than its colour image (256x192 against 1920x1440) but
    // covers the same field of view: the same aspect within 1% is resampled, anything else is a
    // different picture.
    let aspect = |a: u32, b: u32| a as f64 / b.max(1) as f64;
    if w == 0 || h == 0 || (aspect(w, h) / aspect(width, height) - 1.0).abs() > 0.01 {
        return Err(format!(
            "depth map is {w}x{h} but the image is {width}x{height}: a depth map of another size must have the image's aspect \
             ratio (within 1%) to be resampled"
        ));
    }
    Ok(resample_nearest(&values, w, h, width, height))
}

/// Nearest-neighbour resampling of a row-major map, pixel centres aligned: never mixes two
/// depths at an edge into one that lies on neither surface.
pub fn resample_nearest(values: &[f32], w: u32, h: u32, width: u32, height: u32) -> Vec<f32> {
    let source = |i: u32, n: u32, m: u32| (((i as f64 + 0.5) * n as f64 / m as f64) as u32).min(n - 1);
    let columns: Vec<u32> = (0..width).map(|x| source(x, w, width)).collect();
    let mut out = Vec::with_capacity(width as usize * height as usize);
    for y in 0..height {
        let row = source(y, h, height) as usize * w as usize;
        out.extend(columns.iter().map(|&sx| values[row + sx as usize]));
    }
    out
}

/// A 16-bit PNG of depth values (already divided by the depth scale).
pub fn encode_png16(values: &[f32], width: u32, height: u32) -> Result<Vec<u8>, String> {
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(width, height, |x, y| {
        let v = values[(y * width + x) as usize];
        image::Luma([v.round().clamp(0.0, 65535.0) as u16])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).map_err(|e| e.to_string())?;
    Ok(out.into_inner())
}

/// Parses a version 1-3 `.npy` holding a C-order 2-D little-endian float32 array.
pub fn read_npy_f32(bytes: &[u8]) -> Result<(u32, u32, Vec<f32>), String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not a .npy file".into());
    }
    let (header_len, start): (usize, usize) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return Err(format!("unsupported .npy version {v}")),
    };
    let header = start.checked_add(header_len).and_then(|end| bytes.get(start..end)).ok_or("truncated .npy header")?;
    let header = std::str::from_utf8(header).map_err(|_| "the .npy header is not text")?;
    let compact: String = header.chars().filter(|c| !c.is_whitespace()).collect();
    if !compact.contains("'descr':'<f4'") {
        return Err(format!("a .npy depth map must be little-endian float32 ('<f4'); header: {}", header.trim()));
    }
    if compact.contains("'fortran_order':True") {
        return Err("a .npy depth map must be in C order".into());
    }
    let shape = compact.split("'shape':(").nth(1).and_then(|s| s.split(')').next()).ok_or("the .npy header has no shape")?;
    let dims: Vec<usize> = shape
        .split(',')
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| format!("bad .npy shape `{shape}`")))
        .collect::<Result<_, _>>()?;
    let (h, w) = match dims.as_slice() {
        [h, w] | [h, w, 1] => (*h, *w),
        _ => {
            return Err(format!("a depth map has shape (height, width), this .npy has ({shape})"));
        }
    };
    // The header is the file's word, not the data's: its shape must neither overflow (a wrapped
    // product would accept no data for a huge map) nor exceed what a view size can hold.
    let (Ok(width), Ok(height)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(format!("the .npy shape ({shape}) is larger than any image: each side must be below 2^32"));
    };
    let needed = h
        .checked_mul(w)
        .and_then(|n| n.checked_mul(4))
        .ok_or_else(|| format!("the .npy shape ({shape}) is too large to hold in memory"))?;
    let data = &bytes[start + header_len..];
    if data.len() != needed {
        return Err(format!(".npy data is {} bytes, its shape ({shape}) needs {needed}", data.len()));
    }
    let values = data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    Ok((width, height, values))
}

/// Writes a C-order float32 `.npy` (version 1), for tests and synthetic scenes.
pub fn write_npy_f32(values: &[f32], width: u32, height: u32) -> Vec<u8> {
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({height}, {width}), }}");
    // Pad so the data starts on a 64-byte boundary, ending the header with a newline.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_round_trips_and_rejects_other_dtypes() {
        let v: Vec<f32> = (0..6).map(|i| i as f32 * 0.5).collect();
        let bytes = write_npy_f32(&v, 3, 2);
        assert_eq!(read_npy_f32(&bytes), Ok((3, 2, v)));
        let f8 = String::from_utf8_lossy(&bytes).replace("<f4", "<f8");
        assert!(read_npy_f32(f8.as_bytes()).is_err());
        assert!(read_npy_f32(b"nonsense!!").is_err());
    }

    /// A hostile header (issue 28): a shape whose byte count wraps to 0 in 64-bit arithmetic
    /// (2^31 x 2^31 floats) over no data, and sides no image has, are refused by name in every
    /// build, not by a debug build's overflow check.
    #[test]
    fn a_npy_header_claiming_a_huge_shape_over_no_data_is_refused() {
        let header = |shape: &str| {
            let mut h = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({shape}), }}");
            h.push('\n');
            let mut out = b"\x93NUMPY\x01\x00".to_vec();
            out.extend_from_slice(&(h.len() as u16).to_le_bytes());
            out.extend_from_slice(h.as_bytes());
            out
        };
        let e = read_npy_f32(&header("2147483648, 2147483648")).unwrap_err();
        assert!(e.contains("too large"), "{e}");
        let e = read_npy_f32(&header("1, 4294967296")).unwrap_err();
        assert!(e.contains("below 2^32"), "{e}");
        let e = decode(DepthEncoding::NpyF32, &header("2147483648, 2147483648"), 4, 4).unwrap_err();
        assert!(e.contains("too large"), "{e}");
        // A version 2 header length that runs past the file.
        let mut v2 = b"\x93NUMPY\x02\x00".to_vec();
        v2.extend_from_slice(&u32::MAX.to_le_bytes());
        assert_eq!(read_npy_f32(&v2), Err("truncated .npy header".into()));
    }

    #[test]
    fn png16_round_trips_and_checks_size() {
        let v: Vec<f32> = (0..12).map(|i| (i * 1000) as f32).collect();
        let png = encode_png16(&v, 4, 3).expect("encode");
        assert_eq!(decode(DepthEncoding::Png16, &png, 4, 3), Ok(v));
        assert!(decode(DepthEncoding::Png16, &png, 3, 4).unwrap_err().contains("4x3"));
    }

    #[test]
    fn a_smaller_map_of_the_same_aspect_is_resampled_without_mixing_depths() {
        // 2x2 quadrants of four depths, read at 4x4 (and at 6x6: not a multiple).
        let v = vec![1.0, 2.0, 3.0, 4.0];
        let png = encode_png16(&v, 2, 2).expect("encode");
        let up = decode(DepthEncoding::Png16, &png, 4, 4).expect("same aspect");
        assert_eq!(up, vec![1.0, 1.0, 2.0, 2.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0, 4.0, 4.0, 3.0, 3.0, 4.0, 4.0]);
        let up6 = resample_nearest(&v, 2, 2, 6, 6);
        assert!(up6.iter().all(|d| v.contains(d)), "only source depths: {up6:?}");
        assert_eq!(up6.iter().filter(|&&d| d == 1.0).count(), 9);
        // 256x192 LiDAR against 1920x1440 colour: 4:3 both.
        let lidar = vec![0.5f32; 256 * 192];
        assert_eq!(decode(DepthEncoding::NpyF32, &write_npy_f32(&lidar, 256, 192), 1920, 1440).map(|d| d.len()), Ok(1920 * 1440));
        // Another aspect is refused, naming both sizes.
        let e = decode(DepthEncoding::Png16, &png, 4, 3).unwrap_err();
        assert!(e.contains("2x2") && e.contains("4x3") && e.contains("aspect"), "{e}");
    }
}
