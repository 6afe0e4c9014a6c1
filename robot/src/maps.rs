//! Reading map and world files from disk, with errors that name the file.

use anyhow::{bail, Context, Result};
use models::grid::KnownMap;
use models::mapfile::{known_map_from_image, parse_map_yaml, parse_movingai_map};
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
            known_map_from_image(&bytes, &yaml)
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
    // Start and goal come from the command line.
    Ok(World::from_map(&name, map))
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

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, Luma, LumaA, Rgb, Rgba};
    use models::mapfile::PNG_SIGNATURE;

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("agvnav-maps-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Writes `image` and a YAML naming it into `dir`; returns the YAML's path.
    fn yaml_for(dir: &Path, image: &str, extra: &str) -> std::path::PathBuf {
        let yaml = dir.join(format!("{image}.yaml"));
        std::fs::write(
            &yaml,
            format!(
                "image: {image}\nresolution: 0.05\norigin: [-2.5, 1.0, 0.0]\n\
                 occupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}"
            ),
        )
        .unwrap();
        yaml
    }

    #[test]
    fn a_png_map_image_gives_the_map_of_the_same_pgm() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let pgm = models::mapfile::parse_pgm(
            &std::fs::read(repo.join("tests/data/nav2_bench/100by100_10.pgm")).unwrap(),
        )
        .unwrap();
        assert_eq!(pgm.maxval, 255);
        // A 240 × 160 corner of the Nav2 map, as a PGM and as PNGs of the same shades: grey,
        // grey with alpha, colour, colour with alpha and 16-bit grey (alpha varies and must be
        // left out).
        let (w, h) = (240u32, 160u32);
        let full_w = pgm.pixels.width() as u32;
        let v = |x: u32, y: u32| pgm.pixels.data()[(y * full_w + x) as usize] as u8;
        let dir = scratch("png");
        let mut p5 = format!("P5\n{w} {h}\n255\n").into_bytes();
        p5.extend(
            (0..h)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .map(|(x, y)| v(x, y)),
        );
        std::fs::write(dir.join("corner.pgm"), p5).unwrap();
        ImageBuffer::from_fn(w, h, |x, y| Luma([v(x, y)]))
            .save(dir.join("grey.png"))
            .unwrap();
        ImageBuffer::from_fn(w, h, |x, y| LumaA([v(x, y), (x * 7 + y) as u8]))
            .save(dir.join("grey-alpha.png"))
            .unwrap();
        ImageBuffer::from_fn(w, h, |x, y| Rgb([v(x, y); 3]))
            .save(dir.join("colour.png"))
            .unwrap();
        ImageBuffer::from_fn(w, h, |x, y| {
            let g = v(x, y);
            Rgba([g, g, g, (x + 3 * y) as u8])
        })
        .save(dir.join("colour-alpha.png"))
        .unwrap();
        ImageBuffer::from_fn(w, h, |x, y| Luma([u16::from(v(x, y)) * 257]))
            .save(dir.join("grey16.png"))
            .unwrap();
        let want = load_map(&yaml_for(&dir, "corner.pgm", "negate: 1\n"), 0.2).unwrap();
        let cells = want.blocked.data();
        assert!(cells.iter().any(|&b| b) && cells.iter().any(|&b| !b));
        let placed = |m: &KnownMap| (m.placement.cell_size, m.placement.origin_x);
        for name in [
            "grey.png",
            "grey-alpha.png",
            "colour.png",
            "colour-alpha.png",
            "grey16.png",
        ] {
            let got = load_map(&yaml_for(&dir, name, "negate: 1\n"), 0.2).unwrap();
            assert!(got.blocked == want.blocked, "{name}");
            assert_eq!(placed(&got), (0.05, -2.5), "{name}");
        }
    }

    #[test]
    fn a_colour_pixel_s_shade_is_the_mean_of_its_colours() {
        let dir = scratch("colour");
        // Pure green: mean 85, occupancy 0.67, blocked at 0.65 (a weighted luminance would
        // make it light, 150, and free). Pure white: free. With negate, the other way round.
        ImageBuffer::from_fn(2, 1, |x, _| {
            if x == 0 {
                Rgb([0u8, 255, 0])
            } else {
                Rgb([255u8, 255, 255])
            }
        })
        .save(dir.join("g.png"))
        .unwrap();
        let m = load_map(&yaml_for(&dir, "g.png", "negate: 0\n"), 0.2).unwrap();
        assert_eq!(m.blocked.data(), &[true, false]);
        let m = load_map(&yaml_for(&dir, "g.png", "negate: 1\n"), 0.2).unwrap();
        assert_eq!(m.blocked.data(), &[false, true]);
    }

    #[test]
    fn in_scale_mode_a_pixel_that_is_not_opaque_is_unknown() {
        let dir = scratch("alpha");
        // Black opaque, black half transparent, white opaque.
        let px = [[0u8, 0, 0, 255], [0, 0, 0, 128], [255, 255, 255, 255]];
        ImageBuffer::from_fn(3, 1, |x, _| Rgba(px[x as usize]))
            .save(dir.join("a.png"))
            .unwrap();
        let m = load_map(&yaml_for(&dir, "a.png", "negate: 0\n"), 0.2).unwrap();
        assert_eq!(m.blocked.data(), &[true, true, false]);
        let m = load_map(&yaml_for(&dir, "a.png", "negate: 0\nmode: scale\n"), 0.2).unwrap();
        assert_eq!(m.blocked.data(), &[true, false, false]);
    }

    /// The error, with its causes, of loading the map of image `name` in `dir`.
    fn refusal(dir: &Path, name: &str) -> String {
        let yaml = yaml_for(dir, name, "negate: 0\n");
        format!("{:#}", load_map(&yaml, 0.2).unwrap_err())
    }

    #[test]
    fn a_broken_or_huge_png_is_refused_with_the_file_named() {
        let dir = scratch("bad-png");
        let mut broken = PNG_SIGNATURE.to_vec();
        broken.extend_from_slice(b"not the chunks of an image");
        std::fs::write(dir.join("broken.png"), &broken).unwrap();
        let e = refusal(&dir, "broken.png");
        assert!(
            e.contains("broken.png") && e.contains("not a readable PNG image"),
            "{e}"
        );
        // A header of 100 000 × 100 000 pixels: refused before any pixel is decoded.
        let mut huge = PNG_SIGNATURE.to_vec();
        let mut ihdr = b"IHDR".to_vec();
        ihdr.extend_from_slice(&100_000u32.to_be_bytes());
        ihdr.extend_from_slice(&100_000u32.to_be_bytes());
        ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
        huge.extend_from_slice(&13u32.to_be_bytes());
        huge.extend_from_slice(&ihdr);
        huge.extend_from_slice(&crc32(&ihdr).to_be_bytes());
        // An empty first data chunk and the end: a header a decoder reads in full.
        for kind in [b"IDAT", b"IEND"] {
            huge.extend_from_slice(&0u32.to_be_bytes());
            huge.extend_from_slice(kind);
            huge.extend_from_slice(&crc32(kind).to_be_bytes());
        }
        std::fs::write(dir.join("huge.png"), &huge).unwrap();
        let e = refusal(&dir, "huge.png");
        assert!(
            e.contains("huge.png") && e.contains("100000 × 100000 pixels"),
            "{e}"
        );
    }

    /// The CRC of a PNG chunk (type and data).
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = !0u32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
}
