//! PNG figures: confusion matrices and robustness curves (plotters, bitmap backend).
//!
//! Text needs a system font. A machine without any font still gets every picture: drawing is retried
//! without text, and the caller is told so, rather than losing the figure.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::metrics::Confusion;
use crate::gesture::Gesture;

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("cannot draw {path}: {message}")]
    Draw { path: String, message: String },
    #[error("nothing to plot in {path}: {what}")]
    Empty { path: String, what: &'static str },
}

/// Whether the picture carries its labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Drawn {
    WithText,
    /// No usable font was found; the picture has no labels.
    WithoutText,
}

/// One line of a robustness curve: a name and `(x, y)` points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

fn draw_err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Try with text first; when that fails (no font), draw the same picture without any.
fn with_text_fallback(
    path: &Path,
    mut draw: impl FnMut(bool) -> Result<(), String>,
) -> Result<Drawn, PlotError> {
    match draw(true) {
        Ok(()) => Ok(Drawn::WithText),
        Err(first) => match draw(false) {
            Ok(()) => Ok(Drawn::WithoutText),
            Err(second) => Err(draw_err(path, format!("{second} (with text: {first})"))),
        },
    }
}

/// Cell colour for a share in 0..=1: white to dark blue, like the paper's figures.
fn shade(share: f64) -> RGBColor {
    let s = share.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * s).round() as u8;
    RGBColor(lerp(247.0, 8.0), lerp(251.0, 48.0), lerp(255.0, 107.0))
}

/// A confusion matrix as a heat map: rows true class, columns predicted, colour = share of the row
/// (recall), each cell annotated with its count. `None` appears only when it occurs.
pub fn confusion_png(confusion: &Confusion, title: &str, path: &Path) -> Result<Drawn, PlotError> {
    let classes: Vec<Gesture> = Gesture::ALL
        .into_iter()
        .filter(|g| *g != Gesture::None || confusion.support(*g) > 0 || confusion.predicted(*g) > 0)
        .collect();
    if confusion.total() == 0 {
        return Err(PlotError::Empty {
            path: path.display().to_string(),
            what: "no clips were classified",
        });
    }
    let n = classes.len() as i32;
    let (cell, left, top) = (56i32, 110i32, 60i32);
    let width = (left + n * cell + 20) as u32;
    let height = (top + n * cell + 110) as u32;
    with_text_fallback(path, |text| {
        let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let font = |size: i32| ("sans-serif", size).into_font();
        if text {
            root.draw(&Text::new(title.to_string(), (10, 12), font(20)))
                .map_err(|e| e.to_string())?;
        }
        for (r, truth) in classes.iter().enumerate() {
            let support = confusion.support(*truth);
            for (c, pred) in classes.iter().enumerate() {
                let count = confusion.count(*truth, *pred);
                let share = if support == 0 {
                    0.0
                } else {
                    count as f64 / support as f64
                };
                let (x0, y0) = (left + c as i32 * cell, top + r as i32 * cell);
                root.draw(&Rectangle::new(
                    [(x0, y0), (x0 + cell, y0 + cell)],
                    shade(share).filled(),
                ))
                .map_err(|e| e.to_string())?;
                root.draw(&Rectangle::new(
                    [(x0, y0), (x0 + cell, y0 + cell)],
                    RGBColor(200, 200, 200),
                ))
                .map_err(|e| e.to_string())?;
                if text && count > 0 {
                    let colour = if share > 0.5 { WHITE } else { BLACK };
                    let style = font(14).color(&colour).pos(Pos::new(HPos::Center, VPos::Center));
                    root.draw(&Text::new(
                        count.to_string(),
                        (x0 + cell / 2, y0 + cell / 2),
                        style,
                    ))
                    .map_err(|e| e.to_string())?;
                }
            }
            if text {
                let style = font(13).color(&BLACK).pos(Pos::new(HPos::Right, VPos::Center));
                root.draw(&Text::new(
                    truth.name(),
                    (left - 6, top + r as i32 * cell + cell / 2),
                    style,
                ))
                .map_err(|e| e.to_string())?;
            }
        }
        if text {
            for (c, pred) in classes.iter().enumerate() {
                let style = font(13)
                    .transform(FontTransform::Rotate90)
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Left, VPos::Center));
                root.draw(&Text::new(
                    pred.name(),
                    (left + c as i32 * cell + cell / 2, top + n * cell + 6),
                    style,
                ))
                .map_err(|e| e.to_string())?;
            }
            let style = font(14).color(&BLACK).pos(Pos::new(HPos::Center, VPos::Top));
            root.draw(&Text::new(
                "predicted (columns)  /  true (rows); colour = share of the row",
                ((left + n * cell / 2), (height as i32 - 22)),
                style,
            ))
            .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())
    })
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Lines of `y` (0..1) against `x`, one per series, with a legend.
pub fn curves_png(
    series: &[Series],
    title: &str,
    x_label: &str,
    y_label: &str,
    path: &Path,
) -> Result<Drawn, PlotError> {
    let xs: Vec<f64> = series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).collect();
    if xs.is_empty() {
        return Err(PlotError::Empty {
            path: path.display().to_string(),
            what: "no points",
        });
    }
    let x_min = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let mut x_max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if x_max <= x_min {
        x_max = x_min + 1.0;
    }
    with_text_fallback(path, |text| {
        let root = BitMapBackend::new(path, (760, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut builder = ChartBuilder::on(&root);
        builder.margin(16);
        if text {
            builder
                .caption(title, ("sans-serif", 20))
                .x_label_area_size(44)
                .y_label_area_size(56);
        }
        let mut chart = builder
            .build_cartesian_2d(x_min..x_max, 0.0f64..1.0)
            .map_err(|e| e.to_string())?;
        let mut mesh = chart.configure_mesh();
        if text {
            mesh.x_desc(x_label).y_desc(y_label);
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(|e| e.to_string())?;
        for (i, s) in series.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            let drawn = chart
                .draw_series(LineSeries::new(s.points.iter().copied(), colour.stroke_width(2)))
                .map_err(|e| e.to_string())?;
            if text {
                drawn.label(s.name.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            }
            chart
                .draw_series(s.points.iter().map(|p| Circle::new(*p, 3, colour.filled())))
                .map_err(|e| e.to_string())?;
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::LowerLeft)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())
    })
}
