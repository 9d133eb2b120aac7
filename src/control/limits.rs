//! The limits after the sum (gap 11): a priority mixer that gives separation the acceleration
//! budget first, and the speed limits.

use super::params::Limits;
use crate::geom::Vec3;

/// Clamps an acceleration into the limit set: horizontal norm, then vertical interval.
pub fn clamp_accel(a: &Vec3, l: &Limits) -> Vec3 {
    let h = Vec3::new(a.x, a.y, 0.0);
    let hn = h.norm();
    let h = if hn > l.accel_hor_max_mps2 {
        h * (l.accel_hor_max_mps2 / hn)
    } else {
        h
    };
    Vec3::new(
        h.x,
        h.y,
        a.z.clamp(-l.accel_down_max_mps2, l.accel_up_max_mps2),
    )
}

fn fits(a: &Vec3, l: &Limits) -> bool {
    (a.x * a.x + a.y * a.y).sqrt() <= l.accel_hor_max_mps2 * (1.0 + 1e-12)
        && a.z <= l.accel_up_max_mps2 * (1.0 + 1e-12)
        && a.z >= -l.accel_down_max_mps2 * (1.0 + 1e-12)
}

/// Largest `lambda` in [0, 1] with `safety + lambda * formation` inside the limits.
///
/// The limit set is convex and contains `safety`, so the feasible lambdas form an interval
/// `[0, lambda*]`; each constraint gives a closed-form bound.
fn formation_share(safety: &Vec3, formation: &Vec3, l: &Limits) -> f64 {
    let mut lam: f64 = 1.0;
    // Horizontal: |s + lam f|^2 <= A^2.
    let (sx, sy, fx, fy) = (safety.x, safety.y, formation.x, formation.y);
    let qa = fx * fx + fy * fy;
    if qa > 0.0 {
        let qb = 2.0 * (sx * fx + sy * fy);
        let qc = sx * sx + sy * sy - l.accel_hor_max_mps2 * l.accel_hor_max_mps2;
        let disc = (qb * qb - 4.0 * qa * qc).max(0.0);
        let root = (-qb + disc.sqrt()) / (2.0 * qa);
        lam = lam.min(root.max(0.0));
    }
    // Vertical: -D <= s_z + lam f_z <= U.
    if formation.z > 0.0 {
        lam = lam.min(((l.accel_up_max_mps2 - safety.z) / formation.z).max(0.0));
    } else if formation.z < 0.0 {
        lam = lam.min(((-l.accel_down_max_mps2 - safety.z) / formation.z).max(0.0));
    }
    lam.clamp(0.0, 1.0)
}

/// Mixes the safety terms (collision, shell, obstacle) and the formation term: safety gets the
/// budget first, the formation what is left. When safety alone exceeds the limits it is clamped
/// and the formation is dropped. Returns the command and the formation share used.
///
/// This is where a choice between performance and separation is made, and separation wins.
pub fn mix(safety: &Vec3, formation: &Vec3, l: &Limits) -> (Vec3, f64) {
    if !fits(safety, l) {
        return (clamp_accel(safety, l), 0.0);
    }
    let lam = formation_share(safety, formation, l);
    let a = safety + formation * lam;
    // Rounding can leave the sum a hair outside; the clamp is then a no-op in practice.
    (clamp_accel(&a, l), lam)
}

/// Speed limits: removes the part of the acceleration that would take the horizontal speed past
/// its limit (or the vertical speed past the climb/descent limits) within `dt_s`. Turning and
/// braking stay possible at the limit.
pub fn limit_speed(a: &Vec3, vel: &Vec3, dt_s: f64, l: &Limits) -> Vec3 {
    let dt = if dt_s.is_finite() && dt_s > 0.0 {
        dt_s
    } else {
        return *a;
    };
    let mut out = *a;
    let vh = Vec3::new(vel.x, vel.y, 0.0);
    let vhn = vh.norm();
    if vhn > 1e-9 {
        let u = vh / vhn;
        let along = out.dot(&u);
        let allowed = (l.speed_hor_max_mps - vhn) / dt;
        if along > 0.0 && along > allowed {
            out -= u * (along - allowed.max(0.0));
        }
    }
    let vz_next = vel.z + out.z * dt;
    if vz_next > l.speed_up_max_mps && out.z > 0.0 {
        out.z = ((l.speed_up_max_mps - vel.z) / dt).max(0.0).min(out.z);
    } else if vz_next < -l.speed_down_max_mps && out.z < 0.0 {
        out.z = ((-l.speed_down_max_mps - vel.z) / dt).min(0.0).max(out.z);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_respects_each_limit() {
        let l = Limits::default();
        let a = clamp_accel(&Vec3::new(30.0, 40.0, -10.0), &l);
        assert!((a - Vec3::new(3.0, 4.0, -3.0)).norm() < 1e-12);
        assert_eq!(
            clamp_accel(&Vec3::new(1.0, 1.0, 1.0), &l),
            Vec3::new(1.0, 1.0, 1.0)
        );
    }

    #[test]
    fn separation_wins_over_formation() {
        let l = Limits::default();
        // Repulsion 4 m/s^2 west, formation 6 m/s^2 east: unmixed the sum would point east (+2),
        // towards the neighbour. Mixed, the formation only gets what keeps the sum within limits...
        let (a, lam) = mix(&Vec3::new(-4.0, 0.0, 0.0), &Vec3::new(6.0, 0.0, 0.0), &l);
        assert!((lam - 1.0).abs() < 1e-12 && (a.x - 2.0).abs() < 1e-12);
        // ...and once the repulsion saturates the budget the formation is dropped entirely.
        let (a, lam) = mix(&Vec3::new(-7.0, 0.0, 0.0), &Vec3::new(6.0, 0.0, 0.0), &l);
        assert_eq!(lam, 0.0);
        assert!((a.x + 5.0).abs() < 1e-12);
        // Formation perpendicular to a 3 m/s^2 repulsion: the share fills the 5 m/s^2 circle.
        let (a, lam) = mix(&Vec3::new(3.0, 0.0, 0.0), &Vec3::new(0.0, 8.0, 0.0), &l);
        assert!((lam - 0.5).abs() < 1e-9 && (a.norm() - 5.0).abs() < 1e-9);
    }

    #[test]
    fn vertical_share() {
        let l = Limits::default();
        let (a, lam) = mix(&Vec3::new(0.0, 0.0, 1.0), &Vec3::new(0.0, 0.0, 6.0), &l);
        assert!((lam - 0.5).abs() < 1e-12 && (a.z - 4.0).abs() < 1e-12);
    }

    #[test]
    fn speed_limit_removes_only_the_speeding_part() {
        let l = Limits::default();
        let v = Vec3::new(5.0, 0.0, 0.0);
        let a = limit_speed(&Vec3::new(2.0, 3.0, 0.0), &v, 0.1, &l);
        assert!((a - Vec3::new(0.0, 3.0, 0.0)).norm() < 1e-12);
        // Braking at the limit is kept.
        assert_eq!(
            limit_speed(&Vec3::new(-2.0, 0.0, 0.0), &v, 0.1, &l),
            Vec3::new(-2.0, 0.0, 0.0)
        );
        // Climb limited to reach exactly 3 m/s.
        let a = limit_speed(
            &Vec3::new(0.0, 0.0, 4.0),
            &Vec3::new(0.0, 0.0, 2.9),
            0.1,
            &l,
        );
        assert!((a.z - 1.0).abs() < 1e-9);
    }
}
