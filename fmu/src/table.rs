//! The CSV tables of the FMUs' recorded inputs and reference results (`fmu/reference/`): a
//! header of column names, then rows of numbers.

use crate::spec::ModelSpec;
use models::config::Config;

/// The navigator FMU's inputs that the plant drives, for the configuration `cfg`: the pose, the
/// goal and the ranges, in the order of their value references, as `spec.rs` declares them; the
/// columns of its recorded inputs. Not `speed_limit`, which stands for an operator's setting
/// and keeps its start value unless a user sets it.
pub fn nav_input_names(cfg: &Config) -> Vec<String> {
    let spec = ModelSpec::navigator(cfg);
    spec.driven_inputs()
        .iter()
        .map(|v| v.name.clone())
        .collect()
}

/// The columns `names` of the table `text`, row by row, in the order of `names`. An error
/// names the missing column, or the line (counted from 1, the header's) that is not all numbers
/// or has another number of fields than the header.
pub fn select_columns<S: AsRef<str>>(text: &str, names: &[S]) -> Result<Vec<Vec<f64>>, String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or("empty table: no header")?
        .split(',')
        .map(str::trim)
        .collect();
    let cols = names
        .iter()
        .map(|n| {
            let n = n.as_ref();
            header
                .iter()
                .position(|h| *h == n)
                .ok_or_else(|| format!("no column {n}"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    lines
        .enumerate()
        .map(|(i, line)| {
            let v: Vec<f64> = line
                .split(',')
                .map(|s| s.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|e| format!("line {}: not a number ({e})", i + 2))?;
            if v.len() != header.len() {
                return Err(format!(
                    "line {}: {} fields, expected {}",
                    i + 2,
                    v.len(),
                    header.len()
                ));
            }
            Ok(cols.iter().map(|&c| v[c]).collect())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_come_in_the_order_asked() {
        let t = "a,b,c\n1,2,3\n4,5,6\n";
        assert_eq!(
            select_columns(t, &["c", "a"]),
            Ok(vec![vec![3.0, 1.0], vec![6.0, 4.0]])
        );
        assert_eq!(select_columns(t, &["b"; 0]).map(|r| r.len()), Ok(2));
    }

    #[test]
    fn bad_tables_name_what_is_wrong() {
        assert_eq!(
            select_columns("", &["a"]),
            Err("empty table: no header".into())
        );
        assert_eq!(
            select_columns("a,b\n1,2\n", &["x"]),
            Err("no column x".into())
        );
        let e = select_columns("a,b\n1,2\n1,z\n", &["a"]).unwrap_err();
        assert!(e.starts_with("line 3: not a number"), "{e}");
        assert_eq!(
            select_columns("a,b\n1,2,3\n", &["a"]),
            Err("line 2: 3 fields, expected 2".into())
        );
    }

    #[test]
    fn the_navigator_inputs_are_pose_goal_and_sonars() {
        let mut cfg = Config::default();
        cfg.sonar.mounts.truncate(2);
        let n = nav_input_names(&cfg);
        assert_eq!(
            n,
            ["x", "y", "theta", "goal_x", "goal_y", "sonar[1]", "sonar[2]"]
        );
    }
}
