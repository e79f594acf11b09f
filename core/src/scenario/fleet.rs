//! Mixed fleets: a scenario file whose `[fleet]` table names one scenario per
//! loop, run together by `etcosim run FILE`.
//!
//! ```toml
//! name = "mixed"                                   # optional
//! [fleet]
//! loops = ["example1-static", "example2-static", "my-plant.toml"]
//! phase = "spread"                                 # optional: aligned | spread
//! ```
//!
//! An entry is a built-in name or a scenario file (a relative path is taken
//! from the fleet file's folder). A fleet file holds nothing but `name`,
//! `description` and `[fleet]`; every loop runs at one tick rate, as the
//! plants share one deadline grid that `phase` aligns or spreads.

use super::schema::{self, FleetFile, Text, show};
use super::{Scenario, ScenarioError};
use std::path::Path;
use toml::Table;

/// The most loops a fleet may have.
pub const MAX_FLEET_LOOPS: usize = 64;

/// Where the plants' deadline grids lie relative to each other.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FleetPhase {
    /// Every plant on the same grid.
    Aligned,
    /// Plant `k` of N is k/N of a tick after plant 0.
    Spread,
}

/// One loop of a fleet file.
#[derive(Clone, Debug, PartialEq)]
pub struct FleetMember {
    /// The entry as written in `fleet.loops`.
    pub entry: String,
    /// Its scenario.
    pub scenario: Scenario,
}

/// A checked fleet file.
#[derive(Clone, Debug, PartialEq)]
pub struct FleetSpec {
    /// The file's `name`, or its stem.
    pub name: String,
    /// The file's `description`.
    pub description: String,
    /// One scenario per loop, in loop order.
    pub loops: Vec<FleetMember>,
    /// The file's `phase`, if it sets one.
    pub phase: Option<FleetPhase>,
}

/// Whether the parsed document has a `[fleet]` table.
pub(crate) fn is_fleet(root: &Table) -> bool {
    root.contains_key("fleet")
}

/// Reads and checks a fleet document; `folder` is where relative entries are
/// looked for, `fallback_name` the name when the file has none.
pub(crate) fn fleet(root: &Table, folder: &Path, fallback_name: &str) -> Result<FleetSpec, ScenarioError> {
    for (key, value) in root {
        if !["name", "description", "fleet"].contains(&key.as_str()) {
            return Err(ScenarioError::new(
                key,
                show(value),
                "nothing beside [fleet] but name and description (each loop's scenario sets its own plant, rule and timing)",
            ));
        }
    }
    let file: FleetFile = schema::read(root).map_err(|e| e.error)?;
    let entries = file.fleet.loops.unwrap_or_default();
    let allowed =
        format!("1 to {MAX_FLEET_LOOPS} scenarios, one per loop (built-in names or scenario files)");
    if entries.is_empty() || entries.len() > MAX_FLEET_LOOPS {
        let value = match root.get("fleet").and_then(|f| f.get("loops")) {
            None => "(missing)".to_string(),
            Some(v) if entries.is_empty() => show(v),
            Some(_) => format!("({} entries)", entries.len()),
        };
        return Err(ScenarioError::new("fleet.loops", value, allowed));
    }
    let phase = match file.fleet.phase.map(|t| t.0) {
        None => None,
        Some(p) if p == "aligned" => Some(FleetPhase::Aligned),
        Some(p) if p == "spread" => Some(FleetPhase::Spread),
        Some(p) => {
            return Err(ScenarioError::new("fleet.phase", format!("{p:?}"), "\"aligned\" or \"spread\""));
        }
    };
    let mut loops: Vec<FleetMember> = Vec::with_capacity(entries.len());
    for (k, Text(entry)) in entries.into_iter().enumerate() {
        let field = format!("fleet.loops[{k}]");
        let scenario = member(&entry, folder)
            .map_err(|allowed| ScenarioError::new(&field, format!("{entry:?}"), allowed))?;
        if let Some(first) = loops.first() {
            let (want, got) = (first.scenario.timing.rate_hz, scenario.timing.rate_hz);
            if got != want {
                return Err(ScenarioError::new(
                    field,
                    format!("{entry:?}"),
                    format!(
                        "a scenario at {} Hz like fleet.loops[0], not {} Hz (a fleet's plants share one tick grid)",
                        schema::fmt_num(want),
                        schema::fmt_num(got)
                    ),
                ));
            }
        }
        loops.push(FleetMember { entry, scenario });
    }
    Ok(FleetSpec {
        name: file.name.map_or_else(|| fallback_name.to_string(), |t| t.0),
        description: file.description.map(|t| t.0).unwrap_or_default(),
        loops,
        phase,
    })
}

/// The scenario of one entry, or what the entry should have been.
fn member(entry: &str, folder: &Path) -> Result<Scenario, String> {
    let path = folder.join(entry);
    let at = if Scenario::builtin(entry).is_some() || Path::new(entry).is_absolute() {
        entry.to_string()
    } else {
        path.to_string_lossy().into_owned()
    };
    match Scenario::load(&at) {
        Ok(s) => Ok(s),
        Err(ScenarioError::Unknown(_)) => {
            Err("a built-in scenario (see `etcosim scenarios`) or a scenario file".to_string())
        }
        Err(ScenarioError::Field { field, .. }) if field == "fleet" => {
            Err("a single loop's scenario, not another fleet (fleets do not nest)".to_string())
        }
        Err(e) => Err(format!("a valid scenario ({e})")),
    }
}
