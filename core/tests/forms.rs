//! The `rule.form` key of the paper's rules: accepted for every example and
//! every paper rule, carried into the rule's design, written out and read
//! back, and refused with one line naming the key when it is not a form.

use etcosim_core::rule::{PaperDesign, PerturbationForm, RuleModel};
use etcosim_core::scenario::Scenario;

fn scenario(example: u8, kind: &str, form: Option<&str>) -> Result<Scenario, String> {
    let form = form.map_or(String::new(), |f| format!("form = {f}\n"));
    let text = format!("[plant]\nmodel = \"example{example}\"\n\n[rule]\nkind = \"{kind}\"\n{form}");
    Scenario::from_toml(&text, "forms-test").map_err(|e| e.to_string())
}

fn form_of(s: &Scenario) -> PerturbationForm {
    match s.loop_model().rule {
        RuleModel::Paper(rule) => match rule.design {
            PaperDesign::Example1 { form, .. }
            | PaperDesign::Example2 { form, .. }
            | PaperDesign::Example3 { form, .. } => form,
        },
        other => panic!("not a paper rule: {other:?}"),
    }
}

#[test]
fn every_example_and_paper_rule_takes_either_form() {
    for example in 1..=3 {
        for kind in ["static", "continuous", "discrete"] {
            for form in [PerturbationForm::Additive, PerturbationForm::Lyapunov] {
                let s = scenario(example, kind, Some(&format!("{:?}", form.name())))
                    .unwrap_or_else(|e| panic!("example{example} {kind} {}: {e}", form.name()));
                assert_eq!(form_of(&s), form, "example{example} {kind}");
                // Written out and read back, the form survives.
                let again = Scenario::from_toml(&s.to_toml(), "again").unwrap();
                assert_eq!(form_of(&again), form, "example{example} {kind} after to_toml");
            }
        }
    }
}

#[test]
fn the_default_form_is_the_additive_reading_for_every_example() {
    for example in 1..=3 {
        let s = scenario(example, "continuous", None).unwrap();
        assert_eq!(form_of(&s), PerturbationForm::Additive, "example{example}");
    }
}

#[test]
fn a_form_that_is_not_one_is_refused_naming_the_key_and_the_choices() {
    for example in 1..=3 {
        for bad in ["\"psi\"", "\"Additive\"", "1", "true"] {
            let e = scenario(example, "continuous", Some(bad)).unwrap_err();
            assert!(e.contains("form"), "example{example} {bad}: {e}");
            assert_eq!(e.lines().count(), 1, "one line: {e}");
            if bad.starts_with('"') {
                assert!(e.contains("\"additive\" or \"lyapunov\""), "example{example} {bad}: {e}");
            }
        }
    }
}
