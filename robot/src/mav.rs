//! `robot run` (the AGV on its serial board and ground link) and `robot board` (the virtual
//! board on a pseudo-terminal), and the `--ground` mode of `robot sim`.

use anyhow::{bail, Context, Result};
use robot::board::VirtualBoard;
use robot::codec::SigningKey;
use robot::conn::Conn;
use robot::params::RuntimeParams;
use robot::runtime::{run_board, BoardSource, MapSaves, RunOptions};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `robot run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The board's serial port: serial:PATH:BAUD.
    #[arg(long)]
    board: String,
    /// The ground link: udpin:ADDR, udpout:ADDR, tcpin:ADDR, tcpout:ADDR or serial:PATH:BAUD.
    #[arg(long, default_value = "udpout:127.0.0.1:14550")]
    ground: String,
    /// Configuration file (TOML, with an optional [runtime] table).
    #[arg(long)]
    config: Option<PathBuf>,
    /// MAVLink 2 signing key file for the ground link (64 hex digits, or a passphrase).
    #[arg(long)]
    signing_key: Option<PathBuf>,
    /// Log every frame both ways to this .tlog file.
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// Stop after this many seconds (default: run until interrupted).
    #[arg(long, value_parser = robot::args::seconds)]
    duration: Option<f64>,
    /// Write the map the sonar built as a map_server map, when the run ends (Ctrl-C, SIGTERM,
    /// --duration) and every --save-map-every seconds while it runs: its YAML here (NAME.yaml)
    /// and its image beside it (NAME.pgm).
    #[arg(long)]
    save_map: Option<PathBuf>,
    /// With --save-map, write the map every this many seconds while the robot runs too, so
    /// that a power cut loses at most that much of it (0: only when the run ends).
    #[arg(long, default_value_t = 30.0, value_parser = robot::args::seconds_or_zero, requires = "save_map")]
    save_map_every: f64,
}

/// Arguments of `robot board`.
#[derive(clap::Args, Debug)]
pub struct BoardArgs {
    /// Expose the board on a new pseudo-terminal and print its path.
    #[arg(long)]
    pty: bool,
    /// A built-in world or a world file.
    #[arg(long, default_value = "paper")]
    world: String,
    /// Seed of the world and the sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulate sensor noise.
    #[arg(long)]
    noise: bool,
    /// Configuration file (robot geometry and sonar layout).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Board cycle rate, Hz.
    #[arg(long, default_value_t = 50.0, value_parser = robot::args::rate_hz)]
    rate: f64,
    /// Stop after this many seconds.
    #[arg(long, value_parser = robot::args::seconds)]
    duration: Option<f64>,
}

/// Reads a key file; warns when others may read it.
pub fn load_key(path: &Path) -> Result<SigningKey> {
    let text = crate::maps::read_text(path, "signing key file", crate::maps::MAX_CONFIG_BYTES)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        if let Ok(m) = std::fs::metadata(path) {
            if m.permissions().mode() & 0o077 != 0 {
                errln!(
                    "warning: signing key file {} is readable by others (chmod 600 it)",
                    path.display()
                );
            }
        }
    }
    SigningKey::from_text(&text)
        .with_context(|| format!("signing key file {} is empty", path.display()))
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

/// Runs `robot run`.
pub fn run(args: &RunArgs) -> Result<ExitCode> {
    let (cfg, rt) = crate::load_all(args.config.as_deref())?;
    let board: Conn = args.board.parse().map_err(anyhow::Error::msg)?;
    if !matches!(board, Conn::Serial(..)) {
        bail!("--board takes serial:PATH:BAUD (got {:?})", args.board);
    }
    let ground: Conn = args.ground.parse().map_err(anyhow::Error::msg)?;
    let key = args.signing_key.as_deref().map(load_key).transpose()?;
    // The map's files before the run, so that a path that cannot be written is said at once.
    let map_out = args
        .save_map
        .as_deref()
        .map(|p| crate::maps::map_output(p, &cfg))
        .transpose()?;
    let map_out = map_out.map(std::sync::Arc::new);
    let map_saves = map_out
        .as_ref()
        .filter(|_| args.save_map_every > 0.0)
        .map(|out| MapSaves {
            sink: out.clone(),
            every_s: args.save_map_every,
        });
    let s = runtime()?.block_on(robot::runtime::run(RunOptions {
        cfg,
        rt,
        board: BoardSource::Conn(board),
        ground,
        key,
        tlog: args.tlog.clone(),
        duration: args.duration,
        keep_map: map_out.is_some(),
        map_saves,
    }))?;
    let v1 = if s.v1_frames > 0 {
        format!(", {} MAVLink 1 frames not taken", s.v1_frames)
    } else {
        String::new()
    };
    errln!(
        "robot: {} control steps, {} bad frames, {} refused ground frames, board reopened {} times{v1}",
        s.steps,
        s.bad_frames,
        s.refused,
        s.reopens
    );
    if let (Some(out), Some(map)) = (&map_out, &s.map) {
        crate::maps::save_map(out, map, false)?;
    }
    Ok(ExitCode::SUCCESS)
}

fn make_board(
    world: &models::plant::world::World,
    cfg: &models::config::Config,
    noise: bool,
    seed: u64,
    rate: f64,
) -> Result<VirtualBoard> {
    let pc = crate::sim::plant_for(cfg, noise, seed);
    let plant = models::plant::Plant::in_world(pc, world).context("plant")?;
    Ok(VirtualBoard::new(plant, rate, 0.0))
}

/// Runs `robot board`.
pub fn board(args: &BoardArgs) -> Result<ExitCode> {
    if !args.pty {
        bail!("robot board needs --pty (the board is exposed on a pseudo-terminal)");
    }
    let (cfg, _) = crate::load_all(args.config.as_deref())?;
    let world = crate::maps::load_world(&args.world, args.seed, 0.2)?;
    let b = make_board(&world, &cfg, args.noise, args.seed, args.rate)?;
    let rt = runtime()?;
    let end = rt.block_on(async {
        let pty = robot::pty::PtyMaster::open().context("cannot open a pseudo-terminal")?;
        outln!("{}", pty.path());
        run_board(b, pty, args.duration).await
    })?;
    let p = end.plant().true_pose();
    errln!(
        "board: {} cycles, true pose {:.3} {:.3} {:.3}, collided {}",
        end.cycles(),
        p.x,
        p.y,
        p.theta,
        end.plant().collided()
    );
    Ok(ExitCode::SUCCESS)
}

/// `robot sim --ground CONN`: the runtime and the virtual board in one process, joined by an
/// in-memory byte stream through the MAVLink codec, in real time; goals come from the ground.
pub struct SimGround<'a> {
    /// The world.
    pub world: &'a models::plant::world::World,
    /// Navigator configuration.
    pub cfg: models::config::Config,
    /// Runtime settings.
    pub rt: RuntimeParams,
    /// Ground link.
    pub ground: String,
    /// Signing key file.
    pub key: Option<PathBuf>,
    /// Noise and seed of the plant.
    pub noise: bool,
    /// Seed.
    pub seed: u64,
    /// Stop after this many seconds.
    pub duration: Option<f64>,
    /// Print JSON instead of a summary.
    pub json: bool,
    /// Where to write the map the sonar built, when the run ends.
    pub map_out: Option<crate::maps::MapOutput>,
}

/// Runs `robot sim --ground`.
pub fn sim_ground(s: SimGround<'_>) -> Result<ExitCode> {
    let ground: Conn = s.ground.parse().map_err(anyhow::Error::msg)?;
    let key = s.key.as_deref().map(load_key).transpose()?;
    let mut rt = s.rt;
    rt.start = [s.world.start.x, s.world.start.y, s.world.start.theta];
    let mut board = make_board(s.world, &s.cfg, s.noise, s.seed, rt.control_rate_hz)?;
    board.measure(s.world);
    let (a, b) = tokio::io::duplex(1 << 16);
    let runtime = runtime()?;
    let (summary, mut board) = runtime.block_on(async {
        let board_task = tokio::spawn(async move { run_board(board, b, None).await });
        let r = robot::runtime::run(RunOptions {
            cfg: s.cfg,
            rt,
            board: BoardSource::Stream(Box::new(a)),
            ground,
            key,
            tlog: None,
            duration: s.duration,
            keep_map: s.map_out.is_some(),
            map_saves: None,
        })
        .await;
        // Dropping the robot's end closes the stream and ends the board.
        let board = board_task.await.context("board task")??;
        Ok::<_, anyhow::Error>((r?, board))
    })?;
    let p = board.plant().true_pose();
    let collided = board.plant().collided();
    let mut meter = board.take_meter().context("the board measured nothing")?;
    // A navigator that never stepped is idle (which ends nothing but a collision).
    let last = summary
        .nav_state
        .unwrap_or(models::navigator::NavState::Idle);
    meter.end_step(collided, last);
    let goal = summary.goal;
    let mut outcome = meter.finish(p, summary.believed, goal.unwrap_or(s.world.goal));
    // Control steps, as the closed loops count them (the board counted its cycles).
    outcome.steps = summary.steps;
    // The board's clock sums its periods; whole microseconds read cleanly, as in `robot sim`'s
    // other loops (2.0000000000000013 s was 2 s).
    outcome.time_s = (outcome.time_s * 1e6).round() / 1e6;
    if goal.is_none() {
        // No goal came from the ground: no distance to one (null in the JSON).
        outcome.final_goal_distance_m = f64::NAN;
    }
    let state = summary.nav_state.map_or("idle", crate::sim::state_name);
    let (gx, gy) = s.world.goal;
    if s.json {
        /// The outcome of a run driven from the ground, the links' counters, and where the
        /// robot truly stopped.
        #[derive(serde::Serialize)]
        struct Report<'a> {
            #[serde(flatten)]
            outcome: &'a models::sim::SimOutcome,
            link: &'a str,
            /// The navigator's state at its last step.
            state: &'a str,
            /// The goal of that step (null when the ground sent none).
            goal: Option<[f64; 2]>,
            true_x: f64,
            true_y: f64,
            true_theta: f64,
            /// Distance to the world's own goal, which the ground need not have sent.
            world_goal_distance_m: f64,
            bad_frames: u64,
            refused_frames: u64,
            board_frames_dropped: u64,
            ground_reopens: u64,
        }
        let report = Report {
            outcome: &outcome,
            link: "ground",
            state,
            goal: goal.map(|(x, y)| [x, y]),
            true_x: p.x,
            true_y: p.y,
            true_theta: p.theta,
            world_goal_distance_m: p.distance_to(gx, gy),
            bad_frames: summary.bad_frames,
            refused_frames: summary.refused,
            board_frames_dropped: summary.board_frames_dropped,
            ground_reopens: summary.ground_reopens,
        };
        outln!("{}", serde_json::to_string(&report)?);
    } else {
        let verdict = match goal {
            None if !outcome.collided => "no goal came from the ground".to_string(),
            None => "collided".to_string(),
            Some((x, y)) if outcome.reached => format!("reached the goal ({x:.2}, {y:.2})"),
            Some((x, y)) => format!(
                "{} on the way to ({x:.2}, {y:.2})",
                crate::sim::verdict(&outcome)
            ),
        };
        outln!(
            "world {} (robot runtime and virtual board, goals from the ground): {verdict}; \
             stopped after {:.2} s ({} control steps) at ({:.2}, {:.2})",
            outcome.world,
            outcome.time_s,
            outcome.steps,
            p.x,
            p.y
        );
        outln!("{}", crate::sim::measures(&outcome));
    }
    if let (Some(out), Some(map)) = (&s.map_out, &summary.map) {
        crate::maps::save_map(out, map, s.json)?;
    }
    // As `robot sim`: 0 when the goal (here the ground's last) was reached.
    Ok(if outcome.reached {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
