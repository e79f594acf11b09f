//! `etcosim scenarios` and `etcosim scenarios show NAME`.

use crate::{CmdResult, bad_input};
use clap::{Args, Subcommand};
use etcosim_core::scenario::{BUILTINS, DEFAULT_SCENARIO, Scenario};

/// Arguments of `etcosim scenarios`.
#[derive(Args, Debug)]
pub struct ScenariosArgs {
    #[command(subcommand)]
    action: Option<Action>,
    /// Print the list as JSON: `[{"name", "description", "default"}]`.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand, Debug)]
enum Action {
    /// Print a built-in scenario as commented TOML, to start editing from.
    Show {
        /// Built-in scenario name (see `etcosim scenarios`).
        name: String,
    },
}

/// Lists the built-ins (name first, one per line) or prints one.
pub fn run(args: ScenariosArgs) -> CmdResult {
    match args.action {
        None if args.json => {
            let list: Vec<_> = BUILTINS
                .iter()
                .map(|(n, d)| serde_json::json!({"name": n, "description": d, "default": *n == DEFAULT_SCENARIO}))
                .collect();
            println!("{}", serde_json::to_string_pretty(&list)?);
            Ok(())
        }
        None => {
            let width = BUILTINS.iter().map(|(n, _)| n.len()).max().unwrap_or(0);
            for (name, description) in BUILTINS {
                let mark = if *name == DEFAULT_SCENARIO { " (default)" } else { "" };
                println!("{name:width$}  {description}{mark}");
            }
            Ok(())
        }
        Some(Action::Show { name }) => {
            let s = Scenario::builtin(&name).ok_or_else(|| {
                bad_input(anyhow::anyhow!(
                    "unknown built-in scenario {name:?}; `etcosim scenarios` lists them"
                ))
            })?;
            print!("{}", s.to_toml());
            Ok(())
        }
    }
}
