//! The tuning cost surface as an SVG heat map (figs. 4.3/4.4 of the thesis as a map instead of
//! a 3-D surface): log10 J over K_P × K_D, unstable cells grey, the minimum and the thesis's
//! controllers A (70, 0.2) and B (88, 0.2) marked, and a colour bar.

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;

use crate::tune_cmd::TuneResult;

const WIDTH: u32 = 900;
const HEIGHT: u32 = 640;
const BAR_WIDTH: u32 = 120;

/// A perceptually even blue → green → yellow ramp (viridis' end points and middle).
fn ramp(t: f64) -> RGBColor {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let t = t.clamp(0.0, 1.0);
    let i = STOPS.iter().rposition(|s| s.0 <= t).unwrap_or(0).min(3);
    let (t0, c0) = STOPS[i];
    let (t1, c1) = STOPS[i + 1];
    let f = (t - t0) / (t1 - t0);
    let mix = |k: usize| (c0[k] + f * (c1[k] - c0[k])).round() as u8;
    RGBColor(mix(0), mix(1), mix(2))
}

/// Writes the cost surface of `r` to `path`.
pub fn write_cost_surface(r: &TuneResult, path: &Path) -> Result<()> {
    let mut svg = String::new();
    draw(r, &mut svg).map_err(|e| anyhow!("drawing the cost surface: {e}"))?;
    std::fs::write(path, svg).with_context(|| format!("cannot write SVG plot {}", path.display()))
}

fn half_step(values: &[f64]) -> f64 {
    if values.len() > 1 {
        0.5 * (values[1] - values[0])
    } else {
        0.5
    }
}

fn draw<'s>(r: &TuneResult, svg: &'s mut String) -> Result<(), Box<dyn std::error::Error + 's>> {
    let logs: Vec<f64> = r
        .grid
        .iter()
        .filter_map(|c| c.cost)
        .filter(|j| *j > 0.0)
        .map(f64::log10)
        .collect();
    let lo = logs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = logs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = (hi - lo).max(1e-12);
    let root = SVGBackend::with_string(svg, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    let (map_area, bar_area) = root.split_horizontally(WIDTH - BAR_WIDTH);
    let (hx, hy) = (half_step(&r.kp_values), half_step(&r.kd_values));
    let x0 = r.kp_values[0] - hx;
    let x1 = r.kp_values[r.kp_values.len() - 1] + hx;
    let y0 = r.kd_values[0] - hy;
    let y1 = r.kd_values[r.kd_values.len() - 1] + hy;
    let mut chart = ChartBuilder::on(&map_area)
        .caption(
            format!(
                "Cost index J ({} model, W1 {}, W2 {}): minimum at K_P {}, K_D {}",
                r.model, r.w1, r.w2, r.kp, r.kd
            ),
            ("sans-serif", 19),
        )
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("K_P [A/µm] (× K_t)")
        .y_desc("K_D [A·s/µm] (× K_t)")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()?;
    chart.draw_series(r.grid.iter().map(|c| {
        let color = match c.cost {
            Some(j) if j > 0.0 => ramp((j.log10() - lo) / span),
            _ => RGBColor(190, 190, 190),
        };
        Rectangle::new(
            [(c.kp - hx, c.kd - hy), (c.kp + hx, c.kd + hy)],
            color.filled(),
        )
    }))?;
    let marks = [
        ("minimum", r.kp, r.kd, RED),
        ("A (70, 0.2)", 70.0, 0.2, WHITE),
        ("B (88, 0.2)", 88.0, 0.2, BLACK),
    ];
    for (label, kp, kd, color) in marks {
        if (x0..=x1).contains(&kp) && (y0..=y1).contains(&kd) {
            chart
                .draw_series(std::iter::once(Cross::new(
                    (kp, kd),
                    8,
                    color.stroke_width(3),
                )))?
                .label(label)
                .legend(move |(x, y)| Cross::new((x + 8, y), 6, color.stroke_width(3)));
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()?;
    // Colour bar: log10 J from bottom (lo) to top (hi).
    let mut bar = ChartBuilder::on(&bar_area)
        .margin_top(48)
        .margin_bottom(62)
        .margin_right(8)
        .y_label_area_size(75)
        .build_cartesian_2d(0.0..1.0, lo..(lo + span))?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc("log10 J")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .draw()?;
    let n = 100;
    bar.draw_series((0..n).map(|i| {
        let a = lo + span * i as f64 / n as f64;
        let b = lo + span * (i + 1) as f64 / n as f64;
        Rectangle::new([(0.0, a), (1.0, b)], ramp(i as f64 / n as f64).filled())
    }))?;
    root.present()?;
    Ok(())
}
