//! Drawing a [`Snapshot`] with ratatui. Nothing here computes a figure; it
//! lays out what the model computed.

use crate::model::{HOPS, Percentiles, Snapshot};
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Paragraph, Row, Table};

/// Draws the whole screen. `error` is a line to show instead of stale data
/// (the run folder went away, for instance).
pub fn draw(frame: &mut Frame, s: &Snapshot, error: Option<&str>) {
    let [head, procs, loop_, latency, messages, foot] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(6),
        Constraint::Length(4),
        Constraint::Length(9),
        Constraint::Length(6),
        Constraint::Min(1),
    ])
    .areas(frame.area());
    let bold = Style::default().add_modifier(Modifier::BOLD);

    let title = format!(
        "etcosim top  {}   {}   t {:.1} s   restarts {}   (q quits)",
        s.run_dir, s.state, s.elapsed_s, s.restarts
    );
    frame.render_widget(Paragraph::new(title).style(bold), head);

    let rows = s.processes.iter().map(|p| {
        Row::new(vec![
            p.role.clone(),
            p.incarnation.to_string(),
            p.pid.to_string(),
            p.status.clone(),
            p.cpu_percent.map_or("–".to_string(), |c| format!("{c:.1}")),
            format!("{:.1}", p.rss_kib as f64 / 1024.0),
            p.restarts.to_string(),
            format!("{:.1} s ago", p.updated_s_ago),
        ])
    });
    let header = Row::new(["role", "incarnation", "pid", "status", "CPU %", "RSS MB", "restarts", "updated"])
        .style(bold);
    let widths = [10, 12, 9, 9, 7, 8, 9, 12].map(Constraint::Length);
    frame.render_widget(Table::new(rows, widths).header(header).block(boxed("processes")), procs);

    let t = &s.ticks;
    let total = t.total.map_or(String::new(), |n| format!(" of {n}"));
    let e = &s.events;
    let ideal = e.ideal.map_or("ideal: not known".to_string(), |i| {
        format!(
            "ideal (sim): {} events, min {}, mean {}",
            i.count,
            ms(i.min_interval_s),
            ms(i.mean_interval_s)
        )
    });
    let lines = vec![
        Line::from(format!("ticks {}{total}   overruns {}   stale ticks {}", t.done, t.overruns, t.stale)),
        Line::from(format!(
            "events {}   last interval {}   min interval {}   {ideal}",
            e.count,
            ms(e.last_interval_s),
            ms(e.min_interval_s)
        )),
    ];
    frame.render_widget(Paragraph::new(lines).block(boxed("loop")), loop_);

    let rows = HOPS.iter().filter_map(|hop| {
        let h = s.latency_ns.get(*hop)?;
        let mut cells = vec![hop.to_string()];
        cells.extend(us_cells(h.last_second));
        cells.extend(us_cells(h.run));
        Some(Row::new(cells))
    });
    let header =
        Row::new(["hop", "1 s: count", "p50", "p99", "max", "run: count", "p50", "p99", "max"]).style(bold);
    let widths = [24, 11, 9, 9, 9, 11, 9, 9, 9].map(Constraint::Length);
    frame.render_widget(Table::new(rows, widths).header(header).block(boxed("latency (µs)")), latency);

    let rows = ["state", "event", "control"].into_iter().filter_map(|ch| {
        let m = s.messages.get(ch)?;
        Some(Row::new(vec![ch.to_string(), m.sent.to_string(), m.received.to_string(), m.lost.to_string()]))
    });
    let header = Row::new(["channel", "sent", "received", "lost (or in flight)"]).style(bold);
    let widths = [10, 10, 10, 20].map(Constraint::Length);
    frame.render_widget(Table::new(rows, widths).header(header).block(boxed("messages")), messages);

    let mut notes: Vec<Line> = Vec::new();
    if let Some(err) = error {
        notes.push(Line::from(err.to_string()).style(bold));
    }
    notes.push(Line::from(match s.state.as_str() {
        "finished" => "the run has finished: report.json is written (what is shown is final)",
        "ended" => "no process of the run is left and there is no report (yet)",
        "waiting" => "waiting for the processes to start their loops",
        _ => "running",
    }));
    for i in s.incarnations.iter().filter(|i| i.status != "running") {
        let replaced = s.incarnations.iter().any(|j| j.role == i.role && j.incarnation > i.incarnation);
        let after = if replaced { ", restarted" } else { "" };
        notes.push(Line::from(format!("{} {} (pid {}) {}{after}", i.role, i.incarnation, i.pid, i.status)));
    }
    frame.render_widget(Paragraph::new(notes), foot);
}

fn boxed(title: &str) -> Block<'_> {
    Block::default().borders(Borders::ALL).title(title)
}

fn ms(s: Option<f64>) -> String {
    s.map_or("–".to_string(), |s| format!("{:.2} ms", s * 1e3))
}

fn us_cells(p: Option<Percentiles>) -> [String; 4] {
    let us = |ns: u64| format!("{:.1}", ns as f64 / 1e3);
    match p {
        Some(p) => [p.count.to_string(), us(p.p50), us(p.p99), us(p.max)],
        None => ["0".to_string(), "–".into(), "–".into(), "–".into()],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Events, HopLatency, Messages, ProcessView, Ticks};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use std::collections::BTreeMap;

    #[test]
    fn the_screen_shows_the_counts_and_the_restart() {
        let p = |role: &str, inc: u32, status: &str| ProcessView {
            role: role.into(),
            incarnation: inc,
            pid: 42,
            status: status.into(),
            cpu_percent: Some(1.5),
            rss_kib: 9000,
            updated_s_ago: 0.1,
            restarts: inc,
        };
        let hop = Percentiles { count: 12, p50: 15_200, p99: 46_600, max: 302_300 };
        let s = Snapshot {
            run_dir: "runs/x".into(),
            state: "running".into(),
            elapsed_s: 3.0,
            processes: vec![
                p("plant", 0, "running"),
                p("detector", 1, "running"),
                p("controller", 0, "running"),
            ],
            ticks: Ticks { done: 3000, total: Some(10_000), overruns: 2, stale: 9 },
            events: Events {
                count: 13,
                last_interval_s: Some(0.25),
                min_interval_s: Some(0.231),
                ideal: None,
            },
            latency_ns: BTreeMap::from([("loop".into(), HopLatency { last_second: None, run: Some(hop) })]),
            messages: BTreeMap::from([("state".into(), Messages { sent: 3000, received: 2990, lost: 10 })]),
            restarts: 1,
            incarnations: vec![],
        };
        let mut term = Terminal::new(TestBackend::new(120, 40)).unwrap();
        term.draw(|f| draw(f, &s, None)).unwrap();
        let screen: String = term.backend().buffer().content().iter().map(|c| c.symbol()).collect();
        for want in
            ["events 13", "min interval 231.00 ms", "ticks 3000 of 10000", "detector", "302.3", "2990"]
        {
            assert!(screen.contains(want), "{want} missing from the screen");
        }
    }
}
