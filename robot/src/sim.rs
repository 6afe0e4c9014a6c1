//! `robot sim`: the navigator driving the simulated AGV through a world it does not know.

use crate::maps::{load_world, parse_point};
use crate::plot;
use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use models::config::{Config, PlannerKind};
use models::costmap::CostKernel;
use models::geom::Pose;
use models::plant::PlantConfig;
use models::sim::{SimParams, StepRecord};
use models::text::Num;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// The longest simulated run, s (a day): `--time-limit` and a BARN arena's own limit.
pub use models::worldfile::MAX_TIME_LIMIT_S;

/// Arguments of `robot sim`.
#[derive(clap::Args, Debug)]
pub struct SimArgs {
    /// A built-in world (paper, u-trap, corridor, clutter, narrow-gap) or a world file (BARN arena .txt,
    /// MovingAI .map, map_server .yaml).
    #[arg(long, default_value = "paper")]
    world: String,
    /// Start pose X,Y[,THETA] in metres and radians (default: the world's).
    // A value may start with a minus sign: `--start -2.25,3.0` (BARN's starts are negative).
    #[arg(long, allow_hyphen_values = true)]
    start: Option<String>,
    /// Goal X,Y in metres (default: the world's).
    // A value may start with a minus sign: `--goal -2.25,3.0` (BARN's starts are negative).
    #[arg(long, allow_hyphen_values = true)]
    goal: Option<String>,
    /// Planner: `fallback` (default: the paper's window plus whole-map planning in cul-de-sacs)
    /// `paper` (the window only, as published) or `vff` (the Virtual Force Field baseline).
    #[arg(long)]
    planner: Option<String>,
    /// Configuration file (TOML); `--planner` overrides its planner.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seed of the `clutter` world and of the sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulate sensor noise: encoder drift and slip, sonar range noise and dropouts.
    #[arg(long)]
    noise: bool,
    /// Control rate in Hz (default: the configuration's `[runtime] control_rate_hz`, 50 unless
    /// the file says otherwise).
    #[arg(long, value_parser = robot::args::rate_hz)]
    rate: Option<f64>,
    /// Time limit in seconds (default: the world's).
    #[arg(long)]
    time_limit: Option<f64>,
    /// Cap the average wheel speed at this many m/s from the start, as a ground station's change
    /// of speed (DO_CHANGE_SPEED) caps the robot (not with --ground: there the station sets it).
    #[arg(long, value_parser = robot::args::speed, conflicts_with = "ground")]
    speed_limit: Option<f64>,
    /// Cell size in metres of a MovingAI world (default 0.2; the other worlds have their own).
    // A negative value reaches the check that says the size must be positive.
    #[arg(long, allow_hyphen_values = true)]
    cell_size: Option<f64>,
    /// Print one JSON object with the outcome instead of the summary.
    #[arg(long)]
    json: bool,
    /// Write the figures (trajectory with echoes and cost contours, final cost map) here (not
    /// with --ground).
    #[arg(long, conflicts_with = "ground")]
    plot: Option<PathBuf>,
    /// Also write the potential surface of the window at this step (with --plot).
    #[arg(long, requires = "plot")]
    plot_step: Option<u64>,
    /// Write a CSV log of every control step here (not with --ground).
    #[arg(long, conflicts_with = "ground")]
    log: Option<PathBuf>,
    /// Write the map the sonar built, when the run ends, as a map_server map: its YAML here
    /// (NAME.yaml) and its image beside it (NAME.pgm), which `robot plan --map` and `robot sim
    /// --world` read back.
    #[arg(long)]
    save_map: Option<PathBuf>,
    /// Run the navigator and the plant directly, without the robot's runtime and the MAVLink
    /// codec between them (the core loop that the FMU and the scenario benchmark run).
    #[arg(long, conflicts_with = "ground")]
    direct: bool,
    /// Run the robot runtime against the virtual board through the MAVLink codec, in real
    /// time, with this ground link (udpout:127.0.0.1:14550, ...): goals come from the ground.
    #[arg(long)]
    ground: Option<String>,
    /// Signing key file for the ground link (with --ground).
    #[arg(long, requires = "ground")]
    signing_key: Option<PathBuf>,
}

/// The plant that matches a navigator configuration: same geometry, same sonar ring.
pub fn plant_for(cfg: &Config, noise: bool, seed: u64) -> PlantConfig {
    let mut p = models::sim::plant_for(cfg);
    p.noise.seed = seed;
    if noise {
        p.noise = models::plant::NoiseParams::typical(seed);
    }
    p
}

/// Runs `robot sim`.
pub fn run(args: &SimArgs) -> Result<ExitCode> {
    let (mut cfg, rt) = crate::load_all_at_rate(args.config.as_deref(), args.rate)?;
    if let Some(p) = &args.planner {
        cfg.planner = match PlannerKind::from_name(p) {
            Some(planner) => planner,
            None => bail!("--planner {p:?} is not a planner: use fallback, paper or vff"),
        };
    }
    let cell_size = crate::maps::cell_size_for(&args.world, args.cell_size)?;
    if let Some(t) = args.time_limit {
        if !robot::args::within(t, MAX_TIME_LIMIT_S) {
            bail!(
                "--time-limit must be in (0, {MAX_TIME_LIMIT_S}] s (got {})",
                Num(t)
            );
        }
    }
    // A map file (MovingAI or map_server) holds no start or goal, unlike the built-in worlds
    // and the BARN arenas: both must be given (the map's centre for both was a run that
    // "reached the goal" at once).
    let map_file = !models::plant::world::BUILTIN_WORLDS.contains(&args.world.as_str())
        && std::path::Path::new(&args.world).exists()
        && models::worldfile::Kind::of(std::path::Path::new(&args.world))
            != Some(models::worldfile::Kind::BarnArena);
    if map_file && (args.start.is_none() || args.goal.is_none()) {
        bail!(
            "world {:?} is a map file, with no start or goal of its own: give --start X,Y and --goal X,Y",
            args.world
        );
    }
    let mut world = load_world(&args.world, args.seed, cell_size)?;
    if let Some(s) = &args.start {
        let v = parse_point(s, "--start")?;
        if !(2..=3).contains(&v.len()) {
            bail!("--start takes X,Y or X,Y,THETA (got {s:?})");
        }
        world.start = Pose::new(v[0], v[1], v.get(2).copied().unwrap_or(world.start.theta));
    }
    if let Some(g) = &args.goal {
        let v = parse_point(g, "--goal")?;
        if v.len() != 2 {
            bail!("--goal takes X,Y (got {g:?})");
        }
        world.goal = (v[0], v[1]);
    }
    // A world's success radius widens the navigator's goal tolerance, as in `robot bench`
    // (1 m on BARN arenas, BARN's rule; the others say 0.2 m, the default tolerance).
    cfg.goal.tolerance = cfg.goal.tolerance.max(world.goal_radius);
    // The map's files before the run, so that a path that cannot be written is said at once.
    let map_out = args
        .save_map
        .as_deref()
        .map(|p| crate::maps::map_output(p, &cfg))
        .transpose()?;
    // The log's file too; an earlier log stays until this run's is whole.
    let log_out = args
        .log
        .as_deref()
        .map(|p| robot::files::OutputFile::open(p, "the log"))
        .transpose()?;
    if let (Some(log), Some(map)) = (&log_out, &map_out) {
        if map.holds(log) {
            bail!(
                "cannot write the log to {}: the map is written there too",
                log.path().display()
            );
        }
    }
    if let Some(ground) = &args.ground {
        return crate::mav::sim_ground(crate::mav::SimGround {
            world: &world,
            cfg,
            rt,
            ground: ground.clone(),
            key: args.signing_key.clone(),
            noise: args.noise,
            seed: args.seed,
            duration: args.time_limit,
            json: args.json,
            map_out,
        });
    }
    // The figure folder before the run, so that one that cannot be made is said at once.
    if let Some(dir) = &args.plot {
        crate::plot::make_dir(dir)?;
    }
    let plant = plant_for(&cfg, args.noise, args.seed);
    let params = SimParams {
        control_rate_hz: rt.control_rate_hz,
        time_limit_s: args.time_limit,
        speed_limit: args.speed_limit,
    };
    let limit = params.time_limit_s.unwrap_or(world.time_limit_s);

    let mut log = match &log_out {
        Some(out) => {
            let mut w = out.begin()?;
            writeln!(w, "t,true_x,true_y,true_theta,x,y,theta,wheel_left,wheel_right,phi,delta_omega,speed,local_goal_x,local_goal_y,state,fallback")
                .map_err(|e| out.write_error(e))?;
            Some(w)
        }
        None => None,
    };
    let bar = if args.json {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::with_draw_target(
            Some((limit * 10.0).ceil() as u64),
            ProgressDrawTarget::stderr(),
        );
        b.set_style(
            ProgressStyle::with_template("{spinner} simulated {msg} [{bar:30}] {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };
    let want_plot = args.plot.is_some();
    let mut traj = Vec::new();
    let mut believed = Vec::new();
    let mut echoes = Vec::new();
    let mut log_err: Option<std::io::Error> = None;
    let mut window_capture: Option<WindowCapture> = None;
    let plot_step = args.plot_step;
    let cfg_for_plot = cfg.clone();
    let params_rate = params.control_rate_hz;
    let on_step = |rec: &StepRecord<'_>| {
        let tenth = (rec.t * 10.0) as u64;
        if tenth != bar.position() {
            bar.set_position(tenth);
            bar.set_message(format!("{:6.1} s", rec.t));
        }
        if let Some(w) = log.as_mut() {
            let p = rec.true_pose;
            let b = rec.believed_pose;
            let n = &rec.nav;
            if let Err(e) = writeln!(
                w,
                "{:.3},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                rec.t,
                p.x,
                p.y,
                p.theta,
                b.x,
                b.y,
                b.theta,
                n.left,
                n.right,
                n.phi,
                n.delta_omega,
                n.speed,
                n.local_goal.map_or(f64::NAN, |g| g.0),
                n.local_goal.map_or(f64::NAN, |g| g.1),
                state_name(n.state),
                n.fallback as u8
            ) {
                log_err.get_or_insert(e);
            }
        }
        if want_plot {
            traj.push((rec.true_pose.x, rec.true_pose.y));
            believed.push((rec.believed_pose.x, rec.believed_pose.y));
            // Echoes: readings below max range, placed along the beam axis.
            for (m, &r) in cfg_for_plot.sonar.mounts.iter().zip(rec.ranges) {
                if r.is_finite()
                    && r < cfg_for_plot.sonar.max_range
                    && r >= cfg_for_plot.sonar.min_range
                {
                    let (ox, oy) = rec.believed_pose.transform_point(m.x, m.y);
                    let a = rec.believed_pose.theta + m.angle;
                    echoes.push((
                        ox + r * models::fmath::cos(a),
                        oy + r * models::fmath::sin(a),
                    ));
                }
            }
        }
        if want_plot
            && window_capture.is_none()
            && plot_step.is_none_or(|k| (rec.t * params_rate).round() as u64 >= k)
        {
            if let Some((rect, v)) = rec.navigator.last_window() {
                window_capture = Some((rect, v.to_vec(), rec.believed_pose, rec.nav.local_goal));
            }
        }
    };
    let (outcome, nav) = if args.direct {
        models::sim::run(&world, &cfg, &plant, &params, on_step)?
    } else {
        let limits = (params.time_limit_s, params.speed_limit);
        robot::simloop::run(&world, &cfg, &rt, &plant, limits, on_step)?
    };
    bar.finish_and_clear();
    if let (Some(e), Some(out)) = (log_err, &log_out) {
        // Dropped uncommitted: the new log is taken away, an earlier one stays.
        drop(log);
        return Err(out.write_error(e));
    }
    if let Some(w) = log {
        w.commit()?;
    }
    if args.json {
        /// The outcome and the loop that ran it.
        #[derive(serde::Serialize)]
        struct Report<'a> {
            #[serde(flatten)]
            outcome: &'a models::sim::SimOutcome,
            link: &'a str,
        }
        let link = if args.direct { "direct" } else { "mavlink" };
        let report = Report {
            outcome: &outcome,
            link,
        };
        outln!("{}", serde_json::to_string(&report)?);
    } else {
        let verdict = verdict(&outcome);
        let link = if args.direct {
            "navigator and plant directly"
        } else {
            "robot runtime and virtual board over MAVLink"
        };
        outln!(
            "world {} ({link}): {verdict} after {:.2} s ({} steps)",
            outcome.world,
            outcome.time_s,
            outcome.steps
        );
        outln!("{}", measures(&outcome));
    }
    if let Some(out) = map_out {
        crate::maps::save_map(&out, nav.map(), args.json)?;
    }
    if let Some(dir) = &args.plot {
        sim_figures(
            dir,
            &world,
            &nav,
            &traj,
            &believed,
            &echoes,
            window_capture.as_ref(),
        )?;
        if !args.json {
            outln!("figures: {}", dir.display());
        }
        if let (None, Some(k)) = (&window_capture, args.plot_step) {
            errln!(
                "robot: --plot-step {k} is past the run's {} steps: no window_potential figure",
                outcome.steps
            );
        }
    }
    Ok(if outcome.reached {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// How a run ended, for the summary line.
pub fn verdict(outcome: &models::sim::SimOutcome) -> String {
    if outcome.reached {
        "reached the goal".to_string()
    } else if outcome.collided {
        "collided".to_string()
    } else if outcome.trapped {
        format!(
            "trapped ({})",
            outcome.trap_reason.as_deref().unwrap_or("?")
        )
    } else {
        "time limit passed".to_string()
    }
}

/// The measures of a run, for the summary's second line.
pub fn measures(outcome: &models::sim::SimOutcome) -> String {
    format!(
        "path {:.2} m, min clearance {:.3} m, total turn {:.2} rad, odometry error {:.3} m",
        outcome.path_length_m,
        outcome.min_clearance_m,
        outcome.total_turn_rad,
        outcome.final_odometry_error_m
    )
}

/// The window, its potential, the robot's pose and the local goal at the plotted step.
type WindowCapture = (models::grid::CellRect, Vec<f64>, Pose, Option<(f64, f64)>);

/// The short name of a navigator state, as in the log.
pub fn state_name(s: models::navigator::NavState) -> &'static str {
    use models::navigator::NavState::*;
    match s {
        Idle => "idle",
        Navigating => "navigating",
        Reached => "reached",
        Trapped(r) => models::sim::trap_name(r),
    }
}

fn sim_figures(
    dir: &std::path::Path,
    world: &models::plant::world::World,
    nav: &models::navigator::Navigator,
    traj: &[(f64, f64)],
    believed: &[(f64, f64)],
    echoes: &[(f64, f64)],
    window: Option<&WindowCapture>,
) -> Result<()> {
    use plotters::style::RGBColor;
    let cfg = nav.config();
    let map = &world.map;
    let extent = map.extent();
    let s = cfg.grid.cell_size;
    // The cost map the robot built from its sonar, over the world's extent.
    let kernel = CostKernel::new(&cfg.cost_params(), s).context("cost kernel")?;
    let (x0, y0, x1, y1) = extent;
    let rect = models::grid::CellRect {
        ix0: (x0 / s).floor() as i64,
        iy0: (y0 / s).floor() as i64,
        width: (((x1 - x0) / s).ceil() as usize).max(1),
        height: (((y1 - y0) / s).ceil() as usize).max(1),
    };
    let occ = nav.map();
    let mut costs = Vec::new();
    kernel.fill_costs(rect, |ix, iy| occ.is_obstacle(ix, iy), &mut costs);
    let top_down = flip_rows(
        &costs,
        rect.width,
        rect.height,
        cfg.cost.ck + cfg.cost.bell_amplitude,
    );
    let cext = rect_extent(&rect, s);
    let start = Some((world.start.x, world.start.y));
    let goal = Some(world.goal);
    plot::write(
        dir,
        "trajectory",
        &plot::Figure {
            title: format!("{}: trajectory, sonar echoes and cost contours", world.name),
            extent,
            raster: None,
            obstacles: plot::obstacle_cells(map),
            contours: plot::contours(rect.width, rect.height, &top_down, cext, 5),
            series: vec![
                plot::Series {
                    label: "sonar echoes".into(),
                    color: RGBColor(0, 0, 0),
                    points: thin(echoes, 5000),
                    dots: Some(1),
                },
                plot::Series {
                    label: "trajectory (true)".into(),
                    color: RGBColor(220, 30, 30),
                    points: traj.to_vec(),
                    dots: None,
                },
                plot::Series {
                    label: "trajectory (dead reckoning)".into(),
                    color: RGBColor(30, 90, 220),
                    points: believed.to_vec(),
                    dots: None,
                },
            ],
            start,
            goal,
            marker_labels: ("start", "goal"),
        },
    )?;
    plot::write(
        dir,
        "costmap",
        &plot::Figure {
            title: format!("{}: final cost map from the sonar", world.name),
            extent: cext,
            raster: Some(plot::Raster {
                width: rect.width,
                height: rect.height,
                values: &top_down,
                label: "cost",
            }),
            obstacles: vec![],
            contours: vec![],
            series: vec![plot::Series {
                label: "trajectory".into(),
                color: RGBColor(255, 255, 255),
                points: traj.to_vec(),
                dots: None,
            }],
            start,
            goal,
            marker_labels: ("start", "goal"),
        },
    )?;
    if let Some((wrect, v, pose, local_goal)) = window {
        let top = flip_rows(v, wrect.width, wrect.height, f64::INFINITY);
        let wext = rect_extent(wrect, s);
        plot::write(
            dir,
            "window_potential",
            &plot::Figure {
                title: "Window potential V = VA + VB (black: not traversable)".into(),
                extent: wext,
                raster: Some(plot::Raster {
                    width: wrect.width,
                    height: wrect.height,
                    values: &top,
                    label: "potential",
                }),
                obstacles: vec![],
                contours: plot::contours(wrect.width, wrect.height, &top, wext, 10),
                series: vec![],
                start: Some((pose.x, pose.y)),
                goal: *local_goal,
                marker_labels: ("robot", "local goal"),
            },
        )?;
    }
    Ok(())
}

/// A buffer laid over a `CellRect` (row 0 at the bottom) as rows from the top; non-finite cells
/// become `non_finite`.
fn flip_rows(v: &[f64], width: usize, height: usize, non_finite: f64) -> Vec<f64> {
    let mut out = vec![0.0; v.len()];
    for r in 0..height {
        for c in 0..width {
            let x = v[r * width + c];
            out[(height - 1 - r) * width + c] = if x.is_finite() { x } else { non_finite };
        }
    }
    out
}

fn rect_extent(rect: &models::grid::CellRect, s: f64) -> (f64, f64, f64, f64) {
    (
        rect.ix0 as f64 * s,
        rect.iy0 as f64 * s,
        (rect.ix0 + rect.width as i64) as f64 * s,
        (rect.iy0 + rect.height as i64) as f64 * s,
    )
}

fn thin(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max {
        return points.to_vec();
    }
    let step = points.len().div_ceil(max);
    points.iter().step_by(step).copied().collect()
}
