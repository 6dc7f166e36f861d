//! Plots with plotters, each written as PNG and SVG: trajectories against ground truth (the paper's
//! Fig. 5), depth maps side by side (Fig. 3 and 4) and training curves.
//!
//! Text: plotters' `ab_glyph` backend has no system font lookup, so the DejaVu Sans Mono font
//! (Bitstream Vera licence, `DejaVuSansMono.LICENSE` beside this file, from Debian's
//! `fonts-dejavu-core`) is embedded in the binary and registered once as "sans-serif".

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The embedded font file.
const FONT: &[u8] = include_bytes!("DejaVuSansMono.ttf");
/// Font family name the plots use.
const FAMILY: &str = "sans-serif";
/// Plot size in pixels.
const PLOT_SIZE: (u32, u32) = (900, 700);
/// Line colours of successive series.
const PALETTE: [RGBColor; 12] = [
    RGBColor(213, 94, 0),
    RGBColor(0, 114, 178),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
    RGBColor(120, 120, 120),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(188, 189, 34),
    RGBColor(214, 39, 40),
];

fn ensure_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the embedded plot font could not be registered"))
    }
}

/// A named poly-line.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
}

fn bounds(series: &[Series], equal_aspect: bool) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(a, b) in &s.points {
            if a.is_finite() && b.is_finite() {
                x = (x.0.min(a), x.1.max(a));
                y = (y.0.min(b), y.1.max(b));
            }
        }
    }
    if !x.0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    let pad = |r: (f64, f64)| {
        let w = (r.1 - r.0).max(1e-6);
        (r.0 - 0.05 * w, r.1 + 0.05 * w)
    };
    let (mut x, mut y) = (pad(x), pad(y));
    if equal_aspect {
        let (wx, wy) = (x.1 - x.0, y.1 - y.0);
        let aspect = PLOT_SIZE.0 as f64 / PLOT_SIZE.1 as f64;
        if wx / wy < aspect {
            let c = 0.5 * (x.0 + x.1);
            let h = 0.5 * wy * aspect;
            x = (c - h, c + h);
        } else {
            let c = 0.5 * (y.0 + y.1);
            let h = 0.5 * wx / aspect;
            y = (c - h, c + h);
        }
    }
    (x, y)
}

fn draw_lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
    equal_aspect: bool,
    log_y: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let transformed: Vec<Series> = if log_y {
        series
            .iter()
            .map(|s| Series {
                name: s.name.clone(),
                points: s
                    .points
                    .iter()
                    .filter(|p| p.1 > 0.0)
                    .map(|&(a, b)| (a, b.log10()))
                    .collect(),
            })
            .collect()
    } else {
        series.to_vec()
    };
    let ((x0, x1), (y0, y1)) = bounds(&transformed, equal_aspect);
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FAMILY, 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e:?}"))?;
    let ylabel = if log_y {
        format!("log10 {ylabel}")
    } else {
        ylabel.to_string()
    };
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .label_style((FAMILY, 14))
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    for (i, s) in transformed.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                colour.stroke_width(2),
            ))
            .map_err(|e| anyhow!("{e:?}"))?
            .label(s.name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        if let Some(&first) = s.points.first() {
            chart
                .draw_series(std::iter::once(Circle::new(first, 4, colour.filled())))
                .map_err(|e| anyhow!("{e:?}"))?;
        }
    }
    chart
        .configure_series_labels()
        .label_font((FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    root.present().map_err(|e| anyhow!("{e:?}"))?;
    Ok(())
}

/// Writes `stem.png` and `stem.svg` of a line plot.
pub fn line_plot(
    stem: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
    equal_aspect: bool,
    log_y: bool,
) -> Result<()> {
    ensure_font()?;
    if let Some(dir) = stem.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    {
        let root = BitMapBackend::new(&png, PLOT_SIZE).into_drawing_area();
        draw_lines(&root, title, xlabel, ylabel, series, equal_aspect, log_y)
            .with_context(|| format!("drawing {}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, PLOT_SIZE).into_drawing_area();
        draw_lines(&root, title, xlabel, ylabel, series, equal_aspect, log_y)
            .with_context(|| format!("drawing {}", svg.display()))?;
    }
    Ok(())
}

/// `pred` multiplied by the least-squares factor `s = sum(gt . pred) / sum(pred . pred)` onto `gt`
/// (same frames, both relative to frame 0): monocular trajectories have no metric scale.
pub fn scale_to(pred: &[[f64; 3]], gt: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let (mut num, mut den) = (0.0, 0.0);
    for (p, g) in pred.iter().zip(gt) {
        num += p[0] * g[0] + p[1] * g[1] + p[2] * g[2];
        den += p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
    }
    let s = if den > 0.0 { num / den } else { 1.0 };
    pred.iter()
        .map(|p| [s * p[0], s * p[1], s * p[2]])
        .collect()
}

/// Top view (x right, z forward) of predicted trajectories against ground truth, like Fig. 5.
/// Positions are camera centres in the first frame's coordinates; each prediction is multiplied by
/// its least-squares scale onto the ground truth ([`scale_to`]), nothing else is aligned.
pub fn trajectory_plot(
    stem: &Path,
    title: &str,
    gt: &[[f64; 3]],
    preds: &[(String, Vec<[f64; 3]>)],
) -> Result<()> {
    let mut series = vec![Series {
        name: "ground truth".into(),
        points: gt.iter().map(|p| (p[0], p[2])).collect(),
    }];
    for (name, p) in preds {
        let p = scale_to(p, gt);
        series.push(Series {
            name: name.clone(),
            points: p.iter().map(|q| (q[0], q[2])).collect(),
        });
    }
    line_plot(stem, title, "x (m)", "z (m)", &series, true, false)
}

/// Training curves from `log.jsonl` objects: one series per key in `keys` found in step lines.
pub fn training_curves(
    stem: &Path,
    title: &str,
    log: &[serde_json::Value],
    keys: &[&str],
) -> Result<()> {
    let mut series = Vec::new();
    for key in keys {
        let points: Vec<(f64, f64)> = log
            .iter()
            .filter_map(|v| {
                Some((
                    v.get("step")?.as_f64()?,
                    v.get("losses")?.get(*key)?.as_f64()?,
                ))
            })
            .collect();
        if !points.is_empty() {
            series.push(Series {
                name: (*key).to_string(),
                points,
            });
        }
    }
    if series.is_empty() {
        return Err(anyhow!("no loss values for {keys:?} in the log"));
    }
    line_plot(stem, title, "step", "loss", &series, false, true)
}

/// An RGB image, row-major `h * w * 3` bytes.
#[derive(Debug, Clone)]
pub struct Rgb {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixels.
    pub data: Vec<u8>,
}

/// Maps `values` (row-major, `w * h`) to colours with the magma-like ramp used for inverse depth;
/// non-finite or non-positive values are black. `lo..hi` is the value range.
pub fn colour_map(values: &[f32], width: u32, height: u32, lo: f32, hi: f32) -> Rgb {
    // A compact five-stop ramp (dark purple -> orange -> light yellow).
    const STOPS: [[f32; 3]; 5] = [
        [0.0, 0.0, 0.02],
        [0.32, 0.07, 0.50],
        [0.72, 0.21, 0.47],
        [0.99, 0.55, 0.24],
        [0.99, 0.99, 0.75],
    ];
    let mut data = Vec::with_capacity(values.len() * 3);
    let span = (hi - lo).max(1e-12);
    for &v in values {
        if !v.is_finite() || v <= 0.0 {
            data.extend_from_slice(&[0, 0, 0]);
            continue;
        }
        let t = ((v - lo) / span).clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
        let i = (t.floor() as usize).min(STOPS.len() - 2);
        let f = t - i as f32;
        for (a, b) in STOPS[i].iter().zip(&STOPS[i + 1]) {
            data.push(((a * (1.0 - f) + b * f) * 255.0).round() as u8);
        }
    }
    Rgb {
        width,
        height,
        data,
    }
}

fn draw_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    rows: &[(String, Rgb)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let title_h = 30i32;
    let label_h = 22i32;
    root.draw(&Text::new(title.to_string(), (10, 6), (FAMILY, 20)))
        .map_err(|e| anyhow!("{e:?}"))?;
    let mut y = title_h;
    for (label, img) in rows {
        root.draw(&Text::new(label.clone(), (10, y + 3), (FAMILY, 15)))
            .map_err(|e| anyhow!("{e:?}"))?;
        y += label_h;
        let element = plotters::element::BitMapElement::with_owned_buffer(
            (10, y),
            (img.width, img.height),
            img.data.clone(),
        )
        .ok_or_else(|| {
            anyhow!(
                "panel {label}: buffer does not match {}x{}",
                img.width,
                img.height
            )
        })?;
        root.draw(&element).map_err(|e| anyhow!("{e:?}"))?;
        y += img.height as i32 + 6;
    }
    root.present().map_err(|e| anyhow!("{e:?}"))?;
    Ok(())
}

/// Smallest width a panel image is shown at (images are enlarged by an integer factor, nearest).
const PANEL_MIN_WIDTH: u32 = 600;

fn enlarge(img: &Rgb, k: u32) -> Rgb {
    if k <= 1 {
        return img.clone();
    }
    let (w, h) = (img.width * k, img.height * k);
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let o = (((y / k) * img.width + x / k) * 3) as usize;
            data.extend_from_slice(&img.data[o..o + 3]);
        }
    }
    Rgb {
        width: w,
        height: h,
        data,
    }
}

/// Writes `stem.png` and `stem.svg` with labelled images stacked vertically (Fig. 3/4 style:
/// input, ground truth and each method's depth). Small images are enlarged (nearest neighbour).
pub fn image_panels(stem: &Path, title: &str, rows: &[(String, Rgb)]) -> Result<()> {
    ensure_font()?;
    let widest = rows.iter().map(|(_, r)| r.width).max().unwrap_or(1).max(1);
    let k = PANEL_MIN_WIDTH.div_ceil(widest);
    let rows: Vec<(String, Rgb)> = rows
        .iter()
        .map(|(l, r)| (l.clone(), enlarge(r, k)))
        .collect();
    let rows = &rows[..];
    if let Some(dir) = stem.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let width = rows.iter().map(|(_, r)| r.width).max().unwrap_or(100) + 20;
    let height = 30 + rows.iter().map(|(_, r)| r.height + 28).sum::<u32>() + 10;
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    {
        let root = BitMapBackend::new(&png, (width, height)).into_drawing_area();
        draw_panels(&root, title, rows).with_context(|| format!("drawing {}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, (width, height)).into_drawing_area();
        draw_panels(&root, title, rows).with_context(|| format!("drawing {}", svg.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_png_and_svg_with_text() {
        let dir = tempfile::tempdir().unwrap();
        let gt: Vec<[f64; 3]> = (0..20).map(|i| [0.1 * i as f64, 0.0, i as f64]).collect();
        let pred: Vec<[f64; 3]> = (0..20).map(|i| [0.0, 0.0, 1.1 * i as f64]).collect();
        let stem = dir.path().join("traj_09");
        trajectory_plot(&stem, "sequence 09", &gt, &[("model".into(), pred)]).unwrap();
        let png = image::open(stem.with_extension("png")).unwrap().to_rgb8();
        assert_eq!(png.dimensions(), PLOT_SIZE);
        // Something other than white was drawn (lines, text).
        assert!(png.pixels().filter(|p| p.0 != [255, 255, 255]).count() > 1000);
        let svg = std::fs::read_to_string(stem.with_extension("svg")).unwrap();
        assert!(svg.contains("ground truth") && svg.contains("sequence 09"));

        let depth = colour_map(&[0.5f32; 32 * 16], 32, 16, 0.0, 1.0);
        assert_eq!(depth.data.len(), 32 * 16 * 3);
        let stem = dir.path().join("depth");
        image_panels(
            &stem,
            "depth",
            &[("a".into(), depth.clone()), ("b".into(), depth)],
        )
        .unwrap();
        assert!(stem.with_extension("png").is_file() && stem.with_extension("svg").is_file());
    }

    #[test]
    fn scale_to_recovers_a_uniformly_scaled_trajectory() {
        let gt: Vec<[f64; 3]> = (0..10)
            .map(|i| [0.1 * i as f64, -0.02 * i as f64, i as f64])
            .collect();
        let pred: Vec<[f64; 3]> = gt
            .iter()
            .map(|p| [p[0] / 30.0, p[1] / 30.0, p[2] / 30.0])
            .collect();
        for (a, b) in scale_to(&pred, &gt).iter().zip(&gt) {
            assert!((a[0] - b[0]).abs() + (a[1] - b[1]).abs() + (a[2] - b[2]).abs() < 1e-9);
        }
    }

    #[test]
    fn colour_map_is_monotone_in_brightness_and_black_for_invalid() {
        let v: Vec<f32> = vec![0.0, 0.1, 0.5, 0.9, f32::NAN];
        let c = colour_map(&v, 5, 1, 0.0, 1.0);
        let lum =
            |i: usize| c.data[3 * i] as u32 + c.data[3 * i + 1] as u32 + c.data[3 * i + 2] as u32;
        assert_eq!(lum(0), 0);
        assert!(lum(1) < lum(2) && lum(2) < lum(3));
        assert_eq!(lum(4), 0);
    }
}
