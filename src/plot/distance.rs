//! The distance plot (the paper's Fig. 5B): distance from UAV 1 to every other UAV over time,
//! the minimum over all pairs, the safety radius `r_s` and the snapshot times.

use super::scene::{fmt_time, Scene, MAX_POINTS_PER_UAV};
use super::style::{self, KeyItem, GRID};
use super::{de, Figure, FIGURE_SIZE_PX};
use crate::geom::Vec3;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

const KEY_W: u32 = 250;
const TITLE_H: u32 = 56;
const MIN_RED: RGBColor = RGBColor(200, 20, 20);

pub struct DistancePlot<'s, 'a> {
    scene: &'s Scene<'a>,
    /// Per UAV k >= 2 (index k - 2): (t, |p_k - p_1|), decimated.
    from_first: Vec<Vec<(f64, f64)>>,
    /// (t, min over all pairs), decimated keeping each window's minimum.
    min_pair: Vec<(f64, f64)>,
    /// The overall minimum (t, d).
    global_min: Option<(f64, f64)>,
    y_max: f64,
}

fn min_pair_distance(p: &[Vec3]) -> Option<f64> {
    let mut best: Option<f64> = None;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = (p[i] - p[j]).norm();
            if d.is_finite() && best.is_none_or(|b| d < b) {
                best = Some(d);
            }
        }
    }
    best
}

impl<'s, 'a> DistancePlot<'s, 'a> {
    pub fn new(scene: &'s Scene<'a>) -> Self {
        let samples = &scene.input.traj.samples;
        let n = scene.n_uavs;
        let stride = samples.len().div_ceil(MAX_POINTS_PER_UAV).max(1);
        let mut from_first = vec![Vec::new(); n.saturating_sub(1)];
        for s in samples.iter().step_by(stride) {
            for (k, line) in from_first.iter_mut().enumerate() {
                let d = (s.pos_enu_m[k + 1] - s.pos_enu_m[0]).norm();
                if d.is_finite() {
                    line.push((s.t_s, d));
                }
            }
        }
        let mut min_pair = Vec::new();
        for window in samples.chunks(stride) {
            let best = window
                .iter()
                .filter_map(|s| min_pair_distance(&s.pos_enu_m).map(|d| (s.t_s, d)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            min_pair.extend(best);
        }
        let global_min = min_pair.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1));
        let d_max = from_first
            .iter()
            .flatten()
            .map(|x| x.1)
            .chain(min_pair.iter().map(|x| x.1))
            .fold(0.0f64, f64::max);
        let y_max = (d_max.max(scene.input.safety_radius_m) * 1.08).max(1.0);
        DistancePlot {
            scene,
            from_first,
            min_pair,
            global_min,
            y_max,
        }
    }
}

impl Figure for DistancePlot<'_, '_> {
    fn size_px(&self) -> (u32, u32) {
        FIGURE_SIZE_PX
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let s = self.scene;
        let n = s.n_uavs;
        let (w, _) = FIGURE_SIZE_PX;
        let r_s = s.input.safety_radius_m;
        let y_max = self.y_max;
        root.fill(&WHITE).map_err(de)?;
        let (top, body) = root.split_vertically(TITLE_H);
        top.draw(&Text::new(
            format!("{} \u{2014} inter-UAV distances", s.input.title),
            ((w / 2) as i32, (TITLE_H / 2) as i32),
            style::anchored(style::bold(style::TITLE_PX), HPos::Center, VPos::Center),
        ))
        .map_err(de)?;
        let (left, key) = body.split_horizontally(w - KEY_W);
        let t1 = if s.t1 > s.t0 { s.t1 } else { s.t0 + 1.0 };
        let mut chart = ChartBuilder::on(&left)
            .margin(20)
            .margin_top(34)
            .x_label_area_size(64)
            .y_label_area_size(84)
            .build_cartesian_2d(s.t0..t1, 0.0..self.y_max)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc("distance (m)")
            .axis_desc_style(style::text(style::AXIS_DESC_PX))
            .label_style(style::text(style::TICK_PX))
            .light_line_style(GRID.mix(0.45))
            .max_light_lines(4)
            .bold_line_style(GRID)
            .x_labels(14)
            .y_labels(10)
            .y_label_formatter(&|v| {
                if y_max >= 10.0 {
                    format!("{v:.0}")
                } else {
                    format!("{v:.1}")
                }
            })
            .x_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .map_err(de)?;

        let label = style::anchored(style::text(style::TICK_PX - 2), HPos::Center, VPos::Bottom);
        for snap in &s.snapshots {
            let t = snap.t_s;
            chart
                .draw_series(std::iter::once(DashedPathElement::new(
                    vec![(t, 0.0), (t, self.y_max)],
                    8,
                    6,
                    RGBColor(120, 120, 120).stroke_width(1),
                )))
                .map_err(de)?;
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((t, self.y_max))
                        + Text::new(fmt_time(t), (0, -4), label.clone()),
                ))
                .map_err(de)?;
        }

        for (k, line) in self.from_first.iter().enumerate() {
            let c = style::uav_colour(k + 1, n);
            let width = if n > 10 { 1 } else { 2 };
            chart
                .draw_series(LineSeries::new(line.iter().copied(), c.stroke_width(width)))
                .map_err(de)?;
        }
        if !self.min_pair.is_empty() {
            chart
                .draw_series(LineSeries::new(
                    self.min_pair.iter().copied(),
                    BLACK.stroke_width(4),
                ))
                .map_err(de)?;
        }
        chart
            .draw_series(DashedLineSeries::new(
                vec![(s.t0, r_s), (t1, r_s)],
                12,
                8,
                MIN_RED.stroke_width(3),
            ))
            .map_err(de)?;
        if let Some((t, d)) = self.global_min {
            chart
                .draw_series(std::iter::once(Circle::new(
                    (t, d),
                    7,
                    BLACK.stroke_width(2),
                )))
                .map_err(de)?;
        } else {
            let mid = style::anchored(style::text(style::LABEL_PX), HPos::Center, VPos::Center);
            chart
                .draw_series(std::iter::once(Text::new(
                    "a single UAV: no inter-UAV distance",
                    ((s.t0 + t1) / 2.0, self.y_max / 2.0),
                    mid,
                )))
                .map_err(de)?;
        }

        let mut items = vec![
            KeyItem::Line(BLACK.into(), 4, "min over all pairs"),
            KeyItem::Dashed(MIN_RED.into(), 3, format!("r_s = {r_s:.2} m")),
            KeyItem::Dashed(RGBColor(120, 120, 120).into(), 1, "snapshot time".into()),
        ];
        if let Some((t, d)) = self.global_min {
            items.push(KeyItem::Ring(BLACK.into(), "overall minimum:"));
            items.push(KeyItem::Note(format!("{d:.2} m at t = {t:.1} s")));
        }
        let key = key.margin(TITLE_H / 2, 10, 0, 10);
        let header = if n > 1 { "d(UAV 1, UAV k)" } else { "UAVs" };
        style::draw_key(&key, header, n, n > 1, &items)
    }
}
