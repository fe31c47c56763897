//! One control step on the host with the shipped RoboFly envelope tables
//! (9 x 9 grid, 10 states, 3 inputs, 6 constraint rows).
//!
//! Run: `cargo bench -p gainsched-runtime --bench step`
//!
//! FLOPs per step inside the limits (counted from the code): bilinear
//! weights 8; interpolation of K, x_trim, u_trim (43 values x 4 corners,
//! 4 multiplies + 3 adds each) 301; the law (10 subtractions, 30 multiplies,
//! 30 adds, 3 subtractions) 73; the feasibility test of the result (6 rows x
//! 3 multiply-adds + compare) 42: about 420. A saturated step adds the
//! active-set projection.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

#[allow(dead_code)]
mod envelope {
    include!("../../schedules/robofly_envelope.rs");
}

fn bench(c: &mut Criterion) {
    let sched = &envelope::SCHEDULE;
    let mut g = c.benchmark_group("runtime");
    let x_ref = [0.0f32; 10];
    // 3 cm off at 0.2 m/s, 10 deg: interpolated, limits inactive
    let mut x = [0.0f32; 10];
    x[0] = 0.03;
    x[3] = 0.2;
    x[7] = 10f32.to_radians();
    let mut u = [0.0f32; 3];
    g.bench_function("control_step_inside_limits", |b| {
        b.iter(|| {
            let s = [black_box(x[3]), black_box(x[7])];
            black_box(sched.control(&s, black_box(&x), &x_ref, &mut u))
        })
    });
    // a 100 rad/s roll-rate error: |dA| alone would exceed the 121 V of
    // torque authority, so the projection is active
    let mut xs = x;
    xs[8] = 100.0;
    let st = sched.control(&[xs[3], xs[7]], &xs, &x_ref, &mut u);
    assert!(st.contains(gainsched_runtime::Status::LIMITED), "{st:?}");
    g.bench_function("control_step_saturated", |b| {
        b.iter(|| {
            let s = [black_box(xs[3]), black_box(xs[7])];
            black_box(sched.control(&s, black_box(&xs), &x_ref, &mut u))
        })
    });
    let (mut k, mut xt, mut ut) = ([[0.0f32; 10]; 3], [0.0f32; 10], [0.0f32; 3]);
    g.bench_function("lookup_only", |b| {
        b.iter(|| {
            let s = [black_box(0.2f32), black_box(0.17f32)];
            black_box(sched.lookup(&s, &mut k, &mut xt, &mut ut))
        })
    });
    // The MPC (MPC_HORIZON move blocks, MPC_NV variables, MPC_NR rows),
    // cold: a 1 cm offset (no limit active) and the firmware's
    // `saturate-high` state (w = -150 m/s, phi = 2 rad). Between solves
    // (every MPC_EVERY ticks) the firmware runs `apply`: the LQR plus the
    // plan's first correction.
    let mpc = &envelope::MPC;
    let x_ref = envelope::MPC_X_TRIM;
    for (name, dx) in [
        ("mpc_cold_inside", [(1, 0.01)]),
        ("mpc_cold_saturated", [(5, -150.0)]),
    ] {
        let mut xm = envelope::MPC_X_TRIM;
        for (i, d) in dx {
            xm[i] += d;
        }
        if name.ends_with("saturated") {
            xm[6] = 2.0;
        }
        let mut ws = envelope::MpcWorkspace::new();
        let r = mpc.solve(&xm, &x_ref, &mut ws, &mut u);
        assert!(
            !r.status.contains(gainsched_runtime::Status::INVALID_TABLE),
            "{r:?}"
        );
        g.bench_function(name, |b| {
            b.iter(|| {
                ws.reset();
                black_box(mpc.solve(black_box(&xm), &x_ref, &mut ws, &mut u))
            })
        });
        if name.ends_with("inside") {
            mpc.solve(&xm, &x_ref, &mut ws, &mut u);
            g.bench_function("mpc_apply_inside", |b| {
                b.iter(|| black_box(mpc.apply(black_box(&xm), &x_ref, &mut ws, &mut u)))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
