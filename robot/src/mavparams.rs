//! The robot's settings as MAVLink parameters (the parameter protocol that ground stations run
//! on connecting): the `[runtime]` table's rates, timeouts and mission limits, which a ground
//! station may set while the robot runs, and the navigator's geometry, read-only (it is built
//! from the configuration file when the robot starts). Every value is a REAL32.

use crate::params::{GroundLossAction, RuntimeParams};
use models::config::{Config, PlannerKind};

/// How a parameter is read and, when writable, written.
#[derive(Clone, Copy)]
enum Access {
    /// A `[runtime]` setting, checked with the others before it is taken.
    Runtime(
        fn(&RuntimeParams) -> f64,
        fn(&mut RuntimeParams, f64) -> Result<(), String>,
    ),
    /// A value of the navigator's configuration.
    ReadOnly(fn(&Config) -> f64),
}

/// One parameter: its id (at most 16 characters) and access.
#[derive(Clone, Copy)]
pub struct Param {
    /// The MAVLink param_id.
    pub id: &'static str,
    access: Access,
}

impl Param {
    /// Whether a ground station may set it.
    pub fn writable(&self) -> bool {
        matches!(self.access, Access::Runtime(..))
    }

    /// Its value now.
    pub fn value(&self, rt: &RuntimeParams, cfg: &Config) -> f32 {
        match self.access {
            Access::Runtime(get, _) => get(rt) as f32,
            Access::ReadOnly(get) => get(cfg) as f32,
        }
    }

    /// The runtime settings with this parameter set to `value`, checked whole; an error short
    /// enough for a STATUSTEXT (50 characters) that says why not: read-only, not a whole
    /// number, out of range.
    pub fn set(&self, rt: &RuntimeParams, value: f32) -> Result<RuntimeParams, String> {
        let Access::Runtime(_, set) = self.access else {
            return Err(format!("{} is read-only", self.id));
        };
        let mut next = rt.clone();
        let shown = short(value);
        set(&mut next, value as f64).map_err(|e| format!("{}: {shown} {e}", self.id))?;
        next.validate()
            .map_err(|_| format!("{}: {shown} is out of range", self.id))?;
        Ok(next)
    }
}

/// `v` in a few characters: in exponent form when it is huge or tiny.
fn short(v: f32) -> String {
    let a = v.abs();
    if a.is_finite() && a != 0.0 && !(1e-3..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// A whole number in [lo, hi].
fn whole(v: f64, lo: f64, hi: f64) -> Result<f64, String> {
    if v.fract() == 0.0 && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("is not a whole number in [{lo}, {hi}]"))
    }
}

/// A runtime parameter of type f64 that `validate` checks.
macro_rules! real {
    ($id:literal, $field:ident) => {
        Param {
            id: $id,
            access: Access::Runtime(
                |rt| rt.$field,
                |rt, v| {
                    rt.$field = v;
                    Ok(())
                },
            ),
        }
    };
}

/// A read-only value of the configuration.
macro_rules! config {
    ($id:literal, $get:expr) => {
        Param {
            id: $id,
            access: Access::ReadOnly($get),
        }
    };
}

/// Every parameter, in index order.
pub const PARAMS: &[Param] = &[
    real!("CTRL_RATE_HZ", control_rate_hz),
    real!("TELEM_RATE_HZ", telemetry_rate_hz),
    real!("BRD_TIMEOUT", board_timeout_s),
    real!("BRD_HB_TIMEOUT", board_heartbeat_timeout_s),
    real!("GCS_TIMEOUT", ground_timeout_s),
    Param {
        id: "GCS_LOSS_ACT",
        access: Access::Runtime(
            |rt| match rt.ground_loss_action {
                GroundLossAction::Hold => 0.0,
                GroundLossAction::Continue => 1.0,
                GroundLossAction::Rtl => 2.0,
            },
            |rt, v| {
                rt.ground_loss_action = match whole(v, 0.0, 2.0)? {
                    0.0 => GroundLossAction::Hold,
                    1.0 => GroundLossAction::Continue,
                    _ => GroundLossAction::Rtl,
                };
                Ok(())
            },
        ),
    },
    real!("MAN_TIMEOUT", manual_timeout_s),
    real!("MIS_ITEM_TIMEOUT", mission_item_timeout_s),
    Param {
        id: "MIS_RETRIES",
        access: Access::Runtime(
            |rt| rt.mission_retries as f64,
            |rt, v| {
                rt.mission_retries = whole(v, 1.0, 1000.0)? as u32;
                Ok(())
            },
        ),
    },
    Param {
        id: "MIS_MAX_ITEMS",
        access: Access::Runtime(
            |rt| rt.mission_max_items as f64,
            |rt, v| {
                rt.mission_max_items = whole(v, 0.0, u16::MAX as f64)? as u16;
                Ok(())
            },
        ),
    },
    config!("NAV_PLANNER", |c| match c.planner {
        PlannerKind::Fallback => 0.0,
        PlannerKind::Paper => 1.0,
        PlannerKind::Vff => 2.0,
    }),
    config!("WHEEL_BASE", |c| c.robot.wheel_base),
    config!("MAX_WHEEL_SPEED", |c| c.robot.max_wheel_speed),
    config!("ROBOT_RADIUS", |c| c.robot.radius),
    config!("GOAL_TOLERANCE", |c| c.goal.tolerance),
    config!("GRID_CELL_SIZE", |c| c.grid.cell_size),
    config!("SONAR_COUNT", |c| c.sonar.mounts.len() as f64),
    config!("SONAR_MAX_RANGE", |c| c.sonar.max_range),
];

/// `id` as MAVLink's 16-byte param_id (NUL-padded; bytes beyond 16 are cut off, as the
/// field holds no more).
pub fn param_id(id: &str) -> mavlink::types::CharArray<16> {
    let mut b = [0u8; 16];
    let n = id.len().min(16);
    b[..n].copy_from_slice(&id.as_bytes()[..n]);
    b.into()
}

/// The index of the parameter `id` (compared up to its first NUL, as param_id is sent).
pub fn index_of(id: &str) -> Option<usize> {
    let id = id.split('\0').next().unwrap_or("");
    PARAMS.iter().position(|p| p.id == id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_fit_and_are_unique() {
        for (i, p) in PARAMS.iter().enumerate() {
            assert!(p.id.len() <= 16 && p.id.is_ascii(), "{}", p.id);
            assert_eq!(index_of(p.id), Some(i));
        }
        assert_eq!(index_of("GCS_TIMEOUT\0\0\0\0\0"), Some(4));
        assert_eq!(index_of("NO_SUCH"), None);
    }

    #[test]
    fn values_and_checked_sets() {
        let (rt, cfg) = (RuntimeParams::default(), Config::default());
        let p = &PARAMS[index_of("GCS_TIMEOUT").unwrap()];
        assert_eq!(p.value(&rt, &cfg), 5.0);
        assert_eq!(p.set(&rt, 2.5).unwrap().ground_timeout_s, 2.5);
        for bad in [f32::NAN, f32::INFINITY, -1.0, 0.0, 1e10] {
            let e = p.set(&rt, bad).unwrap_err();
            assert!(
                e.starts_with("GCS_TIMEOUT: ") && e.ends_with("out of range"),
                "{e}"
            );
        }
        let e = PARAMS[index_of("MIS_ITEM_TIMEOUT").unwrap()]
            .set(&rt, -3.4e38)
            .unwrap_err();
        assert!(e.len() <= 50, "fits a STATUSTEXT: {e}");
        let act = &PARAMS[index_of("GCS_LOSS_ACT").unwrap()];
        let next = act.set(&rt, 1.0).unwrap();
        assert_eq!(next.ground_loss_action, GroundLossAction::Continue);
        assert_eq!(act.value(&next, &cfg), 1.0);
        assert!(act.set(&rt, 0.5).unwrap_err().contains("whole number"));
        let rtl = act.set(&rt, 2.0).unwrap();
        assert_eq!(rtl.ground_loss_action, GroundLossAction::Rtl);
        assert_eq!(act.value(&rtl, &cfg), 2.0);
        assert!(act.set(&rt, 3.0).is_err());
        let items = &PARAMS[index_of("MIS_MAX_ITEMS").unwrap()];
        assert!(items.set(&rt, 70000.0).is_err());
        assert_eq!(items.set(&rt, 20.0).unwrap().mission_max_items, 20);
        let wb = &PARAMS[index_of("WHEEL_BASE").unwrap()];
        assert!(!wb.writable());
        assert_eq!(wb.value(&rt, &cfg), 0.4);
        assert!(wb.set(&rt, 0.5).unwrap_err().contains("read-only"));
    }
}
