//! HTML helpers the page-writing kinds share.

use image::RgbImage;

use n2p_engine::NodeError;

pub(crate) fn png(img: &RgbImage) -> Result<Vec<u8>, NodeError> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).map_err(|e| NodeError::failed(format!("encoding a PNG: {e}")))?;
    Ok(out.into_inner())
}

/// Element text for HTML: `&`, `<` and `>` escaped.
pub fn esc_text(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Text that may also stand in a quoted attribute.
pub fn esc(s: &str) -> String {
    esc_text(s).replace('"', "&quot;")
}
