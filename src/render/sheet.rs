//! Contact sheets: a grid of frame thumbnails with their session time stamped on each, the
//! frames in contact framed in red, for an engineer to look at a session at a glance. Pure
//! image code; the digits are a built-in 3×5 pixel font (no font file needed).

use image::{Rgba, RgbaImage, imageops};

/// One frame of a sheet.
pub struct SheetFrame {
    pub t_s: f64,
    pub image: RgbaImage,
    pub in_contact: bool,
}

/// The characters of [`FONT`], in its order.
const CHARS: &str = "0123456789.s ";

/// 3×5 glyphs as they look, one string a row, top to bottom: the glyph of the k-th of
/// [`CHARS`] is each row's k-th group of three (`#` a dot).
const FONT: [&str; 5] = [
    "### .#. ### ### #.# ### ### ### ### ### ... ... ...",
    "#.# ##. ..# ..# #.# #.. #.. ..# #.# #.# ... .## ...",
    "#.# .#. ### ### ### ### ### ..# ### ### ... ##. ...",
    "#.# .#. #.. ..# ..# ..# #.# ..# #.# ..# ... ..# ...",
    "### ### ### ### ..# ### ### ..# ### ### .#. ##. ...",
];

/// A character's 3×5 glyph, rows top to bottom, 3 bits each (bit 2 = left).
fn glyph(c: char) -> Option<[u8; 5]> {
    let k = CHARS.chars().position(|x| x == c)?;
    Some(FONT.map(|row| {
        row.as_bytes()[4 * k..4 * k + 3]
            .iter()
            .fold(0, |bits, &b| bits << 1 | u8::from(b == b'#'))
    }))
}

/// One dot of a glyph: a `scale`×`scale` square at (x, y), clipped to the image.
fn dot(img: &mut RgbaImage, x: u32, y: u32, scale: u32, colour: [u8; 4]) {
    for py in y..(y + scale).min(img.height()) {
        for px in x..(x + scale).min(img.width()) {
            img.put_pixel(px, py, Rgba(colour));
        }
    }
}

/// Draw `text` at (x, y) with `scale`-pixel dots; characters without a glyph are skipped.
pub fn stamp(img: &mut RgbaImage, text: &str, x: u32, y: u32, scale: u32, colour: [u8; 4]) {
    let mut cx = x;
    for c in text.chars() {
        let Some(g) = glyph(c) else { continue };
        for (row, bits) in g.iter().enumerate() {
            for col in (0..3u32).filter(|col| bits >> (2 - col) & 1 == 1) {
                dot(img, cx + col * scale, y + row as u32 * scale, scale, colour);
            }
        }
        cx += 4 * scale;
    }
}

/// The sheet: `cols` thumbnails a row, each `thumb_w` wide (height by the frames' aspect).
pub fn contact_sheet(frames: &[SheetFrame], cols: u32, thumb_w: u32) -> RgbaImage {
    let cols = cols.max(1);
    let Some(first) = frames.first() else {
        return RgbaImage::from_pixel(thumb_w.max(1), 1, Rgba([0, 0, 0, 255]));
    };
    let aspect = first.image.height() as f64 / first.image.width().max(1) as f64;
    let th = ((thumb_w as f64 * aspect).round() as u32).max(1);
    let gap = 4;
    let rows = (frames.len() as u32).div_ceil(cols);
    let mut sheet = RgbaImage::from_pixel(
        cols * (thumb_w + gap) + gap,
        rows * (th + gap) + gap,
        Rgba([24, 24, 28, 255]),
    );
    for (i, f) in frames.iter().enumerate() {
        let (c, r) = (i as u32 % cols, i as u32 / cols);
        let (x, y) = (gap + c * (thumb_w + gap), gap + r * (th + gap));
        let t = imageops::resize(&f.image, thumb_w, th, imageops::FilterType::Triangle);
        imageops::overlay(&mut sheet, &t, x as i64, y as i64);
        if f.in_contact {
            for k in 0..3 {
                for px in x..x + thumb_w {
                    sheet.put_pixel(px, y + k, Rgba([230, 30, 30, 255]));
                    sheet.put_pixel(px, y + th - 1 - k, Rgba([230, 30, 30, 255]));
                }
                for py in y..y + th {
                    sheet.put_pixel(x + k, py, Rgba([230, 30, 30, 255]));
                    sheet.put_pixel(x + thumb_w - 1 - k, py, Rgba([230, 30, 30, 255]));
                }
            }
        }
        let label = format!("{:.2} s", f.t_s);
        let scale = (thumb_w / 80).max(1);
        for (dx, dy, col) in [(1, 1, [0, 0, 0, 255]), (0, 0, [255, 255, 255, 255])] {
            stamp(&mut sheet, &label, x + 5 + dx, y + 5 + dy, scale, col);
        }
    }
    sheet
}

/// Draw `text` with the 8×8 bitmap font (font8x8's basic Latin), `scale` pixels a dot;
/// characters it lacks are skipped.
pub fn caption(img: &mut RgbaImage, text: &str, x: u32, y: u32, scale: u32, colour: [u8; 4]) {
    use font8x8::UnicodeFonts;
    let mut cx = x;
    for c in text.chars() {
        if let Some(g) = font8x8::BASIC_FONTS.get(c) {
            for (row, bits) in g.iter().enumerate() {
                for col in (0..8u32).filter(|col| bits >> col & 1 == 1) {
                    dot(img, cx + col * scale, y + row as u32 * scale, scale, colour);
                }
            }
        }
        cx += 8 * scale;
    }
}

/// `text` cut into lines of at most `width` characters at spaces (a word longer than a line
/// stays whole).
pub fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split(' ') {
        match lines.last_mut() {
            Some(l) if l.chars().count() + 1 + word.chars().count() <= width => {
                l.push(' ');
                l.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

/// A grid of pictures, `cols` a row, each with its caption (up to two lines) in a band above it.
pub fn captioned_grid(pictures: &[(String, RgbaImage)], cols: u32) -> RgbaImage {
    let cols = cols.max(1);
    let Some((_, first)) = pictures.first() else {
        return RgbaImage::from_pixel(1, 1, Rgba([0, 0, 0, 255]));
    };
    let (w, h) = first.dimensions();
    let (gap, scale) = (6, (w / 320).max(1));
    // two lines of caption: a long one wraps rather than shrinks to unreadable
    let band = 2 * 8 * scale + 12;
    let rows = (pictures.len() as u32).div_ceil(cols);
    let mut grid = RgbaImage::from_pixel(
        cols * (w + gap) + gap,
        rows * (h + band + gap) + gap,
        Rgba([20, 20, 24, 255]),
    );
    let per_line = (w.saturating_sub(8) / (8 * scale)).max(1) as usize;
    for (i, (text, img)) in pictures.iter().enumerate() {
        let (c, r) = (i as u32 % cols, i as u32 / cols);
        let (x, y) = (gap + c * (w + gap), gap + r * (h + band + gap));
        let lines = wrap(text, per_line);
        // as large as the longest line fits the picture's width, at most `scale`
        let longest = lines
            .iter()
            .map(|l| l.chars().count())
            .max()
            .unwrap_or(1)
            .max(1);
        let fit = (w.saturating_sub(8) / (8 * longest as u32)).clamp(1, scale);
        for (k, line) in lines.iter().take(2).enumerate() {
            let ly = y + 4 + k as u32 * (8 * scale + 4);
            caption(&mut grid, line, x + 4, ly, fit, [235, 235, 235, 255]);
        }
        let fitted = if img.dimensions() == (w, h) {
            img.clone()
        } else {
            imageops::resize(img, w, h, imageops::FilterType::Triangle)
        };
        imageops::overlay(&mut grid, &fitted, x as i64, (y + band) as i64);
    }
    grid
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_font_reads_as_drawn() {
        assert_eq!(glyph('0'), Some([7, 5, 5, 5, 7]));
        assert_eq!(glyph('1'), Some([2, 6, 2, 2, 7]));
        assert_eq!(glyph('4'), Some([5, 5, 7, 1, 1]));
        assert_eq!(glyph('.'), Some([0, 0, 0, 0, 2]));
        assert_eq!(glyph('s'), Some([0, 3, 6, 1, 6]));
        assert_eq!(glyph(' '), Some([0; 5]));
        assert_eq!(glyph('x'), None);
        // every row holds a glyph of three and a space for each character
        assert!(FONT.iter().all(|r| r.len() == 4 * CHARS.len() - 1));
    }

    #[test]
    fn a_sheet_has_one_thumbnail_a_frame_with_stamps_and_red_frames() {
        let frames: Vec<SheetFrame> = (0..5)
            .map(|i| SheetFrame {
                t_s: i as f64 * 0.5,
                image: RgbaImage::from_pixel(64, 48, Rgba([0, 0, 120, 255])),
                in_contact: i == 3,
            })
            .collect();
        let s = contact_sheet(&frames, 3, 160);
        // 3 columns, 2 rows of 160×120 with 4-pixel gaps
        assert_eq!(s.dimensions(), (3 * 164 + 4, 2 * 124 + 4));
        // the fourth frame (row 1, column 0) is framed in red, the first is not
        assert_eq!(s.get_pixel(4 + 80, 128).0, [230, 30, 30, 255]);
        assert_ne!(s.get_pixel(4 + 80, 4).0, [230, 30, 30, 255]);
        // the time stamp is drawn in white
        let white = s.pixels().filter(|p| p.0 == [255, 255, 255, 255]).count();
        assert!(white > 5 * 20, "{white}");
        assert_eq!(contact_sheet(&[], 3, 160).dimensions(), (160, 1));
    }

    #[test]
    fn long_captions_wrap_at_spaces_into_lines_that_fit() {
        assert_eq!(
            wrap("phantom: retroflexion, shaft (450 mm, up 180 deg)", 20),
            ["phantom:", "retroflexion, shaft", "(450 mm, up 180 deg)"]
        );
        assert_eq!(wrap("short", 20), ["short"]);
        assert_eq!(
            wrap("averyveryverylongword x", 5),
            ["averyveryverylongword", "x"]
        );
    }

    #[test]
    fn a_gallery_grid_captions_every_picture_above_it() {
        let pics: Vec<(String, RgbaImage)> = (0..3)
            .map(|i| {
                (
                    format!("view {i}"),
                    RgbaImage::from_pixel(640, 512, Rgba([0, 90, 0, 255])),
                )
            })
            .collect();
        let g = captioned_grid(&pics, 2);
        // 2 columns, 2 rows of 640×512 (the gallery's size) under a 44-pixel band of two
        // caption lines of 16-pixel letters, 6-pixel gaps
        assert_eq!(g.dimensions(), (2 * 646 + 6, 2 * (512 + 44 + 6) + 6));
        // each picture sits under its band; the captions are drawn in light grey
        assert_eq!(g.get_pixel(6 + 10, 6 + 44 + 10).0, [0, 90, 0, 255]);
        let text = g.pixels().filter(|p| p.0 == [235, 235, 235, 255]).count();
        assert!(text > 3 * 6 * 20, "{text}");
    }
}
