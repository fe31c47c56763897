//! The grid pictures of the report: heat maps of trims and gains, and
//! the closed-loop poles.

use super::*;

/// Viridis, sampled at 11 points and interpolated.
pub(super) fn viridis(t: f64) -> RGBColor {
    const C: [(f64, f64, f64); 11] = [
        (0.267, 0.005, 0.329),
        (0.283, 0.141, 0.458),
        (0.254, 0.265, 0.530),
        (0.207, 0.372, 0.553),
        (0.164, 0.471, 0.558),
        (0.128, 0.567, 0.551),
        (0.135, 0.659, 0.518),
        (0.267, 0.749, 0.441),
        (0.478, 0.821, 0.319),
        (0.741, 0.873, 0.150),
        (0.993, 0.906, 0.144),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 10.0;
    let i = (x.floor() as usize).min(9);
    let f = x - i as f64;
    let mix = |a: f64, b: f64| ((a + (b - a) * f) * 255.0).round() as u8;
    let (a, b) = (C[i], C[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A tick label on a breakpoint axis: 4 decimals at most, no `-0`.
pub(super) fn tick(v: f64) -> String {
    let s = format!("{:.4}", v + 0.0);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// Cell edges around breakpoints `b` (midpoints, extended at the ends).
pub(super) fn edges(b: &[f64]) -> Vec<f64> {
    match b {
        [] => vec![],
        [x] => {
            let h = (x.abs() * 0.1).max(0.5);
            vec![x - h, x + h]
        }
        _ => {
            let n = b.len();
            let mut e = vec![b[0] - 0.5 * (b[1] - b[0])];
            e.extend(b.windows(2).map(|w| 0.5 * (w[0] + w[1])));
            e.push(b[n - 1] + 0.5 * (b[n - 1] - b[n - 2]));
            e
        }
    }
}

/// The nodes shown: all for 1 or 2 axes, else those at the centre of axes
/// 3 and up.
pub(super) fn shown_nodes<'g>(spec: &Spec, grid: &'g GridResult) -> Vec<&'g NodeResult> {
    let centre: Vec<usize> = spec.axes.iter().map(|a| a.breakpoints.len() / 2).collect();
    grid.nodes
        .iter()
        .filter(|n| n.index.iter().zip(&centre).skip(2).all(|(i, c)| i == c))
        .collect()
}

pub(super) fn row_norm(k: &faer::Mat<f64>, i: usize) -> f64 {
    if i >= k.nrows() {
        return f64::NAN;
    }
    (0..k.ncols())
        .map(|j| k[(i, j)] * k[(i, j)])
        .sum::<f64>()
        .sqrt()
}

pub(super) fn grid_maps(root: &Canvas<'_>, spec: &Spec, grid: &GridResult) -> DrawResult {
    let area = frame(root, "Trim inputs and gain-row norms over the grid", &[])?;
    let nu = spec.inputs.len().min(3);
    let panels = area.split_evenly((2, nu.max(1)));
    let nodes = shown_nodes(spec, grid);
    for i in 0..nu {
        let name = &spec.inputs[i];
        let unit = spec.input_units.get(i).map_or("", String::as_str);
        let trim: Vec<f64> = nodes
            .iter()
            .map(|n| n.u_trim.get(i).copied().unwrap_or(f64::NAN))
            .collect();
        let gain: Vec<f64> = nodes.iter().map(|n| row_norm(&n.lqr.k, i)).collect();
        map(
            &panels[i],
            spec,
            &nodes,
            &trim,
            &format!("trim {name} ({unit})"),
        )?;
        map(
            &panels[nu + i],
            spec,
            &nodes,
            &gain,
            &format!("|K row {name}| (SI)"),
        )?;
    }
    Ok(())
}

/// One map: a heat map over the first two axes, a line over one axis, a
/// single value without axes.
pub(super) fn map(
    area: &Canvas<'_>,
    spec: &Spec,
    nodes: &[&NodeResult],
    values: &[f64],
    caption: &str,
) -> DrawResult {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let axis_values = |k: usize| -> Vec<f64> {
        let a = &spec.axes[k];
        a.breakpoints.iter().map(|b| b / a.factor).collect()
    };
    let desc = |k: usize| format!("{} ({})", spec.axes[k].variable, spec.axes[k].unit);
    if spec.axes.len() < 2 {
        let xs: Vec<f64> = match spec.axes.len() {
            1 => nodes
                .iter()
                .map(|n| n.values.first().copied().unwrap_or(0.0) / spec.axes[0].factor)
                .collect(),
            _ => vec![0.0; nodes.len()],
        };
        let (x0, x1) = padded_range(xs.iter().copied(), 1.0);
        let (y0, y1) = padded_range(values.iter().copied(), 1e-3 * hi.abs().max(1e-9));
        let mut chart = ChartBuilder::on(area)
            .caption(caption, (FONT, 18))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let x_desc = if spec.axes.len() == 1 {
            desc(0)
        } else {
            String::new()
        };
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 15))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.12))
            .draw()?;
        let pts: Vec<(f64, f64)> = xs
            .iter()
            .copied()
            .zip(values.iter().copied())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let color = RGBColor(31, 119, 180);
        chart.draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))?;
        chart.draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))?;
        return Ok(());
    }
    let (xb, yb) = (axis_values(0), axis_values(1));
    let (xe, ye) = (edges(&xb), edges(&yb));
    let (Some(&x0), Some(&x1), Some(&y0), Some(&y1)) =
        (xe.first(), xe.last(), ye.first(), ye.last())
    else {
        return Err("an axis without breakpoints".into());
    };
    let constant = lo <= hi && hi - lo <= 1e-6 * lo.abs().max(hi.abs()) + 1e-9;
    let caption = if constant {
        format!("{caption}: {} everywhere", num(0.5 * (lo + hi), 6))
    } else {
        caption.to_string()
    };
    let (chart_area, bar_area) = area.split_horizontally(area.dim_in_pixel().0.saturating_sub(104));
    let mut chart = ChartBuilder::on(&chart_area)
        .caption(caption, (FONT, 18))
        .margin(8)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(desc(0))
        .y_desc(desc(1))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .draw()?;
    // colour scale: the padded value range (a near-constant map is one colour)
    let (b0, b1) = if lo <= hi {
        padded_range([lo, hi], 1e-6 * lo.abs().max(hi.abs()) + 1e-9)
    } else {
        (-1.0, 1.0)
    };
    let t = |v: f64| (v - b0) / (b1 - b0);
    chart.draw_series(nodes.iter().zip(values).filter_map(|(n, v)| {
        let (i, j) = (*n.index.first()?, *n.index.get(1)?);
        let color = if v.is_finite() {
            viridis(t(*v))
        } else {
            RGBColor(200, 200, 200)
        };
        Some(Rectangle::new(
            [(xe[i], ye[j]), (*xe.get(i + 1)?, *ye.get(j + 1)?)],
            color.filled(),
        ))
    }))?;
    if constant {
        return Ok(());
    }
    let mut bar = ChartBuilder::on(&bar_area)
        .margin_top(40)
        .margin_bottom(48)
        .margin_left(4)
        .right_y_label_area_size(74)
        .build_cartesian_2d(0.0..1.0, b0..b1)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .label_style((FONT, 13))
        .draw()?;
    let steps = 64;
    bar.draw_series((0..steps).map(|k| {
        let a = b0 + (b1 - b0) * k as f64 / steps as f64;
        let b = b0 + (b1 - b0) * (k + 1) as f64 / steps as f64;
        Rectangle::new([(0.0, a), (1.0, b)], viridis(t(0.5 * (a + b))).filled())
    }))?;
    Ok(())
}

pub(super) fn poles(root: &Canvas<'_>, grid: &GridResult) -> DrawResult {
    let discrete = grid.domain == TimeDomain::Discrete;
    let title = if discrete {
        "Closed-loop poles of every node (z-plane, unit circle dashed)"
    } else {
        "Closed-loop poles of every node (s-plane)"
    };
    let area = frame(root, title, &[])?;
    let all: Vec<(f64, f64)> = grid
        .nodes
        .iter()
        .flat_map(|n| n.lqr.closed_loop_eigenvalues.iter().copied())
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .collect();
    // distance to the stability boundary, to pick the slow half
    let slack = |p: &(f64, f64)| {
        if discrete {
            1.0 - p.0.hypot(p.1)
        } else {
            -p.0
        }
    };
    let mut slow = all.clone();
    slow.sort_by(|a, b| slack(a).total_cmp(&slack(b)));
    slow.truncate(all.len().div_ceil(2));
    let panels = area.split_evenly((1, 2));
    pole_panel(&panels[0], &all, discrete, true, "all poles")?;
    pole_panel(
        &panels[1],
        &slow,
        discrete,
        false,
        "zoom: the half closest to the stability boundary",
    )?;
    Ok(())
}

pub(super) fn pole_panel(
    area: &Canvas<'_>,
    pts: &[(f64, f64)],
    discrete: bool,
    whole: bool,
    caption: &str,
) -> DrawResult {
    let with_circle = discrete && whole;
    let extra: Vec<(f64, f64)> = if with_circle {
        vec![(-1.0, -1.0), (1.0, 1.0)]
    } else {
        vec![]
    };
    let (x0, x1) = padded_range(pts.iter().chain(&extra).map(|p| p.0), 1e-6);
    let (y0, y1) = padded_range(pts.iter().chain(&extra).map(|p| p.1), 1e-6);
    let (x_desc, y_desc) = if discrete {
        ("Re z", "Im z")
    } else {
        ("Re s (1/s)", "Im s (rad/s)")
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()?;
    let boundary = plot::LIMIT.stroke_width(2);
    if discrete {
        let circle: Vec<(f64, f64)> = (0..=720)
            .map(|k| {
                let a = k as f64 * std::f64::consts::PI / 360.0;
                (a.cos(), a.sin())
            })
            .filter(|(x, y)| *x >= x0 && *x <= x1 && *y >= y0 && *y <= y1)
            .collect();
        chart.draw_series(DashedLineSeries::new(circle, 6, 4, boundary))?;
    } else if x0 < 0.0 && x1 > 0.0 {
        chart.draw_series(DashedLineSeries::new(
            [(0.0, y0), (0.0, y1)],
            6,
            4,
            boundary,
        ))?;
    }
    let color = RGBColor(31, 119, 180);
    chart.draw_series(pts.iter().map(|p| Cross::new(*p, 4, color.stroke_width(1))))?;
    Ok(())
}
