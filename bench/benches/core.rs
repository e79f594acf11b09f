//! Micro-benchmarks of the pure core: one closed-loop tick per example (plant
//! RK4 step with 10 substeps + detector + controller), one RK4 step, one rule
//! evaluation per rule, postcard encode/decode of a report record, and one
//! of the paper's tables reproduced end to end (`reproduce/table2`: Example
//! 2's three rules × 100 initial conditions, adaptive, on all cores;
//! `reproduce/table3`: the same for Example 3, the bulk of `reproduce`).
//!
//! `cargo bench -p bench --bench core` prints the time per iteration; the
//! "tick" group is the ns per closed-loop tick quoted in the README.

// criterion_group! generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use etcosim_core::closed_loop::{ControllerStep, DetectorStep, PlantStep, integrate_span};
use etcosim_core::paper::{ReproduceOptions, reproduce_tables};
use etcosim_core::rule::{LastEvent, TriggerRule};
use etcosim_core::scenario::Scenario;
use etcosim_core::{Input, state_from};
use etcosim_runtime::latency::LatencyHistogram;
use etcosim_runtime::part::{PlantFigures, ProcessPart, RoleFigures, StoredHistogram};
use std::hint::black_box;

const EXAMPLES: [&str; 4] = ["example1-static", "example2-static", "example3-static", "linear-relative"];

fn tick(c: &mut Criterion) {
    let mut g = c.benchmark_group("tick");
    for name in EXAMPLES {
        let s = Scenario::builtin(name).unwrap();
        let m = s.loop_model();
        g.bench_function(BenchmarkId::from_parameter(name), |b| {
            let mut plant =
                PlantStep::new(m.plant.clone(), m.disturbance.clone(), s.x0_state(), s.timing.h(), 10);
            let mut det = DetectorStep::new(m.rule.clone());
            let ctl = ControllerStep::new(m.controller.clone());
            b.iter(|| {
                let (t, x) = (plant.time(), *plant.state());
                if let Some(e) = det.observe(plant.tick(), t, &x) {
                    plant.apply(ctl.on_event(&e.x));
                }
                plant.advance();
                // Keep the state O(1) so the benchmark measures a steady loop.
                if plant.tick().is_multiple_of(5000) {
                    plant = PlantStep::new(
                        m.plant.clone(),
                        m.disturbance.clone(),
                        s.x0_state(),
                        s.timing.h(),
                        10,
                    );
                    det = DetectorStep::new(m.rule.clone());
                }
            })
        });
    }
    g.finish();
}

fn rk4_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("rk4_step");
    for name in EXAMPLES {
        let s = Scenario::builtin(name).unwrap();
        let m = s.loop_model();
        let x0 = s.x0_state();
        let mut u = Input::zeros();
        u[0] = -0.5;
        g.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| integrate_span(&m.plant, &m.disturbance, black_box(&u), 0.0, black_box(&x0), 1e-4, 1))
        });
    }
    g.finish();
}

fn rule_evaluation(c: &mut Criterion) {
    let mut g = c.benchmark_group("rule");
    for name in [
        "example1-periodic",
        "example1-relative",
        "example1-static",
        "example2-static",
        "example3-static",
        "example3-continuous",
        "example3-discrete",
    ] {
        let s = Scenario::builtin(name).unwrap();
        let rule = s.loop_model().rule;
        let last = LastEvent { t: 1.0, x: state_from(&[0.8, 0.3]), index: 7 };
        let x = state_from(&[0.7, 0.35]);
        g.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| rule.fires(black_box(1.2), black_box(&x), black_box(&last)))
        });
    }
    g.finish();
}

fn report_record(c: &mut Criterion) {
    let mut h = LatencyHistogram::new();
    for i in 0..10_000u64 {
        h.record(5_000 + (i * 7919) % 50_000);
    }
    let mut part = ProcessPart::new(etcosim_runtime::config::Role::Plant, 0);
    part.figures = RoleFigures::Plant(PlantFigures {
        ticks: 60_000,
        overruns: 12,
        stale_ticks: 0,
        loop_latency: StoredHistogram::of(&h),
        ..PlantFigures::default()
    });
    let bytes = part.to_bytes();
    let mut g = c.benchmark_group("postcard");
    g.bench_function("encode_part", |b| b.iter(|| black_box(&part).to_bytes()));
    g.bench_function("decode_part", |b| b.iter(|| ProcessPart::from_bytes(black_box(&bytes)).unwrap()));
    g.finish();
}

fn paper_table(c: &mut Criterion) {
    let mut g = c.benchmark_group("reproduce");
    // One iteration is 300 adaptive runs of 100 s: ten samples are enough.
    g.sample_size(10);
    let opts = ReproduceOptions::default();
    g.bench_function("table2", |b| {
        b.iter(|| {
            let out = reproduce_tables(black_box(&[2]), &opts, &|| {});
            assert_eq!(out.rows.len(), 9);
            out.steps
        })
    });
    // Example 3, the table that dominates `reproduce` (about 70 % of its
    // steps: the static rule's 3950 events per run, the stiff x1 mode).
    g.bench_function("table3", |b| {
        b.iter(|| {
            let out = reproduce_tables(black_box(&[3]), &opts, &|| {});
            assert_eq!(out.rows.len(), 9);
            out.steps
        })
    });
    g.finish();
}

criterion_group!(benches, tick, rk4_step, rule_evaluation, report_record, paper_table);
criterion_main!(benches);
