//! Every image and EXR decode of a run under one memory budget.
//!
//! Scenes are decoded on all cores, and a file's header says how large its pixels are before any
//! are read: a hostile or broken file claiming 100000 x 100000 pixels would otherwise make each
//! parallel decode allocate what it claims. Each decode reserves the bytes its header implies
//! (the decoded buffer and the 8-bit RGBA copy callers take) before decoding, waits while other
//! decodes hold the budget, and gives them back when it returns; one decode that needs more than
//! the whole budget is refused with [`DecodeError::OverBudget`].

use std::path::Path;
use std::sync::{Condvar, Mutex, OnceLock, PoisonError};

/// The budget's size in MiB, read once per process.
pub const BUDGET_VARIABLE: &str = "N2P_DECODE_MEMORY_MB";
const DEFAULT_BUDGET_MIB: u64 = 2048;
const MIB: u64 = 1 << 20;

#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error(
        "decoding it needs {need_mib} MiB ({width} x {height} pixels), more than the decode budget of {budget_mib} MiB; if the size is real, raise {BUDGET_VARIABLE}"
    )]
    OverBudget { width: u64, height: u64, need_mib: u64, budget_mib: u64 },
    /// What the caller's inspection of the header refused.
    #[error("{0}")]
    Refused(String),
    #[error("{0}")]
    Image(#[from] image::ImageError),
    #[error("{0}")]
    Exr(#[from] exr::error::Error),
}

/// Bytes decodes may hold at once.
pub struct DecodeBudget {
    total: u64,
    used: Mutex<u64>,
    freed: Condvar,
}

/// Bytes held from a budget until dropped.
struct Reservation<'a> {
    budget: &'a DecodeBudget,
    bytes: u64,
}

impl Drop for Reservation<'_> {
    fn drop(&mut self) {
        let mut used = self.budget.used.lock().unwrap_or_else(PoisonError::into_inner);
        *used -= self.bytes;
        self.budget.freed.notify_all();
    }
}

impl DecodeBudget {
    pub fn new(total_bytes: u64) -> Self {
        Self { total: total_bytes, used: Mutex::new(0), freed: Condvar::new() }
    }

    /// The process's budget: `N2P_DECODE_MEMORY_MB` MiB, else 2 GiB.
    pub fn global() -> &'static DecodeBudget {
        static GLOBAL: OnceLock<DecodeBudget> = OnceLock::new();
        GLOBAL.get_or_init(|| {
            let mib = std::env::var(BUDGET_VARIABLE).ok().and_then(|v| v.trim().parse::<u64>().ok()).filter(|&m| m > 0);
            DecodeBudget::new(mib.unwrap_or(DEFAULT_BUDGET_MIB).saturating_mul(MIB))
        })
    }

    /// Waits until `bytes` fit beside what other decodes hold; refuses what can never fit.
    fn reserve(&self, bytes: u64, width: u64, height: u64) -> Result<Reservation<'_>, DecodeError> {
        if bytes > self.total {
            return Err(DecodeError::OverBudget { width, height, need_mib: bytes.div_ceil(MIB), budget_mib: self.total / MIB });
        }
        let mut used = self.used.lock().unwrap_or_else(PoisonError::into_inner);
        while *used + bytes > self.total {
            used = self.freed.wait(used).unwrap_or_else(PoisonError::into_inner);
        }
        *used += bytes;
        Ok(Reservation { budget: self, bytes })
    }

    /// Decodes an image (any format the `image` crate reads) within the budget. `inspect` sees
    /// the decoder before any pixel is read (to refuse an EXIF rotation, say).
    pub fn image_with(
        &self,
        bytes: &[u8],
        inspect: impl FnOnce(&mut dyn image::ImageDecoder) -> Result<(), String>,
    ) -> Result<image::DynamicImage, DecodeError> {
        use image::ImageDecoder as _;
        let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format().map_err(image::ImageError::IoError)?;
        // The budget is the bound; the crate's own 512 MiB default would refuse a real 100 MP scan.
        reader.limits(limits(self.total));
        let mut decoder = reader.into_decoder()?;
        let (w, h) = decoder.dimensions();
        let need = decoder.total_bytes().saturating_add(u64::from(w) * u64::from(h) * 4);
        let _held = self.reserve(need, w.into(), h.into())?;
        decoder.set_limits(limits(need))?;
        inspect(&mut decoder).map_err(DecodeError::Refused)?;
        Ok(image::DynamicImage::from_decoder(decoder)?)
    }

    /// Decodes an image within the budget.
    pub fn image(&self, bytes: &[u8]) -> Result<image::DynamicImage, DecodeError> {
        self.image_with(bytes, |_| Ok(()))
    }

    /// Reads an image file within the budget.
    pub fn image_file(&self, path: &Path) -> Result<image::DynamicImage, DecodeError> {
        let bytes = std::fs::read(path).map_err(|e| DecodeError::Image(image::ImageError::IoError(e)))?;
        self.image(&bytes)
    }

    /// Reads an EXR's first valid layer at its largest resolution, every channel, within the
    /// budget (its header is read first).
    pub fn exr_file(
        &self,
        path: &Path,
    ) -> Result<exr::image::Image<exr::image::Layer<exr::image::AnyChannels<exr::image::FlatSamples>>>, DecodeError> {
        use exr::prelude::*;
        let meta = exr::meta::MetaData::read_from_file(path, false)?;
        let header = meta.headers.iter().find(|h| !h.deep).or(meta.headers.first());
        let (w, h, per_pixel) = header.map_or((0, 0, 0), |h| {
            let bytes: u64 = h.channels.list.iter().map(|c| c.sample_type.bytes_per_sample() as u64).sum();
            (h.layer_size.width() as u64, h.layer_size.height() as u64, bytes)
        });
        // The samples as stored, plus the f32 copy callers take of one channel.
        let need = w.saturating_mul(h).saturating_mul(per_pixel.saturating_add(4));
        let _held = self.reserve(need, w, h)?;
        let image = read().no_deep_data().largest_resolution_level().all_channels().first_valid_layer().all_attributes().from_file(path)?;
        Ok(image)
    }
}

fn limits(max_alloc: u64) -> image::Limits {
    let mut l = image::Limits::default();
    l.max_alloc = Some(max_alloc);
    l
}

/// Decodes an image under the process's budget.
pub fn image(bytes: &[u8]) -> Result<image::DynamicImage, DecodeError> {
    DecodeBudget::global().image(bytes)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn png(width: u32, height: u32) -> Vec<u8> {
        let img = image::RgbaImage::from_pixel(width, height, image::Rgba([200, 100, 50, 255]));
        let mut out = std::io::Cursor::new(Vec::new());
        img.write_to(&mut out, image::ImageFormat::Png).expect("encode");
        out.into_inner()
    }

    /// A PNG whose header claims `width` x `height` over the pixels of a 1 x 1 image.
    pub(crate) fn lying_png(width: u32, height: u32) -> Vec<u8> {
        let mut bytes = png(1, 1);
        // The IHDR chunk: length (4), "IHDR" (4), width, height, then its CRC over type and data.
        bytes[16..20].copy_from_slice(&width.to_be_bytes());
        bytes[20..24].copy_from_slice(&height.to_be_bytes());
        let crc = crc32fast::hash(&bytes[12..29]);
        bytes[29..33].copy_from_slice(&crc.to_be_bytes());
        bytes
    }

    #[test]
    fn a_header_claiming_more_than_the_budget_is_refused_before_any_allocation() {
        let budget = DecodeBudget::new(2048 * MIB);
        let e = budget.image(&lying_png(100_000, 100_000)).expect_err("refused");
        let msg = e.to_string();
        assert!(matches!(e, DecodeError::OverBudget { need_mib: 76294, .. }), "{msg}");
        assert!(msg.contains("100000 x 100000 pixels") && msg.contains(BUDGET_VARIABLE), "{msg}");
        assert_eq!(*budget.used.lock().expect("lock"), 0, "nothing stays reserved");
        // A real image within the budget decodes, and gives its reservation back.
        let img = budget.image(&png(64, 32)).expect("decodes");
        assert_eq!((img.width(), img.height()), (64, 32));
        assert_eq!(*budget.used.lock().expect("lock"), 0);
        assert!(matches!(DecodeBudget::new(1024).image(&png(64, 32)), Err(DecodeError::OverBudget { .. })));
    }

    #[test]
    fn an_exr_decodes_under_the_budget_and_a_larger_one_is_refused() {
        use exr::prelude::*;
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("depth.exr");
        let channel = AnyChannel::new("Z", FlatSamples::F32(vec![1.5f32; 16 * 8]));
        let image = Image::from_channels((16, 8), AnyChannels::sort(vec![channel].into()));
        image.write().to_file(&path).expect("write exr");
        let budget = DecodeBudget::new(MIB);
        let read = budget.exr_file(&path).expect("decodes");
        assert_eq!(read.layer_data.size.width(), 16);
        assert!(matches!(DecodeBudget::new(512).exr_file(&path), Err(DecodeError::OverBudget { width: 16, height: 8, .. })));
    }

    #[test]
    fn parallel_decodes_share_the_budget_and_all_finish() {
        // Room for one decode at a time: the rest wait, none fails, nothing stays reserved.
        let bytes = png(128, 128);
        let budget = DecodeBudget::new(128 * 128 * 8 + 1);
        std::thread::scope(|s| {
            for _ in 0..6 {
                s.spawn(|| budget.image(&bytes).expect("decodes"));
            }
        });
        assert_eq!(*budget.used.lock().expect("lock"), 0);
    }
}
