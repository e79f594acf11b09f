//! The paper's triggering rules.
//!
//! All three share the structure of rule (execution rule):
//! fire when `β̄1(|e|) ≥ c·ψ(|x|)` with `ψ = σ̄/(1 + σ0)` (eq. (key_eq)). The
//! Section 4 rules perturb `σ̄` by a decaying term `p ≥ 0` such that
//! `c·σ̃ = c·σ̄ + p`:
//!
//! - Section 3, *static* (eq. (execution rule)): `p = 0`;
//! - Section 4.1, *continuous* (eqs. (new execution), (cont_perturbation)):
//!   `p = κ·e^{−ζt}`;
//! - Section 4.2, *discrete* (eqs. (discrete execution), (disc_perturbation),
//!   (2 time)): `p = κ̂·θ^i/i!`, `i` the number of the upcoming event (1 right
//!   after `t_0`), plus a forced event when `Δ` has passed since the last one.
//!
//! **On `θ^i/i!`.** Eq. (disc_perturbation) is typeset once as
//! `κ̂·e^{θ^i}/(c·i!)`; everywhere else the paper uses `κ̂·θ^i/i!`: in the
//! more conservative condition before (disc analysis 3), in the proof of
//! Theorem 4.3 (`U̇ ≤ −(1−c)σ̄ + κ̂θ^i/i! + …`, summed to the bias
//! `κ̂·Δ·e^θ` because `Σ θ^i/i! ≤ e^θ`), in `κ̂_θ = κ̂θ^⌊θ⌋/⌊θ⌋!` of Theorem 4.4
//! (the maximum of `θ^i/i!`), and in the design formulas for `κ̂`. With
//! `e^{θ^i}` none of these would hold (`e^{θ^i}/i!` is not summable to `e^θ`
//! for `θ > 1`), so we read `e^{θ^i}` as a typo for `θ^i` and keep the `1/c`,
//! which mirrors `κ/c` of eq. (cont_perturbation): `c·σ̌ = c·σ̄ + κ̂·θ^i/i!`.
//!
//! Each example instantiates `σ̄`, `σ0`, `β̄1` and the norms as the paper does
//! (see [`PaperDesign`]). Margins are written in a division-free form so that
//! they stay finite at `x = 0`.

use super::{LastEvent, StateBounds, TriggerRule};
use crate::State;
use crate::plant::{norm_2, norm_inf_2};

/// How the Section 4 perturbation `p` enters an example's rule.
///
/// The paper states the perturbed rule as `β̄1(|e|) ≥ c·ψ̃(|x|)` with
/// `c·σ̃ = c·σ̄ + p` (eq. (new execution)), but its examples write their static
/// rules already solved for `|e|` (Example 1, 3) or with the square completed
/// (Example 2), so `p` can be added in two places:
///
/// | example | `Additive` (ψ-form) | `Lyapunov` (rule multiplied out) |
/// |---|---|---|
/// | 1 | `\|e\| ≥ (c\|x\| + p)/(1+λ)` | `(1+λ)k\|x\|\|e\| ≥ c·k·x² + p` |
/// | 2 | `√5\|e\| ≥ [sqrt(c·σ̄ + a²) − a] + p` | `√5\|e\| ≥ sqrt(c·σ̄ + p + a²) − a` |
/// | 3 | `\|e\| ≥ (c·r·m(r) + p)/(√2·D(r))` | `√2·r·D(r)·\|e\| ≥ c·σ̄(r) + p` |
///
/// (Example 3: `r = |x|∞`, `D(r) = 1 + 2λL_f(1 + a r²)`, `m(r) = min{b + a·b·r², 1/4}`,
/// `σ̄ = r²·m(r)`.) Without a perturbation (`p = 0`, the static rule) both forms
/// fire at the same instants.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PerturbationForm {
    /// The ψ-form: `p` is an absolute allowance on the `|e|` side, bounded as
    /// the state shrinks, and fades away as `p` decays.
    Additive,
    /// The rule multiplied out (the Lyapunov-derivative form): the allowance on
    /// `|e|` grows like `p/|x|` (Examples 1, 3) or `sqrt(p)` (Example 2) as the
    /// state shrinks.
    Lyapunov,
}

impl PerturbationForm {
    /// The scenario name of this form (`"additive"` or `"lyapunov"`).
    pub fn name(self) -> &'static str {
        match self {
            PerturbationForm::Additive => "additive",
            PerturbationForm::Lyapunov => "lyapunov",
        }
    }
}

/// One example's instantiation of `σ̄`, `σ0`, `β̄1` and the norms.
#[derive(Clone, Debug, PartialEq)]
pub enum PaperDesign {
    /// Example 1 (scalar): static rule `|e| ≥ c|x|/(1+λ)` (`= |x|/3` for the
    /// paper's `c = λ = 0.5`).
    Example1 {
        /// `c ∈ (0, 1)`.
        c: f64,
        /// `λ > 0` of `W = λV`.
        lambda: f64,
        /// Controller gain `k`.
        k: f64,
        /// How the Section 4 perturbation enters.
        form: PerturbationForm,
    },
    /// Example 2: `√5·|e| ≥ sqrt(c·σ̄(|x|) + p + a(|x|)²) − a(|x|)` with
    /// `σ̄(r) = r²/2`, `a(r) = L_f·L_k·σ3(r)/(2√5)`, `σ3(r) = λ(‖P‖ + 2c2)·r`;
    /// `e` is the error in `x2`, the only state the controller uses.
    ///
    /// The paper typesets the rule once with `L_f·L_k²/20` under the root; the
    /// definition of `ψ` just above it, obtained by completing the square, has
    /// `L_f²·L_k²/20`, which is what we use.
    Example2 {
        /// `c ∈ (0, 1 − c0)`, `c0 = 5c̄`.
        c: f64,
        /// `λ > 0` of `W = λV`.
        lambda: f64,
        /// Lipschitz constant `L_f` of `f` with respect to `u`.
        l_f: f64,
        /// Lipschitz constant `L_k` of `k` (`= k`).
        l_k: f64,
        /// Upper sector bound `c2` of `h`.
        c2: f64,
        /// How the Section 4 perturbation enters.
        form: PerturbationForm,
    },
    /// Example 3: rule (ex3_tc), `|e| ≥ c·σ̄(r)/(√2·r·(1 + 2λL_f(1 + a·r²)))` with
    /// `r = |x|∞` and `σ̄(r) = min{b·r² + a·b·r⁴, r²/4}`. Multiplied out:
    /// `√2·r·(1 + 2λL_f(1 + a r²))·|e| ≥ c·σ̄(r) + p`.
    Example3 {
        /// `c ∈ (0, 1 − c̄)`.
        c: f64,
        /// `λ > 0` of `W = λV` (the parameter of Table 4).
        lambda: f64,
        /// Lipschitz constant `L_f`.
        l_f: f64,
        /// Plant parameter `a`.
        a: f64,
        /// Plant parameter `b`.
        b: f64,
        /// How the Section 4 perturbation enters.
        form: PerturbationForm,
    },
}

/// `‖P‖` for Example 2's `P = [1 1; 1 2]`: its largest eigenvalue `(3 + √5)/2`.
pub const EXAMPLE2_P_NORM: f64 = 2.618_033_988_749_895;

impl PaperDesign {
    /// Margin of `β̄1(|e|) ≥ c·ψ(|x|) + (perturbation)` for perturbation `p ≥ 0`.
    #[inline(always)]
    pub fn margin(&self, x: &State, x_last: &State, p: f64) -> f64 {
        match *self {
            PaperDesign::Example1 { c, lambda, k, form } => {
                let e = (x_last[0] - x[0]).abs();
                if e == 0.0 {
                    return -1.0;
                }
                let r = x[0].abs();
                match form {
                    PerturbationForm::Additive => e - (c * r + p) / (1.0 + lambda),
                    PerturbationForm::Lyapunov => (1.0 + lambda) * k * r * e - (c * k * r * r + p),
                }
            }
            PaperDesign::Example2 { c, lambda, l_f, l_k, c2, form } => {
                let e = (x_last[1] - x[1]).abs();
                if e == 0.0 {
                    return -1.0;
                }
                let r = norm_2(x);
                let sigma3 = lambda * (EXAMPLE2_P_NORM + 2.0 * c2) * r;
                let a = l_f * l_k * sigma3 / (2.0 * 5f64.sqrt());
                let c_sigma = c * r * r / 2.0;
                match form {
                    PerturbationForm::Additive => 5f64.sqrt() * e - (((c_sigma + a * a).sqrt() - a) + p),
                    PerturbationForm::Lyapunov => 5f64.sqrt() * e - ((c_sigma + p + a * a).sqrt() - a),
                }
            }
            PaperDesign::Example3 { c, lambda, l_f, a, b, form } => {
                let e = norm_2(&(x_last - x));
                if e == 0.0 {
                    return -1.0;
                }
                let r = norm_inf_2(x);
                let r2 = r * r;
                // m(r) = σ̄(r)/r² = min{b + a·b·r², 1/4}
                let m = (b + a * b * r2).min(0.25);
                let d = 1.0 + 2.0 * lambda * l_f * (1.0 + a * r2);
                match form {
                    PerturbationForm::Additive => 2f64.sqrt() * d * e - (c * r * m + p),
                    PerturbationForm::Lyapunov => {
                        let sigma_bar = (b * r2 + a * b * r2 * r2).min(r2 / 4.0);
                        2f64.sqrt() * r * d * e - (c * sigma_bar + p)
                    }
                }
            }
        }
    }

    /// An upper bound of [`PaperDesign::margin`] over all states in `bounds`
    /// and all perturbations `p ≥ p_lo`, with the size of the terms it
    /// compares (for a rounding allowance); `None` where the design's
    /// constants break the monotonicity the bound relies on. Each threshold
    /// is nondecreasing in `|x|` and in `p`, the error weight nondecreasing
    /// in `|x|`, so the bound takes the largest error and weight and the
    /// smallest threshold the box allows.
    #[inline(always)]
    pub fn margin_upper_bound(&self, bounds: &StateBounds, x_last: &State, p_lo: f64) -> Option<(f64, f64)> {
        let (c0, c1) = (bounds.centre[0], bounds.centre[1]);
        let (d0, d1) = (bounds.radius[0], bounds.radius[1]);
        match *self {
            PaperDesign::Example1 { c, lambda, k, form } => {
                if !(c >= 0.0 && lambda > -1.0 && k >= 0.0) {
                    return None;
                }
                let e_hi = (x_last[0] - c0).abs() + d0;
                let (r_lo, r_hi) = (((c0.abs() - d0).max(0.0)), c0.abs() + d0);
                Some(match form {
                    PerturbationForm::Additive => (e_hi, (c * r_lo + p_lo) / (1.0 + lambda)),
                    PerturbationForm::Lyapunov => {
                        ((1.0 + lambda) * k * r_hi * e_hi, c * k * r_lo * r_lo + p_lo)
                    }
                })
                .map(|(pos, neg)| (pos - neg, pos + neg))
            }
            PaperDesign::Example2 { c, lambda, l_f, l_k, c2, form } => {
                let alpha = lambda * (EXAMPLE2_P_NORM + 2.0 * c2) * l_f * l_k / (2.0 * 5f64.sqrt());
                if !(c >= 0.0 && alpha >= 0.0) {
                    return None;
                }
                let e_hi = (x_last[1] - c1).abs() + d1;
                let (norm_c, norm_d) = ((c0 * c0 + c1 * c1).sqrt(), (d0 * d0 + d1 * d1).sqrt());
                let (r_lo, r_hi) = ((norm_c - norm_d).max(0.0), norm_c + norm_d);
                let (a_lo, a_hi) = (alpha * r_lo, alpha * r_hi);
                let c_sigma_lo = c * r_lo * r_lo / 2.0;
                let threshold = match form {
                    // r·(sqrt(c/2 + α²) − α): nondecreasing in r.
                    PerturbationForm::Additive => ((c_sigma_lo + a_lo * a_lo).sqrt() - a_lo) + p_lo,
                    PerturbationForm::Lyapunov => (c_sigma_lo + p_lo + a_lo * a_lo).sqrt() - a_hi,
                };
                let pos = 5f64.sqrt() * e_hi;
                Some((pos - threshold, pos + threshold.abs()))
            }
            PaperDesign::Example3 { c, lambda, l_f, a, b, form } => {
                if !(c >= 0.0 && lambda * l_f >= 0.0 && a >= 0.0 && b >= 0.0) {
                    return None;
                }
                // Each entry of the error is at most its distance at the
                // centre plus the half-width: one root, and no larger than
                // the two norms' sum.
                let (e0, e1) = ((x_last[0] - c0).abs() + d0, (x_last[1] - c1).abs() + d1);
                let e_hi = (e0 * e0 + e1 * e1).sqrt();
                let (norm_c, norm_d) = (c0.abs().max(c1.abs()), d0.max(d1));
                let (r_lo, r_hi) = ((norm_c - norm_d).max(0.0), norm_c + norm_d);
                let (r2_lo, r2_hi) = (r_lo * r_lo, r_hi * r_hi);
                let d_hi = 1.0 + 2.0 * lambda * l_f * (1.0 + a * r2_hi);
                let (pos, neg) = match form {
                    PerturbationForm::Additive => {
                        let m_lo = (b + a * b * r2_lo).min(0.25);
                        (2f64.sqrt() * d_hi * e_hi, c * r_lo * m_lo + p_lo)
                    }
                    PerturbationForm::Lyapunov => {
                        let sigma_bar_lo = (b * r2_lo + a * b * r2_lo * r2_lo).min(r2_lo / 4.0);
                        (2f64.sqrt() * r_hi * d_hi * e_hi, c * sigma_bar_lo + p_lo)
                    }
                };
                Some((pos - neg, pos + neg))
            }
        }
    }

    /// Whether this design's margin is at least `other`'s at every state,
    /// sample and perturbation `p ≥ 0`: the same example, form and
    /// constants, with a `λ` at least as large, where the constants make
    /// every margin nondecreasing in `λ` (Example 1: the threshold
    /// `(c|x| + p)/(1 + λ)` falls, the Lyapunov form's weight `(1 + λ)k|x|`
    /// grows; Example 2: `a ∝ λ`, and both thresholds fall as `a` grows;
    /// Example 3: `D(r)` grows). Where such a rule is quiet over a step, so
    /// is `other`.
    pub fn margin_dominates(&self, other: &PaperDesign) -> bool {
        let (hi, lo) = (self.lambda(), other.lambda());
        if !(hi >= lo) || *self != other.with_lambda(hi) {
            return false;
        }
        match *self {
            PaperDesign::Example1 { c, k, .. } => c >= 0.0 && lo > -1.0 && k >= 0.0,
            PaperDesign::Example2 { c, l_f, l_k, c2, .. } => {
                c >= 0.0 && lo >= 0.0 && (EXAMPLE2_P_NORM + 2.0 * c2) * l_f * l_k >= 0.0
            }
            PaperDesign::Example3 { l_f, a, .. } => l_f >= 0.0 && a >= 0.0,
        }
    }

    /// The same design with `λ` replaced.
    fn with_lambda(&self, l: f64) -> PaperDesign {
        let mut d = self.clone();
        match &mut d {
            PaperDesign::Example1 { lambda, .. }
            | PaperDesign::Example2 { lambda, .. }
            | PaperDesign::Example3 { lambda, .. } => *lambda = l,
        }
        d
    }

    /// The design constant `c`.
    pub fn c(&self) -> f64 {
        match *self {
            PaperDesign::Example1 { c, .. }
            | PaperDesign::Example2 { c, .. }
            | PaperDesign::Example3 { c, .. } => c,
        }
    }

    /// The design constant `λ` of `W = λV`.
    pub fn lambda(&self) -> f64 {
        match *self {
            PaperDesign::Example1 { lambda, .. }
            | PaperDesign::Example2 { lambda, .. }
            | PaperDesign::Example3 { lambda, .. } => lambda,
        }
    }
}

/// The Section 4 perturbation schedule.
#[derive(Clone, Debug, PartialEq)]
pub enum Perturbation {
    /// Section 3: no perturbation.
    Static,
    /// Section 4.1: `p = κ·e^{−ζt}`.
    Continuous {
        /// κ ≥ 0.
        kappa: f64,
        /// ζ > 0 in 1/s.
        zeta: f64,
    },
    /// Section 4.2: `p = κ̂·θ^i/i!` and at most `Δ` between events.
    Discrete {
        /// κ̂ ≥ 0.
        kappa_hat: f64,
        /// θ > 0.
        theta: f64,
        /// Maximum inter-event interval Δ > 0 in s.
        delta: f64,
        /// `κ̂·θ^i/i!` for `i = 0, 1, …` until it underflows to zero.
        weights: Box<[f64]>,
    },
}

impl Perturbation {
    /// Builds the discrete schedule, tabulating `κ̂·θ^i/i!`.
    pub fn discrete(kappa_hat: f64, theta: f64, delta: f64) -> Self {
        Perturbation::Discrete { kappa_hat, theta, delta, weights: discrete_weights(kappa_hat, theta) }
    }

    /// Scenario name of the rule this schedule makes.
    pub fn kind(&self) -> &'static str {
        match self {
            Perturbation::Static => "static",
            Perturbation::Continuous { .. } => "continuous",
            Perturbation::Discrete { .. } => "discrete",
        }
    }

    /// The perturbation `p(t, i)` for the interval after event `last_index`.
    #[inline(always)]
    pub fn value(&self, t: f64, last_index: u64) -> f64 {
        match self {
            Perturbation::Static => 0.0,
            Perturbation::Continuous { kappa, zeta } => kappa * (-zeta * t).exp(),
            Perturbation::Discrete { weights, .. } => {
                // Between t_{i-1} and t_i the paper uses index i = last + 1.
                let i = last_index.saturating_add(1);
                usize::try_from(i).ok().and_then(|i| weights.get(i)).copied().unwrap_or(0.0)
            }
        }
    }
}

impl Perturbation {
    /// Whether [`Perturbation::value`] is never negative.
    pub fn nonnegative(&self) -> bool {
        match self {
            Perturbation::Static => true,
            Perturbation::Continuous { kappa, .. } => *kappa >= 0.0,
            Perturbation::Discrete { weights, .. } => weights.iter().all(|w| *w >= 0.0),
        }
    }

    /// A lower bound of [`Perturbation::value`] over `t ∈ [t0, t1]` after
    /// event `last_index`; `None` for a schedule that is not nonincreasing in `t`.
    #[inline(always)]
    pub fn lower_bound(&self, (_t0, t1): (f64, f64), last_index: u64) -> Option<f64> {
        match *self {
            Perturbation::Static | Perturbation::Discrete { .. } => Some(self.value(t1, last_index)),
            Perturbation::Continuous { kappa, zeta } if kappa >= 0.0 && zeta >= 0.0 => {
                Some(self.value(t1, last_index))
            }
            Perturbation::Continuous { .. } => None,
        }
    }
}

/// `κ̂·θ^i/i!` for `i = 0, 1, …`, computed as a running product (no overflow of
/// `θ^i` or `i!` separately), up to the first index where it underflows to zero.
pub fn discrete_weights(kappa_hat: f64, theta: f64) -> Box<[f64]> {
    let mut w = vec![kappa_hat];
    let mut v = kappa_hat;
    let mut i = 1.0;
    while v > 0.0 && w.len() < 100_000 {
        v *= theta / i;
        w.push(v);
        i += 1.0;
    }
    w.into_boxed_slice()
}

/// One of the paper's rules: an example's design plus a perturbation schedule.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperRule {
    /// The example's `σ̄`, `σ0`, `β̄1` and norms.
    pub design: PaperDesign,
    /// Static, continuous or discrete.
    pub perturbation: Perturbation,
}

impl PaperRule {
    /// Whether the state condition certainly does not hold at any time in
    /// `span` and any state in `bounds` (`false`: it may, or the bound
    /// cannot tell). The bound must clear zero by far more than the
    /// rounding of [`PaperDesign::margin`], so that a `true` here never
    /// hides a margin that evaluates to `≥ 0`.
    #[inline(always)]
    pub fn quiet_over(&self, span: (f64, f64), bounds: &StateBounds, last: &LastEvent) -> bool {
        let Some(p_lo) = self.perturbation.lower_bound(span, last.index) else { return false };
        match self.design.margin_upper_bound(bounds, &last.x, p_lo) {
            Some((upper, size)) => upper < -1e-9 * size,
            None => false,
        }
    }

    /// Whether this rule's margin is at least `other`'s at every time,
    /// state and last event ([`PaperDesign::margin_dominates`], with the
    /// same nonnegative perturbation), so that where this rule is quiet over
    /// a step so is `other`.
    pub fn margin_dominates(&self, other: &PaperRule) -> bool {
        self.perturbation == other.perturbation
            && self.perturbation.nonnegative()
            && self.design.margin_dominates(&other.design)
    }
}

impl TriggerRule for PaperRule {
    #[inline(always)]
    fn margin(&self, t: f64, x: &State, last: &LastEvent) -> Option<f64> {
        let p = self.perturbation.value(t, last.index);
        Some(self.design.margin(x, &last.x, p))
    }

    #[inline]
    fn deadline(&self, last: &LastEvent) -> Option<f64> {
        match self.perturbation {
            Perturbation::Discrete { delta, .. } => Some(last.t + delta),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rule::StateBounds;
    use crate::state_from;

    fn last(t: f64, x: &[f64], index: u64) -> LastEvent {
        LastEvent { t, x: state_from(x), index }
    }

    fn ex1(perturbation: Perturbation) -> PaperRule {
        PaperRule {
            design: PaperDesign::Example1 { c: 0.5, lambda: 0.5, k: 1.0, form: PerturbationForm::Additive },
            perturbation,
        }
    }

    #[test]
    fn example1_static_is_e_geq_x_over_3() {
        let r = ex1(Perturbation::Static);
        let l = last(0.0, &[0.8], 0);
        // x = 0.6: |e| = 0.2 = |x|/3 exactly → fires; x = 0.61: |e| = 0.19 < 0.2033 → quiet.
        assert!(r.fires(0.1, &state_from(&[0.6]), &l));
        assert!(!r.fires(0.1, &state_from(&[0.61]), &l));
        assert!(!r.fires(0.0, &state_from(&[0.0]), &l), "never at the reset instant");
    }

    #[test]
    fn example1_continuous_adds_a_decaying_allowance() {
        let r = ex1(Perturbation::Continuous { kappa: 15.0, zeta: 1.6 });
        let l = last(0.0, &[1.0], 0);
        let x = state_from(&[0.0]); // |e| = 1, |x|/3 = 0
        // allowance 15 e^{-1.6 t}/1.5 = 10 e^{-1.6t}: equals 1 at t = ln(10)/1.6
        let t_star = 10f64.ln() / 1.6;
        assert!(!r.fires(t_star - 1e-6, &x, &l));
        assert!(r.fires(t_star + 1e-6, &x, &l));
    }

    #[test]
    fn discrete_uses_theta_to_the_i_over_i_factorial() {
        let w = discrete_weights(2.0, 3.0);
        assert_eq!(w[0], 2.0);
        assert!((w[1] - 6.0).abs() < 1e-12);
        assert!((w[2] - 9.0).abs() < 1e-12);
        assert!((w[3] - 9.0).abs() < 1e-12);
        assert!((w[4] - 6.75).abs() < 1e-12);
        assert_eq!(*w.last().unwrap(), 0.0);
        let p = Perturbation::discrete(2.0, 3.0, 1.0);
        // After event 0 (t0) the upcoming event is i = 1.
        assert!((p.value(123.0, 0) - 6.0).abs() < 1e-12);
        assert_eq!(p.value(0.0, u64::MAX), 0.0);
    }

    #[test]
    fn discrete_fires_at_delta_whatever_the_state() {
        let r = ex1(Perturbation::discrete(1.5, 1.0, 1.1));
        let l = last(2.0, &[0.5], 3);
        let x = state_from(&[0.5]); // e = 0: the state condition is quiet
        assert!(!r.fires(3.0, &x, &l));
        assert!(r.fires(3.1, &x, &l));
        assert!(r.fires(3100.0 * 0.001, &x, &l), "tick-grid time meets t_i + Δ");
    }

    #[test]
    fn example2_reduces_to_the_paper_inequality() {
        let (c, lambda, l_f, l_k, c2) = (0.7, 1e-3, 1.0, 1.0, 2.0);
        let rule = PaperRule {
            design: PaperDesign::Example2 { c, lambda, l_f, l_k, c2, form: PerturbationForm::Lyapunov },
            perturbation: Perturbation::Static,
        };
        let x = state_from(&[0.3, 0.4]); // |x| = 0.5
        let sigma3 = lambda * (EXAMPLE2_P_NORM + 2.0 * c2) * 0.5;
        let a = l_f * l_k * sigma3 / (2.0 * 5f64.sqrt());
        let threshold = ((c * 0.25 / 2.0 + a * a).sqrt() - a) / 5f64.sqrt();
        let l_at = last(0.0, &[0.3, 0.4 + threshold], 0);
        let l_below = last(0.0, &[0.3, 0.4 + threshold * 0.999], 0);
        assert!(rule.fires(0.5, &x, &l_at));
        assert!(!rule.fires(0.5, &x, &l_below));
        // Only the error in x2 counts.
        let l_x1 = last(0.0, &[5.0, 0.4], 0);
        assert!(!rule.fires(0.5, &x, &l_x1));
    }

    #[test]
    fn example3_matches_rule_ex3_tc() {
        let (c, lambda, l_f, a, b) = (0.5, 1.0, 1.0, 1.0, 10.0);
        let rule = PaperRule {
            design: PaperDesign::Example3 { c, lambda, l_f, a, b, form: PerturbationForm::Lyapunov },
            perturbation: Perturbation::Static,
        };
        let x = state_from(&[0.2, -0.5]); // |x|∞ = 0.5
        let r: f64 = 0.5;
        let threshold = c * r * (b + a * b * r * r).min(0.25)
            / (2f64.sqrt() * (1.0 + 2.0 * lambda * l_f * (1.0 + a * r * r)));
        let dir = nalgebra::Vector2::new(0.6, 0.8); // unit vector
        let at = last(0.0, &[0.2 + dir[0] * threshold, -0.5 + dir[1] * threshold], 0);
        let below = last(0.0, &[0.2 + dir[0] * threshold * 0.999, -0.5 + dir[1] * threshold * 0.999], 0);
        assert!(rule.fires(1.0, &x, &at));
        assert!(!rule.fires(1.0, &x, &below));
    }

    #[test]
    fn example3_continuous_cannot_fire_at_the_origin_before_the_allowance_fades() {
        let rule = PaperRule {
            design: PaperDesign::Example3 {
                c: 0.5,
                lambda: 1.0,
                l_f: 1.0,
                a: 1.0,
                b: 10.0,
                form: PerturbationForm::Lyapunov,
            },
            perturbation: Perturbation::Continuous { kappa: 10.0, zeta: 1.0 },
        };
        let l = last(0.0, &[0.1, 0.1], 0);
        assert!(!rule.fires(5.0, &State::zeros(), &l));
        assert!(rule.margin(5.0, &State::zeros(), &l).unwrap().is_finite());
    }

    fn ex2(form: PerturbationForm) -> PaperDesign {
        PaperDesign::Example2 { c: 0.7, lambda: 1e-3, l_f: 1.0, l_k: 1.0, c2: 2.0, form }
    }

    fn ex3(form: PerturbationForm) -> PaperDesign {
        PaperDesign::Example3 { c: 0.5, lambda: 1.0, l_f: 1.0, a: 1.0, b: 10.0, form }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    // Hand values: |x| = 0.5, e = 0.1 (in x2), p = 0.2; σ3 = λ(‖P‖ + 4)·0.5,
    // a = σ3/(2√5) = 7.399e-4, c·σ̄ = 0.7·0.25/2 = 0.0875.
    // additive: √5·0.1 − (sqrt(0.0875 + a²) − a + 0.2) = −0.271458198119293
    // lyapunov: √5·0.1 − (sqrt(0.0875 + 0.2 + a²) − a) = −0.311844058821574
    #[test]
    fn example2_margins_against_hand_values() {
        let (x, xl) = (state_from(&[0.3, 0.4]), state_from(&[0.3, 0.5]));
        assert!(close(ex2(PerturbationForm::Additive).margin(&x, &xl, 0.2), -0.271458198119293));
        assert!(close(ex2(PerturbationForm::Lyapunov).margin(&x, &xl, 0.2), -0.311844058821574));
        // Without a perturbation both are √5·0.1 − (sqrt(0.0875 + a²) − a).
        for form in [PerturbationForm::Additive, PerturbationForm::Lyapunov] {
            assert!(close(ex2(form).margin(&x, &xl, 0.0), -0.071458198119293));
        }
        // At x = 0 (a = 0, σ̄ = 0): additive √5·0.1 − 0.2, lyapunov √5·0.1 − √0.2; finite.
        let (o, ol) = (State::zeros(), state_from(&[0.0, 0.1]));
        assert!(close(ex2(PerturbationForm::Additive).margin(&o, &ol, 0.2), 0.023606797749979));
        assert!(close(ex2(PerturbationForm::Lyapunov).margin(&o, &ol, 0.2), -0.223606797749979));
    }

    // Hand values: x = (0.2, −0.5), r = |x|∞ = 0.5, e = |(0.06, 0.08)| = 0.1,
    // m = min{10 + 10·0.25, 1/4} = 1/4, D = 1 + 2·(1 + 0.25) = 3.5, σ̄ = 0.0625.
    // additive: √2·3.5·0.1 − (0.5·0.5·0.25 + 0.2) = 0.232474746830583
    // lyapunov: √2·0.5·3.5·0.1 − (0.5·0.0625 + 0.2) = 0.016237373415292
    #[test]
    fn example3_margins_against_hand_values() {
        let (x, xl) = (state_from(&[0.2, -0.5]), state_from(&[0.26, -0.42]));
        assert!(close(ex3(PerturbationForm::Additive).margin(&x, &xl, 0.2), 0.232474746830583));
        assert!(close(ex3(PerturbationForm::Lyapunov).margin(&x, &xl, 0.2), 0.016237373415292));
        // At x = 0: D = 3; additive √2·3·0.1 − 0.2, lyapunov 0 − 0.2 (never fires).
        let (o, ol) = (State::zeros(), state_from(&[0.06, 0.08]));
        assert!(close(ex3(PerturbationForm::Additive).margin(&o, &ol, 0.2), 0.224264068711929));
        assert!(close(ex3(PerturbationForm::Lyapunov).margin(&o, &ol, 0.2), -0.2));
        assert!(ex3(PerturbationForm::Lyapunov).margin(&o, &ol, 0.0).is_finite());
    }

    /// The bound that lets the adaptive simulator skip a step's scan: where
    /// it says "quiet", no state in the box (corners, centre, random points)
    /// and no time in the span has a margin `≥ 0`; and it does say so for
    /// boxes well inside the quiet region, so the skip is not vacuous.
    #[test]
    fn a_quiet_bound_never_hides_a_crossing() {
        let mut rng = crate::rng::Xoshiro256::seed(17);
        let designs = [
            PaperDesign::Example1 { c: 0.5, lambda: 0.5, k: 1.0, form: PerturbationForm::Additive },
            PaperDesign::Example1 { c: 0.5, lambda: 0.5, k: 1.0, form: PerturbationForm::Lyapunov },
            ex2(PerturbationForm::Additive),
            ex2(PerturbationForm::Lyapunov),
            ex3(PerturbationForm::Additive),
            ex3(PerturbationForm::Lyapunov),
        ];
        let schedules = [
            Perturbation::Static,
            Perturbation::Continuous { kappa: 0.3, zeta: 1.6 },
            Perturbation::discrete(0.5, 2.0, 1.0),
        ];
        let (mut quiet, mut checked) = (0, 0);
        for design in &designs {
            for perturbation in &schedules {
                let rule = PaperRule { design: design.clone(), perturbation: perturbation.clone() };
                for _ in 0..4000 {
                    let scale = 10f64.powf(rng.uniform(-3.0, 0.5));
                    let v = |rng: &mut crate::rng::Xoshiro256| rng.uniform(-scale, scale);
                    let centre = state_from(&[v(&mut rng), v(&mut rng)]);
                    let spread = 10f64.powf(rng.uniform(-4.0, 0.0));
                    let radius = state_from(&[spread * v(&mut rng).abs(), spread * v(&mut rng).abs()]);
                    let x_last = state_from(&[centre[0] + 0.3 * v(&mut rng), centre[1] + 0.3 * v(&mut rng)]);
                    let l = last(0.5, x_last.as_slice(), 3);
                    let span = (0.6, 0.6 + rng.uniform(0.0, 0.3));
                    let bounds = StateBounds { centre, radius };
                    if !rule.quiet_over(span, &bounds, &l) {
                        continue;
                    }
                    quiet += 1;
                    for j in 0..16 {
                        let pick = |i: usize, rng: &mut crate::rng::Xoshiro256| match j {
                            0..4 => centre[i] + radius[i] * if (j >> i) & 1 == 0 { -1.0 } else { 1.0 },
                            4 => centre[i],
                            _ => centre[i] + radius[i] * rng.uniform(-1.0, 1.0),
                        };
                        let x = state_from(&[pick(0, &mut rng), pick(1, &mut rng)]);
                        let t = span.0 + (span.1 - span.0) * rng.next_f64();
                        for t in [span.0, t, span.1] {
                            checked += 1;
                            let m = rule.margin(t, &x, &l).unwrap();
                            assert!(m < 0.0, "{design:?} {perturbation:?}: margin {m} at t={t}, x={x:?}");
                        }
                    }
                }
            }
        }
        assert!(quiet > 10_000 && checked > 100_000, "quiet {quiet} of 72000, {checked} points");
        // A box around the last sample, far smaller than the threshold: quiet.
        let rule = PaperRule { design: ex3(PerturbationForm::Additive), perturbation: Perturbation::Static };
        let near = StateBounds { centre: state_from(&[0.2, -0.5]), radius: state_from(&[1e-4, 1e-4]) };
        assert!(rule.quiet_over((1.0, 1.1), &near, &last(0.9, &[0.2, -0.5], 1)));
        // The same box with the last sample far away: the error may exceed the threshold.
        assert!(!rule.quiet_over((1.0, 1.1), &near, &last(0.9, &[0.9, 0.4], 1)));
    }

    #[test]
    fn a_larger_lambda_dominates_the_margin_and_nothing_else_does() {
        let mut rng = crate::rng::Xoshiro256::seed(11);
        let designs = |lambda: f64, form| {
            [
                PaperDesign::Example1 { c: 0.5, lambda, k: 1.0, form },
                PaperDesign::Example2 { c: 0.3, lambda, l_f: 1.0, l_k: 2.0, c2: 2.0, form },
                PaperDesign::Example3 { c: 0.5, lambda, l_f: 1.0, a: 1.0, b: 10.0, form },
            ]
        };
        for form in [PerturbationForm::Additive, PerturbationForm::Lyapunov] {
            for (hi, lo) in designs(1.0, form).iter().zip(&designs(1e-3, form)) {
                assert!(hi.margin_dominates(lo) && hi.margin_dominates(hi), "{hi:?}");
                assert!(!lo.margin_dominates(hi), "{lo:?}");
                for _ in 0..2000 {
                    let mut v = || rng.uniform(-2.0, 2.0);
                    let (x, xl) = (state_from(&[v(), v()]), state_from(&[v(), v()]));
                    let p = rng.uniform(0.0, 3.0) * f64::from(u8::from(rng.next_f64() < 0.7));
                    let (m_hi, m_lo) = (hi.margin(&x, &xl, p), lo.margin(&x, &xl, p));
                    assert!(m_hi >= m_lo - 1e-12 * (1.0 + m_lo.abs()), "{hi:?}: {m_hi} < {m_lo}");
                }
            }
        }
        // Another c, another example or another form: no claim.
        let [e1, e2, e3] = designs(1.0, PerturbationForm::Additive);
        let other_c = PaperDesign::Example1 { c: 0.4, lambda: 0.5, k: 1.0, form: PerturbationForm::Additive };
        assert!(!e1.margin_dominates(&other_c) && !e1.margin_dominates(&e2) && !e3.margin_dominates(&e2));
        let lyapunov = designs(1e-3, PerturbationForm::Lyapunov);
        assert!(!e3.margin_dominates(&lyapunov[2]));
        // The rules: the same perturbation, never negative.
        let rule = |design: &PaperDesign, perturbation: Perturbation| PaperRule {
            design: design.clone(),
            perturbation,
        };
        let lo3 = &designs(1e-3, PerturbationForm::Additive)[2];
        let disc = Perturbation::discrete(50.0, 1.5, 1.0);
        assert!(rule(&e3, disc.clone()).margin_dominates(&rule(lo3, disc.clone())));
        assert!(!rule(&e3, disc).margin_dominates(&rule(lo3, Perturbation::Static)));
        let negative = Perturbation::Continuous { kappa: -1.0, zeta: 1.0 };
        assert!(!rule(&e3, negative.clone()).margin_dominates(&rule(lo3, negative)));
    }

    /// With a fixed error at x = 0 the additive rule fires when the decaying
    /// allowance `κe^{−ζt}` has fallen to `β̄1(|e|)` and not an instant before.
    #[test]
    fn the_additive_reading_fires_exactly_when_the_inequality_first_holds() {
        let perturbation = Perturbation::Continuous { kappa: 10.0, zeta: 1.0 };
        // Example 2: √5·|e| ≥ κe^{−t} with |e| = 0.1 → t* = ln(10/(0.1√5)).
        let r2 = PaperRule { design: ex2(PerturbationForm::Additive), perturbation: perturbation.clone() };
        let l2 = last(0.0, &[0.0, 0.1], 0);
        let t2 = (10.0 / (0.1 * 5f64.sqrt())).ln();
        assert!(!r2.fires(t2 - 1e-9, &State::zeros(), &l2));
        assert!(r2.fires(t2 + 1e-9, &State::zeros(), &l2));
        // Example 3: √2·(1 + 2λL_f)·|e| ≥ κe^{−t} with |e| = 0.1 → t* = ln(10/(0.3√2)).
        let r3 = PaperRule { design: ex3(PerturbationForm::Additive), perturbation };
        let l3 = last(0.0, &[0.06, 0.08], 0);
        let t3 = (10.0 / (0.3 * 2f64.sqrt())).ln();
        assert!(!r3.fires(t3 - 1e-9, &State::zeros(), &l3));
        assert!(r3.fires(t3 + 1e-9, &State::zeros(), &l3));
        // The Lyapunov reading of Example 3 never fires there: its allowance
        // on |e| is p/(√2·r·D), unbounded at r = 0.
        let r3l = PaperRule {
            design: ex3(PerturbationForm::Lyapunov),
            perturbation: Perturbation::Continuous { kappa: 10.0, zeta: 1.0 },
        };
        assert!(!r3l.fires(50.0, &State::zeros(), &l3));
    }
}
