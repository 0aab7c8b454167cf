//! `--set key.path=value` overrides, applied to the scene's JSON before it is read.
//!
//! A key path is object keys separated by `.`, each optionally followed by array indices:
//! `solver.kind`, `fluid[0].min[1]`, `boundary.shapes[2].sphere.radius`. The value is parsed
//! as JSON (`0.5`, `true`, `[0, 1]`, `{"box": ...}`); text that is not JSON is taken as a
//! string (`solver.kind=iisph`). Missing object keys are created; an index must name an
//! existing array element or the one just past the end (which appends:
//! `boundary.shapes[1]={"sphere": ...}` on a list of one shape). Setting `particle_spacing` removes `particle_radius` and vice
//! versa, so that an override of the resolution replaces whichever the file gives.

use super::error::{SceneError, json_text};
use serde_json::{Map, Value};

/// One step of a key path.
#[derive(Clone, Debug, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
}

fn bad(file: &str, text: &str, message: impl Into<String>) -> SceneError {
    SceneError::new(file, "--set", json_text(&Value::String(text.to_string())), message)
}

/// Parses `a.b[2].c` into steps.
fn parse_path(file: &str, text: &str, path: &str) -> Result<Vec<Step>, SceneError> {
    let mut steps = Vec::new();
    if path.is_empty() {
        return Err(bad(file, text, "the key path before `=` is empty"));
    }
    for part in path.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(at) => (&part[..at], &part[at..]),
            None => (part, ""),
        };
        if name.is_empty() {
            return Err(bad(
                file,
                text,
                format!("empty key in the key path `{path}` (expected `key.key[index]...`)"),
            ));
        }
        if name.contains(']') {
            return Err(bad(file, text, format!("unbalanced `]` in the key `{part}`")));
        }
        steps.push(Step::Key(name.to_string()));
        while !rest.is_empty() {
            let Some(close) = rest.find(']') else {
                return Err(bad(file, text, format!("unclosed `[` in the key `{part}`")));
            };
            if !rest.starts_with('[') {
                return Err(bad(file, text, format!("unexpected `{rest}` in the key `{part}`")));
            }
            let index = &rest[1..close];
            let Ok(index) = index.parse::<usize>() else {
                return Err(bad(
                    file,
                    text,
                    format!("bad index `[{index}]` in the key `{part}` (expected a non-negative integer)"),
                ));
            };
            steps.push(Step::Index(index));
            rest = &rest[close + 1..];
        }
    }
    Ok(steps)
}

/// The path so far, as written in a key path.
fn path_text(steps: &[Step]) -> String {
    let mut s = String::new();
    for step in steps {
        match step {
            Step::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Step::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

fn kind_of(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Applies one `key.path=value` override to `root`.
pub(crate) fn apply_override(root: &mut Value, file: &str, text: &str) -> Result<(), SceneError> {
    let Some((path, value_text)) = text.split_once('=') else {
        return Err(bad(file, text, "an override must be `key.path=value` (no `=` found)"));
    };
    let path = path.trim();
    let steps = parse_path(file, text, path)?;
    let value_text = value_text.trim();
    let new_value = serde_json::from_str::<Value>(value_text).unwrap_or_else(|_| Value::String(value_text.to_string()));

    let mut cur = &mut *root;
    for (n, step) in steps.iter().enumerate() {
        let last = n + 1 == steps.len();
        match step {
            Step::Key(key) => {
                if cur.is_null() {
                    *cur = Value::Object(Map::new());
                }
                let Value::Object(map) = cur else {
                    return Err(bad(
                        file,
                        text,
                        format!(
                            "`{}` is {}, not an object with the key `{key}`",
                            if n == 0 {
                                "(root)".to_string()
                            } else {
                                path_text(&steps[..n])
                            },
                            kind_of(cur)
                        ),
                    ));
                };
                if n == 0 && last {
                    // One resolution key replaces the other.
                    match key.as_str() {
                        "particle_spacing" => {
                            map.remove("particle_radius");
                        }
                        "particle_radius" => {
                            map.remove("particle_spacing");
                        }
                        _ => {}
                    }
                }
                cur = map.entry(key.clone()).or_insert(Value::Null);
            }
            Step::Index(index) => {
                let here = path_text(&steps[..n]);
                let Value::Array(items) = cur else {
                    return Err(bad(
                        file,
                        text,
                        format!("`{here}` is {}, not an array to index with [{index}]", kind_of(cur)),
                    ));
                };
                let len = items.len();
                if *index == len {
                    items.push(Value::Null);
                }
                let Some(item) = items.get_mut(*index) else {
                    return Err(bad(
                        file,
                        text,
                        format!("index [{index}] is out of range: `{here}` has {len} elements (index {len} appends)"),
                    ));
                };
                cur = item;
            }
        }
    }
    *cur = new_value;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn paths() {
        let mut v = json!({"a": {"b": [1, {"c": 2}]}});
        apply_override(&mut v, "f", "a.b[1].c=3").unwrap();
        assert_eq!(v, json!({"a": {"b": [1, {"c": 3}]}}));
        apply_override(&mut v, "f", "x.y=hello").unwrap();
        assert_eq!(v["x"]["y"], json!("hello"));
        apply_override(&mut v, "f", "a.b[0]=[1, 2]").unwrap();
        assert_eq!(v["a"]["b"][0], json!([1, 2]));
        apply_override(&mut v, "f", "a.b[2]=true").unwrap();
        assert_eq!(v["a"]["b"][2], json!(true));
        for bad in [
            "a.b",
            "=3",
            "a..b=1",
            "a.b[=1",
            "a.b[x]=1",
            "a.b[4]=1",
            "a.b[0].c=1",
            "a.b]=1",
        ] {
            let e = apply_override(&mut v, "f", bad).unwrap_err();
            assert_eq!(e.key, "--set", "{bad}");
            assert!(e.value.contains(bad), "{bad}: {e}");
        }
    }

    #[test]
    fn resolution_keys_replace_each_other() {
        let mut v = json!({"particle_radius": 0.01});
        apply_override(&mut v, "f", "particle_spacing=0.05").unwrap();
        assert_eq!(v, json!({"particle_spacing": 0.05}));
    }
}
