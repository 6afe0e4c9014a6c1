//! Figures as PNG and SVG: cost maps, potential surfaces, contour lines, trajectories.
//!
//! Everything here is glue over plotters; the data comes from the pure core. Text is drawn with
//! a font embedded in the binary, so figures look the same on every machine.

use anyhow::{anyhow, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is ours and valid; a failure would only lose the labels.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A scalar field over a grid, row 0 at the top, laid over a world extent.
pub struct Raster<'a> {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Row-major values, row 0 at the top; non-finite values are drawn as obstacles (black).
    pub values: &'a [f64],
    /// Name of the quantity, for the colour bar.
    pub label: &'a str,
}

/// A polyline or a set of dots in world coordinates.
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Dots (`Some(radius in pixels)`) or a line (`None`).
    pub dots: Option<i32>,
}

/// One figure.
pub struct Figure<'a> {
    /// Title.
    pub title: String,
    /// World extent (x0, y0, x1, y1) in metres.
    pub extent: (f64, f64, f64, f64),
    /// Background field.
    pub raster: Option<Raster<'a>>,
    /// Obstacle cells as rectangles (lower-left, upper-right), drawn in light grey.
    pub obstacles: Vec<[(f64, f64); 2]>,
    /// Contour line segments, drawn in grey.
    pub contours: Vec<((f64, f64), (f64, f64))>,
    /// Lines and dots with legend entries.
    pub series: Vec<Series>,
    /// Start marker.
    pub start: Option<(f64, f64)>,
    /// Goal marker.
    pub goal: Option<(f64, f64)>,
    /// Legend texts of the start and goal markers.
    pub marker_labels: (&'static str, &'static str),
}

/// A viridis-like colour for t in [0, 1].
fn colormap(t: f64) -> RGBColor {
    const STOPS: [(f64, (u8, u8, u8)); 5] = [
        (0.0, (68, 1, 84)),
        (0.25, (59, 82, 139)),
        (0.5, (33, 145, 140)),
        (0.75, (94, 201, 98)),
        (1.0, (253, 231, 37)),
    ];
    let t = t.clamp(0.0, 1.0);
    for w in STOPS.windows(2) {
        let ((t0, c0), (t1, c1)) = (w[0], w[1]);
        if t <= t1 {
            let f = (t - t0) / (t1 - t0);
            let mix = |a: u8, b: u8| (a as f64 + f * (b as f64 - a as f64)).round() as u8;
            return RGBColor(mix(c0.0, c1.0), mix(c0.1, c1.1), mix(c0.2, c1.2));
        }
    }
    RGBColor(253, 231, 37)
}

fn finite_range(values: &[f64]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in values.iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if hi <= lo {
        (lo, lo + 1.0)
    } else {
        (lo, hi)
    }
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure<'_>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing failed: {err:?}");
    root.fill(&WHITE).map_err(e)?;
    let (x0, y0, x1, y1) = fig.extent;
    let (plot_area, bar_area) = if fig.raster.is_some() {
        let (w, _) = root.dim_in_pixel();
        root.split_horizontally(w.saturating_sub(110))
    } else {
        root.split_horizontally(root.dim_in_pixel().0)
    };
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(&fig.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(52)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .disable_mesh()
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    if let Some(r) = &fig.raster {
        let (lo, hi) = finite_range(r.values);
        let (cw, ch) = ((x1 - x0) / r.width as f64, (y1 - y0) / r.height as f64);
        // A rectangle a block of b × b cells, so that a figure holds at most MAX_SIDE² of
        // them whatever the map's size: a block takes its highest value, or black when it
        // holds an obstacle (b is 1 for every map up to MAX_SIDE cells a side).
        let b = block(r.width, r.height);
        let (bw, bh) = (r.width.div_ceil(b), r.height.div_ceil(b));
        chart
            .draw_series((0..bw * bh).map(|i| {
                let (br, bc) = (i / bw, i % bw);
                let (rows, cols) = (
                    br * b..((br + 1) * b).min(r.height),
                    bc * b..((bc + 1) * b).min(r.width),
                );
                let cells = rows.clone().flat_map(|row| {
                    &r.values[row * r.width + cols.start..row * r.width + cols.end]
                });
                let v = cells
                    .copied()
                    .try_fold(f64::NEG_INFINITY, |m, x| x.is_finite().then(|| m.max(x)))
                    .unwrap_or(f64::NAN);
                let color = if v.is_finite() {
                    colormap((v - lo) / (hi - lo))
                } else {
                    BLACK
                };
                let xa = x0 + cols.start as f64 * cw;
                let ya = y1 - rows.end as f64 * ch;
                let (n_c, n_r) = (cols.len() as f64, rows.len() as f64);
                Rectangle::new([(xa, ya), (xa + n_c * cw, ya + n_r * ch)], color.filled())
            }))
            .map_err(e)?;
        // Colour bar.
        let mut bar = ChartBuilder::on(&bar_area)
            .margin_top(46)
            .margin_bottom(54)
            .margin_right(50)
            .y_label_area_size(0)
            .right_y_label_area_size(45)
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(e)?;
        bar.configure_mesh()
            .disable_x_axis()
            .disable_mesh()
            .y_desc(r.label)
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(e)?;
        let n = 64;
        bar.draw_series((0..n).map(|k| {
            let a = lo + (hi - lo) * k as f64 / n as f64;
            let b = lo + (hi - lo) * (k + 1) as f64 / n as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                colormap((k as f64 + 0.5) / n as f64).filled(),
            )
        }))
        .map_err(e)?;
    }
    if !fig.obstacles.is_empty() {
        let grey = RGBColor(185, 185, 185);
        chart
            .draw_series(
                fig.obstacles
                    .iter()
                    .map(|r| Rectangle::new(*r, grey.filled())),
            )
            .map_err(e)?
            .label("obstacle")
            .legend(move |(x, y)| Rectangle::new([(x + 4, y - 5), (x + 14, y + 5)], grey.filled()));
    }
    if !fig.contours.is_empty() {
        chart
            .draw_series(fig.contours.iter().map(|&(a, b)| {
                PathElement::new(vec![a, b], RGBColor(120, 120, 120).stroke_width(1))
            }))
            .map_err(e)?;
    }
    for s in &fig.series {
        let color = s.color;
        match s.dots {
            Some(r) => {
                chart
                    .draw_series(s.points.iter().map(|&p| Circle::new(p, r, color.filled())))
                    .map_err(e)?
                    .label(&s.label)
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
            }
            None => {
                chart
                    .draw_series(LineSeries::new(
                        s.points.iter().copied(),
                        color.stroke_width(2),
                    ))
                    .map_err(e)?
                    .label(&s.label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
            }
        }
    }
    if let Some(p) = fig.start {
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                p,
                9,
                RGBColor(0, 160, 0).filled(),
            )))
            .map_err(e)?
            .label(fig.marker_labels.0)
            .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, RGBColor(0, 160, 0).filled()));
    }
    if let Some(p) = fig.goal {
        chart
            .draw_series(std::iter::once(Cross::new(p, 9, RED.stroke_width(3))))
            .map_err(e)?
            .label(fig.marker_labels.1)
            .legend(|(x, y)| Cross::new((x + 10, y), 6, RED.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(legend_corner(fig))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// The corner of the plot farthest from the start and goal markers, for the legend.
fn legend_corner(fig: &Figure<'_>) -> SeriesLabelPosition {
    let (x0, y0, x1, y1) = fig.extent;
    let corners = [
        ((x1, y1), SeriesLabelPosition::UpperRight),
        ((x0, y1), SeriesLabelPosition::UpperLeft),
        ((x1, y0), SeriesLabelPosition::LowerRight),
        ((x0, y0), SeriesLabelPosition::LowerLeft),
    ];
    let marks: Vec<(f64, f64)> = fig.start.iter().chain(fig.goal.iter()).copied().collect();
    let mut best = (f64::NEG_INFINITY, SeriesLabelPosition::UpperRight);
    for (c, pos) in corners {
        let d = marks
            .iter()
            .map(|m| models::fmath::hypot(m.0 - c.0, m.1 - c.1))
            .fold(f64::INFINITY, f64::min);
        if d > best.0 {
            best = (d, pos);
        }
    }
    best.1
}

/// Makes the figure folder `dir` and its parents, or says why it cannot. The commands that
/// draw figures call it before their runs too, so that a folder that cannot be made is said at
/// once, not after the run.
pub fn make_dir(dir: &Path) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        anyhow::bail!(
            "cannot create figure directory {}: a file of that name is there",
            dir.display()
        );
    }
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create figure directory {}", dir.display()))
}

/// Writes `fig` to `dir/name.png` and `dir/name.svg`.
pub fn write(dir: &Path, name: &str, fig: &Figure<'_>) -> Result<()> {
    register_font();
    make_dir(dir)?;
    let (x0, y0, x1, y1) = fig.extent;
    let aspect = ((y1 - y0) / (x1 - x0)).clamp(0.25, 4.0);
    let extra = if fig.raster.is_some() { 110 } else { 0 };
    let w = 760u32;
    let h = ((w as f64 - 64.0) * aspect + 90.0).round() as u32;
    let size = (w + extra, h.clamp(300, 1600));
    let png = dir.join(format!("{name}.png"));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw(&root, fig).with_context(|| format!("writing {}", png.display()))?;
    }
    let svg = dir.join(format!("{name}.svg"));
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw(&root, fig).with_context(|| format!("writing {}", svg.display()))?;
    }
    Ok(())
}

/// The most rectangles a side of a raster or of a map's obstacles is drawn with: a figure is
/// at most about 700 pixels across, and a map of 3000 × 3000 cells drawn cell by cell made
/// SVG files of 800 MB.
pub const MAX_SIDE: usize = 400;

/// The side, in cells, of the square blocks a `width` × `height` grid is drawn in.
fn block(width: usize, height: usize) -> usize {
    width.max(height).div_ceil(MAX_SIDE).max(1)
}

/// The blocked cells of a known map as rectangles (blocks of cells with one blocked among
/// them, for maps of more than [`MAX_SIDE`] cells a side).
pub fn obstacle_cells(map: &models::grid::KnownMap) -> Vec<[(f64, f64); 2]> {
    let (w, h) = (map.blocked.width(), map.blocked.height());
    let s = map.placement.cell_size;
    let b = block(w, h);
    let data = map.blocked.data();
    let mut out = Vec::new();
    for br in 0..h.div_ceil(b) {
        for bc in 0..w.div_ceil(b) {
            let (rows, cols) = (br * b..((br + 1) * b).min(h), bc * b..((bc + 1) * b).min(w));
            if !rows
                .clone()
                .any(|r| data[r * w + cols.start..r * w + cols.end].contains(&true))
            {
                continue;
            }
            // From the bottom-left cell's lower-left corner to the top-right cell's upper-right.
            let (xa, ya) = map.cell_center(rows.end - 1, cols.start);
            let (xb, yb) = map.cell_center(rows.start, cols.end - 1);
            out.push([(xa - 0.5 * s, ya - 0.5 * s), (xb + 0.5 * s, yb + 0.5 * s)]);
        }
    }
    out
}

/// Contour segments of a field (row 0 at the top) at `n_levels` evenly spaced levels, by
/// marching squares between cell centres; non-finite values break the lines.
pub fn contours(
    width: usize,
    height: usize,
    values: &[f64],
    extent: (f64, f64, f64, f64),
    n_levels: usize,
) -> Vec<((f64, f64), (f64, f64))> {
    let (lo, hi) = finite_range(values);
    let (x0, _, x1, y1) = extent;
    let (cw, ch) = ((x1 - x0) / width as f64, (y1 - extent.1) / height as f64);
    // On a grid of more than MAX_SIDE cells a side, the lines run between every b-th cell
    // centre (and the last): as many segments as a figure can show.
    let b = block(width, height);
    let pick = |n: usize| -> Vec<usize> {
        let mut v: Vec<usize> = (0..n).step_by(b).collect();
        if v.last().is_some_and(|&l| l + 1 != n) {
            v.push(n - 1);
        }
        v
    };
    let (rows, cols) = (pick(height), pick(width));
    // A point `t` of the way from sampled row (col) k to k + 1, in the grid's cell units.
    let at = |idx: &[usize], k: usize, d: f64, t: f64, e: f64| {
        let a = idx[k + d as usize] as f64;
        let b = idx[k + e as usize] as f64;
        a + t * (b - a)
    };
    let centre = |row: f64, col: f64| (x0 + (col + 0.5) * cw, y1 - (row + 0.5) * ch);
    let mut segs = Vec::new();
    for k in 1..=n_levels {
        let level = lo + (hi - lo) * k as f64 / (n_levels + 1) as f64;
        for r in 0..rows.len().saturating_sub(1) {
            for c in 0..cols.len().saturating_sub(1) {
                let (r0, r1, c0, c1) = (rows[r], rows[r + 1], cols[c], cols[c + 1]);
                let v = [
                    values[r0 * width + c0],
                    values[r0 * width + c1],
                    values[r1 * width + c1],
                    values[r1 * width + c0],
                ];
                if v.iter().any(|x| !x.is_finite()) {
                    continue;
                }
                let corners = [(0.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, 0.0)]; // (dr, dc)
                let mut pts = Vec::with_capacity(4);
                for i in 0..4 {
                    let j = (i + 1) % 4;
                    let (a, b) = (v[i], v[j]);
                    if (a < level) != (b < level) {
                        let t = (level - a) / (b - a);
                        let (ra, ca) = corners[i];
                        let (rb, cb) = corners[j];
                        pts.push(centre(at(&rows, r, ra, t, rb), at(&cols, c, ca, t, cb)));
                    }
                }
                if pts.len() >= 2 {
                    segs.push((pts[0], pts[1]));
                }
                if pts.len() == 4 {
                    segs.push((pts[2], pts[3]));
                }
            }
        }
    }
    segs
}

/// One group of values in a histogram figure.
pub struct HistGroup {
    /// Legend text.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// The values (non-finite ones are left out).
    pub values: Vec<f64>,
}

/// Writes overlaid histograms (as step outlines, one per group, shared bins over [lo, hi]; values
/// outside are counted in the end bins) to `dir/name.png` and `dir/name.svg`.
pub fn write_histogram(
    dir: &Path,
    name: &str,
    title: &str,
    x_label: &str,
    (lo, hi): (f64, f64),
    n_bins: usize,
    groups: &[HistGroup],
) -> Result<()> {
    register_font();
    make_dir(dir)?;
    let n_bins = n_bins.max(1);
    let width = (hi - lo) / n_bins as f64;
    let counts: Vec<Vec<u32>> = groups
        .iter()
        .map(|g| {
            let mut c = vec![0u32; n_bins];
            for v in g.values.iter().filter(|v| v.is_finite()) {
                let b = (((v - lo) / width).floor().max(0.0) as usize).min(n_bins - 1);
                c[b] += 1;
            }
            c
        })
        .collect();
    let top = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
    let h = HistPlot {
        title,
        x_label,
        lo,
        hi,
        top,
        width,
        groups,
        counts: &counts,
    };
    let size = (760u32, 480u32);
    let png = dir.join(format!("{name}.png"));
    draw_histogram(BitMapBackend::new(&png, size).into_drawing_area(), &h)
        .with_context(|| format!("writing {}", png.display()))?;
    let svg = dir.join(format!("{name}.svg"));
    draw_histogram(SVGBackend::new(&svg, size).into_drawing_area(), &h)
        .with_context(|| format!("writing {}", svg.display()))?;
    Ok(())
}

/// What [`write_histogram`] draws, on any backend.
#[derive(Clone, Copy)]
struct HistPlot<'a> {
    title: &'a str,
    x_label: &'a str,
    lo: f64,
    hi: f64,
    top: f64,
    width: f64,
    groups: &'a [HistGroup],
    counts: &'a [Vec<u32>],
}

fn draw_histogram<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, h: &HistPlot<'_>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let HistPlot {
        title,
        x_label,
        lo,
        hi,
        top,
        width,
        groups,
        counts,
    } = *h;
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing failed: {err:?}");
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(52)
        .build_cartesian_2d(lo..hi, 0.0..top)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("runs")
        .disable_mesh()
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    for (g, c) in groups.iter().zip(counts) {
        let mut pts = vec![(lo, 0.0)];
        for (b, &n) in c.iter().enumerate() {
            let x0 = lo + b as f64 * width;
            pts.push((x0, n as f64));
            pts.push((x0 + width, n as f64));
        }
        pts.push((hi, 0.0));
        let color = g.color;
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(e)?
            .label(format!("{} (n = {})", g.label, c.iter().sum::<u32>()))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use models::grid::{Grid, KnownMap, Placement};

    fn map(side: usize, blocked: &[(usize, usize)]) -> KnownMap {
        let mut g = Grid::new(side, side, false);
        for &(r, c) in blocked {
            *g.get_mut(r, c).expect("inside") = true;
        }
        KnownMap {
            blocked: g,
            placement: Placement {
                cell_size: 0.5,
                origin_x: 0.0,
                origin_y: 0.0,
            },
        }
    }

    #[test]
    fn a_small_map_is_drawn_cell_by_cell_and_a_large_one_in_blocks() {
        let small = obstacle_cells(&map(10, &[(0, 0), (9, 9)]));
        assert_eq!(small.len(), 2);
        // Row 0 is the top: cell (0, 0) spans x in [0, 0.5), y in [4.5, 5).
        assert!(small.contains(&[(0.0, 4.5), (0.5, 5.0)]), "{small:?}");
        // 1200 cells a side: blocks of 3 × 3, one for each blocked cell apart.
        let big = obstacle_cells(&map(1200, &[(0, 0), (1, 1), (1199, 1199), (900, 4)]));
        assert_eq!(big.len(), 3, "{big:?}");
        assert!(big.contains(&[(0.0, 598.5), (1.5, 600.0)]), "{big:?}");
        for [(xa, ya), (xb, yb)] in &big {
            assert!((xb - xa - 1.5).abs() < 1e-9 && (yb - ya - 1.5).abs() < 1e-9);
        }
    }

    #[test]
    fn contours_of_a_large_field_are_as_many_as_a_figure_shows() {
        let field = |side: usize| -> Vec<f64> {
            (0..side * side)
                .map(|i| {
                    let (r, c) = ((i / side) as f64, (i % side) as f64);
                    (r * r + c * c).sqrt()
                })
                .collect()
        };
        let ext = |side: usize| (0.0, 0.0, side as f64, side as f64);
        let small = contours(50, 50, &field(50), ext(50), 4);
        assert!(!small.is_empty());
        let big = contours(3000, 3000, &field(3000), ext(3000), 4);
        // Rings in a 3000-cell field drawn at 400 × 400 samples (every 8th cell):
        // a few thousand segments, not tens of thousands.
        assert!(
            !big.is_empty() && big.len() < 4 * 4 * MAX_SIDE,
            "{}",
            big.len()
        );
        for ((ax, ay), (bx, by)) in &big {
            assert!((0.0..=3000.0).contains(ax) && (0.0..=3000.0).contains(by));
            assert!((ax - bx).abs() <= 8.0 + 1e-9 && (ay - by).abs() <= 8.0 + 1e-9);
        }
    }
}
