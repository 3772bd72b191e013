//! The report's figures as inline SVG: no script, no font files (the page's system font).
//! Every drawn mark (bar, whisker, arrow, point) has `data-mark`, so a test can count what
//! was drawn, as the dashboard's chart tests count marks.

use super::esc;

const COLORS: [&str; 4] = ["#8a97a8", "#1f6fd1", "#d1731f", "#2f9e57"];
const W: f64 = 520.0;
const H: f64 = 260.0;
const LEFT: f64 = 56.0;
const RIGHT: f64 = 12.0;
const TOP: f64 = 28.0;
const BOTTOM: f64 = 58.0;

/// One group of bars.
pub struct Series<'a> {
    pub label: &'a str,
    pub values: &'a [Option<f64>],
    pub errors: Option<&'a [Option<f64>]>,
}

fn header(id: &str, title: &str) -> String {
    format!(
        "<svg id=\"{}\" data-chart=\"1\" xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" viewBox=\"0 0 {W} {H}\" role=\"img\" aria-label=\"{t}\"><text x=\"8\" y=\"16\" font-size=\"12\" font-weight=\"600\">{t}</text>",
        esc(id),
        t = esc(title)
    )
}

/// A round step for axis ticks: 1, 2 or 5 times a power of ten.
fn nice_step(span: f64) -> f64 {
    let raw = (span / 5.0).max(1e-300);
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    p * if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    }
}

/// The value axis: range including 0, ticks and the y of a value.
struct Axis {
    lo: f64,
    hi: f64,
}

impl Axis {
    fn new(values: impl Iterator<Item = f64>) -> Axis {
        let (mut lo, mut hi) = (0.0f64, 0.0f64);
        for v in values.filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if hi - lo < 1e-12 {
            hi = lo + 1.0;
        }
        let pad = 0.05 * (hi - lo);
        Axis {
            lo: if lo < 0.0 { lo - pad } else { lo },
            hi: hi + pad,
        }
    }

    fn y(&self, v: f64) -> f64 {
        TOP + (H - TOP - BOTTOM) * (1.0 - (v - self.lo) / (self.hi - self.lo))
    }

    fn draw(&self, out: &mut String) {
        let step = nice_step(self.hi - self.lo);
        let mut t = (self.lo / step).ceil() * step;
        while t <= self.hi + 1e-12 {
            let y = self.y(t);
            out.push_str(&format!(
                "<line x1=\"{LEFT}\" x2=\"{}\" y1=\"{y:.1}\" y2=\"{y:.1}\" stroke=\"#e3e7ed\"/><text x=\"{}\" y=\"{:.1}\" font-size=\"10\" text-anchor=\"end\">{}</text>",
                W - RIGHT,
                LEFT - 4.0,
                y + 3.0,
                tick(t, step)
            ));
            t += step;
        }
        let y0 = self.y(0.0);
        out.push_str(&format!(
            "<line x1=\"{LEFT}\" x2=\"{}\" y1=\"{y0:.1}\" y2=\"{y0:.1}\" stroke=\"#5b6573\"/>",
            W - RIGHT
        ));
    }
}

fn tick(t: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).clamp(0.0, 8.0) as usize;
    let text = format!("{t:.decimals$}");
    // A tick at zero computed as -1e-17 would read "-0.00".
    match text.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => text,
    }
}

/// Grouped bars, one group per label, with optional whiskers (±error).
pub fn bars(id: &str, title: &str, labels: &[String], series: &[Series]) -> String {
    let all = series.iter().flat_map(|s| {
        s.values.iter().enumerate().flat_map(move |(i, v)| {
            let e = s.errors.and_then(|e| e[i]).unwrap_or(0.0);
            v.map(|v| [v - e, v + e]).into_iter().flatten()
        })
    });
    let axis = Axis::new(all);
    let mut out = header(id, title);
    axis.draw(&mut out);
    let n = labels.len().max(1) as f64;
    let slot = (W - LEFT - RIGHT) / n;
    let bar = (slot * 0.8 / series.len().max(1) as f64).min(40.0);
    let y0 = axis.y(0.0);
    for (i, label) in labels.iter().enumerate() {
        let x0 = LEFT + slot * i as f64 + (slot - bar * series.len() as f64) / 2.0;
        for (k, s) in series.iter().enumerate() {
            let Some(v) = s.values.get(i).copied().flatten() else {
                continue;
            };
            let y = axis.y(v);
            let x = x0 + bar * k as f64;
            let color = COLORS[if series.len() == 1 {
                1
            } else {
                k % COLORS.len()
            }];
            out.push_str(&format!(
                "<rect data-mark=\"bar\" x=\"{x:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{color}\"><title>{}: {} {v:.4}</title></rect>",
                y.min(y0),
                (bar - 1.0).max(1.0),
                (y - y0).abs().max(0.5),
                esc(label),
                esc(s.label)
            ));
            if let Some(e) = s.errors.and_then(|e| e.get(i).copied().flatten()) {
                let xc = x + bar / 2.0;
                out.push_str(&format!(
                    "<line data-mark=\"whisker\" x1=\"{xc:.1}\" x2=\"{xc:.1}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"#1d2530\"/>",
                    axis.y(v - e),
                    axis.y(v + e)
                ));
            }
        }
        let xl = LEFT + slot * (i as f64 + 0.5);
        let yl = H - BOTTOM + 12.0;
        if labels.len() > 8 {
            out.push_str(&format!(
                "<text x=\"{xl:.1}\" y=\"{yl:.1}\" font-size=\"9\" text-anchor=\"end\" transform=\"rotate(-45 {xl:.1} {yl:.1})\">{}</text>",
                esc(label)
            ));
        } else {
            out.push_str(&format!(
                "<text x=\"{xl:.1}\" y=\"{yl:.1}\" font-size=\"10\" text-anchor=\"middle\">{}</text>",
                esc(label)
            ));
        }
    }
    if series.len() > 1 {
        let mut x = W - RIGHT;
        for (k, s) in series.iter().enumerate().rev() {
            x -= 16.0 + 6.0 * s.label.chars().count() as f64;
            out.push_str(&format!(
                "<rect x=\"{x:.1}\" y=\"8\" width=\"9\" height=\"9\" fill=\"{}\"/><text x=\"{:.1}\" y=\"16\" font-size=\"10\">{}</text>",
                COLORS[k % COLORS.len()],
                x + 12.0,
                esc(s.label)
            ));
        }
    }
    out.push_str("</svg>");
    out
}

/// A pose's label with its deviation before (when known) and after, mm.
pub type Deviation = (String, Option<[f64; 3]>, [f64; 3]);

/// Deviation vectors in the x-y plane: for each pose, in its own cell, an arrow of the
/// deviation before and one after, all at one scale.
pub fn deviations(id: &str, title: &str, points: &[Deviation], labels: (&str, &str)) -> String {
    let mut out = header(id, title);
    let largest = points
        .iter()
        .flat_map(|(_, b, a)| b.iter().chain(std::iter::once(a)).map(|d| d[0].hypot(d[1])))
        .fold(0.0, f64::max)
        .max(1e-9);
    let n = points.len().max(1);
    let cols = n.min(6);
    let rows = n.div_ceil(cols);
    let cw = (W - 16.0) / cols as f64;
    let ch = (H - TOP - 24.0) / rows as f64;
    let r = 0.42 * cw.min(ch);
    let scale = r / largest;
    for (i, (pose, before, after)) in points.iter().enumerate() {
        let cx = 8.0 + cw * ((i % cols) as f64 + 0.5);
        let cy = TOP + ch * ((i / cols) as f64 + 0.5);
        out.push_str(&format!(
            "<circle cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"2\" fill=\"#5b6573\"/><text x=\"{cx:.1}\" y=\"{:.1}\" font-size=\"9\" text-anchor=\"middle\">{}</text>",
            cy + ch / 2.0 - 2.0,
            esc(pose)
        ));
        for (d, color, what) in [
            (before.as_ref(), COLORS[0], labels.0),
            (Some(after), COLORS[1], labels.1),
        ] {
            let Some(d) = d else { continue };
            let (x2, y2) = (cx + d[0] * scale, cy - d[1] * scale);
            out.push_str(&format!(
                "<line data-mark=\"arrow\" x1=\"{cx:.1}\" y1=\"{cy:.1}\" x2=\"{x2:.1}\" y2=\"{y2:.1}\" stroke=\"{color}\" stroke-width=\"2\"><title>{}: {} ({:.4}, {:.4}) mm</title></line><circle cx=\"{x2:.1}\" cy=\"{y2:.1}\" r=\"2.5\" fill=\"{color}\"/>",
                esc(pose),
                esc(what),
                d[0],
                d[1]
            ));
        }
    }
    out.push_str(&format!(
        "<text x=\"8\" y=\"{:.1}\" font-size=\"10\">largest arrow {largest:.4} mm; grey {}, blue {}</text></svg>",
        H - 8.0,
        esc(labels.0),
        esc(labels.1)
    ));
    out
}

/// Residual against regressor: one point before (grey) and after (blue) per pose.
pub fn scatter(id: &str, title: &str, points: &[(f64, f64, f64)]) -> String {
    let mut out = header(id, title);
    let axis = Axis::new(points.iter().flat_map(|p| [p.1, p.2]));
    axis.draw(&mut out);
    let (xmin, xmax) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    let span = if xmax - xmin > 1e-12 {
        xmax - xmin
    } else {
        1.0
    };
    let x_of = |x: f64| LEFT + (W - LEFT - RIGHT) * (x - xmin) / span;
    for (x, before, after) in points {
        for (v, color) in [(before, COLORS[0]), (after, COLORS[1])] {
            out.push_str(&format!(
                "<circle data-mark=\"point\" cx=\"{:.1}\" cy=\"{:.1}\" r=\"2.5\" fill=\"{color}\"/>",
                x_of(*x),
                axis.y(*v)
            ));
        }
    }
    if points.is_empty() {
        out.push_str("<text x=\"60\" y=\"120\" font-size=\"11\">no points</text>");
    }
    out.push_str(&format!(
        "<text x=\"{LEFT}\" y=\"{:.1}\" font-size=\"10\">{} .. {} (regressor); grey before, blue after</text></svg>",
        H - 8.0,
        tick(xmin.min(xmax), nice_step(span)),
        tick(xmax.max(xmin), nice_step(span))
    ));
    out
}
