//! Scenario and robot files: TOML schema, loading, and validation with errors that name the file,
//! the key, the value and the allowed range. The only I/O of the libraries lives here.

use crate::formats::elevation::{
    ImageScale, MapError, grid_from_rows, parse_ascii_grid, parse_image,
};
use crate::formats::files::{FileKind, InputError, read_input, read_input_text};
use selfplan_island::{GaParams, MigrationPolicy, StopRules, Topology};
use selfplan_proto::{Inventory, Macro, MacroError, ModuleId, TaskKind};
use selfplan_sim::{
    BoxSpec, EnergyModel, FeetGoal, FitnessWeights, GoalDisk, GridSpec, Increments, JointModel,
    RobotModel, SimConfig, SimRecipe, StartPose, StartState, Step, TerrainSpec as SimTerrain,
};
use serde::Deserialize;
use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Why a scenario or robot file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read {path}")]
    Read {
        path: PathBuf,
        source: crate::formats::files::InputError,
    },
    #[error("cannot write {path}")]
    Write {
        path: PathBuf,
        source: crate::formats::files::OutputError,
    },
    #[error("{path}: {message}")]
    Parse {
        path: PathBuf,
        message: String,
        /// The same without a word of the file (its line, column and the kind of error): what
        /// a service says of a file it read for someone else.
        redacted: String,
    },
    #[error("{path}: {key} = {value}: {reason}")]
    Invalid {
        path: PathBuf,
        key: String,
        value: String,
        reason: String,
    },
    /// The elevation map cannot be used.
    #[error(transparent)]
    Map(crate::formats::elevation::MapError),
    /// A scenario given as text names a file outside the directory it may read, or one there
    /// that cannot be read: the same answer, so it tells nothing of files elsewhere.
    #[error("{key} = {value:?}: no readable regular file of that name inside the allowed directory {}", dir.display())]
    Outside {
        key: &'static str,
        value: String,
        dir: PathBuf,
    },
}

/// The `[task]` table.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Reached when the body's centre is at x >= goal_x, standing stably on its legs (metres),
    /// with the feet where `feet_past_x` and `feet_on_top_tread` say. Shorthand for a goal
    /// across the whole plane; one of `goal_x` and `goal` is given.
    #[serde(default)]
    pub goal_x: Option<f64>,
    /// A goal region in the plane: every leg's foot standing inside the disk, the body's centre
    /// over it (`goal = { x = ..., y = ..., radius = ... }`, metres).
    #[serde(default)]
    pub goal: Option<GoalDisk>,
    /// A line every leg's foot must stand past (metres).
    #[serde(default)]
    pub feet_past_x: Option<f64>,
    /// Whether every leg's foot must stand on the top tread (the last step's), at least its
    /// radius from the edges; on a terrain with boxes or a map, at the height of the terrain
    /// under the goal (within 5 mm). Omitted, true toward a goal line when the terrain has
    /// steps, boxes or a map.
    #[serde(default)]
    pub feet_on_top_tread: Option<bool>,
    /// The kinds of task this one needs (task filters keep the modules serving one of them).
    #[serde(default = "default_needs")]
    pub needs: Vec<TaskKind>,
    /// A lateral goal (metres); when absent the task is planar (the terrain is uniform in y) and
    /// the physics filter drops modules that turn or step sideways.
    #[serde(default)]
    pub goal_y: Option<f64>,
    /// Whether the terrain is uniform in y (steps alone): set from `[terrain]` when loaded.
    #[serde(skip, default = "uniform")]
    pub uniform_terrain: bool,
}

fn uniform() -> bool {
    true
}

impl TaskSpec {
    /// Whether the task is planar: no lateral goal, no goal region, a terrain uniform in y (the
    /// physics filter then drops modules that turn or step sideways).
    pub fn is_planar(&self) -> bool {
        self.goal_y.is_none() && self.goal.is_none() && self.uniform_terrain
    }

    /// The x of the goal: the line's, or the region's centre.
    pub fn goal_x(&self) -> f64 {
        self.goal.map_or(self.goal_x.unwrap_or(0.0), |g| g.x)
    }
}

fn default_needs() -> Vec<TaskKind> {
    vec![TaskKind::Locomotion]
}

/// The `[terrain]` table: the union of steps, boxes and an elevation map.
#[derive(Clone, Debug, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainSpec {
    #[serde(default)]
    pub step: Vec<Step>,
    #[serde(default, rename = "box")]
    pub boxes: Vec<BoxSpec>,
    #[serde(default)]
    pub map: Option<MapSpec>,
}

/// The `[terrain.map]` table: an elevation map from a file (an ESRI ASCII grid `.asc`, or a
/// grayscale PNG/PGM with `cell`, `origin`, `z_scale` and `z_offset`) or inline `rows` (north
/// first) with `cell` and `origin`.
#[derive(Clone, Debug, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapSpec {
    /// Relative to the scenario file.
    #[serde(default)]
    pub file: Option<PathBuf>,
    #[serde(default)]
    pub rows: Option<Vec<Vec<f64>>>,
    /// Cell size, metres (images and inline rows).
    #[serde(default)]
    pub cell: Option<f64>,
    /// South-west corner of the south-west cell, metres (images and inline rows).
    #[serde(default)]
    pub origin: Option<[f64; 2]>,
    /// Metres per gray level (images).
    #[serde(default)]
    pub z_scale: Option<f64>,
    /// The height of gray level 0, metres (images).
    #[serde(default)]
    pub z_offset: Option<f64>,
}

/// The `[sim]` table: tolerances and constants.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSpec {
    pub stability_margin: f64,
    pub contact_tolerance: f64,
    pub gravity: f64,
    /// Least distance between the body and the terrain, metres.
    pub body_clearance: f64,
    /// Least distance between a limb's segments (short of its tip's sphere) and the terrain.
    pub limb_clearance: f64,
    /// Coefficient of friction at the feet.
    pub friction: f64,
}

impl Default for SimSpec {
    fn default() -> Self {
        let d = SimConfig::with_goal(0.0);
        SimSpec {
            stability_margin: d.stability_margin,
            contact_tolerance: d.contact_tolerance,
            gravity: d.gravity,
            body_clearance: d.body_clearance,
            limb_clearance: d.limb_clearance,
            friction: d.friction,
        }
    }
}

/// The `[islands]` table: how many populations and how they migrate.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IslandsSpec {
    pub count: u32,
    /// `"ring"`, `"full"`, or `"edges"` with `edges`.
    pub topology: String,
    /// Directed edges `[from, to]` for `topology = "edges"`.
    pub edges: Vec<[u32; 2]>,
    /// Generations between migrations.
    pub interval: u64,
    /// Migrants each island sends each neighbour.
    pub migrants: usize,
    /// Each island's strategy (`"ga"`, `"rmhc"`, `"memetic"`, `"gait"`), cycled over the
    /// islands when shorter; default [`selfplan_island::strategy::DEFAULT_STRATEGIES`].
    pub strategies: Vec<selfplan_island::Strategy>,
}

impl Default for IslandsSpec {
    fn default() -> Self {
        let m = MigrationPolicy::default();
        IslandsSpec {
            count: 4,
            topology: "ring".into(),
            edges: Vec::new(),
            interval: m.interval,
            migrants: m.count,
            strategies: selfplan_island::strategy::DEFAULT_STRATEGIES.to_vec(),
        }
    }
}

impl IslandsSpec {
    /// The migration policy for `islands` islands, or (key, value, reason) of what is wrong.
    pub fn policy(&self, islands: u32) -> Result<MigrationPolicy, (&'static str, String, String)> {
        let topology = match self.topology.as_str() {
            "ring" => Topology::Ring,
            "full" => Topology::Full,
            "edges" => Topology::Edges(self.edges.iter().map(|e| (e[0], e[1])).collect()),
            other => {
                return Err((
                    "islands.topology",
                    format!("{other:?}"),
                    "must be \"ring\", \"full\" or \"edges\"".into(),
                ));
            }
        };
        topology
            .validate(islands)
            .map_err(|e| ("islands.edges", format!("{:?}", self.edges), e.to_string()))?;
        if self.interval == 0 {
            return Err(("islands.interval", "0".into(), "must be at least 1".into()));
        }
        Ok(MigrationPolicy {
            topology,
            interval: self.interval,
            count: self.migrants,
        })
    }
}

/// A scenario file as written.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    /// Robot file, relative to the scenario file; omitted, the paper's robot.
    #[serde(default)]
    robot: Option<PathBuf>,
    /// Augmented inventory (macro modules), relative to the scenario file.
    #[serde(default)]
    inventory: Option<PathBuf>,
    task: TaskSpec,
    #[serde(default)]
    start: StartPose,
    #[serde(default)]
    terrain: TerrainSpec,
    #[serde(default)]
    increments: Increments,
    #[serde(default)]
    energy: EnergyModel,
    #[serde(default)]
    fitness: FitnessWeights,
    #[serde(default)]
    sim: SimSpec,
    #[serde(default)]
    ga: GaParams,
    #[serde(default)]
    stop: StopRules,
    #[serde(default)]
    islands: IslandsSpec,
}

/// Loads the robot file a scenario names (relative path as written), returning the robot and
/// where it came from.
pub type RobotLoader<'a> =
    dyn Fn(&Path) -> Result<(RobotModel, Option<PathBuf>), ScenarioError> + 'a;

/// A loaded, validated scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub name: String,
    pub path: PathBuf,
    /// SHA-256 of the scenario file's bytes, hex.
    pub sha256: String,
    pub robot: RobotModel,
    pub robot_path: Option<PathBuf>,
    pub task: TaskSpec,
    pub steps: Vec<Step>,
    /// Boxes of the terrain (`[[terrain.box]]`).
    pub boxes: Vec<BoxSpec>,
    /// The elevation map (`[terrain.map]`), read.
    pub map: Option<GridSpec>,
    /// Where the map was read from, when from a file.
    pub map_path: Option<PathBuf>,
    pub sim: SimConfig,
    pub ga: GaParams,
    pub stop: StopRules,
    pub islands: IslandsSpec,
    /// Macro modules of the augmented inventory the scenario names (`inventory = "FILE"`).
    macros: Vec<Macro>,
    /// The paper's inventory with those macros, built when they were checked.
    inventory: Inventory,
    pub inventory_path: Option<PathBuf>,
    /// Where the robot stands in place of `[start]`, as measured (`plan --start-state FILE`):
    /// never in a scenario file.
    pub start_state: Option<StartState>,
}

impl Scenario {
    /// The paper's inventory with the scenario's macro modules, built when they were checked.
    pub fn inventory(&self) -> &Inventory {
        &self.inventory
    }

    /// What this scenario's simulator is built from, with the robot where `prefix` (modules it
    /// has executed) leaves it.
    pub fn recipe(&self, prefix: Vec<ModuleId>) -> SimRecipe {
        SimRecipe {
            robot: self.robot.clone(),
            sim: self.sim,
            terrain: self.terrain(),
            macros: self.macros.clone(),
            prefix,
            start: self.start_state.clone(),
        }
    }

    /// The terrain the simulator is built from.
    pub fn terrain(&self) -> SimTerrain {
        SimTerrain {
            steps: self.steps.clone(),
            boxes: self.boxes.clone(),
            map: self.map.clone(),
        }
    }

    /// The scenario's macro modules.
    pub fn macros(&self) -> &[Macro] {
        &self.macros
    }

    /// The scenario with these macro modules in place of its own (learned macros tried on
    /// it), refused as a whole when one does not fit the paper's inventory.
    pub fn set_macros(&mut self, macros: Vec<Macro>) -> Result<(), MacroError> {
        self.inventory = Inventory::with_macros(&macros)?;
        self.macros = macros;
        Ok(())
    }

    /// Reads and validates a scenario file and the robot file it names.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let bytes = read_input(path, FileKind::Scenario).map_err(|source| ScenarioError::Read {
            path: path.into(),
            source,
        })?;
        Scenario::from_bytes(&bytes, path, &|rel| {
            let rp = path.parent().unwrap_or(Path::new(".")).join(rel);
            load_robot(&rp).map(|r| (r, Some(rp)))
        })
    }

    /// A scenario given as text (a planning service's request), read as if it were the file
    /// `dir/name` (`name` relative, within `dir`): the robot and inventory files it names must
    /// resolve inside `dir` (after following `..` and symbolic links); any other is refused
    /// naming the key.
    pub fn from_text_within(text: &str, dir: &Path, name: &str) -> Result<Scenario, ScenarioError> {
        let root = std::fs::canonicalize(dir).map_err(|source| ScenarioError::Read {
            path: dir.into(),
            source: InputError::Open { source },
        })?;
        let plain = |rel: &str| {
            !rel.is_empty()
                && Path::new(rel).components().all(|c| {
                    matches!(
                        c,
                        std::path::Component::Normal(_) | std::path::Component::CurDir
                    )
                })
        };
        if !plain(name) {
            return Err(ScenarioError::Outside {
                key: "path",
                value: name.to_string(),
                dir: root,
            });
        }
        let path = root.join(name);
        let base = path.parent().unwrap_or(&root).to_path_buf();
        let parsed: toml::Table = toml::from_str(text).map_err(|e| toml_error(&path, text, &e))?;
        let mut read = Vec::new();
        let map_file = parsed
            .get("terrain")
            .and_then(|t| t.get("map"))
            .and_then(|m| m.get("file"));
        let named = ["robot", "inventory"]
            .into_iter()
            .filter_map(|k| parsed.get(k).map(|v| (k, v)))
            .chain(map_file.map(|v| ("terrain.map.file", v)));
        for (key, v) in named {
            let value = v.as_str().map_or_else(|| v.to_string(), str::to_string);
            read.push((key, value.clone(), base.join(&value)));
            // A file that does not exist is read (and not found) only if its name stays
            // inside lexically: nothing is said about files elsewhere.
            let inside =
                v.as_str()
                    .is_some_and(|rel| match std::fs::canonicalize(base.join(rel)) {
                        Ok(p) => p.starts_with(&root),
                        Err(_) => plain(rel),
                    });
            if !inside {
                return Err(ScenarioError::Outside {
                    key,
                    value,
                    dir: root.clone(),
                });
            }
        }
        Scenario::from_bytes(text.as_bytes(), &path, &|rel| {
            let rp = base.join(rel);
            load_robot(&rp).map(|r| (r, Some(rp)))
        })
        .map_err(|e| e.for_others(&path, &root, &read))
    }

    /// The built-in default: the paper's 5 in step (`scenarios/step-5in.toml`) with the paper's
    /// robot, compiled into the binary.
    pub fn builtin() -> Result<Scenario, ScenarioError> {
        const SCENARIO: &str = include_str!("../../../scenarios/step-5in.toml");
        const ROBOT: &str = include_str!("../../../robots/paper-robot.toml");
        let label = Path::new("<built-in>/scenarios/step-5in.toml");
        Scenario::from_bytes(SCENARIO.as_bytes(), label, &|_| {
            let rp = Path::new("<built-in>/robots/paper-robot.toml");
            parse_robot(ROBOT, rp).map(|r| (r, Some(rp.to_path_buf())))
        })
    }

    /// Parses and validates scenario text; `robot` loads the robot file the scenario names.
    pub fn from_bytes(
        bytes: &[u8],
        path: &Path,
        robot: &RobotLoader<'_>,
    ) -> Result<Scenario, ScenarioError> {
        let text = std::str::from_utf8(bytes).map_err(|e| ScenarioError::Parse {
            path: path.into(),
            message: format!("not UTF-8: {e}"),
            redacted: "not UTF-8".into(),
        })?;
        let file: ScenarioFile = toml::from_str(text).map_err(|e| toml_error(path, text, &e))?;
        let sha256 = sha256_hex(bytes);
        // The scenario's own keys first, then the robot file it names.
        let mut steps = file.terrain.step.clone();
        let v = Validator { path };
        validate_scenario(&v, &file, &mut steps)?;
        let (macros, inventory_path) = match &file.inventory {
            Some(rel) => {
                let p = path.parent().unwrap_or(Path::new(".")).join(rel);
                (load_macros(&p)?, Some(p))
            }
            None => (Vec::new(), None),
        };
        // load_macros checked each macro against the same inventory.
        let inventory = Inventory::with_macros(&macros).map_err(|e| {
            v.err(
                "inventory",
                file.inventory
                    .as_deref()
                    .map(Path::display)
                    .map(|d| d.to_string())
                    .unwrap_or_default(),
                e.to_string(),
            )
        })?;
        let (robot, robot_path) = match &file.robot {
            Some(rel) => robot(rel)?,
            None => (RobotModel::paper(), None),
        };
        let (map, map_path) = match &file.terrain.map {
            Some(m) => {
                let (g, p) = load_map(&v, m, path.parent().unwrap_or(Path::new(".")))?;
                (Some(g), p)
            }
            None => (None, None),
        };
        let mut task = file.task.clone();
        task.uniform_terrain = file.terrain.boxes.is_empty() && map.is_none();
        let sim = SimConfig {
            increments: file.increments,
            energy: file.energy,
            fitness: file.fitness,
            start: file.start,
            goal_x: task.goal_x(),
            goal_disk: task.goal,
            feet_goal: FeetGoal {
                past_x: file.task.feet_past_x,
                on_top_tread: file
                    .task
                    .feet_on_top_tread
                    .unwrap_or(if task.uniform_terrain {
                        !steps.is_empty() && task.goal.is_none()
                    } else {
                        task.goal.is_none()
                    }),
            },
            body_clearance: file.sim.body_clearance,
            limb_clearance: file.sim.limb_clearance,
            friction: file.sim.friction,
            stability_margin: file.sim.stability_margin,
            contact_tolerance: file.sim.contact_tolerance,
            gravity: file.sim.gravity,
        };
        Ok(Scenario {
            name: file.name,
            path: path.into(),
            sha256,
            robot,
            robot_path,
            task,
            steps,
            boxes: file.terrain.boxes.clone(),
            map,
            map_path,
            sim,
            ga: file.ga,
            stop: file.stop,
            islands: file.islands,
            macros,
            inventory,
            inventory_path,
            start_state: None,
        })
    }
}

/// An augmented inventory file: macro modules over the paper's inventory.
#[derive(Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
struct AugmentedFile {
    #[serde(rename = "macro", default)]
    macros: Vec<MacroEntry>,
}

#[derive(Debug, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
struct MacroEntry {
    id: u16,
    name: String,
    modules: Vec<u16>,
}

/// Reads an augmented inventory file (`[[macro]]` entries: `id`, `name`, `modules`), checking
/// each macro against the paper's inventory.
pub fn load_macros(path: &Path) -> Result<Vec<Macro>, ScenarioError> {
    let text =
        read_input_text(path, FileKind::Inventory).map_err(|source| ScenarioError::Read {
            path: path.into(),
            source,
        })?;
    let file: AugmentedFile = toml::from_str(&text).map_err(|e| toml_error(path, &text, &e))?;
    let v = Validator { path };
    let mut inv = Inventory::paper();
    let mut out = Vec::new();
    for (i, e) in file.macros.into_iter().enumerate() {
        let m = Macro {
            id: ModuleId(e.id),
            name: e.name,
            modules: e.modules.into_iter().map(ModuleId).collect(),
        };
        inv.add_macro(m.clone())
            .map_err(|err| v.err(format!("macro[{i}]"), m.id, err.to_string()))?;
        out.push(m);
    }
    Ok(out)
}

/// Writes macros as an augmented inventory file that [`load_macros`] reads.
pub fn write_macros(path: &Path, macros: &[Macro]) -> Result<(), ScenarioError> {
    let file = AugmentedFile {
        macros: macros
            .iter()
            .map(|m| MacroEntry {
                id: m.id.get(),
                name: m.name.clone(),
                modules: m.modules.iter().map(|x| x.get()).collect(),
            })
            .collect(),
    };
    let text = toml::to_string(&file).map_err(|e| ScenarioError::Parse {
        path: path.into(),
        message: e.to_string(),
        redacted: "cannot encode the macros".into(),
    })?;
    let header = "# selfplan augmented inventory: macro modules over the paper's Table 1.\n";
    crate::formats::files::write_file(path, format!("{header}{text}").as_bytes()).map_err(
        |source| ScenarioError::Write {
            path: path.into(),
            source,
        },
    )
}

/// Reads and validates a robot file.
pub fn load_robot(path: &Path) -> Result<RobotModel, ScenarioError> {
    let text = read_input_text(path, FileKind::Robot).map_err(|source| ScenarioError::Read {
        path: path.into(),
        source,
    })?;
    parse_robot(&text, path)
}

/// Parses and validates robot text (`path` names it in errors).
pub fn parse_robot(text: &str, path: &Path) -> Result<RobotModel, ScenarioError> {
    let robot: RobotModel = toml::from_str(text).map_err(|e| toml_error(path, text, &e))?;
    validate_robot(&Validator { path }, &robot)?;
    Ok(robot)
}

/// A TOML file's error, whole and redacted (its line and column, and the kind of error up to
/// the first quoted word: `invalid type`, `unknown field`, `expected`).
fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> ScenarioError {
    let at = e
        .span()
        .and_then(|s| text.get(..s.start))
        .map(|before| {
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!("line {line}, column {column}: ")
        })
        .unwrap_or_default();
    let kind = e
        .message()
        .split(['`', '"', '\''])
        .next()
        .unwrap_or_default()
        .trim()
        .trim_end_matches([':', ','])
        .trim();
    let kind = if kind.is_empty() {
        "not valid here"
    } else {
        kind
    };
    ScenarioError::Parse {
        path: path.into(),
        message: e.to_string(),
        redacted: format!("{at}{kind} (the file is not quoted)"),
    }
}

impl ScenarioError {
    /// This error as a service may give it to whoever sent the scenario `own`: of any other
    /// file it read (robot, inventory) nothing is quoted (a parse error gives its line and kind,
    /// an invalid value its key), and a file that cannot be read gets the answer a file outside
    /// the allowed directory gets (`read` tells which key named which path).
    fn for_others(self, own: &Path, dir: &Path, read: &[(&'static str, String, PathBuf)]) -> Self {
        match self {
            ScenarioError::Parse { path, redacted, .. } if path != own => ScenarioError::Parse {
                path,
                message: redacted.clone(),
                redacted,
            },
            ScenarioError::Invalid {
                path, key, reason, ..
            } if path != own => ScenarioError::Invalid {
                path,
                key,
                value: "(not quoted)".into(),
                reason,
            },
            ScenarioError::Read { path, source } if path != own => {
                match read.iter().find(|(_, _, p)| *p == path) {
                    Some((key, value, _)) => ScenarioError::Outside {
                        key,
                        value: value.clone(),
                        dir: dir.to_path_buf(),
                    },
                    None => ScenarioError::Read { path, source },
                }
            }
            ScenarioError::Map(e) => {
                let path = match &e {
                    MapError::Line { path, .. }
                    | MapError::File { path, .. }
                    | MapError::Pixel { path, .. } => path.clone(),
                };
                ScenarioError::Parse {
                    path,
                    message: "not a usable elevation map (its words not quoted)".into(),
                    redacted: "not a usable elevation map".into(),
                }
            }
            other => other,
        }
    }
}

/// Reads the `[terrain.map]` a scenario in `base` gives: its grid and the file it came from.
fn load_map(
    v: &Validator,
    m: &MapSpec,
    base: &Path,
) -> Result<(GridSpec, Option<PathBuf>), ScenarioError> {
    let need = |key: &str, value: Option<f64>, what: &str| {
        value.ok_or_else(|| {
            v.err(
                format!("terrain.map.{key}"),
                "(none)",
                format!("needed {what}"),
            )
        })
    };
    let origin = |what: &str| {
        m.origin
            .ok_or_else(|| v.err("terrain.map.origin", "(none)", format!("needed {what}")))
    };
    match (&m.file, &m.rows) {
        (Some(rel), None) => {
            let p = base.join(rel);
            let bytes =
                read_input(&p, FileKind::ElevationMap).map_err(|source| ScenarioError::Read {
                    path: p.clone(),
                    source,
                })?;
            let ascii = p.extension().is_some_and(|e| e.eq_ignore_ascii_case("asc"));
            let grid = if ascii {
                for (key, given) in [
                    ("cell", m.cell.is_some()),
                    ("origin", m.origin.is_some()),
                    ("z_scale", m.z_scale.is_some()),
                    ("z_offset", m.z_offset.is_some()),
                ] {
                    if given {
                        return Err(v.err(
                            format!("terrain.map.{key}"),
                            "(given)",
                            "an ESRI ASCII grid's header gives its origin and cell size",
                        ));
                    }
                }
                let text = std::str::from_utf8(&bytes).map_err(|_| {
                    ScenarioError::Map(MapError::File {
                        path: p.clone(),
                        message: "an ESRI ASCII grid is text (not UTF-8)".into(),
                    })
                })?;
                parse_ascii_grid(text, &p)
            } else {
                let what = "for an image map";
                let scale = ImageScale {
                    cell: need("cell", m.cell, what)?,
                    origin: origin(what)?,
                    z_scale: need("z_scale", m.z_scale, what)?,
                    z_offset: m.z_offset.unwrap_or(0.0),
                };
                parse_image(&bytes, &p, scale)
            };
            Ok((grid.map_err(ScenarioError::Map)?, Some(p)))
        }
        (None, Some(rows)) => {
            let what = "with inline rows";
            let grid = grid_from_rows(
                rows.clone(),
                need("cell", m.cell, what)?,
                origin(what)?,
                v.path,
            )
            .map_err(ScenarioError::Map)?;
            Ok((grid, None))
        }
        _ => Err(v.err(
            "terrain.map",
            "{}",
            "give one of file = \"maps/NAME.asc\" (or a PNG/PGM) and rows = [[...], ...]",
        )),
    }
}

/// The SHA-256 of `bytes`, in hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .fold(String::with_capacity(bytes.len() * 2), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

struct Validator<'a> {
    path: &'a Path,
}

impl Validator<'_> {
    fn err(
        &self,
        key: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.path.into(),
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// `value` finite and within `[lo, hi]`.
    fn range(
        &self,
        key: &str,
        value: f64,
        lo: f64,
        hi: f64,
        unit: &str,
    ) -> Result<(), ScenarioError> {
        if value.is_finite() && value >= lo && value <= hi {
            Ok(())
        } else {
            Err(self.err(
                key,
                value,
                format!("must be a finite number within [{lo}, {hi}] {unit}"),
            ))
        }
    }

    /// `value` finite and within `(0, hi]`.
    fn positive(&self, key: &str, value: f64, hi: f64, unit: &str) -> Result<(), ScenarioError> {
        if value.is_finite() && value > 0.0 && value <= hi {
            Ok(())
        } else {
            Err(self.err(
                key,
                value,
                format!("must be a finite number within (0, {hi}] {unit}"),
            ))
        }
    }
}

fn validate_scenario(
    v: &Validator,
    f: &ScenarioFile,
    steps: &mut [Step],
) -> Result<(), ScenarioError> {
    if f.name.trim().is_empty() {
        return Err(v.err("name", "\"\"", "must not be empty"));
    }
    match (f.task.goal_x, f.task.goal) {
        (Some(x), None) => v.range("task.goal_x", x, -100.0, 100.0, "m")?,
        (None, Some(g)) => {
            v.range("task.goal.x", g.x, -100.0, 100.0, "m")?;
            v.range("task.goal.y", g.y, -100.0, 100.0, "m")?;
            v.positive("task.goal.radius", g.radius, 10.0, "m")?;
        }
        (Some(x), Some(_)) => {
            return Err(v.err("task.goal_x", x, "give one of task.goal_x and task.goal"));
        }
        (None, None) => {
            return Err(v.err(
                "task",
                "{}",
                "needs a goal: goal_x = X or goal = { x = X, y = Y, radius = R }",
            ));
        }
    }
    if let Some(x) = f.task.feet_past_x {
        v.range("task.feet_past_x", x, -100.0, 100.0, "m")?;
    }
    let solids = !f.terrain.boxes.is_empty() || f.terrain.map.is_some();
    if f.task.feet_on_top_tread == Some(true) && steps.is_empty() && !solids {
        return Err(v.err(
            "task.feet_on_top_tread",
            true,
            "needs a terrain with steps, boxes or a map",
        ));
    }
    if let Some(y) = f.task.goal_y {
        v.range("task.goal_y", y, -100.0, 100.0, "m")?;
    }
    if f.task.needs.is_empty() {
        return Err(v.err("task.needs", "[]", "must name at least one kind of task"));
    }
    v.range("start.x", f.start.x, -100.0, 100.0, "m")?;
    v.positive("start.height", f.start.height, 2.0, "m")?;
    v.range("start.pitch", f.start.pitch, -1.5, 1.5, "rad")?;
    v.range("start.y", f.start.y, -100.0, 100.0, "m")?;
    v.range(
        "start.yaw",
        f.start.yaw,
        -std::f64::consts::PI,
        std::f64::consts::PI,
        "rad",
    )?;
    for (i, b) in f.terrain.boxes.iter().enumerate() {
        let key = |k: &str| format!("terrain.box[{i}].{k}");
        for (k, c) in b.center.iter().enumerate() {
            v.range(&format!("{}[{k}]", key("center")), *c, -100.0, 100.0, "m")?;
        }
        for (k, c) in b.size.iter().enumerate() {
            v.positive(&format!("{}[{k}]", key("size")), *c, 100.0, "m")?;
        }
        let pi = std::f64::consts::PI;
        v.range(&key("yaw"), b.yaw, -pi, pi, "rad")?;
        v.range(&key("pitch"), b.pitch, -1.5, 1.5, "rad")?;
    }
    for (i, s) in steps.iter().enumerate() {
        let key = |k: &str| format!("terrain.step[{i}].{k}");
        v.range(&key("at"), s.at, -100.0, 100.0, "m")?;
        if !s.rise.is_finite() || s.rise == 0.0 || s.rise.abs() > 1.0 {
            return Err(v.err(
                key("rise"),
                s.rise,
                "must be a finite, non-zero number within [-1, 1] m",
            ));
        }
        if let Some(run) = s.run {
            v.positive(&key("run"), run, 100.0, "m")?;
        }
        if i > 0 {
            let prev = steps[i - 1];
            if s.at <= prev.at {
                return Err(v.err(
                    key("at"),
                    s.at,
                    format!(
                        "must be greater than terrain.step[{}].at = {}",
                        i - 1,
                        prev.at
                    ),
                ));
            }
            if let Some(run) = prev.run
                && s.at < prev.at + run - 1e-9
            {
                return Err(v.err(
                    key("at"),
                    s.at,
                    format!(
                        "lies on the tread of terrain.step[{}] (at {} + run {})",
                        i - 1,
                        prev.at,
                        run
                    ),
                ));
            }
        }
    }
    let inc = &f.increments;
    v.positive(
        "increments.body_translation",
        inc.body_translation,
        0.5,
        "m",
    )?;
    v.positive("increments.body_rotation", inc.body_rotation, 1.5, "rad")?;
    v.positive(
        "increments.limb_translation",
        inc.limb_translation,
        0.5,
        "m",
    )?;
    v.range(
        "increments.swing_clearance",
        inc.swing_clearance,
        0.0,
        0.5,
        "m",
    )?;
    v.positive("increments.drive", inc.drive, 1.0, "m")?;
    v.positive("increments.turn", inc.turn, 3.2, "rad")?;
    let e = &f.energy;
    v.positive("energy.budget", e.budget, 1.0e9, "J")?;
    for (k, x) in [
        ("energy.per_module", e.per_module),
        ("energy.laser_scan", e.laser_scan),
        ("energy.video", e.video),
        ("energy.communicate", e.communicate),
        ("energy.sleep", e.sleep),
        ("energy.recharge", e.recharge),
    ] {
        v.range(k, x, 0.0, 1.0e6, "J")?;
    }
    let w = &f.fitness;
    v.range("fitness.distance", w.distance, 0.0, 1.0e6, "per m")?;
    v.range("fitness.power", w.power, 0.0, 1.0e6, "per J")?;
    v.range("fitness.goal", w.goal, 0.0, 1.0e6, "")?;
    v.range("fitness.feet_share", w.feet_share, 0.0, 1.0, "")?;
    v.range("fitness.laggard_share", w.laggard_share, 0.0, 1.0, "")?;
    v.range(
        "sim.stability_margin",
        f.sim.stability_margin,
        0.0,
        0.5,
        "m",
    )?;
    v.range(
        "sim.contact_tolerance",
        f.sim.contact_tolerance,
        0.0,
        0.01,
        "m",
    )?;
    v.positive("sim.gravity", f.sim.gravity, 100.0, "m/s^2")?;
    v.range("sim.body_clearance", f.sim.body_clearance, 0.0, 0.5, "m")?;
    v.range("sim.limb_clearance", f.sim.limb_clearance, 0.0, 0.05, "m")?;
    v.range("sim.friction", f.sim.friction, 0.0, 5.0, "")?;
    v.range("ga.tail_mean", f.ga.tail_mean, 0.0, 1.0e4, "modules")?;
    f.ga.validate().map_err(|e| match e {
        selfplan_island::GaError::Param { key, value, reason } => {
            v.err(format!("ga.{key}"), value, reason)
        }
        other => v.err("ga", "?", other.to_string()),
    })?;
    if !(1..=crate::limits::MAX_ISLANDS).contains(&f.islands.count) {
        return Err(v.err(
            "islands.count",
            f.islands.count,
            format!("must be within [1, {}]", crate::limits::MAX_ISLANDS),
        ));
    }
    f.islands
        .policy(f.islands.count)
        .map_err(|(k, val, why)| v.err(k, val, why))?;
    if f.islands.strategies.is_empty() {
        return Err(v.err(
            "islands.strategies",
            "[]",
            "must name at least one strategy of \"ga\", \"rmhc\", \"memetic\", \"gait\" (omit it for the default)",
        ));
    }
    if f.islands.strategies.len() > crate::limits::MAX_ISLANDS as usize {
        return Err(v.err(
            "islands.strategies",
            f.islands.strategies.len(),
            format!("at most {} names", crate::limits::MAX_ISLANDS),
        ));
    }
    if let Some(s) = f.stop.max_wall_seconds {
        v.positive("stop.max_wall_seconds", s, 1.0e7, "s")?;
    }
    for (k, x) in [
        ("stop.max_generations", f.stop.max_generations),
        ("stop.max_evaluations", f.stop.max_evaluations),
        ("stop.stall_generations", f.stop.stall_generations),
    ] {
        if x == Some(0) {
            return Err(v.err(k, 0, "must be at least 1 (omit it for no limit)"));
        }
    }
    Ok(())
}

fn validate_robot(v: &Validator, r: &RobotModel) -> Result<(), ScenarioError> {
    let b = &r.body;
    v.positive("body.length", b.length, 10.0, "m")?;
    v.positive("body.width", b.width, 10.0, "m")?;
    v.positive("body.height", b.height, 10.0, "m")?;
    v.positive("body.mass", b.mass, 1.0e4, "kg")?;
    let l = &r.limb_model;
    v.positive("limb_model.thigh", l.thigh, 10.0, "m")?;
    v.positive("limb_model.shank", l.shank, 10.0, "m")?;
    v.range("limb_model.thigh_mass", l.thigh_mass, 0.0, 1.0e4, "kg")?;
    v.range("limb_model.shank_mass", l.shank_mass, 0.0, 1.0e4, "kg")?;
    v.positive("limb_model.radius", l.radius, 1.0, "m")?;
    let joint = |name: &str, j: &JointModel| -> Result<(), ScenarioError> {
        let key = format!("limb_model.{name}");
        v.range(
            &format!("{key}.min"),
            j.min,
            -std::f64::consts::PI,
            std::f64::consts::PI,
            "rad",
        )?;
        v.range(
            &format!("{key}.max"),
            j.max,
            -std::f64::consts::PI,
            std::f64::consts::PI,
            "rad",
        )?;
        if j.min > j.max {
            return Err(v.err(
                format!("{key}.min"),
                j.min,
                format!("must not exceed {key}.max = {}", j.max),
            ));
        }
        v.positive(&format!("{key}.torque"), j.torque, 1.0e6, "N m")
    };
    joint("hip_yaw", &l.hip_yaw)?;
    joint("hip_pitch", &l.hip_pitch)?;
    joint("knee", &l.knee)?;
    if r.limbs.is_empty() {
        return Err(v.err("limb", "[]", "the robot needs at least one limb"));
    }
    for (i, m) in r.limbs.iter().enumerate() {
        if !(1..=6).contains(&m.id) {
            return Err(v.err(
                format!("limb[{i}].id"),
                m.id,
                "must be within [1, 6] (the inventory's limbs)",
            ));
        }
        if r.limbs[..i].iter().any(|o| o.id == m.id) {
            return Err(v.err(format!("limb[{i}].id"), m.id, "appears twice"));
        }
        for (k, arr) in [("mount", &m.mount), ("home", &m.home)] {
            for (c, x) in arr.iter().enumerate() {
                v.range(&format!("limb[{i}].{k}[{c}]"), *x, -10.0, 10.0, "m")?;
            }
        }
        if let Some(o) = m.outward {
            for (c, x) in o.iter().enumerate() {
                v.range(&format!("limb[{i}].outward[{c}]"), *x, -1.0, 1.0, "")?;
            }
            if o[0] == 0.0 && o[1] == 0.0 {
                return Err(v.err(
                    format!("limb[{i}].outward"),
                    "[0, 0]",
                    "must be a non-zero direction",
                ));
            }
        }
    }
    Ok(())
}
