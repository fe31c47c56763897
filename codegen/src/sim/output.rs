//! What `gainsched simulate` and `gainsched report` print and write of
//! flights: the metrics table, the metrics as JSON, a trajectory as CSV.

use super::flight::{Flight, Metrics};
use serde_json::{Map, Value};

fn cm(v: f64) -> String {
    format!("{:.2} cm", v * 100.0)
}

/// The state-limit rows of the table for a flight
/// without state rows.
pub const NO_STATE_LIMITS: &str = "no state limits";

/// The metrics table: one row per metric, one column per controller, a
/// rule under the header; every line ends with `\n`. The state-limit rows
/// read [`NO_STATE_LIMITS`] when the spec has none.
pub fn table(flights: &[Flight]) -> String {
    type Row = (&'static str, fn(&Metrics) -> String);
    let rows: [Row; 18] = [
        ("RMS position error", |m| cm(m.rms_position)),
        ("max position error", |m| cm(m.max_position)),
        ("RMS x-y error", |m| cm(m.rms_xy)),
        ("final error", |m| format!("{:.3} mm", m.final_error * 1e3)),
        ("settled", |m| match (m.settled, m.settling_time) {
            (true, Some(t)) => format!("yes ({t:.3} s)"),
            (false, Some(t)) => format!("no ({t:.3} s)"),
            _ => "no".to_string(),
        }),
        ("max tilt", |m| format!("{:.1} deg", m.max_tilt_deg)),
        ("max |phi|", |m| format!("{:.1} deg", m.max_abs_phi_deg)),
        ("max |theta|", |m| format!("{:.1} deg", m.max_abs_theta_deg)),
        ("time beyond state limits", |m| {
            match m.max_state_limit_excess {
                None => NO_STATE_LIMITS.to_string(),
                Some(_) => format!("{:.3} s", m.time_beyond_state_limit),
            }
        }),
        ("max state-limit excess (row units)", |m| {
            match m.max_state_limit_excess {
                None => NO_STATE_LIMITS.to_string(),
                Some(e) => format!("{e:.2}"),
            }
        }),
        ("peak acceleration", |m| {
            format!("{:.2} g", m.peak_acceleration_g)
        }),
        ("limit active", |m| {
            format!("{:.1} %", m.limit_active_share * 100.0)
        }),
        ("violations before projection", |m| {
            format!("{}", m.violations_before_projection)
        }),
        ("max violation before projection", |m| {
            format!("{:.2} V", m.max_violation_before_projection)
        }),
        ("violations sent", |m| format!("{}", m.violations_sent)),
        ("fallbacks", |m| format!("{}", m.fallbacks)),
        ("outside the grid", |m| {
            format!("{:.1} %", m.clamped_share * 100.0)
        }),
        ("mean solver iterations", |m| {
            format!("{:.1}", m.mean_iterations)
        }),
    ];
    let mut cells: Vec<Vec<String>> = vec![std::iter::once("metric".to_string())
        .chain(flights.iter().map(|f| f.controller.name().to_string()))
        .collect()];
    for (name, f) in rows {
        cells.push(
            std::iter::once(name.to_string())
                .chain(flights.iter().map(|fl| f(&fl.metrics)))
                .collect(),
        );
    }
    let widths: Vec<usize> = (0..cells[0].len())
        .map(|c| {
            cells
                .iter()
                .map(|r| r[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut s = String::new();
    for (i, r) in cells.iter().enumerate() {
        let line: Vec<String> = r
            .iter()
            .enumerate()
            .map(|(c, v)| {
                if c == 0 {
                    format!("{v:<w$}", w = widths[c])
                } else {
                    format!("{v:>w$}", w = widths[c])
                }
            })
            .collect();
        s.push_str(line.join("  ").trim_end());
        s.push('\n');
        if i == 0 {
            s.push_str(&"-".repeat(widths.iter().sum::<usize>() + 2 * (widths.len() - 1)));
            s.push('\n');
        }
    }
    s
}

/// The metrics as one JSON object keyed by controller name, each a
/// [`Metrics`] with its field names as keys.
pub fn metrics_json(flights: &[Flight]) -> Value {
    let mut m = Map::new();
    for f in flights {
        m.insert(
            f.controller.name().to_string(),
            serde_json::to_value(f.metrics).unwrap_or(Value::Null),
        );
    }
    Value::Object(m)
}

impl Flight {
    /// The trajectory as CSV, one row per control period (SI units, angles
    /// in rad): time, the true state, the reference, the inputs sent and
    /// before projection (columns named after `inputs`, in V), the runtime
    /// status bits, the solver iterations and the external force.
    pub fn csv(&self, inputs: &[String]) -> String {
        let mut s = String::from(
            "t_s,x_m,y_m,z_m,phi_rad,theta_rad,psi_rad,u_mps,v_mps,w_mps,p_radps,q_radps,r_radps,\
             x_ref_m,y_ref_m,z_ref_m,vx_ref_mps,vy_ref_mps,vz_ref_mps,phi_ref_rad,theta_ref_rad",
        );
        for n in inputs {
            s.push_str(&format!(",{n}_V"));
        }
        for n in inputs {
            s.push_str(&format!(",{n}_raw_V"));
        }
        s.push_str(",status,iterations,fx_N,fy_N,fz_N\n");
        for r in &self.records {
            let mut v: Vec<String> = vec![format!("{}", r.t)];
            v.extend(r.x.iter().map(|x| format!("{x}")));
            v.extend(r.reference.position.iter().map(|x| format!("{x}")));
            v.extend(r.reference.velocity.iter().map(|x| format!("{x}")));
            v.push(format!("{}", r.sigma_ref[6]));
            v.push(format!("{}", r.sigma_ref[7]));
            v.extend(r.u.iter().map(|x| format!("{x}")));
            v.extend(r.raw.iter().map(|x| format!("{x}")));
            v.push(format!("{}", r.status.bits()));
            v.push(format!("{}", r.iterations));
            v.extend(r.force.iter().map(|x| format!("{x}")));
            s.push_str(&v.join(","));
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::plot::tests::flight;
    use crate::sim::scenario::ControllerKind;

    fn row<'a>(table: &'a str, name: &str) -> &'a str {
        table
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("no row {name}: {table}"))
    }

    #[test]
    fn the_state_limit_rows_say_when_the_spec_has_none() {
        let mut with = flight(ControllerKind::MpcAdmm, 0.0, 10);
        with.metrics.time_beyond_state_limit = 0.25;
        with.metrics.max_state_limit_excess = Some(0.5);
        with.metrics.max_abs_phi_deg = 12.34;
        let without = flight(ControllerKind::HoverLqr, 0.0, 10);
        let t = table(&[with, without]);
        let beyond = row(&t, "time beyond state limits");
        assert!(
            beyond.contains("0.250 s") && beyond.ends_with(NO_STATE_LIMITS),
            "{t}"
        );
        let excess = row(&t, "max state-limit excess");
        assert!(
            excess.contains("0.50") && excess.ends_with(NO_STATE_LIMITS),
            "{t}"
        );
        assert!(row(&t, "max |phi|").contains("12.3 deg"), "{t}");
        assert!(row(&t, "max |theta|").contains("4.0 deg"), "{t}");
    }
}
