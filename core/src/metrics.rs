//! Metrics of a run: inter-event statistics, the L2-gain check and the
//! paper's closed-form lower bound on inter-event times for linear plants.

use crate::State;
use crate::rule::deadline_reached;
use crate::scenario::{PlantSpec, RuleSpec, Scenario};
use nalgebra::DMatrix;

/// Inter-event statistics of the events in `[0, horizon)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IntervalStats {
    /// Number of samples (events), including the initial one at `t_0 = 0`.
    pub count: usize,
    /// Smallest interval between consecutive events, if there are two.
    pub min_interval: Option<f64>,
    /// Mean interval between consecutive events, if there are two.
    pub mean_interval: Option<f64>,
    /// Largest interval between consecutive events, if there are two.
    pub max_interval: Option<f64>,
}

/// Statistics of the events at `times` (sorted) that happened before `horizon`.
///
/// An event counts when `t < horizon` (within the same 1e-9 relative tolerance
/// used for deadlines, so an event scheduled for exactly `horizon` does not
/// count): with `Δ = 1` s the events at 0, 1, …, 9 s make 10 samples in 10 s,
/// which is how the paper counts.
pub fn interval_stats(times: &[f64], horizon: f64) -> IntervalStats {
    let n = times.iter().take_while(|&&t| !deadline_reached(t, horizon)).count();
    let mut stats = IntervalStats { count: n, ..Default::default() };
    if n >= 2 {
        let mut min = f64::INFINITY;
        let mut max: f64 = 0.0;
        for w in times[..n].windows(2) {
            let d = w[1] - w[0];
            min = min.min(d);
            max = max.max(d);
        }
        stats.min_interval = Some(min);
        stats.max_interval = Some(max);
        stats.mean_interval = Some((times[n - 1] - times[0]) / (n - 1) as f64);
    }
    stats
}

/// The L2-gain certificate of an example design: the paper guarantees
/// `∫|z|² ≤ Γ²·∫|w|² + μ(x0)` (Definition 2.4 with zero bias, checked as in
/// eq. (eq_ex_gamma)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct L2Certificate {
    /// `Γ²`.
    pub gamma_sq: f64,
    /// `μ(x0)`.
    pub mu: f64,
}

/// Example 2's optimal `ε2`: the positive root of `ε²/4 + 2ε − 1 = 0`, `2(√5 − 2)`.
pub const EXAMPLE2_EPSILON2: f64 = 0.472_135_954_999_579_4;

/// The certificate for a scenario's plant and design constant `λ`, if the plant
/// is one of the paper's examples.
///
/// - Example 1: `Γ² = 1/(4k)`, `μ = U(x0)/(λk)` with `U = (1+λ)·x²/2` (paper:
///   `Γ = 1/2`, `μ = 2U = 1.5·x0²` for `k = 1`, `λ = 0.5`).
/// - Example 2: `Γ² = (1/4 + 1/ε2)/(1 − ε2) = 4.4861` (the paper's "4.4861" is
///   this bound on `Γ²`; the gain itself is its square root, 2.118) and
///   `μ = U(x0)/(λ(1 − ε2))` with `U = (1+λ)·V`,
///   `V = x'Px/2 + 2∫h = x'Px/2 + h_a·x1² + 2h_b(1 − cos x1)`.
/// - Example 3: `Γ² = 1`, `μ = 2U(x0)/λ` with `U = (1+λ)(a·x1⁴/4 + |x|²/2)`.
pub fn l2_certificate(scenario: &Scenario, x0: &State) -> Option<L2Certificate> {
    let lambda = match &scenario.rule {
        RuleSpec::Paper { params, .. } => params.lambda,
        _ => scenario.plant.example().map(|e| crate::scenario::PaperParams::paper(e).lambda)?,
    };
    match scenario.plant {
        PlantSpec::Example1 { k, .. } => {
            let u = (1.0 + lambda) * x0[0] * x0[0] / 2.0;
            Some(L2Certificate { gamma_sq: 1.0 / (4.0 * k), mu: u / (lambda * k) })
        }
        PlantSpec::Example2 { h_a, h_b, .. } => {
            let e2 = EXAMPLE2_EPSILON2;
            let (x1, x2) = (x0[0], x0[1]);
            let quad = 0.5 * (x1 * x1 + 2.0 * x1 * x2 + 2.0 * x2 * x2);
            let v = quad + h_a * x1 * x1 + 2.0 * h_b * (1.0 - x1.cos());
            let u = (1.0 + lambda) * v;
            Some(L2Certificate { gamma_sq: (0.25 + 1.0 / e2) / (1.0 - e2), mu: u / (lambda * (1.0 - e2)) })
        }
        PlantSpec::Example3 { a, .. } => {
            let (x1, x2) = (x0[0], x0[1]);
            let v = a * x1.powi(4) / 4.0 + (x1 * x1 + x2 * x2) / 2.0;
            let u = (1.0 + lambda) * v;
            Some(L2Certificate { gamma_sq: 1.0, mu: 2.0 * u / lambda })
        }
        PlantSpec::Linear { .. } => None,
    }
}

/// The outcome of checking (eq_ex_gamma) at the end of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct L2Check {
    /// `∫|z|²`.
    pub z_energy: f64,
    /// `∫|w|²`.
    pub w_energy: f64,
    /// `Γ²`.
    pub gamma_sq: f64,
    /// `μ(x0)`.
    pub mu: f64,
    /// Whether `∫|z|² ≤ Γ²∫|w|² + μ(x0)` holds.
    pub holds: bool,
}

impl L2Check {
    /// Checks the certificate against the integrals.
    pub fn new(cert: L2Certificate, z_energy: f64, w_energy: f64) -> Self {
        let holds = z_energy <= cert.gamma_sq * w_energy + cert.mu;
        L2Check { z_energy, w_energy, gamma_sq: cert.gamma_sq, mu: cert.mu, holds }
    }
    /// `∫|z|² / ∫|w|²` (left side of eq_ex_gamma), if `∫|w|² > 0`.
    pub fn ratio(&self) -> Option<f64> {
        (self.w_energy > 0.0).then(|| self.z_energy / self.w_energy)
    }
    /// `Γ² + μ/∫|w|²` (right side of eq_ex_gamma), if `∫|w|² > 0`.
    pub fn bound(&self) -> Option<f64> {
        (self.w_energy > 0.0).then(|| self.gamma_sq + self.mu / self.w_energy)
    }
}

/// The paper's closed-form lower bound on inter-event times for a linear
/// plant `ẋ = Ax + BKx̂ + w` with `|w| ≤ ĉ|x|` under the relative rule
/// `|e| ≥ p|x|` (its last example, from Theorem 3.2 / eq. (lower bound)):
///
/// `τ = 1/(‖A‖ + ĉ) · ln(1 + (‖A‖ + ĉ)/((‖A‖ + ‖BK‖ + ĉ)/p + ‖BK‖))`.
///
/// The last example prints the denominator as `p(‖A‖ + ‖BK‖ + ĉ) + ‖BK‖`.
/// That contradicts eq. (lower bound) with `L̄ = 1/p` (the rule `L̄|e| ≥ |x|`)
/// and would give a positive bound for `p → 0`, where events come
/// arbitrarily fast; solving `ẏ = (1 + y)(a + b·y)`, `y(0) = 0`, `y(τ) = p`
/// with `a = ‖A‖ + ‖BK‖ + ĉ`, `b = ‖BK‖` gives the form above.
pub fn linear_tau_bound(a_norm: f64, bk_norm: f64, c_hat: f64, p: f64) -> f64 {
    let lead = a_norm + c_hat;
    let a = a_norm + bk_norm + c_hat;
    (1.0 / lead) * (1.0 + lead / (a / p + bk_norm)).ln()
}

/// Spectral norm (largest singular value) of an `r × c` block of a matrix.
pub fn spectral_norm(m: &DMatrix<f64>) -> f64 {
    m.clone().singular_values().iter().fold(0.0_f64, |a, &b| a.max(b))
}

/// The bound `τ` for a scenario, when it applies (linear plant, relative rule).
pub fn tau_bound(scenario: &Scenario) -> Option<f64> {
    let (PlantSpec::Linear { a, b, k, disturbance_gain, .. }, RuleSpec::Relative { sigma }) =
        (&scenario.plant, &scenario.rule)
    else {
        return None;
    };
    let n = a.len();
    let m = b[0].len();
    let am = DMatrix::from_fn(n, n, |i, j| a[i][j]);
    let bm = DMatrix::from_fn(n, m, |i, j| b[i][j]);
    let km = DMatrix::from_fn(m, n, |i, j| k[i][j]);
    let bk = &bm * &km;
    Some(linear_tau_bound(spectral_norm(&am), spectral_norm(&bk), *disturbance_gain, *sigma))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_count_events_before_the_horizon_including_t0() {
        let times = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0];
        let s = interval_stats(&times, 10.0);
        assert_eq!(s.count, 10);
        assert_eq!(s.min_interval, Some(1.0));
        assert_eq!(s.mean_interval, Some(1.0));
        let s = interval_stats(&[0.0, 0.3, 0.4, 2.0], 100.0);
        assert_eq!(s.count, 4);
        assert!((s.min_interval.unwrap() - 0.1).abs() < 1e-15);
        assert!((s.max_interval.unwrap() - 1.6).abs() < 1e-15);
        assert!((s.mean_interval.unwrap() - 2.0 / 3.0).abs() < 1e-15);
        let s = interval_stats(&[0.0], 10.0);
        assert_eq!((s.count, s.min_interval), (1, None));
    }

    #[test]
    fn example1_certificate_is_the_papers() {
        let s = Scenario::builtin("example1-static").unwrap();
        let c = l2_certificate(&s, &crate::state_from(&[1.0])).unwrap();
        assert_eq!(c.gamma_sq, 0.25);
        assert!((c.mu - 1.5).abs() < 1e-15, "μ = 2U(x0) = 3x0²/2");
    }

    #[test]
    fn example2_gamma_squared_is_4_4861() {
        let s = Scenario::builtin("example2-static").unwrap();
        let c = l2_certificate(&s, &crate::state_from(&[0.87, 0.5])).unwrap();
        assert!((c.gamma_sq - 4.4861).abs() < 1e-4, "{}", c.gamma_sq);
        let e = EXAMPLE2_EPSILON2;
        assert!((e * e / 4.0 + 2.0 * e - 1.0).abs() < 1e-15);
    }

    #[test]
    fn l2_check_compares_both_sides() {
        let cert = L2Certificate { gamma_sq: 0.25, mu: 1.0 };
        assert!(L2Check::new(cert, 1.2, 2.0).holds);
        assert!(!L2Check::new(cert, 1.6, 2.0).holds);
        let c = L2Check::new(cert, 1.0, 4.0);
        assert_eq!(c.ratio(), Some(0.25));
        assert_eq!(c.bound(), Some(0.5));
    }

    #[test]
    fn tau_bound_vanishes_with_p_and_grows_with_it() {
        let t_small = linear_tau_bound(3.0, 4.0, 0.1, 1e-6);
        let t_mid = linear_tau_bound(3.0, 4.0, 0.1, 0.1);
        let t_big = linear_tau_bound(3.0, 4.0, 0.1, 1.0);
        assert!(t_small < 1e-6);
        assert!(t_small < t_mid && t_mid < t_big);
        // Against a direct integration of ẏ = (1+y)(a+by) to y = p.
        let (a, b, p) = (3.0 + 4.0 + 0.1, 4.0, 0.1);
        let (mut y, mut t, dt) = (0.0_f64, 0.0_f64, 1e-7);
        while y < p {
            y += dt * (1.0 + y) * (a + b * y);
            t += dt;
        }
        assert!((t - t_mid).abs() < 1e-5, "{t} vs {t_mid}");
    }
}
