//! Validation of a raw spec into a [`Spec`] in SI units.

use super::ctx::Ctx;
use super::raw::{RawSpec, Rows};
use super::units::{accepted, si_factor, Quantity};
use super::{Axis, Constraints, ModelSpec, Precision, Spec, SpecError};
use crate::model::TrimSpec;
use crate::model::{Dynamics, Linear, Model, Robofly, RoboflyParams};
use faer::Mat;
use std::collections::BTreeMap;
use std::path::Path;

type Names = (Vec<String>, Vec<String>, Vec<String>, Vec<String>);

fn names_of<M: Dynamics>(m: &M) -> Names {
    (
        m.state_names().to_vec(),
        m.input_names().to_vec(),
        m.state_units().to_vec(),
        m.input_units().to_vec(),
    )
}

fn is_identifier(s: &str) -> bool {
    const KEYWORDS: &[&str] = &[
        "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn",
        "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref",
        "return", "self", "static", "struct", "super", "trait", "true", "type", "unsafe", "use",
        "where", "while", "async", "await", "dyn", "gen",
    ];
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_lowercase() || c == '_')
        && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !KEYWORDS.contains(&s)
}

pub(super) fn resolve(file: &Path, text: &str, raw: RawSpec) -> Result<Spec, SpecError> {
    let cx = Ctx { file, text };
    use sha2::Digest;
    let sha256 = sha2::Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<String>();

    let name = raw.name.get_ref().clone();
    if !is_identifier(&name) {
        return Err(cx.err(
            raw.name.span(),
            format!("name '{name}' must be a snake_case Rust identifier"),
        ));
    }

    let rate_hz = match raw.rate.get_ref() {
        toml::Value::String(s) if s == "continuous" => None,
        v => {
            let hz = v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
            match hz {
                Some(hz) if hz.is_finite() && hz > 0.0 => Some(hz),
                _ => {
                    return Err(cx.err(
                        raw.rate.span(),
                        "rate must be a positive number of Hz or \"continuous\"",
                    ))
                }
            }
        }
    };

    // The model, and the node count the linear kind must match.
    let grid_nodes: usize = raw
        .axes
        .get_ref()
        .iter()
        .map(|a| a.breakpoints.get_ref().len())
        .product();
    let kind = raw.model.kind.get_ref().as_str();
    let model = match kind {
        "robofly" => {
            for (present, key) in [
                (raw.model.a.is_some(), "A"),
                (raw.model.b.is_some(), "B"),
                (raw.model.points.is_some(), "points"),
                (raw.model.states.is_some(), "states"),
                (raw.model.inputs.is_some(), "inputs"),
            ] {
                if present {
                    return Err(cx.err(
                        raw.model.kind.span(),
                        format!("model key '{key}' is only for kind = \"linear\""),
                    ));
                }
            }
            let params = raw
                .model
                .params
                .as_ref()
                .map_or_else(RoboflyParams::default, |p| *p.get_ref());
            ModelSpec::Nonlinear(Model::Robofly(Robofly::new(params)))
        }
        "linear" => {
            if let Some(p) = &raw.model.params {
                return Err(cx.err(p.span(), "model.params is only for kind = \"robofly\""));
            }
            let names = match (&raw.model.states, &raw.model.inputs) {
                (Some(s), Some(i)) => Some((s.get_ref().clone(), i.get_ref().clone())),
                (None, None) => None,
                _ => {
                    return Err(cx.err(
                        raw.model.kind.span(),
                        "give both model.states and model.inputs, or neither",
                    ))
                }
            };
            let pairs: Vec<(&Rows, &Rows)> = match (&raw.model.a, &raw.model.b, &raw.model.points) {
                (Some(a), Some(b), None) => vec![(a, b)],
                (None, None, Some(points)) => {
                    if points.get_ref().len() != grid_nodes {
                        return Err(cx.err(
                            points.span(),
                            format!("model.points has {} entries but the grid has {grid_nodes} nodes (last axis fastest)", points.get_ref().len()),
                        ));
                    }
                    points.get_ref().iter().map(|p| (&p.a, &p.b)).collect()
                }
                _ => {
                    return Err(cx.err(
                        raw.model.kind.span(),
                        "a linear model needs A and B, or points = [{ A, B }, ...]",
                    ))
                }
            };
            let mut models = Vec::new();
            for (a, b) in pairs {
                let am = cx.rows("model.A", a, None)?;
                let n = am.nrows();
                let bm = cx.rows("model.B", b, None)?;
                if bm.nrows() != n || am.ncols() != n {
                    return Err(cx.err(
                        b.span(),
                        format!("model.A is {}x{} and model.B is {}x{}: A must be square with as many rows as B", am.nrows(), am.ncols(), bm.nrows(), bm.ncols()),
                    ));
                }
                let lin = Linear::new(am, bm, names.clone())
                    .map_err(|e| cx.err(a.span(), e.to_string()))?;
                if let Some(first) = models.first() {
                    let first: &Linear = first;
                    if (first.nx(), first.nu()) != (lin.nx(), lin.nu()) {
                        return Err(
                            cx.err(a.span(), "all model.points must have the same dimensions")
                        );
                    }
                }
                models.push(lin);
            }
            ModelSpec::Linear(models)
        }
        other => {
            return Err(cx.err(
                raw.model.kind.span(),
                format!("unknown model kind '{other}' (expected \"robofly\" or \"linear\")"),
            ))
        }
    };
    let (states, inputs, state_units, input_units) = match &model {
        ModelSpec::Nonlinear(m) => names_of(m),
        ModelSpec::Linear(ms) => names_of(&ms[0]),
    };
    let nu = inputs.len();

    // Weights, converted to SI.
    let fx = cx.units(
        "weights.state_units",
        &raw.weights.state_units,
        &states,
        &state_units,
    )?;
    let fu = cx.units(
        "weights.input_units",
        &raw.weights.input_units,
        &inputs,
        &input_units,
    )?;
    let q = cx.weight("weights.Q", &raw.weights.q, &fx)?;
    let r = cx.weight("weights.R", &raw.weights.r, &fu)?;

    // Axes.
    let n_axes = raw.axes.get_ref().len();
    if !(1..=4).contains(&n_axes) {
        return Err(cx.err(
            raw.axes.span(),
            format!("{n_axes} scheduling axes given; 1 to 4 are supported"),
        ));
    }
    let mut axes = Vec::new();
    for ax in raw.axes.get_ref() {
        let var = ax.variable.get_ref();
        let state_index = states.iter().position(|s| s == var);
        let input_index = inputs.iter().position(|s| s == var);
        if state_index.is_none() && input_index.is_none() {
            return Err(cx.err(
                ax.variable.span(),
                format!(
                    "unknown scheduling variable '{var}' (model variables: {}, {})",
                    states.join(", "),
                    inputs.join(", ")
                ),
            ));
        }
        if axes.iter().any(|a: &Axis| &a.variable == var) {
            return Err(cx.err(
                ax.variable.span(),
                format!("scheduling variable '{var}' appears twice"),
            ));
        }
        let si = state_index.map_or_else(
            || &input_units[input_index.unwrap_or(0)],
            |i| &state_units[i],
        );
        let (unit, factor) = match &ax.unit {
            None => ("si".to_string(), 1.0),
            Some(u) => {
                let q = Quantity::of_si_unit(si);
                let f = si_factor(u.get_ref(), q).ok_or_else(|| {
                    cx.err(
                        u.span(),
                        format!(
                            "unit '{}' does not fit '{var}' (accepted: {})",
                            u.get_ref(),
                            accepted(q)
                        ),
                    )
                })?;
                (u.get_ref().clone(), f)
            }
        };
        let bp = ax.breakpoints.get_ref();
        if bp.is_empty() {
            return Err(cx.err(
                ax.breakpoints.span(),
                format!("axis '{var}' has no breakpoints"),
            ));
        }
        if let Some((i, v)) = bp.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(cx.err(
                ax.breakpoints.span(),
                format!("axis '{var}': breakpoint {i} is not finite ({v})"),
            ));
        }
        if let Some(i) = (1..bp.len()).find(|&i| bp[i] <= bp[i - 1]) {
            return Err(cx.err(
                ax.breakpoints.span(),
                format!("axis '{var}': breakpoints must be strictly increasing, but [{}] = {} follows {}", i, bp[i], bp[i - 1]),
            ));
        }
        axes.push(Axis {
            variable: var.clone(),
            state_index,
            input_index,
            unit,
            factor,
            breakpoints: bp.iter().map(|v| v * factor).collect(),
        });
    }

    // Trim.
    let trim = match (&raw.trim, &model) {
        (None, ModelSpec::Nonlinear(Model::Robofly(_))) => Robofly::hover_trim_spec(),
        (None, _) => TrimSpec::new(BTreeMap::new(), &[], &[]),
        (Some(t), ModelSpec::Linear(_)) => {
            return Err(cx.err(t.free.span(), "[trim] is only for nonlinear models (a linear model is already in deviation coordinates)"))
        }
        (Some(t), ModelSpec::Nonlinear(_)) => {
            let known = |s: &String| states.contains(s) || inputs.contains(s);
            let outputs: Vec<String> = match &model {
                ModelSpec::Nonlinear(m) => m.output_names().to_vec(),
                ModelSpec::Linear(_) => Vec::new(),
            };
            if let Some(bad) = t.free.get_ref().iter().find(|s| !known(s)) {
                return Err(cx.err(t.free.span(), format!("trim.free: unknown variable '{bad}'")));
            }
            if let Some(bad) = t.targets.get_ref().iter().find(|s| !states.contains(s) && !outputs.contains(s)) {
                let names: Vec<&str> = states.iter().chain(&outputs).map(String::as_str).collect();
                return Err(cx.err(t.targets.span(), format!("trim.targets: unknown state or output '{bad}' (known: {})", names.join(", "))));
            }
            if let Some(ax) = axes.iter().find(|a| t.free.get_ref().contains(&a.variable)) {
                return Err(cx.err(t.free.span(), format!("'{}' is a scheduling variable and cannot be free in the trim", ax.variable)));
            }
            let mut values = BTreeMap::new();
            if let Some(init) = &t.initial {
                for (k, v) in init.get_ref() {
                    if !known(k) {
                        return Err(cx.err(init.span(), format!("trim.initial: unknown variable '{k}'")));
                    }
                    if axes.iter().any(|a| &a.variable == k) {
                        return Err(cx.err(init.span(), format!("trim.initial: '{k}' is a scheduling variable; its values come from the axis")));
                    }
                    if !v.is_finite() {
                        return Err(cx.err(init.span(), format!("trim.initial: '{k}' is not finite")));
                    }
                    values.insert(k.clone(), *v);
                }
            }
            let free: Vec<&str> = t.free.get_ref().iter().map(String::as_str).collect();
            let targets: Vec<&str> = t.targets.get_ref().iter().map(String::as_str).collect();
            let mut spec = TrimSpec::new(values, &free, &targets);
            if let Some(tol) = &t.tolerance {
                if !(tol.get_ref().is_finite() && *tol.get_ref() > 0.0) {
                    return Err(cx.err(tol.span(), "trim.tolerance must be a positive number"));
                }
                spec.tolerance = *tol.get_ref();
            }
            spec
        }
    };

    // Constraints: box rows first (lower then upper per input, in input order), then linear rows.
    let mut g_rows: Vec<Vec<f64>> = Vec::new();
    let mut h = Vec::new();
    let mut labels = Vec::new();
    if let Some(c) = &raw.constraints {
        if let Some(b) = &c.bounds {
            for (k, lim) in b.get_ref() {
                let Some(i) = inputs.iter().position(|s| s == k) else {
                    return Err(cx.err(
                        b.span(),
                        format!(
                            "constraints.box: unknown input '{k}' (inputs: {})",
                            inputs.join(", ")
                        ),
                    ));
                };
                let [lo, hi] = *lim.get_ref();
                if lo.is_nan() || hi.is_nan() || lo >= hi {
                    return Err(cx.err(
                        lim.span(),
                        format!("constraints.box.{k}: need lower < upper, got [{lo}, {hi}]"),
                    ));
                }
                if lo.is_finite() {
                    let mut row = vec![0.0; nu];
                    row[i] = -1.0;
                    g_rows.push(row);
                    h.push(0.0 - lo); // +0.0, never -0.0, for a bound at zero
                    labels.push(format!("{k} >= {lo}"));
                }
                if hi.is_finite() {
                    let mut row = vec![0.0; nu];
                    row[i] = 1.0;
                    g_rows.push(row);
                    h.push(hi);
                    labels.push(format!("{k} <= {hi}"));
                }
            }
        }
        for (li, lin) in c.linear.iter().flatten().enumerate() {
            let g = cx.rows(&format!("constraints.linear[{li}].G"), &lin.g, None)?;
            if g.ncols() != nu {
                return Err(cx.err(
                    lin.g.span(),
                    format!(
                        "constraints.linear[{li}].G has {} columns, expected {nu} (one per input)",
                        g.ncols()
                    ),
                ));
            }
            let hv = lin.h.get_ref();
            if hv.len() != g.nrows() {
                return Err(cx.err(
                    lin.h.span(),
                    format!(
                        "constraints.linear[{li}].h has {} entries, G has {} rows",
                        hv.len(),
                        g.nrows()
                    ),
                ));
            }
            if let Some(v) = hv.iter().find(|v| !v.is_finite()) {
                return Err(cx.err(
                    lin.h.span(),
                    format!("constraints.linear[{li}].h has a non-finite entry ({v})"),
                ));
            }
            for i in 0..g.nrows() {
                let row: Vec<f64> = (0..nu).map(|j| g[(i, j)]).collect();
                if row.iter().all(|v| *v == 0.0) {
                    return Err(cx.err(
                        lin.g.span(),
                        format!("constraints.linear[{li}].G row {} is zero", i + 1),
                    ));
                }
                let mut label = String::new();
                for (v, n) in row.iter().zip(&inputs).filter(|(v, _)| **v != 0.0) {
                    let sign = if *v < 0.0 { "-" } else { "+" };
                    let mag = if v.abs() == 1.0 {
                        String::new()
                    } else {
                        format!("{} ", v.abs())
                    };
                    if label.is_empty() {
                        label = format!("{}{mag}{n}", if *v < 0.0 { "-" } else { "" });
                    } else {
                        label = format!("{label} {sign} {mag}{n}");
                    }
                }
                labels.push(format!("{label} <= {}", hv[i]));
                g_rows.push(row);
                h.push(hv[i]);
            }
        }
    }
    let constraints = Constraints::new(
        Mat::from_fn(g_rows.len(), nu, |i, j| g_rows[i][j]),
        h,
        labels,
    );

    let precision = match raw.output.as_ref().and_then(|o| o.precision.as_ref()) {
        None => Precision::F32,
        Some(p) => match p.get_ref().as_str() {
            "f32" => Precision::F32,
            "f64" => Precision::F64,
            other => {
                return Err(cx.err(
                    p.span(),
                    format!("output.precision '{other}': expected \"f32\" or \"f64\""),
                ))
            }
        },
    };
    Ok(Spec {
        file: file.to_path_buf(),
        sha256,
        name,
        rate_hz,
        model,
        q,
        r,
        axes,
        trim,
        constraints,
        precision,
        mpc: None,
        states,
        inputs,
        state_units,
        input_units,
    })
    .and_then(|spec| {
        let mpc = match &raw.mpc {
            Some(m) => Some(super::mpc::resolve(&cx, m, &spec, &fx, &fu)?),
            None => None,
        };
        Ok(Spec { mpc, ..spec })
    })
}
