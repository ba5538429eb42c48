//! `[map]`: the worlds an experiment trains on and the worlds it picks `best.bin` on.
//!
//! Training worlds come from map files, folders of maps (every `.toml`, `.yaml` and `.world`
//! inside, as `eval --suite` reads them: a BARN folder, a generated suite) and generated-world
//! families (`kind`, a seed range, the generator's parameters), so one run can see hundreds of
//! worlds. Validation worlds are named the same way; when none are named, `best.bin` is picked
//! on the training maps, as before. Validation must be held out: a file named in both lists, or
//! one kind's seed ranges that overlap, is refused.

use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::sim::geometry::Real;
use crate::validate::Validate;
use crate::worldgen::{GenParams, WorldKind};

/// Most worlds one generated family may hold: a run keeps every world in memory.
pub const MAX_GENERATED_WORLDS: u64 = 20_000;

/// `[map]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapSection {
    /// Map files (TOML, ROS YAML, Gazebo `.world`), folders of them, or built-in names (`fe`,
    /// `se`), relative to the config file. Training scenarios are drawn from these maps and the
    /// generated ones (`scenario.map_order` says in which order).
    pub train: Vec<String>,
    /// Generated training worlds, one family a table (see [`GenerateSpec`]).
    pub generate: Vec<GenerateSpec>,
    /// Maps `best.bin` is picked on, named like `train`; empty (with `validation_generate`
    /// empty too): the training maps.
    pub validation: Vec<String>,
    /// Generated validation worlds: seeds apart from every training family of the same kind.
    pub validation_generate: Vec<GenerateSpec>,
    /// Share of training resets that draw among the maps of `train` (files and folders) rather
    /// than the generated families, with `scenario.map_order = "random"`. Unset: every world
    /// alike, so each of two maps beside 800 generated worlds gets one reset in 401; with a
    /// share they get it whatever the number of generated worlds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub files_share: Option<Real>,
}

impl Default for MapSection {
    fn default() -> Self {
        Self {
            train: vec!["fe".to_string()],
            generate: Vec::new(),
            validation: Vec::new(),
            validation_generate: Vec::new(),
            files_share: None,
        }
    }
}

/// One family of generated worlds: `{ kind = "forest", seeds = [0, 200], density = 0.1 }` is
/// the worlds `map generate --kind forest --seed N` writes for N from 0 to 199. Parameters left
/// out take the generator's defaults; the robot radius the path is guaranteed for is
/// `robot.radius`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GenerateSpec {
    /// `forest`, `rooms`, `maze` or `mixed`.
    pub kind: String,
    /// First seed and the seed after the last: `[0, 200]` is 200 worlds.
    pub seeds: [u64; 2],
    /// Map width, metres (generator default 20).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<Real>,
    /// Map height, metres (default 15).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<Real>,
    /// Obstacle cover of the cluttered area (`forest`, `mixed`; default 0.12).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<Real>,
    /// Door width, metres (`rooms`, `mixed`; default 1.0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub door_width: Option<Real>,
    /// Corridor or passage width, metres (default 1.2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub passage: Option<Real>,
    /// Typical room width, metres (`rooms`, `mixed`; default 4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub room: Option<Real>,
}

impl GenerateSpec {
    /// The world kind (validated by [`MapSection::validate`]).
    pub fn world_kind(&self) -> Result<WorldKind, String> {
        self.kind.parse()
    }

    /// The generator's parameters for a robot of `radius`.
    pub fn params(&self, radius: Real) -> GenParams {
        let d = GenParams::default();
        GenParams {
            width: self.width.unwrap_or(d.width),
            height: self.height.unwrap_or(d.height),
            radius,
            density: self.density.unwrap_or(d.density),
            door_width: self.door_width.unwrap_or(d.door_width),
            passage: self.passage.unwrap_or(d.passage),
            room: self.room.unwrap_or(d.room),
        }
    }

    /// The seeds, first to last.
    pub fn seed_range(&self) -> std::ops::Range<u64> {
        self.seeds[0]..self.seeds[1]
    }

    /// The name a generated world carries in messages and tables: `forest-17`, as
    /// `map generate --count` names its file.
    pub fn world_name(&self, seed: u64) -> String {
        match self.world_kind() {
            Ok(kind) => crate::worldgen::family_name(kind, seed),
            Err(_) => format!("{}-{seed}", self.kind),
        }
    }

    fn check(&self, key: &str, radius: Real) -> Result<(), FieldError> {
        let kind = self.world_kind().map_err(|e| FieldError::new(format!("{key}.kind"), &self.kind, e))?;
        let [first, end] = self.seeds;
        if end <= first || end - first > MAX_GENERATED_WORLDS {
            return Err(FieldError::new(
                format!("{key}.seeds"),
                format!("[{first}, {end}]"),
                format!(
                    "must be [first, end] with first < end and at most {MAX_GENERATED_WORLDS} worlds (end is not included)"
                ),
            ));
        }
        self.params(radius).validate(kind).map_err(|e| {
            let field = e.key.trim_start_matches("--").replace('-', "_");
            FieldError::new(format!("{key}.{field}"), e.value, e.problem)
        })
    }
}

impl MapSection {
    /// Checks the lists against each other and the families for a robot of `radius`.
    pub fn validate_for(&self, radius: Real) -> Result<(), FieldError> {
        if self.train.is_empty() && self.generate.is_empty() {
            return Err(FieldError::new(
                "map.train",
                "[]",
                "must name at least one map (for example [\"fe\"]) or map.generate a family of worlds",
            ));
        }
        for (list, specs) in [("map.generate", &self.generate), ("map.validation_generate", &self.validation_generate)]
        {
            for (i, spec) in specs.iter().enumerate() {
                spec.check(&format!("{list}[{i}]"), radius)?;
            }
        }
        for (vi, v) in self.validation_generate.iter().enumerate() {
            let vkind = v.world_kind().ok();
            for t in &self.generate {
                let (a, b) = (t.seed_range(), v.seed_range());
                if t.world_kind().ok() == vkind && a.start < b.end && b.start < a.end {
                    return Err(FieldError::new(
                        format!("map.validation_generate[{vi}].seeds"),
                        format!("[{}, {}]", b.start, b.end),
                        format!(
                            "overlaps the training family {} seeds [{}, {}]: validation worlds must be held out, pick seeds apart",
                            t.kind, a.start, a.end
                        ),
                    ));
                }
            }
        }
        if let Some(share) = self.files_share {
            crate::validate::in_range("map.files_share", share, 0.0, 1.0)?;
            if self.train.is_empty() || self.generate.is_empty() {
                return Err(FieldError::new(
                    "map.files_share",
                    share,
                    "shares the resets between the maps of map.train and the families of map.generate: name both, or leave map.files_share out",
                ));
            }
        }
        if let Some(shared) = self.validation.iter().find(|v| self.train.contains(v)) {
            return Err(FieldError::new(
                "map.validation",
                shared,
                "is also a training map: validation maps must be held out (or leave map.validation empty to pick best.bin on the training maps)",
            ));
        }
        Ok(())
    }

    /// How many worlds the training families generate (they follow the maps of `train`).
    pub fn generated_count(&self) -> usize {
        self.generate.iter().map(|s| s.seed_range().count()).sum()
    }

    /// Whether validation worlds are named (else `best.bin` is picked on the training maps).
    pub fn has_validation(&self) -> bool {
        !self.validation.is_empty() || !self.validation_generate.is_empty()
    }
}

impl Validate for MapSection {
    fn validate(&self) -> Result<(), FieldError> {
        self.validate_for(crate::sim::robot::RobotConfig::default().radius)
    }
}
