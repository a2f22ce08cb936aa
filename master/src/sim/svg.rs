//! A small hand-written SVG chart writer for the simulator's report and the error
//! benchmark: line charts with error bars (linear or log x, linear or log y) and grouped,
//! stacked bar charts with error bars.
//!
//! Strings in, a self-contained SVG document out. It knows nothing of simulations and
//! draws no data it is not given; axis ranges come from the data (and zero).

use std::fmt::Write as _;

const W: f64 = 900.0;
const H: f64 = 480.0;
const LEFT: f64 = 70.0;
/// The legend's column, outside the plot so it never hides data.
const RIGHT: f64 = 200.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 80.0;

/// Colours of the series, by index (colour-blind-safe, Okabe–Ito).
pub const PALETTE: [&str; 6] = [
    "#e69f00", "#0072b2", "#009e73", "#cc79a7", "#d55e00", "#56b4e9",
];

/// One measured point: the mean and its spread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pt {
    /// Abscissa.
    pub x: f64,
    /// The value drawn (the mean).
    pub y: f64,
    /// Bottom of its error bar (`y` for none).
    pub lo: f64,
    /// Top of its error bar (`y` for none).
    pub hi: f64,
}

/// One line of a [`LineChart`].
#[derive(Clone, Debug)]
pub struct Line {
    /// Legend text.
    pub label: String,
    /// Stroke colour.
    pub color: String,
    /// Dashed (an ideal or reference line) or solid.
    pub dashed: bool,
    /// Draws a dot and an error bar at each point; `false` for reference lines.
    pub markers: bool,
    /// The points, drawn in order.
    pub points: Vec<Pt>,
}

/// A single marked point with a label (e.g. what `auto` chose).
#[derive(Clone, Debug)]
pub struct Mark {
    /// Text beside it.
    pub label: String,
    /// Fill colour.
    pub color: String,
    /// Where, with its error bar.
    pub at: Pt,
}

/// A line chart: every [`Line`] is one `<polyline>`, every marker point one `<circle>`
/// and one error-bar `<path>` of class `err`, every [`Mark`] one `<rect>` of class `mark`.
#[derive(Clone, Debug, Default)]
pub struct LineChart {
    /// Title above the plot.
    pub title: String,
    /// Under the x axis.
    pub x_label: String,
    /// Beside the y axis.
    pub y_label: String,
    /// Logarithmic x axis (every x must be > 0).
    pub log_x: bool,
    /// Logarithmic y axis, spanning whole decades; points with `y ≤ 0` are left out of
    /// it and of the lines.
    pub log_y: bool,
    /// Tick positions on x; empty: chosen from the range.
    pub x_ticks: Vec<f64>,
    /// The lines.
    pub lines: Vec<Line>,
    /// Marked points.
    pub marks: Vec<Mark>,
}

/// One stacked part of the bars of a [`BarSeries`], one value per category.
#[derive(Clone, Debug)]
pub struct Segment {
    /// Legend text.
    pub label: String,
    /// Fill opacity (1 solid, lower for the lighter part of a stack).
    pub opacity: f64,
    /// Per category: the segment's height (`y`) and the error bar of its top (`lo..hi`,
    /// relative to the segment's own value, drawn at the stack's running total).
    pub values: Vec<Pt>,
}

/// One bar per category, stacked from its segments.
#[derive(Clone, Debug)]
pub struct BarSeries {
    /// Legend text.
    pub label: String,
    /// Fill colour.
    pub color: String,
    /// Bottom-up.
    pub segments: Vec<Segment>,
}

/// Grouped stacked bars: per category one bar per series; every segment one `<rect>` of
/// class `bar`, every error bar one `<path>` of class `err`.
#[derive(Clone, Debug, Default)]
pub struct BarChart {
    /// Title above the plot.
    pub title: String,
    /// Beside the y axis.
    pub y_label: String,
    /// Names under the groups.
    pub categories: Vec<String>,
    /// Side by side within each group.
    pub series: Vec<BarSeries>,
}

/// Escapes text for SVG content and attributes.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// About `n` round tick values covering `lo..=hi`.
pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater)
        || !lo.is_finite()
        || !hi.is_finite()
    {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

fn fmt_tick(v: f64) -> String {
    if v == v.round() && v.abs() < 1e6 {
        format!("{}", v as i64)
    } else if v.abs() >= 0.1 {
        format!("{v:.2}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .into()
    } else {
        format!("{v:.3}")
    }
}

/// `10^k` as a tick label: plain from 0.01 to 1000, else `1e-5`.
fn fmt_decade(k: i32) -> String {
    match k {
        0..=3 => 10i64.pow(k as u32).to_string(),
        -2..=-1 => format!("0.{}1", "0".repeat((-k - 1) as usize)),
        _ => format!("1e{k}"),
    }
}

/// The y axis of a [`Frame`].
#[derive(Clone, Copy)]
enum YAxis {
    /// From 0 to a little above the largest value.
    Linear {
        /// The largest value drawn.
        max: f64,
    },
    /// Whole decades `10^lo ..= 10^hi`.
    Log {
        /// Exponent of the bottom.
        lo: f64,
        /// Exponent of the top, above `lo`.
        hi: f64,
    },
}

impl YAxis {
    /// The decades covering the positive values of `ys` (one decade when there are none).
    fn log_of(ys: impl Iterator<Item = f64>) -> Self {
        let (lo, hi) = ys
            .filter(|y| *y > 0.0 && y.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
                (a.min(y), b.max(y))
            });
        if lo > hi {
            return YAxis::Log { lo: 0.0, hi: 1.0 };
        }
        let (lo, mut hi) = (lo.log10().floor(), hi.log10().ceil());
        if hi <= lo {
            hi = lo + 1.0;
        }
        YAxis::Log { lo, hi }
    }
}

/// The frame shared by both kinds: document head, title, axes box and y ticks.
struct Frame {
    out: String,
    /// Bottom and top of the plot, in axis units (exponents on a log axis).
    y0: f64,
    y1: f64,
    log_y: bool,
}

impl Frame {
    fn new(title: &str, y_label: &str, y_max: f64) -> Self {
        Self::with_axis(title, y_label, YAxis::Linear { max: y_max })
    }

    fn with_axis(title: &str, y_label: &str, axis: YAxis) -> Self {
        let (y0, y1, log_y) = match axis {
            YAxis::Linear { max } if max > 0.0 && max.is_finite() => (0.0, max * 1.08, false),
            YAxis::Linear { .. } => (0.0, 1.0, false),
            YAxis::Log { lo, hi } => (lo, hi, true),
        };
        let mut out = String::new();
        let _ = write!(
            out,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" \
             viewBox=\"0 0 {W} {H}\" font-family=\"sans-serif\" font-size=\"12\">\n\
             <rect x=\"0\" y=\"0\" width=\"{W}\" height=\"{H}\" fill=\"white\"/>\n\
             <text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">{}</text>\n",
            W / 2.0,
            escape(title)
        );
        let mut f = Self { out, y0, y1, log_y };
        let (px0, px1) = (LEFT, W - RIGHT);
        let ticks: Vec<(f64, String)> = if log_y {
            (y0 as i64..=y1 as i64)
                .map(|k| (10f64.powi(k as i32), fmt_decade(k as i32)))
                .collect()
        } else {
            nice_ticks(0.0, y1, 6)
                .into_iter()
                .map(|t| (t, fmt_tick(t)))
                .collect()
        };
        for (t, label) in ticks {
            let y = f.py(t);
            let _ = writeln!(
                f.out,
                "<line x1=\"{px0}\" y1=\"{y:.1}\" x2=\"{px1}\" y2=\"{y:.1}\" stroke=\"#e5e5e5\"/>\
                 <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{label}</text>",
                px0 - 6.0,
                y + 4.0,
            );
        }
        let _ = writeln!(
            f.out,
            "<text transform=\"translate(18,{:.1}) rotate(-90)\" text-anchor=\"middle\">{}</text>",
            TOP + (H - TOP - BOTTOM) / 2.0,
            escape(y_label)
        );
        f
    }

    fn py(&self, v: f64) -> f64 {
        let v = if self.log_y { v.max(1e-300).log10() } else { v };
        let t = (v - self.y0) / (self.y1 - self.y0);
        H - BOTTOM - t * (H - TOP - BOTTOM)
    }

    fn error_bar(&mut self, x: f64, lo: f64, hi: f64, color: &str) {
        if hi - lo <= 0.0 || (self.log_y && lo <= 0.0) {
            return;
        }
        let (a, b) = (self.py(lo), self.py(hi));
        let _ = writeln!(
            self.out,
            "<path class=\"err\" d=\"M{x:.1} {a:.1}V{b:.1}M{:.1} {a:.1}h8M{:.1} {b:.1}h8\" \
             stroke=\"{color}\" fill=\"none\"/>",
            x - 4.0,
            x - 4.0
        );
    }

    fn legend(&mut self, entries: &[(String, String, bool, f64)]) {
        let (x, mut y) = (W - RIGHT + 14.0, TOP + 14.0);
        for (label, color, dashed, opacity) in entries {
            let dash = if *dashed {
                " stroke-dasharray=\"6 4\""
            } else {
                ""
            };
            let _ = writeln!(
                self.out,
                "<line x1=\"{x}\" y1=\"{y}\" x2=\"{:.1}\" y2=\"{y}\" stroke=\"{color}\" \
                 stroke-width=\"6\" stroke-opacity=\"{opacity}\"{dash}/>\
                 <text x=\"{:.1}\" y=\"{:.1}\">{}</text>",
                x + 22.0,
                x + 28.0,
                y + 4.0,
                escape(label)
            );
            y += 16.0;
        }
    }

    fn finish(mut self, x_label: &str) -> String {
        let _ = write!(
            self.out,
            "<rect x=\"{LEFT}\" y=\"{TOP}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#333\"/>\n\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>\n</svg>\n",
            W - LEFT - RIGHT,
            H - TOP - BOTTOM,
            LEFT + (W - LEFT - RIGHT) / 2.0,
            H - 16.0,
            escape(x_label)
        );
        self.out
    }
}

impl LineChart {
    /// The chart as an SVG document.
    pub fn to_svg(&self) -> String {
        // A log axis cannot show y ≤ 0: such points are not drawn at all.
        let shown = |p: &Pt| !self.log_y || p.y > 0.0;
        let all = || {
            self.lines
                .iter()
                .flat_map(|l| &l.points)
                .chain(self.marks.iter().map(|m| &m.at))
                .filter(|p| shown(p))
        };
        let axis = if self.log_y {
            YAxis::log_of(all().flat_map(|p| [p.y, p.lo, p.hi]))
        } else {
            YAxis::Linear {
                max: all().map(|p| p.hi.max(p.y)).fold(0.0, f64::max),
            }
        };
        let tx = |x: f64| if self.log_x { x.max(1e-300).log10() } else { x };
        let (mut x0, mut x1) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(tx(p.x)), b.max(tx(p.x)))
        });
        if !self.log_x {
            x0 = x0.min(0.0);
        }
        if x1.partial_cmp(&x0) != Some(std::cmp::Ordering::Greater) {
            (x0, x1) = (x0.min(0.0) - 0.5, x0.max(0.0) + 0.5);
        }
        let pad = (x1 - x0) * 0.04;
        let (x0, x1) = (x0 - pad, x1 + pad);
        let px = move |x: f64| LEFT + (tx(x) - x0) / (x1 - x0) * (W - LEFT - RIGHT);
        let mut f = Frame::with_axis(&self.title, &self.y_label, axis);
        let ticks = if !self.x_ticks.is_empty() {
            self.x_ticks.clone()
        } else if self.log_x {
            nice_ticks(x0.ceil(), x1.floor(), 6)
                .into_iter()
                .filter(|t| *t == t.round())
                .map(|t| 10f64.powf(t))
                .collect()
        } else {
            nice_ticks(x0.max(0.0), x1, 8)
        };
        for t in ticks {
            let x = px(t);
            let _ = writeln!(
                f.out,
                "<line x1=\"{x:.1}\" y1=\"{TOP}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#e5e5e5\"/>\
                 <text x=\"{x:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
                H - BOTTOM,
                H - BOTTOM + 16.0,
                fmt_tick(t)
            );
        }
        for l in &self.lines {
            let pts: Vec<String> = l
                .points
                .iter()
                .filter(|p| shown(p))
                .map(|p| format!("{:.1},{:.1}", px(p.x), f.py(p.y)))
                .collect();
            let dash = if l.dashed {
                " stroke-dasharray=\"6 4\""
            } else {
                ""
            };
            let _ = writeln!(
                f.out,
                "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"2\"{dash}/>",
                pts.join(" "),
                l.color
            );
            if l.markers {
                for p in l.points.iter().filter(|p| shown(p)) {
                    f.error_bar(px(p.x), p.lo, p.hi, &l.color);
                    let _ = writeln!(
                        f.out,
                        "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3.5\" fill=\"{}\"/>",
                        px(p.x),
                        f.py(p.y),
                        l.color
                    );
                }
            }
        }
        for (i, m) in self.marks.iter().filter(|m| shown(&m.at)).enumerate() {
            let (x, y) = (px(m.at.x), f.py(m.at.y));
            // Stacked labels, so marks at one x stay readable.
            let ty = y - 10.0 - 15.0 * i as f64;
            f.error_bar(x, m.at.lo, m.at.hi, &m.color);
            let _ = writeln!(
                f.out,
                "<rect class=\"mark\" x=\"{:.1}\" y=\"{:.1}\" width=\"10\" height=\"10\" \
                 transform=\"rotate(45 {x:.1} {y:.1})\" fill=\"{}\" stroke=\"#000\"/>\
                 <text x=\"{:.1}\" y=\"{:.1}\">{}</text>",
                x - 5.0,
                y - 5.0,
                m.color,
                x + 9.0,
                ty,
                escape(&m.label)
            );
        }
        let entries: Vec<_> = self
            .lines
            .iter()
            .map(|l| (l.label.clone(), l.color.clone(), l.dashed, 1.0))
            .collect();
        f.legend(&entries);
        f.finish(&self.x_label)
    }
}

impl BarChart {
    /// The chart as an SVG document.
    pub fn to_svg(&self) -> String {
        let n = self.categories.len().max(1);
        let stack_top = |s: &BarSeries, i: usize| -> f64 {
            let mut total = 0.0;
            let mut top: f64 = 0.0;
            for seg in &s.segments {
                if let Some(v) = seg.values.get(i) {
                    top = top.max(total + v.hi.max(v.y));
                    total += v.y;
                }
            }
            top.max(total)
        };
        let y_max = self
            .series
            .iter()
            .flat_map(|s| (0..n).map(move |i| stack_top(s, i)))
            .fold(0.0, f64::max);
        let mut f = Frame::new(&self.title, &self.y_label, y_max);
        let group = (W - LEFT - RIGHT) / n as f64;
        let bar = group * 0.8 / self.series.len().max(1) as f64;
        for (i, cat) in self.categories.iter().enumerate() {
            let gx = LEFT + i as f64 * group + group * 0.1;
            for (j, s) in self.series.iter().enumerate() {
                let x = gx + j as f64 * bar;
                let mut total = 0.0;
                for seg in &s.segments {
                    let Some(v) = seg.values.get(i) else { continue };
                    let (top, bottom) = (f.py(total + v.y), f.py(total));
                    let _ = writeln!(
                        f.out,
                        "<rect class=\"bar\" x=\"{x:.1}\" y=\"{top:.1}\" width=\"{:.1}\" \
                         height=\"{:.1}\" fill=\"{}\" fill-opacity=\"{}\" stroke=\"{}\"/>",
                        bar * 0.92,
                        (bottom - top).max(0.0),
                        s.color,
                        seg.opacity,
                        s.color
                    );
                    f.error_bar(
                        x + bar * 0.46,
                        total + v.lo,
                        total + v.hi,
                        if seg.opacity < 0.5 { &s.color } else { "#000" },
                    );
                    total += v.y;
                }
            }
            let cx = gx + group * 0.4;
            let cy = H - BOTTOM + 10.0;
            let _ = writeln!(
                f.out,
                "<text transform=\"translate({cx:.1},{cy:.1}) rotate(30)\" font-size=\"10\">{}</text>",
                escape(cat)
            );
        }
        let entries: Vec<_> = self
            .series
            .iter()
            .flat_map(|s| {
                s.segments.iter().map(|seg| {
                    (
                        format!("{}: {}", s.label, seg.label),
                        s.color.clone(),
                        false,
                        seg.opacity,
                    )
                })
            })
            .collect();
        f.legend(&entries);
        f.finish("")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Checks that every opened element is closed in order (self-closing ones count as
    /// both) and that the document is one `<svg>` element. XML-ish: no DTD, no CDATA.
    fn assert_well_formed(svg: &str) {
        assert!(svg.starts_with("<svg "), "{svg}");
        let mut stack: Vec<String> = Vec::new();
        let mut rest = svg;
        while let Some(i) = rest.find('<') {
            let j = rest[i..].find('>').expect("unclosed tag") + i;
            let tag = &rest[i + 1..j];
            assert!(!tag.contains('<'), "{tag}");
            if let Some(name) = tag.strip_prefix('/') {
                assert_eq!(stack.pop().as_deref(), Some(name), "mismatched </{name}>");
            } else if !tag.ends_with('/') {
                stack.push(tag.split_whitespace().next().unwrap().to_owned());
            }
            rest = &rest[j + 1..];
            if stack.is_empty() {
                assert!(rest.trim().is_empty(), "content after </svg>");
            }
        }
        assert!(stack.is_empty(), "unclosed: {stack:?}");
    }

    fn pt(x: f64, y: f64, lo: f64, hi: f64) -> Pt {
        Pt { x, y, lo, hi }
    }

    #[test]
    fn a_line_chart_has_one_polyline_per_line_and_one_error_bar_per_spread() {
        let line = |label: &str, markers: bool, spread: f64| Line {
            label: label.into(),
            color: PALETTE[0].into(),
            dashed: !markers,
            markers,
            points: (1..=4)
                .map(|i| pt(i as f64, i as f64, i as f64 - spread, i as f64 + spread))
                .collect(),
        };
        let c = LineChart {
            title: "speedup <fcfs & notail>".into(),
            x_label: "CPUs".into(),
            y_label: "speedup".into(),
            lines: vec![
                line("a", true, 0.1),
                line("b", true, 0.0),
                line("ideal", false, 0.0),
            ],
            marks: vec![Mark {
                label: "auto".into(),
                color: PALETTE[1].into(),
                at: pt(2.0, 3.0, 2.5, 3.5),
            }],
            ..Default::default()
        };
        let svg = c.to_svg();
        assert_well_formed(&svg);
        assert_eq!(svg.matches("<polyline").count(), 3);
        // Dots only on marker lines; error bars only where the spread is not zero.
        assert_eq!(svg.matches("<circle").count(), 8);
        assert_eq!(svg.matches("class=\"err\"").count(), 4 + 1);
        assert_eq!(svg.matches("class=\"mark\"").count(), 1);
        assert!(svg.contains("&lt;fcfs &amp; notail&gt;"));
    }

    #[test]
    fn a_log_axis_places_decades_evenly() {
        let c = LineChart {
            log_x: true,
            lines: vec![Line {
                label: "t".into(),
                color: "#000".into(),
                dashed: false,
                markers: false,
                points: vec![
                    pt(10.0, 1.0, 1.0, 1.0),
                    pt(100.0, 1.0, 1.0, 1.0),
                    pt(1000.0, 1.0, 1.0, 1.0),
                ],
            }],
            ..Default::default()
        };
        let svg = c.to_svg();
        assert_well_formed(&svg);
        let poly = svg
            .split("points=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap();
        let xs: Vec<f64> = poly
            .split(' ')
            .map(|p| p.split(',').next().unwrap().parse().unwrap())
            .collect();
        assert!(((xs[1] - xs[0]) - (xs[2] - xs[1])).abs() < 0.2, "{xs:?}");
    }

    #[test]
    fn a_log_y_axis_has_one_tick_per_decade_and_drops_non_positive_points() {
        let c = LineChart {
            log_x: true,
            log_y: true,
            lines: vec![Line {
                label: "relMSE".into(),
                color: "#000".into(),
                dashed: false,
                markers: true,
                points: vec![
                    pt(1.0, 2e-2, 2e-2, 2e-2),
                    pt(10.0, 2e-3, 2e-3, 2e-3),
                    pt(100.0, 2e-4, 2e-4, 2e-4),
                    pt(1000.0, 0.0, 0.0, 0.0),
                ],
            }],
            ..Default::default()
        };
        let svg = c.to_svg();
        assert_well_formed(&svg);
        // Decades 1e-4 ..= 1e-1 label the y axis.
        for label in [">1e-4<", ">1e-3<", ">0.01<", ">0.1<"] {
            assert!(svg.contains(label), "no tick {label}");
        }
        assert_eq!(svg.matches("<circle").count(), 3);
        let ys: Vec<f64> = svg
            .split("points=\"")
            .nth(1)
            .unwrap()
            .split('"')
            .next()
            .unwrap()
            .split(' ')
            .map(|p| p.split(',').nth(1).unwrap().parse().unwrap())
            .collect();
        // Equal ratios are equal steps.
        assert_eq!(ys.len(), 3);
        assert!(((ys[1] - ys[0]) - (ys[2] - ys[1])).abs() < 0.2, "{ys:?}");
    }

    #[test]
    fn a_bar_chart_has_one_rect_per_category_series_and_segment() {
        let seg = |label: &str, v: f64| Segment {
            label: label.into(),
            opacity: 1.0,
            values: (0..5)
                .map(|i| pt(0.0, v + i as f64, v + i as f64 - 0.5, v + i as f64 + 0.5))
                .collect(),
        };
        let series = |label: &str| BarSeries {
            label: label.into(),
            color: PALETTE[2].into(),
            segments: vec![seg("busy", 2.0), seg("idle", 1.0)],
        };
        let c = BarChart {
            title: "load".into(),
            y_label: "s".into(),
            categories: (0..5).map(|i| format!("n{i}")).collect(),
            series: vec![series("fcfs"), series("notail")],
        };
        let svg = c.to_svg();
        assert_well_formed(&svg);
        assert_eq!(svg.matches("class=\"bar\"").count(), 5 * 2 * 2);
        assert_eq!(svg.matches("class=\"err\"").count(), 5 * 2 * 2);
    }

    #[test]
    fn nice_ticks_are_round_and_cover_the_range() {
        assert_eq!(
            nice_ticks(0.0, 10.0, 5),
            vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
        );
        let t = nice_ticks(0.0, 0.37, 6);
        assert_eq!(t.first(), Some(&0.0));
        assert!(
            *t.last().unwrap() <= 0.37 && *t.last().unwrap() > 0.25,
            "{t:?}"
        );
    }
}
