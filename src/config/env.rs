//! The environment's layer of the settings: `EXEMPLAR_<SECTION>_<KEY>` for
//! every key of `[precompute]` and `[teaching]` by its serde name, the
//! command line's flags merged by the same names, and the typed readers
//! [`super::Config::apply_env`] uses for the top-level variables.

use serde::Serialize;

/// A yes/no environment variable: 1/true/yes or 0/false/no.
fn parse_flag(name: &str, v: &str) -> anyhow::Result<bool> {
    match v {
        "1" | "true" | "yes" => Ok(true),
        "0" | "false" | "no" => Ok(false),
        _ => anyhow::bail!("{name} must be 0 or 1, not {v:?}"),
    }
}

/// `EXEMPLAR_<SECTION>_<KEY>` for every key of a section, by the key's
/// serde name (upper case), so that no key is named twice: each variable
/// set is read as its key's current JSON type (a number, a string, a flag
/// as 0/1, a comma-separated list; for a key that is unset, the empty
/// string leaves it unset, a comma-separated value is a list, a number a
/// number, anything else a string) and must then fit the section's type;
/// one that does not is named with its value.
pub(super) fn section_env<T>(
    section: &str,
    slot: &mut T,
    get: &impl Fn(&str) -> Option<String>,
) -> anyhow::Result<()>
where
    T: Serialize + serde::de::DeserializeOwned,
{
    use serde_json::Value;
    let Value::Object(mut map) = serde_json::to_value(&*slot)? else {
        anyhow::bail!("[{section}] is not a table");
    };
    let keys: Vec<String> = map.keys().cloned().collect();
    let mut changed = false;
    for key in keys {
        let name = format!("EXEMPLAR_{}_{}", section, key).to_uppercase();
        let Some(raw) = get(&name) else { continue };
        let bad = |e: &dyn std::fmt::Display| anyhow::anyhow!("{name}={raw:?} is not valid: {e}");
        let value = env_value(&map[&key], raw.trim()).map_err(|e| bad(&e))?;
        map.insert(key, value);
        serde_json::from_value::<T>(Value::Object(map.clone())).map_err(|e| bad(&e))?;
        changed = true;
    }
    if changed {
        *slot = serde_json::from_value(Value::Object(map))?;
    }
    Ok(())
}

/// Sets the keys of `section` that `overrides` serialises (its unset
/// options skipped), by serde name: the command line's `[precompute]`
/// flags. An override that is not a key of the section, or does not fit
/// it, is an error.
pub fn merge_keys<T, O>(section: &mut T, overrides: &O) -> anyhow::Result<()>
where
    T: Serialize + serde::de::DeserializeOwned,
    O: Serialize,
{
    use serde_json::Value;
    let (Value::Object(mut map), Value::Object(set)) = (
        serde_json::to_value(&*section)?,
        serde_json::to_value(overrides)?,
    ) else {
        anyhow::bail!("a section and its overrides are tables");
    };
    if set.is_empty() {
        return Ok(());
    }
    for (key, value) in set {
        anyhow::ensure!(map.contains_key(&key), "{key} is not a key of the section");
        map.insert(key, value);
    }
    *section = serde_json::from_value(Value::Object(map))?;
    Ok(())
}

/// An environment variable's text as a value of the JSON type of `like`.
fn env_value(like: &serde_json::Value, v: &str) -> Result<serde_json::Value, String> {
    use serde_json::Value;
    let number = |s: &str| -> Result<Value, String> {
        let s = s.trim();
        let n = match like {
            Value::Number(n) if n.is_u64() => s.parse::<u64>().ok().map(Into::into),
            Value::Number(n) if n.is_i64() => s.parse::<i64>().ok().map(Into::into),
            _ => s.parse::<f64>().ok().and_then(serde_json::Number::from_f64),
        };
        n.map(Value::Number)
            .ok_or_else(|| format!("{s:?} is not a number of this setting's kind"))
    };
    match like {
        Value::Number(_) => number(v),
        Value::Bool(_) => parse_flag("the flag", v)
            .map(Value::Bool)
            .map_err(|e| e.to_string()),
        Value::String(_) => Ok(Value::String(v.to_string())),
        Value::Array(items) => {
            let first = items.first().cloned().unwrap_or(Value::Null);
            v.split(',')
                .map(|s| env_value(&first, s.trim()))
                .collect::<Result<Vec<_>, _>>()
                .map(Value::Array)
        }
        Value::Null if v.is_empty() => Ok(Value::Null),
        Value::Null if v.contains(',') => v
            .split(',')
            .map(&number)
            .collect::<Result<Vec<_>, _>>()
            .map(Value::Array),
        Value::Null => Ok(number(v).unwrap_or_else(|_| Value::String(v.to_string()))),
        Value::Object(_) => Err("a table cannot be set from one variable".into()),
    }
}

/// The environment, as [`Config::apply_env`] reads it: each variable that is
/// set parsed into its setting, an unparsable one named with its value.
pub(super) struct Env<G>(pub(super) G);

impl<G: Fn(&str) -> Option<String>> Env<G> {
    pub(super) fn set<T>(&self, name: &str, slot: &mut T) -> anyhow::Result<()>
    where
        T: std::str::FromStr,
        T::Err: std::fmt::Display,
    {
        if let Some(v) = (self.0)(name) {
            *slot = v
                .trim()
                .parse()
                .map_err(|e| anyhow::anyhow!("{name}={v:?} is not valid: {e}"))?;
        }
        Ok(())
    }

    pub(super) fn set_flag(&self, name: &str, slot: &mut bool) -> anyhow::Result<()> {
        if let Some(v) = (self.0)(name) {
            *slot = parse_flag(name, &v)?;
        }
        Ok(())
    }

    /// A comma-separated list.
    pub(super) fn set_list<T>(&self, name: &str, slot: &mut Vec<T>) -> anyhow::Result<()>
    where
        T: std::str::FromStr,
        T::Err: std::fmt::Display,
    {
        if let Some(v) = (self.0)(name) {
            *slot = v
                .split(',')
                .map(|s| {
                    s.trim()
                        .parse()
                        .map_err(|e| anyhow::anyhow!("{name}={v:?}: {s:?} is not valid: {e}"))
                })
                .collect::<anyhow::Result<_>>()?;
        }
        Ok(())
    }
}
