//! Placeholder of the plotting module (being written on branch `plots`).
use glam::Vec3;
use image::RgbImage;

#[derive(Debug, Clone, Copy)]
pub enum Marker {
    Circle,
    Square,
    Triangle,
    Cross,
    Diamond,
}
pub struct Series {
    pub label: String,
    pub colour: [u8; 3],
    pub marker: Marker,
    pub line: bool,
    pub points: Vec<(f64, f64)>,
    pub point_labels: Vec<String>,
}
pub struct Plot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_log: bool,
    pub y_log: bool,
    pub width: u32,
    pub height: u32,
    pub series: Vec<Series>,
    pub front: Option<Vec<(f64, f64)>>,
}
impl Plot {
    pub fn render(&self) -> RgbImage {
        RgbImage::new(self.width, self.height)
    }
}
pub fn write_png(img: &RgbImage, path: &std::path::Path) -> crate::error::Result<()> {
    let bytes = crate::film::encode_png(img.as_raw(), img.width(), img.height())
        .map_err(|e| crate::error::Error::io(path, &std::io::Error::other(e)))?;
    crate::film::write_atomically(path, &bytes)
}
pub fn heat_map(_r: &[Vec3], _t: &[Vec3], width: u32, height: u32, _max: f32) -> RgbImage {
    RgbImage::new(width, height)
}
pub fn side_by_side(tiles: &[(String, RgbImage)], _columns: u32, _zoom: u32) -> RgbImage {
    RgbImage::new(tiles.len() as u32 + 1, 1)
}
pub fn film_image(_p: &[Vec3], width: u32, height: u32, _exposure: f32) -> RgbImage {
    RgbImage::new(width, height)
}
