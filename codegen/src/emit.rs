//! Emission of a schedule as a `no_std` Rust module: data only, typed by
//! `gainsched-runtime` structs, built with `quote!` and formatted with
//! prettyplease.
//!
//! The module is written to be `include!`d (inside a `mod`) or used as a
//! module file: it has no inner attributes and refers to the runtime by full
//! path. Every float is printed in its shortest round-trip form for the
//! table's precision, so parsing the literal gives back exactly the value
//! that was rounded from the design; nothing in the output depends on the
//! machine, the time or the thread count.

use crate::schedule::GridResult;
use crate::spec::{Precision, Spec};
use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

/// Emission failed: our own output did not parse (an internal error).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("internal error: the generated module for '{module}' does not parse: {cause}")]
pub struct EmitError {
    /// Module name.
    pub module: String,
    /// Parser message.
    pub cause: String,
}

/// Version of the generator, stamped into every output.
pub const GENERATOR_VERSION: &str = env!("CARGO_PKG_VERSION");

/// A float literal of the table's type as a syntax tree. `{:e}` of a finite
/// float is its shortest round-trip form in scientific notation (e.g.
/// `1.2919449e2`); scientific notation also keeps clippy's `approx_constant`
/// from mistaking a breakpoint of 30 deg for PI/6. The spec validator
/// rejected non-finite input.
///
/// A negative value is one literal token with its sign (`-1.5e0f32`), which
/// prettyplease prints exactly as the negation of the positive literal: the
/// same text, without a `syn` float parse and an extra node per entry (tens
/// of thousands of them in a large schedule).
pub(crate) fn float_expr(v: f64, p: Precision) -> syn::Expr {
    use std::fmt::Write as _;
    thread_local! {
        static TEXT: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
    }
    let (neg, text) = TEXT.with_borrow_mut(|text| {
        text.clear();
        let neg = match p {
            Precision::F32 => {
                let x = v as f32;
                let neg = x.is_sign_negative();
                let _ = write!(text, "{}{:e}f32", if neg { "-" } else { "" }, x.abs());
                neg
            }
            Precision::F64 => {
                let neg = v.is_sign_negative();
                let _ = write!(text, "{}{:e}f64", if neg { "-" } else { "" }, v.abs());
                neg
            }
        };
        (neg, text.parse::<Literal>().ok())
    });
    let lit = |lit| {
        syn::Expr::Lit(syn::ExprLit {
            attrs: Vec::new(),
            lit,
        })
    };
    match text {
        Some(token) => lit(syn::Lit::Verbatim(token)),
        // not reached: the text above is always a valid literal
        None => {
            let digits = match p {
                Precision::F32 => format!("{:e}f32", (v as f32).abs()),
                Precision::F64 => format!("{:e}f64", v.abs()),
            };
            let positive = lit(syn::Lit::Float(syn::LitFloat::new(
                &digits,
                proc_macro2::Span::call_site(),
            )));
            if neg {
                syn::Expr::Unary(syn::ExprUnary {
                    attrs: Vec::new(),
                    op: syn::UnOp::Neg(Default::default()),
                    expr: Box::new(positive),
                })
            } else {
                positive
            }
        }
    }
}

/// `[e0, e1, ...]` as a syntax tree.
pub(crate) fn array(items: impl IntoIterator<Item = syn::Expr>) -> syn::Expr {
    syn::Expr::Array(syn::ExprArray {
        attrs: Vec::new(),
        bracket_token: Default::default(),
        elems: items.into_iter().collect(),
    })
}

pub(crate) fn float_array(vs: &[f64], p: Precision) -> syn::Expr {
    array(vs.iter().map(|v| float_expr(*v, p)))
}

pub(crate) fn floats(vs: &[f64], p: Precision) -> TokenStream {
    let e = float_array(vs, p);
    quote!(#e)
}

fn strings(vs: &[String]) -> TokenStream {
    quote!([#(#vs),*])
}

/// Doc attributes, one per line, each starting with a space (`/// text`).
pub(crate) fn doc(text: &str) -> TokenStream {
    let lines = text.lines().map(|l| format!(" {l}"));
    quote!(#(#[doc = #lines])*)
}

pub(crate) fn usize_lit(v: usize) -> Literal {
    Literal::usize_unsuffixed(v)
}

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
        .map_or(0, |c| crate::emit_mpc::closed_form_bytes(c, spec.precision));
    w * (axes + nodes * (nu * nx + nx + nu) + nc * (nu + 1)) + closed_form
}

/// Builds the module source (without the header comment).
/// `mpc`: the spec's MPC, whose tables are appended when present.
pub fn module(
    spec: &Spec,
    grid: &GridResult,
    mpc: Option<&crate::design::mpc::MpcDesign>,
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
        Some(cf) => crate::emit_mpc::closed_form(
            cf,
            p,
            "LIMIT_PIECES",
            "The pieces of the input limits' closed-form projection (see `gainsched_runtime::CoupledBox`).",
        ),
    };
    let (mpc_tokens, mpc_tables) = match mpc {
        Some(d) => crate::emit_mpc::items(d, p),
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
pub fn header(spec: &Spec, mpc: Option<&crate::design::mpc::MpcDesign>) -> String {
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
            crate::emit_mpc::summary(d)
        ))
    )
}
