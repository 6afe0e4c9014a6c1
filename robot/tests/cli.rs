//! The `robot` binary as a user types it: exit codes, messages that name what was wrong, files.

use std::path::PathBuf;
use std::process::{Command, Output};

fn robot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_robot"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("robot runs")
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A fresh temporary folder for one test, removed when the test drops it.
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("agvnav-cli-{name}-"))
        .tempdir()
        .unwrap()
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

#[test]
fn config_prints_defaults_that_parse_back() {
    let o = robot(&["config"]);
    assert!(o.status.success());
    let (out, _) = text(&o);
    let (cfg, rt) = robot::params::parse_config(&out).expect("printed configuration parses");
    assert_eq!(cfg, models::config::Config::default());
    assert_eq!(rt, robot::params::RuntimeParams::default());
    assert!(out.contains("\n[runtime]\n"), "{out}");
    // What a file sets in [runtime] is printed back, not dropped.
    let tmp = scratch("runtime");
    let dir = tmp.path();
    let f = dir.join("rt.toml");
    std::fs::write(
        &f,
        "[runtime]\ncontrol_rate_hz = 20.0\nground_loss_action = \"continue\"\n",
    )
    .unwrap();
    let o = robot(&["config", "--config", f.to_str().unwrap()]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let (_, rt) = robot::params::parse_config(&out).expect("printed configuration parses");
    assert_eq!(rt.control_rate_hz, 20.0);
    assert_eq!(
        rt.ground_loss_action,
        robot::params::GroundLossAction::Continue
    );
}

#[test]
fn config_errors_name_file_and_key() {
    let tmp = scratch("cfg");
    let dir = tmp.path();
    let f = dir.join("bad.toml");
    std::fs::write(&f, "[window]\nwidht = 13\n").unwrap();
    let o = robot(&["config", "--config", f.to_str().unwrap()]);
    assert!(!o.status.success());
    let (_, err) = text(&o);
    assert!(err.contains("bad.toml") && err.contains("widht"), "{err}");
    let o = robot(&[
        "config",
        "--config",
        dir.join("missing.toml").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("missing.toml"));
}

#[test]
fn config_errors_show_huge_and_tiny_values_as_typed() {
    // A value written out in full would run to hundreds of digits: it reads back as typed.
    let tmp = scratch("cfg-numbers");
    let dir = tmp.path();
    for (toml, shown) in [
        ("[sonar]\nmax_range = 1e308\n", "(got 1e308)"),
        ("[sonar]\nfov = -2.5e300\n", "(got -2.5e300)"),
        (
            "[grid]\ncell_size = 1e-300\n",
            "8e299 cells at cell size 1e-300 m",
        ),
        // A robot too small for the simulated plant to check for collisions is refused (it
        // used to stand still until trapped, with no word of why).
        (
            "[robot]\nradius = 1e-9\n",
            "robot.radius must be at least 0.01 m (got 1e-9)",
        ),
        ("[sonar]\nmax_range = 60\n", "(got 60)"),
    ] {
        let f = dir.join("numbers.toml");
        std::fs::write(&f, toml).unwrap();
        let o = robot(&["sim", "--config", f.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{toml}");
        let (_, err) = text(&o);
        assert!(err.contains(shown), "{toml}: {err}");
        assert!(err.len() < 300, "{toml}: {err}");
    }
    let o = robot(&["sim", "--time-limit", "1e300"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("(got 1e300)"), "{}", text(&o).1);
}

#[test]
fn plan_movingai_scenarios_match() {
    let o = robot(&[
        "plan",
        "--map",
        "tests/data/movingai/arena.map",
        "--scen",
        "tests/data/movingai/arena.map.scen",
        "--octile",
    ]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    let mut lines = out.lines();
    assert_eq!(
        lines.next(),
        Some("index,start_x,start_y,goal_x,goal_y,expected,length")
    );
    assert_eq!(lines.count(), 160);
}

#[test]
fn plan_names_the_scenarios_whose_length_differs_and_a_whole_length_is_exact() {
    let dir = scratch("scen");
    let map = dir.path().join("open.map");
    let rows = "........\n".repeat(8);
    std::fs::write(&map, format!("type octile\nheight 8\nwidth 8\nmap\n{rows}")).unwrap();
    let scen = dir.path().join("open.map.scen");
    // (0,0) to (6,1) is 5 + √2 = 6.41421356…; (0,0) to (6,0) is 6.
    std::fs::write(
        &scen,
        "version 1\n\
         0\topen.map\t8\t8\t0\t0\t6\t1\t6.41421356\n\
         0\topen.map\t8\t8\t0\t0\t6\t1\t6\n\
         0\topen.map\t8\t8\t0\t0\t6\t0\t6\n",
    )
    .unwrap();
    let o = robot(&[
        "plan",
        "--map",
        map.to_str().unwrap(),
        "--scen",
        scen.to_str().unwrap(),
        "--octile",
    ]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}{err}");
    assert_eq!(out.lines().count(), 4, "{out}");
    assert!(
        err.contains("1 of 3 scenarios differ") && err.contains("index 1 (line 3)"),
        "{err}"
    );
}

#[test]
fn plan_on_the_paper_world_writes_figures() {
    let tmp = scratch("plan");
    let dir = tmp.path();
    let o = robot(&["plan", "--map", "paper", "--plot", dir.to_str().unwrap()]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("path length:") && out.contains("path cost:"),
        "{out}"
    );
    for f in ["costmap", "potential", "contours"] {
        for ext in ["png", "svg"] {
            let p = dir.join(format!("{f}.{ext}"));
            assert!(
                std::fs::metadata(&p)
                    .map(|m| m.len() > 1000)
                    .unwrap_or(false),
                "{}",
                p.display()
            );
        }
    }
}

#[test]
fn a_rotated_map_yaml_is_placed_unrotated_and_says_so() {
    let tmp = scratch("yaw");
    let dir = tmp.path();
    // 4 × 3 pixels of 0.5 m, black (occupied) at two corners.
    std::fs::write(
        dir.join("room.pgm"),
        "P2\n4 3\n255\n255 255 0 255\n255 255 255 255\n0 255 255 255\n",
    )
    .unwrap();
    let plan_on = |yaw: &str| {
        let yaml = dir.join(format!("room-{yaw}.yaml"));
        std::fs::write(
            &yaml,
            format!(
                "image: room.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, {yaw}]\nnegate: 0\n\
                 occupied_thresh: 0.65\nfree_thresh: 0.196\n"
            ),
        )
        .unwrap();
        let o = robot(&[
            "plan",
            "--map",
            yaml.to_str().unwrap(),
            "--start",
            "-0.75,2.75",
            "--goal",
            "0.75,2.25",
        ]);
        assert!(o.status.success(), "yaw {yaw}: {}", text(&o).1);
        text(&o)
    };
    let (flat_out, flat_err) = plan_on("0.0");
    assert!(!flat_err.contains("warning"), "{flat_err}");
    let (out, err) = plan_on("0.5");
    // The same plan as without the yaw, and a warning that names the yaw and the placement.
    assert_eq!(out, flat_out);
    assert!(
        err.contains("room-0.5.yaml")
            && err.contains("origin yaw 0.5 rad is not applied")
            && err.contains("lower-left pixel at (-1, 2)"),
        "{err}"
    );
}

#[test]
fn plan_errors_name_what_was_wrong() {
    let tmp = scratch("planbad");
    let dir = tmp.path();
    let bad = dir.join("bad.map");
    std::fs::write(&bad, "type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n").unwrap();
    let o = robot(&[
        "plan",
        "--map",
        bad.to_str().unwrap(),
        "--start",
        "0.1,0.1",
        "--goal",
        "0.5,0.1",
    ]);
    assert!(!o.status.success());
    let (_, err) = text(&o);
    assert!(err.contains("bad.map") && err.contains("line 6"), "{err}");
    let o = robot(&["plan", "--map", "paper", "--start", "50,50"]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("outside the map"));
    // A scenario written for a map of another size names both sizes.
    let scen = dir.join("other.scen");
    std::fs::write(
        &scen,
        "version 1\n0\tmaps/arena.map\t10\t10\t1\t1\t2\t2\t1.41421356\n",
    )
    .unwrap();
    let o = robot(&[
        "plan",
        "--map",
        "tests/data/movingai/arena.map",
        "--scen",
        scen.to_str().unwrap(),
        "--octile",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).1.contains("for a 10x10 map") && text(&o).1.contains("is 49x49"),
        "{}",
        text(&o).1
    );
    // A name that is neither a file nor a built-in world says so (not "an unknown type").
    let o = robot(&["plan", "--map", "papr", "--start", "1,1", "--goal", "2,2"]);
    assert!(
        text(&o).1.contains("neither a built-in world") && text(&o).1.contains("paper"),
        "{}",
        text(&o).1
    );
    // A directory, or a device that never ends, is refused before it is read.
    let mut files = vec![dir.to_str().unwrap().to_string()];
    if cfg!(unix) {
        files.push("/dev/zero".into());
    }
    for f in &files {
        let o = robot(&["sim", "--config", f]);
        assert_eq!(o.status.code(), Some(2), "{f}");
        assert!(
            text(&o).1.contains("not a regular file"),
            "{f}: {}",
            text(&o).1
        );
    }
    let o = robot(&["plan", "--map", "paper", "--start", "0.1,0.1"]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("obstacle"), "{}", text(&o).1);
}

#[test]
fn cell_size_is_taken_by_movingai_maps_and_refused_elsewhere() {
    // A MovingAI map takes its scale from --cell-size: arena.map is 49 cells a side, 9.8 m at
    // the default 0.2 m and 24.5 m at 0.5 m.
    let arena = "tests/data/movingai/arena.map";
    let plan = |extra: &[&str]| {
        let mut a = vec!["plan", "--map", arena, "--start", "1,1", "--goal", "10,10"];
        a.extend_from_slice(extra);
        robot(&a)
    };
    let o = plan(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("outside the map"), "{}", text(&o).1);
    let o = plan(&["--cell-size", "0.5"]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).0.contains("path length"), "{}", text(&o).0);
    // With or without an equals sign (`--cell-size -0.5` was "unexpected argument '-0.5'").
    for o in [plan(&["--cell-size=-0.5"]), plan(&["--cell-size", "-0.5"])] {
        assert_eq!(o.status.code(), Some(2));
        assert!(
            text(&o).1.contains("--cell-size must be positive"),
            "{}",
            text(&o).1
        );
    }
    // The other maps and worlds have a scale of their own, which a --cell-size would not
    // change: refused, not ignored.
    let yaml = "tests/data/nav2_bench/100by100_10.yaml";
    let runs: [&[&str]; 3] = [
        &[
            "plan",
            "--map",
            yaml,
            "--start",
            "1,1",
            "--goal",
            "3,3",
            "--cell-size",
            "0.1",
        ],
        &["sim", "--cell-size", "0.1"],
        &["plan", "--map", "paper", "--cell-size", "0.1"],
    ];
    for args in runs {
        let o = robot(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(
            text(&o)
                .1
                .contains("--cell-size applies to MovingAI .map files only"),
            "{args:?}: {}",
            text(&o).1
        );
    }
    // A scenario plans in cells.
    let o = robot(&[
        "plan",
        "--map",
        arena,
        "--scen",
        "tests/data/movingai/arena.map.scen",
        "--octile",
        "--cell-size",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).1.contains("cannot be used with"), "{}", text(&o).1);
}

#[test]
fn sim_from_a_silent_ground_ends_unreached_and_says_so() {
    // No ground station answers: no goal comes, and the run ends at its time limit with the
    // robot where it started, not reached (exit 1, as `robot sim` without the goal).
    let o = robot(&[
        "sim",
        "--ground",
        "udpout:127.0.0.1:9",
        "--time-limit",
        "1",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o).1);
    let v: serde_json::Value = serde_json::from_str(text(&o).0.trim()).expect("one JSON object");
    assert_eq!(v["link"], "ground");
    assert_eq!(v["state"], "idle");
    assert!(
        v["goal"].is_null() && v["final_goal_distance_m"].is_null(),
        "{v}"
    );
    assert_eq!(v["reached"], false);
    assert_eq!(v["timed_out"], true);
    assert_eq!(v["path_length_m"], 0.0);
    assert!(v["steps"].as_u64().is_some_and(|n| n > 10), "{v}");
    // In whole microseconds, as the other loops give it (the board's clock sums its periods).
    let t = v["time_s"].as_f64().unwrap();
    assert_eq!(t, (t * 1e6).round() / 1e6, "{v}");
    let o = robot(&["sim", "--ground", "udpout:127.0.0.1:9", "--time-limit", "1"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o).0.contains("no goal came from the ground"),
        "{}",
        text(&o).0
    );
}

#[test]
fn sim_paper_reaches_and_reports_json() {
    let o = robot(&["sim", "--json"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    for key in [
        "reached",
        "trapped",
        "collided",
        "time_s",
        "path_length_m",
        "min_clearance_m",
        "total_turn_rad",
        "steps",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {out}");
    }
    assert_eq!(v["reached"], true);
    assert_eq!(v["collided"], false);
    // By default through the robot's runtime; `--direct` runs the core loop.
    assert_eq!(v["link"], "mavlink");
    let o = robot(&["sim", "--json", "--direct"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}{err}");
    let d: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(d["link"], "direct");
    assert_eq!(d["reached"], true);
}

#[test]
fn sim_logs_are_identical_across_runs_and_figures_are_written() {
    let tmp = scratch("sim");
    let dir = tmp.path();
    let (a, b) = (dir.join("a.csv"), dir.join("b.csv"));
    let figs = dir.join("figs");
    for (log, plot) in [(&a, Some(&figs)), (&b, None)] {
        let mut args = vec![
            "sim",
            "--world",
            "clutter",
            "--seed",
            "3",
            "--noise",
            "--log",
            log.to_str().unwrap(),
        ];
        if let Some(p) = plot {
            args.extend(["--plot", p.to_str().unwrap()]);
        }
        let o = robot(&args);
        assert!(o.status.code().is_some(), "{:?}", text(&o));
    }
    let (ta, tb) = (
        std::fs::read_to_string(&a).unwrap(),
        std::fs::read_to_string(&b).unwrap(),
    );
    assert!(ta.lines().count() > 10);
    assert!(ta.starts_with("t,true_x,true_y,true_theta,x,y,theta,wheel_left,wheel_right,phi"));
    assert_eq!(ta, tb);
    for f in [
        "trajectory.png",
        "trajectory.svg",
        "costmap.png",
        "window_potential.png",
    ] {
        assert!(figs.join(f).exists(), "{f}");
    }
}

#[test]
fn sim_errors_name_what_was_wrong() {
    let tmp = scratch("simbad");
    let dir = tmp.path();
    // A robot too wide for its start: the error gives the radius, which the configuration set.
    let wide = dir.join("wide.toml");
    std::fs::write(&wide, "[robot]\nradius = 3.0\n").unwrap();
    let o = robot(&["sim", "--config", wide.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).1.contains("collides") && text(&o).1.contains("radius 3 m"),
        "{}",
        text(&o).1
    );
    let o = robot(&["sim", "--world", "nowhere"]);
    assert!(!o.status.success());
    assert!(
        text(&o).1.contains("paper"),
        "lists the built-in worlds: {}",
        text(&o).1
    );
    let bad = dir.join("world_9_arena.txt");
    std::fs::write(&bad, "####\n#..x\n").unwrap();
    let o = robot(&["sim", "--world", bad.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("world_9_arena.txt"), "{}", text(&o).1);
    let o = robot(&["sim", "--start", "0.1,0.1"]);
    assert!(!o.status.success());
    assert!(
        text(&o).1.to_lowercase().contains("collid") || text(&o).1.contains("obstacle"),
        "{}",
        text(&o).1
    );
    let o = robot(&["sim", "--goal", "40,3"]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("outside the map"), "{}", text(&o).1);
    // The map's cells cover x in [0, 6): a goal on its far edge lies in no cell, for sim as for
    // plan (sim took it and drove to it for the whole time limit).
    for cmd in [
        &["sim", "--goal", "6,4"][..],
        &[
            "plan", "--map", "paper", "--start", "0.9,0.9", "--goal", "6,4",
        ],
    ] {
        let o = robot(cmd);
        let err = text(&o).1;
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {err}");
        assert!(
            err.contains("(6, 4) is outside the map (x in [0, 6), y in [0, 8))"),
            "{cmd:?}: {err}"
        );
    }
    let o = robot(&["sim", "--planner", "astar"]);
    assert!(!o.status.success());
    assert!(text(&o).1.contains("astar"));
    // Options that only work with another are refused without it, not ignored.
    for (args, needs) in [
        (&["sim", "--plot-step", "5"][..], "--plot"),
        (&["sim", "--signing-key", "k.txt"], "--ground"),
        (
            &[
                "plan", "--map", "paper", "--scen", "s.scen", "--start", "1,1",
            ],
            "--start",
        ),
        // A scenario file plans in cells with octile costs: no figures, no configuration (a
        // --plot there wrote nothing and said nothing).
        (
            &[
                "plan", "--map", "m.map", "--scen", "s.scen", "--octile", "--plot", "out",
            ],
            "--plot",
        ),
        (
            &[
                "plan", "--map", "m.map", "--scen", "s.scen", "--octile", "--config", "c.toml",
            ],
            "--config",
        ),
        // A run driven from the ground writes no figures or step log: refused, not ignored.
        (
            &["sim", "--ground", "udpout:127.0.0.1:9", "--plot", "out"],
            "--ground",
        ),
        (
            &["sim", "--ground", "udpout:127.0.0.1:9", "--log", "l.csv"],
            "--ground",
        ),
    ] {
        let o = robot(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(text(&o).1.contains(needs), "{args:?}: {}", text(&o).1);
    }
    // A map file has no start or goal of its own.
    let o = robot(&["sim", "--world", "tests/data/movingai/arena.map"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).1.contains("--start X,Y and --goal X,Y"),
        "{}",
        text(&o).1
    );
}

#[test]
fn a_log_or_results_may_go_to_a_pipe_and_an_earlier_log_stays_until_a_run_replaces_it() {
    // Standard output is a pipe here: the log streams into it, rows and then the summary.
    let o = robot(&["sim", "--world", "u-trap", "--log", "/dev/stdout"]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(out.starts_with("t,true_x,true_y,true_theta,"), "{out}");
    assert!(out.lines().count() > 1000, "{out}");
    assert!(
        out.contains("world u-trap") && out.contains("reached the goal"),
        "{out}"
    );
    let o = robot(&[
        "bench",
        "--suites",
        "traps",
        "--planners",
        "vff",
        "--out",
        "/dev/stdout",
    ]);
    let (out, err) = text(&o);
    assert!(o.status.code().is_some(), "{err}");
    assert!(out.starts_with("{\"suite\":\"traps\""), "{out}");
    // Results piped to a reader that went away before they came: the bench ends quietly with
    // 141, as for its own output (which goes elsewhere here: the results are on descriptor 3).
    if cfg!(unix) {
        let mut child = Command::new("sh")
            .arg("-c")
            .arg(
                r#"exec "$0" bench --suites traps --planners vff --out /dev/fd/3 3>&1 1>/dev/null"#,
            )
            .arg(env!("CARGO_BIN_EXE_robot"))
            .current_dir(repo())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("robot runs");
        drop(child.stdout.take());
        let o = child.wait_with_output().expect("robot ends");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(141), "{err}");
        assert!(!err.contains("error"), "{err}");
    }
    // A run that stops before it starts leaves an earlier log as it was, with nothing beside it.
    let tmp = scratch("earlier-log");
    let dir = tmp.path();
    let log = dir.join("log.csv");
    std::fs::write(&log, "the earlier log\n").unwrap();
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    let o = robot(&[
        "sim",
        "--log",
        log.to_str().unwrap(),
        "--plot",
        file.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o).1);
    assert_eq!(std::fs::read_to_string(&log).unwrap(), "the earlier log\n");
    let o = robot(&["sim", "--world", "u-trap", "--log", log.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o).1);
    assert!(std::fs::read_to_string(&log)
        .unwrap()
        .starts_with("t,true_x,"));
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["a-file", "log.csv"]);
}

#[test]
fn errors_about_files_and_ports_name_them() {
    // A log that cannot be written names its file, and the device is still a device.
    if cfg!(target_os = "linux") {
        let o = robot(&["sim", "--log", "/dev/full"]);
        assert_eq!(o.status.code(), Some(2));
        assert!(
            text(&o).1.contains("cannot write the log to /dev/full"),
            "{}",
            text(&o).1
        );
        use std::os::unix::fs::FileTypeExt;
        assert!(std::fs::metadata("/dev/full")
            .unwrap()
            .file_type()
            .is_char_device());
    }
    // A tlog that cannot be created, and a board port that cannot be opened: both named, the
    // latter with the reason (the robot goes on trying until its duration ends).
    let tmp = scratch("ports");
    let dir = tmp.path();
    let o = robot(&[
        "run",
        "--board",
        "serial:/nonexistent/tty:115200",
        "--ground",
        "udpout:127.0.0.1:9",
        "--tlog",
        dir.to_str().unwrap(),
        "--duration",
        "0.5",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = text(&o).1;
    assert!(
        err.contains("cannot create the tlog") && err.contains("ports"),
        "{err}"
    );
    assert!(
        err.contains("cannot open the board port /nonexistent/tty:"),
        "{err}"
    );
}

#[test]
fn coordinates_may_be_negative_without_an_equals_sign() {
    // BARN's start pose, as its arena_meta.json gives it.
    let o = robot(&[
        "sim",
        "--world",
        "tests/data/barn/world_0_arena.txt",
        "--start",
        "-2.25,3.0,1.5708",
        "--json",
    ]);
    let (out, err) = text(&o);
    let v: serde_json::Value =
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{e}: {out}{err}"));
    assert_eq!(v["reached"], true, "{out}");
    let o = robot(&["plan", "--map", "paper", "--start", "-1,1", "--goal", "2,2"]);
    assert!(
        text(&o).1.contains("start (-1, 1) is outside the map"),
        "{}",
        text(&o).1
    );
}

#[test]
fn bad_rates_and_durations_are_refused_with_their_bounds() {
    // Each once reached a timer: a huge duration panicked, NaN and negatives ended the run at
    // once, and a huge board rate spun without end.
    let cases: [(&[&str], &str, &str); 8] = [
        (
            &["board", "--pty", "--duration=1e300"],
            "--duration",
            "(0, 1e9] s",
        ),
        (
            &["board", "--pty", "--duration=nan"],
            "--duration",
            "(0, 1e9] s",
        ),
        (
            &["board", "--pty", "--rate=1e300"],
            "--rate",
            "[5, 10000] Hz",
        ),
        (
            &["run", "--board", "serial:/dev/null:115200", "--duration=-1"],
            "--duration",
            "(0, 1e9] s",
        ),
        (&["sim", "--rate=0"], "--rate", "[5, 10000] Hz"),
        (&["sim", "--rate=inf"], "--rate", "[5, 10000] Hz"),
        (&["bench", "--rate=nan"], "--rate", "[5, 10000] Hz"),
        (&["sim", "--rate=1"], "--rate", "[5, 10000] Hz"),
    ];
    for (args, flag, range) in cases {
        let o = robot(args);
        let err = text(&o).1;
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(flag) && err.contains(range), "{args:?}: {err}");
    }
}

#[test]
fn sim_and_bench_take_the_control_rate_of_the_configuration_unless_rate_is_given() {
    let dir = scratch("rate");
    let cfg = dir.path().join("rate.toml");
    std::fs::write(&cfg, "[runtime]\ncontrol_rate_hz = 25\n").unwrap();
    let cfg = cfg.to_str().unwrap();
    let steps = |args: &[&str]| -> (u64, f64) {
        let o = robot(args);
        let (out, err) = text(&o);
        // Stopped by the time limit short of the goal: status 1.
        assert_eq!(o.status.code(), Some(1), "{args:?}: {out}{err}");
        let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
        assert_eq!(v["timed_out"], true, "{args:?}: {out}");
        (v["steps"].as_u64().unwrap(), v["time_s"].as_f64().unwrap())
    };
    for link in [&[][..], &["--direct"][..]] {
        let base = [&["sim", "--json", "--time-limit", "4"][..], link].concat();
        // The file's 25 Hz: 100 steps in 4 s, where the default makes 200.
        assert_eq!(
            steps(&[&base[..], &["--config", cfg]].concat()),
            (100, 4.0),
            "{link:?}"
        );
        assert_eq!(steps(&base), (200, 4.0), "{link:?}");
        // --rate wins over the file.
        let with_rate = [&base[..], &["--config", cfg, "--rate", "50"]].concat();
        assert_eq!(steps(&with_rate), (200, 4.0), "{link:?}");
    }
    // The time limit gives both loops the same steps, whatever the rate: through the runtime,
    // a 2 s run at 50 Hz made 99 steps and ended at 1.98 s, one at 100 Hz made 201 (one at the
    // instant of the goal).
    for (limit, rate, want) in [
        ("2", "50", (100, 2.0)),
        ("2", "100", (200, 2.0)),
        ("2.01", "50", (101, 2.02)),
        ("2", "30", (60, 2.0)),
    ] {
        for link in [&[][..], &["--direct"][..]] {
            let args = [
                &["sim", "--json", "--time-limit", limit, "--rate", rate][..],
                link,
            ]
            .concat();
            let (n, t) = steps(&args);
            assert_eq!(n, want.0, "{args:?}");
            assert!((t - want.1).abs() < 1e-9, "{args:?}: {t}");
        }
    }
    // bench: the same worlds at 25 Hz take half the steps of its default 50.
    let out = dir.path().join("b.csv");
    let bench = |extra: &[&str]| -> String {
        let o = robot(
            &[
                &[
                    "bench",
                    "--suites",
                    "traps",
                    "--planners",
                    "paper",
                    "--out",
                    out.to_str().unwrap(),
                ][..],
                extra,
            ]
            .concat(),
        );
        assert!(o.status.success(), "{extra:?}: {}", text(&o).1);
        // Each run's steps (the other columns hold timings as well).
        let csv = std::fs::read_to_string(&out).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = header.iter().position(|&h| h == "steps").unwrap();
        lines
            .map(|l| l.split(',').nth(col).unwrap().to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    assert_ne!(bench(&["--config", cfg]), bench(&[]));
    assert_eq!(bench(&["--config", cfg, "--rate", "50"]), bench(&[]));
    // Below the command line's 5 Hz, the file's rate is refused by name, as --rate is.
    std::fs::write(
        dir.path().join("slow.toml"),
        "[runtime]\ncontrol_rate_hz = 1\n",
    )
    .unwrap();
    let slow = dir.path().join("slow.toml");
    let o = robot(&["sim", "--config", slow.to_str().unwrap()]);
    let err = text(&o).1;
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("runtime.control_rate_hz") && err.contains("[5, 10000] Hz"),
        "{err}"
    );
}

#[test]
fn a_barn_time_limit_beyond_a_day_is_refused() {
    let tmp = scratch("barnmeta");
    let dir = tmp.path();
    std::fs::copy(
        repo().join("tests/data/barn/world_0_arena.txt"),
        dir.join("world_0_arena.txt"),
    )
    .unwrap();
    let meta = std::fs::read_to_string(repo().join("tests/data/barn/arena_meta.json")).unwrap();
    let meta = meta.replace("\"time_limit_s\": 100", "\"time_limit_s\": 1e9");
    assert!(meta.contains("1e9"));
    std::fs::write(dir.join("arena_meta.json"), meta).unwrap();
    let o = robot(&[
        "sim",
        "--world",
        dir.join("world_0_arena.txt").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = text(&o).1;
    assert!(
        err.contains("arena_meta.json") && err.contains("time_limit_s"),
        "{err}"
    );
}

#[test]
fn sim_barn_arena_file() {
    let o = robot(&[
        "sim",
        "--world",
        "tests/data/barn/world_0_arena.txt",
        "--json",
    ]);
    let (out, err) = text(&o);
    assert!(o.status.code().is_some(), "{err}");
    let v: serde_json::Value =
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{e}: {out}{err}"));
    assert_eq!(v["world"], "world_0_arena");
    // An arena's extension in capitals is an arena all the same, with a start and a goal of
    // its own (not a map file that needs them given).
    let tmp = scratch("barncaps");
    let dir = tmp.path();
    let arena = dir.join("WORLD_0.TXT");
    std::fs::copy(repo().join("tests/data/barn/world_0_arena.txt"), &arena).unwrap();
    let args = [
        "sim",
        "--direct",
        "--json",
        "--time-limit",
        "0.1",
        "--world",
    ];
    let o = robot(&[&args[..], &[arena.to_str().unwrap()]].concat());
    let (out, err) = text(&o);
    let v: serde_json::Value =
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{e}: {out}{err}"));
    assert_eq!(v["world"], "WORLD_0", "{err}");
}

#[test]
fn closed_output_pipe_is_no_crash() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_robot"))
        .args([
            "plan",
            "--map",
            "tests/data/movingai/random512-25-0.map",
            "--scen",
            "tests/data/movingai/random512-25-0.map.scen",
            "--octile",
        ])
        .current_dir(repo())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(first.starts_with("index,"));
    // The reader is gone: the rest of the output meets a closed pipe.
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.code(), Some(141));
}

/// `robot run` for `duration` seconds with no board (a port that does not exist) and a ground
/// link nobody listens on, its outputs piped: the running robot, and its stderr after the first
/// line, which says it cannot open the board port (the event loop is running then).
fn boardless_run(
    duration: &str,
) -> (
    std::process::Child,
    std::io::BufReader<std::process::ChildStderr>,
) {
    use std::io::BufRead;
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_robot"))
        .args([
            "run",
            "--board",
            "serial:/nonexistent/tty:115200",
            "--ground",
            "udpout:127.0.0.1:9",
            "--duration",
            duration,
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut first = String::new();
    err.read_line(&mut first).unwrap();
    assert!(first.contains("cannot open the board port"), "{first}");
    (child, err)
}

#[test]
fn closed_standard_error_does_not_stop_the_robot() {
    // A robot started from a session that then closed: its diagnostics meet a closed pipe.
    // They are dropped, and it runs on to the end of its duration (it used to panic at the
    // next line, here its final summary).
    let (child, err) = boardless_run("1");
    drop(err);
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0));
}

#[cfg(unix)]
#[test]
fn sigterm_and_sighup_stop_the_robot_as_ctrl_c_does() {
    // `systemctl stop` (or any service manager) sends SIGTERM, and a closed terminal or remote
    // session SIGHUP: the robot stops as on Ctrl-C, commanding the wheels to zero and printing
    // its summary. Either signal used to kill it where it stood, leaving the wheels to the
    // board's watchdog.
    for signal in ["-TERM", "-INT", "-HUP"] {
        let (mut child, mut err) = boardless_run("60");
        // The loop is running (its first line is out): the signal comes now.
        std::thread::sleep(std::time::Duration::from_millis(300));
        let started = std::time::Instant::now();
        let kill = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(kill.success());
        let mut rest = String::new();
        std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(0), "{signal}: {rest}");
        assert!(rest.contains("control steps"), "{signal}: {rest}");
        assert!(started.elapsed().as_secs() < 10, "{signal}: it ran on");
    }
}

#[test]
fn bench_runs_a_small_suite_and_writes_csv() {
    let tmp = scratch("bench");
    let dir = tmp.path();
    let out = dir.join("runs.csv");
    let o = robot(&[
        "bench",
        "--suites",
        "barn,traps",
        "--barn-limit",
        "1",
        "--planners",
        "vff",
        "--out",
        out.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stderr}");
    assert!(stdout.contains("| barn | vff | 1 |"), "{stdout}");
    assert!(stdout.contains("| traps | vff | 3 |"), "{stdout}");
    let csv = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 1 + 4, "{csv}");
    assert!(lines[0].starts_with("suite,world,planner,reached,"));
    assert!(lines[1].starts_with("barn,world_0,vff,"), "{}", lines[1]);
    // Without a paths_txt folder beside tests/data/barn, L is the optimum: the metric is set.
    let cols: Vec<&str> = lines[1].split(',').collect();
    assert!(cols[17].parse::<f64>().unwrap() > 10.0, "{}", lines[1]);
    // `.CSV` is CSV too (it was written as JSON lines).
    let upper = dir.join("RUNS.CSV");
    let o = robot(&[
        "bench",
        "--suites",
        "traps",
        "--planners",
        "vff",
        "--out",
        upper.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o).1);
    let csv = std::fs::read_to_string(&upper).unwrap();
    assert!(csv.starts_with("suite,world,planner,reached,"), "{csv}");
}

#[test]
fn bench_names_bad_suites_and_planners() {
    let o = robot(&["bench", "--planners", "astar"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).1.contains("\"astar\" is not a planner"),
        "{}",
        text(&o).1
    );
    let o = robot(&["bench", "--suites", "moon"]);
    assert!(
        text(&o).1.contains("\"moon\" is not a suite"),
        "{}",
        text(&o).1
    );
    let o = robot(&["bench", "--suites", "barn", "--barn", "no/such/dir"]);
    assert!(text(&o).1.contains("no/such/dir"), "{}", text(&o).1);
    // A name given twice ran its runs twice.
    for (option, list, name) in [
        ("--suites", "traps, traps", "traps"),
        ("--planners", "paper,vff,paper", "paper"),
    ] {
        let o = robot(&["bench", option, list]);
        assert_eq!(o.status.code(), Some(2), "{list}");
        let want = format!("{option} names \"{name}\" twice");
        assert!(text(&o).1.contains(&want), "{}", text(&o).1);
    }
    // Counts that would fill memory with worlds before the first run, or start threads by
    // the hundred thousand (or none), are refused with their bounds.
    for (args, why) in [
        (&["--clutter", "100000000"][..], "not in 0..=10000"),
        (&["--movingai-cuts", "1000000000"], "from 0 to 10000"),
        (&["--jobs", "0"], "from 1 to 1024"),
        (&["--jobs", "100000"], "from 1 to 1024"),
    ] {
        let mut a = vec!["bench"];
        a.extend_from_slice(args);
        let o = robot(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(text(&o).1.contains(why), "{args:?}: {}", text(&o).1);
    }
    // No more threads than runs.
    let o = robot(&[
        "bench",
        "--suites",
        "traps",
        "--planners",
        "paper",
        "--jobs",
        "64",
    ]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert!(text(&o).0.contains("3 runs on 3 threads"), "{}", text(&o).0);
}

#[test]
fn sim_speed_limit_slows_the_run_in_both_loops() {
    // `--speed-limit` is the cap a ground station's change of speed sets: through the runtime
    // it goes to the robot as a DO_CHANGE_SPEED, in the core loop to the navigator directly.
    let run = |args: &[&str]| {
        let mut a = vec!["sim", "--json"];
        a.extend_from_slice(args);
        let o = robot(&a);
        let (out, err) = text(&o);
        assert!(o.status.success(), "{args:?}: {err}");
        let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
        assert_eq!(v["reached"], true, "{args:?}: {v}");
        v["time_s"].as_f64().unwrap()
    };
    for direct in [&[][..], &["--direct"]] {
        let free = run(direct);
        let capped = run(&[direct, &["--speed-limit", "0.15"][..]].concat());
        // The paper world's path is about 7.5 m: at 0.15 m/s at most, 50 s at least.
        assert!(
            capped > 50.0 && capped > free,
            "{direct:?}: {capped} s against {free} s"
        );
    }
    for bad in ["0", "nan", "-1", "fast", "1e9"] {
        let flag = format!("--speed-limit={bad}");
        let o = robot(&["sim", flag.as_str()]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(
            text(&o).1.contains("--speed-limit"),
            "{bad}: {}",
            text(&o).1
        );
    }
    let o = robot(&[
        "sim",
        "--speed-limit",
        "0.2",
        "--ground",
        "udpout:127.0.0.1:9",
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn files_an_editor_began_with_a_byte_order_mark_read_as_without_it() {
    const BOM: &str = "\u{feff}";
    let tmp = scratch("bom");
    let dir = tmp.path();
    let with_bom = |name: &str, from: &str| {
        let text = std::fs::read_to_string(repo().join(from)).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, format!("{BOM}{text}")).unwrap();
        path.to_str().unwrap().to_string()
    };
    // A MovingAI map and its scenarios: the same paths as the files without the mark.
    let map = with_bom("arena.map", "tests/data/movingai/arena.map");
    let scen = with_bom("arena.map.scen", "tests/data/movingai/arena.map.scen");
    let plan = |map: &str, scen: &str| {
        let o = robot(&["plan", "--map", map, "--scen", scen, "--octile"]);
        let (out, err) = text(&o);
        assert!(o.status.success(), "{err}");
        out
    };
    assert_eq!(
        plan(&map, &scen),
        plan(
            "tests/data/movingai/arena.map",
            "tests/data/movingai/arena.map.scen"
        )
    );
    // A BARN arena, by its own start and goal.
    let arena = with_bom("world_0_arena.txt", "tests/data/barn/world_0_arena.txt");
    let o = robot(&["sim", "--direct", "--time-limit", "0.1", "--world", &arena]);
    assert!(o.status.code().is_some(), "{}", text(&o).1);
    assert!(text(&o).0.contains("world world_0_arena"), "{:?}", text(&o));
    // A configuration: read, and its errors at the line and column the user sees.
    let cfg = dir.join("bom.toml");
    std::fs::write(&cfg, format!("{BOM}[window]\nwidht = 13\n")).unwrap();
    let o = robot(&["config", "--config", cfg.to_str().unwrap()]);
    let (_, err) = text(&o);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("line 2, column 1"), "{err}");
    std::fs::write(&cfg, format!("{BOM}[window]\nwidth = 11\n")).unwrap();
    let o = robot(&["config", "--config", cfg.to_str().unwrap()]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(out.contains("\nwidth = 11\n"), "{out}");
    // Saved as UTF-16 (as some shells write a redirection): said so, with what to do.
    let utf16: Vec<u8> = "\u{feff}[window]\nwidth = 11\n"
        .encode_utf16()
        .flat_map(u16::to_le_bytes)
        .collect();
    std::fs::write(&cfg, utf16).unwrap();
    let o = robot(&["config", "--config", cfg.to_str().unwrap()]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bom.toml: UTF-16 text") && err.contains("save it as UTF-8"),
        "{err}"
    );
}

/// An output that names a file the command reads, or another of its outputs, is refused before
/// the run, by name, and the file is left as it was: the log once replaced the world's map or
/// the configuration, the results a BARN arena, and a log named as the saved map was lost.
#[test]
fn an_output_that_names_an_input_or_another_output_is_refused() {
    let tmp = scratch("overlap");
    let dir = tmp.path();
    let map = dir.join("ar.map");
    std::fs::copy(repo().join("tests/data/movingai/arena.map"), &map).unwrap();
    let cfg = dir.join("cfg.toml");
    std::fs::write(&cfg, "[goal]\ntolerance = 0.3\n").unwrap();
    let barn = dir.join("barn");
    std::fs::create_dir(&barn).unwrap();
    std::fs::copy(
        repo().join("tests/data/barn/world_0_arena.txt"),
        barn.join("world_0_arena.txt"),
    )
    .unwrap();
    let p = |f: &std::path::Path| f.to_str().unwrap().to_string();
    let arena = barn.join("world_0_arena.txt");
    // The same file by another path: through a link, and with `./` in it.
    let link = dir.join("link.toml");
    std::os::unix::fs::symlink(&cfg, &link).unwrap();
    let dotted = format!("{}/./ar.map", dir.display());
    let sim_map = [
        "sim",
        "--start",
        "1.5,1.5",
        "--goal",
        "8,8",
        "--time-limit",
        "1",
    ];
    let (x_yaml, x_pgm) = (p(&dir.join("x.yaml")), p(&dir.join("x.pgm")));
    let cases: Vec<(Vec<String>, String)> = vec![
        (
            [&sim_map[..], &["--world", &p(&map), "--log", &dotted]]
                .concat()
                .into_iter()
                .map(String::from)
                .collect(),
            format!("cannot write the log to {dotted}: it is the map file this command reads"),
        ),
        (
            [
                "sim",
                "--time-limit",
                "1",
                "--config",
                &p(&cfg),
                "--log",
                &p(&link),
            ]
            .map(String::from)
            .to_vec(),
            format!(
                "cannot write the log to {}: it is the configuration file this command reads",
                p(&link)
            ),
        ),
        (
            [
                "bench",
                "--suites",
                "barn",
                "--barn",
                &p(&barn),
                "--planners",
                "paper",
                "--out",
                &p(&arena),
            ]
            .map(String::from)
            .to_vec(),
            format!(
                "cannot write the results to {}: it is the world file this command reads",
                p(&arena)
            ),
        ),
        (
            [
                "sim",
                "--time-limit",
                "1",
                "--save-map",
                &x_yaml,
                "--log",
                &x_yaml,
            ]
            .map(String::from)
            .to_vec(),
            format!("cannot write the log to {x_yaml}: the map is written there too"),
        ),
        (
            [
                "sim",
                "--time-limit",
                "1",
                "--save-map",
                &x_yaml,
                "--log",
                &x_pgm,
            ]
            .map(String::from)
            .to_vec(),
            format!("cannot write the log to {x_pgm}: the map is written there too"),
        ),
    ];
    for (args, why) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = robot(&args);
        let err = text(&o).1;
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(&why), "{args:?}: {err}");
    }
    // Nothing was written over, and nothing made.
    assert_eq!(
        std::fs::read(&map).unwrap(),
        std::fs::read(repo().join("tests/data/movingai/arena.map")).unwrap()
    );
    assert_eq!(
        std::fs::read_to_string(&cfg).unwrap(),
        "[goal]\ntolerance = 0.3\n"
    );
    assert_eq!(
        std::fs::read(&arena).unwrap(),
        std::fs::read(repo().join("tests/data/barn/world_0_arena.txt")).unwrap()
    );
    assert!(!dir.join("x.yaml").exists() && !dir.join("x.pgm").exists());
    // Two outputs into one device are no file to replace: both go there.
    let o = robot(&[
        "sim",
        "--time-limit",
        "1",
        "--json",
        "--log",
        "/dev/null",
        "--save-map",
        &x_yaml,
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o).1);
}

/// An output that cannot be written is said before the run, which it would otherwise lose
/// after the run: the figure folder of `sim`, `plan` and `bench`, and `bench`'s results file.
#[test]
fn outputs_that_cannot_be_written_are_refused_before_the_run() {
    let tmp = scratch("outputs");
    let dir = tmp.path();
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    let file = file.to_str().unwrap();
    let missing = dir.join("no/such/folder/runs.csv");
    let missing = missing.to_str().unwrap();
    let bench = ["bench", "--suites", "traps", "--planners", "vff"];
    for (args, why) in [
        (
            vec!["sim", "--plot", file],
            format!("cannot create figure directory {file}: a file of that name is there"),
        ),
        (
            vec!["plan", "--map", "paper", "--plot", file],
            format!("cannot create figure directory {file}: a file of that name is there"),
        ),
        (
            [&bench[..], &["--plot", file]].concat(),
            format!("cannot create figure directory {file}: a file of that name is there"),
        ),
        (
            [&bench[..], &["--out", missing]].concat(),
            format!("cannot write the results to {missing}"),
        ),
    ] {
        let o = robot(&args);
        let (out, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(&why), "{args:?}: {err}");
        // Nothing ran: no outcome, no table.
        assert!(out.is_empty(), "{args:?}: {out}");
    }
    // An earlier bench's results stay until a run replaces them, whole.
    let runs = dir.join("runs.csv");
    let earlier = format!("earlier results\n{}\n", "x".repeat(100_000));
    std::fs::write(&runs, &earlier).unwrap();
    let runs = runs.to_str().unwrap();
    let o = robot(&[&bench[..], &["--out", runs, "--plot", file]].concat());
    assert_eq!(o.status.code(), Some(2), "{}", text(&o).1);
    assert_eq!(std::fs::read_to_string(runs).unwrap(), earlier);
    // A results file that was not there is not left behind, empty, by a bench that failed.
    let new = dir.join("new.csv");
    let o = robot(
        &[
            &bench[..],
            &["--out", new.to_str().unwrap(), "--plot", file],
        ]
        .concat(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o).1);
    assert!(!new.exists());
    let o = robot(&[&bench[..], &["--out", runs]].concat());
    assert!(o.status.success(), "{}", text(&o).1);
    let csv = std::fs::read_to_string(runs).unwrap();
    assert!(csv.starts_with("suite,world,planner,"), "{csv}");
    assert_eq!(csv.lines().count(), 1 + 3, "{csv}");
}

/// The map in `yaml` (and its image beside it), read as `robot plan --map` reads it.
fn read_map(yaml: &std::path::Path) -> models::grid::KnownMap {
    let y = models::mapfile::parse_map_yaml(&std::fs::read_to_string(yaml).unwrap()).unwrap();
    let pgm = std::fs::read(yaml.with_file_name(&y.image)).unwrap();
    models::mapfile::known_map_from_pgm(&pgm, &y).unwrap()
}

#[test]
fn sim_saves_the_map_it_built_where_the_world_is_and_plan_reads_it_back() {
    let tmp = scratch("save-map");
    // In a folder that is not there yet, made as `--plot` makes its own.
    let yaml = tmp.path().join("out/learnt.yaml");
    let y = yaml.to_str().unwrap();
    let o = robot(&["sim", "--save-map", y]);
    let (out, err) = text(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let pgm = tmp.path().join("out/learnt.pgm");
    let said = format!("map: {y} and {} (", pgm.display());
    assert!(
        out.lines()
            .any(|l| l.starts_with(&said) && l.ends_with(" cells of 0.2 m)")),
        "{out}"
    );
    // The learnt obstacles are the world's: each within a cell of a wall or a block of the
    // paper world; the cells the sonar saw as free are free in it.
    let learnt = read_map(&yaml);
    let world = models::plant::world::World::paper();
    let (mut obstacles, mut near_wall, mut free, mut truly_free) = (0, 0, 0, 0);
    let image = std::fs::read(&pgm).unwrap();
    let (w, h) = (learnt.blocked.width(), learnt.blocked.height());
    let pixels = &image[image.len() - w * h..];
    for row in 0..h {
        for col in 0..w {
            let (x, y) = learnt.cell_center(row, col);
            let s = learnt.placement.cell_size;
            if learnt.blocked.get(row, col) == Some(&true) {
                obstacles += 1;
                let near = (-1..=1).any(|i| {
                    (-1..=1).any(|j| world.map.is_blocked_at(x + i as f64 * s, y + j as f64 * s))
                });
                near_wall += near as usize;
            } else if pixels[row * w + col] == models::mapfile::MAP_FREE {
                free += 1;
                truly_free += !world.map.is_blocked_at(x, y) as usize;
            }
        }
    }
    assert!(obstacles >= 40, "{obstacles} obstacle cells");
    assert!(free >= 400, "{free} free cells");
    assert_eq!(
        near_wall, obstacles,
        "obstacles away from the world's walls"
    );
    assert!(
        truly_free as f64 >= 0.99 * free as f64,
        "{truly_free} of {free} free cells free in the world"
    );
    // It plans on: from the start to the goal the robot drove.
    let o = robot(&[
        "plan", "--map", y, "--start", "0.9,0.9", "--goal", "5.1,7.1",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o).1);
    assert!(text(&o).0.contains("path length"), "{}", text(&o).0);
    // With --json, standard output is the one JSON object still; the map is written the same.
    let yaml2 = tmp.path().join("again.yml");
    let o = robot(&["sim", "--json", "--save-map", yaml2.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o).1);
    let v: serde_json::Value = serde_json::from_str(text(&o).0.trim()).expect("one JSON object");
    assert_eq!(v["reached"], true);
    assert_eq!(
        std::fs::read(tmp.path().join("again.pgm")).unwrap(),
        image,
        "the same run, the same map"
    );
}

#[test]
fn a_map_that_cannot_be_saved_is_refused_before_the_run_and_a_run_without_one_keeps_the_old() {
    let tmp = scratch("save-map-errors");
    let dir = tmp.path();
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    let missing = file.join("m.yaml");
    let as_dir = dir.join("taken.yaml");
    std::fs::create_dir(&as_dir).unwrap();
    let pgm = dir.join("m.pgm");
    let quoted = dir.join("o'brien.yaml");
    let (missing, as_dir, pgm, quoted) = (
        missing.to_str().unwrap(),
        as_dir.to_str().unwrap(),
        pgm.to_str().unwrap(),
        quoted.to_str().unwrap(),
    );
    for (args, why) in [
        (
            vec!["sim", "--save-map", pgm],
            format!("--save-map takes the map's YAML file, NAME.yaml, and writes its image beside it, NAME.pgm (got {pgm})"),
        ),
        (
            vec!["sim", "--save-map", missing],
            format!("cannot create the map's folder {}", file.display()),
        ),
        (
            vec!["sim", "--save-map", as_dir],
            format!("cannot write the map to {as_dir}: a directory is there"),
        ),
        (
            vec!["sim", "--save-map", quoted],
            "holds '\\'', which its YAML cannot hold".to_string(),
        ),
        (
            vec!["sim", "--planner", "vff", "--save-map", missing],
            "--save-map: the vff planner keeps no map of what the sonar saw".to_string(),
        ),
    ] {
        let o = robot(&args);
        let (out, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(&why), "{args:?}: {err}");
        assert!(out.is_empty(), "{args:?}: {out}");
    }
    assert!(!dir.join("o'brien.pgm").exists());
    // A run in which no goal comes, so the navigator never steps: no map; no file is left
    // behind where there was none, and an earlier map stays as it was.
    let silent = ["sim", "--ground", "udpout:127.0.0.1:9", "--time-limit", "1"];
    let new = dir.join("new.yaml");
    let o = robot(&[&silent[..], &["--save-map", new.to_str().unwrap()]].concat());
    assert_eq!(o.status.code(), Some(1), "{}", text(&o).1);
    assert!(
        text(&o).1.contains(&format!(
            "robot: the sonar changed no cell of the map: no map written to {}",
            new.display()
        )),
        "{}",
        text(&o).1
    );
    assert!(!new.exists() && !dir.join("new.pgm").exists());
    let old = dir.join("old.yaml");
    std::fs::write(&old, "an earlier map\n").unwrap();
    std::fs::write(dir.join("old.pgm"), "its image\n").unwrap();
    let o = robot(&[&silent[..], &["--save-map", old.to_str().unwrap()]].concat());
    assert_eq!(o.status.code(), Some(1), "{}", text(&o).1);
    assert_eq!(std::fs::read_to_string(&old).unwrap(), "an earlier map\n");
    assert_eq!(
        std::fs::read_to_string(dir.join("old.pgm")).unwrap(),
        "its image\n"
    );
}
