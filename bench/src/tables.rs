//! The tables printed to stdout (and kept in `tables.txt`).
//!
//! Values are µs. Every table is preceded by the machine, the pinning, the
//! scheduler policy and the wait strategy it was measured with; iceoryx2
//! rows carry `iceoryx2 / baseline` ratios (below 1×: iceoryx2 is faster).

use std::fmt::Write;

use crate::results::{BenchTransport, Row};

/// Nanoseconds as µs with one decimal.
pub fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1e3)
}

/// A ratio as `0.45×`, or `–`.
pub fn times(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => {
            if v >= 100.0 {
                format!("{v:.0}×")
            } else if v >= 10.0 {
                format!("{v:.1}×")
            } else {
                format!("{v:.2}×")
            }
        }
        _ => "–".into(),
    }
}

/// A section title with its context lines.
pub fn heading(out: &mut String, title: &str, context: &[String]) {
    let _ = writeln!(out);
    let _ = writeln!(out, "== {title} ==");
    for c in context {
        let _ = writeln!(out, "{c}");
    }
}

/// A latency table: one line per row, labelled by `label`, with the ratio columns.
pub fn latency_table(out: &mut String, label_title: &str, rows: &[&Row], label: &dyn Fn(&Row) -> String) {
    let labels: Vec<String> = rows.iter().map(|r| label(r)).collect();
    let w = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0).max(label_title.chars().count());
    let _ = writeln!(
        out,
        "{:<w$} {:<9} {:>8} {:>8} {:>8} {:>8} {:>9} {:>9} {:>8} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8}",
        label_title,
        "transport",
        "min",
        "p50",
        "p90",
        "p99",
        "p99.9",
        "max",
        "count",
        "cpu%",
        "other%",
        "p50/uds",
        "p50/cb",
        "p99/uds",
        "p99/cb",
    );
    for (r, l) in rows.iter().zip(&labels) {
        let s = r.summary();
        if s.count == 0 {
            let why = r.error.as_deref().unwrap_or("no samples");
            let _ = writeln!(out, "{l:<w$} {:<9} FAILED: {why}", r.transport.name());
            continue;
        }
        let ratio = |t: BenchTransport, p99: bool| {
            if r.transport != BenchTransport::Iceoryx2 {
                return String::new();
            }
            times(r.ratios.get(&t).map(|x| if p99 { x.p99 } else { x.p50 }))
        };
        let _ = writeln!(
            out,
            "{l:<w$} {:<9} {:>8} {:>8} {:>8} {:>8} {:>9} {:>9} {:>8} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8}",
            r.transport.name(),
            us(s.min),
            us(s.p50),
            us(s.p90),
            us(s.p99),
            us(s.p999),
            us(s.max),
            s.count,
            r.cpu_percent.map(|c| format!("{c:.1}")).unwrap_or_default(),
            r.other_busy_percent().map(|c| format!("{c:.0}")).unwrap_or_default(),
            ratio(BenchTransport::Uds, false),
            ratio(BenchTransport::Crossbeam, false),
            ratio(BenchTransport::Uds, true),
            ratio(BenchTransport::Crossbeam, true),
        );
    }
}

/// The notes of `rows`, one line per distinct note, naming the rows it is about.
pub fn notes(out: &mut String, rows: &[&Row], label: &dyn Fn(&Row) -> String) {
    let mut distinct: Vec<(&str, Vec<String>)> = Vec::new();
    for r in rows {
        for n in &r.notes {
            let who = format!("{} {}", label(r), r.transport.name());
            match distinct.iter_mut().find(|(text, _)| *text == n.as_str()) {
                Some((_, whos)) => whos.push(who),
                None => distinct.push((n.as_str(), vec![who])),
            }
        }
    }
    for (text, whos) in distinct {
        let _ = writeln!(out, "  note ({}): {text}", whos.join(", "));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::{Part, Placement};

    #[test]
    fn tables_print_values_ratios_and_failures() {
        let mut a = Row::new(
            Part::Hop,
            "one_way",
            BenchTransport::Iceoryx2,
            "block",
            Placement::SameCore,
            "SCHED_OTHER",
            "s",
            1,
        );
        a.hist.record(3_000);
        let mut b = a.clone();
        b.transport = BenchTransport::Uds;
        b.hist.record(9_000);
        let mut c = a.clone();
        c.transport = BenchTransport::Crossbeam;
        c.hist.reset();
        c.error = Some("child died".into());
        let mut rows = vec![a, b, c];
        crate::results::fill_ratios(&mut rows);
        let refs: Vec<&Row> = rows.iter().collect();
        let mut out = String::new();
        latency_table(&mut out, "metric", &refs, &|r| r.metric.clone());
        assert!(out.contains("p50/uds"), "{out}");
        assert!(out.contains("3.0"), "{out}");
        assert!(out.contains("FAILED: child died"), "{out}");
        assert_eq!(times(Some(0.456)), "0.46×");
        assert_eq!(times(None), "–");
    }
}
