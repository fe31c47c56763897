//! Where a spec's scenarios live (`<spec dir>/scenarios/*.toml`), and
//! finding one by name or path.

use super::{Scenario, ScenarioError};
use std::path::{Path, PathBuf};

/// Why a scenario could not be found or read. `Display` is one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LookupError {
    /// No scenario of that name or path.
    #[error(
        "scenario '{name}': no file {} (known: {})",
        path.display(),
        if known.is_empty() { "none".to_string() } else { known.join(", ") }
    )]
    NotFound {
        /// The name or path asked for.
        name: String,
        /// The file it stands for.
        path: PathBuf,
        /// The names of the scenarios next to the spec, sorted.
        known: Vec<String>,
    },
    /// The scenario folder holds no scenario.
    #[error(
        "no scenarios in {} (the report flies every *.toml there)",
        dir.display()
    )]
    NoScenarios {
        /// The folder.
        dir: PathBuf,
    },
    /// A scenario file is unusable.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
}

/// Where named scenarios live, for a spec: `<spec dir>/scenarios/`.
pub fn scenario_dir(spec: &Path) -> PathBuf {
    spec.parent()
        .unwrap_or_else(|| Path::new("."))
        .join("scenarios")
}

/// The scenario files next to a spec (`*.toml` in [`scenario_dir`]), sorted
/// by name; none when the folder cannot be read.
pub fn scenario_files(spec: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(scenario_dir(spec))
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// A scenario by file path (a name ending in `.toml`) or by name
/// (`<spec dir>/scenarios/NAME.toml`), read and validated.
pub fn find_scenario(spec: &Path, name: &str) -> Result<Scenario, LookupError> {
    let as_path = Path::new(name);
    let path = if as_path.extension().is_some_and(|x| x == "toml") {
        as_path.to_path_buf()
    } else {
        scenario_dir(spec).join(format!("{name}.toml"))
    };
    if !path.is_file() {
        let known: Vec<String> = scenario_files(spec)
            .iter()
            .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .collect();
        return Err(LookupError::NotFound {
            name: name.to_string(),
            path,
            known,
        });
    }
    Ok(Scenario::read(&path)?)
}

/// Every scenario next to a spec ([`scenario_files`]), read and validated,
/// in file name order; at least one.
pub fn all_scenarios(spec: &Path) -> Result<Vec<Scenario>, LookupError> {
    let files = scenario_files(spec);
    if files.is_empty() {
        return Err(LookupError::NoScenarios {
            dir: scenario_dir(spec),
        });
    }
    Ok(files
        .iter()
        .map(|p| Scenario::read(p))
        .collect::<Result<_, _>>()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_scenario_lists_the_known_ones() {
        let dir = std::env::temp_dir().join(format!("gainsched-lookup-{}", std::process::id()));
        let scenarios = dir.join("scenarios");
        std::fs::create_dir_all(&scenarios).unwrap();
        for name in ["b.toml", "a.toml", "notes.txt"] {
            std::fs::write(scenarios.join(name), "").unwrap();
        }
        let spec = dir.join("spec.toml");
        let e = find_scenario(&spec, "loop").unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "scenario 'loop': no file {} (known: a, b)",
                scenarios.join("loop.toml").display()
            )
        );
        assert_eq!(
            scenario_files(&spec),
            [scenarios.join("a.toml"), scenarios.join("b.toml")]
        );
        // a.toml is empty: read, and refused with its location
        assert!(matches!(
            all_scenarios(&spec),
            Err(LookupError::Scenario(_))
        ));
        std::fs::remove_dir_all(&dir).unwrap();
        let e = all_scenarios(&spec).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "no scenarios in {} (the report flies every *.toml there)",
                scenarios.display()
            )
        );
        assert!(find_scenario(&spec, "loop")
            .unwrap_err()
            .to_string()
            .ends_with("(known: none)"));
    }
}
