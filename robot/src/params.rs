//! The runtime's settings: the `[runtime]` table of the configuration file (rates, timeouts,
//! failsafe action, mission limits, start pose, geodetic origin), every key with a default.

use models::text::Num;
use serde::{Deserialize, Serialize};

/// What the robot does when the ground station's heartbeat stops in GUIDED or AUTO.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum GroundLossAction {
    /// Switch to HOLD (wheels stopped) and resume the mode when the heartbeat returns.
    #[default]
    Hold,
    /// Carry on.
    Continue,
    /// Drive back to the start (RTL), and stay there: the station's command is over.
    Rtl,
}

/// The `[runtime]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeParams {
    /// Navigator steps per second, at most (default 50); the board's readings pace the steps.
    pub control_rate_hz: f64,
    /// Board readings (DISTANCE_SENSOR, WHEEL_DISTANCE) older than this stop the wheels, s
    /// (default 0.5).
    pub board_timeout_s: f64,
    /// A board heartbeat older than this stops the wheels, s (default 2).
    pub board_heartbeat_timeout_s: f64,
    /// A ground heartbeat older than this triggers `ground_loss_action` in GUIDED or AUTO, s
    /// (default 5).
    pub ground_timeout_s: f64,
    /// `hold` (default), `continue` or `rtl` (drive back to the start).
    pub ground_loss_action: GroundLossAction,
    /// MANUAL_CONTROL input older than this stops the wheels in MANUAL, s (default 0.5).
    pub manual_timeout_s: f64,
    /// Time to wait for each mission item during an upload, s (default 1.5).
    pub mission_item_timeout_s: f64,
    /// Requests of one mission item before the upload is abandoned (default 5).
    pub mission_retries: u32,
    /// Most waypoints a mission holds (default 500).
    pub mission_max_items: u16,
    /// Rate of LOCAL_POSITION_NED, ATTITUDE and NAV_CONTROLLER_OUTPUT, Hz (default 4).
    pub telemetry_rate_hz: f64,
    /// Start pose of dead reckoning in the world frame: x, y (m), θ (rad) (default 0, 0, 0).
    #[serde(with = "models::config::exact_len")]
    pub start: [f64; 3],
    /// Latitude and longitude of the world frame's origin, for missions in global frames and
    /// HOME_POSITION, degrees (default 0, 0).
    #[serde(with = "models::config::exact_len")]
    pub origin: [f64; 2],
}

impl Default for RuntimeParams {
    fn default() -> Self {
        RuntimeParams {
            control_rate_hz: 50.0,
            board_timeout_s: 0.5,
            board_heartbeat_timeout_s: 2.0,
            ground_timeout_s: 5.0,
            ground_loss_action: GroundLossAction::Hold,
            manual_timeout_s: 0.5,
            mission_item_timeout_s: 1.5,
            mission_retries: 5,
            mission_max_items: 500,
            telemetry_rate_hz: 4.0,
            start: [0.0, 0.0, 0.0],
            origin: [0.0, 0.0],
        }
    }
}

impl RuntimeParams {
    /// Checks every value; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        // The bounds of the command lines' seconds and rates: a rate of 1e300 Hz would send
        // telemetry on every wake-up, one of 1e-300 Hz would never step.
        let (secs, hz) = (crate::args::MAX_SECONDS, crate::args::MAX_RATE_HZ);
        for (name, v, max, unit) in [
            ("control_rate_hz", self.control_rate_hz, hz, "Hz"),
            ("board_timeout_s", self.board_timeout_s, secs, "s"),
            (
                "board_heartbeat_timeout_s",
                self.board_heartbeat_timeout_s,
                secs,
                "s",
            ),
            ("ground_timeout_s", self.ground_timeout_s, secs, "s"),
            ("manual_timeout_s", self.manual_timeout_s, secs, "s"),
            (
                "mission_item_timeout_s",
                self.mission_item_timeout_s,
                secs,
                "s",
            ),
            ("telemetry_rate_hz", self.telemetry_rate_hz, hz, "Hz"),
        ] {
            if !crate::args::within(v, max) {
                return Err(format!(
                    "runtime.{name} must be in (0, {max}] {unit} (got {})",
                    Num(v)
                ));
            }
        }
        // A board cycle must come well within the board timeout, as on the command line.
        if self.control_rate_hz < crate::args::MIN_RATE_HZ {
            return Err(format!(
                "runtime.control_rate_hz must be in [{}, {hz}] Hz: a step must come well within the board timeout (got {})",
                crate::args::MIN_RATE_HZ,
                Num(self.control_rate_hz)
            ));
        }
        if self.mission_retries == 0 {
            return Err("runtime.mission_retries must be at least 1".into());
        }
        if self
            .start
            .iter()
            .chain(&self.origin)
            .any(|v| !v.is_finite())
        {
            return Err("runtime.start and runtime.origin must be finite".into());
        }
        if self.origin[0].abs() > 89.0 || self.origin[1].abs() > 180.0 {
            return Err(format!(
                "runtime.origin must be a latitude in [-89, 89] and a longitude in [-180, 180] (got {:?})",
                self.origin
            ));
        }
        Ok(())
    }
}

/// Splits a configuration document into the navigator's configuration and the `[runtime]`
/// table; unknown keys in either are an error that names them.
/// Errors name the line of `text` they are on, in either part.
pub fn parse_config(text: &str) -> Result<(models::config::Config, RuntimeParams), String> {
    use models::config::toml_error;
    let mut root = toml::de::DeTable::parse(text).map_err(|e| toml_error(e, text))?;
    let runtime = match root.get_mut().remove("runtime") {
        Some(v) => {
            let rt = RuntimeParams::deserialize(toml::de::ValueDeserializer::from(v))
                .map_err(|e| format!("in [runtime]: {}", toml_error(e, text)))?;
            rt.validate()?;
            rt
        }
        None => RuntimeParams::default(),
    };
    let cfg = models::config::Config::from_document(root, text).map_err(|e| e.to_string())?;
    Ok((cfg, runtime))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runtime_table_is_optional_and_checked() {
        let (cfg, rt) = parse_config("").expect("empty");
        assert_eq!(rt, RuntimeParams::default());
        assert_eq!(cfg, models::config::Config::default());
        let (_, rt) = parse_config(
            "[runtime]\nground_timeout_s = 2.5\nground_loss_action = \"continue\"\n[goal]\ntolerance = 0.3\n",
        )
        .expect("parses");
        assert_eq!(rt.ground_timeout_s, 2.5);
        assert_eq!(rt.ground_loss_action, GroundLossAction::Continue);
        let e = parse_config("[runtime]\nbogus = 1\n").unwrap_err();
        assert!(e.contains("bogus"), "{e}");
        let e = parse_config("[runtime]\nboard_timeout_s = -1\n").unwrap_err();
        assert!(e.contains("board_timeout_s"), "{e}");
        let e = parse_config("[runtime]\ntelemetry_rate_hz = 1e300\n").unwrap_err();
        assert!(
            e.contains("telemetry_rate_hz") && e.contains("10000"),
            "{e}"
        );
        let e = parse_config("[runtime]\nground_timeout_s = 1e12\n").unwrap_err();
        assert!(e.contains("ground_timeout_s"), "{e}");
        let e = parse_config("[robot]\nwheelbase = 1\n").unwrap_err();
        assert!(e.contains("wheelbase"), "{e}");
    }

    /// The robot's own configuration file holds `[runtime]`; an error in either part names the
    /// line of the file it is on. (The navigator's part was written out again without
    /// `[runtime]` and parsed, and its errors numbered the lines of that text.)
    #[test]
    fn errors_name_the_line_of_the_file_in_either_part() {
        let text = "# the AGV\n\n[runtime]\ntelemetry_rate_hz = 4.0\n\n[sonar]\nfov = \"wide\"\n";
        let e = parse_config(text).unwrap_err();
        assert!(e.starts_with("TOML parse error at line 7, column 7"), "{e}");
        assert!(e.contains("7 | fov = \"wide\""), "{e}");
        let text = "[goal]\ntolerance = 0.3\n\n[runtime]\nground_loss_action = 3\n";
        let e = parse_config(text).unwrap_err();
        assert!(
            e.starts_with("in [runtime]: TOML parse error at line 5, column 22"),
            "{e}"
        );
        // Dotted keys, and the runtime table before the navigator's, too.
        let text = "runtime.ground_timeout_s = 2.0\n[robot]\nradius = \"big\"\n";
        let e = parse_config(text).unwrap_err();
        assert!(
            e.starts_with("TOML parse error at line 3, column 10"),
            "{e}"
        );
        let (_, rt) = parse_config("runtime.ground_timeout_s = 2.0\n").expect("parses");
        assert_eq!(rt.ground_timeout_s, 2.0);
    }

    /// A value of the wrong type is told in words, not by the Rust type it is read into, and a
    /// huge number as it was typed, in either part of the file.
    #[test]
    fn a_wrong_type_is_told_in_words() {
        for (text, said) in [
            (
                "[window]\nwidth = 13.0\n",
                "floating point `13.0`, expected a whole number, 0 or more",
            ),
            (
                "[window]\nwidth = -1\n",
                "integer `-1`, expected a whole number, 0 or more",
            ),
            (
                "[grid]\ncell_size = \"a\"\n",
                "string \"a\", expected a number",
            ),
            (
                "[window]\nwidth = 1e99\n",
                "floating point `1e99`, expected a whole number, 0 or more",
            ),
            (
                "[runtime]\ncontrol_rate_hz = \"fast\"\n",
                "string \"fast\", expected a number",
            ),
            // A whole number too large for its key says the key's range.
            (
                "[runtime]\nmission_max_items = 65536\n",
                "integer `65536`, expected a whole number from 0 to 65535",
            ),
            (
                "[traps]\nmax_replans = 100000000000\n",
                "integer `100000000000`, expected a whole number from 0 to 4294967295",
            ),
            // Arrays of a fixed length take that many numbers, no more (the rest was dropped)
            // and no fewer.
            (
                "[runtime]\nstart = [1.0, 2.0, 0.5, 9.0]\n",
                "expected an array of 3 numbers, found 4",
            ),
            (
                "[runtime]\norigin = [1.0]\n",
                "expected an array of 2 numbers, found 1",
            ),
            (
                "[[fuzzy.heading.phi.terms]]\nname = \"NB\"\ntrap = [0.0, 1.0, 2.0, 3.0, 4.0]\n",
                "expected an array of 4 numbers, found 5",
            ),
        ] {
            let e = parse_config(text).unwrap_err();
            assert!(e.contains(said), "{text}: {e}");
            assert!(!e.contains("usize") && !e.contains("f64"), "{text}: {e}");
        }
    }
}
