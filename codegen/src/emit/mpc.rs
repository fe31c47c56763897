//! Emission of the MPC tables into the generated module (same conventions as
//! the schedule: data only, typed by `gainsched_runtime::Mpc`, `const`
//! asserts, round-trip floats).

use super::tokens::{doc, float_array, float_expr, floats, usize_lit};
use crate::design::mpc::MpcDesign;
use crate::limits::Coupled;
use crate::spec::Precision;
use faer::Mat;
use proc_macro2::TokenStream;
use quote::quote;

/// Bytes of the MPC's tables in precision `p`: the numbers (see
/// [`crate::design::mpc::admm::AdmmTables::entries`]), the trims, the
/// actuator rows and slacks, 6 settings, and one byte per limited state.
pub fn table_bytes(d: &MpcDesign, p: Precision) -> usize {
    let w = match p {
        Precision::F32 => 4,
        Precision::F64 => 8,
    };
    let (nx, nu, nc) = (d.qp.nx, d.qp.nu, d.qp.input_b.len());
    w * (d.admm.entries(&d.qp) + nx + nu + nc * (nu + 2) + 6) + d.qp.ns()
}

/// One line for the file header and the report: the horizon, the limits,
/// what the tuning chose and achieved (rounded to 3 digits, so that the
/// text is the same everywhere).
pub fn summary(d: &MpcDesign) -> String {
    let t = &d.tuning;
    let q = &d.qp;
    let rs = q.state_h.len();
    let states = if rs == 0 {
        "no state limits".to_string()
    } else if q.hard {
        format!("{rs} hard state rows")
    } else {
        format!("{rs} soft state rows (exact penalty {:.3e})", q.penalty)
    };
    format!(
        "MPC at {}: {} blocks of {:?} ticks ({} ticks), solved every {} ticks, {states}; ADMM \
         rho = {} ({}), {} iterations ({}); against Clarabel over {} sampled states ({} hard: \
         the projected LQR input is off by more than the tolerance; {} with an active limit, {} \
         with an active state limit; {} candidates left out, beyond the penalty's region): \
         first-input error worst {:.3e}, median {:.3e} (tolerance \
         {:.3e}), excess state violation worst {:.3e} (tolerance {:.3e})",
        d.label,
        q.horizon(),
        q.blocks,
        q.ticks(),
        d.every,
        t.rho,
        if t.auto_rho { "auto" } else { "spec" },
        t.iterations,
        if t.auto_iterations { "auto" } else { "spec" },
        t.samples,
        t.hard,
        t.active,
        t.state_active,
        t.excluded,
        t.worst_error,
        t.median_error,
        t.tolerance,
        t.worst_state_excess,
        t.state_tolerance
    )
}

/// Lines for the report on a scheduled MPC: its grid, what varies, the
/// count, the midpoints' errors (rounded to 3 digits).
pub fn scheduled_summary(d: &crate::design::mpc::schedule::ScheduledMpcDesign) -> String {
    use crate::design::mpc::schedule::TABLE_NAMES;
    let grid: Vec<String> = d.axes.iter().map(|a| a.len().to_string()).collect();
    let varies: Vec<String> = (0..7)
        .map(|i| {
            format!(
                "{} {}{:.3e}",
                TABLE_NAMES[i],
                if d.varies.has(i) {
                    "varies "
                } else {
                    "shared "
                },
                d.spread[i]
            )
        })
        .collect();
    let worst = d.worst_midpoint();
    let mids: Vec<String> = d
        .midpoints
        .iter()
        .map(|m| {
            format!(
                "{}: worst {:.3e}, median {:.3e} ({} samples, {} active)",
                m.label, m.worst, m.median, m.samples, m.active
            )
        })
        .collect();
    format!(
        "scheduled MPC over {} nodes ({}), correcting the scheduled LQR; rho = {}, {} iterations at \
         every node; tables per node (largest change over the nodes): {}; midpoints against their \
         own QP (Clarabel): worst {:.3e} (tolerance {:.3e}); {}. The module's MPC is the centre \
         node's (the scheduled MPC's tables are not emitted yet).",
        d.nodes.len(),
        grid.join(" x "),
        d.centre().tuning.rho,
        d.centre().tuning.iterations,
        varies.join(", "),
        worst.map_or(0.0, |m| m.worst),
        d.tolerance,
        mids.join("; ")
    )
}

/// A closed-form projection (`gainsched_runtime::CoupledBox`): the `static`
/// of its pieces, named `name`, and the `Some(CoupledBox { .. })` that
/// refers to it.
pub fn closed_form(
    c: &Coupled,
    p: Precision,
    name: &str,
    doc_text: &str,
) -> (TokenStream, TokenStream) {
    let ty = match p {
        Precision::F32 => quote!(f32),
        Precision::F64 => quote!(f64),
    };
    let name = proc_macro2::Ident::new(name, proc_macro2::Span::call_site());
    let n = usize_lit(c.pieces.len());
    let pieces = c.pieces.iter().map(|&(mask, k, w)| {
        let mask = proc_macro2::Literal::u32_unsuffixed(mask);
        let (k, w) = (float_expr(k, p), float_expr(w, p));
        quote!(gainsched_runtime::Piece { mask: #mask, constant: #k, inv_weight: #w })
    });
    let reflected = &c.reflected;
    let (centre, lower, weight) = (
        floats(&c.centre, p),
        floats(&c.lower, p),
        floats(&c.weight, p),
    );
    let doc_attr = doc(doc_text);
    (
        quote! {
            #doc_attr
            pub static #name: [gainsched_runtime::Piece<#ty>; #n] = [#(#pieces),*];
        },
        quote! {
            Some(gainsched_runtime::CoupledBox {
                reflected: [#(#reflected),*],
                centre: #centre,
                lower: #lower,
                weight: #weight,
                pieces: &#name,
            })
        },
    )
}

/// Bytes of a closed-form projection's numbers: two per piece, three per
/// input.
pub fn closed_form_bytes(c: &Coupled, p: Precision) -> usize {
    let w = match p {
        Precision::F32 => 4,
        Precision::F64 => 8,
    };
    w * (2 * c.pieces.len() + 3 * c.weight.len())
}

fn flat(m: &Mat<f64>, p: Precision) -> syn::Expr {
    let v: Vec<f64> = (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect();
    float_array(&v, p)
}

/// The MPC items (tokens) and the large tables to splice in as syntax trees
/// (name of the `static`, its value).
pub fn items(d: &MpcDesign, p: Precision) -> (TokenStream, Vec<(&'static str, syn::Expr)>) {
    let ty = match p {
        Precision::F32 => quote!(f32),
        Precision::F64 => quote!(f64),
    };
    let q = &d.qp;
    let (nu, nc) = (q.nu, q.input_b.len());
    let t = &d.admm;
    let horizon = usize_lit(q.horizon());
    let nv = usize_lit(q.nv());
    let nr = usize_lit(q.nr());
    let ns = usize_lit(q.horizon() * q.ny());
    let every = usize_lit(d.every);
    let n_limited = usize_lit(q.ns());
    let rs = usize_lit(q.state_h.len());
    let n_penalty = usize_lit(t.penalty.len());
    let sg_len = usize_lit(t.signal_gain_packed(q).len());
    let blocks = q.blocks.iter().map(|&b| usize_lit(b));
    let limited = q
        .limited
        .iter()
        .map(|&i| proc_macro2::Literal::u8_unsuffixed(u8::try_from(i).unwrap_or(u8::MAX)));
    let x_trim = floats(&d.x_trim, p);
    let u_trim = floats(&d.u_trim, p);
    let g_rows = (0..nc).map(|i| {
        let row: Vec<f64> = (0..nu).map(|j| d.g[(i, j)]).collect();
        floats(&row, p)
    });
    let h = floats(&d.h, p);
    let slack = floats(&q.input_b, p);
    let gain = flat(&q.k, p);
    let scale = float_array(&t.input_scale, p);
    let state_rows = flat(&q.state_g, p);
    let state_bounds = float_array(&q.state_h, p);
    let penalty = float_array(&t.penalty, p);
    let hessian_factor = float_array(&t.hessian_factor, p);
    let (rho, inv_rho, sigma, alpha, infeasibility) = (
        float_expr(t.rho, p),
        float_expr(1.0 / t.rho, p),
        float_expr(t.sigma, p),
        float_expr(t.alpha, p),
        float_expr(t.infeasibility, p),
    );
    let iterations = proc_macro2::Literal::u32_unsuffixed(t.iterations);
    let mpc_doc = doc(&format!(
        "The MPC (see `gainsched_runtime::Mpc`).\n\n{}.",
        summary(d)
    ));
    let tokens = quote! {
        /// MPC horizon (move blocks).
        pub const MPC_HORIZON: usize = #horizon;
        /// Control ticks per block: the correction to the LQR is held over a block.
        pub const MPC_BLOCKS: [usize; MPC_HORIZON] = [#(#blocks),*];
        /// Control ticks between solves; in between, `MPC.apply` runs the LQR with the plan's first correction.
        pub const MPC_EVERY: usize = #every;
        /// Decision variables, `MPC_HORIZON * NU`.
        pub const MPC_NV: usize = #nv;
        /// Rows (state and actuator rows of every block).
        pub const MPC_NR: usize = #nr;
        /// Signals (limited states and inputs of every block).
        pub const MPC_NS: usize = #ns;
        /// The memory the MPC needs (one per controller: it carries the plan between solves).
        pub type MpcWorkspace = gainsched_runtime::AdmmWorkspace<#ty, MPC_NV, MPC_NR, MPC_NS, NX, { MPC_NV * MPC_NV }>;
        /// The trim state of the MPC's operating point.
        pub static MPC_X_TRIM: [#ty; NX] = #x_trim;
        /// The loop's LQR gain, row-major `NU x NX`.
        pub static MPC_GAIN: [#ty; NU * NX] = #gain;
        /// The states the state rows limit.
        pub static MPC_LIMITED: [u8; #n_limited] = [#(#limited),*];
        /// The state rows over the limited states (normalized), row-major.
        pub static MPC_STATE_ROWS: [#ty; #rs * #n_limited] = #state_rows;
        /// Their bounds, absolute.
        pub static MPC_STATE_BOUNDS: [#ty; #rs] = #state_bounds;
        /// `D`: correction per unit of the scaled variable.
        pub static MPC_INPUT_SCALE: [#ty; MPC_NV] = #scale;
        /// The rows' scales `e_r`.
        pub static MPC_ROW_SCALE: [#ty; MPC_NR] = [];
        /// The soft state rows' penalties in the scaled rows (empty: hard rows).
        pub static MPC_PENALTY: [#ty; #n_penalty] = #penalty;
        /// `S~`, block-causal (see `gainsched_runtime::Mpc::signal_gain`).
        pub static MPC_SIGNAL_GAIN: [#ty; #sg_len] = [];
        /// `T`, row-major `MPC_NS x NX`.
        pub static MPC_SIGNAL_STATE: [#ty; MPC_NS * NX] = [];
        /// `(H~ + sigma I + rho A~'A~)^-1`, row-major.
        pub static MPC_KKT_INVERSE: [#ty; MPC_NV * MPC_NV] = [];
        /// `L` with `H~^-1 = L L'` per block, row-major (the polish's metric).
        pub static MPC_HESSIAN_FACTOR: [#ty; MPC_HORIZON * NU * NU] = #hessian_factor;
        #mpc_doc
        pub static MPC: gainsched_runtime::Mpc<'static, #ty, NU, NC> = gainsched_runtime::Mpc {
            format_version: gainsched_runtime::FORMAT_VERSION,
            horizon: MPC_HORIZON,
            x_trim: &MPC_X_TRIM,
            u_trim: #u_trim,
            constraints: gainsched_runtime::InputConstraints {
                g: [#(#g_rows),*],
                h: #h,
            },
            input_rows: NC,
            gain: &MPC_GAIN,
            input_scale: &MPC_INPUT_SCALE,
            limited: &MPC_LIMITED,
            state_rows: &MPC_STATE_ROWS,
            state_bounds: &MPC_STATE_BOUNDS,
            input_slack: #slack,
            row_scale: &MPC_ROW_SCALE,
            penalty: &MPC_PENALTY,
            signal_gain: &MPC_SIGNAL_GAIN,
            signal_state: &MPC_SIGNAL_STATE,
            kkt_inverse: &MPC_KKT_INVERSE,
            hessian_factor: &MPC_HESSIAN_FACTOR,
            settings: gainsched_runtime::AdmmSettings {
                rho: #rho,
                inv_rho: #inv_rho,
                sigma: #sigma,
                alpha: #alpha,
                iterations: #iterations,
                infeasibility: #infeasibility,
            },
        };
        const _: () = {
            assert!(MPC_NV == MPC_HORIZON * NU, "MPC sizes");
            assert!(MPC.layout_ok(), "MPC table lengths match the horizon");
        };
    };
    let tables = vec![
        ("MPC_ROW_SCALE", float_array(&t.row_scale, p)),
        ("MPC_SIGNAL_GAIN", float_array(&t.signal_gain_packed(q), p)),
        ("MPC_SIGNAL_STATE", flat(&q.signal_x, p)),
        ("MPC_KKT_INVERSE", flat(&t.kkt_inverse, p)),
    ];
    (tokens, tables)
}
