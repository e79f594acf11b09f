//! The rows every part produces, and the ratios between transports.
//!
//! A [`Row`] is one latency distribution of one configuration: part
//! (`hop`, `loop`, `payload`), metric (`one_way`, `round_trip`, `loop`, a
//! hop of the loop, `timer_lateness`), transport, wait strategy, placement,
//! scheduler, rule and rate (loop), payload. The rows are what the tables
//! print and what `summary.json` and `results.csv` hold.
//!
//! Ratios put every iceoryx2 figure next to its baselines: for each iceoryx2
//! row, the rows that differ only in the transport (Unix sockets,
//! crossbeam) give `iceoryx2 / baseline` for p50, p99, p99.9 and max
//! (below 1: iceoryx2 is faster).

use std::collections::BTreeMap;

use etcosim_core::report::LatencySummary;
use etcosim_ipc::TransportKind;
use etcosim_runtime::latency::LatencyHistogram;
use serde::Serialize;
use serde_json::{Map, Value, json};

/// Which part of the benchmark a row belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Part {
    /// Two-process ping-pong of a `StateSample`.
    Hop,
    /// The real plant/detector/controller loop.
    Loop,
    /// Ping-pong of payloads of growing size.
    Payload,
}

impl Part {
    /// `"hop"`, `"loop"`, `"payload"`.
    pub fn name(self) -> &'static str {
        match self {
            Part::Hop => "hop",
            Part::Loop => "loop",
            Part::Payload => "payload",
        }
    }
}

/// The transports the benchmark compares (the summary's `transport` values).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BenchTransport {
    /// iceoryx2 zero-copy shared memory between processes.
    Iceoryx2,
    /// Unix domain sockets (`SOCK_SEQPACKET`) between processes: the copying baseline.
    Uds,
    /// crossbeam channels between threads of one process: the no-IPC baseline.
    Crossbeam,
    /// Zenoh over loopback TCP between processes: the transport across hosts.
    Zenoh,
}

impl BenchTransport {
    /// All four, iceoryx2 first (table order).
    pub const ALL: [BenchTransport; 4] =
        [BenchTransport::Iceoryx2, BenchTransport::Uds, BenchTransport::Crossbeam, BenchTransport::Zenoh];
    /// The baselines.
    pub const BASELINES: [BenchTransport; 3] =
        [BenchTransport::Uds, BenchTransport::Crossbeam, BenchTransport::Zenoh];

    /// Parses a `--transport` value: `iceoryx2`, `uds`, `crossbeam` (or `in-process`) or `zenoh`.
    pub fn parse(value: &str) -> Result<Self, String> {
        match value.trim() {
            "iceoryx2" | "iox2" => Ok(BenchTransport::Iceoryx2),
            "uds" | "unix" => Ok(BenchTransport::Uds),
            "crossbeam" | "in-process" | "local" => Ok(BenchTransport::Crossbeam),
            "zenoh" => Ok(BenchTransport::Zenoh),
            other => Err(format!(
                "invalid --transport value {other:?} (expected iceoryx2, uds, crossbeam or zenoh, comma-separated)"
            )),
        }
    }

    /// `"iceoryx2"`, `"uds"`, `"crossbeam"`, `"zenoh"`.
    pub fn name(self) -> &'static str {
        match self {
            BenchTransport::Iceoryx2 => "iceoryx2",
            BenchTransport::Uds => "uds",
            BenchTransport::Crossbeam => "crossbeam",
            BenchTransport::Zenoh => "zenoh",
        }
    }

    /// The IPC layer's transport.
    pub fn kind(self) -> TransportKind {
        match self {
            BenchTransport::Iceoryx2 => TransportKind::Iceoryx2,
            BenchTransport::Uds => TransportKind::UnixSocket,
            BenchTransport::Crossbeam => TransportKind::InProcess,
            BenchTransport::Zenoh => TransportKind::Zenoh,
        }
    }

    /// Short column label: `iox2`, `uds`, `cb`, `zen`.
    pub fn short(self) -> &'static str {
        match self {
            BenchTransport::Iceoryx2 => "iox2",
            BenchTransport::Uds => "uds",
            BenchTransport::Crossbeam => "cb",
            BenchTransport::Zenoh => "zen",
        }
    }
}

/// Where the communicating processes (or threads) run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Placement {
    /// All pinned to one CPU.
    SameCore,
    /// One on the first CPU, the other on the second.
    SplitCores,
    /// Not pinned: the scheduler places them.
    Unpinned,
}

impl Placement {
    /// `"same-core"`, `"split-cores"`, `"unpinned"`.
    pub fn name(self) -> &'static str {
        match self {
            Placement::SameCore => "same-core",
            Placement::SplitCores => "split-cores",
            Placement::Unpinned => "unpinned",
        }
    }

    /// Short form for ids.
    pub fn slug(self) -> &'static str {
        match self {
            Placement::SameCore => "same",
            Placement::SplitCores => "split",
            Placement::Unpinned => "unpinned",
        }
    }
}

/// One measured distribution of one configuration.
#[derive(Clone, Debug)]
pub struct Row {
    /// The part.
    pub part: Part,
    /// What was measured: `one_way`, `round_trip`, `loop`, `plant_to_detector`,
    /// `detector_to_controller`, `controller_to_plant`, `timer_lateness`.
    pub metric: String,
    /// The transport.
    pub transport: BenchTransport,
    /// `block`, `spin-then-block` or `busy-poll`.
    pub wait: String,
    /// The placement.
    pub placement: Placement,
    /// The scheduler policy, e.g. `SCHED_OTHER` or `SCHED_FIFO 50/51/52`.
    pub sched: String,
    /// Loop rows: `every-tick` or `paper`.
    pub rule: Option<String>,
    /// Loop rows: the tick rate.
    pub rate_hz: Option<u32>,
    /// What the payload is, e.g. `StateSample`.
    pub payload: String,
    /// Size of the message in bytes.
    pub payload_bytes: u64,
    /// The distribution, ns.
    pub hist: LatencyHistogram,
    /// CPU time of all participants over wall time, % of one core.
    pub cpu_percent: Option<f64>,
    /// The `.hlog` interval log (text), if the row has one.
    pub hlog: Option<String>,
    /// Why the row has no data, when the measurement failed.
    pub error: Option<String>,
    /// Remarks printed under the table (spin timeouts, time cap…).
    pub notes: Vec<String>,
    /// More keys for `summary.json` (overruns, processes, run id…).
    pub extra: Map<String, Value>,
    /// iceoryx2 rows: ratios to each baseline, filled by [`fill_ratios`].
    pub ratios: BTreeMap<BenchTransport, Ratio>,
}

/// `iceoryx2 / baseline` for the main percentiles.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Ratio {
    /// p50 ratio.
    pub p50: f64,
    /// p99 ratio.
    pub p99: f64,
    /// p99.9 ratio.
    pub p999: f64,
    /// max ratio.
    pub max: f64,
}

/// The configuration of a row without its transport: rows with equal keys are compared.
type GroupKey = (Part, String, String, Placement, String, Option<String>, Option<u32>, u64);

impl Row {
    /// A row with an empty histogram; the caller fills in the data.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        part: Part,
        metric: &str,
        transport: BenchTransport,
        wait: &str,
        placement: Placement,
        sched: &str,
        payload: &str,
        payload_bytes: u64,
    ) -> Self {
        Row {
            part,
            metric: metric.to_string(),
            transport,
            wait: wait.to_string(),
            placement,
            sched: sched.to_string(),
            rule: None,
            rate_hz: None,
            payload: payload.to_string(),
            payload_bytes,
            hist: LatencyHistogram::new(),
            cpu_percent: None,
            hlog: None,
            error: None,
            notes: Vec::new(),
            extra: Map::new(),
            ratios: BTreeMap::new(),
        }
    }

    /// Records how busy the machine was while the row ran (call after
    /// setting `cpu_percent`): all processes, steal, and everything not the
    /// row's own processes (`other_busy_percent`, what competed with it).
    /// Notes it when other processes took a quarter of a core or more, or
    /// ran with a real-time policy: the row's tail then reflects them.
    pub fn record_machine_load(&mut self, b: crate::machine::Busy, c: &crate::machine::Competition) {
        let other = (b.busy_percent - self.cpu_percent.unwrap_or(0.0)).max(0.0);
        self.extra.insert("machine_busy_percent".into(), json!(round3(b.busy_percent)));
        self.extra.insert("steal_percent".into(), json!(round3(b.steal_percent)));
        self.extra.insert("other_busy_percent".into(), json!(round3(other)));
        self.extra.insert(
            "competitors".into(),
            json!(c.top.iter().map(|(n, p)| json!({ "process": n, "cpu_percent": p })).collect::<Vec<_>>()),
        );
        self.extra.insert("foreign_realtime_tasks".into(), json!(c.realtime));
        if other >= 25.0 {
            let top: Vec<String> = c.top.iter().take(3).map(|(n, p)| format!("{n} {p:.0}%")).collect();
            let who =
                if top.is_empty() { String::new() } else { format!(" (long-lived: {})", top.join(", ")) };
            self.notes.push(format!(
                "measured under load: other processes used {other:.0}% of a core meanwhile{who}"
            ));
        }
        if !c.realtime.is_empty() {
            self.notes.push(format!("foreign real-time processes were running: {}", c.realtime.join(", ")));
        }
    }

    /// CPU use of everything else on the machine while the row ran, % of one core.
    pub fn other_busy_percent(&self) -> Option<f64> {
        self.extra.get("other_busy_percent").and_then(Value::as_f64)
    }

    /// The row's percentiles.
    pub fn summary(&self) -> LatencySummary {
        self.hist.summary()
    }

    /// A file-name-safe unique id, e.g. `hop-iceoryx2-block-same-one_way` or
    /// `loop-every-tick-1000hz-same-other-uds-loop`.
    pub fn id(&self) -> String {
        let mut parts: Vec<String> = vec![self.part.name().into()];
        match self.part {
            Part::Hop => {
                parts.push(self.wait_slug());
                parts.push(self.placement.slug().into());
                if let Some(hz) = self.rate_hz {
                    parts.push(format!("paced{hz}hz"));
                }
            }
            Part::Payload => {
                parts.push(self.extra.get("payload_slug").and_then(Value::as_str).unwrap_or("x").into());
                parts.push(self.wait_slug());
                parts.push(self.placement.slug().into());
            }
            Part::Loop => {
                parts.push(self.rule.clone().unwrap_or_default());
                parts.push(format!("{}hz", self.rate_hz.unwrap_or(0)));
                parts.push(self.placement.slug().into());
                parts.push(self.extra.get("sched_slug").and_then(Value::as_str).map_or_else(
                    || if self.sched.starts_with("SCHED_FIFO") { "fifo".into() } else { "other".into() },
                    str::to_string,
                ));
                parts.push(self.wait_slug());
            }
        }
        parts.push(self.transport.name().into());
        parts.push(self.metric.clone());
        parts.join("-")
    }

    fn wait_slug(&self) -> String {
        self.extra.get("wait_slug").and_then(Value::as_str).unwrap_or(&self.wait).to_string()
    }

    fn group_key(&self) -> GroupKey {
        (
            self.part,
            self.metric.clone(),
            self.wait_slug(),
            self.placement,
            self.sched.clone(),
            self.rule.clone(),
            self.rate_hz,
            self.payload_bytes,
        )
    }

    /// The row as `summary.json` holds it: the contract keys
    /// (`part`, `transport`, `wait`, `placement`, `rate_hz`, `payload_bytes`,
    /// `p50_ns`, `p99_ns`, `p999_ns`, `max_ns`, `count`, `cpu_percent`),
    /// then extra keys. Percentiles are `null` when the row has no data.
    pub fn to_json(&self) -> Value {
        let s = self.summary();
        let has = s.count > 0;
        let n = |v: u64| if has { json!(v) } else { Value::Null };
        let mut m = Map::new();
        m.insert("part".into(), json!(self.part.name()));
        m.insert("transport".into(), json!(self.transport.name()));
        m.insert("wait".into(), json!(self.wait));
        m.insert("placement".into(), json!(self.placement.name()));
        m.insert("rate_hz".into(), self.rate_hz.map_or(Value::Null, |r| json!(r)));
        m.insert("payload_bytes".into(), json!(self.payload_bytes));
        m.insert("p50_ns".into(), n(s.p50));
        m.insert("p99_ns".into(), n(s.p99));
        m.insert("p999_ns".into(), n(s.p999));
        m.insert("max_ns".into(), n(s.max));
        m.insert("count".into(), json!(s.count));
        m.insert("cpu_percent".into(), self.cpu_percent.map_or(Value::Null, |c| json!(round3(c))));
        m.insert("id".into(), json!(self.id()));
        m.insert("metric".into(), json!(self.metric));
        m.insert("sched".into(), json!(self.sched));
        m.insert("rule".into(), self.rule.as_ref().map_or(Value::Null, |r| json!(r)));
        m.insert("payload".into(), json!(self.payload));
        m.insert("min_ns".into(), n(s.min));
        m.insert("p90_ns".into(), n(s.p90));
        m.insert("mean_ns".into(), if has { json!(round3(s.mean)) } else { Value::Null });
        if !self.ratios.is_empty() {
            let r: Map<String, Value> =
                self.ratios.iter().map(|(t, r)| (t.name().to_string(), json!(r))).collect();
            m.insert("ratio_to".into(), Value::Object(r));
        }
        if let Some(e) = &self.error {
            m.insert("error".into(), json!(e));
        }
        if !self.notes.is_empty() {
            m.insert("notes".into(), json!(self.notes));
        }
        for (k, v) in &self.extra {
            if !k.ends_with("_slug") {
                m.insert(k.clone(), v.clone());
            }
        }
        Value::Object(m)
    }
}

/// Rounds to 3 decimals for the JSON output.
pub fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// Fills [`Row::ratios`] of every iceoryx2 row from the baseline rows of the same configuration.
pub fn fill_ratios(rows: &mut [Row]) {
    let mut baselines: BTreeMap<(GroupKey, BenchTransport), LatencySummary> = BTreeMap::new();
    for r in rows.iter().filter(|r| r.transport != BenchTransport::Iceoryx2) {
        let s = r.summary();
        if s.count > 0 {
            baselines.insert((r.group_key(), r.transport), s);
        }
    }
    for r in rows.iter_mut().filter(|r| r.transport == BenchTransport::Iceoryx2) {
        r.ratios.clear();
        let s = r.summary();
        if s.count == 0 {
            continue;
        }
        for b in BenchTransport::BASELINES {
            if let Some(base) = baselines.get(&(r.group_key(), b)) {
                let q = |a: u64, b: u64| if b == 0 { f64::NAN } else { round3(a as f64 / b as f64) };
                r.ratios.insert(
                    b,
                    Ratio {
                        p50: q(s.p50, base.p50),
                        p99: q(s.p99, base.p99),
                        p999: q(s.p999, base.p999),
                        max: q(s.max, base.max),
                    },
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: BenchTransport, v: u64) -> Row {
        let mut r = Row::new(
            Part::Hop,
            "one_way",
            t,
            "block",
            Placement::SameCore,
            "SCHED_OTHER",
            "StateSample",
            288,
        );
        for _ in 0..10 {
            r.hist.record(v);
        }
        r
    }

    #[test]
    fn ratios_compare_equal_configurations_only() {
        let mut other = row(BenchTransport::Uds, 1000);
        other.placement = Placement::SplitCores;
        let mut rows = vec![row(BenchTransport::Iceoryx2, 2000), row(BenchTransport::Uds, 4000), other];
        fill_ratios(&mut rows);
        let r = rows[0].ratios[&BenchTransport::Uds];
        assert!((r.p50 - 0.5).abs() < 0.01, "{r:?}");
        assert!(!rows[0].ratios.contains_key(&BenchTransport::Crossbeam));
        assert!(rows[1].ratios.is_empty());
    }

    #[test]
    fn json_rows_have_the_contract_keys() {
        let mut r = row(BenchTransport::Iceoryx2, 1000);
        r.cpu_percent = Some(12.5);
        let v = r.to_json();
        for k in [
            "part",
            "transport",
            "wait",
            "placement",
            "rate_hz",
            "payload_bytes",
            "p50_ns",
            "p99_ns",
            "p999_ns",
            "max_ns",
            "count",
            "cpu_percent",
        ] {
            assert!(v.get(k).is_some(), "{k} missing in {v}");
        }
        assert_eq!(v["rate_hz"], Value::Null);
        assert_eq!(v["part"], "hop");
        assert_eq!(v["id"], "hop-block-same-iceoryx2-one_way");
        let empty =
            Row::new(Part::Loop, "loop", BenchTransport::Uds, "block", Placement::SameCore, "x", "y", 1);
        assert_eq!(empty.to_json()["p50_ns"], Value::Null);
    }
}
