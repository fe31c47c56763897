//! `Schedule::lookup`: exact nodes, the multilinear formula between them,
//! clamping, non-finite scheduling values, node order, bad tables.

use gainsched_runtime::{InputConstraints, Schedule, ScheduleError, Status, FORMAT_VERSION};

use crate::support::{all_nodes, axis, leak, multilinear, node_index, Rng};

/// A schedule whose entry `e` at node `idx` is `value(idx, e)`.
fn schedule<const NS: usize>(
    axes: &[Vec<f64>; NS],
    value: impl Fn(&[usize], usize) -> f64,
) -> Schedule<f64, 2, 2, NS, 0> {
    let lens: Vec<usize> = axes.iter().map(Vec::len).collect();
    let nodes = all_nodes(&lens);
    let (mut k, mut xt, mut ut) = (vec![], vec![], vec![]);
    for idx in &nodes {
        let e = |i| value(idx, i);
        k.push([[e(0), e(1)], [e(2), e(3)]]);
        xt.push([e(4), e(5)]);
        ut.push([e(6), e(7)]);
    }
    Schedule {
        format_version: FORMAT_VERSION,
        state_names: ["x0", "x1"],
        input_names: ["u0", "u1"],
        axis_names: ["s"; NS],
        axes: std::array::from_fn(|j| leak(axes[j].clone())),
        k: leak(k),
        x_trim: leak(xt),
        u_trim: leak(ut),
        constraints: InputConstraints { g: [], h: [] },
        coupled: None,
    }
}

/// The 8 looked-up entries in the order of `schedule`'s `value`.
fn lookup<const NS: usize>(sch: &Schedule<f64, 2, 2, NS, 0>, s: &[f64; NS]) -> ([f64; 8], Status) {
    let mut k = [[0.0; 2]; 2];
    let mut x = [0.0; 2];
    let mut u = [0.0; 2];
    let st = sch.lookup(s, &mut k, &mut x, &mut u);
    (
        [k[0][0], k[0][1], k[1][0], k[1][1], x[0], x[1], u[0], u[1]],
        st,
    )
}

/// Pseudo-random node data that includes signed zeros and mixed signs.
fn noisy(idx: &[usize], e: usize) -> f64 {
    let mut h = 0x51_7cc1_b727_220a_u64 ^ (e as u64);
    for &i in idx {
        h = h
            .wrapping_mul(0x9e37_79b9_7f4a_7c15)
            .wrapping_add(i as u64 + 1);
    }
    match h % 7 {
        0 => -0.0,
        1 => 0.0,
        r => ((h >> 8) % 10_000) as f64 * 0.013 - 60.0 + r as f64 * 1e-3,
    }
}

/// Non-uniform 1-D, 2-D and 3-D grids.
type Grids = ([Vec<f64>; 1], [Vec<f64>; 2], [Vec<f64>; 3]);

fn grids(rng: &mut Rng) -> Grids {
    (
        [axis(rng, 6, -1.0, 2.0)],
        [axis(rng, 5, 0.0, 0.4), axis(rng, 4, -0.5, 0.5)],
        [
            axis(rng, 3, 0.0, 1.0),
            axis(rng, 4, -2.0, 3.0),
            axis(rng, 2, 10.0, 11.0),
        ],
    )
}

fn check_nodes_exact<const NS: usize>(axes: &[Vec<f64>; NS]) {
    let sch = schedule(axes, noisy);
    let lens: Vec<usize> = axes.iter().map(Vec::len).collect();
    for idx in all_nodes(&lens) {
        let s: [f64; NS] = std::array::from_fn(|j| axes[j][idx[j]]);
        let (got, st) = lookup(&sch, &s);
        assert!(st.is_empty(), "{st:?} at node {idx:?}");
        for (e, g) in got.iter().enumerate() {
            let want = noisy(&idx, e);
            assert_eq!(
                g.to_bits(),
                want.to_bits(),
                "node {idx:?} entry {e}: {g} vs {want}"
            );
        }
    }
}

#[test]
fn nodes_are_reproduced_bit_for_bit_in_1d_2d_3d() {
    let mut rng = Rng(1);
    let (a1, a2, a3) = grids(&mut rng);
    check_nodes_exact(&a1);
    check_nodes_exact(&a2);
    check_nodes_exact(&a3);
}

#[test]
fn nodes_are_exact_in_f32_too() {
    let b: &'static [f32] = leak(vec![0.0, 0.1, 0.25, 0.4]);
    let vals: Vec<[f32; 1]> = vec![[1.1], [-0.0], [3.3e-3], [7.0]];
    let k: Vec<[[f32; 1]; 1]> = vals.iter().map(|v| [*v]).collect();
    let sch: Schedule<f32, 1, 1, 1, 0> = Schedule {
        format_version: FORMAT_VERSION,
        state_names: ["x"],
        input_names: ["u"],
        axis_names: ["s"],
        axes: [b],
        k: leak(k),
        x_trim: leak(vals.clone()),
        u_trim: leak(vals.clone()),
        constraints: InputConstraints { g: [], h: [] },
        coupled: None,
    };
    for (i, s) in b.iter().enumerate() {
        let (mut k, mut x, mut u) = ([[0.0f32]], [0.0f32], [0.0f32]);
        assert!(sch.lookup(&[*s], &mut k, &mut x, &mut u).is_empty());
        for got in [k[0][0], x[0], u[0]] {
            assert_eq!(got.to_bits(), vals[i][0].to_bits());
        }
    }
}

fn check_between<const NS: usize>(axes: &[Vec<f64>; NS], rng: &mut Rng) {
    let sch = schedule(axes, noisy);
    let views: Vec<&[f64]> = axes.iter().map(Vec::as_slice).collect();
    for _ in 0..300 {
        let s: [f64; NS] = std::array::from_fn(|j| {
            let b = &axes[j];
            rng.range(b[0], b[b.len() - 1])
        });
        let (got, st) = lookup(&sch, &s);
        assert!(st.is_empty());
        for (e, g) in got.iter().enumerate() {
            let want = multilinear(&views, &s, |idx| noisy(idx, e));
            assert!(
                (g - want).abs() <= 1e-12 * (1.0 + want.abs()),
                "s {s:?} entry {e}: {g} vs {want}"
            );
        }
    }
}

#[test]
fn between_nodes_the_multilinear_formula_holds_in_1d_2d_3d() {
    let mut rng = Rng(2);
    let (a1, a2, a3) = grids(&mut rng);
    check_between(&a1, &mut rng);
    check_between(&a2, &mut rng);
    check_between(&a3, &mut rng);
}

#[test]
fn multilinear_functions_are_reproduced_exactly_up_to_rounding() {
    // f(s) = prod_j (a_j + b_j s_j) is multilinear, so interpolating its
    // node values must give f itself anywhere inside the grid.
    let mut rng = Rng(3);
    let (_, _, a3) = grids(&mut rng);
    let coef = |e: usize, j: usize| {
        (
            1.0 + e as f64 * 0.5 - j as f64,
            0.3 * j as f64 - 0.7 + e as f64 * 0.1,
        )
    };
    let f = |e: usize, s: &[f64]| {
        (0..3)
            .map(|j| coef(e, j).0 + coef(e, j).1 * s[j])
            .product::<f64>()
    };
    let a = a3.clone();
    let sch = schedule(&a3, |idx, e| {
        let s: Vec<f64> = (0..3).map(|j| a[j][idx[j]]).collect();
        f(e, &s)
    });
    for _ in 0..300 {
        let s: [f64; 3] = std::array::from_fn(|j| rng.range(a3[j][0], a3[j][a3[j].len() - 1]));
        let (got, _) = lookup(&sch, &s);
        for (e, g) in got.iter().enumerate() {
            let want = f(e, &s);
            assert!(
                (g - want).abs() <= 1e-12 * (1.0 + want.abs()),
                "entry {e}: {g} vs {want}"
            );
        }
    }
}

#[test]
fn node_order_is_row_major_with_the_last_axis_fastest() {
    let axes = [
        vec![0.0, 1.0, 2.0],
        vec![0.0, 1.0],
        vec![0.0, 1.0, 2.0, 3.0],
    ];
    let sch = schedule(&axes, |idx, _| (idx[0] * 100 + idx[1] * 10 + idx[2]) as f64);
    // stored order: the table entry at position n is the node node_index(n)
    for (n, u) in sch.u_trim.iter().enumerate() {
        let code = u[0] as usize;
        let idx = [code / 100, (code / 10) % 10, code % 10];
        assert_eq!(node_index(&[3, 2, 4], &idx), n);
    }
    assert_eq!(sch.u_trim[1][0], 1.0, "second entry moves the last axis");
    assert_eq!(
        sch.u_trim[4][0], 10.0,
        "after 4 entries the middle axis moves"
    );
    let (got, _) = lookup(&sch, &[2.0, 1.0, 3.0]);
    assert_eq!(got[6], 213.0);
}

#[test]
fn outside_the_grid_each_axis_clamps_and_sets_its_bit() {
    let mut rng = Rng(4);
    let (_, _, a3) = grids(&mut rng);
    let sch = schedule(&a3, noisy);
    let lo: Vec<f64> = a3.iter().map(|b| b[0]).collect();
    let hi: Vec<f64> = a3.iter().map(|b| b[b.len() - 1]).collect();
    for _ in 0..200 {
        let s: [f64; 3] = std::array::from_fn(|j| rng.range(lo[j] - 2.0, hi[j] + 2.0));
        let clamped: [f64; 3] = std::array::from_fn(|j| s[j].clamp(lo[j], hi[j]));
        let mut want_status = Status::EMPTY;
        for j in 0..3 {
            if s[j] != clamped[j] {
                want_status |= Status::clamped_axis(j);
            }
        }
        let (got, st) = lookup(&sch, &s);
        let (want, st_in) = lookup(&sch, &clamped);
        assert!(st_in.is_empty());
        assert_eq!(st, want_status, "s {s:?}");
        assert_eq!(got, want, "clamping must equal evaluating at the edge");
        assert_eq!(st.contains(Status::CLAMPED), want_status == Status::CLAMPED);
    }
    // on the edge itself: no clamp bit
    let (_, st) = lookup(&sch, &[hi[0], lo[1], hi[2]]);
    assert!(st.is_empty());
}

#[test]
fn an_axis_with_one_breakpoint_is_constant_and_never_clamps() {
    let axes = [vec![0.0, 1.0], vec![5.0]];
    let sch = schedule(&axes, noisy);
    let (a, st_a) = lookup(&sch, &[0.25, -100.0]);
    let (b, st_b) = lookup(&sch, &[0.25, 5.0]);
    let (c, _) = lookup(&sch, &[0.25, 1e30]);
    assert_eq!(a, b);
    assert_eq!(a, c);
    assert!(st_a.is_empty() && st_b.is_empty());
}

#[test]
fn non_finite_scheduling_values_use_the_axis_centre_node() {
    let mut rng = Rng(5);
    let (_, a2, _) = grids(&mut rng); // lengths 5 and 4: centres are indices 2 and 1
    let sch = schedule(&a2, noisy);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let (got, st) = lookup(&sch, &[bad, 0.1]);
        let (want, _) = lookup(&sch, &[a2[0][2], 0.1]);
        assert_eq!(got, want);
        assert_eq!(st, Status::NON_FINITE_AXIS_0);
        let (got, st) = lookup(&sch, &[0.3, bad]);
        let (want, _) = lookup(&sch, &[0.3, a2[1][1]]);
        assert_eq!(got, want);
        assert_eq!(st, Status::NON_FINITE_AXIS_1);
        let (got, st) = lookup(&sch, &[bad, bad]);
        for (e, g) in got.iter().enumerate() {
            assert_eq!(g.to_bits(), noisy(&[2, 1], e).to_bits());
        }
        assert_eq!(st, Status::NON_FINITE_AXIS_0 | Status::NON_FINITE_AXIS_1);
        assert!(Status::NON_FINITE_SCHEDULE.contains(st));
        assert!(!st.is_ok());
    }
    // a NaN on one axis and a clamp on the other are both reported
    let (_, st) = lookup(&sch, &[f64::NAN, 99.0]);
    assert_eq!(st, Status::NON_FINITE_AXIS_0 | Status::CLAMPED_AXIS_1);
}

#[test]
fn inconsistent_tables_give_zeros_and_invalid_table() {
    let axes = [vec![0.0, 1.0, 2.0]];
    let good = schedule(&axes, noisy);
    assert!(good.layout_ok());
    assert_eq!(good.node_count(), Some(3));
    assert_eq!(good.validate(), Ok(()));

    let short = Schedule {
        k: &good.k[..2],
        ..good
    };
    assert!(!short.layout_ok());
    let (got, st) = lookup(&short, &[0.5]);
    assert_eq!(st, Status::INVALID_TABLE);
    assert_eq!(got, [0.0; 8]);
    assert_eq!(
        short.validate(),
        Err(ScheduleError::TableLength {
            table: "k",
            expected: 3,
            found: 2
        })
    );

    let old = Schedule {
        format_version: FORMAT_VERSION + 1,
        ..good
    };
    assert_eq!(lookup(&old, &[0.5]).1, Status::INVALID_TABLE);
    assert!(matches!(
        old.validate(),
        Err(ScheduleError::FormatVersion { .. })
    ));

    let empty = Schedule {
        axes: [&[][..]],
        ..good
    };
    assert_eq!(empty.node_count(), None);
    assert_eq!(lookup(&empty, &[0.5]).1, Status::INVALID_TABLE);
    assert_eq!(empty.validate(), Err(ScheduleError::EmptyAxis { axis: 0 }));

    let unsorted = Schedule {
        axes: [leak(vec![0.0, 2.0, 1.0])],
        ..good
    };
    assert_eq!(
        unsorted.validate(),
        Err(ScheduleError::AxisNotIncreasing { axis: 0, index: 2 })
    );
    let _ = lookup(&unsorted, &[1.5]); // defined, no panic

    let nan_k = Schedule {
        k: leak(vec![
            [[0.0; 2]; 2],
            [[f64::NAN, 0.0], [0.0; 2]],
            [[0.0; 2]; 2],
        ]),
        ..good
    };
    assert_eq!(
        nan_k.validate(),
        Err(ScheduleError::NonFinite {
            table: "k",
            node: 1
        })
    );
    assert!(format!(
        "{}",
        ScheduleError::NonFinite {
            table: "k",
            node: 1
        }
    )
    .contains("node 1"));
}

// Generated code checks its layout at compile time.
static AXIS: [f32; 3] = [0.0, 0.2, 0.4];
static K: [[[f32; 2]; 1]; 3] = [[[1.0, 2.0]], [[1.5, 2.5]], [[2.0, 3.0]]];
static X_TRIM: [[f32; 2]; 3] = [[0.0; 2]; 3];
static U_TRIM: [[f32; 1]; 3] = [[1.0], [1.2], [1.4]];
static STATIC_SCHEDULE: Schedule<f32, 2, 1, 1, 2> = Schedule {
    format_version: FORMAT_VERSION,
    state_names: ["x", "v"],
    input_names: ["f"],
    axis_names: ["speed"],
    axes: [&AXIS],
    k: &K,
    x_trim: &X_TRIM,
    u_trim: &U_TRIM,
    constraints: InputConstraints {
        g: [[1.0], [-1.0]],
        h: [2.0, 0.0],
    },
    coupled: None,
};
const _: () = assert!(STATIC_SCHEDULE.layout_ok());

#[test]
fn a_static_struct_literal_schedule_works() {
    assert_eq!(STATIC_SCHEDULE.validate(), Ok(()));
    let mut u = [0.0f32];
    let st = STATIC_SCHEDULE.control(&[0.2], &[0.0, 0.0], &[0.0, 0.0], &mut u);
    assert!(st.is_empty());
    assert_eq!(u, [1.2]);
    let st = STATIC_SCHEDULE.control(&[0.2], &[-10.0, 0.0], &[0.0, 0.0], &mut u);
    assert_eq!(st, Status::LIMITED);
    assert_eq!(u, [2.0]);
}
