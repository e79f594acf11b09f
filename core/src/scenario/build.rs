//! From a checked [`Scenario`] to the executable models: the plant, its
//! controller, the triggering rule and the disturbance.

use super::{PaperKind, PaperParams, PlantSpec, RuleSpec, Scenario};
use crate::Dist;
use crate::closed_loop::LoopModel;
use crate::controller::ControllerModel;
use crate::plant::{Example1, Example2, Example3, Linear, PlantModel, SectorNonlinearity};
use crate::rule::{PaperDesign, PaperRule, Periodic, Perturbation, Relative, RuleModel};
use nalgebra::SMatrix;

impl Scenario {
    /// Builds the executable loop (plant, controller, rule, disturbance).
    pub fn loop_model(&self) -> LoopModel {
        let (plant, controller) = match &self.plant {
            PlantSpec::Example1 { k, c_bar } => {
                (PlantModel::Example1(Example1 { k: *k, c_bar: *c_bar }), ControllerModel::Example1 { k: *k })
            }
            PlantSpec::Example2 { k, c_bar, h_a, h_b } => (
                PlantModel::Example2(Example2 { h: SectorNonlinearity { a: *h_a, b: *h_b }, c_bar: *c_bar }),
                ControllerModel::Example2 { k: *k },
            ),
            PlantSpec::Example3 { a, b, c_bar } => {
                (PlantModel::Example3(Example3 { a: *a, b: *b, c_bar: *c_bar }), ControllerModel::Example3)
            }
            PlantSpec::Linear { a, b, k, disturbance_gain, disturbance_direction } => {
                let (n, m) = (a.len(), b.first().map_or(0, Vec::len));
                let mut d = Dist::zeros();
                d.as_mut_slice()[..n].copy_from_slice(disturbance_direction);
                let norm = d.norm();
                if norm > 0.0 {
                    d /= norm;
                }
                (
                    PlantModel::Linear(Linear {
                        n,
                        m,
                        a: padded(a),
                        b: padded(b),
                        disturbance_gain: *disturbance_gain,
                        direction: d,
                    }),
                    ControllerModel::Linear { k: padded(k) },
                )
            }
        };
        let rule = match &self.rule {
            RuleSpec::Periodic { period_s } => RuleModel::Periodic(Periodic { period: *period_s }),
            RuleSpec::Relative { sigma } => RuleModel::Relative(Relative { sigma: *sigma }),
            RuleSpec::Paper { kind, params } => RuleModel::Paper(PaperRule {
                design: paper_design(&self.plant, params),
                perturbation: match kind {
                    PaperKind::Static => Perturbation::Static,
                    PaperKind::Continuous => {
                        Perturbation::Continuous { kappa: params.kappa, zeta: params.zeta }
                    }
                    PaperKind::Discrete => {
                        Perturbation::discrete(params.kappa_hat, params.theta, params.delta_s)
                    }
                },
            }),
        };
        LoopModel { plant, controller, rule, disturbance: self.disturbance.clone() }
    }
}

/// A matrix given as rows, padded with zeros to the fixed size.
fn padded<const R: usize, const C: usize>(rows: &[Vec<f64>]) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|i, j| rows.get(i).and_then(|r| r.get(j)).copied().unwrap_or(0.0))
}

/// The paper's design for `plant` with `params` (only for example plants).
pub fn paper_design(plant: &PlantSpec, params: &PaperParams) -> PaperDesign {
    match plant {
        PlantSpec::Example1 { k, .. } => {
            PaperDesign::Example1 { c: params.c, lambda: params.lambda, k: *k, form: params.form }
        }
        PlantSpec::Example2 { h_a, h_b, .. } => PaperDesign::Example2 {
            c: params.c,
            lambda: params.lambda,
            l_f: params.l_f,
            l_k: params.l_k,
            c2: SectorNonlinearity { a: *h_a, b: *h_b }.c2(),
            form: params.form,
        },
        PlantSpec::Example3 { a, b, .. } => PaperDesign::Example3 {
            c: params.c,
            lambda: params.lambda,
            l_f: params.l_f,
            a: *a,
            b: *b,
            form: params.form,
        },
        PlantSpec::Linear { .. } => unreachable!("validation rejects paper rules on linear plants"),
    }
}
