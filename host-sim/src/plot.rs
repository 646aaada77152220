//! Line charts as PNG or SVG: learning curves, mean +- std bands, several panels per figure.
//!
//! Text is drawn with an embedded DejaVu Sans, so pictures come out the same on a machine
//! without any system fonts. Files are written atomically (rendered beside the target, renamed).

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::io::FileError;

/// A figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// The drawing backend failed.
    #[error("{0}")]
    Draw(String),
    /// The file name ends neither in `.png` nor in `.svg`.
    #[error("cannot draw {}: use a .png or .svg file name", .0.display())]
    Format(PathBuf),
    /// The file could not be written.
    #[error(transparent)]
    File(#[from] FileError),
}

const FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const FONT: &str = "sans-serif";

/// Registers the embedded font under `sans-serif` (once per process).
pub fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded file is a valid TrueType font: registration cannot fail at run time
        // unless the asset is corrupt, which the tests below would catch.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// One curve of a panel, optionally with a shaded band (e.g. mean +- std over seeds).
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// The curve, `(x, y)`, in x order. Non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
    /// Optional shaded band `(x, low, high)`, drawn under the curve in a light tint.
    pub band: Vec<(f64, f64, f64)>,
    /// Draw markers at the points instead of a line (for sparse data such as evaluations).
    pub markers: bool,
}

impl Series {
    /// A plain line from points.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            points,
            ..Self::default()
        }
    }
}

/// One panel: axes, labels and its curves.
#[derive(Clone, Debug, Default)]
pub struct Panel {
    /// Caption above the panel.
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// The curves, drawn in order with the palette below.
    pub series: Vec<Series>,
    /// Horizontal reference lines `(label, y)`, dashed (e.g. the optimal return).
    pub hlines: Vec<(String, f64)>,
    /// A fixed y axis (e.g. `0.0..1.0` for a fraction); `None` fits the data.
    pub y_range: Option<std::ops::Range<f64>>,
    /// Where the legend goes.
    pub legend: Legend,
}

/// Where a panel's legend goes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Legend {
    /// Inside the plot, upper right, in headroom added above the data so that it covers none.
    #[default]
    UpperRight,
    /// Inside the plot, lower middle (no headroom).
    LowerMiddle,
    /// No legend.
    Hidden,
}

/// A figure of panels stacked vertically.
#[derive(Clone, Debug)]
pub struct Figure {
    /// The panels, top to bottom.
    pub panels: Vec<Panel>,
    /// Width in pixels.
    pub width: u32,
    /// Height of each panel in pixels.
    pub panel_height: u32,
    /// Panels per row (filled left to right, top to bottom).
    pub columns: usize,
}

impl Figure {
    /// A figure of one panel, 900 x 500 pixels.
    pub fn single(panel: Panel) -> Self {
        Self {
            panels: vec![panel],
            width: 900,
            panel_height: 500,
            columns: 1,
        }
    }

    /// A figure of stacked panels, 900 pixels wide and 420 per panel.
    pub fn stacked(panels: Vec<Panel>) -> Self {
        Self {
            panels,
            width: 900,
            panel_height: 420,
            columns: 1,
        }
    }

    /// A figure of panels in rows of `columns`, 600 x 400 pixels per panel.
    pub fn grid(panels: Vec<Panel>, columns: usize) -> Self {
        let columns = columns.max(1);
        Self {
            panels,
            width: 600 * columns as u32,
            panel_height: 400,
            columns,
        }
    }

    fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.columns.max(1)).max(1)
    }

    /// Renders the figure to `path`; the format follows the extension (`.png` or `.svg`).
    pub fn save(&self, path: &Path) -> Result<(), PlotError> {
        let size = (self.width, self.panel_height * self.rows() as u32);
        save(self, path, size)
    }
}

/// A picture [`save`] can render on the PNG and the SVG backend.
trait Draw {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError>
    where
        DB::ErrorType: 'static;
}

impl Draw for Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(plot_err)?;
        let areas = root.split_evenly((self.rows(), self.columns.max(1)));
        for (panel, area) in self.panels.iter().zip(areas.iter()) {
            draw_panel(panel, area)?;
        }
        Ok(())
    }
}

/// Renders `picture` to `path` at `size` pixels; the format follows the extension (`.png` or
/// `.svg`). Rendered beside the target and renamed over it.
fn save(picture: &impl Draw, path: &Path, size: (u32, u32)) -> Result<(), PlotError> {
    register_fonts();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or_default()
        .to_ascii_lowercase();
    let tmp = temp_sibling(path, &ext)?;
    match ext.as_str() {
        "png" => {
            let root = BitMapBackend::new(&tmp, size).into_drawing_area();
            picture.draw(&root)?;
            root.present()
                .map_err(|e| PlotError::Draw(format!("encoding PNG: {e}")))?;
        }
        "svg" => {
            let root = SVGBackend::new(&tmp, size).into_drawing_area();
            picture.draw(&root)?;
            root.present()
                .map_err(|e| PlotError::Draw(format!("writing SVG: {e}")))?;
        }
        _ => return Err(PlotError::Format(path.to_path_buf())),
    }
    Ok(crate::io::step(std::fs::rename(&tmp, path), || {
        format!("renaming into {}", path.display())
    })?)
}

/// A grid of values in `[0, 1]` drawn as coloured cells with their percentages (e.g. a walk
/// rate over two plant parameters). Cells are equal-sized whatever the spacing of the values;
/// the axes are labelled with the values themselves.
#[derive(Clone, Debug, Default)]
pub struct HeatMap {
    /// Caption above the map.
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// The column values, left to right.
    pub xs: Vec<f64>,
    /// The row values, bottom to top.
    pub ys: Vec<f64>,
    /// `values[row][column]`, in `[0, 1]`; NaN cells stay blank.
    pub values: Vec<Vec<f64>>,
}

/// Heat maps side by side, 520 x 440 pixels each.
#[derive(Clone, Debug, Default)]
pub struct HeatMaps {
    /// The maps, left to right.
    pub maps: Vec<HeatMap>,
}

impl HeatMaps {
    /// Renders the maps to `path` (`.png` or `.svg`).
    pub fn save(&self, path: &Path) -> Result<(), PlotError> {
        let size = (520 * self.maps.len().max(1) as u32, 440);
        save(self, path, size)
    }
}

impl Draw for HeatMaps {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(plot_err)?;
        let areas = root.split_evenly((1, self.maps.len().max(1)));
        for (map, area) in self.maps.iter().zip(areas.iter()) {
            draw_heat_map(map, area)?;
        }
        Ok(())
    }
}

/// Red at 0, yellow at 0.5, green at 1.
fn rate_colour(v: f64) -> RGBColor {
    let v = v.clamp(0.0, 1.0);
    let mix = |a: f64, b: f64, t: f64| (a + (b - a) * t).round() as u8;
    if v < 0.5 {
        let t = v / 0.5;
        RGBColor(
            mix(215.0, 250.0, t),
            mix(48.0, 220.0, t),
            mix(39.0, 90.0, t),
        )
    } else {
        let t = (v - 0.5) / 0.5;
        RGBColor(
            mix(250.0, 26.0, t),
            mix(220.0, 152.0, t),
            mix(90.0, 80.0, t),
        )
    }
}

fn draw_heat_map<DB: DrawingBackend>(
    map: &HeatMap,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let (nx, ny) = (map.xs.len().max(1), map.ys.len().max(1));
    // Cell (i, j) covers [i, i + 1) x [j, j + 1); the margins to the left and below hold the
    // value labels and the axis names.
    let mut chart = ChartBuilder::on(area)
        .caption(&map.title, (FONT, 18))
        .margin(10)
        .build_cartesian_2d(-1.6..nx as f64, -1.3..ny as f64)
        .map_err(plot_err)?;
    let label = (FONT, 13).into_font();
    for (j, row) in map.values.iter().enumerate().take(ny) {
        for (i, &v) in row.iter().enumerate().take(nx) {
            let (x, y) = (i as f64, j as f64);
            if v.is_finite() {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x, y), (x + 1.0, y + 1.0)],
                        rate_colour(v).filled(),
                    )))
                    .map_err(plot_err)?;
                let text = format!("{:.0}", 100.0 * v);
                chart
                    .draw_series(std::iter::once(Text::new(
                        text,
                        (x + 0.35, y + 0.6),
                        label.clone(),
                    )))
                    .map_err(plot_err)?;
            }
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x, y), (x + 1.0, y + 1.0)],
                    WHITE.stroke_width(1),
                )))
                .map_err(plot_err)?;
        }
    }
    let ticks = map
        .xs
        .iter()
        .enumerate()
        .map(|(i, v)| Text::new(tick_label(*v), (i as f64 + 0.3, -0.25), label.clone()))
        .chain(
            map.ys
                .iter()
                .enumerate()
                .map(|(j, v)| Text::new(tick_label(*v), (-1.0, j as f64 + 0.6), label.clone())),
        );
    chart.draw_series(ticks).map_err(plot_err)?;
    let title = (FONT, 15).into_font();
    chart
        .draw_series([
            Text::new(
                map.x_label.clone(),
                (nx as f64 / 2.0 - 1.0, -0.85),
                title.clone(),
            ),
            Text::new(map.y_label.clone(), (-1.55, ny as f64 + 0.0 - 0.1), title),
        ])
        .map_err(plot_err)?;
    Ok(())
}

/// The colours of successive series.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn plot_err<E: std::error::Error + Send + Sync + 'static>(e: DrawingAreaErrorKind<E>) -> PlotError {
    PlotError::Draw(format!("drawing failed: {e}"))
}

fn temp_sibling(path: &Path, ext: &str) -> Result<PathBuf, PlotError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    crate::io::step(std::fs::create_dir_all(&dir), || {
        format!("creating directory {}", dir.display())
    })?;
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("figure");
    Ok(dir.join(format!(".{stem}.tmp-{}.{ext}", std::process::id())))
}

fn finite(points: &[(f64, f64)]) -> impl Iterator<Item = (f64, f64)> + '_ {
    points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
}

/// The x and y ranges covering every finite point, band and reference line, with a margin.
fn bounds(panel: &Panel) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let mut take = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    };
    for s in &panel.series {
        for (x, y) in finite(&s.points) {
            take(x, y);
        }
        for &(x, lo, hi) in &s.band {
            take(x, lo);
            take(x, hi);
        }
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    for (_, y) in &panel.hlines {
        if y.is_finite() {
            y0 = y0.min(*y);
            y1 = y1.max(*y);
        }
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        (y0, y1) = (y0 - 0.5, y1 + 0.5);
    }
    let margin = 0.05 * (y1 - y0);
    (x0..x1, (y0 - margin)..(y1 + margin))
}

/// A tick label without a trailing `.0`: whole numbers as integers ("1000", not "1000.0"),
/// others with at most 3 decimals, trailing zeros dropped ("0.25", "-1.5").
pub fn tick_label(v: f64) -> String {
    if !v.is_finite() {
        return v.to_string();
    }
    let text = format!("{v:.3}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    match text {
        "-0" | "" => "0".to_string(),
        t => t.to_string(),
    }
}

fn draw_panel<DB: DrawingBackend>(
    panel: &Panel,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let (xr, fitted) = bounds(panel);
    let yr = panel.y_range.clone().unwrap_or(fitted);
    // Headroom above the data for an upper-right legend, so that it covers no data: one
    // 20-pixel row per entry plus padding, as a fraction of the plotting height.
    let yr = if panel.legend == Legend::UpperRight {
        let entries = panel.series.len() + panel.hlines.len();
        let plot_height = f64::from(area.dim_in_pixel().1).max(200.0) - 44.0 - 40.0;
        let legend = (20.0 * entries as f64 + 16.0) / plot_height;
        yr.start..yr.end + (yr.end - yr.start) * legend / (1.0 - legend).max(0.2)
    } else {
        yr
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 22))
        .margin(12)
        // Room for the last x tick label, which is centred on the right edge.
        .margin_right(36)
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d(xr.clone(), yr)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(plot_err)?;

    for (i, s) in panel.series.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        if !s.band.is_empty() {
            let upper = s
                .band
                .iter()
                .filter(|b| b.0.is_finite() && b.2.is_finite())
                .map(|b| (b.0, b.2));
            let lower = s
                .band
                .iter()
                .rev()
                .filter(|b| b.0.is_finite() && b.1.is_finite())
                .map(|b| (b.0, b.1));
            let outline: Vec<(f64, f64)> = upper.chain(lower).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    color.mix(0.18).filled(),
                )))
                .map_err(plot_err)?;
        }
        let style = ShapeStyle::from(&color).stroke_width(2);
        let legend_style = style;
        if s.markers {
            chart
                .draw_series(finite(&s.points).map(|p| Circle::new(p, 4, style.filled())))
                .map_err(plot_err)?
                .label(&s.label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, legend_style.filled()));
        } else {
            chart
                .draw_series(LineSeries::new(finite(&s.points), style))
                .map_err(plot_err)?
                .label(&s.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], legend_style));
        }
    }
    for (i, (label, y)) in panel.hlines.iter().enumerate() {
        let color = PALETTE[(panel.series.len() + i) % PALETTE.len()];
        let y = *y;
        let style = ShapeStyle::from(&color).stroke_width(1);
        chart
            .draw_series(DashedLineSeries::new(
                vec![(xr.start, y), (xr.end, y)],
                8,
                6,
                style,
            ))
            .map_err(plot_err)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    let position = match panel.legend {
        Legend::UpperRight => SeriesLabelPosition::UpperRight,
        Legend::LowerMiddle => SeriesLabelPosition::LowerMiddle,
        Legend::Hidden => return Ok(()),
    };
    chart
        .configure_series_labels()
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .position(position)
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_panel() -> Panel {
        let pts: Vec<(f64, f64)> = (0..50)
            .map(|i| (i as f64, (i as f64 / 5.0).sin()))
            .collect();
        let band = pts.iter().map(|&(x, y)| (x, y - 0.2, y + 0.2)).collect();
        Panel {
            title: "test".into(),
            x_label: "Episode".into(),
            y_label: "Reward".into(),
            series: vec![Series {
                label: "sin".into(),
                points: pts,
                band,
                markers: false,
            }],
            hlines: vec![("optimum".into(), 1.0)],
            ..Panel::default()
        }
    }

    #[test]
    fn png_and_svg_are_written_with_their_magic_and_no_temp_left() {
        let dir = tempfile::tempdir().unwrap();
        let fig = Figure::stacked(vec![sample_panel(), sample_panel()]);
        let png = dir.path().join("a.png");
        fig.save(&png).unwrap();
        assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");
        let svg = dir.path().join("a.svg");
        fig.save(&svg).unwrap();
        assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    #[test]
    fn a_grid_of_panels_and_heat_maps_are_drawn() {
        let dir = tempfile::tempdir().unwrap();
        let rate = Panel {
            y_range: Some(0.0..105.0),
            legend: Legend::Hidden,
            ..sample_panel()
        };
        let grid = Figure::grid(vec![rate.clone(), rate.clone(), rate], 2);
        assert_eq!(grid.rows(), 2);
        grid.save(&dir.path().join("g.png")).unwrap();
        let map = HeatMap {
            title: "walk rate".into(),
            x_label: "mass".into(),
            y_label: "friction".into(),
            xs: vec![0.7, 1.0, 1.3],
            ys: vec![0.4, 0.8],
            values: vec![vec![0.0, 0.5, 1.0], vec![f64::NAN, 0.95, 0.2]],
        };
        let maps = HeatMaps {
            maps: vec![map.clone(), map],
        };
        maps.save(&dir.path().join("h.png")).unwrap();
        maps.save(&dir.path().join("h.svg")).unwrap();
        let svg = std::fs::read_to_string(dir.path().join("h.svg")).unwrap();
        for label in ["95", "1.3", "mass"] {
            assert!(svg.contains(&format!("\n{label}\n</text>")), "{label}");
        }
    }

    #[test]
    fn tick_labels_drop_trailing_zeros() {
        assert_eq!(tick_label(1000.0), "1000");
        assert_eq!(tick_label(6000.0), "6000");
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(-1.5), "-1.5");
        assert_eq!(tick_label(-0.0001), "0");
        assert_eq!(tick_label(0.1 + 0.2), "0.3");
        assert_eq!(tick_label(-0.0), "0");
        assert_eq!(tick_label(0.125), "0.125");
    }

    #[test]
    fn unknown_extension_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let err = Figure::single(sample_panel())
            .save(&dir.path().join("a.bmpx"))
            .unwrap_err();
        assert!(err.to_string().contains(".png or .svg"));
    }

    #[test]
    fn empty_and_non_finite_series_still_draw() {
        let dir = tempfile::tempdir().unwrap();
        let panel = Panel {
            series: vec![Series::line(
                "nan",
                vec![(0.0, f64::NAN), (1.0, f64::INFINITY)],
            )],
            ..Panel::default()
        };
        Figure::single(panel)
            .save(&dir.path().join("e.png"))
            .unwrap();
    }
}
