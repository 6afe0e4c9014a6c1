//! Reading map and world files from disk, with errors that name the file; and writing the map
//! the sonar built (`--save-map`).

use anyhow::{bail, Context, Result};
use models::grid::KnownMap;
use models::occupancy::OccupancyGrid;
use models::plant::world::World;
use models::text::Num;
use std::path::Path;

pub use robot::files::{read_file, read_text, OutputFile, MAX_CONFIG_BYTES, MAX_MAP_BYTES};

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

/// The files of a map or world, read from disk with the robot's size limits.
struct Disk;

impl models::worldfile::Files for Disk {
    fn text(&mut self, path: &Path, what: &str) -> std::result::Result<String, String> {
        let max = if what == models::worldfile::BARN_META_WHAT {
            MAX_CONFIG_BYTES
        } else {
            MAX_MAP_BYTES
        };
        read_text(path, what, max).map_err(|e| format!("{e:#}"))
    }
    fn bytes(&mut self, path: &Path, what: &str) -> std::result::Result<Vec<u8>, String> {
        read_file(path, what, MAX_MAP_BYTES).map_err(|e| format!("{e:#}"))
    }
    fn exists(&mut self, path: &Path) -> bool {
        path.exists()
    }
}

/// Says the warnings of a map file on stderr.
fn warn(warnings: &[String]) {
    for w in warnings {
        eprintln!("warning: {w}");
    }
}

/// Loads a MovingAI `.map` (cells of `cell_size` m) or a map_server `.yaml` (with its image).
pub fn load_map(path: &Path, cell_size: f64) -> Result<KnownMap> {
    if models::worldfile::Kind::of(path).is_none() && !path.exists() {
        bail!(
            "map {} is neither a built-in world ({}) nor an existing file",
            path.display(),
            models::plant::world::BUILTIN_WORLDS.join(", ")
        );
    }
    let (map, warnings) =
        models::worldfile::load_map(path, cell_size, &mut Disk).map_err(anyhow::Error::msg)?;
    warn(&warnings);
    Ok(map)
}

/// A world by built-in name, or from a file: a BARN arena (a `.txt`, with the
/// `arena_meta.json` beside it), a MovingAI `.map` or a map_server `.yaml` (these two need
/// `--start` and `--goal`).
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
    let loaded =
        models::worldfile::load_world(path, cell_size, &mut Disk).map_err(anyhow::Error::msg)?;
    warn(&loaded.warnings);
    // A map's start and goal come from the command line.
    Ok(loaded.world)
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

/// Where `--save-map FILE.yaml` writes the map the sonar built: the map_server YAML at `FILE.yaml`
/// and its image beside it, `FILE.pgm` ([`models::mapfile::map_files`]).
///
/// Both files are checked before the run, so that a path that cannot be written is said at once
/// rather than after it; nothing is made or emptied there until the map is written, so a run
/// that ends without one (or a robot killed before its first write) leaves an earlier map as it
/// was, or none. Each write replaces a file whole (a new file beside it, renamed over it), so a
/// robot that dies while writing leaves the last map it wrote, never half of one; `robot run`
/// writes while it runs too, from another thread ([`robot::runtime::MapSink`]).
pub struct MapOutput {
    yaml: OutputFile,
    pgm: OutputFile,
    /// The image's name, as the YAML gives it.
    image: String,
    /// The map the files were last given, so that a write that would change neither (the robot
    /// parked, or the write at the stop after a periodic one) is skipped: an AGV's flash card
    /// wears with every write.
    last: std::sync::Mutex<Option<models::mapfile::MapFiles>>,
}

impl MapOutput {
    /// Opens `path` (which must end in `.yaml` or `.yml`) and the image beside it, making their
    /// folder if need be.
    pub fn open(path: &Path) -> Result<MapOutput> {
        let yaml_ext = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("yaml") || e.eq_ignore_ascii_case("yml"));
        if !yaml_ext {
            bail!(
                "--save-map takes the map's YAML file, NAME.yaml, and writes its image beside it, NAME.pgm (got {})",
                path.display()
            );
        }
        let pgm_path = path.with_extension("pgm");
        let image = pgm_path
            .file_name()
            .and_then(|n| n.to_str())
            .with_context(|| format!("--save-map {}: the name is not UTF-8", path.display()))?
            .to_string();
        models::mapfile::check_image_name(&image)
            .map_err(|e| anyhow::anyhow!("--save-map {}: {e}", path.display()))?;
        // The folder is made as `--plot` makes its own.
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            if !dir.is_dir() {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("cannot create the map's folder {}", dir.display()))?;
            }
        }
        let yaml = OutputFile::open(path, "the map")?;
        Ok(MapOutput {
            yaml,
            pgm: OutputFile::open(&pgm_path, "the map")?,
            image,
            last: std::sync::Mutex::new(None),
        })
    }

    /// Writes the map `grid` holds, in place of what the files held: its size in cells, or
    /// `None` when no reading changed the grid (then nothing is written). When the files
    /// already hold this very map (the last write's, and both still there at its length),
    /// they are left as they are.
    pub fn write(&self, grid: &OccupancyGrid) -> Result<Option<(usize, usize)>> {
        let Some(map) =
            models::mapfile::map_files(grid, &self.image).map_err(anyhow::Error::msg)?
        else {
            return Ok(None);
        };
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        let len = |p: &Path| std::fs::metadata(p).map(|m| m.len()).ok();
        let same = last.as_ref().is_some_and(|l| {
            l.pgm == map.pgm
                && l.yaml == map.yaml
                && len(self.pgm.path()) == Some(map.pgm.len() as u64)
                && len(self.yaml.path()) == Some(map.yaml.len() as u64)
        });
        if !same {
            *last = None;
            // The image first: a YAML is only there once its image is.
            self.pgm.replace(&map.pgm)?;
            self.yaml.replace(map.yaml.as_bytes())?;
        }
        let size = map.size;
        *last = Some(map);
        Ok(Some(size))
    }

    /// The YAML's path.
    pub fn yaml_path(&self) -> &Path {
        self.yaml.path()
    }

    /// The image's path.
    pub fn pgm_path(&self) -> &Path {
        self.pgm.path()
    }

    /// Whether `other` is one of the map's two files, by any path: a second output there would
    /// replace the map, or the map it.
    pub fn holds(&self, other: &OutputFile) -> bool {
        self.yaml.same_file(other) || self.pgm.same_file(other)
    }
}

impl robot::runtime::MapSink for MapOutput {
    fn save(&self, grid: &OccupancyGrid) -> std::result::Result<(), String> {
        self.write(grid).map(|_| ()).map_err(|e| format!("{e:#}"))
    }
}

/// Opens `--save-map PATH` for a navigator of configuration `cfg` ([`MapOutput::open`]); the
/// VFF baseline, which keeps no map, is refused.
pub fn map_output(path: &Path, cfg: &models::config::Config) -> Result<MapOutput> {
    if cfg.planner == models::config::PlannerKind::Vff {
        bail!("--save-map: the vff planner keeps no map of what the sonar saw (use fallback or paper)");
    }
    MapOutput::open(path)
}

/// Writes the map `grid` holds to `out` and says where on standard output (not with `json`),
/// or says on standard error that the sonar saw nothing and writes nothing.
pub fn save_map(out: &MapOutput, grid: &OccupancyGrid, json: bool) -> Result<()> {
    let (yaml, pgm) = (
        out.yaml_path().display().to_string(),
        out.pgm_path().display().to_string(),
    );
    let s = grid.params().cell_size;
    match out.write(grid)? {
        Some((w, h)) if !json => {
            outln!("map: {yaml} and {pgm} ({w} × {h} cells of {} m)", Num(s));
        }
        Some(_) => {}
        None => errln!("robot: the sonar changed no cell of the map: no map written to {yaml}"),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, Luma, LumaA, Rgb, Rgba};
    use models::mapfile::PNG_SIGNATURE;

    /// A fresh temporary folder for one test, removed when the test drops it.
    fn scratch(name: &str) -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix(&format!("agvnav-maps-{name}-"))
            .tempdir()
            .unwrap()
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
        let tmp = scratch("png");
        let dir = tmp.path();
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
        let want = load_map(&yaml_for(dir, "corner.pgm", "negate: 1\n"), 0.2).unwrap();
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
            let got = load_map(&yaml_for(dir, name, "negate: 1\n"), 0.2).unwrap();
            assert!(got.blocked == want.blocked, "{name}");
            assert_eq!(placed(&got), (0.05, -2.5), "{name}");
        }
    }

    #[test]
    fn a_colour_pixel_s_shade_is_the_mean_of_its_colours() {
        let tmp = scratch("colour");
        let dir = tmp.path();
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
        let m = load_map(&yaml_for(dir, "g.png", "negate: 0\n"), 0.2).unwrap();
        assert_eq!(m.blocked.data(), &[true, false]);
        let m = load_map(&yaml_for(dir, "g.png", "negate: 1\n"), 0.2).unwrap();
        assert_eq!(m.blocked.data(), &[false, true]);
    }

    #[test]
    fn in_scale_mode_a_pixel_that_is_not_opaque_is_unknown() {
        let tmp = scratch("alpha");
        let dir = tmp.path();
        // Black opaque, black half transparent, white opaque.
        let px = [[0u8, 0, 0, 255], [0, 0, 0, 128], [255, 255, 255, 255]];
        ImageBuffer::from_fn(3, 1, |x, _| Rgba(px[x as usize]))
            .save(dir.join("a.png"))
            .unwrap();
        let m = load_map(&yaml_for(dir, "a.png", "negate: 0\n"), 0.2).unwrap();
        assert_eq!(m.blocked.data(), &[true, true, false]);
        let m = load_map(&yaml_for(dir, "a.png", "negate: 0\nmode: scale\n"), 0.2).unwrap();
        assert_eq!(m.blocked.data(), &[true, false, false]);
    }

    /// `g` after one echo 1 m ahead of (`x`, 0) looking along +x.
    fn seen(mut g: OccupancyGrid, x: f64) -> OccupancyGrid {
        g.integrate(&models::occupancy::SonarReading {
            origin_x: x,
            origin_y: 0.0,
            direction: 0.0,
            fov: 0.26,
            range: 1.0,
            min_range: 0.05,
            max_range: 3.0,
        })
        .unwrap();
        g
    }

    #[test]
    fn a_map_written_again_replaces_the_last_whole_and_leaves_nothing_beside_it() {
        let tmp = scratch("rewrite");
        let dir = tmp.path();
        let yaml = dir.join("m.yaml");
        let out = MapOutput::open(&yaml).unwrap();
        // Opened (checked), and an empty grid written: nothing is in the folder, so a robot
        // stopped before it has seen anything leaves no empty map behind.
        let empty = OccupancyGrid::new(models::occupancy::OccupancyParams::default()).unwrap();
        assert_eq!(out.write(&empty).unwrap(), None);
        assert!(std::fs::read_dir(dir).unwrap().next().is_none());
        let first = out
            .write(&seen(empty.clone(), 0.0))
            .unwrap()
            .expect("a map");
        let one = (
            std::fs::read(&yaml).unwrap(),
            std::fs::read(dir.join("m.pgm")).unwrap(),
        );
        // A second write, of a grid that saw more: both files replaced, their new forms read
        // back as a map, and only the two files in the folder.
        let more = seen(seen(empty, 0.0), 2.0);
        let second = out.write(&more).unwrap().expect("a map");
        assert!(second.0 > first.0, "{first:?} {second:?}");
        let two = (
            std::fs::read(&yaml).unwrap(),
            std::fs::read(dir.join("m.pgm")).unwrap(),
        );
        assert_ne!(one, two);
        let y = models::mapfile::parse_map_yaml(std::str::from_utf8(&two.0).unwrap()).unwrap();
        let map = models::mapfile::known_map_from_pgm(&two.1, &y).unwrap();
        assert_eq!((map.blocked.width(), map.blocked.height()), second);
        let mut names: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(names, ["m.pgm", "m.yaml"]);
        drop(out);
        assert!(yaml.exists() && dir.join("m.pgm").exists());
    }

    #[cfg(unix)]
    #[test]
    fn a_map_the_files_already_hold_is_not_written_again_unless_a_file_went() {
        use std::os::unix::fs::MetadataExt;
        let tmp = scratch("same-map");
        let dir = tmp.path();
        let yaml = dir.join("m.yaml");
        let pgm = dir.join("m.pgm");
        let out = MapOutput::open(&yaml).unwrap();
        let empty = OccupancyGrid::new(models::occupancy::OccupancyParams::default()).unwrap();
        // Readings of one wall until the drawn map stays as it is (its echo cell marked).
        let mut grid = seen(empty, 0.0);
        let mut drawn = models::mapfile::map_files(&grid, "m.pgm").unwrap().unwrap();
        for _ in 0..50 {
            let next = seen(grid.clone(), 0.0);
            let d = models::mapfile::map_files(&next, "m.pgm").unwrap().unwrap();
            grid = next;
            if d == drawn {
                break;
            }
            drawn = d;
        }
        let size = out.write(&grid).unwrap();
        // Every write renames a new file into place, so an unchanged inode is a skipped write.
        let inodes = || {
            (
                std::fs::metadata(&yaml).unwrap().ino(),
                std::fs::metadata(&pgm).unwrap().ino(),
            )
        };
        let first = inodes();
        // The same grid, and a grid whose log-odds moved without changing a pixel of the map
        // (one more reading of the same wall): no write.
        assert_eq!(out.write(&grid).unwrap(), size);
        assert_eq!(inodes(), first);
        let before = grid.log_odds(2, 0);
        grid = seen(grid, 0.0);
        assert_ne!(grid.log_odds(2, 0), before);
        assert_eq!(
            models::mapfile::map_files(&grid, "m.pgm").unwrap().unwrap(),
            drawn
        );
        assert_eq!(out.write(&grid).unwrap(), size);
        assert_eq!(inodes(), first);
        // A file taken away is written again, though the map is the same.
        std::fs::remove_file(&pgm).unwrap();
        out.write(&grid).unwrap();
        assert_eq!(std::fs::read(&pgm).unwrap(), drawn.pgm);
        let rewritten = inodes();
        assert_ne!(rewritten.0, first.0);
        // A map that changed is written.
        let grid = seen(grid, 2.0);
        out.write(&grid).unwrap();
        assert_ne!(inodes(), rewritten);
        let now = models::mapfile::map_files(&grid, "m.pgm").unwrap().unwrap();
        assert_eq!(std::fs::read(&pgm).unwrap(), now.pgm);
        assert_eq!(std::fs::read_to_string(&yaml).unwrap(), now.yaml);
    }

    /// The error, with its causes, of loading the map of image `name` in `dir`.
    fn refusal(dir: &Path, name: &str) -> String {
        let yaml = yaml_for(dir, name, "negate: 0\n");
        format!("{:#}", load_map(&yaml, 0.2).unwrap_err())
    }

    #[test]
    fn a_broken_or_huge_png_is_refused_with_the_file_named() {
        let tmp = scratch("bad-png");
        let dir = tmp.path();
        let mut broken = PNG_SIGNATURE.to_vec();
        broken.extend_from_slice(b"not the chunks of an image");
        std::fs::write(dir.join("broken.png"), &broken).unwrap();
        let e = refusal(dir, "broken.png");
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
        let e = refusal(dir, "huge.png");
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
