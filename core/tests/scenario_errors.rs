//! The one-line messages users see for bad scenario files, exactly as they read
//! before the scenario became serde types (captured from that reader): every
//! section, every kind of mistake (wrong type, unknown field, out of range,
//! mismatched dimensions, bad syntax).

use etcosim_core::scenario::Scenario;

/// (file text with `\\n` for newlines, the error message).
const CASES: &[(&str, &str)] = &[
    ("name = 3", "name = 3: expected a string"),
    ("description = [1]", "description = [1]: expected a string"),
    (
        "colour = \"red\"",
        "colour = \"red\": expected nothing: unknown field at the top level; known fields: description, disturbance, initial_conditions, name, plant, rule, timing",
    ),
    ("plant = 3", "plant = 3: expected a table ([section])"),
    ("rule = [1, 2]", "rule = [1, 2]: expected a table ([section])"),
    ("disturbance = \"x\"", "disturbance = \"x\": expected a table ([section])"),
    ("timing = 1.5", "timing = 1.5: expected a table ([section])"),
    ("initial_conditions = true", "initial_conditions = true: expected a table ([section])"),
    (
        "plant = [1111111111, 2222222222, 3333333333, 4444444444, 5555555555, 6666666666, 7777777777]",
        "plant = [1111111111, 2222222222, 3333333333, 4444444444, 5555555555,…: expected a table ([section])",
    ),
    ("[plant]\\nk = = 1", "scenario is not valid TOML (line 2, column 5): extra `=`, expected nothing"),
    ("[plant\\n", "scenario is not valid TOML (line 1, column 7): unclosed table, expected `]`"),
    (
        "[plant]\\nmodel = \"x\"",
        "plant.model = \"x\": expected one of \"example1\", \"example2\", \"example3\", \"linear\"",
    ),
    ("[plant]\\nmodel = 3", "plant.model = 3: expected a string"),
    ("[plant]\\nk = \"fast\"", "plant.k = \"fast\": expected a number"),
    ("[plant]\\nk = 0", "plant.k = 0.0: expected a gain k > 0"),
    ("[plant]\\nk = -1.5", "plant.k = -1.5: expected a gain k > 0"),
    ("[plant]\\nc_bar = 1", "plant.c_bar = 1.0: expected c_bar in (0, 1)"),
    (
        "[plant]\\nspeed = 3",
        "plant.speed = 3: expected nothing: unknown field for plant model \"example1\"; known fields: c_bar, k, model, x0",
    ),
    (
        "[plant]\\nh_a = 1.5",
        "plant.h_a = 1.5: expected nothing: unknown field for plant model \"example1\"; known fields: c_bar, k, model, x0",
    ),
    ("[plant]\\nx0 = [1, 2]", "plant.x0 = [1.0, 2.0]: expected 1 entries (the state dimension of example1)"),
    ("[plant]\\nx0 = \"a\"", "plant.x0 = \"a\": expected an array of numbers, e.g. [1.0, 0.0]"),
    ("[plant]\\nx0 = [1, \"a\"]", "plant.x0[1] = \"a\": expected a number"),
    ("[plant]\\nx0 = [inf]", "plant.x0[0] = inf: expected a finite number"),
    ("[plant]\\nx0 = [[1]]", "plant.x0[0] = [1]: expected a number"),
    (
        "[plant]\\nmodel = \"example2\"\\nc_bar = 0.3",
        "plant.c_bar = 0.3: expected c_bar in (0, 0.2) (c0 = 5·c_bar < 1)",
    ),
    (
        "[plant]\\nmodel = \"example2\"\\nh_a = 3",
        "plant.h_b = 0.5: expected h(r) = h_a·r + h_b·sin r in the paper's sector [1, 2], i.e. 1 ≤ h_a − |h_b| and h_a + |h_b| ≤ 2 (h_a = 3.0)",
    ),
    (
        "[plant]\\nmodel = \"example2\"\\nh_a = 1.5\\nh_b = 0.8",
        "plant.h_b = 0.8: expected h(r) = h_a·r + h_b·sin r in the paper's sector [1, 2], i.e. 1 ≤ h_a − |h_b| and h_a + |h_b| ≤ 2 (h_a = 1.5)",
    ),
    ("[plant]\\nmodel = \"example2\"\\nh_a = \"x\"", "plant.h_a = \"x\": expected a number"),
    ("[plant]\\nmodel = \"example2\"\\nh_b = nan", "plant.h_b = nan: expected a finite number"),
    ("[plant]\\nmodel = \"example2\"\\nk = 0", "plant.k = 0.0: expected a gain k > 0"),
    (
        "[plant]\\nmodel = \"example2\"\\nx0 = [1]",
        "plant.x0 = [1.0]: expected 2 entries (the state dimension of example2)",
    ),
    (
        "[plant]\\nmodel = \"example2\"\\na = 1",
        "plant.a = 1: expected nothing: unknown field for plant model \"example2\"; known fields: c_bar, h_a, h_b, k, model, x0",
    ),
    ("[plant]\\nmodel = \"example3\"\\na = 0", "plant.a = 0.0: expected a > 0"),
    (
        "[plant]\\nmodel = \"example3\"\\nb = 0.2",
        "plant.b = 0.2: expected b > 1/4 (the paper's condition for Q)",
    ),
    ("[plant]\\nmodel = \"example3\"\\nc_bar = 1.5", "plant.c_bar = 1.5: expected c_bar in (0, 1)"),
    (
        "[plant]\\nmodel = \"example3\"\\nk = 1",
        "plant.k = 1: expected nothing: unknown field for plant model \"example3\"; known fields: a, b, c_bar, model, x0",
    ),
    ("[plant]\\nmodel = \"linear\"", "plant.A = (missing): expected the n×n matrix A of a linear plant"),
    ("[plant]\\nmodel = \"linear\"\\nA = []", "plant.A = 0 rows: expected between 1 and 8 rows"),
    (
        "[plant]\\nmodel = \"linear\"\\nA = 3",
        "plant.A = 3: expected an array of rows, e.g. [[0.0, 1.0], [-2.0, 3.0]]",
    ),
    ("[plant]\\nmodel = \"linear\"\\nA = [3]", "plant.A[0] = 3: expected a row: an array of numbers"),
    ("[plant]\\nmodel = \"linear\"\\nA = [[1, \"a\"]]", "plant.A[0][1] = \"a\": expected a number"),
    ("[plant]\\nmodel = \"linear\"\\nA = [[nan]]", "plant.A[0][0] = nan: expected a finite number"),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2]]\\nB = [[0], [1]]\\nK = [[1, -4]]\\nx0 = [1, 0]",
        "plant.A[1] = 1 entries: expected 2 entries (A must be square)",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[1,0,0,0,0,0,0,0,0],[1],[1],[1],[1],[1],[1],[1],[1]]",
        "plant.A = 9 rows: expected between 1 and 8 rows",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]",
        "plant.B = (missing): expected the n×m matrix B of a linear plant",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1], [2]]\\nK = [[1, -4]]\\nx0 = [1, 0]",
        "plant.B = 3 rows: expected 2 rows (A is 2×2)",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[], []]",
        "plant.B[0] = 0 entries: expected between 1 and 4 inputs",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0,0,0,0,0], [1,0,0,0,0]]",
        "plant.B[0] = 5 entries: expected between 1 and 4 inputs",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1, 2]]",
        "plant.B[1] = 2 entries: expected 1 entries (as B[0])",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]",
        "plant.K = (missing): expected the m×n gain K of u = K·x",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4], [1, 1]]",
        "plant.K = 2 rows: expected 1 rows (B has 1 columns)",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4, 0]]\\nx0 = [1, 0]",
        "plant.K[0] = 3 entries: expected 2 entries (A is 2×2)",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4]]\\ndisturbance_gain = -1",
        "plant.disturbance_gain = -1.0: expected ĉ ≥ 0",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4]]\\ndisturbance_direction = [1]",
        "plant.disturbance_direction = [1.0]: expected 2 entries",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4]]\\ndisturbance_direction = [0, 0]",
        "plant.disturbance_direction = [0.0, 0.0]: expected a non-zero vector",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4]]",
        "plant.x0 = (missing): expected 2 entries for a linear plant",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4]]\\nx0 = [1, 0, 0]",
        "plant.x0 = [1.0, 0.0, 0.0]: expected 2 entries (the state dimension of linear)",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4]]\\nx0 = [1, 0]\\nk = 1",
        "plant.k = 1: expected nothing: unknown field for plant model \"linear\"; known fields: A, B, K, disturbance_direction, disturbance_gain, model, x0",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4]]\\nx0 = [1, 0]\\n[rule]\\nkind = \"static\"",
        "rule.kind = \"static\": expected \"periodic\" or \"relative\" for a linear plant (the paper's rules are instantiated for examples 1–3)",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4]]\\nx0 = [1, 0]\\n[rule]\\nsigma = 0",
        "rule.sigma = 0.0: expected σ > 0",
    ),
    (
        "[plant]\\nmodel = \"linear\"\\nA = [[0, 1], [-2, 3]]\\nB = [[0], [1]]\\nK = [[1, -4]]\\nx0 = [1, 0]\\n[rule]\\nc = 0.5",
        "rule.c = 0.5: expected nothing: unknown field for rule kind \"relative\" on linear; known fields: kind, sigma",
    ),
    (
        "[rule]\\nkind = \"x\"",
        "rule.kind = \"x\": expected one of \"periodic\", \"relative\", \"static\", \"continuous\", \"discrete\"",
    ),
    ("[rule]\\nkind = 3", "rule.kind = 3: expected a string"),
    ("[rule]\\nkind = \"periodic\"\\nperiod_s = 0", "rule.period_s = 0.0: expected a period > 0 s"),
    (
        "[rule]\\nkind = \"periodic\"\\nc = 0.5",
        "rule.c = 0.5: expected nothing: unknown field for rule kind \"periodic\" on example1; known fields: kind, period_s",
    ),
    ("[rule]\\nkind = \"relative\"\\nsigma = -0.1", "rule.sigma = -0.1: expected σ > 0"),
    ("[rule]\\nkind = \"relative\"\\nsigma = \"a\"", "rule.sigma = \"a\": expected a number"),
    ("[rule]\\nc = 1.5", "rule.c = 1.5: expected c in (0, 0.55) (c + c_bar < 1 for example1)"),
    ("[rule]\\nc = 0", "rule.c = 0.0: expected c in (0, 0.55) (c + c_bar < 1 for example1)"),
    ("[rule]\\nc = nan", "rule.c = nan: expected a finite number"),
    ("[rule]\\nc = \"a\"", "rule.c = \"a\": expected a number"),
    ("[rule]\\nlambda = 0", "rule.lambda = 0.0: expected λ > 0"),
    ("[rule]\\nlambda = nan", "rule.lambda = nan: expected a finite number"),
    ("[rule]\\nform = \"x\"", "rule.form = \"x\": expected \"additive\" or \"lyapunov\""),
    ("[rule]\\nform = 3", "rule.form = 3: expected a string"),
    (
        "[rule]\\nl_f = 1",
        "rule.l_f = 1: expected nothing: unknown field for rule kind \"static\" on example1; known fields: c, form, kind, lambda",
    ),
    (
        "[rule]\\nl_k = 1",
        "rule.l_k = 1: expected nothing: unknown field for rule kind \"static\" on example1; known fields: c, form, kind, lambda",
    ),
    (
        "[rule]\\nkappa = 1",
        "rule.kappa = 1: expected nothing: unknown field for rule kind \"static\" on example1; known fields: c, form, kind, lambda",
    ),
    (
        "[rule]\\nspeed = 1",
        "rule.speed = 1: expected nothing: unknown field for rule kind \"static\" on example1; known fields: c, form, kind, lambda",
    ),
    (
        "[plant]\\nmodel = \"example2\"\\n[rule]\\nc = 0.9",
        "rule.c = 0.9: expected c in (0, 0.75) (c < 1 − c0 with c0 = 5·c_bar for example2)",
    ),
    ("[plant]\\nmodel = \"example2\"\\n[rule]\\nl_f = 0", "rule.l_f = 0.0: expected L_f > 0"),
    ("[plant]\\nmodel = \"example2\"\\n[rule]\\nl_k = 0", "rule.l_k = 0.0: expected L_k > 0"),
    ("[plant]\\nmodel = \"example2\"\\n[rule]\\nl_k = \"a\"", "rule.l_k = \"a\": expected a number"),
    (
        "[plant]\\nmodel = \"example3\"\\n[rule]\\nc = 0.6",
        "rule.c = 0.6: expected c in (0, 0.55) (c < 1 − c_bar for example3)",
    ),
    (
        "[plant]\\nmodel = \"example3\"\\n[rule]\\nl_k = 1",
        "rule.l_k = 1: expected nothing: unknown field for rule kind \"static\" on example3; known fields: c, form, kind, l_f, lambda",
    ),
    ("[plant]\\nmodel = \"example3\"\\n[rule]\\nl_f = -1", "rule.l_f = -1.0: expected L_f > 0"),
    ("[rule]\\nkind = \"continuous\"\\nkappa = -1", "rule.kappa = -1.0: expected κ ≥ 0"),
    ("[rule]\\nkind = \"continuous\"\\nzeta = 0", "rule.zeta = 0.0: expected ζ > 0 (1/s)"),
    (
        "[rule]\\nkind = \"continuous\"\\ntheta = 1",
        "rule.theta = 1: expected nothing: unknown field for rule kind \"continuous\" on example1; known fields: c, form, kappa, kind, lambda, zeta",
    ),
    ("[rule]\\nkind = \"discrete\"\\nkappa_hat = -1", "rule.kappa_hat = -1.0: expected κ\u{302} ≥ 0"),
    ("[rule]\\nkind = \"discrete\"\\ntheta = 0", "rule.theta = 0.0: expected θ > 0"),
    ("[rule]\\nkind = \"discrete\"\\ndelta_s = 0", "rule.delta_s = 0.0: expected Δ > 0 s"),
    ("[rule]\\nkind = \"discrete\"\\ndelta_s = -1", "rule.delta_s = -1.0: expected Δ > 0 s"),
    (
        "[rule]\\nkind = \"discrete\"\\nzeta = 1",
        "rule.zeta = 1: expected nothing: unknown field for rule kind \"discrete\" on example1; known fields: c, delta_s, form, kappa_hat, kind, lambda, theta",
    ),
    (
        "[disturbance]\\nkind = \"x\"",
        "disturbance.kind = \"x\": expected one of \"zero\", \"bound-sin\", \"bound-cos\", \"noise\", \"sin\", \"pulse\"",
    ),
    ("[disturbance]\\nkind = 1", "disturbance.kind = 1: expected a string"),
    (
        "[disturbance]\\namplitude = 2",
        "disturbance.amplitude = 2.0: expected a fraction of the admissible bound γ3 in [0, 1]",
    ),
    (
        "[disturbance]\\namplitude = -0.5",
        "disturbance.amplitude = -0.5: expected a fraction of the admissible bound γ3 in [0, 1]",
    ),
    ("[disturbance]\\nomega = -1", "disturbance.omega = -1.0: expected ω ≥ 0 rad/s"),
    ("[disturbance]\\nphase = \"x\"", "disturbance.phase = \"x\": expected a number"),
    (
        "[disturbance]\\nseed = 1",
        "disturbance.seed = 1: expected nothing: unknown field for disturbance kind \"bound-cos\"; known fields: amplitude, kind, omega, phase",
    ),
    (
        "[disturbance]\\nkind = \"bound-sin\"\\namplitude = 1.5",
        "disturbance.amplitude = 1.5: expected a fraction of the admissible bound γ3 in [0, 1]",
    ),
    (
        "[disturbance]\\nkind = \"zero\"\\namplitude = 1",
        "disturbance.amplitude = 1: expected nothing: unknown field for disturbance kind \"zero\"; known fields: kind",
    ),
    (
        "[disturbance]\\nkind = \"noise\"\\ncorrelation_time_s = 0",
        "disturbance.correlation_time_s = 0.0: expected a knot spacing ≥ 1e-6 s",
    ),
    (
        "[disturbance]\\nkind = \"noise\"\\nseed = -1",
        "disturbance.seed = -1: expected an integer in [0, 9223372036854775807]",
    ),
    (
        "[disturbance]\\nkind = \"noise\"\\nseed = 1.5",
        "disturbance.seed = 1.5: expected an integer in [0, 9223372036854775807]",
    ),
    (
        "[disturbance]\\nkind = \"noise\"\\nomega = 1",
        "disturbance.omega = 1: expected nothing: unknown field for disturbance kind \"noise\"; known fields: amplitude, correlation_time_s, kind, seed",
    ),
    (
        "[disturbance]\\nkind = \"noise\"\\namplitude = 3",
        "disturbance.amplitude = 3.0: expected a fraction of the admissible bound γ3 in [0, 1]",
    ),
    (
        "[disturbance]\\nkind = \"sin\"\\namplitude = 1e7",
        "disturbance.amplitude = 10000000.0: expected |amplitude| ≤ 1e6",
    ),
    ("[disturbance]\\nkind = \"sin\"\\nomega = -2", "disturbance.omega = -2.0: expected ω ≥ 0 rad/s"),
    (
        "[disturbance]\\nkind = \"pulse\"\\nstart_s = -1",
        "disturbance.start_s = -1.0: expected a start time ≥ 0 s",
    ),
    ("[disturbance]\\nkind = \"pulse\"\\nwidth_s = 0", "disturbance.width_s = 0.0: expected a width > 0 s"),
    (
        "[disturbance]\\nkind = \"pulse\"\\namplitude = -2e6",
        "disturbance.amplitude = -2000000.0: expected |amplitude| ≤ 1e6",
    ),
    (
        "[disturbance]\\nkind = \"pulse\"\\nomega = 1",
        "disturbance.omega = 1: expected nothing: unknown field for disturbance kind \"pulse\"; known fields: amplitude, kind, start_s, width_s",
    ),
    ("[timing]\\nrate_hz = 0", "timing.rate_hz = 0.0: expected a rate in (0, 100000] Hz"),
    ("[timing]\\nrate_hz = 1e6", "timing.rate_hz = 1000000.0: expected a rate in (0, 100000] Hz"),
    ("[timing]\\nrate_hz = \"fast\"", "timing.rate_hz = \"fast\": expected a number"),
    ("[timing]\\nsubsteps = 0", "timing.substeps = 0: expected an integer in [1, 1000]"),
    ("[timing]\\nsubsteps = 2.5", "timing.substeps = 2.5: expected an integer in [1, 1000]"),
    ("[timing]\\nsubsteps = 5000", "timing.substeps = 5000: expected an integer in [1, 1000]"),
    ("[timing]\\nduration_s = -1", "timing.duration_s = -1.0: expected a duration in (0, 1000000] s"),
    (
        "[timing]\\nduration_s = 1e-5",
        "timing.duration_s = 0.00001: expected at least one tick (≥ 0.001 s at 1000.0 Hz)",
    ),
    ("[timing]\\nduration_s = 1e7", "timing.duration_s = 10000000.0: expected a duration in (0, 1000000] s"),
    (
        "[timing]\\nduration_s = 1e6\\nrate_hz = 1e5",
        "timing.duration_s = 1000000.0: expected at most 1e10 ticks (duration × rate)",
    ),
    ("[timing]\\nrealtime_factor = 0", "timing.realtime_factor = 0.0: expected a factor in (0, 1000]"),
    ("[timing]\\nrealtime_factor = 2000", "timing.realtime_factor = 2000.0: expected a factor in (0, 1000]"),
    (
        "[timing]\\nspeed = 1",
        "timing.speed = 1: expected nothing: unknown field; known fields: duration_s, rate_hz, realtime_factor, substeps",
    ),
    ("[initial_conditions]\\ncount = 0", "initial_conditions.count = 0: expected an integer in [1, 1000000]"),
    (
        "[initial_conditions]\\ncount = 1.5",
        "initial_conditions.count = 1.5: expected an integer in [1, 1000000]",
    ),
    (
        "[initial_conditions]\\ncount = 2000000",
        "initial_conditions.count = 2000000: expected an integer in [1, 1000000]",
    ),
    ("[initial_conditions]\\nradius = 0", "initial_conditions.radius = 0.0: expected a radius ε > 0"),
    (
        "[initial_conditions]\\nseed = -1",
        "initial_conditions.seed = -1: expected an integer in [0, 9223372036854775807]",
    ),
    (
        "[initial_conditions]\\nseed = \"a\"",
        "initial_conditions.seed = \"a\": expected an integer in [0, 9223372036854775807]",
    ),
    (
        "[initial_conditions]\\nspeed = 1",
        "initial_conditions.speed = 1: expected nothing: unknown field; known fields: count, radius, seed",
    ),
];

#[test]
fn every_bad_input_gives_todays_message() {
    let mut wrong = Vec::new();
    for (text, expected) in CASES {
        let toml = text.replace("\\n", "\n") + "\n";
        let got = match Scenario::from_toml(&toml, "t") {
            Ok(_) => "accepted".to_string(),
            Err(e) => e.to_string(),
        };
        if got != *expected {
            wrong.push(format!("{text}\n  expected {expected}\n  got      {got}"));
        }
    }
    assert!(wrong.is_empty(), "{} of {} messages changed:\n{}", wrong.len(), CASES.len(), wrong.join("\n"));
}
