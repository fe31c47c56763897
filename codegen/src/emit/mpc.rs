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

/// Bytes of the MPC's numeric tables in precision `p`.
pub fn table_bytes(d: &MpcDesign, p: Precision) -> usize {
    let w = match p {
        Precision::F32 => 4,
        Precision::F64 => 8,
    };
    let (nx, nu, nc, nv) = (d.qp.nx, d.qp.nu, d.qp.nc, d.qp.nv());
    // M's blocks, -(H + rho I)^-1 F, -H^-1 F; trims; limits; scales and stage
    // rows/bounds; 4 settings; the closed-form pieces and their 3 per-input
    // vectors; one byte per block
    let coupled = d
        .admm
        .coupled
        .as_ref()
        .map_or(0, |c| closed_form_bytes(c, p));
    let kkt = d.admm.macs_per_iteration();
    w * (kkt + 2 * nv * nx + nx + nu + nc * (nu + 1) + nu + nc * (nu + 1) + 4)
        + coupled
        + d.admm.input_blocks.len()
}

/// One line for the file header and the report: what the tuning chose and
/// achieved (rounded to 3 digits, so that the text is the same everywhere).
pub fn summary(d: &MpcDesign) -> String {
    let t = &d.tuning;
    format!(
        "MPC at {}: N = {}, ADMM rho = {} ({}), {} iterations ({}); first-input error against \
         Clarabel over {} sampled states ({} with an active limit): worst {:.3e}, median {:.3e} \
         (tolerance {:.3e})",
        d.label,
        d.qp.horizon,
        t.rho,
        if t.auto_rho { "auto" } else { "spec" },
        t.iterations,
        if t.auto_iterations { "auto" } else { "spec" },
        t.samples,
        t.active,
        t.worst_error,
        t.median_error,
        t.tolerance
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

/// `m` row-major, rows in input-major order (the runtime's).
fn flat_rows(t: &crate::design::mpc::admm::AdmmTables, m: &Mat<f64>, p: Precision) -> syn::Expr {
    let m = t.input_major_rows(m);
    flat(&m, p)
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
    let (nu, nc) = (d.qp.nu, d.qp.nc);
    let horizon = usize_lit(d.qp.horizon);
    let nv = usize_lit(d.qp.nv());
    let nz = usize_lit(d.qp.nz());
    let t = &d.admm;
    let x_trim = floats(&d.x_trim, p);
    let u_trim = floats(&d.u_trim, p);
    let g_rows = (0..nc).map(|i| {
        let row: Vec<f64> = (0..nu).map(|j| d.g[(i, j)]).collect();
        floats(&row, p)
    });
    let h = floats(&d.h, p);
    let scale = floats(&t.input_scale, p);
    let stage_rows = (0..nc).map(|i| {
        let row: Vec<f64> = (0..nu).map(|j| t.stage_rows[(i, j)]).collect();
        floats(&row, p)
    });
    let stage_bounds = floats(&t.stage_bounds, p);
    let (rho, alpha, momentum, start) = (
        float_expr(t.rho, p),
        float_expr(t.alpha, p),
        float_expr(t.momentum, p),
        float_expr(t.start, p),
    );
    let (coupled_items, coupled) = match &t.coupled {
        None => (quote!(), quote!(None)),
        Some(c) => closed_form(
            c,
            p,
            "MPC_PIECES",
            "The pieces of the stage limits' closed-form projection (see `gainsched_runtime::CoupledBox`).",
        ),
    };
    let iterations = proc_macro2::Literal::u32_unsuffixed(t.iterations);
    let kkt_len = usize_lit(t.macs_per_iteration());
    let blocks = t
        .input_blocks
        .iter()
        .map(|&b| proc_macro2::Literal::u8_unsuffixed(u8::try_from(b).unwrap_or(u8::MAX)));
    let n_blocks = usize_lit(t.input_blocks.len());
    let mpc_doc = doc(&format!(
        "The condensed MPC (see `gainsched_runtime::Mpc`).\n\n{}.",
        summary(d)
    ));
    let tokens = quote! {
        /// MPC horizon (stages).
        pub const MPC_HORIZON: usize = #horizon;
        /// Decision variables of the condensed QP, `MPC_HORIZON * NU`.
        pub const MPC_NV: usize = #nv;
        /// Constraint rows of the condensed QP, `MPC_HORIZON * NC`.
        pub const MPC_NZ: usize = #nz;
        /// The memory the MPC needs (one per controller: it carries the warm start).
        pub type MpcWorkspace = gainsched_runtime::AdmmWorkspace<#ty, MPC_NV>;
        /// The inputs in each diagonal block of `M` (see `gainsched_runtime::Mpc::input_blocks`).
        pub static MPC_INPUT_BLOCKS: [u8; #n_blocks] = [#(#blocks),*];
        /// Entries of `M`'s diagonal blocks, `sum_b (n_b MPC_HORIZON)^2`: its multiply-adds per iteration.
        pub const MPC_KKT_LEN: usize = #kkt_len;
        /// `M = rho (H + rho I)^-1` in scaled coordinates, input-major: its diagonal blocks, each as panels of four rows stored column by column (see `gainsched_runtime::Mpc::kkt_inverse`).
        pub static MPC_KKT_INVERSE: [#ty; MPC_KKT_LEN] = [];
        /// `-(H + rho I)^-1 F`, row-major (`MPC_NV x NX`, rows input-major).
        pub static MPC_STATE_GAIN: [#ty; MPC_NV * NX] = [];
        /// `-H^-1 F`, row-major (`MPC_NV x NX`, rows input-major): the unconstrained optimum.
        pub static MPC_UNCONSTRAINED_GAIN: [#ty; MPC_NV * NX] = [];
        #coupled_items
        #mpc_doc
        pub static MPC: gainsched_runtime::Mpc<'static, #ty, NX, NU, NC> = gainsched_runtime::Mpc {
            format_version: gainsched_runtime::FORMAT_VERSION,
            horizon: MPC_HORIZON,
            x_trim: #x_trim,
            u_trim: #u_trim,
            constraints: gainsched_runtime::InputConstraints {
                g: [#(#g_rows),*],
                h: #h,
            },
            input_scale: #scale,
            scaled_limits: gainsched_runtime::InputConstraints {
                g: [#(#stage_rows),*],
                h: #stage_bounds,
            },
            coupled: #coupled,
            input_blocks: &MPC_INPUT_BLOCKS,
            kkt_inverse: &MPC_KKT_INVERSE,
            state_gain: &MPC_STATE_GAIN,
            unconstrained_gain: &MPC_UNCONSTRAINED_GAIN,
            settings: gainsched_runtime::AdmmSettings {
                rho: #rho,
                alpha: #alpha,
                momentum: #momentum,
                start: #start,
                iterations: #iterations,
            },
        };
        const _: () = {
            assert!(MPC_NV == MPC_HORIZON * NU && MPC_NZ == MPC_HORIZON * NC, "MPC sizes");
            assert!(MPC.layout_ok(), "MPC table lengths match the horizon");
        };
    };
    let tables = vec![
        ("MPC_KKT_INVERSE", float_array(&t.kkt_blocks(), p)),
        ("MPC_STATE_GAIN", flat_rows(t, &t.state_gain, p)),
        (
            "MPC_UNCONSTRAINED_GAIN",
            flat_rows(t, &t.unconstrained_gain, p),
        ),
    ];
    (tokens, tables)
}
