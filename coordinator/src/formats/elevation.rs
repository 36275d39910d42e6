//! Elevation maps: an ESRI ASCII grid (its header gives the origin, the cell size and NODATA),
//! a 16-bit (or 8-bit) grayscale PNG or PGM image with the scale the scenario gives, or rows
//! inline in the scenario, read into a [`GridSpec`]; and an ASCII grid written from one. Every
//! format lists rows from the north (highest y) down, as grids and images do; a `GridSpec`
//! holds them from the south up. Every bad file is an error naming it and the line or pixel.

use selfplan_sim::GridSpec;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The most samples a map may hold (a 20 m x 20 m map of 1 cm cells).
pub const MAX_SAMPLES: usize = 4_000_000;

/// Why an elevation map cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("{path}: line {line}: {message}")]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("{path}: pixel ({x}, {y}): {message}")]
    Pixel {
        path: PathBuf,
        x: usize,
        y: usize,
        message: String,
    },
}

/// How an image's gray levels become a map: a level `v` is `z_offset + z_scale * v` metres at
/// the cell of its pixel; `origin` is the south-west corner of the image's bottom-left pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageScale {
    pub cell: f64,
    pub origin: [f64; 2],
    pub z_scale: f64,
    pub z_offset: f64,
}

fn file_err(path: &Path, message: impl Into<String>) -> MapError {
    MapError::File {
        path: path.into(),
        message: message.into(),
    }
}

/// A grid from rows listed north first, checked: every row as long, at least 2 x 2 samples,
/// finite heights (NaN: no data).
pub fn grid_from_rows(
    rows_north_first: Vec<Vec<f64>>,
    cell: f64,
    origin: [f64; 2],
    path: &Path,
) -> Result<GridSpec, MapError> {
    let rows = rows_north_first.len();
    let cols = rows_north_first.first().map_or(0, Vec::len);
    if rows < 2 || cols < 2 {
        return Err(file_err(
            path,
            format!("{cols} x {rows} samples: a map needs at least 2 x 2"),
        ));
    }
    if rows.saturating_mul(cols) > MAX_SAMPLES {
        return Err(file_err(
            path,
            format!("{cols} x {rows} samples: at most {MAX_SAMPLES}"),
        ));
    }
    if !(cell.is_finite() && cell > 0.0 && cell <= 100.0) {
        return Err(file_err(
            path,
            format!("cell size {cell}: must be within (0, 100] m"),
        ));
    }
    if origin.iter().any(|o| !o.is_finite() || o.abs() > 1e4) {
        return Err(file_err(
            path,
            format!("origin {origin:?}: must be within 10 km"),
        ));
    }
    let mut heights = Vec::with_capacity(rows * cols);
    for (k, row) in rows_north_first.iter().enumerate().rev() {
        if row.len() != cols {
            return Err(file_err(
                path,
                format!(
                    "row {} has {} values, the first has {cols}",
                    k + 1,
                    row.len()
                ),
            ));
        }
        if let Some(h) = row.iter().find(|h| h.is_infinite() || h.abs() > 1e4) {
            return Err(file_err(
                path,
                format!("row {}: height {h} beyond 10 km", k + 1),
            ));
        }
        heights.extend_from_slice(row);
    }
    if heights.iter().all(|h| h.is_nan()) {
        return Err(file_err(path, "no sample has data"));
    }
    Ok(GridSpec {
        origin,
        cell,
        cols,
        rows,
        heights,
    })
}

/// Reads an ESRI ASCII grid: `ncols`, `nrows`, `xllcorner` or `xllcenter`, `yllcorner` or
/// `yllcenter`, `cellsize` and optionally `NODATA_value` (any case), then `nrows` lines of
/// `ncols` heights from the north down.
pub fn parse_ascii_grid(text: &str, path: &Path) -> Result<GridSpec, MapError> {
    let line_err = |line: usize, message: String| MapError::Line {
        path: path.into(),
        line,
        message,
    };
    let mut header: Vec<(String, f64)> = Vec::new();
    let mut lines = text.lines().enumerate().peekable();
    while let Some((n, l)) = lines.peek().copied() {
        let mut it = l.split_whitespace();
        let Some(key) = it.next() else {
            lines.next();
            continue;
        };
        if key.parse::<f64>().is_ok() || key.eq_ignore_ascii_case("nan") {
            break;
        }
        let key = key.to_ascii_lowercase();
        let known = [
            "ncols",
            "nrows",
            "xllcorner",
            "xllcenter",
            "yllcorner",
            "yllcenter",
            "cellsize",
            "nodata_value",
        ];
        if !known.contains(&key.as_str()) {
            return Err(line_err(
                n + 1,
                format!("unknown header key {key:?} (known: {})", known.join(", ")),
            ));
        }
        let value = it
            .next()
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .ok_or_else(|| line_err(n + 1, format!("{key}: needs a finite number")))?;
        if header.iter().any(|(k, _)| *k == key) {
            return Err(line_err(n + 1, format!("{key} given twice")));
        }
        header.push((key, value));
        lines.next();
    }
    let get = |k: &str| header.iter().find(|(h, _)| h == k).map(|(_, v)| *v);
    let count = |k: &str| -> Result<usize, MapError> {
        let v = get(k).ok_or_else(|| file_err(path, format!("the header has no {k}")))?;
        if v.fract() != 0.0 || !(2.0..=1e7).contains(&v) {
            return Err(file_err(
                path,
                format!("{k} = {v}: must be a whole number of at least 2"),
            ));
        }
        Ok(v as usize)
    };
    let (cols, rows) = (count("ncols")?, count("nrows")?);
    let cell = get("cellsize").ok_or_else(|| file_err(path, "the header has no cellsize"))?;
    let corner = |c: &str, m: &str| -> Result<f64, MapError> {
        match (get(c), get(m)) {
            (Some(v), None) => Ok(v),
            (None, Some(v)) => Ok(v - cell / 2.0),
            (Some(_), Some(_)) => Err(file_err(path, format!("the header gives both {c} and {m}"))),
            (None, None) => Err(file_err(path, format!("the header has no {c} (or {m})"))),
        }
    };
    let origin = [
        corner("xllcorner", "xllcenter")?,
        corner("yllcorner", "yllcenter")?,
    ];
    let nodata = get("nodata_value");
    let mut out = Vec::with_capacity(rows);
    for (n, l) in lines {
        if l.trim().is_empty() {
            continue;
        }
        if out.len() == rows {
            return Err(line_err(
                n + 1,
                format!("more rows than the header's nrows = {rows}"),
            ));
        }
        let mut row = Vec::with_capacity(cols);
        for tok in l.split_whitespace() {
            let v: f64 = tok
                .parse()
                .map_err(|_| line_err(n + 1, format!("{tok:?} is not a number")))?;
            row.push(if Some(v) == nodata { f64::NAN } else { v });
        }
        if row.len() != cols {
            return Err(line_err(
                n + 1,
                format!(
                    "row {} has {} values, the header says ncols = {cols}",
                    out.len() + 1,
                    row.len()
                ),
            ));
        }
        out.push(row);
    }
    if out.len() != rows {
        return Err(file_err(
            path,
            format!("{} rows, the header says nrows = {rows}", out.len()),
        ));
    }
    grid_from_rows(out, cell, origin, path)
}

/// Writes a grid as an ESRI ASCII grid (heights to 0.1 mm, NODATA -9999).
pub fn write_ascii_grid(g: &GridSpec) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "ncols {}\nnrows {}\nxllcorner {}\nyllcorner {}\ncellsize {}\nNODATA_value -9999",
        g.cols, g.rows, g.origin[0], g.origin[1], g.cell
    );
    for row in (0..g.rows).rev() {
        let line: Vec<String> = (0..g.cols)
            .map(|c| {
                let h = g.at(c, row);
                if h.is_nan() {
                    "-9999".into()
                } else {
                    format!("{h:.4}")
                }
            })
            .collect();
        s.push_str(&line.join(" "));
        s.push('\n');
    }
    s
}

/// Reads a grayscale image (PNG by its signature, else PGM `P2` or `P5`) scaled as `scale` says.
pub fn parse_image(bytes: &[u8], path: &Path, scale: ImageScale) -> Result<GridSpec, MapError> {
    let (w, h, levels) = if bytes.starts_with(b"\x89PNG") {
        read_png(bytes, path)?
    } else if bytes.starts_with(b"P2") || bytes.starts_with(b"P5") {
        read_pgm(bytes, path)?
    } else {
        return Err(file_err(
            path,
            "neither a PNG nor a PGM (P2/P5) image; an ESRI ASCII grid must end in .asc",
        ));
    };
    if !(scale.z_scale.is_finite() && scale.z_offset.is_finite()) {
        return Err(file_err(path, "z_scale and z_offset must be finite"));
    }
    let rows = (0..h)
        .map(|y| {
            (0..w)
                .map(|x| scale.z_offset + scale.z_scale * f64::from(levels[y * w + x]))
                .collect()
        })
        .collect();
    grid_from_rows(rows, scale.cell, scale.origin, path)
}

fn read_png(bytes: &[u8], path: &Path) -> Result<(usize, usize, Vec<u16>), MapError> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut reader = dec
        .read_info()
        .map_err(|e| file_err(path, format!("not a readable PNG: {e}")))?;
    let info = reader.info();
    let (w, h) = (info.width as usize, info.height as usize);
    if info.color_type != png::ColorType::Grayscale {
        return Err(file_err(
            path,
            format!("a {:?} PNG: an elevation map is grayscale", info.color_type),
        ));
    }
    let depth = info.bit_depth;
    if w.saturating_mul(h) > MAX_SAMPLES {
        return Err(file_err(
            path,
            format!("{w} x {h} pixels: at most {MAX_SAMPLES}"),
        ));
    }
    let mut buf = vec![0; reader.output_buffer_size()];
    let frame = reader
        .next_frame(&mut buf)
        .map_err(|e| file_err(path, format!("not a readable PNG: {e}")))?;
    let data = &buf[..frame.buffer_size()];
    let levels = match depth {
        png::BitDepth::Sixteen => data
            .chunks_exact(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]))
            .collect(),
        png::BitDepth::Eight => data.iter().map(|&b| u16::from(b)).collect(),
        other => {
            return Err(file_err(
                path,
                format!("{other:?}-bit gray: an elevation map is 8 or 16 bits"),
            ));
        }
    };
    Ok((w, h, levels))
}

fn read_pgm(bytes: &[u8], path: &Path) -> Result<(usize, usize, Vec<u16>), MapError> {
    // The header: magic, width, height, maxval, separated by whitespace and comments.
    let mut pos = 2;
    let mut fields = [0usize; 3];
    for f in &mut fields {
        loop {
            while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            if pos < bytes.len() && bytes[pos] == b'#' {
                while pos < bytes.len() && bytes[pos] != b'\n' {
                    pos += 1;
                }
            } else {
                break;
            }
        }
        let start = pos;
        while pos < bytes.len() && bytes[pos].is_ascii_digit() {
            pos += 1;
        }
        *f = std::str::from_utf8(&bytes[start..pos])
            .ok()
            .and_then(|t| t.parse().ok())
            .ok_or_else(|| file_err(path, "a PGM header needs width, height and maxval"))?;
    }
    let [w, h, max] = fields;
    if !(1..=65535).contains(&max) {
        return Err(file_err(
            path,
            format!("maxval {max}: must be within 1..=65535"),
        ));
    }
    if w.saturating_mul(h) > MAX_SAMPLES {
        return Err(file_err(
            path,
            format!("{w} x {h} pixels: at most {MAX_SAMPLES}"),
        ));
    }
    pos += 1; // the one whitespace after maxval
    let px = |i: usize| (i % w.max(1), i / w.max(1));
    let mut levels = Vec::with_capacity(w * h);
    if bytes.starts_with(b"P5") {
        let size = if max > 255 { 2 } else { 1 };
        let data = bytes.get(pos..).unwrap_or(&[]);
        if data.len() < w * h * size {
            let (x, y) = px(data.len() / size);
            return Err(MapError::Pixel {
                path: path.into(),
                x,
                y,
                message: format!("the file ends: {w} x {h} pixels expected"),
            });
        }
        for i in 0..w * h {
            let v = if size == 2 {
                u16::from_be_bytes([data[2 * i], data[2 * i + 1]])
            } else {
                u16::from(data[i])
            };
            levels.push(v);
        }
    } else {
        let text = std::str::from_utf8(bytes.get(pos..).unwrap_or(&[]))
            .map_err(|_| file_err(path, "a P2 image's pixels are text"))?;
        for tok in text.split_whitespace() {
            let (x, y) = px(levels.len());
            let v: u16 = tok.parse().map_err(|_| MapError::Pixel {
                path: path.into(),
                x,
                y,
                message: format!("{tok:?} is not a gray level"),
            })?;
            levels.push(v);
        }
        if levels.len() != w * h {
            let (x, y) = px(levels.len());
            return Err(MapError::Pixel {
                path: path.into(),
                x,
                y,
                message: format!("{} gray levels, {w} x {h} expected", levels.len()),
            });
        }
    }
    if let Some(i) = levels.iter().position(|&v| usize::from(v) > max) {
        let (x, y) = px(i);
        return Err(MapError::Pixel {
            path: path.into(),
            x,
            y,
            message: format!("level {} above maxval {max}", levels[i]),
        });
    }
    Ok((w, h, levels))
}

#[cfg(test)]
mod tests {
    use super::*;

    const GRID: &str = "ncols 3\nnrows 2\nxllcorner 1.0\nyllcorner -0.5\ncellsize 0.5\nNODATA_value -9999\n1 2 3\n4 -9999 6\n";

    #[test]
    fn an_ascii_grid_is_read_south_up() {
        let g = parse_ascii_grid(GRID, Path::new("m.asc")).unwrap();
        assert_eq!((g.cols, g.rows, g.cell, g.origin), (3, 2, 0.5, [1.0, -0.5]));
        // The file's last row is the southmost: row 0.
        assert_eq!(g.at(0, 0), 4.0);
        assert!(g.at(1, 0).is_nan());
        assert_eq!(g.at(2, 1), 3.0);
        let again = parse_ascii_grid(&write_ascii_grid(&g), Path::new("m.asc")).unwrap();
        assert_eq!(again.origin, g.origin);
        assert_eq!(again.at(2, 1), 3.0);
        assert!(again.at(1, 0).is_nan());
    }

    #[test]
    fn a_bad_grid_names_the_file_and_the_line() {
        let short = GRID.replace("1 2 3", "1 2");
        let e = parse_ascii_grid(&short, Path::new("bad.asc"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad.asc: line 7") && e.contains("ncols = 3"),
            "{e}"
        );
        let e = parse_ascii_grid(&GRID.replace("nrows 2", "nrows 3"), Path::new("b.asc"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("nrows = 3"), "{e}");
        let e = parse_ascii_grid(&GRID.replace("4 -9999", "4 x"), Path::new("b.asc"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 8") && e.contains("\"x\""), "{e}");
        let e = parse_ascii_grid(&GRID.replace("cellsize 0.5\n", ""), Path::new("b.asc"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("cellsize"), "{e}");
    }

    #[test]
    fn a_pgm_is_scaled_and_a_bad_one_names_the_pixel() {
        let scale = ImageScale {
            cell: 0.1,
            origin: [0.0, 0.0],
            z_scale: 0.001,
            z_offset: -0.5,
        };
        let g = parse_image(
            b"P2\n# a map\n2 2\n1000\n0 1000\n500 250\n",
            Path::new("m.pgm"),
            scale,
        )
        .unwrap();
        assert_eq!(g.at(0, 1), -0.5);
        assert_eq!(g.at(1, 1), 0.5);
        assert_eq!(g.at(1, 0), -0.25);
        let e = parse_image(
            b"P2\n2 2\n1000\n0 1000\n2000 250\n",
            Path::new("m.pgm"),
            scale,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("pixel (0, 1)"), "{e}");
        let mut p5 = b"P5\n2 2\n65535\n".to_vec();
        p5.extend_from_slice(&[0, 1, 0, 2, 0, 3]);
        let e = parse_image(&p5, Path::new("m.pgm"), scale)
            .unwrap_err()
            .to_string();
        assert!(e.contains("pixel (1, 1)") && e.contains("ends"), "{e}");
    }

    #[test]
    fn a_sixteen_bit_png_is_read() {
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, 2, 2);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Sixteen);
            let mut w = enc.write_header().unwrap();
            w.write_image_data(&[0, 0, 0x01, 0x00, 0xff, 0xff, 0, 10])
                .unwrap();
        }
        let scale = ImageScale {
            cell: 0.5,
            origin: [0.0, 0.0],
            z_scale: 0.001,
            z_offset: 0.0,
        };
        let g = parse_image(&bytes, Path::new("m.png"), scale).unwrap();
        // The image's top row is the north: row 1.
        assert_eq!(g.at(1, 1), 0.256);
        assert_eq!(g.at(0, 0), 65.535);
        assert_eq!(g.at(1, 0), 0.01);
    }
}
