//! The probabilistic generalized Lloyd algorithm of the paper's Table 1 (Ju, Du and Gunzburger's
//! probabilistic Lloyd), computing a centroidal Voronoi tessellation of a box region.
//!
//! Each iteration ([`Lloyd::step`]) draws `q` samples from the density (Table 1 step 2), assigns every
//! sample to its nearest generator (step 3, the sample Voronoi cells W_i), moves every generator with a
//! non-empty cell towards the mean u_i of its cell,
//!
//! ```text
//! x_i <- ((alpha1 j_i + beta1) / (j_i + 1)) x_i + ((alpha2 j_i + beta2) / (j_i + 1)) u_i,   j_i <- j_i + 1
//! ```
//!
//! and projects the generators onto the region (step 4). With `alpha2 = 1 - alpha1` and
//! `beta2 = 1 - beta1` the two weights sum to one, so the update is a convex combination and the
//! generators stay inside the (convex) box; the projection only absorbs rounding and keeps the fixed
//! coordinate of a planar region exact.
//!
//! The module is pure: no clock, no I/O, no globals; randomness comes from the caller's RNG and every
//! result is a deterministic function of the inputs and the RNG state, independent of the number of
//! rayon threads.

use crate::cvt::density::Density;
use crate::cvt::index::{nearest_brute, GridIndex};
use crate::geom::{is_finite, Vec3};
use rayon::prelude::*;

/// Generator counts up to this use a brute-force nearest search (same answers as the grid).
pub const BRUTE_FORCE_MAX_GENERATORS: usize = 24;
/// Sample-to-generator assignment runs on rayon when `samples * generators` exceeds this.
pub const PARALLEL_WORK_THRESHOLD: usize = 200_000;
/// Samples per assignment chunk. Chunks accumulate per-generator sums and are reduced in chunk order,
/// serially or in parallel alike, so results are bit-identical whatever the thread count.
pub const ASSIGN_CHUNK: usize = 8_192;
/// Largest accepted [`LloydParams::samples_per_iter`] (a guard against a typo allocating gigabytes).
pub const MAX_SAMPLES_PER_ITER: usize = 50_000_000;

/// Largest accepted [`LloydParams::max_iters`] and [`LloydParams::patience`].
pub const MAX_ITERS: usize = 100_000;

/// An axis-aligned box region in some local frame (m). An axis with `min == max` is degenerate: the
/// region is planar (2D) and samples/generators keep that coordinate fixed. This is how 2D and 3D are
/// one code path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxRegion {
    /// Lower corner (m).
    pub min_m: Vec3,
    /// Upper corner (m), `>= min_m` componentwise.
    pub max_m: Vec3,
}

impl BoxRegion {
    /// The box spanned by two corners (m); the corners are ordered componentwise, so either order works.
    pub fn new(min_m: Vec3, max_m: Vec3) -> Self {
        BoxRegion {
            min_m: min_m.inf(&max_m),
            max_m: min_m.sup(&max_m),
        }
    }

    /// Checks that the corners are finite and ordered (`min_m <= max_m` on every axis).
    pub fn validate(&self) -> Result<(), LloydError> {
        let ok = is_finite(&self.min_m)
            && is_finite(&self.max_m)
            && (0..3).all(|a| self.min_m[a] <= self.max_m[a]);
        if ok {
            Ok(())
        } else {
            Err(LloydError::Region {
                min_m: self.min_m.into(),
                max_m: self.max_m.into(),
            })
        }
    }

    /// True when `p` (m) lies in the box, allowing a tolerance of `1e-9 * (1 + |bound|)` m per axis
    /// for rounding. Non-finite points are never inside.
    pub fn contains(&self, p: &Vec3) -> bool {
        (0..3).all(|a| {
            let (lo, hi) = (self.min_m[a], self.max_m[a]);
            let tol = 1e-9 * (1.0 + lo.abs().max(hi.abs()));
            p[a] >= lo - tol && p[a] <= hi + tol
        })
    }

    /// The point of the box nearest to `p` (m): each coordinate clamped to `[min, max]`, exactly
    /// `min` on a degenerate axis. A NaN coordinate becomes the box's centre on that axis, so the
    /// result is always inside a valid box.
    pub fn clamp(&self, p: &Vec3) -> Vec3 {
        Vec3::from_fn(|a, _| {
            let (lo, hi) = (self.min_m[a], self.max_m[a]);
            if lo == hi {
                lo
            } else if p[a].is_nan() {
                0.5 * (lo + hi)
            } else {
                p[a].max(lo).min(hi)
            }
        })
    }

    /// True when at least one axis is degenerate (`min == max`): a planar (or lower-dimensional) region.
    pub fn is_planar(&self) -> bool {
        self.dimension() < 3
    }

    /// Number of non-degenerate axes: 3 for a box, 2 for a planar rectangle, 1 for a segment.
    pub fn dimension(&self) -> usize {
        (0..3).filter(|&a| self.max_m[a] > self.min_m[a]).count()
    }

    /// Edge lengths per axis (m); 0 on degenerate axes.
    pub fn extent_m(&self) -> Vec3 {
        self.max_m - self.min_m
    }

    /// Centre of the box (m).
    pub fn center_m(&self) -> Vec3 {
        (self.min_m + self.max_m) * 0.5
    }

    /// Measure of the region in its own dimension: volume (m^3) of a 3D box, area (m^2) of a planar
    /// rectangle, length (m) of a segment; 0 for a single point.
    pub fn volume_or_area(&self) -> f64 {
        if self.dimension() == 0 {
            return 0.0;
        }
        (0..3)
            .filter(|&a| self.max_m[a] > self.min_m[a])
            .map(|a| self.max_m[a] - self.min_m[a])
            .product()
    }
}

/// A Lloyd parameter or region that is out of range; names the offending field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LloydError {
    /// A [`LloydParams`] field is out of range.
    #[error("lloyd.{field} = {value} is invalid: {requirement}")]
    Param {
        /// Field name as in the config file.
        field: &'static str,
        /// The offending value (as f64).
        value: f64,
        /// What the field must satisfy.
        requirement: &'static str,
    },
    /// A [`BoxRegion`] has a non-finite corner or `min_m > max_m` on some axis.
    #[error(
        "region corners must be finite with min_m <= max_m, got min_m {min_m:?}, max_m {max_m:?}"
    )]
    Region {
        /// Lower corner (m).
        min_m: [f64; 3],
        /// Upper corner (m).
        max_m: [f64; 3],
    },
}

/// Table 1's constants and stopping criteria. `alpha2 = 1 - alpha1`, `beta2 = 1 - beta1` (so the
/// paper's `alpha1 + alpha2 = 1`, `beta1 + beta2 = 1` hold by construction); [`validate`](Self::validate)
/// checks `alpha2 > 0`, `beta2 > 0` (and `alpha1, beta1 >= 0`, which keeps both update weights in
/// `[0, 1]`, i.e. the update a convex combination).
///
/// With the defaults (`alpha1 = 0.5`, `beta1 = 0`) the weight on the sample centroid is
/// `(0.5 j + 1) / (j + 1)`: 0.75 on a generator's first update, tending to 0.5, a damped Lloyd step
/// that averages out sampling noise. `alpha1 = beta1 = 0` is the classic Lloyd jump to the centroid.
///
/// Deserialises with every field optional (defaults below) and unknown fields rejected.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct LloydParams {
    /// q: samples per iteration, `1..=MAX_SAMPLES_PER_ITER`. Default 4000.
    pub samples_per_iter: usize,
    /// alpha1 in [0, 1): the weight of a generator's old position, for large j. Default 0.5.
    pub alpha1: f64,
    /// beta1 in [0, 1): the weight of a generator's old position at j = 0 (the early-iteration part of
    /// the weights). Default 0.0.
    pub beta1: f64,
    /// Maximum iterations of a [`Lloyd::run`], `1..=100000`. Default 300. (At the default q a
    /// run of 1e5 iterations already takes minutes.)
    pub max_iters: usize,
    /// Convergence tolerance (m), in `[0, 1000]`: a run stops when the largest generator move of an
    /// iteration stays below `tol_m` for `patience` consecutive iterations. Default 1e-3 m.
    pub tol_m: f64,
    /// Consecutive calm iterations required to stop, `1..=100000`. Default 5.
    pub patience: usize,
}

impl Default for LloydParams {
    fn default() -> Self {
        LloydParams {
            samples_per_iter: 4000,
            alpha1: 0.5,
            beta1: 0.0,
            max_iters: 300,
            tol_m: 1e-3,
            patience: 5,
        }
    }
}

impl LloydParams {
    /// alpha2 = 1 - alpha1.
    pub fn alpha2(&self) -> f64 {
        1.0 - self.alpha1
    }

    /// beta2 = 1 - beta1.
    pub fn beta2(&self) -> f64 {
        1.0 - self.beta1
    }

    /// The update weights `(w_old, w_centroid)` for a generator with counter `j`:
    /// `((alpha1 j + beta1) / (j + 1), (alpha2 j + beta2) / (j + 1))`. They sum to 1.
    pub fn weights(&self, j: u64) -> (f64, f64) {
        let j = j as f64;
        let w_old = (self.alpha1 * j + self.beta1) / (j + 1.0);
        let w_new = (self.alpha2() * j + self.beta2()) / (j + 1.0);
        (w_old, w_new)
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), LloydError> {
        let err = |field, value: f64, requirement| {
            Err(LloydError::Param {
                field,
                value,
                requirement,
            })
        };
        if self.samples_per_iter == 0 || self.samples_per_iter > MAX_SAMPLES_PER_ITER {
            return err(
                "samples_per_iter",
                self.samples_per_iter as f64,
                "must be in 1..=50000000",
            );
        }
        if !(self.alpha1 >= 0.0 && self.alpha1 < 1.0) {
            return err(
                "alpha1",
                self.alpha1,
                "must be in [0, 1) so that alpha2 = 1 - alpha1 > 0",
            );
        }
        if !(self.beta1 >= 0.0 && self.beta1 < 1.0) {
            return err(
                "beta1",
                self.beta1,
                "must be in [0, 1) so that beta2 = 1 - beta1 > 0",
            );
        }
        if self.max_iters == 0 || self.max_iters > MAX_ITERS {
            return err("max_iters", self.max_iters as f64, "must be in 1..=100000");
        }
        if !(self.tol_m >= 0.0 && self.tol_m <= 1000.0) {
            return err("tol_m", self.tol_m, "must be in [0, 1000] (m)");
        }
        if self.patience == 0 || self.patience > MAX_ITERS {
            return err("patience", self.patience as f64, "must be in 1..=100000");
        }
        Ok(())
    }
}

/// What one Lloyd iteration did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepStats {
    /// Largest distance any generator moved in this iteration (m), including the projection onto the
    /// region.
    pub max_move_m: f64,
    /// Generators whose sample cell was empty (left unchanged, counter not incremented).
    pub empty_cells: usize,
    /// Empirical CVT energy (m^2) of the samples w.r.t. the generators BEFORE the update: mean over the
    /// samples of the squared distance to the nearest generator (as [`empirical_energy`]). 0 without
    /// samples, +inf without generators.
    pub energy_m2: f64,
    /// Finite samples used (non-finite samples are ignored).
    pub samples: usize,
}

/// What a [`Lloyd::run`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunStats {
    /// Iterations performed.
    pub iterations: usize,
    /// True when the stopping criterion (moves below `tol_m` for `patience` iterations) was met before
    /// or at `max_iters`.
    pub converged: bool,
    /// Largest generator move of the last iteration (m); +inf if no iteration ran.
    pub last_max_move_m: f64,
    /// Empirical energy of the last iteration's samples before its update (m^2); +inf if none ran.
    pub last_energy_m2: f64,
}

/// The state of the probabilistic Lloyd algorithm: the generators `x_i` (m, region frame) and their
/// update counters `j_i` (Table 1; each starts at 1).
///
/// Each UAV keeps its own generator: index `i` is stable across steps, and [`push`](Self::push) and
/// [`remove`](Self::remove) handle UAVs joining and leaving.
#[derive(Default)]
pub struct Lloyd {
    generators: Vec<Vec3>,
    counters: Vec<u64>,
    /// Reused sample buffer of [`step`](Self::step) (not part of the state).
    scratch: Vec<Vec3>,
}

impl Clone for Lloyd {
    /// Clones the state (generators and counters), not the scratch sample buffer.
    fn clone(&self) -> Self {
        Lloyd {
            generators: self.generators.clone(),
            counters: self.counters.clone(),
            scratch: Vec::new(),
        }
    }
}

impl std::fmt::Debug for Lloyd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lloyd")
            .field("generators", &self.generators)
            .field("counters", &self.counters)
            .finish()
    }
}

impl Lloyd {
    /// Starts from the given generators (m, region frame) with every counter `j_i = 1` (Table 1 step 1).
    /// Generators outside the region (or non-finite) are projected into it by the first step.
    pub fn new(initial: Vec<Vec3>) -> Self {
        let counters = vec![1; initial.len()];
        Lloyd {
            generators: initial,
            counters,
            scratch: Vec::new(),
        }
    }

    /// The generators (m, region frame), indexed as given.
    pub fn generators(&self) -> &[Vec3] {
        &self.generators
    }

    /// The update counters `j_i` (start at 1, incremented on every update of generator i).
    pub fn counters(&self) -> &[u64] {
        &self.counters
    }

    /// Number of generators.
    pub fn len(&self) -> usize {
        self.generators.len()
    }

    /// True without generators.
    pub fn is_empty(&self) -> bool {
        self.generators.is_empty()
    }

    /// Replaces the generator positions (m). Counters of indices that still exist are kept (a warm
    /// start, e.g. after re-expressing positions in a moved barrier frame); new indices start at 1,
    /// dropped ones are discarded. Call [`reset_counters`](Self::reset_counters) for a cold start.
    pub fn set_generators(&mut self, generators: Vec<Vec3>) {
        self.counters.resize(generators.len(), 1);
        self.generators = generators;
    }

    /// Adds a generator (m) at the end (a UAV joining), with `j = 1`. Returns its index.
    pub fn push(&mut self, p: Vec3) -> usize {
        self.generators.push(p);
        self.counters.push(1);
        self.generators.len() - 1
    }

    /// Removes generator `i` (a UAV leaving) and returns it; later indices shift down by one.
    ///
    /// # Panics
    /// If `i >= len()`.
    pub fn remove(&mut self, i: usize) -> Vec3 {
        self.counters.remove(i);
        self.generators.remove(i)
    }

    /// Sets every counter back to 1 (Table 1 step 1), e.g. after a large change of the region.
    pub fn reset_counters(&mut self) {
        self.counters.iter_mut().for_each(|j| *j = 1);
    }

    /// One iteration of Table 1 (steps 2-4) with `params.samples_per_iter` samples drawn from `density`
    /// in `region` using `rng` (see [`Density::sample`] for how the RNG is used).
    ///
    /// `params` should have passed [`LloydParams::validate`] and `region` [`BoxRegion::validate`];
    /// with out-of-range parameters the generators still stay inside the region.
    pub fn step<R: rand::Rng + ?Sized>(
        &mut self,
        region: &BoxRegion,
        density: &Density,
        params: &LloydParams,
        rng: &mut R,
    ) -> StepStats {
        let mut samples = std::mem::take(&mut self.scratch);
        density.sample(region, params.samples_per_iter, rng, &mut samples);
        let stats = self.step_with_samples(region, &samples, params);
        self.scratch = samples;
        stats
    }

    /// Steps 3-4 with caller-given samples (m, region frame; deterministic; used by tests and the
    /// parallel path). Non-finite samples are ignored.
    ///
    /// First every generator is projected onto the region (Table 1 step 4; a no-op for generators
    /// already inside, so only externally set generators move here). Then each generator with a
    /// non-empty sample cell is updated and its counter incremented; an empty cell leaves generator and
    /// counter unchanged. Ties between generators go to the lowest index.
    pub fn step_with_samples(
        &mut self,
        region: &BoxRegion,
        samples: &[Vec3],
        params: &LloydParams,
    ) -> StepStats {
        let mut max_move = 0.0f64;
        for g in &mut self.generators {
            let p = region.clamp(g);
            let d = if is_finite(g) {
                (p - *g).norm()
            } else {
                f64::INFINITY
            };
            max_move = max_move.max(d);
            *g = p;
        }
        let acc = assign(&self.generators, samples, Mode::Auto);
        let mut empty_cells = 0;
        for (i, g) in self.generators.iter_mut().enumerate() {
            let n = acc.count[i];
            if n == 0 {
                empty_cells += 1;
                continue;
            }
            let u = acc.sum[i] / n as f64;
            let (w_old, w_new) = params.weights(self.counters[i]);
            let x = region.clamp(&(*g * w_old + u * w_new));
            max_move = max_move.max((x - *g).norm());
            *g = x;
            self.counters[i] = self.counters[i].saturating_add(1);
        }
        StepStats {
            max_move_m: max_move,
            empty_cells,
            energy_m2: acc.energy(),
            samples: acc.n,
        }
    }

    /// Iterates [`step`](Self::step) until the largest move stays below `params.tol_m` for
    /// `params.patience` consecutive iterations (converged), or `params.max_iters` iterations ran.
    pub fn run<R: rand::Rng + ?Sized>(
        &mut self,
        region: &BoxRegion,
        density: &Density,
        params: &LloydParams,
        rng: &mut R,
    ) -> RunStats {
        let mut out = RunStats {
            iterations: 0,
            converged: false,
            last_max_move_m: f64::INFINITY,
            last_energy_m2: f64::INFINITY,
        };
        let mut calm = 0usize;
        while out.iterations < params.max_iters {
            let s = self.step(region, density, params, rng);
            out.iterations += 1;
            out.last_max_move_m = s.max_move_m;
            out.last_energy_m2 = s.energy_m2;
            if s.max_move_m < params.tol_m {
                calm += 1;
                if calm >= params.patience {
                    out.converged = true;
                    break;
                }
            } else {
                calm = 0;
            }
        }
        out
    }
}

/// Empirical CVT energy (m^2): the mean over the finite `samples` of the squared distance to the
/// nearest of `generators`. 0 without finite samples; +inf without finite generators.
///
/// Computed exactly as [`StepStats::energy_m2`] (same chunked summation), so the two agree bit for bit.
pub fn empirical_energy(generators: &[Vec3], samples: &[Vec3]) -> f64 {
    assign(generators, samples, Mode::Auto).energy()
}

/// Per-generator sample sums and counts, and the energy sum, of one assignment.
#[derive(Debug, Clone, PartialEq)]
struct Accum {
    sum: Vec<Vec3>,
    count: Vec<u64>,
    energy_sum: f64,
    /// Finite samples seen.
    n: usize,
}

impl Accum {
    fn new(n_gen: usize) -> Self {
        Accum {
            sum: vec![Vec3::zeros(); n_gen],
            count: vec![0; n_gen],
            energy_sum: 0.0,
            n: 0,
        }
    }

    fn merge(&mut self, o: &Accum) {
        for (s, t) in self.sum.iter_mut().zip(&o.sum) {
            *s += t;
        }
        for (c, d) in self.count.iter_mut().zip(&o.count) {
            *c += d;
        }
        self.energy_sum += o.energy_sum;
        self.n += o.n;
    }

    fn energy(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else if self.count.iter().all(|&c| c == 0) {
            f64::INFINITY
        } else {
            self.energy_sum / self.n as f64
        }
    }
}

/// How [`assign`] finds nearest generators and whether it uses rayon. Every mode gives identical
/// results; `Auto` picks by size.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Auto,
    #[cfg(test)]
    Forced {
        grid: bool,
        parallel: bool,
    },
}

enum Nearest<'a> {
    Brute(&'a [Vec3]),
    Grid(GridIndex),
}

impl Nearest<'_> {
    #[inline]
    fn find(&self, q: &Vec3) -> Option<(usize, f64)> {
        match self {
            Nearest::Brute(g) => nearest_brute(g, q),
            Nearest::Grid(idx) => Some(idx.nearest_with_dist2(q)),
        }
    }
}

/// Assigns every finite sample to its nearest generator, accumulating per-generator sums and counts
/// and the energy sum over fixed-size chunks reduced in chunk order.
fn assign(generators: &[Vec3], samples: &[Vec3], mode: Mode) -> Accum {
    let n_gen = generators.len();
    let any_finite = generators.iter().any(is_finite);
    if !any_finite {
        let mut acc = Accum::new(n_gen);
        acc.n = samples.iter().filter(|s| is_finite(s)).count();
        return acc;
    }
    let (grid, parallel) = match mode {
        Mode::Auto => (
            n_gen > BRUTE_FORCE_MAX_GENERATORS,
            samples.len().saturating_mul(n_gen) > PARALLEL_WORK_THRESHOLD,
        ),
        #[cfg(test)]
        Mode::Forced { grid, parallel } => (grid, parallel),
    };
    let nearest = if grid {
        Nearest::Grid(GridIndex::build(generators))
    } else {
        Nearest::Brute(generators)
    };
    let chunk_acc = |chunk: &[Vec3]| {
        let mut acc = Accum::new(n_gen);
        for s in chunk {
            if !is_finite(s) {
                continue;
            }
            if let Some((i, d2)) = nearest.find(s) {
                acc.sum[i] += s;
                acc.count[i] += 1;
                acc.energy_sum += d2;
                acc.n += 1;
            }
        }
        acc
    };
    let parts: Vec<Accum> = if parallel {
        samples.par_chunks(ASSIGN_CHUNK).map(chunk_acc).collect()
    } else {
        samples.chunks(ASSIGN_CHUNK).map(chunk_acc).collect()
    };
    let mut total = Accum::new(n_gen);
    for p in &parts {
        total.merge(p);
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn segment() -> BoxRegion {
        BoxRegion::new(Vec3::new(0.0, 0.0, 0.0), Vec3::new(10.0, 0.0, 0.0))
    }

    fn x(v: f64) -> Vec3 {
        Vec3::new(v, 0.0, 0.0)
    }

    #[test]
    fn hand_computed_two_steps_on_a_segment() {
        let params = LloydParams {
            alpha1: 0.5,
            beta1: 0.0,
            ..LloydParams::default()
        };
        assert_eq!(params.weights(1), (0.25, 0.75));
        let (a, b) = params.weights(2);
        assert!((a - 1.0 / 3.0).abs() < 1e-15 && (b - 2.0 / 3.0).abs() < 1e-15);

        let mut l = Lloyd::new(vec![x(2.0), x(8.0)]);
        // Cell of 2: {0, 1, 3} (mean 4/3); cell of 8: {7, 10} (mean 8.5).
        let samples = [x(0.0), x(1.0), x(3.0), x(7.0), x(10.0)];
        let s = l.step_with_samples(&segment(), &samples, &params);
        // j = 1: x <- 0.25 x + 0.75 u.
        let e = [0.25 * 2.0 + 0.75 * (4.0 / 3.0), 0.25 * 8.0 + 0.75 * 8.5];
        assert!(
            (l.generators()[0].x - e[0]).abs() < 1e-12
                && (l.generators()[1].x - e[1]).abs() < 1e-12
        );
        assert!((e[0] - 1.5).abs() < 1e-12 && (e[1] - 8.375).abs() < 1e-12);
        assert_eq!(l.counters(), &[2, 2]);
        assert_eq!(s.empty_cells, 0);
        assert_eq!(s.samples, 5);
        // Energy before: (4 + 1 + 1 + 1 + 4) / 5.
        assert!((s.energy_m2 - 11.0 / 5.0).abs() < 1e-12);
        assert!((s.max_move_m - 0.5).abs() < 1e-12);

        // j = 2: x <- 1/3 x + 2/3 u, same cells.
        l.step_with_samples(&segment(), &samples, &params);
        let e2 = [
            e[0] / 3.0 + 2.0 / 3.0 * (4.0 / 3.0),
            e[1] / 3.0 + 2.0 / 3.0 * 8.5,
        ];
        assert!(
            (l.generators()[0].x - e2[0]).abs() < 1e-12
                && (l.generators()[1].x - e2[1]).abs() < 1e-12
        );
        assert_eq!(l.counters(), &[3, 3]);

        // Classic Lloyd (alpha1 = beta1 = 0) jumps to the centroid.
        let classic = LloydParams {
            alpha1: 0.0,
            beta1: 0.0,
            ..LloydParams::default()
        };
        let mut l = Lloyd::new(vec![x(2.0), x(8.0)]);
        l.step_with_samples(&segment(), &samples, &classic);
        assert!(
            (l.generators()[0].x - 4.0 / 3.0).abs() < 1e-12
                && (l.generators()[1].x - 8.5).abs() < 1e-12
        );
    }

    #[test]
    fn ties_go_to_the_lowest_index() {
        let mut l = Lloyd::new(vec![x(2.0), x(8.0)]);
        let s = l.step_with_samples(&segment(), &[x(5.0)], &LloydParams::default());
        assert_eq!(l.counters(), &[2, 1]);
        assert_eq!(s.empty_cells, 1);
        assert!((l.generators()[0].x - (0.25 * 2.0 + 0.75 * 5.0)).abs() < 1e-12);
        assert_eq!(l.generators()[1], x(8.0));
    }

    #[test]
    fn empty_cell_leaves_generator_and_counter_unchanged() {
        let region = BoxRegion::new(Vec3::zeros(), Vec3::new(10.0, 10.0, 10.0));
        let far = Vec3::new(9.0, 9.0, 9.0);
        let mut l = Lloyd::new(vec![Vec3::new(1.0, 1.0, 1.0), far]);
        let samples: Vec<Vec3> = (0..50)
            .map(|k| Vec3::new(0.5 + 0.01 * k as f64, 1.0, 1.5))
            .collect();
        for _ in 0..3 {
            let s = l.step_with_samples(&region, &samples, &LloydParams::default());
            assert_eq!(s.empty_cells, 1);
        }
        assert_eq!(l.generators()[1], far);
        assert_eq!(l.counters(), &[4, 1]);
    }

    #[test]
    fn planar_region_keeps_z_fixed() {
        let region = BoxRegion::new(Vec3::new(0.0, 0.0, 3.0), Vec3::new(20.0, 10.0, 3.0));
        assert!(region.is_planar() && region.dimension() == 2);
        assert_eq!(region.volume_or_area(), 200.0);
        // One generator starts off the plane: it is projected onto it.
        let mut l = Lloyd::new(vec![
            Vec3::new(1.0, 1.0, 3.0),
            Vec3::new(5.0, 5.0, 7.0),
            Vec3::new(19.0, 2.0, 3.0),
        ]);
        let mut rng = StdRng::seed_from_u64(5);
        let d = Density::Gaussian {
            center_m: Vec3::new(10.0, 5.0, 0.0),
            sigma_m: Vec3::new(4.0, 2.0, 1.0),
        };
        for _ in 0..20 {
            l.step(&region, &d, &LloydParams::default(), &mut rng);
            assert!(l
                .generators()
                .iter()
                .all(|g| g.z == 3.0 && region.contains(g)));
        }
    }

    #[test]
    fn two_generators_in_the_unit_square_converge_to_a_half_split() {
        let region = BoxRegion::new(Vec3::zeros(), Vec3::new(1.0, 1.0, 0.0));
        let params = LloydParams {
            samples_per_iter: 4000,
            ..LloydParams::default()
        };
        for seed in 0..3u64 {
            let mut rng = StdRng::seed_from_u64(seed);
            let init = vec![
                Vec3::new(rng.random_range(0.0..1.0), rng.random_range(0.0..1.0), 0.0),
                Vec3::new(rng.random_range(0.0..1.0), rng.random_range(0.0..1.0), 0.0),
            ];
            let mut l = Lloyd::new(init);
            let stats = l.run(&region, &Density::Uniform, &params, &mut rng);
            assert!(stats.iterations >= 1);
            let g = l.generators();
            let pairs = [
                [Vec3::new(0.25, 0.5, 0.0), Vec3::new(0.75, 0.5, 0.0)],
                [Vec3::new(0.5, 0.25, 0.0), Vec3::new(0.5, 0.75, 0.0)],
            ];
            let ok = pairs.iter().any(|[a, b]| {
                ((g[0] - a).norm() < 0.02 && (g[1] - b).norm() < 0.02)
                    || ((g[0] - b).norm() < 0.02 && (g[1] - a).norm() < 0.02)
            });
            assert!(ok, "seed {seed}: {g:?} after {stats:?}");
        }
    }

    #[test]
    fn thin_box_converges_to_evenly_spaced_cell_centres() {
        let n = 5;
        let region = BoxRegion::new(Vec3::zeros(), Vec3::new(10.0, 0.2, 0.2));
        let init: Vec<Vec3> = (0..n)
            .map(|i| Vec3::new(0.5 + 0.4 * i as f64, 0.05, 0.15))
            .collect();
        let mut l = Lloyd::new(init);
        let mut rng = StdRng::seed_from_u64(42);
        let params = LloydParams {
            samples_per_iter: 10_000,
            max_iters: 400,
            ..LloydParams::default()
        };
        let stats = l.run(&region, &Density::Uniform, &params, &mut rng);
        let mut xs: Vec<f64> = l.generators().iter().map(|g| g.x).collect();
        xs.sort_by(f64::total_cmp);
        for (k, x) in xs.iter().enumerate() {
            let want = 10.0 * (k as f64 + 0.5) / n as f64;
            assert!((x - want).abs() < 0.1, "{xs:?} after {stats:?}");
        }
        assert!(l
            .generators()
            .iter()
            .all(|g| (g.y - 0.1).abs() < 0.02 && (g.z - 0.1).abs() < 0.02));
    }

    #[test]
    fn run_stops_on_patience_and_reports() {
        // A single generator with the classic update lands on the centroid of a fixed sample set.
        let region = BoxRegion::new(Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0));
        let mut l = Lloyd::new(vec![Vec3::new(0.5, 0.5, 0.5)]);
        let params = LloydParams {
            samples_per_iter: 200_000,
            tol_m: 0.01,
            patience: 3,
            ..LloydParams::default()
        };
        let stats = l.run(
            &region,
            &Density::Uniform,
            &params,
            &mut StdRng::seed_from_u64(1),
        );
        assert!(stats.converged && stats.iterations == 3, "{stats:?}");
        assert!(stats.last_max_move_m < 0.01);
        assert!((stats.last_energy_m2 - 0.25).abs() < 0.01); // 3 * 1/12
    }

    #[test]
    fn all_assignment_modes_agree_bit_for_bit() {
        let mut rng = StdRng::seed_from_u64(3);
        let region = BoxRegion::new(Vec3::zeros(), Vec3::new(30.0, 20.0, 10.0));
        let gens: Vec<Vec3> = (0..300)
            .map(|_| {
                region.min_m
                    + region.extent_m().component_mul(&Vec3::new(
                        rng.random(),
                        rng.random(),
                        rng.random(),
                    ))
            })
            .collect();
        let mut samples = Vec::new();
        Density::Uniform.sample(&region, 30_000, &mut rng, &mut samples);
        let reference = assign(
            &gens,
            &samples,
            Mode::Forced {
                grid: false,
                parallel: false,
            },
        );
        for (grid, parallel) in [(true, false), (false, true), (true, true)] {
            assert_eq!(
                assign(&gens, &samples, Mode::Forced { grid, parallel }),
                reference
            );
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        assert_eq!(
            pool.install(|| assign(&gens, &samples, Mode::Auto)),
            reference
        );
        assert_eq!(empirical_energy(&gens, &samples), reference.energy());
    }

    #[test]
    fn step_is_deterministic_across_thread_counts() {
        let region = BoxRegion::new(Vec3::zeros(), Vec3::new(30.0, 20.0, 10.0));
        let mut rng = StdRng::seed_from_u64(8);
        let gens: Vec<Vec3> = (0..100)
            .map(|_| Vec3::new(rng.random(), rng.random(), rng.random()) * 10.0)
            .collect();
        let params = LloydParams {
            samples_per_iter: 100_000,
            ..LloydParams::default()
        };
        let run = || {
            let mut l = Lloyd::new(gens.clone());
            let mut rng = StdRng::seed_from_u64(77);
            for _ in 0..3 {
                l.step(&region, &Density::Uniform, &params, &mut rng);
            }
            (l.generators().to_vec(), l.counters().to_vec())
        };
        let a = run();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool.install(run);
        assert_eq!(a, b);
    }

    #[test]
    fn join_leave_and_reset() {
        let mut l = Lloyd::new(vec![x(1.0), x(9.0)]);
        l.step_with_samples(&segment(), &[x(0.0), x(10.0)], &LloydParams::default());
        assert_eq!(l.counters(), &[2, 2]);
        assert_eq!(l.push(x(5.0)), 2);
        assert_eq!(l.counters(), &[2, 2, 1]);
        assert_eq!(l.remove(0).x, 0.25 * 1.0);
        assert_eq!(l.counters(), &[2, 1]);
        l.set_generators(vec![x(1.0), x(2.0), x(3.0)]);
        assert_eq!(l.counters(), &[2, 1, 1]);
        l.reset_counters();
        assert_eq!(l.counters(), &[1, 1, 1]);
        // No generators: nothing happens, energy is infinite.
        let mut e = Lloyd::new(vec![]);
        let s = e.step_with_samples(&segment(), &[x(1.0)], &LloydParams::default());
        assert_eq!(
            (s.max_move_m, s.empty_cells, s.energy_m2),
            (0.0, 0, f64::INFINITY)
        );
    }

    #[test]
    fn non_finite_inputs_are_contained() {
        let region = BoxRegion::new(Vec3::zeros(), Vec3::new(1.0, 2.0, 0.0));
        let mut l = Lloyd::new(vec![
            Vec3::new(f64::NAN, 5.0, 1.0),
            Vec3::new(0.2, 0.2, 0.0),
        ]);
        let s = l.step_with_samples(
            &region,
            &[Vec3::new(f64::NAN, 0.0, 0.0), Vec3::new(0.5, 1.0, 0.0)],
            &LloydParams::default(),
        );
        assert_eq!(s.samples, 1);
        assert!(s.max_move_m.is_infinite());
        assert!(l.generators().iter().all(|g| region.contains(g)));
    }

    #[test]
    fn region_helpers() {
        let r = BoxRegion::new(Vec3::new(1.0, 5.0, 2.0), Vec3::new(0.0, 3.0, 2.0));
        assert_eq!(r.min_m, Vec3::new(0.0, 3.0, 2.0));
        assert_eq!(r.max_m, Vec3::new(1.0, 5.0, 2.0));
        assert!(r.validate().is_ok());
        assert!(r.contains(&Vec3::new(1.0 + 1e-12, 3.0, 2.0)));
        assert!(!r.contains(&Vec3::new(1.1, 3.0, 2.0)));
        assert!(!r.contains(&Vec3::new(f64::NAN, 3.0, 2.0)));
        assert_eq!(
            r.clamp(&Vec3::new(-1.0, f64::NAN, 7.0)),
            Vec3::new(0.0, 4.0, 2.0)
        );
        assert_eq!(r.volume_or_area(), 2.0);
        let cube = BoxRegion::new(Vec3::zeros(), Vec3::new(2.0, 3.0, 4.0));
        assert!(!cube.is_planar());
        assert_eq!(cube.volume_or_area(), 24.0);
        let bad = BoxRegion {
            min_m: Vec3::new(1.0, 0.0, 0.0),
            max_m: Vec3::zeros(),
        };
        assert!(matches!(bad.validate(), Err(LloydError::Region { .. })));
    }

    #[test]
    fn params_defaults_validation_and_serde() {
        let p = LloydParams::default();
        assert_eq!(
            (
                p.samples_per_iter,
                p.alpha1,
                p.beta1,
                p.max_iters,
                p.tol_m,
                p.patience
            ),
            (4000, 0.5, 0.0, 300, 1e-3, 5)
        );
        assert!(p.validate().is_ok());
        assert_eq!((p.alpha2(), p.beta2()), (0.5, 1.0));
        let field = |q: LloydParams| match q.validate() {
            Err(LloydError::Param { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        assert_eq!(field(LloydParams { alpha1: 1.0, ..p }), "alpha1");
        assert_eq!(field(LloydParams { alpha1: -0.1, ..p }), "alpha1");
        assert_eq!(field(LloydParams { beta1: 1.0, ..p }), "beta1");
        assert_eq!(
            field(LloydParams {
                beta1: f64::NAN,
                ..p
            }),
            "beta1"
        );
        assert_eq!(
            field(LloydParams {
                samples_per_iter: 0,
                ..p
            }),
            "samples_per_iter"
        );
        assert_eq!(field(LloydParams { max_iters: 0, ..p }), "max_iters");
        assert_eq!(field(LloydParams { tol_m: -1.0, ..p }), "tol_m");
        assert_eq!(field(LloydParams { patience: 0, ..p }), "patience");
        assert_eq!(field(LloydParams { tol_m: 1e300, ..p }), "tol_m");
        assert_eq!(
            field(LloydParams {
                max_iters: 100_001,
                ..p
            }),
            "max_iters"
        );
        let msg = LloydParams { beta1: 1.5, ..p }
            .validate()
            .unwrap_err()
            .to_string();
        assert!(msg.contains("beta1") && msg.contains("1.5"), "{msg}");

        let q: LloydParams = toml::from_str("alpha1 = 0.25\nsamples_per_iter = 1000").unwrap();
        assert_eq!(
            q,
            LloydParams {
                alpha1: 0.25,
                samples_per_iter: 1000,
                ..p
            }
        );
        assert!(toml::from_str::<LloydParams>("alpha2 = 0.5").is_err());
    }

    fn region_and_points() -> impl Strategy<Value = (BoxRegion, Vec<Vec3>)> {
        let axis = (
            -50.0f64..50.0,
            prop_oneof![1 => Just(0.0), 4 => 0.01f64..40.0],
        );
        (axis.clone(), axis.clone(), axis, 1usize..40).prop_flat_map(|(ax, ay, az, n)| {
            let region = BoxRegion::new(
                Vec3::new(ax.0, ay.0, az.0),
                Vec3::new(ax.0 + ax.1, ay.0 + ay.1, az.0 + az.1),
            );
            let pts = prop::collection::vec((0.0f64..=1.0, 0.0f64..=1.0, 0.0f64..=1.0), n)
                .prop_map(move |u| {
                    u.into_iter()
                        .map(|(a, b, c)| {
                            region.min_m + region.extent_m().component_mul(&Vec3::new(a, b, c))
                        })
                        .map(|p| region.clamp(&p))
                        .collect::<Vec<_>>()
                });
            (Just(region), pts)
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        #[test]
        fn generators_stay_inside(
            (region, init) in region_and_points(),
            steps in 1usize..8,
            alpha1 in 0.0f64..0.999,
            beta1 in 0.0f64..0.999,
            q in 1usize..600,
            seed in any::<u64>(),
            gaussian in any::<bool>(),
        ) {
            let params = LloydParams { samples_per_iter: q, alpha1, beta1, ..LloydParams::default() };
            let density = if gaussian {
                Density::Gaussian { center_m: region.max_m + Vec3::repeat(1.0), sigma_m: region.extent_m() * 0.3 + Vec3::repeat(0.01) }
            } else {
                Density::Uniform
            };
            let mut l = Lloyd::new(init);
            let mut rng = StdRng::seed_from_u64(seed);
            for _ in 0..steps {
                l.step(&region, &density, &params, &mut rng);
                for g in l.generators() {
                    prop_assert!(region.contains(g), "{:?} outside {:?}", g, region);
                    for a in 0..3 {
                        if region.min_m[a] == region.max_m[a] {
                            prop_assert_eq!(g[a], region.min_m[a]);
                        }
                    }
                }
            }
        }

        #[test]
        fn step_does_not_raise_energy_on_the_same_samples(
            (region, init) in region_and_points(),
            samples_u in prop::collection::vec((0.0f64..=1.0, 0.0f64..=1.0, 0.0f64..=1.0), 1..400),
            alpha1 in 0.0f64..0.999,
            beta1 in 0.0f64..0.999,
            j in 1u64..50,
        ) {
            let samples: Vec<Vec3> = samples_u
                .into_iter()
                .map(|(a, b, c)| region.clamp(&(region.min_m + region.extent_m().component_mul(&Vec3::new(a, b, c)))))
                .collect();
            let params = LloydParams { alpha1, beta1, ..LloydParams::default() };
            let mut l = Lloyd::new(init);
            l.counters.iter_mut().for_each(|c| *c = j);
            let before = empirical_energy(l.generators(), &samples);
            let s = l.step_with_samples(&region, &samples, &params);
            prop_assert_eq!(s.energy_m2, before);
            let after = empirical_energy(l.generators(), &samples);
            prop_assert!(after <= before + 1e-9 * before.max(1.0), "before {} after {}", before, after);
        }
    }
}
