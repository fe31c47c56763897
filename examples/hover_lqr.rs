//! Designs the RoboFly hover LQR through the library (the same pipeline as
//! `gainsched lqr --model robofly`) and prints the gain.
//!
//! Run: `cargo run --release --example hover_lqr`

use gainsched_codegen::design::lqr::design_at;
use gainsched_codegen::model::{Dynamics, Robofly};

fn main() {
    let model = Robofly::default();
    match design_at(
        &model,
        &Robofly::hover_trim_spec(),
        "hover",
        &Robofly::paper_q(),
        &Robofly::paper_r(),
        None,
    ) {
        Ok(d) => {
            println!("hover amplitude A0 = {:.4} V", d.trim.u[0]);
            for (i, name) in model.input_names().iter().enumerate() {
                let row: Vec<String> = (0..model.nx())
                    .map(|j| format!("{:9.4}", d.lqr.k[(i, j)]))
                    .collect();
                println!("K[{name:>2}] = [{}]", row.join(" "));
            }
            println!("relative residual {:.2e}", d.lqr.residual);
        }
        Err(e) => {
            eprintln!("hover_lqr: {e}");
            std::process::exit(1);
        }
    }
}
