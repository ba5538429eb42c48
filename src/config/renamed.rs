//! Keys an earlier version of the experiment file had under another name, still read.
//!
//! The three drive limits lived twice, in `[nav]` (which `eval` used) and in
//! `[planner.pursuit]` (which `plan` used), and `eval` silently let `[nav]` win. They are now
//! `[drive]`, read by every method; pure pursuit, a controller rather than a planner, moved
//! from `[planner.pursuit]` to `[pursuit]`. An old file keeps working: its keys are moved to the new
//! names before parsing, with a warning per key, and `[nav]` still wins where the two
//! disagreed, as it did in `eval`.

use crate::error::FieldError;

/// Old key and the key that replaces it, in the order they are moved (so `[nav]`, which `eval`
/// used, comes first and wins over `[planner.pursuit]`).
pub const RENAMED_KEYS: [(&str, &str); 9] = [
    ("nav.goal_tolerance", "drive.goal_tolerance"),
    ("nav.time_limit_s", "drive.time_limit_s"),
    ("nav.turn_in_place_deg", "drive.turn_in_place_deg"),
    ("planner.pursuit.goal_tolerance", "drive.goal_tolerance"),
    ("planner.pursuit.time_limit_s", "drive.time_limit_s"),
    ("planner.pursuit.turn_in_place_deg", "drive.turn_in_place_deg"),
    ("planner.pursuit.lookahead", "pursuit.lookahead"),
    ("planner.pursuit.speed", "pursuit.speed"),
    ("planner.pursuit.max_angular", "pursuit.max_angular"),
];

/// Tables whose every key moved elsewhere, with where they went.
const MOVED_TABLES: [(&str, &str); 1] = [("planner.pursuit", "[pursuit] (lookahead, speed, max_angular) and [drive]")];

/// Removes the value at a dotted `key` of `table`, if there is one.
fn take(table: &mut toml::Table, key: &str) -> Option<toml::Value> {
    let (parent, leaf) = match key.rsplit_once('.') {
        Some((p, l)) => (Some(p), l),
        None => (None, key),
    };
    let mut t = table;
    if let Some(parent) = parent {
        for part in parent.split('.') {
            t = t.get_mut(part)?.as_table_mut()?;
        }
    }
    t.remove(leaf)
}

/// The value at a dotted `key` of `table`, if there is one.
pub fn get<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut parts = key.split('.').peekable();
    let mut t = table;
    while let Some(part) = parts.next() {
        let v = t.get(part)?;
        if parts.peek().is_none() {
            return Some(v);
        }
        t = v.as_table()?;
    }
    None
}

/// Sets a dotted `key` of `table`, creating the tables on the way; `false` when a key on the
/// way holds something other than a table (the parser then reports it).
fn set(table: &mut toml::Table, key: &str, value: toml::Value) -> bool {
    let mut parts: Vec<&str> = key.split('.').collect();
    let Some(leaf) = parts.pop() else { return false };
    let mut t = table;
    for part in parts {
        let entry = t.entry(part.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let Some(next) = entry.as_table_mut() else { return false };
        t = next;
    }
    t.insert(leaf.to_string(), value);
    true
}

/// Moves every renamed key of `table` to its new name and returns one warning per key moved.
///
/// Fails when a file gives an old key and its new name with different values: which one was
/// meant cannot be known, so the message asks to remove the old one.
pub fn move_renamed(table: &mut toml::Table) -> Result<Vec<String>, FieldError> {
    let mut warnings = Vec::new();
    let mut moved: Vec<(&str, &str)> = Vec::new();
    for (old, new) in RENAMED_KEYS {
        let Some(value) = take(table, old) else { continue };
        match get(table, new) {
            None => {
                if set(table, new, value) {
                    moved.push((new, old));
                }
                warnings.push(format!("`{old}` is now `{new}`: rename it (the old name is still read)"));
            }
            Some(existing) if *existing == value => {
                warnings.push(format!("`{old}` is now `{new}`: rename it (the old name is still read)"));
            }
            Some(existing) => match moved.iter().find(|(n, _)| *n == new) {
                Some((_, first)) => warnings.push(format!(
                    "`{old}` = {value} is ignored: `{first}` = {existing} wins, as it did in `eval`; both are now \
                     `{new}`: keep one"
                )),
                None => {
                    return Err(FieldError::new(
                        old,
                        value,
                        format!("conflicts with {new} = {existing}: remove {old}, the old name of {new}"),
                    ));
                }
            },
        }
    }
    // A table whose keys all moved is gone; one still holding a key is a key no version knew.
    for (old_table, new_home) in MOVED_TABLES {
        match get(table, old_table).and_then(toml::Value::as_table).map(|t| t.keys().next().cloned()) {
            Some(None) => {
                take(table, old_table);
            }
            Some(Some(key)) => {
                return Err(FieldError::new(
                    format!("{old_table}.{key}"),
                    "...",
                    format!("unknown field `{key}`: [{old_table}] is now {new_home}; check the key's spelling"),
                ));
            }
            None => {}
        }
    }
    Ok(warnings)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> toml::Table {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn old_keys_move_and_nav_wins_over_pursuit() {
        let mut t = table(
            "[nav]\ntime_limit_s = 40.0\nswitch_radius = 0.5\n[planner.pursuit]\ntime_limit_s = 60.0\nlookahead = 0.5\n",
        );
        let warnings = move_renamed(&mut t).unwrap();
        assert_eq!(get(&t, "drive.time_limit_s"), Some(&toml::Value::Float(40.0)));
        assert!(get(&t, "nav.time_limit_s").is_none() && get(&t, "planner.pursuit.time_limit_s").is_none());
        assert!(get(&t, "nav.switch_radius").is_some() && get(&t, "pursuit.lookahead").is_some());
        // The emptied [planner.pursuit] is gone, so PlannerConfig sees no unknown key.
        assert!(get(&t, "planner.pursuit").is_none());
        assert_eq!(warnings.len(), 3, "{warnings:?}");
        assert!(warnings[1].contains("`planner.pursuit.time_limit_s` = 60.0 is ignored"), "{warnings:?}");
    }

    #[test]
    fn an_old_key_that_contradicts_its_new_name_is_refused() {
        let mut t = table("[drive]\ngoal_tolerance = 0.3\n[nav]\ngoal_tolerance = 0.2\n");
        let e = move_renamed(&mut t).unwrap_err().to_string();
        assert!(e.contains("nav.goal_tolerance") && e.contains("remove nav.goal_tolerance"), "{e}");
        let mut same = table("[drive]\ngoal_tolerance = 0.2\n[nav]\ngoal_tolerance = 0.2\n");
        assert_eq!(move_renamed(&mut same).unwrap().len(), 1);
        let mut none = table("[drive]\ngoal_tolerance = 0.2\n");
        assert!(move_renamed(&mut none).unwrap().is_empty());
        let mut typo = table("[planner.pursuit]\nlookahed = 1.0\n");
        let e = move_renamed(&mut typo).unwrap_err().to_string();
        assert!(e.contains("planner.pursuit.lookahed") && e.contains("[pursuit]"), "{e}");
    }
}
