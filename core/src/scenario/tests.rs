use super::*;

fn err(text: &str) -> String {
    Scenario::from_toml(text, "t").unwrap_err().to_string()
}

#[test]
fn every_builtin_round_trips_through_its_toml() {
    for (name, _) in BUILTINS {
        let s = Scenario::builtin(name).unwrap();
        s.validate().unwrap();
        let text = s.to_toml();
        let back = Scenario::from_toml(&text, "x").unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
        assert_eq!(back, s, "{name}");
    }
}

#[test]
fn default_scenario_is_a_builtin() {
    assert!(Scenario::builtin(DEFAULT_SCENARIO).is_some());
}

#[test]
fn an_empty_file_is_example1_static_with_paper_values() {
    let s = Scenario::from_toml("", "empty").unwrap();
    assert_eq!(s.plant, PlantSpec::Example1 { k: 1.0, c_bar: 0.45 });
    assert_eq!(s.rule, RuleSpec::Paper { kind: PaperKind::Static, params: PaperParams::paper(Example::One) });
}

#[test]
fn unknown_fields_are_rejected_with_their_path() {
    let e = err("[plant]\nmodel = \"example1\"\nspeed = 3\n");
    assert!(e.starts_with("plant.speed = 3: expected nothing: unknown field"), "{e}");
    let e = err("[rule]\nkind = \"static\"\nkappa = 1.0\n");
    assert!(e.contains("rule.kappa"), "{e}");
    assert!(e.contains("rule kind \"static\""), "{e}");
    let e = err("colour = \"red\"\n");
    assert!(e.starts_with("colour = \"red\""), "{e}");
}

#[test]
fn wrong_types_name_the_field_and_the_type() {
    let e = err("[plant]\nk = \"fast\"\n");
    assert_eq!(e, "plant.k = \"fast\": expected a number");
    let e = err("[timing]\nsubsteps = 2.5\n");
    assert!(e.starts_with("timing.substeps = 2.5: expected an integer"), "{e}");
    let e = err("plant = 3\n");
    assert!(e.starts_with("plant = 3: expected a table"), "{e}");
}

#[test]
fn out_of_range_values_name_the_field_and_the_range() {
    assert_eq!(
        err("[rule]\nc = 1.5\n"),
        "rule.c = 1.5: expected c in (0, 0.55) (c + c_bar < 1 for example1)"
    );
    assert!(
        err("[timing]\nrate_hz = 0\n").starts_with("timing.rate_hz = 0.0: expected a rate in (0, 100000] Hz")
    );
    assert!(err("[timing]\nduration_s = -1\n").starts_with("timing.duration_s = -1.0: expected a duration"));
    assert!(
        err("[rule]\nkind = \"discrete\"\ndelta_s = 0\n").starts_with("rule.delta_s = 0.0: expected Δ > 0 s")
    );
    assert!(err("[rule]\nkind = \"relative\"\nsigma = -0.1\n").starts_with("rule.sigma = -0.1"));
    assert!(err("[disturbance]\namplitude = 2\n").starts_with("disturbance.amplitude = 2.0"));
}

#[test]
fn nan_and_infinity_are_rejected() {
    assert_eq!(err("[rule]\nc = nan\n"), "rule.c = nan: expected a finite number");
    assert_eq!(err("[plant]\nx0 = [inf]\n"), "plant.x0[0] = inf: expected a finite number");
}

#[test]
fn dimensions_must_match() {
    let e = err(
        "[plant]\nmodel = \"linear\"\nA = [[0, 1], [-2, 3]]\nB = [[0], [1]]\nK = [[1, -4]]\nx0 = [1, 0, 0]\n",
    );
    assert_eq!(e, "plant.x0 = [1.0, 0.0, 0.0]: expected 2 entries (the state dimension of linear)");
    let e = err(
        "[plant]\nmodel = \"linear\"\nA = [[0, 1], [-2, 3]]\nB = [[0], [1], [2]]\nK = [[1, -4]]\nx0 = [1, 0]\n",
    );
    assert!(e.starts_with("plant.B = 3 rows: expected 2 rows"), "{e}");
    let e =
        err("[plant]\nmodel = \"linear\"\nA = [[0, 1], [-2]]\nB = [[0], [1]]\nK = [[1, -4]]\nx0 = [1, 0]\n");
    assert!(e.starts_with("plant.A[1] = 1 entries: expected 2 entries"), "{e}");
    let e = err(
        "[plant]\nmodel = \"linear\"\nA = [[0, 1], [-2, 3]]\nB = [[0], [1]]\nK = [[1, -4, 0]]\nx0 = [1, 0]\n",
    );
    assert!(e.starts_with("plant.K[0] = 3 entries"), "{e}");
    let e = err("[plant]\nmodel = \"example2\"\nx0 = [1]\n");
    assert!(e.starts_with("plant.x0 = [1.0]: expected 2 entries"), "{e}");
}

#[test]
fn paper_rules_need_an_example_plant() {
    let e = err(
        "[plant]\nmodel = \"linear\"\nA = [[1]]\nB = [[1]]\nK = [[-2]]\nx0 = [1]\n[rule]\nkind = \"static\"\n",
    );
    assert!(e.starts_with("rule.kind = \"static\": expected \"periodic\" or \"relative\""), "{e}");
}

#[test]
fn example2_h_must_stay_in_the_sector() {
    let e = err("[plant]\nmodel = \"example2\"\nh_a = 1.5\nh_b = 0.8\n");
    assert!(
        e.starts_with("plant.h_b = 0.8: expected h(r) = h_a·r + h_b·sin r in the paper's sector [1, 2]"),
        "{e}"
    );
}

#[test]
fn syntax_errors_give_a_line_and_column() {
    let e = Scenario::from_toml("[plant]\nk = = 1\n", "t").unwrap_err();
    match e {
        ScenarioError::Syntax { line, .. } => assert_eq!(line, 2),
        other => panic!("{other:?}"),
    }
}

#[test]
fn overrides_are_checked() {
    let mut s = Scenario::builtin("example1-static").unwrap();
    assert!(s.set_duration(-2.0).unwrap_err().to_string().starts_with("--duration = -2.0"));
    assert!(s.set_rate(f64::NAN).is_err());
    s.set_rate(5000.0).unwrap();
    assert_eq!(s.timing.rate_hz, 5000.0);
}

#[test]
fn paper_parameters_can_be_overridden() {
    let s = Scenario::from_toml(
        "[plant]\nmodel = \"example3\"\n[rule]\nkind = \"discrete\"\nlambda = 0.01\ntheta = 2\n",
        "t",
    )
    .unwrap();
    let RuleSpec::Paper { kind, params } = s.rule else { panic!() };
    assert_eq!(kind, PaperKind::Discrete);
    assert_eq!(params.lambda, 0.01);
    assert_eq!(params.theta, 2.0);
    assert_eq!(params.kappa_hat, 10.0);
    assert_eq!(params.delta_s, 1.0);
}

#[test]
fn a_changed_scenario_is_checked_by_the_same_ranges_as_a_file() {
    let mut s = Scenario::builtin("example1-discrete").unwrap();
    let RuleSpec::Paper { params, .. } = &mut s.rule else { panic!() };
    params.theta = 0.0;
    assert_eq!(s.validate().unwrap_err().to_string(), "rule.theta = 0.0: expected θ > 0");
    let RuleSpec::Paper { params, .. } = &mut s.rule else { panic!() };
    (params.theta, params.l_f) = (1.0, -1.0);
    assert_eq!(s.validate().unwrap_err().to_string(), "rule.l_f = -1.0: expected L_f > 0");
    s.rule = RuleSpec::Periodic { period_s: f64::NAN };
    assert_eq!(s.validate().unwrap_err().to_string(), "rule.period_s = NaN: expected a period > 0 s");
}

fn fleet_err(text: &str) -> String {
    Scenario::fleet_from_toml(text, std::path::Path::new("/nonexistent"), "f").unwrap_err().to_string()
}

#[test]
fn a_fleet_file_names_its_loops_and_phase() {
    let text =
        "name = \"mixed\"\n[fleet]\nloops = [\"example1-static\", \"example2-static\"]\nphase = \"spread\"\n";
    let f = Scenario::fleet_from_toml(text, std::path::Path::new("."), "f").unwrap().unwrap();
    assert_eq!(f.name, "mixed");
    assert_eq!(f.phase, Some(FleetPhase::Spread));
    let names: Vec<_> = f.loops.iter().map(|m| m.scenario.name.as_str()).collect();
    assert_eq!(names, ["example1-static", "example2-static"]);
    assert_eq!(f.loops[1].scenario, Scenario::builtin("example2-static").unwrap());
    // A plain scenario is not a fleet.
    assert_eq!(
        Scenario::fleet_from_toml("[plant]\nmodel = \"example2\"\n", std::path::Path::new("."), "f"),
        Ok(None)
    );
}

#[test]
fn bad_fleet_tables_are_one_line_naming_the_field() {
    let allowed = "expected 1 to 64 scenarios, one per loop (built-in names or scenario files)";
    assert_eq!(fleet_err("[fleet]\nloops = []\n"), format!("fleet.loops = []: {allowed}"));
    assert_eq!(fleet_err("[fleet]\n"), format!("fleet.loops = (missing): {allowed}"));
    let many = vec!["\"example1-static\""; 65].join(", ");
    assert_eq!(
        fleet_err(&format!("[fleet]\nloops = [{many}]\n")),
        format!("fleet.loops = (65 entries): {allowed}")
    );
    assert_eq!(
        fleet_err("[fleet]\nloops = [\"example1-static\", \"nope\"]\n"),
        "fleet.loops[1] = \"nope\": expected a built-in scenario (see `etcosim scenarios`) or a scenario file"
    );
    assert_eq!(
        fleet_err("[fleet]\nloops = [\"example1-static\", 3]\n"),
        "fleet.loops[1] = 3: expected a string"
    );
    assert_eq!(
        fleet_err("[fleet]\nloops = [\"example1-static\"]\nphase = \"diagonal\"\n"),
        "fleet.phase = \"diagonal\": expected \"aligned\" or \"spread\""
    );
    assert!(
        fleet_err("[fleet]\nloops = [\"example1-static\"]\nsize = 3\n")
            .starts_with("fleet.size = 3: expected"),
        "{}",
        fleet_err("[fleet]\nloops = [\"example1-static\"]\nsize = 3\n")
    );
    assert_eq!(
        fleet_err("[fleet]\nloops = [\"example1-static\"]\n[plant]\nmodel = \"example2\"\n"),
        "plant = { model = \"example2\" }: expected nothing beside [fleet] but name and description \
         (each loop's scenario sets its own plant, rule and timing)"
    );
}

#[test]
fn fleet_loops_must_be_plain_scenarios_at_one_rate() {
    struct Dir(std::path::PathBuf);
    impl Dir {
        fn path(&self) -> &std::path::Path {
            &self.0
        }
    }
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
    let dir = Dir(std::env::temp_dir().join(format!("etcosim-fleet-test-{}", std::process::id())));
    std::fs::create_dir_all(dir.path()).unwrap();
    std::fs::write(dir.path().join("inner.toml"), "[fleet]\nloops = [\"example1-static\"]\n").unwrap();
    std::fs::write(dir.path().join("slow.toml"), "[timing]\nrate_hz = 500\n").unwrap();
    std::fs::write(dir.path().join("bad.toml"), "[plant]\nk = \"fast\"\n").unwrap();
    let e = |loops: &str| {
        let text = format!("[fleet]\nloops = [\"example1-static\", {loops}]\n");
        Scenario::fleet_from_toml(&text, dir.path(), "f").unwrap_err().to_string()
    };
    assert_eq!(
        e("\"inner.toml\""),
        "fleet.loops[1] = \"inner.toml\": expected a single loop's scenario, not another fleet (fleets do not nest)"
    );
    assert_eq!(
        e("\"slow.toml\""),
        "fleet.loops[1] = \"slow.toml\": expected a scenario at 1000.0 Hz like fleet.loops[0], not 500.0 Hz \
         (a fleet's plants share one tick grid)"
    );
    assert_eq!(
        e("\"bad.toml\""),
        "fleet.loops[1] = \"bad.toml\": expected a valid scenario (plant.k = \"fast\": expected a number)"
    );
    // A file next to the fleet file is found from there.
    std::fs::write(dir.path().join("ok.toml"), "name = \"mine\"\n[plant]\nmodel = \"example3\"\n").unwrap();
    let f = Scenario::fleet_from_toml("[fleet]\nloops = [\"ok.toml\"]\n", dir.path(), "f").unwrap().unwrap();
    assert_eq!((f.loops[0].entry.as_str(), f.loops[0].scenario.name.as_str()), ("ok.toml", "mine"));
    // A loop's scenario read on its own refuses a [fleet] table.
    assert!(
        err("[fleet]\nloops = [\"example1-static\"]\n")
            .starts_with("fleet = { loops = [\"example1-static\"] }: expected no [fleet] table")
    );
}
