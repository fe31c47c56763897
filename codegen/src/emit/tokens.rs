//! Tokens shared by the schedule's and the MPC's tables: float literals in
//! the table precision, arrays, doc attributes.

use crate::spec::Precision;
use proc_macro2::{Literal, TokenStream};
use quote::quote;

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

pub(crate) fn strings(vs: &[String]) -> TokenStream {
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
