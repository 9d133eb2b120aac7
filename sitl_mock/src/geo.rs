//! Frames and geodesy: fleet ENU <-> MAVLink NED, and local ENU <-> WGS-84 (local tangent plane).
//!
//! Inside the crate everything is ENU (x east, y north, z up), metres. MAVLink speaks NED:
//! `(n, e, d) = (y, x, -z)`. Geodetic positions are produced by a flat-earth (local tangent
//! plane) approximation around a reference point using the WGS-84 radii of curvature, which is
//! accurate to centimetres over the few kilometres a SITL fleet covers.

/// WGS-84 semi-major axis, metres.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// A WGS-84 position: latitude and longitude in degrees, altitude in metres above mean sea level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Altitude, metres AMSL.
    pub alt_m: f64,
}

impl Geodetic {
    /// PX4 SITL's default home (Zurich Irchel park): 47.397742 N, 8.545594 E, 488 m.
    pub const PX4_SITL_HOME: Geodetic = Geodetic {
        lat_deg: 47.397742,
        lon_deg: 8.545594,
        alt_m: 488.0,
    };
}

/// Radii of curvature (meridian, prime vertical) in metres at latitude `lat_rad`.
fn radii(lat_rad: f64) -> (f64, f64) {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let s = lat_rad.sin();
    let w = (1.0 - e2 * s * s).sqrt();
    let rn = WGS84_A / w;
    let rm = rn * (1.0 - e2) / (w * w);
    (rm, rn)
}

/// Local ENU offset (metres) from `origin` to the geodetic position it denotes.
pub fn enu_to_geodetic(origin: Geodetic, enu: [f64; 3]) -> Geodetic {
    let lat0 = origin.lat_deg.to_radians();
    let (rm, rn) = radii(lat0);
    Geodetic {
        lat_deg: origin.lat_deg + (enu[1] / rm).to_degrees(),
        lon_deg: origin.lon_deg + (enu[0] / (rn * lat0.cos())).to_degrees(),
        alt_m: origin.alt_m + enu[2],
    }
}

/// Inverse of [`enu_to_geodetic`]: the local ENU offset of `p` from `origin`, metres.
pub fn geodetic_to_enu(origin: Geodetic, p: Geodetic) -> [f64; 3] {
    let lat0 = origin.lat_deg.to_radians();
    let (rm, rn) = radii(lat0);
    [
        (p.lon_deg - origin.lon_deg).to_radians() * rn * lat0.cos(),
        (p.lat_deg - origin.lat_deg).to_radians() * rm,
        p.alt_m - origin.alt_m,
    ]
}

/// ENU vector to NED: `(n, e, d) = (y, x, -z)`.
pub fn enu_to_ned(v: [f64; 3]) -> [f64; 3] {
    [v[1], v[0], -v[2]]
}

/// NED vector to ENU: `(x, y, z) = (e, n, -d)`.
pub fn ned_to_enu(v: [f64; 3]) -> [f64; 3] {
    [v[1], v[0], -v[2]]
}

/// Wraps an angle to `(-pi, pi]`, radians.
pub fn wrap_pi(a: f64) -> f64 {
    let mut x = a % std::f64::consts::TAU;
    if x > std::f64::consts::PI {
        x -= std::f64::consts::TAU;
    } else if x <= -std::f64::consts::PI {
        x += std::f64::consts::TAU;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ned_enu_mapping_is_the_documented_one() {
        assert_eq!(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        assert_eq!(ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0]);
    }

    #[test]
    fn one_kilometre_north_and_east_at_px4_home() {
        let o = Geodetic::PX4_SITL_HOME;
        let p = enu_to_geodetic(o, [1000.0, 1000.0, 10.0]);
        // Length of a degree at 47.4 deg N: ~111_175 m of latitude, ~75_400 m of longitude.
        let dlat_m = (p.lat_deg - o.lat_deg) * 111_175.0;
        let dlon_m = (p.lon_deg - o.lon_deg) * 111_521.0 * o.lat_deg.to_radians().cos();
        assert!((dlat_m - 1000.0).abs() < 2.0, "{dlat_m}");
        assert!((dlon_m - 1000.0).abs() < 2.0, "{dlon_m}");
        assert!((p.alt_m - 498.0).abs() < 1e-9);
    }

    #[test]
    fn round_trip_is_exact_to_micrometres() {
        let o = Geodetic {
            lat_deg: -33.9,
            lon_deg: 151.2,
            alt_m: 10.0,
        };
        for enu in [
            [0.0, 0.0, 0.0],
            [-250.0, 1234.5, 40.0],
            [5000.0, -3000.0, -2.0],
        ] {
            let back = geodetic_to_enu(o, enu_to_geodetic(o, enu));
            for k in 0..3 {
                assert!((back[k] - enu[k]).abs() < 1e-6, "{back:?} vs {enu:?}");
            }
        }
    }

    #[test]
    fn wrap_pi_wraps() {
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-12);
        assert!((wrap_pi(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
    }
}
