//! World and map files by their names, the one dispatch that `robot` and the plant FMU share: a
//! MovingAI `.map`, a map_server `.yaml` with its PGM or PNG image beside it, or a BARN arena
//! `.txt` with the `arena_meta.json` of its folder.
//!
//! The caller reads the files, through [`Files`], so this module does no I/O of its own; errors
//! are text that names the file, and what a user should know but is no error (a map's yaw that
//! is not applied) comes back as warnings for the caller to print or log.

use std::path::Path;

use serde::Deserialize;

use crate::geom::Pose;
use crate::grid::KnownMap;
use crate::mapfile::{known_map_from_image, parse_map_yaml, parse_movingai_map};
use crate::plant::world::World;
use crate::text::Num;

/// How the files a world names are read: the caller's I/O.
pub trait Files {
    /// The text of the file at `path`; `what` names the file in the error ("map file").
    fn text(&mut self, path: &Path, what: &str) -> Result<String, String>;
    /// The bytes of the file at `path`, as [`Files::text`].
    fn bytes(&mut self, path: &Path, what: &str) -> Result<Vec<u8>, String>;
    /// Whether a file is at `path`.
    fn exists(&mut self, path: &Path) -> bool;
}

/// What a world or map file holds, told by its extension (of any case).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A MovingAI `.map`: cells of a size the caller gives.
    MovingAi,
    /// A map_server `.yaml` (or `.yml`) naming its image.
    MapServer,
    /// A BARN arena `.txt`, with its start and goal.
    BarnArena,
}

impl Kind {
    /// The kind of the file at `path`, or `None` for an extension of none of them.
    pub fn of(path: &Path) -> Option<Kind> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "map" => Some(Kind::MovingAi),
            "yaml" | "yml" => Some(Kind::MapServer),
            "txt" => Some(Kind::BarnArena),
            _ => None,
        }
    }
}

/// The name of a BARN folder's metadata file, beside its arenas.
pub const BARN_META: &str = "arena_meta.json";

/// What [`Files::text`] is told it reads for a BARN arena's metadata (a small file, which a
/// reader may hold to a smaller size limit than maps).
pub const BARN_META_WHAT: &str = "arena metadata";

/// The longest time limit an arena's metadata may set, s (a day).
pub const MAX_TIME_LIMIT_S: f64 = 86_400.0;

/// A world read from a file.
#[derive(Debug, Clone)]
pub struct LoadedWorld {
    /// The world.
    pub world: World,
    /// Whether the file gave a start and a goal (a BARN arena does; a map has neither, and its
    /// world's start and goal are placeholders the caller replaces).
    pub own_poses: bool,
    /// What the reader should be told (a map's yaw that is not applied).
    pub warnings: Vec<String>,
}

/// The map of a MovingAI `.map` (cells of `cell_size` m) or of a map_server `.yaml` and its
/// image, and the warnings about it.
pub fn load_map(
    path: &Path,
    cell_size: f64,
    files: &mut impl Files,
) -> Result<(KnownMap, Vec<String>), String> {
    let shown = path.display();
    match Kind::of(path) {
        Some(Kind::MovingAi) => {
            let text = files.text(path, "map file")?;
            let map = parse_movingai_map(&text, cell_size)
                .map_err(|e| format!("in map file {shown}: {e}"))?;
            Ok((map, Vec::new()))
        }
        Some(Kind::MapServer) => {
            let text = files.text(path, "map file")?;
            let yaml = parse_map_yaml(&text).map_err(|e| format!("in map file {shown}: {e}"))?;
            let mut warnings = Vec::new();
            let yaw = yaml.origin[2];
            if yaw != 0.0 {
                // Rotated map images are rare and are placed unrotated by the usual consumers
                // of this format; a start or goal read in a rotated frame would land elsewhere,
                // so say so rather than plan silently on the unrotated map.
                warnings.push(format!(
                    "map file {shown}: origin yaw {} rad is not applied: the map is placed \
                     unrotated, with its lower-left pixel at ({}, {})",
                    Num(yaw),
                    Num(yaml.origin[0]),
                    Num(yaml.origin[1])
                ));
            }
            let image = path.parent().unwrap_or(Path::new(".")).join(&yaml.image);
            let bytes = files
                .bytes(&image, "map image")
                .map_err(|e| format!("{e} (named by {shown})"))?;
            let map = known_map_from_image(&bytes, &yaml)
                .map_err(|e| format!("in map image {}: {e}", image.display()))?;
            Ok((map, warnings))
        }
        Some(Kind::BarnArena) | None => Err(format!(
            "map file {shown} has an unknown type: expected a MovingAI .map or a map_server .yaml"
        )),
    }
}

/// The world of a file: a BARN arena, whose start, goal, success radius and time limit come
/// from the `arena_meta.json` beside it when there is one (BARN's own values otherwise), or a
/// map (see [`load_map`]) with no start or goal of its own. The world is named after the file.
pub fn load_world(
    path: &Path,
    cell_size: f64,
    files: &mut impl Files,
) -> Result<LoadedWorld, String> {
    let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("world");
    match Kind::of(path) {
        Some(Kind::BarnArena) => {
            let text = files.text(path, "world file")?;
            let mut world = World::from_barn_arena(name, &text)
                .map_err(|e| format!("in world file {}: {e}", path.display()))?;
            let meta = path.with_file_name(BARN_META);
            if files.exists(&meta) {
                let text = files.text(&meta, BARN_META_WHAT)?;
                apply_barn_meta(&mut world, &text)
                    .map_err(|e| format!("{}: {e}", meta.display()))?;
            }
            Ok(LoadedWorld {
                world,
                own_poses: true,
                warnings: Vec::new(),
            })
        }
        Some(_) => {
            let (map, warnings) = load_map(path, cell_size, files)?;
            Ok(LoadedWorld {
                world: World::from_map(name, map),
                own_poses: false,
                warnings,
            })
        }
        None => Err(format!(
            "world file {} has an unknown type: expected a BARN arena .txt, a MovingAI .map or a \
             map_server .yaml",
            path.display()
        )),
    }
}

/// Sets the start, goal, success radius and time limit of a BARN arena's `world` from the text
/// of its `arena_meta.json`; the error says what was wrong with it.
pub fn apply_barn_meta(world: &mut World, text: &str) -> Result<(), String> {
    #[derive(Deserialize)]
    struct Meta {
        start_world: [f64; 3],
        goal_world: [f64; 2],
        success_radius_m: f64,
        time_limit_s: f64,
    }
    let m: Meta =
        serde_json::from_str(text).map_err(|e| crate::text::clip_lines(&e.to_string()))?;
    let finite = m
        .start_world
        .iter()
        .chain(&m.goal_world)
        .all(|v| v.is_finite());
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !finite || !positive(m.success_radius_m) || !positive(m.time_limit_s) {
        return Err(
            "start, goal, success radius and time limit must be finite and positive".to_string(),
        );
    }
    if m.time_limit_s > MAX_TIME_LIMIT_S {
        return Err(format!(
            "time_limit_s must be at most {MAX_TIME_LIMIT_S} s, as --time-limit (got {})",
            Num(m.time_limit_s)
        ));
    }
    world.start = Pose::new(m.start_world[0], m.start_world[1], m.start_world[2]);
    world.goal = (m.goal_world[0], m.goal_world[1]);
    world.goal_radius = m.success_radius_m;
    world.time_limit_s = m.time_limit_s;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    /// Files held in memory, by path (with `/` for a separator on every platform: a file's
    /// neighbour is joined with the platform's own).
    #[derive(Default)]
    struct Memory(HashMap<String, Vec<u8>>);

    fn key(path: &Path) -> String {
        path.to_string_lossy().replace('\\', "/")
    }

    /// `dir`'s file `name`, as this platform writes the path of a neighbour.
    fn beside(dir: &str, name: &str) -> String {
        Path::new(dir).join(name).display().to_string()
    }

    impl Memory {
        fn with(mut self, path: &str, bytes: &[u8]) -> Self {
            self.0.insert(path.to_string(), bytes.to_vec());
            self
        }
    }

    impl Files for Memory {
        fn text(&mut self, path: &Path, what: &str) -> Result<String, String> {
            let b = self.bytes(path, what)?;
            String::from_utf8(b).map_err(|e| format!("{what} {}: {e}", path.display()))
        }
        fn bytes(&mut self, path: &Path, what: &str) -> Result<Vec<u8>, String> {
            self.0
                .get(&key(path))
                .cloned()
                .ok_or_else(|| format!("cannot read {what} {}: no such file", path.display()))
        }
        fn exists(&mut self, path: &Path) -> bool {
            self.0.contains_key(&key(path))
        }
    }

    fn arena() -> String {
        let row = format!("{}\n", ".".repeat(94));
        row.repeat(30)
    }

    const META: &str = r#"{"start_world": [-2.0, 2.5, 1.0], "goal_world": [-1.5, 12.0],
        "success_radius_m": 0.5, "time_limit_s": 60}"#;

    #[test]
    fn the_kind_is_told_by_the_extension_in_any_case() {
        for (p, k) in [
            ("a/b.map", Some(Kind::MovingAi)),
            ("b.MAP", Some(Kind::MovingAi)),
            ("c.yaml", Some(Kind::MapServer)),
            ("c.YML", Some(Kind::MapServer)),
            ("w_arena.txt", Some(Kind::BarnArena)),
            ("w.TXT", Some(Kind::BarnArena)),
            ("x.pgm", None),
            ("noext", None),
        ] {
            assert_eq!(Kind::of(Path::new(p)), k, "{p}");
        }
    }

    #[test]
    fn a_barn_arena_takes_start_and_goal_from_the_metadata_beside_it() {
        let mut files = Memory::default().with("d/w_arena.txt", arena().as_bytes());
        let plain = load_world(Path::new("d/w_arena.txt"), 0.2, &mut files).unwrap();
        assert!(plain.own_poses && plain.warnings.is_empty());
        assert_eq!(plain.world.name, "w_arena");
        assert_eq!(plain.world.goal, (-2.25, 13.0));
        let mut files = files.with("d/arena_meta.json", META.as_bytes());
        let w = load_world(Path::new("d/w_arena.txt"), 0.2, &mut files)
            .unwrap()
            .world;
        assert_eq!(w.start, Pose::new(-2.0, 2.5, 1.0));
        assert_eq!(w.goal, (-1.5, 12.0));
        assert_eq!((w.goal_radius, w.time_limit_s), (0.5, 60.0));
        assert_eq!(w.map, plain.world.map);
    }

    #[test]
    fn bad_metadata_is_refused_with_the_file_named() {
        for (meta, why) in [
            ("{", "EOF"),
            (&META.replace("0.5", "-1") as &str, "finite and positive"),
            (&META.replace("60", "1e9"), "at most 86400 s"),
            (&META.replace("-1.5", "1e999"), ""),
            // A string where a number goes: quoted by the JSON message, in part.
            (
                &META.replace("-1.5", &format!("\"{}\"", "x".repeat(100_000))),
                "… (",
            ),
        ] {
            let mut files = Memory::default()
                .with("d/w.txt", arena().as_bytes())
                .with("d/arena_meta.json", meta.as_bytes());
            let e = load_world(Path::new("d/w.txt"), 0.2, &mut files).unwrap_err();
            let meta = beside("d", "arena_meta.json");
            assert!(
                e.starts_with(&format!("{meta}: ")) && e.contains(why),
                "{e}"
            );
            assert!(e.len() < 1200, "{} bytes", e.len());
        }
    }

    #[test]
    fn a_map_server_map_warns_of_a_yaw_it_does_not_apply() {
        let yaml = |yaw: &str| {
            format!(
                "image: m.pgm\nresolution: 0.5\norigin: [1.0, 2.0, {yaw}]\nnegate: 0\n\
                 occupied_thresh: 0.65\nfree_thresh: 0.196\n"
            )
        };
        let pgm = b"P5 2 1 255\n\x00\xff";
        let mut files = Memory::default()
            .with("m/flat.yaml", yaml("0.0").as_bytes())
            .with("m/turned.yaml", yaml("0.3").as_bytes())
            .with("m/m.pgm", pgm);
        let flat = load_world(Path::new("m/flat.yaml"), 0.2, &mut files).unwrap();
        assert!(!flat.own_poses && flat.warnings.is_empty());
        let turned = load_world(Path::new("m/turned.yaml"), 0.2, &mut files).unwrap();
        assert_eq!(
            turned.warnings,
            [
                "map file m/turned.yaml: origin yaw 0.3 rad is not applied: the map is placed \
              unrotated, with its lower-left pixel at (1, 2)"
            ]
        );
        assert_eq!(turned.world.map, flat.world.map);
        // Its image named by the YAML that wants it, when it cannot be read.
        let mut files = Memory::default().with("m/flat.yaml", yaml("0").as_bytes());
        let e = load_map(Path::new("m/flat.yaml"), 0.2, &mut files).unwrap_err();
        let image = beside("m", "m.pgm");
        assert!(
            e.contains(&image) && e.ends_with("(named by m/flat.yaml)"),
            "{e}"
        );
    }

    #[test]
    fn a_movingai_map_has_cells_of_the_size_given() {
        let text = b"type octile\nheight 1\nwidth 2\nmap\n.@\n";
        let mut files = Memory::default().with("g.map", text);
        let (map, warnings) = load_map(Path::new("g.map"), 0.5, &mut files).unwrap();
        assert!(warnings.is_empty());
        assert_eq!(map.placement.cell_size, 0.5);
        assert_eq!(map.blocked.data(), &[false, true]);
    }

    #[test]
    fn unknown_types_are_refused_with_what_is_expected() {
        let mut files = Memory::default();
        let e = load_world(Path::new("w.json"), 0.2, &mut files).unwrap_err();
        assert!(
            e.contains("w.json has an unknown type: expected a BARN arena .txt"),
            "{e}"
        );
        let e = load_map(Path::new("w_arena.txt"), 0.2, &mut files).unwrap_err();
        assert!(
            e.contains("expected a MovingAI .map or a map_server .yaml"),
            "{e}"
        );
    }
}
