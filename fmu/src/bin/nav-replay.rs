//! Reference results from the Rust core, for the FMU tests: records a closed-loop run's
//! navigator inputs, replays inputs through the navigator, and runs the plant on fixed wheel
//! speeds. Times and step sizes are computed exactly as fmpy's `simulate_fmu` computes them
//! (t_k = k * step, dt = t_{k+1} - t_k), so the FMUs must match these files bit for bit.
//!
//! ```text
//! nav-replay record [WORLD [DURATION_S]]      > navigator input CSV (default paper, 10 s)
//! nav-replay replay INPUT.csv                 > navigator outputs at t_1 .. t_n
//! nav-replay plant [LEFT RIGHT [DURATION_S]]  > plant outputs at t_0 .. t_n (paper world)
//! nav-replay time INPUT.csv [REPEATS]         > the core's time per navigator step (best run)
//! ```

use agvfmu::table::{nav_input_names, select_columns};
use anyhow::{anyhow, bail, Context, Result};
use models::config::Config;
use models::geom::Pose;
use models::navigator::{NavInputs, NavState, Navigator};
use models::odometry::Odometry;
use models::plant::world::World;
use models::plant::Plant;
use models::sim::{plant_for, run, SimParams};
use std::fmt::Write as _;

const STEP: f64 = 0.02;

fn sonar_names(n: usize) -> String {
    (1..=n).map(|i| format!(",sonar[{i}]")).collect()
}

fn record(world: &str, duration: f64) -> Result<String> {
    let cfg = Config::default();
    let world = World::builtin(world, 0)?;
    let n = cfg.sonar.mounts.len();
    let mut out = format!("time,x,y,theta,goal_x,goal_y{}\n", sonar_names(n));
    let mut k = 0u64;
    run(
        &world,
        &cfg,
        &plant_for(&cfg),
        &SimParams::default(),
        |rec| {
            let t = k as f64 * STEP;
            k += 1;
            if t > duration {
                return;
            }
            let b = rec.believed_pose;
            let _ = write!(
                out,
                "{t:?},{:?},{:?},{:?},{:?},{:?}",
                b.x, b.y, b.theta, world.goal.0, world.goal.1
            );
            for r in rec.ranges {
                let _ = write!(out, ",{r:?}");
            }
            out.push('\n');
        },
    )?;
    Ok(out)
}

fn replay(path: &str) -> Result<String> {
    Ok(replay_timed(path)?.0)
}

/// The replay's outputs and the time the navigator's steps took (parsing excluded).
fn replay_timed(path: &str) -> Result<(String, std::time::Duration, usize)> {
    let text = agvfmu::runtime::read_text_file(std::path::Path::new(path), "input table")
        .map_err(anyhow::Error::msg)?;
    let cfg = Config::default();
    let n = cfg.sonar.mounts.len();
    // Time, then the pose, the goal and the ranges.
    let mut names = vec!["time".to_string()];
    names.extend(nav_input_names(&cfg));
    let rows = select_columns(&text, &names).map_err(|e| anyhow!("{path}: {e}"))?;
    let mut nav = Navigator::new(cfg)?;
    let mut out = String::from(
        "time,wheel_speed_left,wheel_speed_right,phi,reached,trapped,speed,delta_omega,local_goal_x,local_goal_y,fallback\n",
    );
    let mut ranges = vec![0.0; n];
    let mut spent = std::time::Duration::ZERO;
    for w in rows.windows(2) {
        let (r, next) = (&w[0], &w[1]);
        ranges.copy_from_slice(&r[6..]);
        let (gx, gy) = (r[4], r[5]);
        let pose = Pose::new(r[1], r[2], r[3]);
        let inputs = NavInputs {
            pose,
            goal: (gx.is_finite() && gy.is_finite()).then_some((gx, gy)),
            ranges: &ranges,
        };
        let t0 = std::time::Instant::now();
        let o = nav.step(&inputs, next[0] - r[0]);
        spent += t0.elapsed();
        let reached = u8::from(o.state == NavState::Reached);
        let trapped = u8::from(matches!(o.state, NavState::Trapped(_)));
        let (lx, ly) = agvfmu::runtime::local_goal_output(&o, &pose);
        let fallback = u8::from(o.fallback);
        let _ = writeln!(
            out,
            "{:?},{:?},{:?},{:?},{reached},{trapped},{:?},{:?},{lx:?},{ly:?},{fallback}",
            next[0], o.left, o.right, o.phi, o.speed, o.delta_omega
        );
    }
    Ok((out, spent, rows.len().saturating_sub(1)))
}

fn plant(left: f64, right: f64, duration: f64) -> Result<String> {
    let cfg = Config::default();
    let world = World::paper();
    let mut plant = Plant::in_world(plant_for(&cfg), &world)?;
    let mut odo = Odometry::new(world.start, cfg.robot.wheel_base);
    let (l, r) = plant.wheel_distances();
    odo.update(l, r);
    let n = cfg.sonar.mounts.len();
    let mut out = format!(
        "time,x,y,theta,true_x,true_y,true_theta{},collided\n",
        sonar_names(n)
    );
    let n_steps = (duration / STEP).round() as u64;
    for k in 0..=n_steps {
        let t = k as f64 * STEP;
        let (b, p) = (odo.pose(), plant.true_pose());
        let _ = write!(
            out,
            "{t:?},{:?},{:?},{:?},{:?},{:?},{:?}",
            b.x, b.y, b.theta, p.x, p.y, p.theta
        );
        for r in plant.sonar_ranges() {
            let _ = write!(out, ",{r:?}");
        }
        let _ = writeln!(out, ",{}", u8::from(plant.collided()));
        if k < n_steps {
            plant.step(left, right, (k + 1) as f64 * STEP - t)?;
            let (l, r) = plant.wheel_distances();
            odo.update(l, r);
        }
    }
    Ok(out)
}

fn num(s: Option<&String>, default: f64) -> Result<f64> {
    s.map_or(Ok(default), |s| {
        s.parse().with_context(|| format!("{s:?} is not a number"))
    })
}

/// A DURATION_S argument: a number of seconds in (0, a day] (the outputs of a longer run would
/// fill memory before they were printed).
fn duration(s: Option<&String>, default: f64) -> Result<f64> {
    let v = num(s, default)?;
    anyhow::ensure!(
        v > 0.0 && v <= 86_400.0,
        "DURATION_S must be in (0, 86400] s (got {v:?})"
    );
    Ok(v)
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let text = match args.first().map(String::as_str) {
        Some("record") => record(args.get(1).map_or("paper", String::as_str), duration(args.get(2), 10.0)?)?,
        Some("replay") => replay(args.get(1).context("replay needs an input CSV")?)?,
        Some("time") => {
            let path = args.get(1).context("time needs an input CSV")?;
            let repeats = num(args.get(2), 5.0)? as usize;
            let mut best = f64::INFINITY;
            for _ in 0..repeats.max(1) {
                let (_, spent, n) = replay_timed(path)?;
                best = best.min(spent.as_secs_f64() / n.max(1) as f64);
            }
            format!("{:.2} us per navigator step\n", best * 1e6)
        }
        Some("plant") => plant(num(args.get(1), 0.3)?, num(args.get(2), 0.25)?, duration(args.get(3), 5.0)?)?,
        _ => bail!("usage: nav-replay record [WORLD [DURATION_S]] | replay INPUT.csv | plant [LEFT RIGHT [DURATION_S]] | time INPUT.csv [REPEATS]"),
    };
    write_out(&text)
}

/// The exit status of a program whose standard output was closed, as a shell reports SIGPIPE.
const CLOSED_OUTPUT_STATUS: i32 = 141;

/// `text` on standard output. A reader that went away (`nav-replay replay … | head`) ends the
/// program quietly with status 141; `print!` panicked there.
fn write_out(text: &str) -> Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
            std::process::exit(CLOSED_OUTPUT_STATUS)
        }
        r => r.context("cannot write the standard output"),
    }
}
