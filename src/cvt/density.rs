//! Densities rho(x) on the Lloyd domain (Table 1's input) and Monte-Carlo sampling from them.
//!
//! Both densities are products over the axes (a uniform box; an axis-aligned Gaussian), so sampling the
//! density truncated to an axis-aligned [`BoxRegion`] factorises into independent 1D draws per axis.
//! A degenerate (flat) axis of the region is never sampled: every sample takes that coordinate exactly.

use crate::cvt::lloyd::BoxRegion;
use crate::geom::Vec3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// Sample counts at or above this are drawn in parallel (see [`Density::sample`]).
pub const PARALLEL_SAMPLE_THRESHOLD: usize = 65_536;
/// Samples per parallel chunk; each chunk has its own RNG, so the output does not depend on the
/// number of threads.
pub const SAMPLE_CHUNK: usize = 16_384;

/// A density on the Lloyd domain, in the region's local frame.
///
/// Deserialises from a table tagged by `kind`:
/// `{ kind = "uniform" }` or `{ kind = "gaussian", center_m = [x, y, z], sigma_m = [sx, sy, sz] }`.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(from = "DensityRepr", into = "DensityRepr")]
pub enum Density {
    /// Constant density over the region (the default).
    #[default]
    Uniform,
    /// Gaussian bump (truncated to the region), centre in the region's frame, std dev per axis (m).
    ///
    /// `rho(p) = exp(-1/2 * sum_a ((p_a - center_a) / sigma_a)^2)`. The centre may lie outside the
    /// region (the samples are then concentrated on the region's side nearest to it). A zero sigma on
    /// an axis is a point mass there (samples take the centre's coordinate, clamped to the region);
    /// [`Density::validate`] rejects negative or non-finite values.
    Gaussian {
        /// Centre of the bump (m, region frame).
        center_m: Vec3,
        /// Standard deviation per axis (m), each `>= 0`.
        sigma_m: Vec3,
    },
}

/// The serde form of [`Density`]: `Uniform` as a struct variant so that `deny_unknown_fields` also
/// rejects stray keys next to `kind = "uniform"` (serde ignores them for unit variants).
#[derive(serde::Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum DensityRepr {
    Uniform {},
    Gaussian {
        #[serde(with = "vec3_array")]
        center_m: Vec3,
        #[serde(with = "vec3_array")]
        sigma_m: Vec3,
    },
}

impl From<DensityRepr> for Density {
    fn from(r: DensityRepr) -> Self {
        match r {
            DensityRepr::Uniform {} => Density::Uniform,
            DensityRepr::Gaussian { center_m, sigma_m } => Density::Gaussian { center_m, sigma_m },
        }
    }
}

impl From<Density> for DensityRepr {
    fn from(d: Density) -> Self {
        match d {
            Density::Uniform => DensityRepr::Uniform {},
            Density::Gaussian { center_m, sigma_m } => DensityRepr::Gaussian { center_m, sigma_m },
        }
    }
}

/// A density parameter that is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DensityError {
    /// The Gaussian centre has a non-finite coordinate.
    #[error("density.center_m must be finite, got {0:?}")]
    Center([f64; 3]),
    /// A Gaussian standard deviation is negative or not finite.
    #[error("density.sigma_m must be finite and >= 0 on every axis, got {0:?}")]
    Sigma([f64; 3]),
}

impl Density {
    /// Checks the parameters: a Gaussian needs a finite centre and finite, non-negative sigmas.
    pub fn validate(&self) -> Result<(), DensityError> {
        match self {
            Density::Uniform => Ok(()),
            Density::Gaussian { center_m, sigma_m } => {
                if !crate::geom::is_finite(center_m) {
                    return Err(DensityError::Center([center_m.x, center_m.y, center_m.z]));
                }
                if !sigma_m.iter().all(|s| s.is_finite() && *s >= 0.0) {
                    return Err(DensityError::Sigma([sigma_m.x, sigma_m.y, sigma_m.z]));
                }
                Ok(())
            }
        }
    }

    /// Unnormalised density at `p` (region frame, m): 1 for [`Density::Uniform`], the Gaussian bump
    /// (1 at its centre) otherwise. Not truncated: the caller knows the region. Axes with zero sigma are
    /// ignored.
    pub fn value(&self, p: &Vec3) -> f64 {
        match self {
            Density::Uniform => 1.0,
            Density::Gaussian { center_m, sigma_m } => {
                let mut e = 0.0;
                for a in 0..3 {
                    if sigma_m[a] > 0.0 {
                        let t = (p[a] - center_m[a]) / sigma_m[a];
                        e += t * t;
                    }
                }
                (-0.5 * e).exp()
            }
        }
    }

    /// Replaces the contents of `out` with `q` independent samples (m, region frame) of this density
    /// truncated to `region`. Every sample lies in the region; degenerate axes take `region.min_m`
    /// exactly.
    ///
    /// Deterministic given the RNG state: below [`PARALLEL_SAMPLE_THRESHOLD`] samples are drawn from
    /// `rng` in order; at or above it one `u64` is drawn from `rng` and each chunk of
    /// [`SAMPLE_CHUNK`] samples is drawn in parallel from its own `StdRng` seeded from that `u64` and the
    /// chunk number, so the result does not depend on the thread count.
    pub fn sample<R: Rng + ?Sized>(
        &self,
        region: &BoxRegion,
        q: usize,
        rng: &mut R,
        out: &mut Vec<Vec3>,
    ) {
        out.clear();
        let axes = self.axes(region);
        if q < PARALLEL_SAMPLE_THRESHOLD {
            out.extend((0..q).map(|_| draw(&axes, rng)));
            return;
        }
        let seed: u64 = rng.random();
        out.resize(q, Vec3::zeros());
        out.par_chunks_mut(SAMPLE_CHUNK)
            .enumerate()
            .for_each(|(k, chunk)| {
                let mut r = StdRng::seed_from_u64(splitmix64(seed ^ splitmix64(k as u64)));
                for s in chunk.iter_mut() {
                    *s = draw(&axes, &mut r);
                }
            });
    }

    /// The per-axis 1D samplers of this density on `region`.
    fn axes(&self, region: &BoxRegion) -> [Axis; 3] {
        std::array::from_fn(|a| {
            let (lo, hi) = (region.min_m[a], region.max_m[a]);
            if !matches!(hi.partial_cmp(&lo), Some(std::cmp::Ordering::Greater)) {
                return Axis::Fixed(lo);
            }
            match self {
                Density::Uniform => Axis::Uniform {
                    lo,
                    width: hi - lo,
                    hi,
                },
                Density::Gaussian { center_m, sigma_m } => {
                    let (c, s) = (center_m[a], sigma_m[a]);
                    if !(c.is_finite() && s.is_finite() && s > 0.0) {
                        let c = if c.is_nan() { 0.5 * (lo + hi) } else { c };
                        return Axis::Fixed(c.max(lo).min(hi));
                    }
                    Axis::Normal(TruncNormal::new(c, s, lo, hi))
                }
            }
        })
    }
}

/// How one coordinate of a sample is drawn.
#[derive(Debug, Clone, Copy)]
enum Axis {
    Fixed(f64),
    Uniform { lo: f64, width: f64, hi: f64 },
    Normal(TruncNormal),
}

#[inline]
fn draw<R: Rng + ?Sized>(axes: &[Axis; 3], rng: &mut R) -> Vec3 {
    let mut p = Vec3::zeros();
    for a in 0..3 {
        p[a] = match axes[a] {
            Axis::Fixed(v) => v,
            Axis::Uniform { lo, width, hi } => (lo + width * rng.random::<f64>()).min(hi),
            Axis::Normal(t) => t.sample(rng),
        };
    }
    p
}

/// Normal(mean, sd) truncated to `[lo, hi]`, drawn by rejection with a proposal chosen so the
/// acceptance rate stays above ~0.3 wherever the interval lies (Robert 1995): the untruncated normal
/// when the interval holds much of the mass, a uniform proposal for short intervals, an exponential
/// proposal for intervals in a tail.
#[derive(Debug, Clone, Copy)]
struct TruncNormal {
    mean: f64,
    sd: f64,
    /// Standardised bounds, `a < b`.
    a: f64,
    b: f64,
    lo: f64,
    hi: f64,
    method: Method,
}

#[derive(Debug, Clone, Copy)]
enum Method {
    /// Sample the normal and reject outside `[a, b]`.
    Normal,
    /// Uniform on `[a, b]`, accepted with `exp((m^2 - z^2) / 2)` where `m` is the point of `[a, b]`
    /// nearest to 0.
    Uniform { m2: f64 },
    /// Exponential tail proposal from `a` (if `mirror`, on the mirrored interval `[-b, -a]`).
    Exp { lambda: f64, mirror: bool },
}

impl TruncNormal {
    fn new(mean: f64, sd: f64, lo: f64, hi: f64) -> Self {
        let a = (lo - mean) / sd;
        let b = (hi - mean) / sd;
        let method = if a <= 0.0 && b >= 0.0 {
            if b - a >= (2.0 * std::f64::consts::PI).sqrt() {
                Method::Normal
            } else {
                Method::Uniform { m2: 0.0 }
            }
        } else {
            // One-sided: work on [a', b'] with 0 < a' < b' (mirror when the interval is below 0).
            let (mirror, ta, tb) = if a > 0.0 {
                (false, a, b)
            } else {
                (true, -b, -a)
            };
            if (tb - ta) * ta.max(1.0) < 1.0 {
                Method::Uniform { m2: ta * ta }
            } else {
                let lambda = 0.5 * (ta + (ta * ta + 4.0).sqrt());
                Method::Exp { lambda, mirror }
            }
        };
        TruncNormal {
            mean,
            sd,
            a,
            b,
            lo,
            hi,
            method,
        }
    }

    fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        let z = match self.method {
            Method::Normal => loop {
                let z = std_normal(rng);
                if z >= self.a && z <= self.b {
                    break z;
                }
            },
            Method::Uniform { m2 } => loop {
                let z = self.a + (self.b - self.a) * rng.random::<f64>();
                let u: f64 = rng.random();
                if u <= (0.5 * (m2 - z * z)).exp() {
                    break z;
                }
            },
            Method::Exp { lambda, mirror } => {
                let (ta, tb) = if mirror {
                    (-self.b, -self.a)
                } else {
                    (self.a, self.b)
                };
                let z = loop {
                    // 1 - U is in (0, 1], so the log is finite.
                    let e = -(1.0 - rng.random::<f64>()).ln() / lambda;
                    let z = ta + e;
                    if z > tb {
                        continue;
                    }
                    let u: f64 = rng.random();
                    let d = z - lambda;
                    if u <= (-0.5 * d * d).exp() {
                        break z;
                    }
                };
                if mirror {
                    -z
                } else {
                    z
                }
            }
        };
        (self.mean + self.sd * z).max(self.lo).min(self.hi)
    }
}

/// A standard normal draw (Box-Muller, one of the pair).
#[inline]
fn std_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// SplitMix64 finaliser: decorrelates per-chunk seeds.
fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Serde for a [`Vec3`] as a `[x, y, z]` array (nalgebra's serde feature is not enabled).
mod vec3_array {
    use crate::geom::Vec3;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &Vec3, s: S) -> Result<S::Ok, S::Error> {
        [v.x, v.y, v.z].serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
        let [x, y, z] = <[f64; 3]>::deserialize(d)?;
        Ok(Vec3::new(x, y, z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn region3() -> BoxRegion {
        BoxRegion::new(Vec3::new(-2.0, 0.0, 1.0), Vec3::new(6.0, 4.0, 3.0))
    }

    fn mean_and_var(s: &[Vec3]) -> (Vec3, Vec3) {
        let n = s.len() as f64;
        let m = s.iter().fold(Vec3::zeros(), |a, p| a + p) / n;
        let v = s
            .iter()
            .fold(Vec3::zeros(), |a, p| a + (p - m).component_mul(&(p - m)))
            / n;
        (m, v)
    }

    #[test]
    fn gaussian_samples_stay_inside_and_mean_is_near_centre() {
        let region = region3();
        let c = Vec3::new(2.0, 2.0, 2.0);
        let d = Density::Gaussian {
            center_m: c,
            sigma_m: Vec3::new(0.5, 0.3, 0.2),
        };
        let mut rng = StdRng::seed_from_u64(1);
        let mut s = Vec::new();
        d.sample(&region, 50_000, &mut rng, &mut s);
        assert_eq!(s.len(), 50_000);
        assert!(s.iter().all(|p| region.contains(p)));
        let (m, v) = mean_and_var(&s);
        assert!((m - c).norm() < 0.01, "mean {m:?}");
        assert!(
            (v.x.sqrt() - 0.5).abs() < 0.01 && (v.z.sqrt() - 0.2).abs() < 0.01,
            "var {v:?}"
        );
    }

    #[test]
    fn truncated_gaussian_tails_and_far_centres() {
        // Centre far outside the region: samples pile up at the near face, no hang, all inside.
        let region = BoxRegion::new(Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.0));
        let d = Density::Gaussian {
            center_m: Vec3::new(-50.0, 0.5, 9.0),
            sigma_m: Vec3::new(1.0, 1e-3, 1.0),
        };
        let mut rng = StdRng::seed_from_u64(2);
        let mut s = Vec::new();
        d.sample(&region, 20_000, &mut rng, &mut s);
        assert!(s.iter().all(|p| region.contains(p) && p.z == 0.0));
        let (m, v) = mean_and_var(&s);
        // Normal(-50, 1) truncated to [0, 1] is ~ 0 + Exp(50): mean ~ 1/50.
        assert!((m.x - 0.02).abs() < 0.002, "mean {m:?}");
        assert!((m.y - 0.5).abs() < 1e-4 && v.y.sqrt() < 1.1e-3);

        // One-sided tail with the interval in the upper tail, long and short.
        for (lo, hi) in [(3.0, 10.0), (3.0, 3.1), (0.5, 0.6)] {
            let t = TruncNormal::new(0.0, 1.0, lo, hi);
            let xs: Vec<f64> = (0..20_000).map(|_| t.sample(&mut rng)).collect();
            assert!(xs.iter().all(|x| *x >= lo && *x <= hi));
            // Compare with a fine numerical integration of the truncated mean.
            let n = 20_000;
            let (mut num, mut den) = (0.0, 0.0);
            for k in 0..n {
                let x = lo + (hi - lo) * (k as f64 + 0.5) / n as f64;
                let w = (-0.5 * x * x).exp();
                num += x * w;
                den += w;
            }
            let mean = xs.iter().sum::<f64>() / xs.len() as f64;
            assert!(
                (mean - num / den).abs() < 0.02 * (hi - lo).max(0.1),
                "[{lo},{hi}] mean {mean}"
            );
        }
    }

    #[test]
    fn uniform_is_uniform_and_planar_axes_are_exact() {
        let region = BoxRegion::new(Vec3::new(0.0, -1.0, 7.5), Vec3::new(2.0, 1.0, 7.5));
        let mut rng = StdRng::seed_from_u64(3);
        let mut s = Vec::new();
        Density::Uniform.sample(&region, 40_000, &mut rng, &mut s);
        assert!(s.iter().all(|p| region.contains(p) && p.z == 7.5));
        let (m, v) = mean_and_var(&s);
        assert!((m - Vec3::new(1.0, 0.0, 7.5)).norm() < 0.02);
        assert!((v.x - 4.0 / 12.0).abs() < 0.01 && v.z == 0.0);
    }

    #[test]
    fn parallel_sampling_is_deterministic_and_inside() {
        let region = region3();
        let d = Density::Gaussian {
            center_m: Vec3::new(0.0, 1.0, 2.0),
            sigma_m: Vec3::new(2.0, 2.0, 2.0),
        };
        let (mut a, mut b) = (Vec::new(), Vec::new());
        d.sample(&region, 100_000, &mut StdRng::seed_from_u64(9), &mut a);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        pool.install(|| d.sample(&region, 100_000, &mut StdRng::seed_from_u64(9), &mut b));
        assert_eq!(a, b);
        assert!(a.iter().all(|p| region.contains(p)));
    }

    #[test]
    fn value_and_serde() {
        let d = Density::Gaussian {
            center_m: Vec3::new(1.0, 0.0, 0.0),
            sigma_m: Vec3::new(1.0, 1.0, 0.0),
        };
        assert_eq!(d.value(&Vec3::new(1.0, 0.0, 5.0)), 1.0);
        assert!((d.value(&Vec3::new(2.0, 0.0, 0.0)) - (-0.5f64).exp()).abs() < 1e-15);
        assert_eq!(Density::Uniform.value(&Vec3::new(1e9, 0.0, 0.0)), 1.0);

        let g: Density = toml::from_str(
            "kind = \"gaussian\"\ncenter_m = [1.0, 2.0, 3.0]\nsigma_m = [0.5, 0.5, 0.0]\n",
        )
        .unwrap();
        assert_eq!(
            g,
            Density::Gaussian {
                center_m: Vec3::new(1.0, 2.0, 3.0),
                sigma_m: Vec3::new(0.5, 0.5, 0.0)
            }
        );
        let u: Density = toml::from_str("kind = \"uniform\"").unwrap();
        assert_eq!(u, Density::Uniform);
        assert!(toml::from_str::<Density>("kind = \"uniform\"\nextra = 1").is_err());
        assert!(toml::from_str::<Density>(
            "kind = \"gaussian\"\ncenter_m = [0.0, 0.0, 0.0]\nsigma_m = [1.0, 1.0, 1.0]\nsigma = 2"
        )
        .is_err());
        assert!(toml::from_str::<Density>("kind = \"cauchy\"").is_err());
        let back: Density = serde_json::from_str(&serde_json::to_string(&g).unwrap()).unwrap();
        assert_eq!(back, g);

        assert!(g.validate().is_ok());
        let bad = Density::Gaussian {
            center_m: Vec3::zeros(),
            sigma_m: Vec3::new(-1.0, 1.0, 1.0),
        };
        assert!(matches!(bad.validate(), Err(DensityError::Sigma(_))));
    }
}
