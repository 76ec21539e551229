//! Line plots as PNG (plotters). Text needs a TrueType font; it is read at run time from the
//! system (DejaVu Sans or Liberation Sans, or the file named by `MVC_FONT`), never bundled. With
//! no font found, plots are drawn without text and a warning says so.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Result, anyhow};
use plotters::prelude::*;

const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/Library/Fonts/Arial.ttf",
];

/// Registers a system font under "sans-serif" once; returns whether one was found.
pub fn font_available() -> bool {
    static FOUND: OnceLock<bool> = OnceLock::new();
    *FOUND.get_or_init(|| {
        let env = std::env::var("MVC_FONT").ok();
        let candidates = env
            .iter()
            .map(String::as_str)
            .chain(FONT_PATHS.iter().copied());
        for p in candidates {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        eprintln!("warning: no TrueType font found (set MVC_FONT); plots will have no text");
        false
    })
}

/// One curve of a plot.
pub struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Points `(x, y)`; non-finite points are skipped.
    pub points: Vec<(f32, f32)>,
}

/// Plots curves in panels stacked vertically (one panel per slice of `panels`), each with its
/// own y range, sharing the x axis label; writes a PNG of `width x height` pixels.
///
/// # Errors
/// If drawing or writing the file fails (naming the file).
pub fn line_panels(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[(&str, Vec<Series<'_>>)],
    size: (u32, u32),
) -> Result<()> {
    let text = font_available();
    let err = |e: String| anyhow!("{}: cannot draw plot: {e}", path.display());
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let root = if text {
        root.titled(title, ("sans-serif", 22))
            .map_err(|e| err(e.to_string()))?
    } else {
        root
    };
    let areas = root.split_evenly((panels.len().max(1), 1));
    let colors = [&BLUE, &RED, &GREEN, &MAGENTA, &CYAN, &BLACK];
    for (area, (y_label, series)) in areas.iter().zip(panels) {
        let finite = |p: &&(f32, f32)| p.0.is_finite() && p.1.is_finite();
        let all: Vec<(f32, f32)> = series
            .iter()
            .flat_map(|s| s.points.iter().filter(finite).copied())
            .collect();
        let (x0, x1) = all
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let (y0, y1) = all
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let (x0, x1) = if x0 < x1 { (x0, x1) } else { (0.0, 1.0) };
        let pad = ((y1 - y0).abs() * 0.05).max(1e-6);
        let (y0, y1) = if y0 <= y1 {
            (y0 - pad, y1 + pad)
        } else {
            (0.0, 1.0)
        };
        let mut builder = ChartBuilder::on(area);
        builder.margin(10);
        if text {
            builder.x_label_area_size(35).y_label_area_size(60);
        }
        let mut chart = builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(e.to_string()))?;
        if text {
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc(*y_label)
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(|e| err(e.to_string()))?;
        } else {
            chart
                .configure_mesh()
                .disable_x_mesh()
                .disable_y_mesh()
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
        for (s, color) in series.iter().zip(colors.iter().cycle()) {
            let c = *color;
            let drawn = chart
                .draw_series(LineSeries::new(
                    s.points.iter().filter(finite).copied(),
                    c.stroke_width(2),
                ))
                .map_err(|e| err(e.to_string()))?;
            if text {
                drawn.label(s.label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            }
        }
        if text && series.len() > 1 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Scatter plots side by side: each panel a title and point sets `(label, points, colour)`,
/// over shared axis ranges; writes a PNG of `width x height` pixels.
///
/// # Errors
/// If drawing or writing the file fails (naming the file).
#[allow(clippy::type_complexity)]
pub fn scatter_panels(
    path: &Path,
    axes: (&str, &str),
    x_range: (f32, f32),
    y_range: (f32, f32),
    panels: &[(&str, Vec<(&str, Vec<(f32, f32)>, RGBColor)>)],
    size: (u32, u32),
) -> Result<()> {
    let text = font_available();
    let err = |e: String| anyhow!("{}: cannot draw plot: {e}", path.display());
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (area, (title, sets)) in areas.iter().zip(panels) {
        let mut builder = ChartBuilder::on(area);
        builder.margin(12);
        if text {
            builder
                .caption(*title, ("sans-serif", 18))
                .x_label_area_size(35)
                .y_label_area_size(45);
        }
        let mut chart = builder
            .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
            .map_err(|e| err(e.to_string()))?;
        let mut mesh = chart.configure_mesh();
        if text {
            mesh.x_desc(axes.0)
                .y_desc(axes.1)
                .label_style(("sans-serif", 13));
        }
        mesh.draw().map_err(|e| err(e.to_string()))?;
        for (label, points, color) in sets {
            let c = *color;
            let drawn = chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 2, c.filled())))
                .map_err(|e| err(e.to_string()))?;
            if text {
                drawn
                    .label(*label)
                    .legend(move |(x, y)| Circle::new((x + 8, y), 3, c.filled()));
            }
        }
        if text {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_png() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.png");
        let s = Series {
            label: "loss",
            points: (0..50)
                .map(|i| (i as f32, (-(i as f32) / 10.0).exp()))
                .collect(),
        };
        let t = Series {
            label: "nan skipped",
            points: vec![(0.0, f32::NAN), (1.0, 0.5), (2.0, 0.4)],
        };
        line_panels(&p, "test", "iteration", &[("loss", vec![s, t])], (400, 300)).unwrap();
        let img = crate::io::read_png(&p).unwrap();
        assert_eq!((img.width, img.height), (400, 300));
    }
}
