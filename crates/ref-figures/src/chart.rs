//! Line charts laid out by plotters as SVG: axes with ticks at given or rounded values, light
//! grid lines, series as lines (solid or dashed, optionally faint), point markers, vertical
//! interval bars, a title with a subtitle, axis labels and a legend beside the plot.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::render::{Figure, FigureError};

/// One curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Its legend entry (empty: none).
    pub label: String,
    /// Colour, sRGB.
    pub rgb: [u8; 3],
    /// The points, in order of x.
    pub points: Vec<(f64, f64)>,
    /// Vertical intervals `(x, low, high)` drawn as bars with end caps.
    pub bars: Vec<(f64, f64, f64)>,
    /// A dashed line.
    pub dashed: bool,
    /// A filled circle at each point.
    pub markers: bool,
    /// Line width in pixels.
    pub width: u32,
    /// Drawn at a quarter opacity (for example the raw values under a moving average).
    pub faint: bool,
}

impl Series {
    /// A solid line of width 2 with no markers, bars or legend entry.
    pub fn line(rgb: [u8; 3], points: Vec<(f64, f64)>) -> Series {
        Series {
            label: String::new(),
            rgb,
            points,
            bars: Vec::new(),
            dashed: false,
            markers: false,
            width: 2,
            faint: false,
        }
    }
}

/// A line chart.
#[derive(Debug, Clone, PartialEq)]
pub struct LineChart {
    /// The title (what is plotted, on what).
    pub title: String,
    /// A line under the title (conditions, settings); empty: none.
    pub subtitle: String,
    /// The x axis label.
    pub x_label: String,
    /// The y axis label.
    pub y_label: String,
    /// The x range.
    pub x: (f64, f64),
    /// The y range.
    pub y: (f64, f64),
    /// Where the x ticks go (empty: about six rounded values).
    pub x_ticks: Vec<f64>,
    /// Where the y ticks go (empty: about six rounded values).
    pub y_ticks: Vec<f64>,
    /// Size in SVG units (pixels at scale 1).
    pub width: u32,
    /// Height likewise.
    pub height: u32,
    /// The curves, drawn in order.
    pub series: Vec<Series>,
}

/// The palette (matplotlib's "tab10"), so a figure's colours read as usual.
pub const PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// About `n` round values covering `[lo, hi]` (steps of 1, 2 or 5 times a power of ten).
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo || n == 0 {
        return vec![lo];
    }
    let raw = (hi - lo) / n as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A tick label: integers without a point, other values with at most four decimals.
pub fn tick_label(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        return format!("{v:.0}");
    }
    let s = format!("{v:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_owned()
}

const LEGEND_W: u32 = 230;

fn colour(rgb: [u8; 3]) -> RGBColor {
    RGBColor(rgb[0], rgb[1], rgb[2])
}

fn draw_err<E: std::fmt::Debug>(e: E) -> FigureError {
    FigureError::Draw(format!("{e:?}"))
}

impl LineChart {
    /// The chart as an SVG figure.
    pub fn figure(&self) -> Result<Figure, FigureError> {
        crate::fonts::register_for_plotters();
        let (x0, x1) = self.x;
        let (y0, y1) = self.y;
        if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) || x1 <= x0 || y1 <= y0 {
            return Err(FigureError::Draw(format!("empty or non-finite ranges x {:?}, y {:?}", self.x, self.y)));
        }
        let x_ticks = if self.x_ticks.is_empty() { nice_ticks(x0, x1, 6) } else { self.x_ticks.clone() };
        let y_ticks = if self.y_ticks.is_empty() { nice_ticks(y0, y1, 6) } else { self.y_ticks.clone() };
        let legend: Vec<&Series> = self.series.iter().filter(|s| !s.label.is_empty()).collect();
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (self.width, self.height)).into_drawing_area();
            root.fill(&WHITE).map_err(draw_err)?;
            let dark = RGBColor(30, 30, 30);
            let title_h = if self.subtitle.is_empty() { 44 } else { 66 };
            let (head, body) = root.split_vertically(title_h);
            let centre = self.width as i32 / 2;
            let title_font = ("sans-serif", 24).into_font().color(&dark);
            let centred = |f: plotters::style::TextStyle<'static>| f.pos(Pos::new(HPos::Center, VPos::Top));
            head.draw(&Text::new(self.title.clone(), (centre, 12), centred(title_font))).map_err(draw_err)?;
            if !self.subtitle.is_empty() {
                let sub = ("sans-serif", 16).into_font().color(&RGBColor(80, 80, 80));
                head.draw(&Text::new(self.subtitle.clone(), (centre, 40), centred(sub))).map_err(draw_err)?;
            }
            let right = if legend.is_empty() { 20 } else { LEGEND_W };
            let (plot_area, legend_area) = body.split_horizontally(self.width.saturating_sub(right));
            let mut chart = ChartBuilder::on(&plot_area)
                .margin(10)
                .x_label_area_size(56)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(draw_err)?;
            // The mesh is drawn here rather than by plotters, whose f64 axes choose their own
            // tick values: the ticks go exactly where the chart says (the rig's yaw angles).
            let grid = RGBColor(225, 225, 225).stroke_width(1);
            let in_x = |t: &&f64| (x0..=x1).contains(*t);
            let in_y = |t: &&f64| (y0..=y1).contains(*t);
            for &t in y_ticks.iter().filter(in_y) {
                chart.draw_series([PathElement::new(vec![(x0, t), (x1, t)], grid)]).map_err(draw_err)?;
            }
            for &t in x_ticks.iter().filter(in_x) {
                chart.draw_series([PathElement::new(vec![(t, y0), (t, y1)], grid)]).map_err(draw_err)?;
            }
            let axis = dark.stroke_width(2);
            let (ax, ay) = chart.backend_coord(&(x0, y0));
            let (bx, by) = chart.backend_coord(&(x1, y1));
            root.draw(&PathElement::new(vec![(ax, by), (ax, ay), (bx, ay)], axis)).map_err(draw_err)?;
            let label = ("sans-serif", 15).into_font().color(&dark);
            for &t in x_ticks.iter().filter(in_x) {
                let (px, py) = chart.backend_coord(&(t, y0));
                root.draw(&PathElement::new(vec![(px, py), (px, py + 5)], axis)).map_err(draw_err)?;
                let style = label.clone().pos(Pos::new(HPos::Center, VPos::Top));
                root.draw(&Text::new(tick_label(t), (px, py + 9), style)).map_err(draw_err)?;
            }
            for &t in y_ticks.iter().filter(in_y) {
                let (px, py) = chart.backend_coord(&(x0, t));
                root.draw(&PathElement::new(vec![(px - 5, py), (px, py)], axis)).map_err(draw_err)?;
                let style = label.clone().pos(Pos::new(HPos::Right, VPos::Center));
                root.draw(&Text::new(tick_label(t), (px - 9, py), style)).map_err(draw_err)?;
            }
            let desc = ("sans-serif", 16).into_font().color(&dark);
            if !self.x_label.is_empty() {
                let style = desc.clone().pos(Pos::new(HPos::Center, VPos::Top));
                root.draw(&Text::new(self.x_label.clone(), ((ax + bx) / 2, ay + 32), style)).map_err(draw_err)?;
            }
            if !self.y_label.is_empty() {
                let style = desc.transform(FontTransform::Rotate270).pos(Pos::new(HPos::Center, VPos::Top));
                root.draw(&Text::new(self.y_label.clone(), (ax - 66, (ay + by) / 2), style)).map_err(draw_err)?;
            }
            for s in &self.series {
                let c = colour(s.rgb);
                let line = if s.faint { c.mix(0.25).stroke_width(1) } else { c.stroke_width(s.width) };
                let bar = c.stroke_width(1);
                // Cap half-width: 4 pixels, in x units.
                let cap = 4.0 * (x1 - x0) / f64::from(chart.plotting_area().dim_in_pixel().0.max(1));
                for &(x, lo, hi) in &s.bars {
                    chart
                        .draw_series([
                            PathElement::new(vec![(x, lo), (x, hi)], bar),
                            PathElement::new(vec![(x - cap, lo), (x + cap, lo)], bar),
                            PathElement::new(vec![(x - cap, hi), (x + cap, hi)], bar),
                        ])
                        .map_err(draw_err)?;
                }
                if s.points.len() > 1 {
                    if s.dashed {
                        chart
                            .draw_series(DashedLineSeries::new(s.points.iter().copied(), 7, 4, line))
                            .map_err(draw_err)?;
                    } else {
                        chart.draw_series(LineSeries::new(s.points.iter().copied(), line)).map_err(draw_err)?;
                    }
                }
                if s.markers {
                    chart.draw_series(s.points.iter().map(|&p| Circle::new(p, 4, c.filled()))).map_err(draw_err)?;
                }
            }
            // The legend, beside the plot so it never covers a point.
            let top = 20;
            for (k, s) in legend.iter().enumerate() {
                let y = top + 26 * k as i32;
                let c = colour(s.rgb);
                let style = c.stroke_width(3);
                if s.dashed {
                    for seg in 0..3 {
                        let xa = 10 + seg * 11;
                        legend_area.draw(&PathElement::new(vec![(xa, y), (xa + 7, y)], style)).map_err(draw_err)?;
                    }
                } else {
                    legend_area.draw(&PathElement::new(vec![(10, y), (40, y)], style)).map_err(draw_err)?;
                }
                if s.markers {
                    legend_area.draw(&Circle::new((25, y), 4, c.filled())).map_err(draw_err)?;
                }
                let font = ("sans-serif", 15).into_font().color(&dark).pos(Pos::new(HPos::Left, VPos::Center));
                legend_area.draw(&Text::new(s.label.clone(), (48, y), font)).map_err(draw_err)?;
            }
            root.present().map_err(draw_err)?;
        }
        Ok(Figure { svg })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart() -> LineChart {
        let mut a = Series::line(PALETTE[0], vec![(0.0, 90.0), (45.0, 30.0), (90.0, 85.0)]);
        a.label = "ReF 68.3".into();
        a.markers = true;
        a.bars = vec![(0.0, 70.0, 97.0), (45.0, 15.0, 50.0), (90.0, 64.0, 95.0)];
        let mut b = Series::line(PALETTE[1], vec![(0.0, 95.0), (45.0, 70.0), (90.0, 20.0)]);
        b.label = "RoRD-style <2>".into();
        b.dashed = true;
        LineChart {
            title: "Recall@1 on city".into(),
            subtitle: "query yellow: hard, reference brown: identical".into(),
            x_label: "yaw (degrees)".into(),
            y_label: "Recall@1 (%)".into(),
            x: (-10.0, 100.0),
            y: (0.0, 100.0),
            x_ticks: vec![0.0, 45.0, 90.0],
            y_ticks: Vec::new(),
            width: 900,
            height: 560,
            series: vec![a, b],
        }
    }

    #[test]
    fn a_chart_is_svg_with_its_text_and_renders_the_same_bytes_every_time() {
        let f = chart().figure().unwrap_or_else(|e| panic!("{e}"));
        for text in
            ["Recall@1 on city", "query yellow: hard", "yaw (degrees)", "ReF 68.3", "RoRD-style &lt;2&gt;", "\n45\n"]
        {
            assert!(f.svg.contains(text), "no '{text}' in the SVG");
        }
        let png = f.png(1.0).unwrap_or_else(|e| panic!("{e}"));
        assert!(png.starts_with(b"\x89PNG"));
        let pdf = f.pdf().unwrap_or_else(|e| panic!("{e}"));
        assert!(pdf.starts_with(b"%PDF-"));
        let again = chart().figure().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(again, f);
        assert!(again.png(1.0).unwrap_or_default() == png, "PNG bytes differ");
        let pdf2 = again.pdf().unwrap_or_default();
        assert!(pdf2 == pdf, "PDF bytes differ");
        // The PDF embeds the font (text stays text).
        assert!(pdf.windows(8).any(|w| w == b"FontFile"), "no embedded font");
    }

    #[test]
    fn the_points_land_where_their_values_say() {
        // One red marker at (50, 50) on a 0..100 square: its pixels centre on the plot's middle.
        let mut s = Series::line([255, 0, 0], vec![(50.0, 50.0)]);
        s.markers = true;
        let c = LineChart {
            title: "t".into(),
            subtitle: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            x: (0.0, 100.0),
            y: (0.0, 100.0),
            x_ticks: vec![0.0, 100.0],
            y_ticks: vec![0.0, 100.0],
            width: 400,
            height: 400,
            series: vec![s],
        };
        let f = c.figure().unwrap_or_else(|e| panic!("{e}"));
        let png = f.png(1.0).unwrap_or_else(|e| panic!("{e}"));
        let pm = tiny_skia::Pixmap::decode_png(&png).unwrap_or_else(|e| panic!("{e}"));
        let red: Vec<(u32, u32)> = (0..pm.height())
            .flat_map(|y| (0..pm.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| pm.pixel(x, y).is_some_and(|p| p.red() > 200 && p.green() < 80 && p.blue() < 80))
            .collect();
        assert!(!red.is_empty(), "no marker drawn");
        let cx = red.iter().map(|p| f64::from(p.0)).sum::<f64>() / red.len() as f64;
        let cy = red.iter().map(|p| f64::from(p.1)).sum::<f64>() / red.len() as f64;
        // The plotting area: 10 px margin, 70 px y labels on the left, 20 px right margin.
        let (left, right) = (10.0 + 70.0, 400.0 - 20.0 - 10.0);
        assert!((cx - (left + right) / 2.0).abs() < 3.0, "marker x {cx}");
        let (top, bottom) = (44.0 + 10.0, 400.0 - 10.0 - 56.0);
        assert!((cy - (top + bottom) / 2.0).abs() < 3.0, "marker y {cy}");
    }

    #[test]
    fn ticks_are_round_and_bad_ranges_are_refused() {
        assert_eq!(nice_ticks(0.0, 100.0, 5), vec![0.0, 20.0, 40.0, 60.0, 80.0, 100.0]);
        assert_eq!(nice_ticks(0.0, 1.0, 4), vec![0.0, 0.5, 1.0]);
        assert_eq!(tick_label(45.0), "45");
        assert_eq!(tick_label(0.25), "0.25");
        let mut c = chart();
        c.x = (5.0, 5.0);
        assert!(c.figure().is_err());
        c.x = (0.0, f64::NAN);
        assert!(c.figure().is_err());
    }
}
