//! Reading map and world files from disk, with errors that name the file.

use anyhow::{bail, Context, Result};
use models::grid::KnownMap;
use models::mapfile::{known_map_from_pgm, parse_map_yaml, parse_movingai_map};
use models::plant::world::World;
use models::text::Num;
use std::path::Path;

pub use robot::files::{read_file, read_text, MAX_CONFIG_BYTES, MAX_MAP_BYTES};

/// The cell size of a MovingAI map when `--cell-size` is not given, m.
pub const DEFAULT_CELL_SIZE: f64 = 0.2;

/// The cell size for the map or world `spec` from `--cell-size` (`given`): a positive size,
/// which only a MovingAI `.map` takes (the other maps and worlds carry their own scale, and a
/// size given for them would be ignored), or [`DEFAULT_CELL_SIZE`] when none was given.
pub fn cell_size_for(spec: &str, given: Option<f64>) -> Result<f64> {
    let Some(s) = given else {
        return Ok(DEFAULT_CELL_SIZE);
    };
    if !(s.is_finite() && s > 0.0) {
        bail!("--cell-size must be positive (got {})", Num(s));
    }
    let movingai = Path::new(spec)
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("map"));
    if !movingai {
        bail!(
            "--cell-size applies to MovingAI .map files only: {spec:?} has a cell size of its own"
        );
    }
    Ok(s)
}

/// Loads a MovingAI `.map` (cells of `cell_size` m) or a map_server `.yaml` (with its image).
pub fn load_map(path: &Path, cell_size: f64) -> Result<KnownMap> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "map" => {
            let text = read_text(path, "map file", MAX_MAP_BYTES)?;
            parse_movingai_map(&text, cell_size)
                .with_context(|| format!("in map file {}", path.display()))
        }
        "yaml" | "yml" => {
            let text = read_text(path, "map file", MAX_MAP_BYTES)?;
            let yaml =
                parse_map_yaml(&text).with_context(|| format!("in map file {}", path.display()))?;
            let yaw = yaml.origin[2];
            if yaw != 0.0 {
                // Rotated map images are rare and are placed unrotated by the usual consumers
                // of this format; a start or goal read in a rotated frame would land elsewhere,
                // so say so rather than plan silently on the unrotated map.
                eprintln!(
                    "warning: map file {}: origin yaw {} rad is not applied: the map is placed \
                     unrotated, with its lower-left pixel at ({}, {})",
                    path.display(),
                    Num(yaw),
                    Num(yaml.origin[0]),
                    Num(yaml.origin[1])
                );
            }
            let image = path.parent().unwrap_or(Path::new(".")).join(&yaml.image);
            let bytes = read_file(&image, "map image", MAX_MAP_BYTES)
                .with_context(|| format!("named by {}", path.display()))?;
            known_map_from_pgm(&bytes, &yaml)
                .with_context(|| format!("in map image {}", image.display()))
        }
        _ if !path.exists() => bail!(
            "map {} is neither a built-in world ({}) nor an existing file",
            path.display(),
            models::plant::world::BUILTIN_WORLDS.join(", ")
        ),
        _ => bail!(
            "map file {} has an unknown type: expected a MovingAI .map or a map_server .yaml",
            path.display()
        ),
    }
}

/// A world by built-in name, or from a file: a BARN arena (`*_arena.txt`), a MovingAI `.map` or a
/// map_server `.yaml` (these two need `--start` and `--goal`).
pub fn load_world(spec: &str, seed: u64, cell_size: f64) -> Result<World> {
    if models::plant::world::BUILTIN_WORLDS.contains(&spec) {
        return World::builtin(spec, seed).map_err(anyhow::Error::from);
    }
    let path = Path::new(spec);
    if !path.exists() {
        bail!(
            "world {spec:?} is neither a built-in world ({}) nor an existing file",
            models::plant::world::BUILTIN_WORLDS.join(", ")
        );
    }
    let name = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("world")
        .to_string();
    if spec.ends_with(".txt") {
        let text = read_text(path, "world file", MAX_MAP_BYTES)?;
        let mut world = World::from_barn_arena(&name, &text)
            .with_context(|| format!("in world file {}", path.display()))?;
        let meta = path.with_file_name("arena_meta.json");
        if meta.exists() {
            apply_barn_meta(&mut world, &meta)?;
        }
        return Ok(world);
    }
    let map = load_map(path, cell_size)?;
    // Start and goal come from the command line; until then, the map's centre.
    let (x0, y0, x1, y1) = map.extent();
    let c = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    Ok(World {
        name,
        map,
        start: models::geom::Pose::new(c.0, c.1, 0.0),
        goal: c,
        goal_radius: 0.2,
        time_limit_s: 600.0,
    })
}

/// Takes the start, goal, success radius and time limit of a BARN arena from its
/// `arena_meta.json`.
fn apply_barn_meta(world: &mut World, meta: &Path) -> Result<()> {
    #[derive(serde::Deserialize)]
    struct Meta {
        start_world: [f64; 3],
        goal_world: [f64; 2],
        success_radius_m: f64,
        time_limit_s: f64,
    }
    let text = read_text(meta, "arena metadata", MAX_CONFIG_BYTES)?;
    let m: Meta = serde_json::from_str(&text).with_context(|| format!("in {}", meta.display()))?;
    let finite = m
        .start_world
        .iter()
        .chain(&m.goal_world)
        .all(|v| v.is_finite());
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !finite || !positive(m.success_radius_m) || !positive(m.time_limit_s) {
        bail!(
            "{}: start, goal, success radius and time limit must be finite and positive",
            meta.display()
        );
    }
    let max = crate::sim::MAX_TIME_LIMIT_S;
    if m.time_limit_s > max {
        bail!(
            "{}: time_limit_s must be at most {max} s, as --time-limit (got {})",
            meta.display(),
            Num(m.time_limit_s)
        );
    }
    world.start = models::geom::Pose::new(m.start_world[0], m.start_world[1], m.start_world[2]);
    world.goal = (m.goal_world[0], m.goal_world[1]);
    world.goal_radius = m.success_radius_m;
    world.time_limit_s = m.time_limit_s;
    Ok(())
}

/// Parses "X,Y" or "X,Y,THETA".
pub fn parse_point(s: &str, what: &str) -> Result<Vec<f64>> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let vals: Result<Vec<f64>, _> = parts.iter().map(|p| p.parse::<f64>()).collect();
    match vals {
        Ok(v) if v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => bail!("{what} {s:?} is not a list of numbers like 1.5,2.0"),
    }
}
