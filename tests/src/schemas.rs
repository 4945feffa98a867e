//! The JSON outputs against their schemas (`schemas/*.schema.json`), checked by an independent
//! JSON Schema validator (the `jsonschema` crate, draft 2020-12), not by our own types.

use std::path::Path;

/// What is wrong with `doc` against `schemas/<name>.schema.json`: one line per violation, with
/// where in the document it is.
pub fn violations(name: &str, doc: &serde_json::Value) -> Vec<String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schemas").join(format!("{name}.schema.json"));
    let schema: serde_json::Value = match std::fs::read_to_string(&path)
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(s) => s,
        Err(e) => return vec![format!("{}: {e}", path.display())],
    };
    match jsonschema::validator_for(&schema) {
        Ok(v) => v.iter_errors(doc).map(|e| format!("{}: {e}", e.instance_path())).collect(),
        Err(e) => vec![format!("{}: not a valid schema: {e}", path.display())],
    }
}
