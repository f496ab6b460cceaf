//! OpenCLIP's image preprocessing: the shorter side resized to 224 with a bicubic filter
//! (antialiased when shrinking, as PIL), a centre crop of 224x224, scaling to [0, 1] and CLIP's
//! per-channel normalisation, laid out as CHW f32.

use image::RgbImage;

pub const SIZE: u32 = 224;
pub const MEAN: [f32; 3] = [0.481_454_66, 0.457_827_5, 0.408_210_73];
pub const STD: [f32; 3] = [0.268_629_54, 0.261_302_6, 0.275_777_1];

/// `3 * 224 * 224` values, channel-major.
pub fn preprocess(img: &RgbImage) -> Vec<f32> {
    let (w, h) = img.dimensions();
    let (nw, nh) =
        if w <= h { (SIZE, (SIZE as f64 * h as f64 / w as f64) as u32) } else { ((SIZE as f64 * w as f64 / h as f64) as u32, SIZE) };
    let resized = resize_bicubic(img, nw, nh);
    // torchvision's `int(round(d / 2))`: Python rounds halves to even.
    let left = ((nw - SIZE) as f64 / 2.0).round_ties_even() as u32;
    let top = ((nh - SIZE) as f64 / 2.0).round_ties_even() as u32;
    let mut out = vec![0.0f32; (3 * SIZE * SIZE) as usize];
    let plane = (SIZE * SIZE) as usize;
    for y in 0..SIZE {
        for x in 0..SIZE {
            let p = resized.get_pixel(left + x, top + y).0;
            for c in 0..3 {
                out[c * plane + (y * SIZE + x) as usize] = (p[c] as f32 / 255.0 - MEAN[c]) / STD[c];
            }
        }
    }
    out
}

/// PIL's bicubic kernel (a = -0.5).
fn bicubic(x: f64) -> f64 {
    let a = -0.5;
    let x = x.abs();
    if x < 1.0 {
        ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0
    } else if x < 2.0 {
        (((x - 5.0) * x + 8.0) * x - 4.0) * a
    } else {
        0.0
    }
}

const PRECISION_BITS: u32 = 32 - 8 - 2;

/// Fixed-point filter taps per output position, as PIL computes them: window start and weights.
fn coefficients(in_size: u32, out_size: u32) -> Vec<(usize, Vec<i64>)> {
    let scale = in_size as f64 / out_size as f64;
    let filterscale = scale.max(1.0);
    let support = 2.0 * filterscale;
    (0..out_size)
        .map(|xx| {
            let center = (xx as f64 + 0.5) * scale;
            let ss = 1.0 / filterscale;
            let xmin = ((center - support + 0.5) as i64).max(0) as usize;
            let xmax = ((center + support + 0.5) as i64).min(in_size as i64) as usize;
            let mut k: Vec<f64> = (xmin..xmax).map(|x| bicubic((x as f64 - center + 0.5) * ss)).collect();
            let ww: f64 = k.iter().sum();
            if ww != 0.0 {
                k.iter_mut().for_each(|v| *v /= ww);
            }
            let fixed = k
                .iter()
                .map(|v| {
                    if *v < 0.0 {
                        (v * (1u64 << PRECISION_BITS) as f64 - 0.5) as i64
                    } else {
                        (v * (1u64 << PRECISION_BITS) as f64 + 0.5) as i64
                    }
                })
                .collect();
            (xmin, fixed)
        })
        .collect()
}

fn clip8(v: i64) -> u8 {
    (v >> PRECISION_BITS).clamp(0, 255) as u8
}

/// A resize's filter taps: per output pixel, the first input pixel and the weights.
type Taps = std::rc::Rc<Vec<(usize, Vec<i64>)>>;

thread_local! {
    /// Filter taps by (input size, output size): fusion resizes thousands of same-sized patches.
    static COEFFS: std::cell::RefCell<std::collections::HashMap<(u32, u32), Taps>> = Default::default();
}

fn cached_coefficients(in_size: u32, out_size: u32) -> Taps {
    COEFFS.with(|c| c.borrow_mut().entry((in_size, out_size)).or_insert_with(|| std::rc::Rc::new(coefficients(in_size, out_size))).clone())
}

/// PIL's `Image.resize(..., BICUBIC)` on 8-bit RGB: antialiased when shrinking, horizontal pass
/// first, each pass rounded and clipped to 8 bits in fixed point.
pub fn resize_bicubic(img: &RgbImage, nw: u32, nh: u32) -> RgbImage {
    let (w, h) = img.dimensions();
    let round = 1i64 << (PRECISION_BITS - 1);
    let horizontal = if nw != w {
        let coeffs = cached_coefficients(w, nw);
        let src = img.as_raw();
        let mut out = vec![0u8; (nw * h * 3) as usize];
        for y in 0..h as usize {
            let row = &src[y * w as usize * 3..(y + 1) * w as usize * 3];
            for (x, (start, k)) in coeffs.iter().enumerate() {
                let mut acc = [round; 3];
                for (i, kk) in k.iter().enumerate() {
                    let p = &row[(start + i) * 3..(start + i) * 3 + 3];
                    for c in 0..3 {
                        acc[c] += p[c] as i64 * kk;
                    }
                }
                let o = (y * nw as usize + x) * 3;
                for c in 0..3 {
                    out[o + c] = clip8(acc[c]);
                }
            }
        }
        RgbImage::from_raw(nw, h, out).unwrap_or_else(|| img.clone())
    } else {
        img.clone()
    };
    if nh == h {
        return horizontal;
    }
    let coeffs = cached_coefficients(h, nh);
    let src = horizontal.as_raw();
    let stride = nw as usize * 3;
    let mut out = vec![0u8; nh as usize * stride];
    for (y, (start, k)) in coeffs.iter().enumerate() {
        let mut acc = vec![round; stride];
        for (i, kk) in k.iter().enumerate() {
            let row = &src[(start + i) * stride..(start + i + 1) * stride];
            for (a, p) in acc.iter_mut().zip(row) {
                *a += *p as i64 * kk;
            }
        }
        for (o, a) in out[y * stride..(y + 1) * stride].iter_mut().zip(&acc) {
            *o = clip8(*a);
        }
    }
    RgbImage::from_raw(nw, nh, out).unwrap_or(horizontal)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_image(w: u32, h: u32) -> RgbImage {
        RgbImage::from_fn(w, h, |x, y| {
            image::Rgb([((x * 7 + y * 3) % 256) as u8, ((x * x + y) % 256) as u8, ((255 + 256 * 8 - y * 5 + x / 3) % 256) as u8])
        })
    }

    #[test]
    fn pixels_match_openclips_preprocessing() {
        let fixture = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/clip_pixels.json");
        let cases: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string(fixture).expect("fixture")).expect("json");
        // The fixture is rounded to 6 decimals; the pixels themselves must be PIL's exactly.
        let tol = 2e-6;
        for c in cases {
            let (w, h) = (c["width"].as_u64().expect("w") as u32, c["height"].as_u64().expect("h") as u32);
            let stride = c["stride"].as_u64().expect("stride") as usize;
            let got = preprocess(&test_image(w, h));
            let want: Vec<f32> = c["values"].as_array().expect("values").iter().map(|v| v.as_f64().expect("f") as f32).collect();
            let mut worst = 0.0f32;
            let mut off = 0;
            for (i, w) in want.iter().enumerate() {
                let d = (got[i * stride] - w).abs();
                worst = worst.max(d);
                if d > tol {
                    off += 1;
                }
            }
            assert_eq!(off, 0, "{w}x{h}: {off} of {} values differ from PIL's (worst {worst})", want.len());
        }
    }
}
