//! Robot preset files (RON): a named θ₁..θ₆ with its source, uncertainty and limits,
//! as written by `formation identify --out robot.ron` and loaded by scenarios
//! (`Unicycle(file: Some("robot.ron"), a: 0.12)`).
//!
//! ```text
//! RobotFile(
//!     name: "my-pioneer",
//!     description: "Pioneer 3-DX identified from log.csv",
//!     source: "formation identify log.csv (λ = 2 rad/s)",
//!     // θ1 \[s\], θ2 \[s\], θ3 [s·m/rad²], θ4 [–], θ5 [s/m], θ6 [–] of model (7)
//!     theta: (0.26038, 0.25095, -0.00049969, 0.99646, 0.002629, 1.0768),
//!     std_err: Some((0.0004, 0.0003, 0.00002, 0.001, 0.0001, 0.001)),
//!     poorly_identified: [],
//!     limits: Some((u_max: 0.75, w_max: 1.745, du_max: Some(0.3), dw_max: Some(1.745))),
//! )
//! ```
//! Only `name` and `theta` are required.

use crate::presets::Preset;
use crate::unicycle::Theta;
use formation_core::CommandLimits;
use serde::{Deserialize, Serialize};

/// A robot preset file (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    /// Display name.
    pub name: String,
    /// What robot it is.
    #[serde(default)]
    pub description: String,
    /// Where the numbers come from.
    #[serde(default)]
    pub source: String,
    /// θ₁..θ₆ [s, s, s·m/rad², –, s/m, –].
    pub theta: [f64; 6],
    /// Standard errors of θ, if identified.
    #[serde(default)]
    pub std_err: Option<[f64; 6]>,
    /// Names (`th1`..`th6`) of parameters the identification flagged as doubtful.
    #[serde(default)]
    pub poorly_identified: Vec<String>,
    /// Command limits (speeds and optional accelerations); `None`: the scenario's.
    #[serde(default)]
    pub limits: Option<CommandLimits>,
}

/// Why a robot file could not be loaded (file, line:column or field and value).
pub type RobotFileError = formation_core::LoadError;

impl RobotFile {
    /// θ.
    pub fn theta(&self) -> Theta {
        Theta(self.theta)
    }

    /// The file of a built-in preset.
    pub fn from_preset(p: &Preset) -> Self {
        Self {
            name: p.name.into(),
            description: p.description.into(),
            source: p.source.into(),
            theta: p.theta.0,
            std_err: None,
            poorly_identified: Vec::new(),
            limits: Some(p.limits),
        }
    }

    /// Parses RON text; `file` names it in messages.
    ///
    /// # Errors
    /// Syntax errors with line:column; θ₁, θ₂ ≤ 0 or non-finite values; invalid limits.
    pub fn from_ron(text: &str, file: &str) -> Result<Self, RobotFileError> {
        let f: RobotFile = ron::from_str(text).map_err(|e| RobotFileError::Syntax {
            file: file.to_string(),
            line: e.span.start.line,
            col: e.span.start.col,
            message: e.code.to_string(),
        })?;
        let invalid = |source| RobotFileError::Invalid {
            file: file.to_string(),
            source,
        };
        f.theta().validate("theta").map_err(invalid)?;
        if let Some(l) = &f.limits {
            l.validate("limits.").map_err(invalid)?;
        }
        Ok(f)
    }

    /// Reads a robot file.
    ///
    /// # Errors
    /// See [`from_ron`](Self::from_ron); an unreadable file.
    pub fn load(path: &std::path::Path) -> Result<Self, RobotFileError> {
        let file = path.display().to_string();
        let text = formation_core::LoadError::read(path)?;
        Self::from_ron(&text, &file)
    }

    /// Reads a robot file without quoting its text in messages: a syntax error gives only
    /// the file and line:column (ron's own messages quote the tokens they found). For
    /// files the user has not vouched for, e.g. outside a scenario's folder, so an error
    /// never echoes the contents of a file that is not a robot file.
    ///
    /// # Errors
    /// As [`load`](Self::load), with the syntax message replaced.
    pub fn load_opaque(path: &std::path::Path) -> Result<Self, RobotFileError> {
        Self::load(path).map_err(|e| match e {
            RobotFileError::Syntax {
                file, line, col, ..
            } => RobotFileError::Syntax {
                file,
                line,
                col,
                message: "not a valid robot file (its text is not shown: the file is outside the scenario's folder)"
                    .into(),
            },
            other => other,
        })
    }

    /// The RON text, with a comment giving θ's units.
    pub fn to_ron(&self) -> String {
        let cfg = ron::ser::PrettyConfig::new().struct_names(true);
        let body = ron::ser::to_string_pretty(self, cfg).expect("a RobotFile always serializes");
        format!(
            "// Robot preset: θ1 [s], θ2 [s], θ3 [s·m/rad²], θ4 [-], θ5 [s/m], θ6 [-] of model (7)\n// (De La Cruz & Carelli 2006). Load in a scenario: Unicycle(file: Some(\"this.ron\"), a: 0.12)\n{body}\n"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::presets;

    #[test]
    fn round_trips_every_preset() {
        for p in presets() {
            let f = RobotFile::from_preset(p);
            let text = f.to_ron();
            let back =
                RobotFile::from_ron(&text, "p.ron").unwrap_or_else(|e| panic!("{e}\n{text}"));
            assert_eq!(back, f);
        }
    }

    #[test]
    fn minimal_file_and_errors() {
        let f = RobotFile::from_ron(
            "RobotFile(name: \"x\", theta: (0.3, 0.2, 0, 1, 0, 1))",
            "a.ron",
        )
        .unwrap();
        assert_eq!(f.theta[0], 0.3);
        let f =
            RobotFile::from_ron("(name: \"x\", theta: (0.3, 0.2, 0, 1, 0, 1))", "a.ron").unwrap();
        assert!(f.limits.is_none());
        let e = RobotFile::from_ron("(name: \"x\",\n theta: (0.3, 0.2, 0, 1, 0))", "a.ron")
            .unwrap_err();
        assert!(matches!(e, RobotFileError::Syntax { line: 2, .. }), "{e}");
        let e = RobotFile::from_ron("(name: \"x\", theta: (-0.3, 0.2, 0, 1, 0, 1))", "a.ron")
            .unwrap_err();
        assert!(e.to_string().contains("θ1"), "{e}");
        let e = RobotFile::from_ron("(name: \"x\", thet: (0.3, 0.2, 0, 1, 0, 1))", "a.ron")
            .unwrap_err();
        assert!(matches!(e, RobotFileError::Syntax { .. }), "{e}");
    }
}
