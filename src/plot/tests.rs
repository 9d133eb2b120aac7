//! Tests of the plotting module: files written, PNG headers, SVG text, errors, large inputs.

use super::*;
use crate::geom::Vec3;
use crate::sim::trajectory::Sample;
use crate::world::obstacle::Shape;

/// `n` UAVs flying +x at 2 m/s in a line abreast, weaving sideways, for `secs` at 10 Hz.
pub(super) fn synthetic(n: usize, secs: f64) -> Trajectory {
    let steps = (secs * 10.0) as usize + 1;
    let samples = (0..steps)
        .map(|k| {
            let t = k as f64 * 0.1;
            let pos: Vec<Vec3> = (0..n)
                .map(|i| {
                    let lane = (i as f64 - (n as f64 - 1.0) / 2.0) * 4.0;
                    let weave = 3.0 * (0.15 * t + i as f64 * 0.7).sin();
                    Vec3::new(
                        2.0 * t + (i % 2) as f64,
                        lane + weave,
                        10.0 + 0.5 * i as f64,
                    )
                })
                .collect();
            let goals = pos.iter().map(|p| p + Vec3::new(1.0, 0.5, 0.0)).collect();
            Sample {
                t_s: t,
                vel_enu_mps: vec![Vec3::new(2.0, 0.0, 0.0); n],
                goal_enu_m: Some(goals),
                pos_enu_m: pos,
            }
        })
        .collect();
    Trajectory { n_uavs: n, samples }
}

pub(super) fn scene_objects() -> (Vec<Obstacle>, Vec<Obstacle>) {
    let buildings = vec![Obstacle::building(
        1,
        Vec3::new(30.0, 12.0, 0.0),
        Vec3::new(45.0, 25.0, 20.0),
    )];
    let obstacles = vec![
        Obstacle {
            id: 1,
            shape: Shape::Sphere { radius_m: 2.0 },
            center0_enu_m: Vec3::new(70.0, -20.0, 11.0),
            vel_enu_mps: Vec3::new(0.0, 1.0, 0.0),
            start_s: 10.0,
        },
        Obstacle {
            id: 2,
            shape: Shape::Cylinder {
                radius_m: 1.5,
                height_m: 24.0,
            },
            center0_enu_m: Vec3::new(50.0, -6.0, 12.0),
            vel_enu_mps: Vec3::zeros(),
            start_s: 0.0,
        },
    ];
    (buildings, obstacles)
}

fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    assert_eq!(&b[12..16], b"IHDR");
    let be = |o: usize| u32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    (be(16), be(20))
}

fn input<'a>(
    traj: &'a Trajectory,
    b: &'a [Obstacle],
    o: &'a [Obstacle],
    snaps: &'a [f64],
    three_d: bool,
) -> PlotInput<'a> {
    PlotInput {
        traj,
        buildings: b,
        route: &[],
        obstacles: o,
        snapshot_times_s: snaps,
        three_d,
        safety_radius_m: 2.0,
        title: "synthetic",
    }
}

#[test]
fn writes_2d_figures_as_svg_and_png() {
    let traj = synthetic(4, 60.0);
    let (b, o) = scene_objects();
    let dir = tempfile::tempdir().unwrap();
    let snaps = [0.0, 20.0, 35.0, 60.0];
    let paths = write_all(dir.path(), &input(&traj, &b, &o, &snaps, false)).unwrap();
    let names: Vec<String> = paths
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "plan_view.svg",
            "plan_view.png",
            "distances.svg",
            "distances.png"
        ]
    );
    for p in &paths {
        assert!(p.exists(), "{} missing", p.display());
    }
    let (w, h) = png_size(&dir.path().join("plan_view.png"));
    assert_eq!(w, 1600);
    assert!((600..=1200).contains(&h), "plan view height {h}");
    assert_eq!(png_size(&dir.path().join("distances.png")), FIGURE_SIZE_PX);
    let plan = std::fs::read_to_string(dir.path().join("plan_view.svg")).unwrap();
    assert!(plan.contains("<svg"));
    assert!(plan.contains("t = 35 s"));
    assert!(plan.contains("x east (m)"));
    assert!(plan.contains("UAV 4"));
    let dist = std::fs::read_to_string(dir.path().join("distances.svg")).unwrap();
    assert!(dist.contains("<svg"));
    assert!(dist.contains("distance (m)"));
    assert!(dist.contains("t (s)"));
    assert!(dist.contains("r_s = 2.00 m"));
    assert!(!dir.path().join("view_3d.png").exists());
}

#[test]
fn writes_3d_view_when_asked() {
    let traj = synthetic(4, 60.0);
    let (b, o) = scene_objects();
    let dir = tempfile::tempdir().unwrap();
    let paths = write_all(dir.path(), &input(&traj, &b, &o, &[10.0, 40.0], true)).unwrap();
    assert_eq!(paths.len(), 6);
    assert_eq!(png_size(&dir.path().join("view_3d.png")), FIGURE_SIZE_PX);
    let svg = std::fs::read_to_string(dir.path().join("view_3d.svg")).unwrap();
    assert!(svg.contains("<svg"));
    assert!(svg.contains("t = 40 s"));
    assert!(svg.contains("z up (m)"));
}

#[test]
fn empty_trajectory_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let empty = Trajectory::default();
    let err = write_all(dir.path(), &input(&empty, &[], &[], &[], true)).unwrap_err();
    assert!(matches!(err, PlotError::Empty(_)), "{err}");
    assert!(err.to_string().contains("nothing to plot"));
    let no_samples = Trajectory {
        n_uavs: 3,
        samples: vec![],
    };
    assert!(matches!(
        write_all(dir.path(), &input(&no_samples, &[], &[], &[], false)),
        Err(PlotError::Empty(_))
    ));
    let mut bad = synthetic(3, 1.0);
    bad.samples[2].pos_enu_m.pop();
    assert!(matches!(
        write_all(dir.path(), &input(&bad, &[], &[], &[], false)),
        Err(PlotError::Invalid(_))
    ));
}

#[test]
fn single_uav_and_no_extras_still_plot() {
    let traj = synthetic(1, 5.0);
    let dir = tempfile::tempdir().unwrap();
    let paths = write_all(dir.path(), &input(&traj, &[], &[], &[], true)).unwrap();
    assert_eq!(paths.len(), 6);
    // One sample only: degenerate ranges must not panic.
    let mut one = synthetic(3, 0.0);
    one.samples.truncate(1);
    write_all(dir.path(), &input(&one, &[], &[], &[0.0, 99.0], true)).unwrap();
}

#[test]
fn large_fleet_plots_quickly() {
    let traj = synthetic(50, 144.9);
    assert_eq!(traj.samples.len(), 1450);
    let (b, o) = scene_objects();
    let dir = tempfile::tempdir().unwrap();
    let start = std::time::Instant::now();
    write_all(dir.path(), &input(&traj, &b, &o, &[0.0, 70.0, 140.0], true)).unwrap();
    let took = start.elapsed();
    assert!(took.as_secs_f64() < 20.0, "took {took:?}");
}

/// Writes sample figures for eyeballing: `AVIARY_PLOT_SAMPLES=/tmp/plot-samples cargo test`.
#[test]
fn write_samples_when_asked() {
    let Ok(out) = std::env::var("AVIARY_PLOT_SAMPLES") else {
        return;
    };
    let (b, o) = scene_objects();
    let small = synthetic(4, 60.0);
    let dir = Path::new(&out);
    write_all(
        &dir.join("small"),
        &input(&small, &b, &o, &[0.0, 20.0, 35.0, 60.0], true),
    )
    .unwrap();
    let big = synthetic(50, 144.9);
    write_all(
        &dir.join("large"),
        &input(&big, &b, &o, &[0.0, 70.0, 140.0], true),
    )
    .unwrap();
}
