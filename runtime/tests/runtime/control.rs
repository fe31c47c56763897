//! `Schedule::control`: the law inside the limits, the projection outside,
//! the trim input for non-finite inputs, fallbacks and bad tables.

use gainsched_runtime::{
    lqr_law, CoupledBox, InputConstraints, Piece, Schedule, Status, FORMAT_VERSION,
};

use crate::support::{axis, brute_force_projection, leak, rel_violation, robofly, robofly_g, Rng};

/// A RoboFly-shaped schedule: 10 states, inputs `[A, dA, Vo]` in volts,
/// axes forward speed (m/s, 5 nodes) and pitch (rad, 4 nodes), gains of
/// realistic size, feasible trims around the hover amplitude.
pub fn robofly_schedule<T: Copy + 'static>(
    seed: u64,
    conv: impl Fn(f64) -> T,
) -> Schedule<T, 10, 3, 2, 10> {
    let mut rng = Rng(seed);
    let a0 = axis(&mut rng, 5, 0.0, 0.4);
    let a1 = axis(&mut rng, 4, -0.5, 0.5);
    let nodes = a0.len() * a1.len();
    let k: Vec<[[T; 10]; 3]> = (0..nodes)
        .map(|_| std::array::from_fn(|_| std::array::from_fn(|_| conv(rng.range(-60.0, 60.0)))))
        .collect();
    let x_trim: Vec<[T; 10]> = (0..nodes)
        .map(|_| std::array::from_fn(|_| conv(rng.range(-0.1, 0.1))))
        .collect();
    let u_trim: Vec<[T; 3]> = (0..nodes)
        .map(|_| {
            [
                conv(rng.range(120.0, 140.0)),
                conv(rng.range(-10.0, 10.0)),
                conv(rng.range(-10.0, 10.0)),
            ]
        })
        .collect();
    Schedule {
        format_version: FORMAT_VERSION,
        state_names: ["dx", "dy", "dz", "u", "v", "w", "phi", "theta", "p", "q"],
        input_names: ["A", "dA", "Vo"],
        axis_names: ["u", "theta"],
        axes: [
            leak(a0.into_iter().map(&conv).collect()),
            leak(a1.into_iter().map(&conv).collect()),
        ],
        k: leak(k),
        x_trim: leak(x_trim),
        u_trim: leak(u_trim),
        constraints: robofly(conv),
        coupled: None,
    }
}

fn lookup_f64(sch: &Schedule<f64, 10, 3, 2, 10>, s: &[f64; 2]) -> ([[f64; 10]; 3], [f64; 3]) {
    let (mut k, mut x, mut u) = ([[0.0; 10]; 3], [0.0; 10], [0.0; 3]);
    sch.lookup(s, &mut k, &mut x, &mut u);
    (k, u)
}

#[test]
fn control_is_the_law_inside_and_the_projection_outside() {
    let sch = robofly_schedule(41, |x| x);
    assert_eq!(sch.validate(), Ok(()));
    let (g, h) = robofly_g();
    let g: Vec<Vec<f64>> = g.iter().map(|r| r.to_vec()).collect();
    let mut rng = Rng(42);
    let (mut inside, mut limited) = (0, 0);
    for n in 0..2000 {
        let s = [rng.range(-0.1, 0.5), rng.range(-0.6, 0.6)];
        let size = if n % 2 == 0 { 0.05 } else { 2.0 };
        let x: [f64; 10] = std::array::from_fn(|_| rng.range(-size, size));
        let x_ref = [0.0; 10];
        let mut u = [0.0; 3];
        let st = sch.control(&s, &x, &x_ref, &mut u);
        let (k, ut) = lookup_f64(&sch, &s);
        let mut law = [0.0; 3];
        assert!(lqr_law(&k, &ut, &x, &x_ref, &mut law));
        let want = brute_force_projection(&g, &h, &law).expect("non-empty");
        let err = u
            .iter()
            .zip(&want)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(err <= 1e-8 * (1.0 + law.iter().fold(0.0f64, |m, x| m.max(x.abs()))));
        assert!(st.is_ok(), "{st:?}");
        assert!(!st.intersects(Status::INEXACT | Status::FALLBACK));
        if st.contains(Status::LIMITED) {
            limited += 1;
            assert!(rel_violation(&g, &h, &law) > 0.0);
        } else {
            inside += 1;
            assert_eq!(u, law, "inside the limits the law passes unchanged");
        }
        let out_of_grid = !(0.0..=0.4).contains(&s[0]) || !(-0.5..=0.5).contains(&s[1]);
        assert_eq!(st.intersects(Status::CLAMPED), out_of_grid);
    }
    assert!(
        inside > 500 && limited > 500,
        "inside {inside}, limited {limited}"
    );
}

#[test]
fn non_finite_inputs_give_the_trim_input() {
    let sch = robofly_schedule(43, |x| x as f32);
    let (mut k, mut xt, mut ut) = ([[0.0f32; 10]; 3], [0.0f32; 10], [0.0f32; 3]);
    let s = [0.13f32, -0.2];
    sch.lookup(&s, &mut k, &mut xt, &mut ut);
    let x = [0.01f32; 10];
    let mut u = [0.0f32; 3];
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut xb = x;
        xb[4] = bad;
        let st = sch.control(&s, &xb, &[0.0; 10], &mut u);
        assert_eq!(u, ut);
        assert_eq!(st, Status::NON_FINITE_STATE | Status::FALLBACK);
        assert!(!st.is_ok());
        let st = sch.control(&s, &x, &xb, &mut u);
        assert_eq!(u, ut);
        assert_eq!(st, Status::NON_FINITE_STATE | Status::FALLBACK);
        // a non-finite scheduling value: the trim at that axis' centre node
        let st = sch.control(&[bad, -0.2], &x, &[0.0; 10], &mut u);
        let centre = sch.axes[0][2];
        sch.lookup(&[centre, -0.2], &mut k, &mut xt, &mut ut);
        assert_eq!(u, ut);
        assert_eq!(st, Status::NON_FINITE_AXIS_0 | Status::FALLBACK);
        sch.lookup(&s, &mut k, &mut xt, &mut ut);
    }
    // a clamped point: the trim at the clamped point
    let mut xb = x;
    xb[0] = f32::NAN;
    let st = sch.control(&[9.0, -0.2], &xb, &[0.0; 10], &mut u);
    sch.lookup(&[sch.axes[0][4], -0.2], &mut k, &mut xt, &mut ut);
    assert_eq!(u, ut);
    assert_eq!(
        st,
        Status::CLAMPED_AXIS_0 | Status::NON_FINITE_STATE | Status::FALLBACK
    );
    // overflow of the law (finite inputs)
    let st = sch.control(&s, &[3e38; 10], &[-3e38; 10], &mut u);
    assert!(
        st.contains(Status::NON_FINITE_STATE | Status::FALLBACK),
        "{st:?}"
    );
    assert!(sch.constraints.is_feasible(&u));
}

#[test]
fn huge_finite_states_end_inside_the_limits() {
    let sch = robofly_schedule(44, |x| x as f32);
    let mut rng = Rng(45);
    for e in [1.0f64, 1e3, 1e6, 1e12, 1e20, 1e30, 1e36] {
        for _ in 0..50 {
            let x: [f32; 10] = std::array::from_fn(|_| (rng.range(-1.0, 1.0) * e) as f32);
            let mut u = [0.0f32; 3];
            let st = sch.control(&[0.2, 0.1], &x, &[0.0; 10], &mut u);
            assert!(u.iter().all(|v| v.is_finite()));
            assert!(sch.constraints.is_feasible(&u), "{st:?} {u:?}");
            assert!(!st.contains(Status::INVALID_TABLE));
            if e <= 1e6 {
                assert!(st.is_ok(), "x ~ {e:e}: {st:?}");
            }
        }
    }
}

#[test]
fn trims_on_the_boundary_and_infeasible_tables() {
    // node trims 1.0 (on the bound u <= 1) and 0.5
    let sch: Schedule<f64, 1, 1, 1, 2> = Schedule {
        format_version: FORMAT_VERSION,
        state_names: ["x"],
        input_names: ["u"],
        axis_names: ["s"],
        axes: [leak(vec![0.0, 1.0])],
        k: leak(vec![[[1.0]], [[1.0]]]),
        x_trim: leak(vec![[0.0], [0.0]]),
        u_trim: leak(vec![[1.0], [0.5]]),
        constraints: InputConstraints {
            g: [[1.0], [-1.0]],
            h: [1.0, 0.0],
        },
        coupled: None,
    };
    let mut u = [0.0];
    let st = sch.control(&[0.3], &[-5.0], &[0.0], &mut u);
    assert_eq!(st, Status::LIMITED);
    assert_eq!(u, [1.0]);
    let st = sch.control(&[0.3], &[f64::NAN], &[0.0], &mut u);
    assert_eq!(st, Status::NON_FINITE_STATE | Status::FALLBACK);
    assert!((u[0] - 0.85).abs() < 1e-15);

    // node trims that violate the constraints: INVALID_TABLE, never a panic
    let bad = Schedule {
        u_trim: leak(vec![[5.0], [6.0]]),
        ..sch
    };
    assert!(bad.validate().is_err());
    let st = bad.control(&[0.3], &[-5.0], &[0.0], &mut u);
    assert!(
        st.contains(Status::INVALID_TABLE | Status::FALLBACK),
        "{st:?}"
    );
    assert_eq!(u, [5.0], "the nearest node's trim");
    // bad lengths: zeros
    let short = Schedule {
        k: &sch.k[..1],
        ..sch
    };
    assert_eq!(
        short.control(&[0.3], &[0.0], &[0.0], &mut u),
        Status::INVALID_TABLE
    );
    assert_eq!(u, [0.0]);
}

#[test]
fn a_schedule_without_axes_is_the_plain_lqr_law() {
    let k = [[1.0f32, 2.0], [0.5, -1.0]];
    let sch: Schedule<f32, 2, 2, 0, 0> = Schedule {
        format_version: FORMAT_VERSION,
        state_names: ["a", "b"],
        input_names: ["u", "v"],
        axis_names: [],
        axes: [],
        k: leak(vec![k]),
        x_trim: leak(vec![[0.0; 2]]),
        u_trim: leak(vec![[10.0, 20.0]]),
        constraints: InputConstraints { g: [], h: [] },
        coupled: None,
    };
    let (mut u, mut w) = ([0.0; 2], [0.0; 2]);
    assert!(sch
        .control(&[], &[1.0, 1.0], &[0.0, 0.5], &mut u)
        .is_empty());
    assert!(lqr_law(&k, &[10.0, 20.0], &[1.0, 1.0], &[0.0, 0.5], &mut w));
    assert_eq!(u, w);
    assert_eq!(u, [8.0, 20.0]);
}

#[test]
fn status_debug_names_the_flags() {
    assert_eq!(format!("{:?}", Status::EMPTY), "Status(EMPTY)");
    assert_eq!(
        format!("{:?}", Status::CLAMPED_AXIS_1 | Status::LIMITED),
        "Status(CLAMPED_AXIS_1 | LIMITED)"
    );
}

/// The RoboFly envelope's six rows (`A ± dA ± Vo <= 250`, `A >= 0`,
/// `A <= 250`) and the same set in closed form: `A + |dA| + |Vo| <= 250`,
/// `A >= 0`, with the pieces of the `CoupledBox` module formulas (unit
/// weights, `k_F = -250`, `w_F = 1 / |F|`).
fn envelope_limits<T: Copy>(
    conv: impl Fn(f64) -> T,
) -> (InputConstraints<T, 3, 6>, CoupledBox<'static, T, 3>) {
    let (g, h) = robofly_g();
    let limits = InputConstraints {
        g: std::array::from_fn(|i| std::array::from_fn(|j| conv(g[i][j]))),
        h: std::array::from_fn(|i| conv(h[i])),
    };
    let pieces: Vec<Piece<T>> = (1u32..8)
        .map(|mask| Piece {
            mask,
            constant: conv(-250.0),
            inv_weight: conv(1.0 / f64::from(mask.count_ones())),
        })
        .collect();
    let closed = CoupledBox {
        reflected: [false, true, true],
        centre: [conv(0.0); 3],
        lower: [conv(0.0); 3],
        weight: [conv(1.0); 3],
        pieces: leak(pieces),
    };
    (limits, closed)
}

/// `Schedule::control` with the closed form: the same answers as the
/// active-set projection (reference: the brute-force enumeration of active
/// sets), inside and outside the limits, in f64 and f32.
#[test]
fn the_closed_form_projection_gives_the_exact_projection() {
    let (g, h) = robofly_g();
    let g: Vec<Vec<f64>> = g[..6].iter().map(|r| r.to_vec()).collect();
    let h = &h[..6];
    // the RoboFly-shaped schedule with the envelope's six rows instead of ten
    fn with_rows<T: Copy + 'static>(
        b: Schedule<T, 10, 3, 2, 10>,
        constraints: InputConstraints<T, 3, 6>,
        coupled: Option<CoupledBox<'static, T, 3>>,
    ) -> Schedule<T, 10, 3, 2, 6> {
        Schedule {
            format_version: b.format_version,
            state_names: b.state_names,
            input_names: b.input_names,
            axis_names: b.axis_names,
            axes: b.axes,
            k: b.k,
            x_trim: b.x_trim,
            u_trim: b.u_trim,
            constraints,
            coupled,
        }
    }
    let (limits, closed) = envelope_limits(|x| x);
    let exact = with_rows(robofly_schedule(51, |x| x), limits, None);
    let fast = with_rows(robofly_schedule(51, |x| x), limits, Some(closed));
    let (limits32, closed32) = envelope_limits(|x| x as f32);
    let fast32 = with_rows(robofly_schedule(51, |x| x as f32), limits32, Some(closed32));
    let mut rng = Rng(52);
    let (mut inside, mut limited) = (0, 0);
    for n in 0..3000 {
        let s = [rng.range(-0.1, 0.5), rng.range(-0.6, 0.6)];
        let size = [0.05, 2.0, 20.0][n % 3];
        let x: [f64; 10] = std::array::from_fn(|_| rng.range(-size, size));
        let (mut u, mut u_exact) = ([0.0; 3], [0.0; 3]);
        let st = fast.control(&s, &x, &[0.0; 10], &mut u);
        let st_exact = exact.control(&s, &x, &[0.0; 10], &mut u_exact);
        assert_eq!(st, st_exact, "x {x:?}");
        let (mut k, mut xt, mut ut) = ([[0.0; 10]; 3], [0.0; 10], [0.0; 3]);
        fast.lookup(&s, &mut k, &mut xt, &mut ut);
        let mut law = [0.0; 3];
        assert!(lqr_law(&k, &ut, &x, &[0.0; 10], &mut law));
        let want = brute_force_projection(&g, h, &law).expect("non-empty");
        let scale = 1.0 + law.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in u.iter().zip(&want) {
            assert!((a - b).abs() <= 1e-9 * scale, "{u:?} against {want:?}");
        }
        assert!(fast.constraints.is_feasible(&u));
        if st.contains(Status::LIMITED) {
            limited += 1;
            // the closed form's answer itself, not the fallback's
            let mut w = [0.0; 3];
            assert!(closed.project(&law, &mut w));
            assert_eq!(u, w, "the closed-form path answered");
        } else {
            inside += 1;
            assert_eq!(u, law, "inside the limits the law passes unchanged");
        }
        // f32: feasible, and the f64 projection to f32 rounding of 250 V
        let x32 = x.map(|v| v as f32);
        let s32 = s.map(|v| v as f32);
        let mut u32 = [0.0f32; 3];
        let st32 = fast32.control(&s32, &x32, &[0.0; 10], &mut u32);
        assert!(
            st32.is_ok() && fast32.constraints.is_feasible(&u32),
            "{st32:?}"
        );
        let (k32, ut32) = {
            let (mut k, mut xt, mut ut) = ([[0.0f32; 10]; 3], [0.0f32; 10], [0.0f32; 3]);
            fast32.lookup(&s32, &mut k, &mut xt, &mut ut);
            (k, ut)
        };
        let mut law32 = [0.0f32; 3];
        assert!(lqr_law(&k32, &ut32, &x32, &[0.0; 10], &mut law32));
        let law32: Vec<f64> = law32.iter().map(|v| f64::from(*v)).collect();
        let want32 = brute_force_projection(&g, h, &law32).expect("non-empty");
        let scale32 = 1.0 + law32.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in u32.iter().zip(&want32) {
            assert!(
                (f64::from(*a) - b).abs() <= 1e-5 * scale32,
                "{u32:?} against {want32:?}"
            );
        }
    }
    assert!(
        inside > 500 && limited > 1000,
        "inside {inside}, limited {limited}"
    );
}
