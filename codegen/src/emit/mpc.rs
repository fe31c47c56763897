//! Emission of the MPC tables into the generated module (same conventions as
//! the schedule: data only, typed by `gainsched_runtime::Mpc`, `const`
//! asserts, round-trip floats).

use super::tokens::{doc, float_array, float_expr, floats, usize_lit};
use crate::design::mpc::schedule::{tables_of, ScheduledMpcDesign};
use crate::design::mpc::MpcDesign;
use crate::limits::Coupled;
use crate::spec::Precision;
use faer::Mat;
use gainsched_runtime::Varies;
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
         own QP (Clarabel): worst {:.3e} (tolerance {:.3e}); {}.",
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
/// (name of the `static`, its value). With `sched`, the scheduled MPC:
/// `MPC_SCHEDULE`, whose shared part is `d` (the centre node) without the
/// tables stored per node, and `MPC_NODES`.
pub fn items(
    d: &MpcDesign,
    p: Precision,
    sched: Option<&ScheduledMpcDesign>,
) -> (TokenStream, Vec<(&'static str, syn::Expr)>) {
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
    let state_rows = flat(&q.state_g, p);
    let state_bounds = float_array(&q.state_h, p);
    let (rho, inv_rho, sigma, alpha, infeasibility) = (
        float_expr(t.rho, p),
        float_expr(1.0 / t.rho, p),
        float_expr(t.sigma, p),
        float_expr(t.alpha, p),
        float_expr(t.infeasibility, p),
    );
    let iterations = proc_macro2::Literal::u32_unsuffixed(t.iterations);
    let varies = sched.map_or(Varies::NONE, |s| s.varies);
    // the seven tables a scheduled MPC may store per node: (field, static,
    // its declaration, its value); a varying one is `&[]` in the shared part
    let tabs = tables_of(d);
    let decl: [TokenStream; 7] = [
        quote!([#ty; MPC_NV]),
        quote!([#ty; MPC_NR]),
        quote!([#ty; #n_penalty]),
        quote!([#ty; #sg_len]),
        quote!([#ty; MPC_NS * NX]),
        quote!([#ty; MPC_NV * MPC_NV]),
        quote!([#ty; MPC_HORIZON * NU * NU]),
    ];
    let docs = [
        "`D`: correction per unit of the scaled variable.",
        "The rows' scales `e_r`.",
        "The soft state rows' penalties in the scaled rows (empty: hard rows).",
        "`S~`, block-causal (see `gainsched_runtime::Mpc::signal_gain`).",
        "`T`, row-major `MPC_NS x NX`.",
        "`(H~ + sigma I + rho A~'A~)^-1`, row-major.",
        "`L` with `H~^-1 = L L'` per block, row-major (the polish's metric).",
    ];
    let names = [
        "MPC_INPUT_SCALE",
        "MPC_ROW_SCALE",
        "MPC_PENALTY",
        "MPC_SIGNAL_GAIN",
        "MPC_SIGNAL_STATE",
        "MPC_KKT_INVERSE",
        "MPC_HESSIAN_FACTOR",
    ];
    let mut statics = Vec::new();
    let mut fields = Vec::new();
    let mut tables = Vec::new();
    for i in 0..7 {
        let id = proc_macro2::Ident::new(names[i], proc_macro2::Span::call_site());
        if varies.has(i) {
            fields.push(quote!(&[]));
            continue;
        }
        let (ty_i, doc_i) = (&decl[i], doc(docs[i]));
        statics.push(quote! {
            #doc_i
            pub static #id: #ty_i = [];
        });
        fields.push(quote!(&#id));
        tables.push((names[i], float_array(&tabs[i], p)));
    }
    let [f_scale, f_row, f_pen, f_sg, f_st, f_kkt, f_hf] =
        [0, 1, 2, 3, 4, 5, 6].map(|i| fields[i].clone());
    let mpc_value = quote! {
        gainsched_runtime::Mpc {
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
            input_scale: #f_scale,
            limited: &MPC_LIMITED,
            state_rows: &MPC_STATE_ROWS,
            state_bounds: &MPC_STATE_BOUNDS,
            input_slack: #slack,
            row_scale: #f_row,
            penalty: #f_pen,
            signal_gain: #f_sg,
            signal_state: #f_st,
            kkt_inverse: #f_kkt,
            hessian_factor: #f_hf,
            settings: gainsched_runtime::AdmmSettings {
                rho: #rho,
                inv_rho: #inv_rho,
                sigma: #sigma,
                alpha: #alpha,
                iterations: #iterations,
                infeasibility: #infeasibility,
            },
        }
    };
    let (mpc_item, check) = match sched {
        None => {
            let mpc_doc = doc(&format!(
                "The MPC (see `gainsched_runtime::Mpc`).\n\n{}.",
                summary(d)
            ));
            (
                quote! {
                    #mpc_doc
                    pub static MPC: gainsched_runtime::Mpc<'static, #ty, NU, NC> = #mpc_value;
                },
                quote!(assert!(MPC.layout_ok(), "MPC table lengths match the horizon");),
            )
        }
        Some(sd) => scheduled_items(sd, p, &mpc_value, &mut tables),
    };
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
        #(#statics)*
        #mpc_item
        const _: () = {
            assert!(MPC_NV == MPC_HORIZON * NU, "MPC sizes");
            #check
        };
    };
    (tokens, tables)
}

/// `MPC_SCHEDULE` and its node tables (see [`items`]): the items and the
/// layout check; `MPC_NODES` is pushed onto `tables`.
fn scheduled_items(
    sd: &ScheduledMpcDesign,
    p: Precision,
    shared: &TokenStream,
    tables: &mut Vec<(&'static str, syn::Expr)>,
) -> (TokenStream, TokenStream) {
    let ty = match p {
        Precision::F32 => quote!(f32),
        Precision::F64 => quote!(f64),
    };
    let data: Vec<f64> = sd.nodes.iter().flat_map(|n| sd.node_data(n)).collect();
    let len = data.len() / sd.nodes.len().max(1);
    let (len_l, count_l) = (usize_lit(len), usize_lit(sd.nodes.len()));
    let axis_ids: Vec<proc_macro2::Ident> = (0..sd.axes.len())
        .map(|j| proc_macro2::Ident::new(&format!("MPC_AXIS_{j}"), proc_macro2::Span::call_site()))
        .collect();
    let axis_items = sd.axes.iter().zip(&axis_ids).map(|(a, id)| {
        let n = usize_lit(a.len());
        let v = floats(a, p);
        quote! {
            /// Breakpoints of the MPC grid on this axis (a subset of the schedule's).
            pub static #id: [#ty; #n] = #v;
        }
    });
    let bits = proc_macro2::Literal::u8_unsuffixed(sd.varies.0);
    let sched_doc = doc(&format!(
        "The scheduled MPC (see `gainsched_runtime::ScheduledMpc`): it corrects `SCHEDULE`'s \
         LQR (pass the law from `SCHEDULE.lookup`).\n\n{}",
        scheduled_summary(sd)
    ));
    tables.push(("MPC_NODES", float_array(&data, p)));
    (
        quote! {
            /// Entries per MPC node (the tables `MPC_SCHEDULE.varies` names).
            pub const MPC_NODE_LEN: usize = #len_l;
            /// MPC nodes (last axis fastest).
            pub const MPC_NODES_COUNT: usize = #count_l;
            /// The interpolation buffer of `MPC_SCHEDULE` (one per controller, beside its workspace).
            pub type MpcBlend = [#ty; MPC_NODE_LEN];
            #(#axis_items)*
            /// The tables of every MPC node, node-major.
            pub static MPC_NODES: [#ty; MPC_NODES_COUNT * MPC_NODE_LEN] = [];
            #sched_doc
            pub static MPC_SCHEDULE: gainsched_runtime::ScheduledMpc<'static, #ty, NU, NC, NS> =
                gainsched_runtime::ScheduledMpc {
                    format_version: gainsched_runtime::FORMAT_VERSION,
                    axes: [#(&#axis_ids),*],
                    varies: gainsched_runtime::Varies(#bits),
                    nodes: &MPC_NODES,
                    shared: #shared,
                };
        },
        quote! {
            assert!(
                matches!(MPC_SCHEDULE.node_len(), Some(n) if n == MPC_NODE_LEN),
                "MPC table lengths match the horizon and the MPC grid"
            );
        },
    )
}
