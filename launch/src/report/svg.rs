//! A small inline-SVG chart builder: a plot area with linear axes, ticks,
//! axis labels with units, a legend, and marks in data coordinates.
//!
//! Written by hand rather than with a plotting crate: the report needs
//! lines, bars, bands and tick marks, and a few hundred lines here cost the
//! build nothing. Polylines are simplified in pixel space
//! (Ramer–Douglas–Peucker, a quarter-pixel tolerance) so a long run's
//! charts stay small without a visible difference.

use std::fmt::Write as _;

/// Colours by approach (route index): the Okabe–Ito palette, which stays
/// distinguishable under the common colour-vision deficiencies.
pub const PALETTE: [&str; 8] = [
    "#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#8c6d1f", "#000000",
];

/// The colour of route `r`.
pub fn route_colour(r: usize) -> &'static str {
    PALETTE[r % PALETTE.len()]
}

/// Escapes text for XML and HTML content and attribute values.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A linear axis over `[min, max]` with its label (which carries the unit).
#[derive(Clone, Debug)]
pub struct Axis {
    /// Lowest value shown.
    pub min: f64,
    /// Highest value shown.
    pub max: f64,
    /// The label, unit included: `time (s)`.
    pub label: String,
}

impl Axis {
    /// An axis over `[min, max]`; an empty or non-finite range is widened
    /// to something drawable.
    pub fn new(min: f64, max: f64, label: impl Into<String>) -> Self {
        let (mut min, mut max) = if min.is_finite() && max.is_finite() {
            (min.min(max), min.max(max))
        } else {
            (0.0, 1.0)
        };
        if max - min < 1e-9 {
            min -= 0.5;
            max += 0.5;
        }
        Self {
            min,
            max,
            label: label.into(),
        }
    }

    /// Ticks at a 1-2-5 step, about `n` of them.
    pub fn ticks(&self, n: usize) -> (Vec<f64>, f64) {
        let span = self.max - self.min;
        let raw = span / n.max(1) as f64;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0]
            .iter()
            .map(|m| m * mag)
            .find(|s| *s >= raw)
            .unwrap_or(10.0 * mag);
        let first = (self.min / step).ceil() as i64;
        let last = (self.max / step).floor() as i64;
        let ticks = (first..=last).map(|i| i as f64 * step).collect();
        (ticks, step)
    }
}

/// A number for a tick label at `step` resolution.
pub fn tick_label(x: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10()).ceil() as usize
    };
    let s = format!("{x:.decimals$}");
    if s.starts_with('-') && s.trim_start_matches(['-', '0', '.']).is_empty() {
        s[1..].to_owned()
    } else {
        s
    }
}

/// One chart under construction.
#[derive(Debug)]
pub struct Chart {
    id: String,
    width: f64,
    height: f64,
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
    x: Axis,
    y: Axis,
    categories: Option<Vec<(f64, String)>>,
    body: String,
    legend: Vec<(String, String)>,
    time_cursor: bool,
}

impl Chart {
    /// A chart with element id `id` (also its test hook), 1100 × 340 px.
    pub fn new(id: &str, x: Axis, y: Axis) -> Self {
        Self {
            id: id.to_owned(),
            width: 1100.0,
            height: 340.0,
            left: 70.0,
            right: 20.0,
            top: 34.0,
            bottom: 48.0,
            x,
            y,
            categories: None,
            body: String::new(),
            legend: Vec::new(),
            time_cursor: false,
        }
    }

    /// Sets the size (px).
    pub fn size(mut self, width: f64, height: f64) -> Self {
        self.width = width;
        self.height = height;
        self
    }

    /// Sets the left margin (px), for long category labels.
    pub fn left_margin(mut self, px: f64) -> Self {
        self.left = px;
        self
    }

    /// Replaces the y ticks with named rows at the given values.
    pub fn categories(mut self, rows: Vec<(f64, String)>) -> Self {
        self.categories = Some(rows);
        self
    }

    /// The x axis is simulated time: the replay moves a cursor across it.
    pub fn time_cursor(mut self) -> Self {
        self.time_cursor = true;
        self
    }

    /// Pixel x of data `x`.
    pub fn px(&self, x: f64) -> f64 {
        self.left + (x - self.x.min) / (self.x.max - self.x.min) * self.plot_w()
    }

    /// Pixel y of data `y`.
    pub fn py(&self, y: f64) -> f64 {
        self.top + (self.y.max - y) / (self.y.max - self.y.min) * self.plot_h()
    }

    fn plot_w(&self) -> f64 {
        self.width - self.left - self.right
    }

    fn plot_h(&self) -> f64 {
        self.height - self.top - self.bottom
    }

    /// Adds a legend entry.
    pub fn legend(&mut self, colour: &str, label: &str) {
        self.legend.push((colour.to_owned(), label.to_owned()));
    }

    /// A polyline through data points; `title` becomes its tooltip.
    pub fn line(&mut self, points: &[(f64, f64)], colour: &str, width: f64, title: Option<&str>) {
        let px: Vec<(f64, f64)> = points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| (self.px(x), self.py(y)))
            .collect();
        if px.len() < 2 {
            return;
        }
        let kept = simplify(&px, 0.25);
        let mut d = String::with_capacity(kept.len() * 12);
        for (i, (x, y)) in kept.iter().enumerate() {
            let _ = write!(d, "{}{x:.1},{y:.1}", if i == 0 { "" } else { " " });
        }
        let _ = write!(
            self.body,
            r#"<polyline fill="none" stroke="{colour}" stroke-width="{width}" stroke-linejoin="round" points="{d}">"#
        );
        if let Some(t) = title {
            let _ = write!(self.body, "<title>{}</title>", esc(t));
        }
        self.body.push_str("</polyline>");
    }

    /// A horizontal line at data `y` across the plot, labelled at its right end.
    pub fn hline(&mut self, y: f64, colour: &str, dash: bool, label: &str) {
        let (x0, x1, py) = (self.left, self.width - self.right, self.py(y));
        let dash = if dash {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        };
        let _ = write!(
            self.body,
            r#"<line x1="{x0:.1}" y1="{py:.1}" x2="{x1:.1}" y2="{py:.1}" stroke="{colour}" stroke-width="1.5"{dash}/><text x="{:.1}" y="{:.1}" text-anchor="end" class="note" fill="{colour}">{}</text>"#,
            x1 - 4.0,
            py - 4.0,
            esc(label)
        );
    }

    /// A horizontal band between data `y0` and `y1`, labelled at its left.
    pub fn hband(&mut self, y0: f64, y1: f64, fill: &str, label: &str) {
        let (top, bottom) = (self.py(y0.max(y1)), self.py(y0.min(y1)));
        let _ = write!(
            self.body,
            r#"<rect x="{:.1}" y="{top:.1}" width="{:.1}" height="{:.1}" fill="{fill}" opacity="0.35"><title>{}</title></rect><text x="{:.1}" y="{:.1}" class="note">{}</text>"#,
            self.left,
            self.plot_w(),
            (bottom - top).max(0.5),
            esc(label),
            self.left + 6.0,
            top + 13.0,
            esc(label)
        );
    }

    /// A rectangle in data coordinates, with a tooltip.
    pub fn rect(&mut self, x0: f64, x1: f64, y0: f64, y1: f64, fill: &str, title: &str) {
        let (l, r) = (self.px(x0.min(x1)), self.px(x0.max(x1)));
        let (t, b) = (self.py(y0.max(y1)), self.py(y0.min(y1)));
        let _ = write!(
            self.body,
            r#"<rect x="{l:.1}" y="{t:.1}" width="{:.1}" height="{:.1}" fill="{fill}"><title>{}</title></rect>"#,
            (r - l).max(0.5),
            (b - t).max(0.5),
            esc(title)
        );
    }

    /// A vertical tick mark at data `(x, y)`, `half_px` above and below,
    /// for vehicle `id` (its `data-id` and tooltip).
    pub fn tick_mark(&mut self, x: f64, y: f64, half_px: f64, colour: &str, id: &str, title: &str) {
        let (px, py) = (self.px(x), self.py(y));
        let _ = write!(
            self.body,
            r#"<rect class="mark" data-id="{}" x="{:.1}" y="{:.1}" width="2.6" height="{:.1}" fill="{colour}"><title>{}</title></rect>"#,
            esc(id),
            px - 1.3,
            py - half_px,
            2.0 * half_px,
            esc(title)
        );
    }

    /// A bar from data `x0` to `x1` centred on data `y`, `half_px` above
    /// and below, with a class (its test hook) and a tooltip; at least 3 px
    /// wide, so that a one-tick bar can still be hovered.
    #[allow(clippy::too_many_arguments)] // each is one property of the bar
    pub fn bar(
        &mut self,
        x0: f64,
        x1: f64,
        y: f64,
        half_px: f64,
        fill: &str,
        class: &str,
        title: &str,
    ) {
        let (l, r) = (self.px(x0.min(x1)), self.px(x0.max(x1)));
        let w = (r - l).max(3.0);
        let _ = write!(
            self.body,
            r#"<rect class="{}" x="{:.1}" y="{:.1}" width="{w:.1}" height="{:.1}" fill="{fill}" fill-opacity="0.55"><title>{}</title></rect>"#,
            esc(class),
            (l + r - w) / 2.0,
            self.py(y) - half_px,
            2.0 * half_px,
            esc(title)
        );
    }

    /// A badge `dy_px` above data `(x, y)`: a dot of radius `r`, filled or
    /// a ring, with a class, its vehicle's id and a tooltip.
    #[allow(clippy::too_many_arguments)]
    pub fn badge(
        &mut self,
        x: f64,
        y: f64,
        dy_px: f64,
        r: f64,
        colour: &str,
        filled: bool,
        class: &str,
        id: &str,
        title: &str,
    ) {
        let paint = if filled {
            format!(r#"fill="{colour}""#)
        } else {
            format!(r#"fill="none" stroke="{colour}" stroke-width="1.4""#)
        };
        let _ = write!(
            self.body,
            r#"<circle class="{}" data-id="{}" cx="{:.1}" cy="{:.1}" r="{r}" {paint}><title>{}</title></circle>"#,
            esc(class),
            esc(id),
            self.px(x),
            self.py(y) - dy_px,
            esc(title)
        );
    }

    /// A dot at data `(x, y)` with a tooltip.
    pub fn dot(&mut self, x: f64, y: f64, r: f64, colour: &str, title: &str) {
        let _ = write!(
            self.body,
            r#"<circle cx="{:.1}" cy="{:.1}" r="{r}" fill="{colour}"><title>{}</title></circle>"#,
            self.px(x),
            self.py(y),
            esc(title)
        );
    }

    /// A text label at data `(x, y)`.
    pub fn text(&mut self, x: f64, y: f64, class: &str, text: &str) {
        let _ = write!(
            self.body,
            r#"<text x="{:.1}" y="{:.1}" class="{class}">{}</text>"#,
            self.px(x),
            self.py(y),
            esc(text)
        );
    }

    /// The finished `<svg>` element.
    pub fn finish(self) -> String {
        let (w, h) = (self.width, self.height);
        let (l, t, pw, ph) = (self.left, self.top, self.plot_w(), self.plot_h());
        let id = esc(&self.id);
        let mut s = String::with_capacity(self.body.len() + 4096);
        let cursor_attrs = if self.time_cursor {
            format!(
                r#" data-t0="{}" data-t1="{}" data-px0="{l}" data-px1="{}""#,
                self.x.min,
                self.x.max,
                l + pw
            )
        } else {
            String::new()
        };
        let _ = write!(
            s,
            r#"<svg id="{id}" class="chart{}" viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img"{cursor_attrs}>"#,
            if self.time_cursor { " tchart" } else { "" }
        );
        let _ = write!(
            s,
            r#"<defs><clipPath id="{id}-clip"><rect x="{l}" y="{t}" width="{pw}" height="{ph}"/></clipPath></defs>"#
        );
        let _ = write!(
            s,
            r##"<rect x="{l}" y="{t}" width="{pw}" height="{ph}" fill="#fff" stroke="#999"/>"##
        );
        // x ticks and grid
        let (xt, xstep) = self.x.ticks((pw / 90.0).max(2.0) as usize);
        for x in xt {
            let px = self.px(x);
            let _ = write!(
                s,
                r#"<line x1="{px:.1}" y1="{t}" x2="{px:.1}" y2="{:.1}" class="grid"/><line x1="{px:.1}" y1="{:.1}" x2="{px:.1}" y2="{:.1}" class="axis"/><text x="{px:.1}" y="{:.1}" text-anchor="middle" class="tick">{}</text>"#,
                t + ph,
                t + ph,
                t + ph + 5.0,
                t + ph + 18.0,
                tick_label(x, xstep)
            );
        }
        // y ticks (or rows) and grid
        match &self.categories {
            Some(rows) => {
                for (y, name) in rows {
                    let py = self.py(*y);
                    let _ = write!(
                        s,
                        r#"<line x1="{l}" y1="{py:.1}" x2="{:.1}" y2="{py:.1}" class="grid"/><text x="{:.1}" y="{:.1}" text-anchor="end" class="tick">{}</text>"#,
                        l + pw,
                        l - 8.0,
                        py + 4.0,
                        esc(name)
                    );
                }
            }
            None => {
                let (yt, ystep) = self.y.ticks((ph / 35.0).max(2.0) as usize);
                for y in yt {
                    let py = self.py(y);
                    let _ = write!(
                        s,
                        r#"<line x1="{l}" y1="{py:.1}" x2="{:.1}" y2="{py:.1}" class="grid"/><line x1="{:.1}" y1="{py:.1}" x2="{l}" y2="{py:.1}" class="axis"/><text x="{:.1}" y="{:.1}" text-anchor="end" class="tick">{}</text>"#,
                        l + pw,
                        l - 5.0,
                        l - 8.0,
                        py + 4.0,
                        tick_label(y, ystep)
                    );
                }
                let _ = write!(
                    s,
                    r#"<text class="label" text-anchor="middle" transform="translate({:.1},{:.1}) rotate(-90)">{}</text>"#,
                    16.0,
                    t + ph / 2.0,
                    esc(&self.y.label)
                );
            }
        }
        let _ = write!(
            s,
            r#"<text class="label" x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            l + pw / 2.0,
            h - 8.0,
            esc(&self.x.label)
        );
        let _ = write!(s, r#"<g clip-path="url(#{id}-clip)">{}"#, self.body);
        if self.time_cursor {
            let _ = write!(
                s,
                r##"<line class="cursor" x1="{l}" y1="{t}" x2="{l}" y2="{:.1}" stroke="#c00" stroke-width="1.5" visibility="hidden"/>"##,
                t + ph
            );
        }
        s.push_str("</g>");
        // legend, in a row above the plot
        let mut lx = l;
        for (colour, label) in &self.legend {
            let _ = write!(
                s,
                r#"<g class="legend"><rect x="{lx:.1}" y="10" width="14" height="10" fill="{colour}"/><text x="{:.1}" y="19" class="tick">{}</text></g>"#,
                lx + 19.0,
                esc(label)
            );
            lx += 30.0 + 6.6 * label.chars().count() as f64;
        }
        s.push_str("</svg>");
        s
    }
}

/// Ramer–Douglas–Peucker: the points of `pts` needed to stay within `tol`
/// (px) of the full polyline, first and last always kept.
fn simplify(pts: &[(f64, f64)], tol: f64) -> Vec<(f64, f64)> {
    let n = pts.len();
    if n < 3 {
        return pts.to_vec();
    }
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[n - 1] = true;
    let mut stack = vec![(0usize, n - 1)];
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        let (ax, ay) = pts[a];
        let (bx, by) = pts[b];
        let (dx, dy) = (bx - ax, by - ay);
        let len = dx.hypot(dy);
        let mut worst = (0.0, a);
        for (i, &(x, y)) in pts.iter().enumerate().take(b).skip(a + 1) {
            let d = if len > 0.0 {
                ((x - ax) * dy - (y - ay) * dx).abs() / len
            } else {
                (x - ax).hypot(y - ay)
            };
            if d > worst.0 {
                worst = (d, i);
            }
        }
        if worst.0 > tol {
            keep[worst.1] = true;
            stack.push((a, worst.1));
            stack.push((worst.1, b));
        }
    }
    pts.iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(*p))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside_the_axis() {
        let (t, step) = Axis::new(0.0, 420.0, "t").ticks(10);
        assert_eq!(step, 50.0);
        assert_eq!(t.first(), Some(&0.0));
        assert_eq!(t.last(), Some(&400.0));
        let (t, step) = Axis::new(-0.3, 0.7, "x").ticks(5);
        assert!((step - 0.2).abs() < 1e-12);
        assert!(t.iter().all(|x| (-0.3..=0.7).contains(x)));
        assert_eq!(tick_label(-0.0, 0.2), "0.0");
        assert_eq!(tick_label(0.4, 0.2), "0.4");
    }

    #[test]
    fn degenerate_axes_are_widened() {
        let a = Axis::new(3.0, 3.0, "x");
        assert!(a.max > a.min);
        let a = Axis::new(f64::NAN, 1.0, "x");
        assert_eq!((a.min, a.max), (0.0, 1.0));
    }

    #[test]
    fn simplify_keeps_corners_and_drops_collinear_points() {
        let pts: Vec<(f64, f64)> = (0..=10)
            .map(|i| (i as f64, 0.0))
            .chain((1..=10).map(|i| (10.0, i as f64)))
            .collect();
        let kept = simplify(&pts, 0.25);
        assert_eq!(kept, vec![(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)]);
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(
            esc(r#"<a href="x">&'"#),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
    }
}
