//! Axis ranges, tick positions and tick labels, computed here rather than by plotters.
//!
//! Every chart in the crate plots in *plot coordinates*: the data value on a linear axis, its
//! base-10 logarithm on a log axis. Doing the transform ourselves keeps NaN, zero and negative
//! values out of plotters (they are dropped by [`Axis::to_plot`]) and lets us choose ticks that
//! read well: decades on log axes, 1-2-5 steps on linear ones, percentiles as nines.

use std::ops::Range;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};

/// Values beyond this magnitude are treated like infinities: plotted ranges stay finite.
const HUGE: f64 = 1e300;

/// A plotted axis: range and ticks in plot coordinates, and one label per major tick.
#[derive(Debug, Clone)]
pub(crate) struct Axis {
    /// Lower end, in plot coordinates.
    pub(crate) lo: f64,
    /// Upper end, in plot coordinates; always `> lo`.
    pub(crate) hi: f64,
    /// Whether plot coordinates are `log10` of the data.
    pub(crate) log: bool,
    /// Labelled ticks (bold grid lines), in plot coordinates.
    pub(crate) major: Vec<f64>,
    /// Unlabelled ticks (light grid lines), in plot coordinates.
    pub(crate) minor: Vec<f64>,
    /// The label of each major tick.
    pub(crate) labels: Vec<String>,
}

/// Whether `v` is a number we plot.
pub(crate) fn usable(v: f64) -> bool {
    v.is_finite() && v.abs() < HUGE
}

/// The smallest and largest usable value, if any.
pub(crate) fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values.into_iter().filter(|v| usable(*v)).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// The smallest and largest usable positive value, if any (for log axes).
pub(crate) fn positive_extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    extent(values.into_iter().filter(|v| *v > 0.0))
}

/// Widens a zero-width range so it can be plotted: by 10 % of the value, or ±1 around zero.
pub(crate) fn widen(lo: f64, hi: f64) -> (f64, f64) {
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    let scale = lo.abs().max(hi.abs());
    if hi - lo > scale * 1e-9 && hi - lo > 1e-290 {
        return (lo, hi);
    }
    let d = if scale > 1e-290 { scale * 0.1 } else { 1.0 };
    (lo - d, hi + d)
}

/// Adds `frac` of the span on both sides.
pub(crate) fn pad(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    let (lo, hi) = widen(lo, hi);
    let d = (hi - lo) * frac;
    (lo - d, hi + d)
}

/// A 1-2-5 step giving about `target` intervals over `span`.
fn nice_step(span: f64, target: usize) -> f64 {
    let raw = span / target.max(1) as f64;
    if !(raw > 0.0) || !raw.is_finite() {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let nice = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

/// Formats a linear tick value given the tick step.
pub(crate) fn format_tick(v: f64, step: f64) -> String {
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
    let big = v.abs() >= 1e6;
    let tiny = step < 1e-4 && v != 0.0;
    if big || tiny {
        let digits = if step > 0.0 && v != 0.0 {
            ((v.abs().log10().floor() - step.log10().floor()).max(0.0) as usize).min(6)
        } else {
            0
        };
        return exp_notation(v, digits);
    }
    let decimals = if step >= 1.0 { 0 } else { ((-step.log10()).ceil().max(0.0) as usize).min(10) };
    with_minus(format!("{v:.decimals$}"))
}

/// `1.5e−5`-style text, with `digits` decimals in the mantissa.
fn exp_notation(v: f64, digits: usize) -> String {
    with_minus(format!("{v:.digits$e}"))
}

/// Replaces ASCII hyphens by the minus sign, which is as wide as a digit's plus.
fn with_minus(s: String) -> String {
    if s.contains('-') { s.replace('-', "\u{2212}") } else { s }
}

/// An integer with thin spaces between thousands: `200 000`.
pub(crate) fn format_count(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::with_capacity(digits.len() * 2);
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push('\u{2009}');
        }
        out.push(c);
    }
    out
}

/// Formats a value with about `sig` significant digits, without exponents in the usual range.
pub(crate) fn format_sig(v: f64, sig: usize) -> String {
    if !v.is_finite() {
        return if v.is_nan() {
            "NaN".into()
        } else if v > 0.0 {
            "∞".into()
        } else {
            "−∞".into()
        };
    }
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor();
    if !(-4.0..6.0).contains(&mag) {
        return exp_notation(v, sig.saturating_sub(1));
    }
    let decimals = ((sig as f64 - 1.0 - mag).max(0.0) as usize).min(12);
    let s = format!("{v:.decimals$}");
    with_minus(if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s })
}

/// `10⁻⁶`-style text for a power of ten, plain digits between 0.001 and 10000.
fn format_decade(exp: i32) -> String {
    if (-3..=4).contains(&exp) {
        return format_sig(10f64.powi(exp), 1);
    }
    const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::from("10");
    if exp < 0 {
        s.push('⁻');
    }
    for d in exp.unsigned_abs().to_string().bytes() {
        s.push(SUP[usize::from(d - b'0')]);
    }
    s
}

impl Axis {
    /// A linear axis over `[lo, hi]` with about `target` ticks. `snap` extends the ends to the
    /// enclosing ticks (for value axes); otherwise the range is kept as given (time axes).
    pub(crate) fn linear(lo: f64, hi: f64, target: usize, snap: bool) -> Axis {
        let (lo, hi) = widen(lo.clamp(-HUGE, HUGE), hi.clamp(-HUGE, HUGE));
        let step = nice_step(hi - lo, target);
        let (lo, hi) = if snap {
            let (a, b) = ((lo / step).floor() * step, (hi / step).ceil() * step);
            if b > a { (a, b) } else { (lo, hi) }
        } else {
            (lo, hi)
        };
        let first = (lo / step - 1e-9).ceil();
        let last = (hi / step + 1e-9).floor();
        let mut major = Vec::new();
        if last >= first && last - first < 200.0 {
            let mut k = first;
            while k <= last {
                major.push(k * step);
                k += 1.0;
            }
        }
        let labels = major.iter().map(|v| format_tick(*v, step)).collect();
        Axis { lo, hi, log: false, major, minor: Vec::new(), labels }
    }

    /// A linear axis from 0 to `hi` for whole counts: steps of at least 1, labels without
    /// decimals.
    pub(crate) fn counts(hi: f64, target: usize) -> Axis {
        let hi = if hi > 0.0 && usable(hi) { hi } else { 1.0 };
        let step = nice_step(hi, target).max(1.0);
        let major: Vec<f64> =
            (0..=200).map(|k| f64::from(k) * step).take_while(|v| *v <= hi + 1e-9).collect();
        let labels = major.iter().map(|v| format_tick(*v, step)).collect();
        Axis { lo: 0.0, hi, log: false, major, minor: Vec::new(), labels }
    }

    /// A log axis covering the positive values `[lo, hi]`, padded by `pad` of its span in
    /// decades; ticks at decades (and 2, 5 multiples when the range is short).
    pub(crate) fn log(lo: f64, hi: f64, pad_frac: f64) -> Axis {
        let lo = if lo > 0.0 && usable(lo) { lo } else { 1e-300_f64.max(hi * 1e-3) };
        let hi = if hi > 0.0 && usable(hi) { hi } else { lo * 1e3 };
        let (mut l, mut h) = (lo.min(hi).log10(), lo.max(hi).log10());
        if h - l < 0.3 {
            let mid = (h + l) / 2.0;
            l = mid - 0.5;
            h = mid + 0.5;
        }
        let d = (h - l) * pad_frac;
        let (l, h) = (l - d, h + d);
        let decades = h - l;
        let stride = (decades / 10.0).ceil().max(1.0) as i32;
        let (first, last) = ((l - 1e-9).ceil() as i32, (h + 1e-9).floor() as i32);
        let mut major = Vec::new();
        let mut labels = Vec::new();
        let mut minor = Vec::new();
        for e in first..=last {
            if e.rem_euclid(stride) == 0 {
                major.push(f64::from(e));
                labels.push(format_decade(e));
            }
        }
        if stride == 1 && decades <= 12.0 {
            for e in (l.floor() as i32)..=(h.ceil() as i32) {
                for k in 2..=9 {
                    let v = f64::from(e) + f64::from(k).log10();
                    if v > l && v < h {
                        minor.push(v);
                    }
                }
            }
        }
        if major.len() < 3 || (stride == 1 && decades < 3.5) {
            // A short range: label the 2 and 5 multiples too, or fall back to 1-2-5 steps.
            let mut extra: Vec<f64> = Vec::new();
            let mut extra_labels = Vec::new();
            for e in (l.floor() as i32)..=(h.ceil() as i32) {
                for k in [1u8, 2, 5] {
                    let v = f64::from(e) + f64::from(k).log10();
                    if v >= l - 1e-9 && v <= h + 1e-9 {
                        extra.push(v);
                        extra_labels.push(if k == 1 {
                            format_decade(e)
                        } else if (-3..=4).contains(&e) {
                            format_sig(10f64.powf(v), 1)
                        } else {
                            format!("{k}·{}", format_decade(e))
                        });
                    }
                }
            }
            if extra.len() < 3 {
                let (vl, vh) = (10f64.powf(l), 10f64.powf(h));
                let step = nice_step(vh - vl, 5);
                extra = (0..200)
                    .map(|k| ((vl / step).ceil() + f64::from(k)) * step)
                    .take_while(|v| *v <= vh)
                    .filter(|v| *v > 0.0)
                    .map(f64::log10)
                    .collect();
                labels = extra.iter().map(|v| format_tick(10f64.powf(*v), step)).collect();
            } else {
                labels = extra_labels;
            }
            major = extra;
        }
        Axis { lo: l, hi: h, log: true, major, minor, labels }
    }

    /// A data value in plot coordinates, or `None` if it cannot be shown on this axis.
    pub(crate) fn to_plot(&self, v: f64) -> Option<f64> {
        if !usable(v) {
            return None;
        }
        if self.log { if v > 0.0 { Some(v.log10()) } else { None } } else { Some(v) }
    }

    /// Whether a plot coordinate lies inside the range.
    pub(crate) fn contains(&self, p: f64) -> bool {
        p >= self.lo && p <= self.hi
    }

    /// The label for a major tick at plot coordinate `p`.
    pub(crate) fn label(&self, p: f64) -> String {
        let tol = (self.hi - self.lo) * 1e-6;
        self.major
            .iter()
            .position(|m| (m - p).abs() <= tol)
            .and_then(|i| self.labels.get(i).cloned())
            .unwrap_or_default()
    }

    /// The coordinate spec for plotters, with our ticks.
    pub(crate) fn coord(&self) -> AxisCoord {
        AxisCoord { lo: self.lo, hi: self.hi, major: self.major.clone(), minor: self.minor.clone() }
    }

    /// The fraction `f` of the way from `lo` to `hi`, in plot coordinates.
    pub(crate) fn at(&self, f: f64) -> f64 {
        self.lo + (self.hi - self.lo) * f
    }
}

/// A linear plotters coordinate over `[lo, hi]` whose grid is our ticks.
pub(crate) struct AxisCoord {
    lo: f64,
    hi: f64,
    major: Vec<f64>,
    minor: Vec<f64>,
}

impl Ranged for AxisCoord {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let pixels = f64::from(limit.1 - limit.0);
        let f = (value - self.lo) / (self.hi - self.lo);
        if !f.is_finite() || pixels == 0.0 {
            return limit.0;
        }
        // Clamp far outside values so the pixel coordinate cannot overflow.
        let offset = (pixels * f.clamp(-4.0, 5.0) + 1e-3 * pixels.signum()).trunc();
        limit.0 + offset as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() { self.minor.clone() } else { self.major.clone() }
    }

    fn range(&self) -> Range<f64> {
        self.lo..self.hi
    }
}

/// Splits a polyline (with `None` as a break) into pieces clipped to the rectangle, cutting
/// segments exactly at the border so nothing is drawn outside the plotting area.
pub(crate) fn clip_polyline(
    points: impl IntoIterator<Item = Option<(f64, f64)>>,
    x: (f64, f64),
    y: (f64, f64),
) -> Vec<Vec<(f64, f64)>> {
    let inside = |p: (f64, f64)| p.0 >= x.0 && p.0 <= x.1 && p.1 >= y.0 && p.1 <= y.1;
    let mut out = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    let flush = |current: &mut Vec<(f64, f64)>, out: &mut Vec<Vec<(f64, f64)>>| {
        if current.len() >= 2 {
            out.push(std::mem::take(current));
        } else {
            current.clear();
        }
    };
    let mut prev: Option<(f64, f64)> = None;
    for p in points {
        let Some(p) = p.filter(|p| p.0.is_finite() && p.1.is_finite()) else {
            flush(&mut current, &mut out);
            prev = None;
            continue;
        };
        match prev {
            None => {
                if inside(p) {
                    current.push(p);
                }
            }
            Some(q) => match clip_segment(q, p, x, y) {
                None => flush(&mut current, &mut out),
                Some((a, b, a_moved, b_moved)) => {
                    if a_moved || current.is_empty() {
                        flush(&mut current, &mut out);
                        current.push(a);
                    }
                    current.push(b);
                    if b_moved {
                        flush(&mut current, &mut out);
                    }
                }
            },
        }
        prev = Some(p);
    }
    flush(&mut current, &mut out);
    out
}

/// Liang–Barsky: the part of segment `a`–`b` inside the rectangle, and whether each end moved.
#[allow(clippy::type_complexity)]
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    x: (f64, f64),
    y: (f64, f64),
) -> Option<((f64, f64), (f64, f64), bool, bool)> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    for (p, q) in [(-dx, a.0 - x.0), (dx, x.1 - a.0), (-dy, a.1 - y.0), (dy, y.1 - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    let at = |t: f64| (a.0 + t * dx, a.1 + t * dy);
    Some((if t0 > 0.0 { at(t0) } else { a }, if t1 < 1.0 { at(t1) } else { b }, t0 > 0.0, t1 < 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_ticks_are_round_and_inside() {
        let a = Axis::linear(0.0, 10.0, 10, false);
        assert_eq!(a.labels.first().map(String::as_str), Some("0"));
        assert_eq!(a.labels.last().map(String::as_str), Some("10"));
        assert!(a.major.iter().all(|m| a.contains(*m)));
        let b = Axis::linear(-0.37, 0.81, 8, true);
        assert!(b.lo <= -0.37 && b.hi >= 0.81);
        assert!(b.labels.iter().all(|l| l.chars().count() <= 4), "{:?}", b.labels);
    }

    #[test]
    fn count_axes_have_whole_ticks() {
        let a = Axis::counts(1.08, 8);
        assert_eq!(a.labels, ["0", "1"]);
        let b = Axis::counts(216.0, 8);
        assert_eq!(b.labels.last().map(String::as_str), Some("200"));
        assert!(Axis::counts(f64::NAN, 8).hi > 0.0);
    }

    #[test]
    fn degenerate_ranges_are_widened() {
        for (lo, hi) in [(0.0, 0.0), (5.0, 5.0), (-1e-320, -1e-320), (3.0, 1.0)] {
            let a = Axis::linear(lo, hi, 8, true);
            assert!(a.hi > a.lo && a.lo.is_finite() && a.hi.is_finite(), "{lo} {hi}: {a:?}");
            assert!(!a.major.is_empty(), "{lo} {hi}");
        }
        let a = Axis::linear(f64::MIN, f64::MAX, 8, true);
        assert!(a.hi > a.lo && a.hi.is_finite());
    }

    #[test]
    fn log_ticks_are_decades_or_short_range_multiples() {
        let a = Axis::log(1e-3, 1e2, 0.0);
        assert_eq!(a.labels, ["0.001", "0.01", "0.1", "1", "10", "100"]);
        let b = Axis::log(1e-12, 1e-8, 0.0);
        assert_eq!(b.labels, ["10⁻¹²", "10⁻¹¹", "10⁻¹⁰", "10⁻⁹", "10⁻⁸"]);
        let c = Axis::log(2.0, 1500.0, 0.0);
        assert_eq!(c.labels, ["2", "5", "10", "20", "50", "100", "200", "500", "1000"]);
        let d = Axis::log(1e-7, 1e-5, 0.0);
        assert_eq!(d.labels, ["10⁻⁷", "2·10⁻⁷", "5·10⁻⁷", "10⁻⁶", "2·10⁻⁶", "5·10⁻⁶", "10⁻⁵"]);
        let short = Axis::log(3.0, 4.0, 0.0);
        assert!(short.major.len() >= 3, "{short:?}");
        let single = Axis::log(7.0, 7.0, 0.05);
        assert!(single.hi > single.lo && single.major.len() >= 2, "{single:?}");
        let e = Axis::log(1e-200, 1e200, 0.0);
        assert!(e.major.len() <= 12, "{e:?}");
        let f = Axis::log(f64::NAN, -1.0, 0.0);
        assert!(f.hi > f.lo && f.hi.is_finite());
    }

    #[test]
    fn tick_and_value_formats() {
        assert_eq!(format_tick(0.30000000000000004, 0.1), "0.3");
        assert_eq!(format_tick(-1e-17, 0.1), "0.0");
        assert_eq!(format_tick(2e7, 1e7), "2e7");
        assert_eq!(format_tick(-0.5, 0.5), "\u{2212}0.5");
        assert_eq!(format_sig(0.0123456, 3), "0.0123");
        assert_eq!(format_sig(1234.5, 3), "1234");
        assert_eq!(format_sig(1e-7, 2), "1.0e\u{2212}7");
        assert_eq!(format_count(200_000), "200\u{2009}000");
        assert_eq!(format_count(999), "999");
        assert_eq!(format_sig(f64::NAN, 2), "NaN");
    }

    #[test]
    fn clipping_cuts_at_the_border() {
        let pts = [(0.0, 0.0), (1.0, 2.0), (2.0, 0.0), (3.0, 0.5)].map(Some);
        let pieces = clip_polyline(pts, (0.0, 3.0), (0.0, 1.0));
        assert_eq!(pieces.len(), 2);
        assert_eq!(pieces[0], vec![(0.0, 0.0), (0.5, 1.0)]);
        assert_eq!(pieces[1], vec![(1.5, 1.0), (2.0, 0.0), (3.0, 0.5)]);
        let broken = [Some((0.0, 0.0)), Some((1.0, 1.0)), None, Some((2.0, 0.0)), Some((3.0, 1.0))];
        assert_eq!(clip_polyline(broken, (0.0, 3.0), (0.0, 1.0)).len(), 2);
        let nan = [Some((0.0, f64::NAN)), Some((1.0, 1.0)), Some((2.0, 0.5))];
        assert_eq!(clip_polyline(nan, (0.0, 3.0), (0.0, 1.0)), vec![vec![(1.0, 1.0), (2.0, 0.5)]]);
        assert!(clip_polyline([], (0.0, 1.0), (0.0, 1.0)).is_empty());
    }
}
