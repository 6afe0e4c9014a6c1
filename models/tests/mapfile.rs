//! Map file parsers: good files give the expected maps, malformed ones say what and where.

use models::mapfile::{
    known_map_from_pgm, map_files, parse_map_yaml, parse_movingai_map, parse_pgm, parse_scen,
    MapMode, MAP_FREE, MAP_OCCUPIED, MAP_UNKNOWN,
};
use models::occupancy::{OccupancyGrid, OccupancyParams, SonarReading};

fn data(name: &str) -> Vec<u8> {
    let path = format!("{}/../tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// One malformed input and the exact error message it must give.
fn check(result: Result<impl std::fmt::Debug, impl std::fmt::Display>, expected: &str) {
    match result {
        Ok(v) => panic!("expected error `{expected}`, parsed {v:?}"),
        Err(e) => assert_eq!(e.to_string(), expected),
    }
}

#[test]
fn movingai_map_reads_arena() {
    let text = String::from_utf8(data("movingai/arena.map")).unwrap();
    let map = parse_movingai_map(&text, 0.2).unwrap();
    assert_eq!((map.blocked.width(), map.blocked.height()), (49, 49));
    assert_eq!(map.placement.cell_size, 0.2);
    // Row 1 (the second line of the grid) of arena.map starts with `T.`.
    assert!(map.blocked.get(1, 0).copied().unwrap());
    let row1: Vec<char> = text.lines().nth(5).unwrap().chars().collect();
    for (c, ch) in row1.iter().enumerate() {
        assert_eq!(
            *map.blocked.get(1, c).unwrap(),
            !matches!(ch, '.' | 'G' | 'S')
        );
    }
}

#[test]
fn movingai_map_errors() {
    let ok_head = "type octile\nheight 2\nwidth 3\nmap\n";
    let cases = [
        (
            "type grid\n",
            "line 1: expected `type octile`, found `type grid`",
        ),
        (
            "type octile\nheight x\n",
            "line 2: bad value `x` for height: expected a positive integer",
        ),
        (
            "type octile\nwidth 3\n",
            "line 2: expected `height H`, found `width 3`",
        ),
        (
            "type octile\nheight 2\n",
            "line 3: expected `width W`, found ``",
        ),
        (
            "type octile\nheight 2\nwidth 3\nmop\n",
            "line 4: expected `map`, found `mop`",
        ),
        (
            &format!("{ok_head}...\n.x.\n"),
            "line 6, column 2: unknown map character 'x'",
        ),
        (
            &format!("{ok_head}...\n....\n"),
            "line 6: map row has 4 cells, expected 3",
        ),
        (
            &format!("{ok_head}.@.\n"),
            "line 6: map ends after 1 rows, expected 2",
        ),
        (
            &format!("{ok_head}...\n.@.\n\n@@@\n"),
            "line 8: more rows than the 2 the header declares",
        ),
    ];
    for (text, expected) in cases {
        check(parse_movingai_map(text, 1.0), expected);
    }
    // Blank lines may end the file.
    let map = parse_movingai_map(&format!("{ok_head}.GS\r\n@OT\r\n\r\n\n"), 1.0).unwrap();
    assert_eq!(map.blocked.data(), &[false, false, false, true, true, true]);
    // White space between the header's words and after a row, as an editor may leave it.
    let spaced = "type\toctile \nheight  2\nwidth\t3\nmap \n.GS  \n@OT\t\r\n";
    assert_eq!(parse_movingai_map(spaced, 1.0).unwrap(), map);
    // Before a row it is still a character of the row.
    check(
        parse_movingai_map(&format!("{ok_head} .GS\n@OT\n"), 1.0),
        "line 5, column 1: unknown map character ' '",
    );
}

/// The wrong file given as a map (a binary, or minified text): its line is quoted in part, with
/// its length, not whole.
#[test]
fn a_long_line_is_quoted_cut_with_its_length() {
    let long = "x".repeat(100_000);
    let cut = format!("{}… (100000 characters)", "x".repeat(80));
    check(
        parse_movingai_map(&format!("{long}\n"), 1.0),
        &format!("line 1: expected `type octile`, found `{cut}`"),
    );
    check(
        parse_movingai_map(&format!("type octile\nheight {long}\n"), 1.0),
        &format!("line 2: bad value `{cut}` for height: expected a positive integer"),
    );
    check(
        parse_map_yaml(&format!("{long}\n")),
        &format!("line 1: expected `key: value`, found `{cut}`"),
    );
    check(
        parse_map_yaml(&format!("resolution: {long}\n")),
        &format!("line 1: bad value `{cut}` for resolution: expected a positive number"),
    );
    check(
        parse_scen(&format!("version 1\n{long}\t\t\t\t\t\t\t\t\n")),
        &format!("line 2: bad value `{cut}` for bucket: expected a non-negative integer"),
    );
    check(
        parse_pgm(format!("P5 {long} 1 255\n").as_bytes()),
        &format!("pgm line 1: bad width: `{cut}`"),
    );
}

#[test]
fn a_scenario_length_matches_to_its_printed_decimals_and_a_whole_one_exactly() {
    let row = |expected: &str| {
        let text = format!("version 1\n0\tm.map\t8\t8\t0\t0\t6\t1\t{expected}\n");
        parse_scen(&text).unwrap().remove(0)
    };
    let diag = 5.0 + std::f64::consts::SQRT_2;
    // 8 decimals: within 1e-6 relative.
    assert!(row("6.41421356").matches(diag));
    assert!(!row("6.41421356").matches(diag + 1e-5));
    // 5 decimals, 1.04e-6 relative off for 2 + √2: half a unit of the last one.
    assert!(row("3.41421").matches(2.0 + std::f64::consts::SQRT_2));
    assert!(!row("3.41421").matches(3.4143));
    // A whole number: exact to 1e-6 relative, not to half a unit.
    assert!(row("6").matches(6.0));
    assert!(!row("6").matches(diag));
    assert!(!row("6").matches(6.4));
    assert!(row("0").matches(0.0));
    assert!(!row("0").matches(f64::INFINITY));
}

#[test]
fn scen_reads_and_rejects() {
    let rows =
        parse_scen("version 1\n3\tm.map\t512\t512\t40\t261\t50\t267\t14.24264069\n").unwrap();
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    assert_eq!(
        (
            r.line,
            r.bucket,
            r.map.as_str(),
            r.start_x,
            r.start_y,
            r.goal_x,
            r.goal_y
        ),
        (2, 3, "m.map", 40, 261, 50, 267)
    );
    assert_eq!(r.optimal_length, 14.24264069);
    let cases = [
        (
            "version 2\n",
            "line 1: expected `version 1`, found `version 2`",
        ),
        (
            "version 1\n0\tm\t4\t4\t1\t1\t2\n",
            "line 2: scenario has 7 fields, expected 9",
        ),
        (
            "version 1\n\n0\tm\t4\t4\t1\tq\t2\t2\t1\n",
            "line 3: bad value `q` for start_y: expected a non-negative integer",
        ),
        (
            "version 1\n0\tm\t4\t4\t1\t1\t4\t2\t3\n",
            "line 2: bad value `4` for goal_x: outside the map size the row gives (its fields 3 and 4)",
        ),
        (
            "version 1\n0\tm\t4\t4\t1\t1\t2\t2\tnan\n",
            "line 2: bad value `nan` for optimal_length: expected a non-negative number",
        ),
    ];
    for (text, expected) in cases {
        check(parse_scen(text), expected);
    }
}

const YAML: &str = "image: map.pgm  # the image\nresolution: 0.05\norigin: [-1.5, 2.0, 0.0]\n\
negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

fn y_plain() -> models::mapfile::MapYaml {
    parse_map_yaml(YAML).unwrap()
}

#[test]
fn a_yaml_written_as_one_flow_mapping_reads_as_the_same_keys_a_line() {
    // On one line, and over several with a comment; commas inside the origin's brackets or a
    // quoted name belong to their value.
    let one = "{image: map.pgm, resolution: 0.05, origin: [-1.5, 2.0, 0.0], negate: 0, \
               occupied_thresh: 0.65, free_thresh: 0.196}\n";
    assert_eq!(parse_map_yaml(one).unwrap(), y_plain());
    let several = "# a map\n{\n  image: \"map.pgm\",  # the image\n  resolution: 0.05,\n  \
                   origin: [-1.5,\n  2.0, 0.0], negate: 0,\n  occupied_thresh: 0.65, free_thresh: 0.196,\n}\n";
    assert_eq!(parse_map_yaml(several).unwrap(), y_plain());
    let quoted = one.replace("map.pgm", "'a, b.pgm'");
    assert_eq!(parse_map_yaml(&quoted).unwrap().image, "a, b.pgm");
    // An error names the line its entry begins on; an unclosed mapping, or more after it, its
    // line.
    for (text, want) in [
        (
            several.replace("resolution: 0.05", "resolution: -1"),
            "line 4: bad value `-1` for resolution: expected a positive number",
        ),
        (
            one.replace('}', ""),
            "line 1: expected `key: value`, found `{image: map.pgm",
        ),
        (
            one.replace('}', "}, x"),
            "line 1: expected `key: value`, found `{image: map.pgm",
        ),
        (one.replace("negate: 0, ", ""), "missing key negate"),
    ] {
        let e = parse_map_yaml(&text).unwrap_err().to_string();
        assert!(e.starts_with(want), "{text}: {e}");
    }
}

#[test]
fn yaml_reads_and_rejects() {
    let y = parse_map_yaml(&format!("{YAML}mode: trinary\nunknown_key: whatever\n")).unwrap();
    assert_eq!(y.image, "map.pgm");
    assert_eq!(y.resolution, 0.05);
    assert_eq!(y.origin, [-1.5, 2.0, 0.0]);
    assert!(!y.negate);
    assert_eq!(
        (y.occupied_thresh, y.free_thresh, y.mode),
        (0.65, 0.196, MapMode::Trinary)
    );
    // The origin as a block sequence, as a YAML writer may lay it out, comments and all.
    let block = YAML.replace(
        "[-1.5, 2.0, 0.0]",
        "# x, y, yaw\n  - -1.5\n  -   2.0 # m\n  -\t0.0\nnegate_unused: 1",
    );
    assert_eq!(parse_map_yaml(&block).unwrap(), y_plain());
    let nav2 =
        parse_map_yaml(&String::from_utf8(data("nav2_bench/100by100_10.yaml")).unwrap()).unwrap();
    assert!(nav2.negate);
    let cases = [
        (
            YAML.replace("0.05", "-1"),
            "line 2: bad value `-1` for resolution: expected a positive number",
        ),
        (
            YAML.replace("[-1.5, 2.0, 0.0]", "[1, 2]"),
            "line 3: bad value `[1, 2]` for origin: expected [x, y, yaw]",
        ),
        (
            YAML.replace("[-1.5, 2.0, 0.0]", "\n  - 1\n  - two\n  - 0"),
            "line 3: bad value `[1, two, 0]` for origin: expected [x, y, yaw]",
        ),
        (
            YAML.replace("[-1.5, 2.0, 0.0]", ""),
            "line 3: bad value `[]` for origin: expected [x, y, yaw]",
        ),
        (
            YAML.replace("negate: 0", "negate: maybe"),
            "line 4: bad value `maybe` for negate: expected 0 or 1",
        ),
        (
            YAML.replace("0.65", "1.5"),
            "line 5: bad value `1.5` for occupied_thresh: expected a number in [0, 1]",
        ),
        (
            YAML.replace("free_thresh: 0.196", "free_thresh"),
            "line 6: expected `key: value`, found `free_thresh`",
        ),
        (
            YAML.replace("free_thresh: 0.196\n", ""),
            "missing key free_thresh",
        ),
        (
            YAML.replace("free_thresh: 0.196", "free_thresh: 0.9"),
            "line 6: bad value `0.9` for free_thresh: must be below occupied_thresh",
        ),
        (format!("{YAML}negate: 1\n"), "line 7: duplicate key negate"),
        (
            format!("{YAML}mode: fancy\n"),
            "line 7: bad value `fancy` for mode: expected trinary, scale or raw",
        ),
    ];
    for (text, expected) in cases {
        check(parse_map_yaml(&text), expected);
    }
}

#[test]
fn pgm_p2_p5_and_16_bit() {
    let p2 = parse_pgm(b"P2\n# comment\n3 2\n255\n0 128 255\n255 0 7\n").unwrap();
    assert_eq!(p2.pixels.data(), &[0, 128, 255, 255, 0, 7]);
    let mut p5 = b"P5 3 2 255\n".to_vec();
    p5.extend([0, 128, 255, 255, 0, 7]);
    assert_eq!(parse_pgm(&p5).unwrap(), p2);
    let mut p16 = b"P5\n2 1\n65535\n".to_vec();
    p16.extend([0xff, 0xff, 0x01, 0x02]);
    assert_eq!(parse_pgm(&p16).unwrap().pixels.data(), &[65535, 0x0102]);

    // negate 0: dark is occupied; p = (255 - v) / 255 > 0.65 means v < 89.25.
    let yaml = parse_map_yaml(YAML).unwrap();
    let map = known_map_from_pgm(&p5, &yaml).unwrap();
    assert_eq!(map.blocked.data(), &[true, false, false, false, true, true]);
    assert_eq!(
        (map.placement.origin_x, map.placement.origin_y),
        (-1.5, 2.0)
    );
    let negated = parse_map_yaml(&YAML.replace("negate: 0", "negate: 1")).unwrap();
    let map = known_map_from_pgm(&p5, &negated).unwrap();
    assert_eq!(
        map.blocked.data(),
        &[false, false, true, true, false, false]
    );
}

#[test]
fn a_p5_header_with_windows_line_ends_is_read_from_after_its_cr_lf_or_refused_when_unclear() {
    let pixels = [10u8, 0, 13, 255, 10, 7];
    let mut unix = b"P5\n3 2\n255\n".to_vec();
    unix.extend(pixels);
    let mut windows = b"P5\r\n3 2\r\n255\r\n".to_vec();
    windows.extend(pixels);
    // Not shifted by the LF: the same image.
    assert_eq!(parse_pgm(&windows).unwrap(), parse_pgm(&unix).unwrap());
    assert_eq!(
        parse_pgm(&windows).unwrap().pixels.data(),
        &[10, 0, 13, 255, 10, 7]
    );
    // A CR alone ends the header as a single whitespace may, and a first pixel 10 after it is
    // a pixel.
    let mut cr = b"P5 3 2 255\r".to_vec();
    cr.extend(pixels);
    assert_eq!(parse_pgm(&cr).unwrap(), parse_pgm(&unix).unwrap());
    // The file converted to Windows line ends whole: every pixel 10 became 13 10, so more
    // bytes follow than the pixels and the LF, and where the pixels begin cannot be told.
    let converted: Vec<u8> = unix
        .iter()
        .flat_map(|&b| {
            if b == b'\n' {
                vec![b'\r', b'\n']
            } else {
                vec![b]
            }
        })
        .collect();
    check(
        parse_pgm(&converted),
        "pgm pixel data: the header ends in CR LF, and 8 bytes follow it for the 6 of 3×2 \
         pixels, so where they start is unclear (a file converted to Windows line ends has its \
         binary pixels changed too)",
    );
}

#[test]
fn raw_mode_reads_percent_and_takes_values_above_100_as_unknown() {
    let raw = parse_map_yaml(&format!("{YAML}mode: raw\n")).unwrap();
    // Percent 0, 50, 65, 66, 100 and the unknowns 101 and 255; blocked above 65 %. Negate has
    // no say in raw mode.
    let mut p5 = b"P5 7 1 255\n".to_vec();
    p5.extend([0, 50, 65, 66, 100, 101, 255]);
    let want = [false, false, false, true, true, false, false];
    assert_eq!(known_map_from_pgm(&p5, &raw).unwrap().blocked.data(), &want);
    let negated = parse_map_yaml(&format!(
        "{}mode: raw\n",
        YAML.replace("negate: 0", "negate: 1")
    ))
    .unwrap();
    assert_eq!(
        known_map_from_pgm(&p5, &negated).unwrap().blocked.data(),
        &want
    );
    // A 16-bit image: the percent of 255 · v / 65535, rounded (25 700 is 100.0004 %, 26 000 is
    // 101.2 %).
    let mut p16 = b"P5 3 1 65535\n".to_vec();
    for v in [17_000u16, 25_700, 26_000] {
        p16.extend(v.to_be_bytes());
    }
    assert_eq!(
        known_map_from_pgm(&p16, &raw).unwrap().blocked.data(),
        &[true, true, false]
    );
}

#[test]
fn pgm_errors() {
    let cases: [(&[u8], &str); 6] = [
        (b"P6 1 1 255\n\0", "pgm line 1: bad magic: P6"),
        (b"P5\n0 1\n255\n", "pgm line 2: bad width: `0`"),
        (b"P5\n2\n", "pgm line 3: bad height: end of file"),
        (b"P2\n2 1\n99999\n", "pgm line 3: bad maxval: `99999`"),
        (
            b"P5 2 2 255\n\x01\x02\x03",
            "pgm pixel data: expected 4 bytes for 2×2 pixels, found 3",
        ),
        (
            b"P2 2 1 15\n3\n16\n",
            "pgm pixel data: line 3: sample 1 is `16`, expected an integer ≤ 15",
        ),
    ];
    for (bytes, expected) in cases {
        check(parse_pgm(bytes), expected);
    }
}

#[test]
fn nav2_bench_map() {
    let yaml =
        parse_map_yaml(&String::from_utf8(data("nav2_bench/100by100_10.yaml")).unwrap()).unwrap();
    let map = known_map_from_pgm(&data("nav2_bench/100by100_10.pgm"), &yaml).unwrap();
    assert_eq!((map.blocked.width(), map.blocked.height()), (2000, 2000));
    assert_eq!(map.placement.cell_size, 0.05);
    // The image holds 413 060 pixels of 255 (occupied with negate: 1) and the rest 0.
    assert_eq!(map.blocked.data().iter().filter(|&&b| b).count(), 413_060);
}

/// A grid that has seen a wall along y = −1.3 m from x = −2 to 1 m, from a robot driving along
/// y = −0.2 m with a sonar looking south (echoes) and one looking north (no echo): obstacles,
/// free and unknown cells, at negative cell coordinates too.
fn seen_grid() -> OccupancyGrid {
    let mut g = OccupancyGrid::new(OccupancyParams::default()).unwrap();
    for k in 0..60 {
        let x = -2.0 + 0.05 * k as f64;
        for (direction, range) in [(-std::f64::consts::FRAC_PI_2, 1.1), (1.4, 3.0)] {
            g.integrate(&SonarReading {
                origin_x: x,
                origin_y: -0.2,
                direction,
                fov: 0.26,
                range,
                min_range: 0.05,
                max_range: 3.0,
            })
            .unwrap();
        }
    }
    g
}

#[test]
fn a_learnt_map_reads_back_with_its_obstacles_in_place() {
    let g = seen_grid();
    let files = map_files(&g, "learnt.pgm").unwrap().expect("a map");
    let yaml = parse_map_yaml(&files.yaml).unwrap();
    assert_eq!(yaml.image, "learnt.pgm");
    assert_eq!(yaml.mode, MapMode::Trinary);
    let map = known_map_from_pgm(&files.pgm, &yaml).unwrap();
    let b = g.bounds().unwrap();
    let (w, h) = (
        (b.ix_max - b.ix_min + 1) as usize,
        (b.iy_max - b.iy_min + 1) as usize,
    );
    assert_eq!(files.size, (w, h));
    assert_eq!((map.blocked.width(), map.blocked.height()), (w, h));
    let mut obstacles = 0;
    for iy in b.iy_min..=b.iy_max {
        for ix in b.ix_min..=b.ix_max {
            // The cell's centre, in the world, falls in a cell of the map read back that is
            // blocked exactly when the grid's cell is an obstacle.
            let (x, y) = g.cell_center(ix, iy);
            let (row, col) = map.cell_of(x, y).expect("inside the map");
            assert_eq!((col as i64, row as i64), (ix - b.ix_min, b.iy_max - iy));
            assert_eq!(
                map.is_blocked_at(x, y),
                g.is_obstacle(ix, iy),
                "cell ({ix}, {iy})"
            );
            obstacles += g.is_obstacle(ix, iy) as usize;
        }
    }
    // The wall, and nothing else, is the obstacle: about 3 m of it, at y in [−1.4, −1.2).
    assert!(obstacles >= 10, "{obstacles} obstacle cells");
    for iy in b.iy_min..=b.iy_max {
        for ix in b.ix_min..=b.ix_max {
            if g.is_obstacle(ix, iy) {
                assert!((-8..=-6).contains(&iy), "obstacle at ({ix}, {iy})");
            }
        }
    }
    // All three kinds of pixel are there, each as the saver writes it.
    let pixels = &files.pgm[files.pgm.len() - w * h..];
    for kind in [MAP_OCCUPIED, MAP_FREE, MAP_UNKNOWN] {
        assert!(pixels.contains(&kind), "no pixel {kind}");
    }
    assert!(pixels
        .iter()
        .all(|p| [MAP_OCCUPIED, MAP_FREE, MAP_UNKNOWN].contains(p)));
}

#[test]
fn a_learnt_map_is_written_as_map_server_writes_one() {
    let mut g = OccupancyGrid::new(OccupancyParams::default()).unwrap();
    // One echo straight ahead, east, from (0.1, 0.1): the beam clears the cells before the
    // range and marks the echo's cell (1 m on, in cell (5, 0)).
    g.integrate(&SonarReading {
        origin_x: 0.1,
        origin_y: 0.1,
        direction: 0.0,
        fov: 0.05,
        range: 1.0,
        min_range: 0.05,
        max_range: 3.0,
    })
    .unwrap();
    let b = g.bounds().unwrap();
    let files = map_files(&g, "a map #1: east.pgm").unwrap().unwrap();
    let s = 0.2;
    assert_eq!(
        files.yaml,
        format!(
            "image: 'a map #1: east.pgm'\nmode: trinary\nresolution: 0.2\norigin: [{}, {}, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
            b.ix_min as f64 * s,
            b.iy_min as f64 * s
        )
    );
    // The name with its `#` and `:` reads back whole.
    assert_eq!(
        parse_map_yaml(&files.yaml).unwrap().image,
        "a map #1: east.pgm"
    );
    let (w, h) = files.size;
    let header = format!("P5\n{w} {h}\n255\n");
    assert!(files.pgm.starts_with(header.as_bytes()));
    assert_eq!(files.pgm.len(), header.len() + w * h);
    let pgm = parse_pgm(&files.pgm).unwrap();
    assert_eq!(pgm.maxval, 255);
    // Row 0 is the top (the largest y); the echo's cell is black.
    let (ix, iy) = (5, 0);
    let (row, col) = ((b.iy_max - iy) as usize, (ix - b.ix_min) as usize);
    assert_eq!(pgm.pixels.get(row, col), Some(&u16::from(MAP_OCCUPIED)));
    assert!(g.is_obstacle(ix, iy));
}

#[test]
fn a_grid_that_saw_nothing_has_no_map_and_bad_image_names_are_refused() {
    let g = OccupancyGrid::new(OccupancyParams::default()).unwrap();
    assert_eq!(map_files(&g, "m.pgm"), Ok(None));
    let g = seen_grid();
    assert_eq!(
        map_files(&g, ""),
        Err("the map's image has no name".to_string())
    );
    assert_eq!(
        map_files(&g, "o'brien.pgm"),
        Err("the map's image name \"o'brien.pgm\" holds '\\'', which its YAML cannot hold: name it otherwise".to_string())
    );
    assert!(map_files(&g, "two\nlines.pgm")
        .unwrap_err()
        .contains("holds '\\n'"));
}
