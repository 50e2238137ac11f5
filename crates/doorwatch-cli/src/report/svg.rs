//! A small hand-written SVG plotting kit: axes with ticks, points, lines, text. No
//! fonts are embedded (the viewer's sans-serif is used), nothing is fetched.

use std::fmt::Write as _;

/// Colours of the classes, in order (`normal` first); more classes cycle.
pub const PALETTE: [&str; 8] = [
    "#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666",
];

/// Escapes text for SVG/HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// An SVG document being written.
pub struct Svg {
    body: String,
    width: f64,
    height: f64,
}

impl Svg {
    /// An empty document of the given size (px).
    pub fn new(width: f64, height: f64) -> Self {
        Self {
            body: String::new(),
            width,
            height,
        }
    }

    /// Appends raw SVG elements.
    pub fn raw(&mut self, s: &str) {
        self.body.push_str(s);
    }

    /// A text element.
    pub fn text(&mut self, x: f64, y: f64, size: f64, anchor: &str, s: &str) {
        let _ = writeln!(
            self.body,
            r#"<text x="{x:.1}" y="{y:.1}" font-size="{size}" text-anchor="{anchor}">{}</text>"#,
            esc(s)
        );
    }

    /// A vertical text element (rotated −90°) centred at (x, y).
    pub fn vtext(&mut self, x: f64, y: f64, size: f64, s: &str) {
        let _ = writeln!(
            self.body,
            r#"<text x="{x:.1}" y="{y:.1}" font-size="{size}" text-anchor="middle" transform="rotate(-90 {x:.1} {y:.1})">{}</text>"#,
            esc(s)
        );
    }

    /// A line.
    pub fn line(&mut self, from: (f64, f64), to: (f64, f64), stroke: &str, width: f64, dash: &str) {
        let ((x1, y1), (x2, y2)) = (from, to);
        let dash = if dash.is_empty() {
            String::new()
        } else {
            format!(r#" stroke-dasharray="{dash}""#)
        };
        let _ = writeln!(
            self.body,
            r#"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="{stroke}" stroke-width="{width}"{dash}/>"#
        );
    }

    /// A filled rectangle.
    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, fill: &str, stroke: &str) {
        let _ = writeln!(
            self.body,
            r#"<rect x="{x:.1}" y="{y:.1}" width="{w:.1}" height="{h:.1}" fill="{fill}" stroke="{stroke}"/>"#
        );
    }

    /// A small circle.
    pub fn dot(&mut self, x: f64, y: f64, r: f64, fill: &str) {
        let _ = writeln!(
            self.body,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="{r}" fill="{fill}" fill-opacity="0.8"/>"#
        );
    }

    /// A polyline through points.
    pub fn polyline(&mut self, pts: &[(f64, f64)], stroke: &str, width: f64) {
        let mut s = String::new();
        for (x, y) in pts {
            let _ = write!(s, "{x:.1},{y:.1} ");
        }
        let _ = writeln!(
            self.body,
            r#"<polyline points="{s}" fill="none" stroke="{stroke}" stroke-width="{width}"/>"#
        );
    }

    /// The finished document.
    pub fn finish(self) -> String {
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n{}</svg>\n",
            self.body,
            w = self.width,
            h = self.height
        )
    }
}

/// "Nice" tick values covering `[lo, hi]`.
pub fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return vec![lo];
    }
    let raw = (hi - lo) / n.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let start = (lo / step).ceil() * step;
    let mut v = Vec::new();
    let mut t = start;
    while t <= hi + step * 1e-9 {
        v.push(if t.abs() < step * 1e-9 { 0.0 } else { t });
        t += step;
    }
    v
}

/// Tick label text.
pub fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// A plot area with linear x and linear or log10 y.
pub struct Axes {
    /// Left, top, width, height of the plot area (px).
    pub x0: f64,
    /// Top.
    pub y0: f64,
    /// Width.
    pub w: f64,
    /// Height.
    pub h: f64,
    /// x range.
    pub xr: (f64, f64),
    /// y range (log10 of the values when `log`).
    pub yr: (f64, f64),
    /// Log10 y axis.
    pub log: bool,
}

impl Axes {
    /// Pixel x of a value.
    pub fn px(&self, x: f64) -> f64 {
        self.x0 + (x - self.xr.0) / (self.xr.1 - self.xr.0) * self.w
    }

    /// Pixel y of a value (clamped to the area).
    pub fn py(&self, y: f64) -> f64 {
        let v = if self.log { y.max(1e-300).log10() } else { y };
        let f = ((v - self.yr.0) / (self.yr.1 - self.yr.0)).clamp(-0.02, 1.02);
        self.y0 + self.h - f * self.h
    }

    /// Frame, ticks, tick labels and axis titles.
    pub fn draw(&self, svg: &mut Svg, xlabel: &str, ylabel: &str, xticks: bool) {
        svg.rect(self.x0, self.y0, self.w, self.h, "none", "#444");
        if xticks {
            for t in ticks(self.xr.0, self.xr.1, 6) {
                let x = self.px(t);
                svg.line(
                    (x, self.y0 + self.h),
                    (x, self.y0 + self.h + 4.0),
                    "#444",
                    1.0,
                    "",
                );
                svg.text(x, self.y0 + self.h + 16.0, 11.0, "middle", &tick_label(t));
            }
        }
        if self.log {
            let (a, b) = (self.yr.0.floor() as i32, self.yr.1.ceil() as i32);
            for e in a..=b {
                let v = 10f64.powi(e);
                let y = self.py(v);
                if y < self.y0 - 0.5 || y > self.y0 + self.h + 0.5 {
                    continue;
                }
                svg.line((self.x0, y), (self.x0 + self.w, y), "#ddd", 1.0, "");
                svg.text(self.x0 - 5.0, y + 4.0, 11.0, "end", &tick_label(v));
            }
        } else {
            for t in ticks(self.yr.0, self.yr.1, 5) {
                let y = self.py(t);
                svg.line((self.x0, y), (self.x0 + self.w, y), "#eee", 1.0, "");
                svg.text(self.x0 - 5.0, y + 4.0, 11.0, "end", &tick_label(t));
            }
        }
        if !xlabel.is_empty() {
            svg.text(
                self.x0 + self.w / 2.0,
                self.y0 + self.h + 32.0,
                12.0,
                "middle",
                xlabel,
            );
        }
        if !ylabel.is_empty() {
            svg.vtext(self.x0 - 46.0, self.y0 + self.h / 2.0, 12.0, ylabel);
        }
    }
}

/// A legend of coloured dots, left to right from (x, y).
pub fn legend(svg: &mut Svg, x: f64, y: f64, items: &[(String, &str)]) {
    let mut cx = x;
    for (name, colour) in items {
        svg.dot(cx, y - 4.0, 5.0, colour);
        svg.text(cx + 9.0, y, 12.0, "start", name);
        cx += 22.0 + 7.5 * name.chars().count() as f64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_and_cover_the_range() {
        assert_eq!(ticks(0.0, 10.0, 5), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let t = ticks(-0.37, 0.81, 5);
        assert!(t.first().unwrap() >= &-0.37 && t.last().unwrap() <= &0.81);
        assert!(t.contains(&0.0));
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(1500.0), "1500");
        assert_eq!(esc("a<b&c"), "a&lt;b&amp;c");
    }
}
