//! `robot bench`: the scenario suite, every world for every planner, in parallel, with metrics.
//!
//! Suites: `barn` (every `world_N_arena.txt` in `--barn DIR`), `traps` (the built-in u-trap,
//! corridor and narrow-gap), `clutter` (`--clutter N` seeded clutter rooms) and `movingai`
//! (`--movingai-cuts N` windows of 40 × 40 cells cut from the `.map` files in `--movingai DIR`,
//! with start and goal drawn from `--seed`). Each run goes through the same closed loop as
//! `robot sim` (`models::sim::run`); the goal tolerance is the world's success radius (1 m on
//! BARN, as the BARN protocol says; 0.2 m elsewhere).
//!
//! Metrics per run, beyond the closed loop's own:
//! - **optimal length**: the core's Dijkstra on the true map, 8-connected without corner
//!   cutting, cost `ck` per cell with the Gaussian bells off and cells within the robot radius
//!   (+ half a cell) of an obstacle impassable, from the start to the goal; the polyline through
//!   the cell centres (start and goal points in place of their cells' centres) is cut where it
//!   first enters the goal disc, since a run ends there too. The path ratio is the driven length
//!   over it. Being a grid path, the optimum is up to 8 % longer than an any-angle path, so a
//!   ratio a little under 1 is possible.
//! - **smoothness**: total turning Σ|Δθ| (rad), mean |curvature| = total turning / path length
//!   (rad/m), and mean |jerk| of the forward speed (third difference of the true pose along the
//!   heading at the control rate, m/s³).
//! - **compute time per control step**: the run's navigator inputs are replayed through a fresh
//!   navigator (which gives the same outputs bit for bit) and each step is timed with the wall
//!   clock, here in the runner; the core never reads a clock.
//! - **BARN metric**: success · (L/2) / clip(T, 2·(L/2), 8·(L/2)), T the time to the goal and L
//!   the reference length: from `../paths_txt/path_N.txt` beside the arena directory when it
//!   exists (cells mapped to BARN's world frame as its `path_coord_to_gazebo_coord` does,
//!   x = 0.15·row − 4.575, y = 0.15·col + 5.075, the start and goal added at the ends), else the
//!   optimal length above (uncut). L/2 is the time at BARN's 2 m/s; at our robot's 0.5 m/s the
//!   metric stays near or below 0.25 (a little above when the 1 m goal disc shortens the run).

use crate::plot;
use crate::sim::plant_for;
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use models::config::{Config, PlannerKind};
use models::costmap::fill_costs_known_map;
use models::dijkstra::{descend_path, CostGrid, Dijkstra};
use models::geom::{wrap_angle, Pose};
use models::grid::{Grid, KnownMap, Placement};
use models::navigator::{NavInputs, Navigator};
use models::plant::world::{disc_collides, is_reachable, World, DESIGN_ROBOT_RADIUS};
use models::rng::Rng;
use models::sim::SimParams;
use plotters::style::RGBColor;
use robot::files::OutputFile;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Arguments of `robot bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Suites to run, comma-separated: barn, traps, clutter, movingai.
    #[arg(long, default_value = "barn,traps,clutter,movingai")]
    suites: String,
    /// Planners to run, comma-separated: paper, fallback, vff; `+mavlink` after a name runs it
    /// through the robot's runtime and the MAVLink codec (e.g. `fallback+mavlink`).
    #[arg(long, default_value = "paper,fallback,vff")]
    planners: String,
    /// Directory of BARN arenas (`world_N_arena.txt`); the full set: `--barn PATH/TO/barn/arena`.
    #[arg(long, default_value = "tests/data/barn")]
    barn: PathBuf,
    /// Run only the first N BARN arenas (by number).
    #[arg(long)]
    barn_limit: Option<usize>,
    /// Number of seeded clutter worlds (seeds 1..=N), at most 10000.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(0..=MAX_WORLDS as u64))]
    clutter: u64,
    /// Directory of MovingAI `.map` files to cut windows from.
    #[arg(long, default_value = "tests/data/movingai")]
    movingai: PathBuf,
    /// Number of 40 × 40-cell windows cut from the MovingAI maps, at most 10000.
    #[arg(long, default_value_t = 10, value_parser = count(MAX_WORLDS))]
    movingai_cuts: usize,
    /// Seed of the MovingAI windows, starts and goals.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads, 1 to 1024 (default: the available cores; never more than runs).
    #[arg(long, value_parser = jobs_count)]
    jobs: Option<usize>,
    /// Control rate in Hz (default: the configuration's `[runtime] control_rate_hz`, 50 unless
    /// the file says otherwise).
    #[arg(long, value_parser = robot::args::rate_hz)]
    rate: Option<f64>,
    /// Configuration file (TOML); its planner is replaced by each of `--planners`, and its
    /// `[runtime]` table sets the runs through the robot's runtime (`+mavlink`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Write one line per run here: CSV when the name ends in `.csv` (in any case), JSON lines
    /// otherwise.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write figures here: trajectories of the planners overlaid on a few worlds, histograms of
    /// the path ratio and of the total turning.
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// One world of a suite.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Suite name.
    pub suite: &'static str,
    /// The world.
    pub world: World,
    /// BARN reference path length, m, when a path file was found.
    pub barn_ref_m: Option<f64>,
}

/// The metrics of one run.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    /// Suite name.
    pub suite: String,
    /// World name.
    pub world: String,
    /// Planner name.
    pub planner: String,
    /// Goal reached.
    pub reached: bool,
    /// Touched an obstacle.
    pub collided: bool,
    /// The navigator gave up.
    pub trapped: bool,
    /// The time limit passed.
    pub timed_out: bool,
    /// Simulated time, s.
    pub time_s: f64,
    /// Driven length, m.
    pub path_length_m: f64,
    /// Optimal length on the true map to the goal disc, m.
    pub optimal_length_m: Option<f64>,
    /// Driven length over the optimal length (reached runs only).
    pub path_ratio: Option<f64>,
    /// Smallest rim-to-obstacle distance, m.
    pub min_clearance_m: f64,
    /// Σ|Δθ|, rad.
    pub total_turn_rad: f64,
    /// Total turning over path length, rad/m.
    pub mean_abs_curvature: f64,
    /// Mean |jerk| of the forward speed, m/s³.
    pub mean_abs_jerk: f64,
    /// Control steps.
    pub steps: u64,
    /// Mean wall-clock time of one navigator step, µs.
    pub step_time_us: f64,
    /// BARN reference length L, m (BARN worlds only).
    pub barn_ref_m: Option<f64>,
    /// BARN metric (BARN worlds only).
    pub barn_metric: Option<f64>,
    /// Distance from the final pose to the goal, m.
    pub final_goal_distance_m: f64,
    /// The true trajectory, every 10th step (for figures; not written out).
    #[serde(skip)]
    pub trajectory: Vec<(f64, f64)>,
}

/// A planner, and whether it runs through the robot's runtime (vehicle core and virtual board
/// joined by the MAVLink codec, [`robot::simloop`]) or directly on the plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Method {
    /// The navigator's planner.
    pub planner: PlannerKind,
    /// Through the MAVLink runtime (the end-to-end row).
    pub mavlink: bool,
}

impl Method {
    /// The planner run directly.
    #[cfg(test)]
    fn direct(planner: PlannerKind) -> Self {
        Method {
            planner,
            mavlink: false,
        }
    }

    /// The name in tables and files: the planner's, with `+mavlink` through the runtime.
    pub fn name(&self) -> String {
        let p = self.planner.name();
        if self.mavlink {
            format!("{p}+mavlink")
        } else {
            p.to_string()
        }
    }
}

fn parse_planners(s: &str) -> Result<Vec<Method>> {
    let names = listed(s, "--planners")?;
    names
        .into_iter()
        .map(|m| {
            let (p, mavlink) = match m.strip_suffix("+mavlink") {
                Some(p) => (p, true),
                None => (m, false),
            };
            let planner = match PlannerKind::from_name(p) {
                Some(planner) => planner,
                None => bail!(
                    "--planners: {m:?} is not a planner: use paper, fallback or vff, each \
                     optionally with +mavlink"
                ),
            };
            Ok(Method { planner, mavlink })
        })
        .collect()
}

/// The names of a comma-separated option's list, without blanks; a name given twice is refused
/// (`--suites traps,traps` ran every world twice).
fn listed<'a>(s: &'a str, option: &str) -> Result<Vec<&'a str>> {
    let mut names: Vec<&str> = Vec::new();
    for n in s.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        if names.contains(&n) {
            bail!("{option} names {n:?} twice");
        }
        names.push(n);
    }
    Ok(names)
}

/// The optimal path length on the true map from the start to the goal, m: the full polyline
/// and the part of it up to the goal disc of radius `tolerance`. `None` when there is no path.
pub fn optimal_length(world: &World, cfg: &Config, tolerance: f64) -> Option<(f64, f64)> {
    let map = &world.map;
    let params = models::costmap::CostParams {
        bell_amplitude: 0.0,
        ..cfg.cost_params()
    };
    let mut costs = fill_costs_known_map(map, &params).ok()?;
    let (si, gi) = (
        map.cell_of(world.start.x, world.start.y)
            .map(|(r, c)| map.blocked.idx(r, c))?,
        map.cell_of(world.goal.0, world.goal.1)
            .map(|(r, c)| map.blocked.idx(r, c))?,
    );
    // As the navigator does: the start and goal cells count even inside the inflation.
    for i in [si, gi] {
        if !costs[i].is_finite() && !map.blocked.data()[i] {
            costs[i] = params.ck;
        }
    }
    let (w, h) = (map.blocked.width(), map.blocked.height());
    let grid = CostGrid::new(w, h, costs).ok()?;
    let mut pot = Vec::new();
    Dijkstra::new().potential(&grid, gi, &mut pot).ok()?;
    if !pot[si].is_finite() {
        return None;
    }
    let path = descend_path(&grid, &pot, si)?;
    let mut pts: Vec<(f64, f64)> = path
        .iter()
        .map(|&i| map.cell_center(i / w, i % w))
        .collect();
    if let Some(p) = pts.first_mut() {
        *p = (world.start.x, world.start.y);
    }
    if let Some(p) = pts.last_mut() {
        *p = world.goal;
    }
    if pts.len() == 1 {
        pts.push(world.goal);
    }
    let (gx, gy) = world.goal;
    let mut full = 0.0;
    let mut cut: Option<f64> = None;
    for seg in pts.windows(2) {
        let (a, b) = (seg[0], seg[1]);
        let len = models::fmath::hypot(b.0 - a.0, b.1 - a.1);
        if cut.is_none() {
            let db = models::fmath::hypot(b.0 - gx, b.1 - gy);
            if db <= tolerance {
                // Where the segment a→b enters the disc: solve |a + t(b−a) − g| = tolerance.
                let (dx, dy) = (b.0 - a.0, b.1 - a.1);
                let (fx, fy) = (a.0 - gx, a.1 - gy);
                let qa = dx * dx + dy * dy;
                let qb = 2.0 * (fx * dx + fy * dy);
                let qc = fx * fx + fy * fy - tolerance * tolerance;
                let t = if qc <= 0.0 || qa == 0.0 {
                    0.0
                } else {
                    ((-qb - (qb * qb - 4.0 * qa * qc).max(0.0).sqrt()) / (2.0 * qa)).clamp(0.0, 1.0)
                };
                cut = Some(full + t * len);
            }
        }
        full += len;
    }
    Some((full, cut.unwrap_or(full)))
}

/// The BARN reference length from a `path_N.txt` (row col per line in the 30 × 30 field).
pub fn barn_reference_length(text: &str, world: &World) -> Result<f64> {
    let mut pts = vec![(world.start.x, world.start.y)];
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| anyhow::anyhow!("line {}: expected two numbers, got {line:?}", i + 1))?;
        if v.len() != 2 {
            bail!("line {}: expected two numbers, got {line:?}", i + 1);
        }
        pts.push((0.15 * v[0] - 4.575, 0.15 * v[1] + 5.075));
    }
    if pts.len() < 2 {
        bail!("the path is empty");
    }
    pts.push(world.goal);
    Ok(pts
        .windows(2)
        .map(|s| models::fmath::hypot(s[1].0 - s[0].0, s[1].1 - s[0].1))
        .sum())
}

/// The BARN metric for a run.
pub fn barn_metric(reached: bool, time_s: f64, ref_len: f64) -> f64 {
    if !reached {
        return 0.0;
    }
    let opt = ref_len / 2.0;
    opt / time_s.clamp(2.0 * opt, 8.0 * opt)
}

/// Runs one world with one planner and measures it.
/// One run of `scn` with `method`, at `rt`'s control rate (and, through the robot's runtime,
/// with `rt`'s other settings).
pub fn run_one(
    scn: &Scenario,
    method: Method,
    base: &Config,
    rt: &robot::params::RuntimeParams,
) -> Result<RunResult> {
    let rate = rt.control_rate_hz;
    let world = &scn.world;
    let mut cfg = base.clone();
    cfg.planner = method.planner;
    cfg.goal.tolerance = world.goal_radius;
    let plant = plant_for(&cfg, false, 1);
    let params = SimParams {
        control_rate_hz: rate,
        ..SimParams::default()
    };
    let dt = 1.0 / rate;
    let mut inputs: Vec<(Pose, Vec<f64>)> = Vec::new();
    let mut poses: Vec<Pose> = vec![world.start];
    let record = |rec: &models::sim::StepRecord<'_>| {
        inputs.push((rec.believed_pose, rec.ranges.to_vec()));
        poses.push(rec.true_pose);
    };
    let (out, _) = if method.mavlink {
        robot::simloop::run(world, &cfg, rt, &plant, (None, None), record)
    } else {
        models::sim::run(world, &cfg, &plant, &params, record)
    }
    .with_context(|| format!("world {}", world.name))?;
    // Forward speed along the heading, then its differences.
    let v: Vec<f64> = poses
        .windows(2)
        .map(|p| {
            ((p[1].x - p[0].x) * models::fmath::cos(p[0].theta)
                + (p[1].y - p[0].y) * models::fmath::sin(p[0].theta))
                / dt
        })
        .collect();
    let a: Vec<f64> = v.windows(2).map(|w| (w[1] - w[0]) / dt).collect();
    let jerks: Vec<f64> = a.windows(2).map(|w| ((w[1] - w[0]) / dt).abs()).collect();
    let mean_abs_jerk = if jerks.is_empty() {
        0.0
    } else {
        jerks.iter().sum::<f64>() / jerks.len() as f64
    };
    let turn: f64 = poses
        .windows(2)
        .map(|p| wrap_angle(p[1].theta - p[0].theta).abs())
        .sum();
    // Replay for the compute time of the navigator alone.
    let mut nav = Navigator::new(cfg.clone())?;
    let t0 = Instant::now();
    for (pose, ranges) in &inputs {
        std::hint::black_box(nav.step(
            &NavInputs {
                pose: *pose,
                goal: Some(world.goal),
                ranges,
            },
            dt,
        ));
    }
    let step_time_us = t0.elapsed().as_secs_f64() * 1e6 / inputs.len().max(1) as f64;
    let opt = optimal_length(world, &cfg, world.goal_radius);
    let optimal_length_m = opt.map(|o| o.1);
    let path_ratio = optimal_length_m
        .filter(|&l| out.reached && l > 0.0)
        .map(|l| out.path_length_m / l);
    let barn_ref = if scn.suite == "barn" {
        scn.barn_ref_m.or(opt.map(|o| o.0))
    } else {
        None
    };
    Ok(RunResult {
        suite: scn.suite.to_string(),
        world: world.name.clone(),
        planner: method.name(),
        reached: out.reached,
        collided: out.collided,
        trapped: out.trapped,
        timed_out: out.timed_out,
        time_s: out.time_s,
        path_length_m: out.path_length_m,
        optimal_length_m,
        path_ratio,
        min_clearance_m: out.min_clearance_m,
        total_turn_rad: turn,
        mean_abs_curvature: if out.path_length_m > 0.0 {
            turn / out.path_length_m
        } else {
            0.0
        },
        mean_abs_jerk,
        steps: out.steps,
        step_time_us,
        barn_ref_m: barn_ref,
        barn_metric: barn_ref.map(|l| barn_metric(out.reached, out.time_s, l)),
        final_goal_distance_m: out.final_goal_distance_m,
        trajectory: poses.iter().step_by(10).map(|p| (p.x, p.y)).collect(),
    })
}

fn barn_scenarios(dir: &Path, limit: Option<usize>) -> Result<Vec<Scenario>> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the BARN directory {}", dir.display()))?;
    let mut found: Vec<(u32, PathBuf)> = Vec::new();
    for e in entries {
        let path = e?.path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        if let Some(n) = name
            .strip_prefix("world_")
            .and_then(|r| r.strip_suffix("_arena.txt"))
            .and_then(|n| n.parse::<u32>().ok())
        {
            found.push((n, path));
        }
    }
    if found.is_empty() {
        bail!("no BARN arenas (world_N_arena.txt) in {}", dir.display());
    }
    found.sort();
    if let Some(l) = limit {
        found.truncate(l);
    }
    let paths_dir = dir.parent().map(|p| p.join("paths_txt"));
    found
        .into_iter()
        .map(|(n, path)| {
            let text = crate::maps::read_text(&path, "world file", crate::maps::MAX_MAP_BYTES)?;
            let world = World::from_barn_arena(&format!("world_{n}"), &text)
                .with_context(|| format!("in {}", path.display()))?;
            let ref_file = paths_dir.as_ref().map(|d| d.join(format!("path_{n}.txt")));
            let barn_ref_m = match ref_file.filter(|f| f.exists()) {
                Some(f) => {
                    let t = crate::maps::read_text(&f, "path file", crate::maps::MAX_MAP_BYTES)?;
                    Some(
                        barn_reference_length(&t, &world)
                            .with_context(|| format!("in {}", f.display()))?,
                    )
                }
                None => None,
            };
            Ok(Scenario {
                suite: "barn",
                world,
                barn_ref_m,
            })
        })
        .collect()
}

/// Side of a MovingAI window, cells.
const CUT: usize = 40;

/// `n` windows of `CUT` × `CUT` cells (0.2 m) cut from the maps in `dir`, walled, with a start
/// and a goal at least 4 m apart that a disc of the design robot radius + 0.1 m can join.
fn movingai_scenarios(dir: &Path, n: usize, seed: u64) -> Result<Vec<Scenario>> {
    if n == 0 {
        return Ok(vec![]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the MovingAI directory {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "map"))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("no MovingAI .map files in {}", dir.display());
    }
    let maps: Vec<(String, KnownMap)> = files
        .iter()
        .map(|f| {
            let stem = f.file_stem().and_then(|s| s.to_str()).unwrap_or("map");
            Ok((stem.to_string(), crate::maps::load_map(f, 0.2)?))
        })
        .collect::<Result<_>>()?;
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    let margin = DESIGN_ROBOT_RADIUS + 0.1;
    let mut attempts = 0usize;
    while out.len() < n {
        attempts += 1;
        if attempts > 200 * n {
            bail!(
                "found only {} of {n} MovingAI windows with a reachable start and goal",
                out.len()
            );
        }
        let (stem, src) = &maps[rng.below(maps.len() as u64) as usize];
        let (w, h) = (src.blocked.width(), src.blocked.height());
        if w < CUT || h < CUT {
            continue;
        }
        let r0 = rng.below((h - CUT + 1) as u64) as usize;
        let c0 = rng.below((w - CUT + 1) as u64) as usize;
        // The window with a wall around it.
        let side = CUT + 2;
        let mut g = Grid::new(side, side, true);
        for r in 0..CUT {
            for c in 0..CUT {
                let b = *src.blocked.get(r0 + r, c0 + c).unwrap_or(&true);
                if let Some(cell) = g.get_mut(r + 1, c + 1) {
                    *cell = b;
                }
            }
        }
        let map = KnownMap {
            blocked: g,
            placement: Placement {
                cell_size: 0.2,
                origin_x: 0.0,
                origin_y: 0.0,
            },
        };
        let free: Vec<(f64, f64)> = (0..side * side)
            .map(|i| map.cell_center(i / side, i % side))
            .filter(|&(x, y)| !disc_collides(&map, x, y, margin))
            .collect();
        if free.len() < 20 {
            continue;
        }
        let s = free[rng.below(free.len() as u64) as usize];
        let gpt = free[rng.below(free.len() as u64) as usize];
        if models::fmath::hypot(s.0 - gpt.0, s.1 - gpt.1) < 4.0
            || !is_reachable(&map, s, gpt, margin)
        {
            continue;
        }
        let theta = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        out.push(Scenario {
            suite: "movingai",
            world: World {
                name: format!("{stem}-r{r0}c{c0}"),
                map,
                start: Pose::new(s.0, s.1, theta),
                goal: gpt,
                goal_radius: 0.2,
                time_limit_s: 200.0,
            },
            barn_ref_m: None,
        });
    }
    Ok(out)
}

fn scenarios(args: &BenchArgs) -> Result<Vec<Scenario>> {
    let mut out = Vec::new();
    for suite in listed(&args.suites, "--suites")? {
        match suite {
            "barn" => out.extend(barn_scenarios(&args.barn, args.barn_limit)?),
            "traps" => {
                for name in ["u-trap", "corridor", "narrow-gap"] {
                    out.push(Scenario {
                        suite: "traps",
                        world: World::builtin(name, 0)?,
                        barn_ref_m: None,
                    });
                }
            }
            "clutter" => {
                for seed in 1..=args.clutter {
                    let mut world = World::clutter(seed)?;
                    world.name = format!("clutter-{seed}");
                    out.push(Scenario {
                        suite: "clutter",
                        world,
                        barn_ref_m: None,
                    });
                }
            }
            "movingai" => out.extend(movingai_scenarios(
                &args.movingai,
                args.movingai_cuts,
                args.seed,
            )?),
            other => {
                bail!("--suites: {other:?} is not a suite: use barn, traps, clutter, movingai")
            }
        }
    }
    Ok(out)
}

/// Runs every scenario with every planner on `jobs` threads; results in scenario order, then
/// planner order.
pub fn run_all(
    scns: &[Scenario],
    planners: &[Method],
    cfg: &Config,
    rt: &robot::params::RuntimeParams,
    jobs: usize,
    bar: &ProgressBar,
) -> Result<Vec<RunResult>> {
    let work: Vec<(usize, usize)> = (0..scns.len())
        .flat_map(|s| (0..planners.len()).map(move |p| (s, p)))
        .collect();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, usize, Result<RunResult>)>> = Mutex::new(Vec::new());
    std::thread::scope(|sc| {
        for _ in 0..jobs.max(1) {
            sc.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(s, p)) = work.get(k) else {
                    break;
                };
                let r = run_one(&scns[s], planners[p], cfg, rt);
                bar.inc(1);
                if let Ok(mut v) = results.lock() {
                    v.push((s, p, r));
                }
            });
        }
    });
    let mut v = results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a worker thread panicked"))?;
    v.sort_by_key(|(s, p, _)| (*s, *p));
    v.into_iter().map(|(_, _, r)| r).collect()
}

/// Aggregates of one suite and planner.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Runs.
    pub n: usize,
    /// Reached.
    pub reached: usize,
    /// Collided.
    pub collided: usize,
    /// Trapped.
    pub trapped: usize,
    /// Timed out.
    pub timed_out: usize,
    /// Means over the reached runs: path ratio, total turn, |curvature|, |jerk|, time.
    pub ratio: f64,
    /// Mean total turning of reached runs, rad.
    pub turn: f64,
    /// Mean |curvature| of reached runs, rad/m.
    pub curvature: f64,
    /// Mean |jerk| of reached runs, m/s³.
    pub jerk: f64,
    /// Mean time of reached runs, s.
    pub time: f64,
    /// Mean BARN metric over all runs (NaN outside BARN).
    pub barn: f64,
    /// Mean step time over all runs, µs.
    pub step_us: f64,
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// Summarises `runs` (all of one suite and planner).
pub fn summarise(runs: &[&RunResult]) -> Summary {
    let ok: Vec<&&RunResult> = runs.iter().filter(|r| r.reached).collect();
    Summary {
        n: runs.len(),
        reached: ok.len(),
        collided: runs.iter().filter(|r| r.collided).count(),
        trapped: runs.iter().filter(|r| r.trapped).count(),
        timed_out: runs.iter().filter(|r| r.timed_out).count(),
        ratio: mean(ok.iter().filter_map(|r| r.path_ratio)),
        turn: mean(ok.iter().map(|r| r.total_turn_rad)),
        curvature: mean(ok.iter().map(|r| r.mean_abs_curvature)),
        jerk: mean(ok.iter().map(|r| r.mean_abs_jerk)),
        time: mean(ok.iter().map(|r| r.time_s)),
        barn: mean(runs.iter().filter_map(|r| r.barn_metric)),
        step_us: mean(runs.iter().map(|r| r.step_time_us)),
    }
}

fn f(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "–".into()
    }
}

/// The summary tables as Markdown: every run, then only the worlds every planner reached.
pub fn tables(results: &[RunResult], planners: &[Method]) -> String {
    let mut suites: Vec<&str> = Vec::new();
    for r in results {
        if !suites.contains(&r.suite.as_str()) {
            suites.push(&r.suite);
        }
    }
    let names: Vec<String> = planners.iter().map(Method::name).collect();
    let header = "| suite | planner | runs | success | collided | trapped | timeout | path ratio | total turn (rad) | mean abs curvature (rad/m) | mean abs jerk (m/s³) | time (s) | BARN metric | step (µs) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    let row = |suite: &str, planner: &str, s: &Summary| {
        format!(
            "| {suite} | {planner} | {} | {:.1} % | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            s.n,
            100.0 * s.reached as f64 / s.n.max(1) as f64,
            s.collided,
            s.trapped,
            s.timed_out,
            f(s.ratio, 3),
            f(s.turn, 2),
            f(s.curvature, 3),
            f(s.jerk, 2),
            f(s.time, 1),
            f(s.barn, 3),
            f(s.step_us, 1)
        )
    };
    let mut out =
        String::from("All runs (path ratio, turning, jerk and time over the reached runs):\n\n");
    out.push_str(header);
    for suite in &suites {
        for p in &names {
            let runs: Vec<&RunResult> = results
                .iter()
                .filter(|r| r.suite == *suite && r.planner == *p)
                .collect();
            if !runs.is_empty() {
                out.push_str(&row(suite, p, &summarise(&runs)));
            }
        }
    }
    out.push_str(
        "\nOnly the worlds that every planner reached (same worlds in every row of a suite):\n\n",
    );
    out.push_str(header);
    for suite in &suites {
        let worlds: Vec<&str> = {
            let mut w: Vec<&str> = Vec::new();
            for r in results.iter().filter(|r| r.suite == *suite) {
                if !w.contains(&r.world.as_str()) {
                    w.push(&r.world);
                }
            }
            w.into_iter()
                .filter(|w| {
                    names.iter().all(|p| {
                        results
                            .iter()
                            .any(|r| r.world == *w && r.planner == *p && r.reached)
                    })
                })
                .collect()
        };
        for p in &names {
            let runs: Vec<&RunResult> = results
                .iter()
                .filter(|r| {
                    r.suite == *suite && r.planner == *p && worlds.contains(&r.world.as_str())
                })
                .collect();
            if !runs.is_empty() {
                out.push_str(&row(suite, p, &summarise(&runs)));
            }
        }
    }
    out
}

fn csv_opt(x: Option<f64>) -> String {
    x.map(|v| v.to_string()).unwrap_or_default()
}

/// Writes the results to `out` (whose extension says the format: `.csv` or `.CSV`, else JSON lines), in
/// place of what it held.
fn write_results(out: &OutputFile, results: &[RunResult]) -> Result<()> {
    let path = out.path();
    let mut w = Vec::new();
    if path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
    {
        writeln!(w, "suite,world,planner,reached,collided,trapped,timed_out,time_s,path_length_m,optimal_length_m,path_ratio,min_clearance_m,total_turn_rad,mean_abs_curvature,mean_abs_jerk,steps,step_time_us,barn_ref_m,barn_metric,final_goal_distance_m")?;
        for r in results {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.suite,
                r.world,
                r.planner,
                r.reached,
                r.collided,
                r.trapped,
                r.timed_out,
                r.time_s,
                r.path_length_m,
                csv_opt(r.optimal_length_m),
                csv_opt(r.path_ratio),
                r.min_clearance_m,
                r.total_turn_rad,
                r.mean_abs_curvature,
                r.mean_abs_jerk,
                r.steps,
                r.step_time_us,
                csv_opt(r.barn_ref_m),
                csv_opt(r.barn_metric),
                r.final_goal_distance_m
            )?;
        }
    } else {
        for r in results {
            writeln!(w, "{}", serde_json::to_string(r)?)?;
        }
    }
    out.replace(&w)
}

const COLORS: [RGBColor; 4] = [
    RGBColor(220, 30, 30),
    RGBColor(30, 90, 220),
    RGBColor(20, 150, 60),
    RGBColor(150, 60, 180),
];

fn figures(
    dir: &Path,
    scns: &[Scenario],
    results: &[RunResult],
    planners: &[Method],
) -> Result<()> {
    let names: Vec<String> = planners.iter().map(Method::name).collect();
    // Trajectories: the traps, and the first two worlds of every other suite.
    let mut picked: Vec<&Scenario> = Vec::new();
    for suite in ["traps", "barn", "clutter", "movingai"] {
        let k = if suite == "traps" { 3 } else { 2 };
        picked.extend(scns.iter().filter(|s| s.suite == suite).take(k));
    }
    for scn in picked {
        let w = &scn.world;
        let series = names
            .iter()
            .enumerate()
            .filter_map(|(i, p)| {
                let r = results
                    .iter()
                    .find(|r| r.world == w.name && r.planner == *p)?;
                let verdict = if r.reached {
                    "reached"
                } else if r.collided {
                    "collided"
                } else if r.trapped {
                    "trapped"
                } else {
                    "timeout"
                };
                Some(plot::Series {
                    label: format!("{p} ({verdict}, {:.1} m)", r.path_length_m),
                    color: COLORS[i % COLORS.len()],
                    points: r.trajectory.clone(),
                    dots: None,
                })
            })
            .collect();
        plot::write(
            dir,
            &format!("traj_{}", w.name),
            &plot::Figure {
                title: format!("{}: trajectories of the planners", w.name),
                extent: w.map.extent(),
                raster: None,
                obstacles: plot::obstacle_cells(&w.map),
                contours: vec![],
                series,
                start: Some((w.start.x, w.start.y)),
                goal: Some(w.goal),
                marker_labels: ("start", "goal"),
            },
        )?;
    }
    let group = |pick: &dyn Fn(&RunResult) -> Option<f64>| -> Vec<plot::HistGroup> {
        names
            .iter()
            .enumerate()
            .map(|(i, p)| plot::HistGroup {
                label: p.to_string(),
                color: COLORS[i % COLORS.len()],
                values: results
                    .iter()
                    .filter(|r| r.planner == *p && r.reached)
                    .filter_map(pick)
                    .collect(),
            })
            .collect()
    };
    plot::write_histogram(
        dir,
        "hist_path_ratio",
        "Path length / optimum, reached runs, all suites",
        "path ratio",
        (0.9, 2.0),
        22,
        &group(&|r| r.path_ratio),
    )?;
    plot::write_histogram(
        dir,
        "hist_total_turn",
        "Total turning, reached runs, all suites",
        "total turn (rad)",
        (0.0, 40.0),
        20,
        &group(&|r| Some(r.total_turn_rad)),
    )?;
    Ok(())
}

/// The most worlds `--clutter` and `--movingai-cuts` make each: every world is built before the
/// runs start (1e8 clutter worlds filled memory before the first run).
pub const MAX_WORLDS: usize = 10_000;
/// The most worker threads `--jobs` starts.
pub const MAX_JOBS: usize = 1024;

/// A parser of a count in 0..=`max`.
fn count(max: usize) -> impl Fn(&str) -> Result<usize, String> + Clone {
    move |s| match s.parse::<usize>() {
        Ok(n) if n <= max => Ok(n),
        _ => Err(format!("must be a whole number from 0 to {max}")),
    }
}

/// `--jobs`: 1..=[`MAX_JOBS`].
fn jobs_count(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if (1..=MAX_JOBS).contains(&n) => Ok(n),
        _ => Err(format!("must be a whole number from 1 to {MAX_JOBS}")),
    }
}

/// Runs `robot bench`.
pub fn run(args: &BenchArgs) -> Result<ExitCode> {
    let (cfg, rt) = crate::load_all_at_rate(args.config.as_deref(), args.rate)?;
    let planners = parse_planners(&args.planners)?;
    if planners.is_empty() {
        bail!("--planners names no planner");
    }
    let scns = scenarios(args)?;
    if scns.is_empty() {
        bail!("--suites selects no world");
    }
    let total = (scns.len() * planners.len()) as u64;
    // No more threads than runs: the others would have nothing to do.
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, total.max(1) as usize);
    let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{spinner} runs {pos}/{len} [{bar:30}] {elapsed} (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // The output file and the figure folder before the runs: a path that cannot be written is
    // said at once, not after the runs, whose results it would lose. The file is opened, not
    // emptied: results of an earlier bench there stay until these replace them.
    let out = args
        .out
        .as_deref()
        .map(|p| OutputFile::open(p, "the results"))
        .transpose()?;
    if let Some(dir) = &args.plot {
        crate::plot::make_dir(dir)?;
    }
    let started = Instant::now();
    let results = run_all(&scns, &planners, &cfg, &rt, jobs, &bar)?;
    bar.finish_and_clear();
    if let Some(out) = &out {
        write_results(out, &results)?;
    }
    outln!("{}", tables(&results, &planners).trim_end());
    outln!(
        "\n{} runs on {jobs} threads in {:.1} s wall time",
        results.len(),
        started.elapsed().as_secs_f64()
    );
    if let Some(dir) = &args.plot {
        figures(dir, &scns, &results, &planners)?;
        outln!("figures: {}", dir.display());
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn empty_world(len_cells: usize) -> World {
        let (w, h) = (len_cells, 15);
        let mut g = Grid::new(w, h, false);
        for r in 0..h {
            for c in 0..w {
                if r == 0 || c == 0 || r == h - 1 || c == w - 1 {
                    *g.get_mut(r, c).unwrap() = true;
                }
            }
        }
        World {
            name: "empty".into(),
            map: KnownMap {
                blocked: g,
                placement: Placement {
                    cell_size: 0.2,
                    origin_x: 0.0,
                    origin_y: 0.0,
                },
            },
            start: Pose::new(1.1, 1.5, 0.0),
            goal: (9.1, 1.5),
            goal_radius: 0.2,
            time_limit_s: 60.0,
        }
    }

    #[test]
    fn the_optimum_of_a_straight_run_is_its_length_to_the_goal_disc() {
        let w = empty_world(50);
        let (full, cut) = optimal_length(&w, &Config::default(), 0.2).unwrap();
        assert!((full - 8.0).abs() < 1e-9, "{full}");
        assert!((cut - 7.8).abs() < 1e-9, "{cut}");
    }

    #[test]
    fn a_straight_run_in_an_empty_world_has_path_ratio_one() {
        let scn = Scenario {
            suite: "test",
            world: empty_world(50),
            barn_ref_m: None,
        };
        let methods = [
            Method::direct(PlannerKind::Fallback),
            Method::direct(PlannerKind::Paper),
            Method::direct(PlannerKind::Vff),
            Method {
                planner: PlannerKind::Fallback,
                mavlink: true,
            },
        ];
        for m in methods {
            let r = run_one(&scn, m, &Config::default(), &Default::default()).unwrap();
            let name = m.name();
            assert!(r.reached && !r.collided, "{name}: {r:?}");
            let ratio = r.path_ratio.unwrap();
            assert!((ratio - 1.0).abs() <= 0.02, "{name}: ratio {ratio}");
            // The window planners drive straight; VFF weaves a little between the walls 1.3 m
            // away on either side (their pushes do not cancel exactly as it moves).
            let turn_max = if m.planner == PlannerKind::Vff {
                0.6
            } else {
                0.05
            };
            assert!(
                r.total_turn_rad < turn_max,
                "{name}: turn {}",
                r.total_turn_rad
            );
            assert!(r.step_time_us > 0.0);
            assert!(r.barn_metric.is_none());
        }
    }

    #[test]
    fn planner_names_parse_with_and_without_the_runtime() {
        let m = parse_planners("paper, fallback+mavlink,vff").unwrap();
        let names: Vec<String> = m.iter().map(Method::name).collect();
        assert_eq!(names, ["paper", "fallback+mavlink", "vff"]);
        assert!(m[1].mavlink && m[1].planner == PlannerKind::Fallback);
        let e = parse_planners("fallback+serial").unwrap_err().to_string();
        assert!(e.contains("fallback+serial"), "{e}");
    }

    #[test]
    fn barn_metric_and_reference_length() {
        // L = 10 m: optimal time 5 s, clipped to [10, 40] s.
        assert_eq!(barn_metric(true, 5.0, 10.0), 0.5);
        assert_eq!(barn_metric(true, 20.0, 10.0), 0.25);
        assert_eq!(barn_metric(true, 80.0, 10.0), 0.125);
        assert_eq!(barn_metric(false, 20.0, 10.0), 0.0);
        let w = World::from_barn_arena("a", &vec![".".repeat(94); 30].join("\n")).unwrap();
        // A straight field path on the start–goal line: row 15.5 is x = −2.25.
        let l = barn_reference_length("15.5 0\n15.5 29\n", &w).unwrap();
        assert!((l - 10.0).abs() < 1e-9, "{l}");
        assert!(barn_reference_length("1 2 3\n", &w).is_err());
    }

    #[test]
    fn parallel_results_come_back_in_order() {
        let scns: Vec<Scenario> = (1..=3)
            .map(|seed| Scenario {
                suite: "clutter",
                world: World::clutter(seed).unwrap(),
                barn_ref_m: None,
            })
            .collect();
        let planners = [Method::direct(PlannerKind::Vff)];
        let bar = ProgressBar::hidden();
        let rt = robot::params::RuntimeParams::default();
        let a = run_all(&scns, &planners, &Config::default(), &rt, 2, &bar).unwrap();
        let b = run_all(&scns, &planners, &Config::default(), &rt, 1, &bar).unwrap();
        let key = |v: &[RunResult]| -> Vec<(String, u64, f64)> {
            v.iter()
                .map(|r| (r.world.clone(), r.steps, r.path_length_m))
                .collect()
        };
        assert_eq!(key(&a), key(&b));
        assert_eq!(a.len(), 3);
        assert!(tables(&a, &planners).contains("| clutter | vff | 3 |"));
    }
}
