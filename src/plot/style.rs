//! Shared look of the figures: embedded font registration, UAV colours, obstacle colours,
//! text sizes and the colour-key panel drawn beside every figure.

use super::{de, PlotError};
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// The family every text style uses (registered from the embedded DejaVu Sans).
pub const FONT: &str = "sans-serif";
pub const TITLE_PX: u32 = 30;
pub const AXIS_DESC_PX: u32 = 22;
pub const TICK_PX: u32 = 18;
pub const LABEL_PX: u32 = 18;
pub const KEY_PX: u32 = 17;
pub const SMALL_PX: u32 = 15;

pub const BUILDING_FILL: RGBColor = RGBColor(170, 170, 170);
pub const BUILDING_EDGE: RGBColor = RGBColor(85, 85, 85);
pub const OBSTACLE: RGBColor = RGBColor(110, 70, 40);
/// The barrier's route on the plan view.
pub const ROUTE: RGBColor = RGBColor(90, 90, 160);
pub const GRID: RGBColor = RGBColor(225, 225, 225);

/// Registers DejaVu Sans (regular and bold) as plotters' "sans-serif"; idempotent.
pub fn register_fonts() -> Result<(), PlotError> {
    use plotters::style::{register_font, FontStyle};
    register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| PlotError::Font("DejaVu Sans regular is not a valid font".into()))?;
    register_font(FONT, FontStyle::Bold, dejavu::sans::bold())
        .map_err(|_| PlotError::Font("DejaVu Sans bold is not a valid font".into()))?;
    Ok(())
}

/// A text style in the embedded font.
pub fn text(px: u32) -> TextStyle<'static> {
    (FONT, px).into_font().color(&BLACK)
}

/// Bold variant of [`text`].
pub fn bold(px: u32) -> TextStyle<'static> {
    (FONT, px).into_font().style(FontStyle::Bold).color(&BLACK)
}

/// Text with an explicit anchor.
pub fn anchored(style: TextStyle<'static>, h: HPos, v: VPos) -> TextStyle<'static> {
    style.pos(Pos::new(h, v))
}

/// Colour of UAV `i + 1`, the same in every figure: a Tableau-like palette for small fleets,
/// evenly spaced hues for large ones.
pub fn uav_colour(i: usize, n: usize) -> RGBColor {
    const SMALL: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(227, 119, 194),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    if n <= SMALL.len() {
        return SMALL[i];
    }
    let h = i as f64 / n as f64;
    let l = if i % 2 == 0 { 0.42 } else { 0.55 };
    hsl_to_rgb(h, 0.75, l)
}

fn hsl_to_rgb(h: f64, s: f64, l: f64) -> RGBColor {
    let c = (1.0 - (2.0 * l - 1.0).abs()) * s;
    let hp = h * 6.0;
    let x = c * (1.0 - (hp % 2.0 - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = l - c / 2.0;
    let to = |v: f64| ((v + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    RGBColor(to(r), to(g), to(b))
}

/// One symbol explained in the key.
pub enum KeyItem {
    Line(RGBAColor, u32, &'static str),
    Dashed(RGBAColor, u32, String),
    Rect(RGBAColor, RGBAColor, &'static str),
    Ring(RGBAColor, &'static str),
    Disc(RGBAColor, &'static str),
    Cross(RGBAColor, &'static str),
    /// A line of text without a symbol.
    Note(String),
}

/// Up to this many UAVs the key has a swatch per UAV (in columns past a screenful); beyond, one
/// colour strip from UAV 1 to UAV N, and the distance plot shows bands instead of a line per UAV.
pub const KEY_UAV_LIMIT: usize = 20;

/// Draws the key: a header, a swatch per UAV (in columns when the fleet is large; one colour strip
/// past [`KEY_UAV_LIMIT`]), then the symbols of the figure.
pub fn draw_key<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    header: &str,
    n_uavs: usize,
    first_is_reference: bool,
    items: &[KeyItem],
) -> Result<(), String> {
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let row = 24;
    let mut y = 10;
    let tl = anchored(text(KEY_PX), HPos::Left, VPos::Center);
    area.draw(&Text::new(
        header.to_string(),
        (10, y + 8),
        anchored(bold(LABEL_PX), HPos::Left, VPos::Center),
    ))
    .map_err(de)?;
    y += row + 6;
    if n_uavs > KEY_UAV_LIMIT {
        // One strip of every UAV's colour, labelled with the first and the last id.
        let (x0, x1) = (10, w - 20);
        let span = (x1 - x0).max(1) as usize;
        for px in 0..span {
            let i = px * n_uavs / span;
            let col = uav_colour(i, n_uavs);
            area.draw(&PathElement::new(
                vec![(x0 + px as i32, y), (x0 + px as i32, y + 14)],
                col.stroke_width(1),
            ))
            .map_err(de)?;
        }
        let below = anchored(text(KEY_PX), HPos::Left, VPos::Top);
        area.draw(&Text::new("UAV 1".to_string(), (x0, y + 18), below))
            .map_err(de)?;
        area.draw(&Text::new(
            format!("UAV {n_uavs}"),
            (x1, y + 18),
            anchored(text(KEY_PX), HPos::Right, VPos::Top),
        ))
        .map_err(de)?;
        y += 2 * row + 10;
        return draw_items(area, y, row, &tl, items);
    }
    let rows_free = ((h - y - row * (items.len() as i32 + 1) - 10) / row).max(1) as usize;
    let cols = n_uavs.div_ceil(rows_free).clamp(1, 6);
    let rows = n_uavs.div_ceil(cols);
    let col_w = (w - 10) / cols as i32;
    for i in 0..n_uavs {
        let (c, r) = (i / rows, i % rows);
        let x0 = 10 + c as i32 * col_w;
        let yy = y + r as i32 * row + 8;
        let col = uav_colour(i, n_uavs);
        area.draw(&PathElement::new(
            vec![(x0, yy), (x0 + 22, yy)],
            col.stroke_width(3),
        ))
        .map_err(de)?;
        area.draw(&Circle::new((x0 + 11, yy), 4, col.filled()))
            .map_err(de)?;
        let label = if cols == 1 && i == 0 && first_is_reference {
            "UAV 1 (reference)".to_string()
        } else if cols == 1 {
            format!("UAV {}", i + 1)
        } else {
            format!("{}", i + 1)
        };
        area.draw(&Text::new(label, (x0 + 28, yy), tl.clone()))
            .map_err(de)?;
    }
    y += rows as i32 * row + row / 2;
    draw_items(area, y, row, &tl, items)
}

/// The figure's own symbols, one per row from `y`.
fn draw_items<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    mut y: i32,
    row: i32,
    tl: &TextStyle<'static>,
    items: &[KeyItem],
) -> Result<(), String> {
    for item in items {
        let yy = y + 8;
        let (x0, x1) = (10, 34);
        let label: &str = match item {
            KeyItem::Line(c, wd, l) => {
                area.draw(&PathElement::new(
                    vec![(x0, yy), (x1, yy)],
                    c.stroke_width(*wd),
                ))
                .map_err(de)?;
                l
            }
            KeyItem::Dashed(c, wd, l) => {
                area.draw(&DashedPathElement::new(
                    vec![(x0, yy), (x1, yy)],
                    6,
                    4,
                    c.stroke_width(*wd),
                ))
                .map_err(de)?;
                l
            }
            KeyItem::Rect(fill, edge, l) => {
                area.draw(&Rectangle::new([(x0, yy - 7), (x1, yy + 7)], fill.filled()))
                    .map_err(de)?;
                area.draw(&Rectangle::new([(x0, yy - 7), (x1, yy + 7)], *edge))
                    .map_err(de)?;
                l
            }
            KeyItem::Ring(c, l) => {
                area.draw(&Circle::new((22, yy), 8, c.stroke_width(2)))
                    .map_err(de)?;
                l
            }
            KeyItem::Disc(c, l) => {
                area.draw(&Circle::new((22, yy), 5, c.filled()))
                    .map_err(de)?;
                area.draw(&Circle::new((22, yy), 5, BLACK.stroke_width(1)))
                    .map_err(de)?;
                l
            }
            KeyItem::Cross(c, l) => {
                area.draw(&Cross::new((22, yy), 5, c.stroke_width(2)))
                    .map_err(de)?;
                l
            }
            KeyItem::Note(l) => {
                area.draw(&Text::new(l.clone(), (x0, yy), tl.clone()))
                    .map_err(de)?;
                y += row;
                continue;
            }
        };
        area.draw(&Text::new(label.to_string(), (x1 + 8, yy), tl.clone()))
            .map_err(de)?;
        y += row;
    }
    Ok(())
}
