//! The latency breakdown (issue 15): every hop's stages are in the report,
//! add up to the hop, and queue + wake is the hop the report always
//! measured from the publish stamp; getrusage is split into event and quiet ticks.

use crate::util::{Run, assert_success};
use serde_json::Value;

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn the_breakdown_adds_up_to_each_hop() {
    let run = Run::new("breakdown");
    let out = run.etcosim(&["run", "example1-static", "--duration", "2s"]);
    assert_success(&out, "a realtime run");
    let r = run.report();
    assert_eq!(r["status"], "ok", "{r:#}");
    let events = r["events"]["count"].as_u64().unwrap();
    for hop in ["plant_to_detector", "detector_to_controller", "controller_to_plant"] {
        let b = &r["latency_breakdown_ns"][hop];
        let h = &r["latency_ns"][hop];
        for stage in ["compute", "publish", "queue", "wake", "send", "total"] {
            for key in ["p50", "p99", "mean", "count"] {
                assert!(b[stage][key].is_number(), "{hop}.{stage}.{key} missing: {b:#}");
            }
        }
        let count = b["total"]["count"].as_u64().unwrap();
        assert_eq!(b["skipped"], 0, "{hop}: every message carried its stamps");
        assert_eq!(count, h["count"].as_u64().unwrap(), "{hop}: one breakdown per message of the hop");
        assert_eq!(count, if hop == "plant_to_detector" { 2000 } else { events }, "{hop}");
        // Per message the stages add up exactly, so their means add up to the
        // total's (each mean is an exact sum over the count: within 1 ns).
        let parts: f64 = ["compute", "publish", "queue", "wake"].iter().map(|s| f(&b[*s]["mean"])).sum();
        let total = f(&b["total"]["mean"]);
        assert!((parts - total).abs() <= 1.0, "{hop}: stages {parts} ns against the total {total} ns");
        // queue + wake is the hop the receiver measured on its own from the
        // publish stamp (an HdrHistogram of 3 digits: within 0.2 %).
        let after_publish = f(&b["queue"]["mean"]) + f(&b["wake"]["mean"]);
        let hop_mean = f(&h["mean"]);
        assert!(
            (after_publish - hop_mean).abs() <= 2e-3 * hop_mean + 2.0,
            "{hop}: queue + wake {after_publish} ns against latency_ns {hop_mean} ns"
        );
        assert!(f(&b["compute"]["p50"]) > 0.0, "{hop}: the sender computes something");
        assert!(f(&b["send"]["count"]) >= count as f64, "{hop}: every send timed");
    }
    for role in ["plant", "detector", "controller"] {
        let u = &r["processes"][role]["tick_usage"];
        let handled = u["event"]["handled"].as_u64().unwrap() + u["quiet"]["handled"].as_u64().unwrap();
        let expected = match role {
            "controller" => events,
            _ => 2000,
        };
        assert_eq!(handled, expected, "{role}: {u}");
        // Only the predictive wait polls and reports its polls.
        assert!(r["processes"][role].get("poll").is_none(), "{role}: {}", r["processes"][role]);
        for kind in ["event", "quiet"] {
            for key in ["minor_faults", "voluntary_switches", "involuntary_switches"] {
                assert!(u[kind][key].is_u64(), "{role}.{kind}.{key}: {u}");
            }
        }
    }
    assert_eq!(r["processes"]["detector"]["tick_usage"]["event"]["handled"].as_u64(), Some(events));
    // The plant's window of a tick closes at its publish: an update in the
    // last tick's window is never closed.
    let plant_events = r["processes"]["plant"]["tick_usage"]["event"]["handled"].as_u64().unwrap();
    assert!((events - 1..=events).contains(&plant_events), "{plant_events} of {events}");
}
