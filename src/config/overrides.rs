//! `--set section.key[.index...]=value` overrides, applied to the TOML tree before it is
//! deserialized, and the merge of config layers.

use super::ConfigError;

/// Applies one `section.key[.index...]=value` override to a TOML tree. The value is read as a
/// TOML value (`1.5`, `[1, 2]`, `true`, `"text"`), or as a bare string when it is not one.
pub fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ConfigError> {
    let err = |message: String| ConfigError::Override {
        arg: arg.to_string(),
        message,
    };
    // A line break would let the TOML parser read the rest as other keys and drop them.
    if let Some(c) = arg.chars().find(|c| c.is_control() && *c != '\t') {
        return Err(err(format!(
            "holds the control character {c:?}: one key=value per --set, on one line"
        )));
    }
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| err("expected section.key=value".into()))?;
    let parts: Vec<&str> = key.trim().split('.').collect();
    if parts.len() < 2 || parts.iter().any(|p| p.is_empty()) {
        return Err(err(format!(
            "key `{}` must be section.key (for example scenario.safety_margin)",
            key.trim()
        )));
    }
    let value = parse_value(raw.trim());
    let (last, path) = parts.split_last().expect("at least two parts");
    let mut node = table
        .entry(path[0].to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    for part in &path[1..] {
        node = step_into(node, part).map_err(err)?;
    }
    match node {
        toml::Value::Table(t) => {
            t.insert(last.to_string(), value);
        }
        toml::Value::Array(a) => {
            let i: usize = last
                .parse()
                .map_err(|_| err(format!("`{last}` is not an index into an array")))?;
            let len = a.len();
            let slot = a
                .get_mut(i)
                .ok_or_else(|| err(format!("index {i} is past the array's {len} elements")))?;
            *slot = value;
        }
        _ => {
            return Err(err(format!(
                "`{}` is not a table or an array",
                path.join(".")
            )))
        }
    }
    Ok(())
}

fn step_into<'a>(node: &'a mut toml::Value, part: &str) -> Result<&'a mut toml::Value, String> {
    match node {
        toml::Value::Table(t) => Ok(t
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))),
        toml::Value::Array(a) => {
            let i: usize = part
                .parse()
                .map_err(|_| format!("`{part}` is not an index into an array"))?;
            let len = a.len();
            a.get_mut(i).ok_or_else(|| {
                format!("index {i} is past the array's {len} elements (set the whole array)")
            })
        }
        _ => Err(format!(
            "`{part}` is inside a value that is not a table or an array"
        )),
    }
}

fn parse_value(raw: &str) -> toml::Value {
    format!("v = {raw}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()))
}

/// Merges `over` into `base`: tables merge key by key, everything else is replaced.
pub(super) fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}
