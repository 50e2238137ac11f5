//! A plot area of a stand-alone [`Svg`]: linear x, linear or log10 y, the frame, ticks,
//! tick labels and axis titles; and a legend of coloured dots.

use crate::svg::Svg;
use crate::ticks::{tick_label, ticks};

/// Colours of the classes, in order (`normal` first); more classes cycle.
pub const PALETTE: [&str; 8] = [
    "#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666",
];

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
            for t in ticks(self.xr.0, self.xr.1, 6).0 {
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
            for t in ticks(self.yr.0, self.yr.1, 5).0 {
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
