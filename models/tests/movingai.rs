//! Every scenario of two MovingAI maps: the octile potential gives the published optimal length.

use models::dijkstra::{descend_path, path_length, CostGrid, Dijkstra};
use models::mapfile::{parse_movingai_map, parse_scen};

fn data(name: &str) -> String {
    let path = format!(
        "{}/../tests/data/movingai/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// Runs every row of `scen` on `map` with cost 1 per cell (octile metric, no bells).
fn check(map: &str, scen: &str, expected_rows: usize) {
    let known = parse_movingai_map(&data(map), 1.0).unwrap();
    let scen_text = data(scen);
    let rows = parse_scen(&scen_text).unwrap();
    assert_eq!(rows.len(), expected_rows);
    let lines: Vec<&str> = scen_text.lines().collect();
    let grid = CostGrid::from_blocked(&known.blocked, 1.0).unwrap();
    let w = grid.width();
    let mut dijkstra = Dijkstra::new();
    let mut potential = Vec::new();
    for row in &rows {
        assert_eq!((row.map_width, row.map_height), (w, grid.height()));
        let start = row.start_y * w + row.start_x;
        let goal = row.goal_y * w + row.goal_x;
        let length = dijkstra
            .potential_until(&grid, start, goal, &mut potential)
            .unwrap();
        let expected = row.optimal_length;
        // arena.map.scen prints 5 decimals (3.41421 for 2 + sqrt 2), which is 1.04e-6 relative
        // off; allow half a unit of the last printed digit, or 1e-6 relative, whichever is more.
        let text = lines[row.line - 1].rsplit('\t').next().unwrap_or("");
        let decimals = text.split_once('.').map_or(0, |(_, f)| f.trim().len()) as i32;
        let printed = 0.5 * 10f64.powi(-decimals) * (1.0 + 1e-9);
        let tolerance = (1e-6 * expected).max(printed);
        assert!(
            (length - expected).abs() <= tolerance,
            "{scen} line {}: length {length}, expected {expected}",
            row.line
        );
        // Following the potential back gives a path of that length.
        let path = descend_path(&grid, &potential, goal).unwrap();
        assert_eq!(path.last(), Some(&start));
        let walked = path_length(&grid, &path).unwrap();
        assert!((walked - length).abs() <= 1e-9 * length.max(1.0));
    }
}

#[test]
fn arena_all_scenarios() {
    check("arena.map", "arena.map.scen", 160);
}

#[test]
fn random512_all_scenarios() {
    check("random512-25-0.map", "random512-25-0.map.scen", 100);
}
