//! Helpers of the plot tests: a PNG decoded, and kept for inspection.

/// The image `bytes` hold, after checking the PNG signature.
pub(super) fn decode(bytes: &[u8]) -> image::RgbImage {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    image::load_from_memory(bytes)
        .expect("decodable PNG")
        .to_rgb8()
}

/// Writes pictures for visual inspection when `FLIPMHD_PLOT_CHECK` names
/// a directory.
pub(super) fn keep(name: &str, bytes: &[u8]) {
    if let Ok(dir) = std::env::var("FLIPMHD_PLOT_CHECK") {
        let dir = std::path::Path::new(&dir);
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join(name), bytes).unwrap();
    }
}
