//! Image files for the offline tools: PNG and JPEG in (any colour type, to grey), PNG out.

use std::path::Path;

use anyhow::Context;
use uav_autonomy::aruco::GrayImage;

/// Reads an image file as grey levels (OpenCV's weights for colour, the high byte of 16-bit).
pub fn read_gray(path: &Path) -> anyhow::Result<GrayImage> {
    let img = image::ImageReader::open(path)
        .with_context(|| format!("{}: cannot open", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("{}: cannot read", path.display()))?
        .decode()
        .with_context(|| format!("{}: not a PNG or JPEG image this tool can decode", path.display()))?;
    let rgb = img.to_rgb8();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    Ok(GrayImage::from_encoded("rgb8", w, h, w * 3, rgb.as_raw())?)
}

/// Writes grey levels as an 8-bit PNG.
pub fn write_gray(path: &Path, image: &GrayImage) -> anyhow::Result<()> {
    let buffer = image::GrayImage::from_raw(image.width as u32, image.height as u32, image.data.clone())
        .context("image buffer does not match its size")?;
    buffer
        .save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot write", path.display()))
}

/// Writes interleaved RGB as a PNG.
pub fn write_rgb(path: &Path, width: usize, height: usize, rgb: Vec<u8>) -> anyhow::Result<()> {
    let buffer = image::RgbImage::from_raw(width as u32, height as u32, rgb)
        .context("image buffer does not match its size")?;
    buffer
        .save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot write", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_png_round_trips_and_bad_files_name_themselves() {
        let dir = std::env::temp_dir().join(format!("uav-image-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let img = GrayImage { width: 3, height: 2, data: vec![0, 50, 100, 150, 200, 250] };
        let path = dir.join("a.png");
        write_gray(&path, &img).unwrap();
        assert_eq!(read_gray(&path).unwrap(), img);
        let bad = dir.join("bad.png");
        std::fs::write(&bad, b"not an image").unwrap();
        let e = format!("{:#}", read_gray(&bad).unwrap_err());
        assert!(e.contains("bad.png"), "{e}");
        assert!(read_gray(&dir.join("missing.png")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
