//! `--set key=value` overrides of an experiment file, for sweeps and external tuners (Optuna,
//! Ray Tune): the dotted key of any field, a TOML value, applied after the file is read and
//! checked like the file itself.
//!
//! A value is read as TOML (`1e-4`, `true`, `[128, 128]`, `"random"`); anything that is not
//! a TOML value is taken as a string, so `--set scenario.map_order=random` needs no quotes.

use std::path::Path;

use super::ExperimentConfig;
use crate::error::{Error, Result};
use crate::validate::Validate;

/// One `key=value` override.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted key, as error messages name fields (`agent.actor_lr`).
    pub key: String,
    /// The value as written.
    pub text: String,
    value: toml::Value,
}

impl std::str::FromStr for Override {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        let Some((key, text)) = s.split_once('=') else {
            return Err(Error::Usage(format!("--set {s:?}: write KEY=VALUE, for example --set agent.actor_lr=1e-4")));
        };
        let (key, text) = (key.trim(), text.trim());
        let segment_ok = |seg: &str| !seg.is_empty() && seg.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !key.split('.').all(segment_ok) {
            return Err(Error::Usage(format!(
                "--set {s:?}: the key {key:?} is not a dotted field name such as agent.actor_lr"
            )));
        }
        let value = match toml::from_str::<toml::Table>(&format!("v = {text}")) {
            Ok(mut t) => t.remove("v").unwrap_or_else(|| toml::Value::String(text.to_string())),
            Err(_) => toml::Value::String(text.to_string()),
        };
        Ok(Self { key: key.to_string(), text: text.to_string(), value })
    }
}

impl std::fmt::Display for Override {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}={}", self.key, self.text)
    }
}

/// `cfg` with `overrides` applied in order, then validated. `file` is the experiment file they
/// modify (named in messages).
///
/// Fails naming the override when its key is not a field (listing the section's fields), its
/// value has the wrong type, or the result does not validate.
pub fn apply_overrides(cfg: &ExperimentConfig, overrides: &[Override], file: &Path) -> Result<ExperimentConfig> {
    if overrides.is_empty() {
        return Ok(cfg.clone());
    }
    let mut value =
        toml::Value::try_from(cfg).map_err(|e| Error::internal(format!("cannot write the config as TOML: {e}")))?;
    for o in overrides {
        set(&mut value, o)?;
    }
    let out: ExperimentConfig = value.try_into().map_err(|e: toml::de::Error| {
        let msg = e.message().trim_end().to_string();
        Error::Usage(format!("--set {} (on {}): {msg}", overrides_named(overrides), file.display()))
    })?;
    out.validate().map_err(|e| Error::Usage(format!("--set on {}: {e}", file.display())))?;
    Ok(out)
}

/// All overrides, as the command line gave them.
fn overrides_named(overrides: &[Override]) -> String {
    overrides.iter().map(ToString::to_string).collect::<Vec<_>>().join(" --set ")
}

/// Puts one override into the config's TOML tree; the key's sections must exist and be tables.
fn set(root: &mut toml::Value, o: &Override) -> Result<()> {
    let segments: Vec<&str> = o.key.split('.').collect();
    let (last, sections) = segments.split_last().ok_or_else(|| Error::Usage(format!("--set {o}: empty key")))?;
    let mut table = root.as_table_mut().ok_or_else(|| Error::internal("the config is not a table"))?;
    let mut path = String::new();
    for seg in sections {
        let fields = field_list(table);
        match table.get_mut(*seg) {
            Some(toml::Value::Table(t)) => table = t,
            Some(_) => {
                return Err(Error::Usage(format!("--set {o}: {path}{seg} is a value, not a section")));
            }
            None => {
                return Err(Error::Usage(format!(
                    "--set {o}: no section {path}{seg}; {} holds {fields}",
                    if path.is_empty() {
                        "the config".to_string()
                    } else {
                        format!("[{}]", path.trim_end_matches('.'))
                    }
                )));
            }
        }
        path.push_str(seg);
        path.push('.');
    }
    if let Some(toml::Value::Table(section)) = table.get(*last) {
        return Err(Error::Usage(format!(
            "--set {o}: {path}{last} is a section: set one of its fields, {}",
            field_list(section)
        )));
    }
    // A field left unset (an optional one) is not in the tree: inserting it is fine, and a
    // misspelt one is refused when the tree is read back into the config, naming the fields.
    table.insert((*last).to_string(), o.value.clone());
    Ok(())
}

fn field_list(table: &toml::Table) -> String {
    table.keys().map(String::as_str).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn apply(sets: &[&str]) -> Result<ExperimentConfig> {
        let overrides: Vec<Override> = sets.iter().map(|s| s.parse()).collect::<Result<_>>()?;
        apply_overrides(&ExperimentConfig::default(), &overrides, Path::new("base.toml"))
    }

    #[test]
    fn values_are_read_as_toml_or_as_strings() {
        let cfg = apply(&["agent.actor_lr=3e-4", "agent.actor_hidden=[64, 64]", "seed=9", "scenario.map_order=random"])
            .expect("overrides");
        assert_eq!(cfg.agent.actor_lr, 3e-4);
        assert_eq!(cfg.agent.actor_hidden, [64, 64]);
        assert_eq!(cfg.seed, 9);
        assert_eq!(cfg.scenario.map_order, crate::env::MapOrder::Random);
    }

    #[test]
    fn unknown_keys_wrong_types_and_bad_values_are_refused_by_name() {
        let e = apply(&["agent.actor_lrr=1e-4"]).unwrap_err().to_string();
        assert!(e.contains("actor_lrr") && e.contains("actor_lr"), "{e}");
        let e = apply(&["agnt.actor_lr=1e-4"]).unwrap_err().to_string();
        assert!(e.contains("no section agnt") && e.contains("agent"), "{e}");
        let e = apply(&["agent.actor_lr=fast"]).unwrap_err().to_string();
        assert!(e.contains("agent.actor_lr=fast"), "{e}");
        let e = apply(&["lidar.beams=0"]).unwrap_err().to_string();
        assert!(e.contains("lidar.beams"), "{e}");
        let e = apply(&["agent=1"]).unwrap_err().to_string();
        assert!(e.contains("is a section"), "{e}");
        assert!("agent.actor_lr".parse::<Override>().is_err());
        assert!("a..b=1".parse::<Override>().is_err());
    }
}
