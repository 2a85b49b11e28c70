//! Reading and writing the files of the command line: weight vectors, initial conditions and
//! ONNX policies.

use std::path::{Path, PathBuf};

use crate::engine::episode::InitialConditions;
use crate::engine::policy::onnx::{Decode, OnnxModel};
use crate::engine::q::{QModel, QWeights, WeightsDocument};

#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("cannot write {path}: {source}")]
    Write { path: PathBuf, source: std::io::Error },
    #[error("{path} is not valid: {message}")]
    Invalid { path: PathBuf, message: String },
}

fn read(path: &Path) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|source| FileError::Read { path: path.to_owned(), source })
}

/// Read what M-1 plays: a training result (`{"w": [...], ...}` for the paper's learner, or
/// `{"q": {...}, ...}` for any other, as `pegq train --out` writes them), a bare model
/// (`{"kind": "mlp", ...}`), or a bare array of four weights.
pub fn read_weights(path: &Path) -> Result<QModel, FileError> {
    let text = read(path)?;
    let invalid = |message: String| FileError::Invalid { path: path.to_owned(), message };
    match serde_json::from_str::<WeightsDocument>(&text) {
        Ok(document) => document.into_model().map_err(|e| invalid(e.to_string())),
        Err(e) => {
            // Four numbers the shapes refused for their range: say which rule they break, not
            // that the document has none of the shapes.
            let four = serde_json::from_str::<[f64; 4]>(&text)
                .or_else(|_| serde_json::from_str::<FourWeights>(&text).map(|d| d.w));
            match four.map(QWeights::checked) {
                Ok(Err(range)) => Err(invalid(range.to_string())),
                _ => Err(invalid(format!("{} ({e})", WeightsDocument::EXPECTED))),
            }
        }
    }
}

/// A training result's weights, read without their range check (to name the rule they break).
#[derive(serde::Deserialize)]
struct FourWeights {
    w: [f64; 4],
}

/// Largest ONNX policy file the command line reads (the server's default limit too).
pub const MAX_POLICY_FILE_BYTES: u64 = crate::domain::policy::DEFAULT_MAX_POLICY_BYTES as u64;

/// Read and check an ONNX evader (the contract of docs/policies.md).
pub fn read_policy(path: &Path, decode: Decode, pursuers: Option<usize>) -> Result<OnnxModel, FileError> {
    let invalid = |message: String| FileError::Invalid { path: path.to_owned(), message };
    let size = std::fs::metadata(path).map_err(|source| FileError::Read { path: path.to_owned(), source })?.len();
    if size > MAX_POLICY_FILE_BYTES {
        return Err(invalid(format!("{size} bytes, over the {MAX_POLICY_FILE_BYTES} a policy may have")));
    }
    let bytes = std::fs::read(path).map_err(|source| FileError::Read { path: path.to_owned(), source })?;
    OnnxModel::from_bytes(&bytes, decode, pursuers).map_err(|e| invalid(e.to_string()))
}

/// Read initial conditions `{"evader": [x, y], "pursuers": [[x, y], ...], "target": [x, y]}`.
pub fn read_initial_conditions(path: &Path) -> Result<InitialConditions, FileError> {
    serde_json::from_str(&read(path)?).map_err(|e| FileError::Invalid { path: path.to_owned(), message: e.to_string() })
}

/// Write `value` as pretty JSON.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), FileError> {
    let text = serde_json::to_string_pretty(value).expect("engine results serialize");
    std::fs::write(path, text + "\n").map_err(|source| FileError::Write { path: path.to_owned(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_file(name: &str, contents: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pegq-files-{}-{name}", std::process::id()));
        std::fs::write(&dir, contents).unwrap();
        dir
    }

    #[test]
    fn weights_in_both_shapes() {
        let a = temp_file("a.json", r#"{"w":[1,2,3,4],"converged":true}"#);
        assert_eq!(read_weights(&a).unwrap(), QWeights([1.0, 2.0, 3.0, 4.0]).into());
        let b = temp_file("b.json", "[0.5, 0.25, 0, -1]");
        assert_eq!(read_weights(&b).unwrap(), QWeights([0.5, 0.25, 0.0, -1.0]).into());
        let c = temp_file("c.json", "[1, 2]");
        assert!(matches!(read_weights(&c), Err(FileError::Invalid { .. })));
        assert!(matches!(read_weights(Path::new("/nonexistent/w.json")), Err(FileError::Read { .. })));
        for p in [a, b, c] {
            let _ = std::fs::remove_file(p);
        }
    }

    #[test]
    fn initial_conditions_reject_unknown_fields() {
        let ok = temp_file("ic.json", r#"{"evader":[4,4],"pursuers":[[5,4]],"target":[8,8]}"#);
        assert_eq!(read_initial_conditions(&ok).unwrap().pursuers, vec![[5.0, 4.0]]);
        let bad = temp_file("ic2.json", r#"{"evader":[4,4],"pursuer":[[5,4]],"target":[8,8]}"#);
        assert!(read_initial_conditions(&bad).is_err());
        for p in [ok, bad] {
            let _ = std::fs::remove_file(p);
        }
    }
}
