//! Generation time of the RoboFly envelope at 21 x 21 and 101 x 101 grid
//! points: the numeric pipeline alone (`grid::run`: trim, exact
//! linearization, ZOH, DARE, midpoint checks) and the whole `generate`
//! (pipeline + emission + formatting), on one thread and on all threads.
//!
//! Run: `cargo bench -p gainsched-codegen --bench generate`

use criterion::{criterion_group, criterion_main, Criterion};
use gainsched_codegen::generate::generate;
use gainsched_codegen::grid;
use gainsched_codegen::spec::Spec;
use std::hint::black_box;
use std::path::Path;

/// The shipped envelope spec with `n` evenly spaced breakpoints per axis.
fn envelope(n: usize) -> Spec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/robofly-envelope.toml");
    let text = std::fs::read_to_string(&path).expect("shipped spec");
    // the schedule only: the [mpc] section (last in the file) is benchmarked elsewhere
    let text = text.split("\n[mpc]").next().unwrap_or(&text).to_string();
    let axis = |lo: f64, hi: f64| {
        let v: Vec<String> = (0..n)
            .map(|i| format!("{:?}", lo + (hi - lo) * i as f64 / (n - 1) as f64))
            .collect();
        format!("breakpoints = [{}]", v.join(", "))
    };
    let mut out = String::new();
    let mut axis_no = 0;
    for line in text.lines() {
        if line.starts_with("breakpoints = ") {
            out.push_str(&if axis_no == 0 {
                axis(-0.5, 0.5)
            } else {
                axis(-30.0, 30.0)
            });
            axis_no += 1;
        } else {
            out.push_str(line);
        }
        out.push('\n');
    }
    Spec::parse(&path, &out).expect("valid spec")
}

fn one_thread<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool")
        .install(f)
}

fn bench(c: &mut Criterion) {
    let s21 = envelope(21);
    let s101 = envelope(101);
    let mut g = c.benchmark_group("generate");
    g.sample_size(20);
    g.bench_function("pipeline_21x21_1thread", |b| {
        b.iter(|| one_thread(|| black_box(grid::run(&s21).expect("grid"))))
    });
    g.bench_function("generate_21x21_1thread", |b| {
        b.iter(|| one_thread(|| black_box(generate(&s21).expect("generate"))))
    });
    g.bench_function("generate_21x21_all_threads", |b| {
        b.iter(|| black_box(generate(&s21).expect("generate")))
    });
    g.sample_size(10);
    g.bench_function("generate_101x101_all_threads", |b| {
        b.iter(|| black_box(generate(&s101).expect("generate")))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
