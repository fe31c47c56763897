//! The schedule's tables (axes, gains, trims, limits) and the module header.

use super::tokens::{array, doc, float_array, floats, strings, usize_lit};
use super::EmitError;
use crate::grid::GridResult;
use crate::spec::{Precision, Spec};
use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

/// Version of the generator, stamped into every output.
pub const GENERATOR_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Size in bytes of the emitted numeric tables (axes, K, trims, constraints).
pub fn table_bytes(spec: &Spec) -> usize {
    let w = match spec.precision {
        Precision::F32 => 4,
        Precision::F64 => 8,
    };
    let (nx, nu) = (spec.states.len(), spec.inputs.len());
    let nodes = spec.grid_size();
    let axes: usize = spec.axes.iter().map(|a| a.breakpoints.len()).sum();
    let nc = spec.constraints.h.len();
    let closed_form = spec
        .constraints
        .closed_form
        .as_ref()
        .map_or(0, |c| super::mpc::closed_form_bytes(c, spec.precision));
    w * (axes + nodes * (nu * nx + nx + nu) + nc * (nu + 1)) + closed_form
}

/// Builds the module source (without the header comment).
/// `mpc`: the spec's MPC, whose tables are appended when present.
pub fn module(
    spec: &Spec,
    grid: &GridResult,
    mpc: Option<&crate::design::mpc::MpcDesign>,
    scheduled: Option<&crate::design::mpc::schedule::ScheduledMpcDesign>,
) -> Result<String, EmitError> {
    let p = spec.precision;
    let ty = match p {
        Precision::F32 => quote!(f32),
        Precision::F64 => quote!(f64),
    };
    let (nx, nu) = (spec.states.len(), spec.inputs.len());
    let nc = spec.constraints.h.len();
    let (nx_l, nu_l, ns_l, nc_l) = (
        usize_lit(nx),
        usize_lit(nu),
        usize_lit(spec.axes.len()),
        usize_lit(nc),
    );
    let nodes_l = usize_lit(grid.nodes.len());

    let axis_idents: Vec<_> = spec
        .axes
        .iter()
        .map(|a| format_ident!("AXIS_{}", a.variable.to_uppercase()))
        .collect();
    let axis_items = spec.axes.iter().zip(&axis_idents).map(|(a, id)| {
        let len = usize_lit(a.breakpoints.len());
        let vals = floats(&a.breakpoints, p);
        let d = doc(&format!(
            "Breakpoints of `{}` in SI units (written in {} in the spec), strictly increasing.",
            a.variable, a.unit
        ));
        quote! {
            #d
            pub static #id: [#ty; #len] = #vals;
        }
    });
    // The per-node tables are built as syntax trees directly and put into
    // the parsed file below: parsing tens of thousands of literals back from
    // tokens was a third of the generation time.
    let k_table = array(grid.nodes.iter().map(|n| {
        array((0..nu).map(|i| {
            let row: Vec<f64> = (0..nx).map(|j| n.lqr.k[(i, j)]).collect();
            float_array(&row, p)
        }))
    }));
    let x_table = array(grid.nodes.iter().map(|n| float_array(&n.x_trim, p)));
    let u_table = array(grid.nodes.iter().map(|n| float_array(&n.u_trim, p)));
    let c = &spec.constraints;
    let g_rows = (0..nc).map(|i| {
        let row: Vec<f64> = (0..nu).map(|j| c.g[(i, j)]).collect();
        floats(&row, p)
    });
    let h = floats(&c.h, p);
    let states = strings(&spec.states);
    let inputs = strings(&spec.inputs);
    let axis_names = strings(
        &spec
            .axes
            .iter()
            .map(|a| a.variable.clone())
            .collect::<Vec<_>>(),
    );
    let rate = match spec.rate_hz {
        Some(hz) => {
            let lit = Literal::f64_suffixed(hz);
            quote!(#lit)
        }
        None => quote!(0.0f64),
    };
    // slice patterns instead of indexing, so that firmware crates that deny
    // `clippy::indexing_slicing` (as the runtime does) accept the file
    let axis_checks = axis_idents.iter().map(|id| {
        quote! {
            let mut rest: &[#ty] = &#id;
            while let [a, tail @ ..] = rest {
                if let [b, ..] = tail {
                    assert!(*a < *b, "breakpoints must be strictly increasing");
                }
                rest = tail;
            }
        }
    });
    let mut axis_product = TokenStream::new();
    for (i, id) in axis_idents.iter().enumerate() {
        if i > 0 {
            axis_product.extend(quote!(*));
        }
        axis_product.extend(quote!(#id.len()));
    }
    let constraint_docs: Vec<String> = c.labels.iter().map(|l| format!("- `{l}`")).collect();
    let constraint_doc = doc(&format!(
        "Input constraints `G u <= h`, one row each:\n{}",
        if constraint_docs.is_empty() {
            "(none)".to_string()
        } else {
            constraint_docs.join("\n")
        }
    ));
    let (closed_form_items, closed_form) = match &c.closed_form {
        None => (TokenStream::new(), quote!(None)),
        Some(cf) => super::mpc::closed_form(
            cf,
            p,
            "LIMIT_PIECES",
            "The pieces of the input limits' closed-form projection (see `gainsched_runtime::CoupledBox`).",
        ),
    };
    let (mpc_tokens, mpc_tables) = match mpc {
        Some(d) => super::mpc::items(d, p, scheduled),
        None => (TokenStream::new(), Vec::new()),
    };
    let format = proc_macro2::Literal::u32_unsuffixed(gainsched_runtime::FORMAT_VERSION);
    let format_text = format!(
        "generated for table format {}",
        gainsched_runtime::FORMAT_VERSION
    );
    let tokens = quote! {
        /// Number of states.
        pub const NX: usize = #nx_l;
        /// Number of inputs.
        pub const NU: usize = #nu_l;
        /// Number of scheduling axes.
        pub const NS: usize = #ns_l;
        /// Number of input-constraint rows.
        pub const NC: usize = #nc_l;
        /// Number of grid nodes (last axis fastest).
        pub const NODES: usize = #nodes_l;
        /// Controller rate the gains were designed for, Hz (0 = continuous-time design).
        pub const RATE_HZ: f64 = #rate;

        #(#axis_items)*

        /// LQR gain at every node, `u = u_trim - K (x - x_ref)`, rows per input.
        pub static K: [[[#ty; NX]; NU]; NODES] = [];
        /// Trim state at every node, SI units.
        pub static X_TRIM: [[#ty; NX]; NODES] = [];
        /// Trim input at every node.
        pub static U_TRIM: [[#ty; NU]; NODES] = [];

        #closed_form_items

        #constraint_doc
        pub static SCHEDULE: gainsched_runtime::Schedule<#ty, NX, NU, NS, NC> = gainsched_runtime::Schedule {
            format_version: gainsched_runtime::FORMAT_VERSION,
            state_names: #states,
            input_names: #inputs,
            axis_names: #axis_names,
            axes: [#(&#axis_idents),*],
            k: &K,
            x_trim: &X_TRIM,
            u_trim: &U_TRIM,
            constraints: gainsched_runtime::InputConstraints {
                g: [#(#g_rows),*],
                h: #h,
            },
            coupled: #closed_form,
        };

        const _: () = {
            assert!(gainsched_runtime::FORMAT_VERSION == #format, #format_text);
            assert!(#axis_product == NODES, "grid size");
            assert!(SCHEDULE.layout_ok(), "table lengths match the grid");
            #(#axis_checks)*
        };

        #mpc_tokens
    };
    let mut file: syn::File = syn::parse2(tokens).map_err(|e| EmitError {
        module: spec.name.clone(),
        cause: e.to_string(),
    })?;
    let mut tables = vec![
        ("K", Some(k_table)),
        ("X_TRIM", Some(x_table)),
        ("U_TRIM", Some(u_table)),
    ];
    tables.extend(mpc_tables.into_iter().map(|(n, t)| (n, Some(t))));
    for item in &mut file.items {
        if let syn::Item::Static(st) = item {
            for (name, table) in &mut tables {
                if st.ident == name {
                    if let Some(t) = table.take() {
                        *st.expr = t;
                    }
                }
            }
        }
    }
    if tables.iter().any(|(_, t)| t.is_some()) {
        return Err(EmitError {
            module: spec.name.clone(),
            cause: "a table placeholder is missing".to_string(),
        });
    }
    Ok(prettyplease::unparse(&file))
}

/// The header: generator version and spec hash, no timestamps.
pub fn header(
    spec: &Spec,
    mpc: Option<&crate::design::mpc::MpcDesign>,
    scheduled: Option<&crate::design::mpc::schedule::ScheduledMpcDesign>,
) -> String {
    let file = spec.file.file_name().map_or_else(
        || spec.file.display().to_string(),
        |f| f.to_string_lossy().to_string(),
    );
    format!(
        "// @generated by gainsched-codegen {GENERATOR_VERSION} from {file} (sha256 {})\n\
         // Do not edit: regenerate with `gainsched generate {file} --out DIR`.\n\
         // Module `{}`: {} states, {} inputs, {} grid nodes over [{}], {} tables.\n{}\n",
        spec.sha256,
        spec.name,
        spec.states.len(),
        spec.inputs.len(),
        spec.grid_size(),
        spec.axes
            .iter()
            .map(|a| a.variable.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        match spec.precision {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        },
        mpc.map_or(String::new(), |d| format!(
            "// {}.\n",
            super::mpc::summary(d)
        )) + &scheduled.map_or(String::new(), |d| format!(
            "// {}\n",
            super::mpc::scheduled_summary(d)
        ))
    )
}
