//! `robot plan`: known-map planning (the paper's section 3) and the MovingAI benchmark mode.

use crate::maps::{load_map, parse_point};
use crate::plot;
use anyhow::{bail, Context, Result};
use models::costmap::fill_costs_known_map;
use models::dijkstra::{descend_path, path_length, CostGrid, Dijkstra};
use models::grid::KnownMap;
use models::mapfile::{parse_movingai_map, parse_scen};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `robot plan`.
#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// Map file (MovingAI .map or map_server .yaml), or a built-in world's name (paper,
    /// u-trap, corridor, clutter), whose start and goal are then the defaults.
    #[arg(long)]
    map: PathBuf,
    /// Start position X,Y in metres (world frame).
    // A value may start with a minus sign: `--start -2.25,3.0` (BARN's starts are negative).
    #[arg(long, allow_hyphen_values = true)]
    start: Option<String>,
    /// Goal position X,Y in metres (world frame).
    // A value may start with a minus sign: `--goal -2.25,3.0` (BARN's starts are negative).
    #[arg(long, allow_hyphen_values = true)]
    goal: Option<String>,
    /// MovingAI scenario file: plan every row and print CSV (in cells, with octile costs: no
    /// figures, no configuration).
    #[arg(long, conflicts_with_all = ["start", "goal", "plot", "config"])]
    scen: Option<PathBuf>,
    /// Octile costs (1 per straight move, √2 per diagonal, no bells); required with --scen.
    #[arg(long)]
    octile: bool,
    /// Cell size in metres of a MovingAI map (default 0.2; the other maps have their own; a
    /// scenario plans in cells).
    // A negative value reaches the check that says the size must be positive.
    #[arg(long, conflicts_with = "scen", allow_hyphen_values = true)]
    cell_size: Option<f64>,
    /// Configuration file (cost map parameters and robot radius; not with --scen).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Write the cost map, the potential surface and its contour lines with the path here (not
    /// with --scen).
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// Runs `robot plan`.
pub fn run(args: &PlanArgs) -> Result<ExitCode> {
    let cell_size = crate::maps::cell_size_for(&args.map.to_string_lossy(), args.cell_size)?;
    if let Some(scen) = &args.scen {
        if !args.octile {
            bail!("--scen plans with MovingAI's octile costs: add --octile");
        }
        return run_scen(args, scen);
    }
    let builtin = args
        .map
        .to_str()
        .filter(|n| models::plant::world::BUILTIN_WORLDS.contains(n))
        .map(|n| models::plant::world::World::builtin(n, 1))
        .transpose()?;
    let point =
        |arg: &Option<String>, what: &str, default: Option<(f64, f64)>| -> Result<Vec<f64>> {
            match (arg, default) {
                (Some(s), _) => {
                    let v = parse_point(s, what)?;
                    if v.len() != 2 {
                        bail!("{what} takes X,Y (got {s:?})");
                    }
                    Ok(v)
                }
                (None, Some(d)) => Ok(vec![d.0, d.1]),
                (None, None) => {
                    bail!("robot plan needs --start X,Y and --goal X,Y (or --scen FILE --octile)")
                }
            }
        };
    let start = point(
        &args.start,
        "--start",
        builtin.as_ref().map(|w| (w.start.x, w.start.y)),
    )?;
    let goal = point(&args.goal, "--goal", builtin.as_ref().map(|w| w.goal))?;
    let map = match builtin {
        Some(w) => w.map,
        None => load_map(&args.map, cell_size)?,
    };
    let cfg = crate::load_config(args.config.as_deref())?;
    let costs = if args.octile {
        map.blocked
            .data()
            .iter()
            .map(|&b| if b { f64::INFINITY } else { 1.0 })
            .collect()
    } else {
        fill_costs_known_map(&map, &cfg.cost_params()).context("building the cost map")?
    };
    let (w, h) = (map.blocked.width(), map.blocked.height());
    let grid = CostGrid::new(w, h, costs.clone()).context("building the cost map")?;
    let cell = |p: &[f64], what: &str| -> Result<usize> {
        let (r, c) = map.cell_of(p[0], p[1]).with_context(|| {
            let (x0, y0, x1, y1) = map.extent();
            format!(
                "{what} ({}, {}) is outside the map (x in [{x0}, {x1}), y in [{y0}, {y1}))",
                p[0], p[1]
            )
        })?;
        let idx = map.blocked.idx(r, c);
        if !grid.is_traversable(idx) {
            bail!(
                "{what} ({}, {}) is {} (cell row {r}, column {c})",
                p[0],
                p[1],
                if map.blocked.data()[idx] {
                    "inside an obstacle"
                } else {
                    "too close to an obstacle for the robot radius"
                }
            );
        }
        Ok(idx)
    };
    let si = cell(&start, "start")?;
    let gi = cell(&goal, "goal")?;
    if let Some(dir) = &args.plot {
        crate::plot::make_dir(dir)?;
    }
    let mut dij = Dijkstra::new();
    let (mut va, mut vb) = (Vec::new(), Vec::new());
    dij.potential(&grid, si, &mut va)?;
    dij.potential(&grid, gi, &mut vb)?;
    if !va[gi].is_finite() {
        outln!("no path: the goal cannot be reached from the start");
        return Ok(ExitCode::from(1));
    }
    let path = descend_path(&grid, &vb, si).context("following the potential")?;
    let cells = path_length(&grid, &path).context("measuring the path")?;
    let s = map.placement.cell_size;
    outln!(
        "path length: {:.4} m ({:.4} cells, {} nodes)",
        cells * s,
        cells,
        path.len()
    );
    outln!("path cost: {:.4}", va[gi]);
    if let Some(dir) = &args.plot {
        plan_figures(dir, &map, &costs, &va, &vb, &path)?;
        outln!("figures: {}", dir.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn run_scen(args: &PlanArgs, scen: &Path) -> Result<ExitCode> {
    let text = crate::maps::read_text(&args.map, "map file", crate::maps::MAX_MAP_BYTES)?;
    let map = parse_movingai_map(&text, 1.0)
        .with_context(|| format!("in map file {}", args.map.display()))?;
    let stext = crate::maps::read_text(scen, "scenario file", crate::maps::MAX_MAP_BYTES)?;
    let rows =
        parse_scen(&stext).with_context(|| format!("in scenario file {}", scen.display()))?;
    let grid = CostGrid::from_blocked(&map.blocked, 1.0)?;
    let (w, h) = (map.blocked.width(), map.blocked.height());
    let mut dij = Dijkstra::new();
    let mut pot = Vec::new();
    let mut bad = Vec::new();
    outln!("index,start_x,start_y,goal_x,goal_y,expected,length");
    for (i, r) in rows.iter().enumerate() {
        if (r.map_width, r.map_height) != (w, h) {
            bail!(
                "{} line {}: the scenario is for a {}x{} map, but {} is {w}x{h}",
                scen.display(),
                r.line,
                r.map_width,
                r.map_height,
                args.map.display()
            );
        }
        if r.start_x >= w || r.goal_x >= w || r.start_y >= h || r.goal_y >= h {
            bail!(
                "{} line {}: a cell lies outside the {w}x{h} map",
                scen.display(),
                r.line
            );
        }
        let s = r.start_y * w + r.start_x;
        let g = r.goal_y * w + r.goal_x;
        let len = dij.potential_until(&grid, s, g, &mut pot)?;
        if !r.matches(len) {
            bad.push((i, r.line));
        }
        outln!(
            "{i},{},{},{},{},{:.8},{:.8}",
            r.start_x,
            r.start_y,
            r.goal_x,
            r.goal_y,
            r.optimal_length,
            len
        );
    }
    if !bad.is_empty() {
        // Which ones: their index in the CSV and their line in the file, the first ten.
        let mut which: Vec<String> = bad
            .iter()
            .take(10)
            .map(|(i, line)| format!("{i} (line {line})"))
            .collect();
        if bad.len() > 10 {
            which.push(format!("and {} more", bad.len() - 10));
        }
        errln!(
            "{} of {} scenarios differ from the expected length (by more than 1e-6 relative and half a unit of its last printed decimal, if it has one): index {}",
            bad.len(),
            rows.len(),
            which.join(", ")
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

fn plan_figures(
    dir: &std::path::Path,
    map: &KnownMap,
    costs: &[f64],
    va: &[f64],
    vb: &[f64],
    path: &[usize],
) -> Result<()> {
    let (w, h) = (map.blocked.width(), map.blocked.height());
    let extent = map.extent();
    let pts: Vec<(f64, f64)> = path
        .iter()
        .map(|&i| map.cell_center(i / w, i % w))
        .collect();
    let v: Vec<f64> = va.iter().zip(vb).map(|(a, b)| a + b).collect();
    let path_series = || plot::Series {
        label: "minimum-cost path".into(),
        color: plotters::style::RGBColor(230, 30, 30),
        points: pts.clone(),
        dots: None,
    };
    let (start, goal) = (pts.first().copied(), pts.last().copied());
    plot::write(
        dir,
        "costmap",
        &plot::Figure {
            title: "Cost map with Gaussian bells on the obstacles".into(),
            extent,
            raster: Some(plot::Raster {
                width: w,
                height: h,
                values: costs,
                label: "cost",
            }),
            obstacles: vec![],
            contours: vec![],
            series: vec![],
            start,
            goal,
            marker_labels: ("start", "goal"),
        },
    )?;
    plot::write(
        dir,
        "potential",
        &plot::Figure {
            title: "Potential surface V = VA + VB".into(),
            extent,
            raster: Some(plot::Raster {
                width: w,
                height: h,
                values: &v,
                label: "potential",
            }),
            obstacles: vec![],
            contours: vec![],
            series: vec![path_series()],
            start,
            goal,
            marker_labels: ("start", "goal"),
        },
    )?;
    plot::write(
        dir,
        "contours",
        &plot::Figure {
            title: "Contour lines of VA and the optimum trajectory".into(),
            extent,
            raster: None,
            obstacles: plot::obstacle_cells(map),
            contours: plot::contours(w, h, va, extent, 24),
            series: vec![path_series()],
            start,
            goal,
            marker_labels: ("start", "goal"),
        },
    )?;
    Ok(())
}
