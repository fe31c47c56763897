//! Criterion benchmark of [`riccati::solve`] (group `riccati`).
//!
//! By default it times four problems:
//!
//! * `robofly_care`: the RoboFly hover CARE (n = 10, m = 3) with the paper's
//!   weights, linearized at the hover trim;
//! * `robofly_dare_1000hz`: the same after zero-order hold at 1000 Hz;
//! * `random_care_n30_m6` and `random_dare_n30_m6`: seeded random
//!   stabilizable problems with n = 30 states and m = 6 inputs.
//!
//! If `GAINSCHED_BENCH_DIR` is set, it instead times every `*.json` / `*.toml`
//! problem file in that directory (the `gainsched lqr FILE` format, read with
//! [`LqrFile::read`]), in file-name order, each named by its file stem. That is
//! how `tests/python/bench_vs_scipy.py` times the very matrices it hands to
//! SciPy. Results land in `target/criterion/riccati/<name>/new/estimates.json`.

use criterion::{criterion_group, criterion_main, Criterion};
use faer::Mat;
use gainsched_codegen::design::lqr::design_at;
use gainsched_codegen::design::riccati::{self, RiccatiProblem};
use gainsched_codegen::design::TimeDomain;
use gainsched_codegen::model::Robofly;
use std::hint::black_box;
use std::path::PathBuf;

// The CLI's `gainsched lqr FILE` format, read by the same code as the CLI.
#[path = "../cli/src/lqr_file.rs"]
mod lqr_file;
use lqr_file::LqrFile;

/// One benchmark case: a name and an owned problem.
struct Case {
    name: String,
    kind: TimeDomain,
    a: Mat<f64>,
    b: Mat<f64>,
    q: Mat<f64>,
    r: Mat<f64>,
    s: Option<Mat<f64>>,
}

impl Case {
    fn problem(&self) -> RiccatiProblem<'_> {
        RiccatiProblem {
            domain: self.kind,
            a: self.a.as_ref(),
            b: self.b.as_ref(),
            q: self.q.as_ref(),
            r: self.r.as_ref(),
            s: self.s.as_ref().map(|s| s.as_ref()),
        }
    }
}

/// The RoboFly hover problem, continuous (`rate_hz = None`) or after ZOH.
fn robofly(name: &str, rate_hz: Option<f64>) -> Case {
    let (q, r) = (Robofly::paper_q(), Robofly::paper_r());
    let d = design_at(
        &Robofly::default(),
        &Robofly::hover_trim_spec(),
        "hover",
        &q,
        &r,
        rate_hz,
    )
    .expect("RoboFly hover design");
    Case {
        name: name.to_string(),
        kind: if rate_hz.is_some() {
            TimeDomain::Discrete
        } else {
            TimeDomain::Continuous
        },
        a: d.design_a,
        b: d.design_b,
        q,
        r,
        s: None,
    }
}

/// SplitMix64 with Box-Muller normals: a fixed, dependency-free stream.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `(0, 1]`.
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    fn matrix(&mut self, rows: usize, cols: usize, scale: f64) -> Mat<f64> {
        Mat::from_fn(rows, cols, |_, _| scale * self.normal())
    }
}

/// `M M' / cols + shift I`: symmetric positive definite for `shift > 0`.
fn gram_plus(m: &Mat<f64>, shift: f64) -> Mat<f64> {
    let k = m.ncols() as f64;
    let g = m * m.transpose();
    Mat::from_fn(m.nrows(), m.nrows(), |i, j| {
        g[(i, j)] / k + if i == j { shift } else { 0.0 }
    })
}

/// A seeded random problem with some open-loop unstable modes: `A` has its
/// spectrum roughly in the disk of radius 1 around `0.2` (continuous) or of
/// radius 1.1 around 0 (discrete); `B` is dense, so `(A, B)` is controllable.
fn random(name: &str, kind: TimeDomain, n: usize, m: usize, seed: u64) -> Case {
    let mut rng = Rng(seed);
    let sn = 1.0 / (n as f64).sqrt();
    let mut a = match kind {
        TimeDomain::Continuous => rng.matrix(n, n, sn),
        TimeDomain::Discrete => rng.matrix(n, n, 1.1 * sn),
    };
    if kind == TimeDomain::Continuous {
        for i in 0..n {
            a[(i, i)] += 0.2;
        }
    }
    let b = rng.matrix(n, m, 1.0);
    let q = gram_plus(&rng.matrix(n, n, 1.0), 0.1);
    let r = gram_plus(&rng.matrix(m, m, 1.0), 0.5);
    Case {
        name: name.to_string(),
        kind,
        a,
        b,
        q,
        r,
        s: None,
    }
}

fn default_cases() -> Vec<Case> {
    vec![
        robofly("robofly_care", None),
        robofly("robofly_dare_1000hz", Some(1000.0)),
        random(
            "random_care_n30_m6",
            TimeDomain::Continuous,
            30,
            6,
            0x5eed_0030,
        ),
        random(
            "random_dare_n30_m6",
            TimeDomain::Discrete,
            30,
            6,
            0x5eed_0031,
        ),
    ]
}

fn cases_from_dir(dir: &str) -> Vec<Case> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("GAINSCHED_BENCH_DIR={dir}: {e}"))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|p| {
            matches!(
                p.extension().and_then(|e| e.to_str()),
                Some("json" | "toml")
            )
        })
        .collect();
    paths.sort();
    assert!(
        !paths.is_empty(),
        "GAINSCHED_BENCH_DIR={dir} holds no .json or .toml problem file"
    );
    paths
        .iter()
        .map(|p| {
            let f = LqrFile::read(p).unwrap_or_else(|e| panic!("{e}"));
            Case {
                name: p.file_stem().unwrap().to_string_lossy().into_owned(),
                kind: f.kind,
                a: f.a,
                b: f.b,
                q: f.q,
                r: f.r,
                s: f.s,
            }
        })
        .collect()
}

fn bench_riccati(c: &mut Criterion) {
    let cases = match std::env::var("GAINSCHED_BENCH_DIR") {
        Ok(dir) if !dir.is_empty() => cases_from_dir(&dir),
        _ => default_cases(),
    };
    let mut group = c.benchmark_group("riccati");
    for case in &cases {
        let problem = case.problem();
        // Fail loudly before timing rather than benchmark an error path.
        let sol = riccati::solve(&problem).unwrap_or_else(|e| panic!("{}: {e}", case.name));
        eprintln!(
            "{}: n = {}, m = {}, relative residual {:.3e}, {} doubling steps, {} refinements",
            case.name,
            case.a.nrows(),
            case.b.ncols(),
            sol.residual,
            sol.iterations,
            sol.refinements
        );
        group.bench_function(case.name.as_str(), |bch| {
            bch.iter(|| riccati::solve(black_box(&problem)).expect("solve"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_riccati);
criterion_main!(benches);
