//! The one place where the world frame (ENU: x east, y north, θ counter-clockwise from east) and
//! MAVLink's local frame (NED: x north, y east, yaw clockwise from north) meet.

use std::f64::consts::{FRAC_PI_2, PI};

/// Wraps an angle to (−π, π].
pub fn wrap(a: f64) -> f64 {
    let mut w = a % (2.0 * PI);
    if w <= -PI {
        w += 2.0 * PI;
    } else if w > PI {
        w -= 2.0 * PI;
    }
    w
}

/// MISSION_ITEM_INT's scale of positions in a local frame: metres × 1e4 (the integer x and y).
/// Scaled back by dividing, so that the metres come out as typed.
pub const LOCAL_SCALE: f64 = 1e4;

/// MISSION_ITEM_INT's (and COMMAND_INT's) scale of latitudes and longitudes: degrees × 1e7.
pub const GLOBAL_SCALE: f64 = 1e7;

/// World (x east, y north) to NED (north, east).
pub fn enu_to_ned(x: f64, y: f64) -> (f64, f64) {
    (y, x)
}

/// NED (north, east) to world (x east, y north).
pub fn ned_to_enu(north: f64, east: f64) -> (f64, f64) {
    (east, north)
}

/// World heading θ (counter-clockwise from east) to NED yaw (clockwise from north), in ±π.
pub fn theta_to_yaw(theta: f64) -> f64 {
    wrap(FRAC_PI_2 - theta)
}

/// NED yaw to world heading θ, in ±π.
pub fn yaw_to_theta(yaw: f64) -> f64 {
    wrap(FRAC_PI_2 - yaw)
}

/// A geodetic origin for missions in global frames: small distances on a local tangent plane
/// (equirectangular), good to well under a centimetre over the few hundred metres of a hall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    /// Latitude of the world frame's origin, degrees.
    pub lat_deg: f64,
    /// Longitude of the world frame's origin, degrees.
    pub lon_deg: f64,
}

const EARTH_RADIUS_M: f64 = 6_378_137.0;

impl GeoOrigin {
    /// Latitude and longitude (degrees) to world (x east, y north) metres.
    pub fn to_world(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let north = (lat_deg - self.lat_deg).to_radians() * EARTH_RADIUS_M;
        let east = (lon_deg - self.lon_deg).to_radians()
            * EARTH_RADIUS_M
            * models::fmath::cos(self.lat_deg.to_radians());
        ned_to_enu(north, east)
    }

    /// World metres to latitude and longitude, degrees.
    pub fn to_geo(&self, x: f64, y: f64) -> (f64, f64) {
        let (north, east) = enu_to_ned(x, y);
        let lat = self.lat_deg + (north / EARTH_RADIUS_M).to_degrees();
        let c = models::fmath::cos(self.lat_deg.to_radians()).max(1e-9);
        let lon = self.lon_deg + (east / (EARTH_RADIUS_M * c)).to_degrees();
        (lat, lon)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_swap_axes() {
        assert_eq!(enu_to_ned(1.0, 2.0), (2.0, 1.0));
        assert_eq!(ned_to_enu(2.0, 1.0), (1.0, 2.0));
        for &(x, y) in &[(0.0, 0.0), (3.5, -1.25), (-7.0, 9.0)] {
            let (n, e) = enu_to_ned(x, y);
            assert_eq!(ned_to_enu(n, e), (x, y));
        }
    }

    #[test]
    fn headings_match_the_compass() {
        let cases = [
            (0.0, FRAC_PI_2),      // facing east: yaw 90°
            (FRAC_PI_2, 0.0),      // facing north: yaw 0
            (PI, -FRAC_PI_2),      // facing west: yaw −90°
            (-FRAC_PI_2, PI),      // facing south: yaw 180°
            (3.0 * FRAC_PI_2, PI), // the same, unwrapped
            (FRAC_PI_2 / 2.0, FRAC_PI_2 / 2.0),
        ];
        for (theta, yaw) in cases {
            let got = theta_to_yaw(theta);
            assert!(
                (wrap(got - yaw)).abs() < 1e-12,
                "θ {theta}: yaw {got}, want {yaw}"
            );
            assert!((-PI..=PI).contains(&got));
            let back = yaw_to_theta(got);
            assert!(wrap(back - theta).abs() < 1e-12);
        }
    }

    #[test]
    fn geo_origin_round_trips() {
        let o = GeoOrigin {
            lat_deg: 48.0,
            lon_deg: 11.0,
        };
        let (lat, lon) = o.to_geo(10.0, 20.0);
        assert!(lat > 48.0 && lon > 11.0);
        let (x, y) = o.to_world(lat, lon);
        assert!((x - 10.0).abs() < 1e-6 && (y - 20.0).abs() < 1e-6);
        // One metre north is about 1/111 km of latitude.
        let (lat1, _) = o.to_geo(0.0, 1.0);
        assert!(((lat1 - 48.0) * 111_319.5 - 1.0).abs() < 1e-3);
    }
}
