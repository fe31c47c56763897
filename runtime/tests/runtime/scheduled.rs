//! `ScheduledMpc`: the MPC over tables interpolated on a grid, against the
//! single-point `Mpc` over tables the test blends itself, on the shipped
//! RoboFly MPC's tables; and `interpolate` against `Schedule::lookup`.

use gainsched_runtime::{
    interpolate, InputConstraints, Law, Mpc, MpcSolve, ScheduledMpc, Status, Varies,
};

use crate::support::{leak, Rng};

#[allow(dead_code)]
mod envelope {
    include!("../../../schedules/robofly_envelope.rs");
}

use envelope::{MpcWorkspace, NC, NU, NX};

type Sched = ScheduledMpc<'static, f32, NU, NC, 1>;

/// Every table the scheduled MPC can store per node.
const ALL: Varies = Varies(0b111_1111);

/// The varying tables of `m`, in `Varies` order.
fn tables(m: &Mpc<'_, f32, NU, NC>) -> [Vec<f32>; 7] {
    [
        m.input_scale.to_vec(),
        m.row_scale.to_vec(),
        m.penalty.to_vec(),
        m.signal_gain.to_vec(),
        m.signal_state.to_vec(),
        m.kkt_inverse.to_vec(),
        m.hessian_factor.to_vec(),
    ]
}

/// The shipped MPC's tables with the signal-state table `T` scaled by
/// `1 + eps` and the Hessian factor by `1 - eps` (another valid problem).
fn perturbed(eps: f32) -> [Vec<f32>; 7] {
    let mut t = tables(&envelope::MPC);
    t[4].iter_mut().for_each(|v| *v *= 1.0 + eps);
    t[6].iter_mut().for_each(|v| *v *= 1.0 - eps);
    t
}

/// A one-axis scheduled MPC over `nodes` (at breakpoints `axis`), storing
/// the tables `varies` names per node and the shipped MPC's otherwise.
fn scheduled(axis: &[f32], nodes: &[[Vec<f32>; 7]], varies: Varies) -> Sched {
    let mut shared = envelope::MPC;
    let empty: &'static [f32] = &[];
    let data: Vec<f32> = nodes
        .iter()
        .flat_map(|n| {
            (0..7)
                .filter(|i| varies.has(*i))
                .flat_map(|i| n[i].clone())
                .collect::<Vec<_>>()
        })
        .collect();
    for i in 0..7 {
        if varies.has(i) {
            let f = match i {
                0 => &mut shared.input_scale,
                1 => &mut shared.row_scale,
                2 => &mut shared.penalty,
                3 => &mut shared.signal_gain,
                4 => &mut shared.signal_state,
                5 => &mut shared.kkt_inverse,
                _ => &mut shared.hessian_factor,
            };
            *f = empty;
        }
    }
    ScheduledMpc {
        format_version: gainsched_runtime::FORMAT_VERSION,
        axes: [leak(axis.to_vec())],
        varies,
        nodes: leak(data),
        shared,
    }
}

/// The shipped MPC with its own law: gain, trims and the slacks `h - G
/// u_trim` computed as the scheduled MPC computes them.
fn reference(t: &[Vec<f32>; 7]) -> Mpc<'static, f32, NU, NC> {
    let mut m = envelope::MPC;
    for (i, s) in m.input_slack.iter_mut().enumerate().take(m.input_rows) {
        let mut b = m.constraints.h[i];
        for (g, u) in m.constraints.g[i].iter().zip(m.u_trim.iter()) {
            b -= *g * *u;
        }
        *s = b;
    }
    m.input_scale = leak(t[0].clone());
    m.row_scale = leak(t[1].clone());
    m.penalty = leak(t[2].clone());
    m.signal_gain = leak(t[3].clone());
    m.signal_state = leak(t[4].clone());
    m.kkt_inverse = leak(t[5].clone());
    m.hessian_factor = leak(t[6].clone());
    m
}

fn law() -> Law<'static, f32, NU> {
    Law {
        gain: envelope::MPC.gain,
        x_trim: envelope::MPC.x_trim,
        u_trim: envelope::MPC.u_trim,
    }
}

fn project(
    c: &InputConstraints<f32, NU, NC>,
    v: &[f32; NU],
    start: &[f32; NU],
    out: &mut [f32; NU],
) -> gainsched_runtime::Projection {
    c.project(v, start, out)
}

/// States around the trim, some far enough out to activate limits.
fn states(rng: &mut Rng, n: usize) -> Vec<[f32; NX]> {
    let xt = envelope::MPC_X_TRIM;
    (0..n)
        .map(|i| {
            let size = [0.01, 0.1, 0.5][i % 3];
            core::array::from_fn(|j| xt[j] + rng.range(-size, size) as f32)
        })
        .collect()
}

fn solve_scheduled(
    m: &Sched,
    s: f32,
    x: &[f32; NX],
    ws: &mut MpcWorkspace,
    blend: &mut [f32],
) -> (MpcSolve, [f32; NU]) {
    let mut u = [f32::NAN; NU];
    let r = m.solve_with(
        &[s],
        &law(),
        x,
        &envelope::MPC_X_TRIM,
        ws,
        blend,
        &mut u,
        project,
    );
    (r, u)
}

/// Reference: the single-point `Mpc` over the same tables. At a node the
/// interpolated tables are the node's, bit for bit (weight exactly 1), so
/// every solve, its status and its plan equal the single-point MPC's over
/// that node's tables, whichever tables vary.
#[test]
fn at_a_node_the_scheduled_mpc_is_the_nodes_mpc_bit_for_bit() {
    let nodes = [tables(&envelope::MPC), perturbed(0.05), perturbed(-0.03)];
    let axis = [-1.0f32, 0.0, 2.0];
    for varies in [ALL, Varies::SIGNAL_STATE.union(Varies::HESSIAN_FACTOR)] {
        let m = scheduled(&axis, &nodes, varies);
        let len = m.node_len().expect("a valid layout");
        assert!(m.layout_ok());
        let mut blend = vec![0.0f32; len];
        let mut rng = Rng(5);
        for (k, s) in axis.iter().enumerate() {
            let single = reference(&nodes[k]);
            let (mut ws, mut ws1) = (MpcWorkspace::new(), MpcWorkspace::new());
            let mut limited = 0;
            for x in states(&mut rng, 30) {
                let (r, u) = solve_scheduled(&m, *s, &x, &mut ws, &mut blend);
                let mut u1 = [f32::NAN; NU];
                let r1 = single.solve_with(&x, &envelope::MPC_X_TRIM, &mut ws1, &mut u1, project);
                assert_eq!(r, r1, "node {k}");
                assert_eq!(u.map(f32::to_bits), u1.map(f32::to_bits), "node {k}");
                assert_eq!(
                    single.planned_correction(&mut ws1, 3),
                    m.with_law(&law(), &blend)
                        .expect("the blend's tables")
                        .planned_correction(&mut ws, 3)
                );
                limited += usize::from(r.status.intersects(Status::LIMITED));
            }
            assert!(limited > 0, "some states activate a limit");
        }
    }
}

/// Reference: linear interpolation computed here in f64. Between two nodes
/// every interpolated table entry is `(1 - t) a + t b` to the rounding of
/// one f32 multiply-add, the shared tables are untouched, and the slacks
/// are those of the law's trim.
#[test]
fn between_nodes_the_tables_are_the_linear_interpolation() {
    let nodes = [perturbed(0.1), perturbed(-0.1)];
    let m = scheduled(&[0.0, 4.0], &nodes, ALL);
    let mut blend = vec![0.0f32; m.node_len().expect("valid")];
    for s in [0.5f32, 1.0, 3.0, 3.9] {
        let t = f64::from(s) / 4.0;
        let lw = law();
        let (mpc, status) = m.at(&[s], &lw, &mut blend);
        assert_eq!(status, Status::EMPTY);
        let mpc = mpc.expect("valid");
        for (i, got) in tables(&mpc).iter().enumerate() {
            for (j, g) in got.iter().enumerate() {
                let (a, b) = (f64::from(nodes[0][i][j]), f64::from(nodes[1][i][j]));
                let want = (1.0 - t) * a + t * b;
                let tol = 2.0 * f64::from(f32::EPSILON) * (a.abs() + b.abs());
                assert!(
                    (f64::from(*g) - want).abs() <= tol,
                    "s {s}, table {i}[{j}]: {g} vs {want}"
                );
            }
        }
        assert_eq!(mpc.state_rows, envelope::MPC.state_rows);
        assert_eq!(mpc.gain, envelope::MPC.gain);
        assert_eq!(mpc.input_slack, reference(&nodes[0]).input_slack);
    }
}

/// Reference: `Schedule::control`'s documented behaviour for the same
/// inputs. Outside the grid the tables are the edge node's with the
/// clamp bit; a NaN scheduling value gives the law's trim input with
/// `FALLBACK` and drops the plan; an inconsistent layout is
/// `INVALID_TABLE` with the trim input.
#[test]
fn clamps_non_finite_points_and_bad_layouts_are_flagged() {
    let nodes = [tables(&envelope::MPC), perturbed(0.05)];
    let m = scheduled(&[0.0, 1.0], &nodes, ALL);
    let len = m.node_len().expect("valid");
    let mut blend = vec![0.0f32; len];
    let mut ws = MpcWorkspace::new();
    let mut x = envelope::MPC_X_TRIM;
    x[7] += 0.4;
    let (r, u) = solve_scheduled(&m, 3.0, &x, &mut ws, &mut blend);
    let mut ws1 = MpcWorkspace::new();
    let mut u1 = [f32::NAN; NU];
    let r1 = reference(&nodes[1]).solve_with(&x, &envelope::MPC_X_TRIM, &mut ws1, &mut u1, project);
    assert_eq!(r.status, r1.status | Status::CLAMPED_AXIS_0);
    assert_eq!(u, u1);
    let (r, u) = solve_scheduled(&m, f32::NAN, &x, &mut ws, &mut blend);
    assert_eq!(r.status, Status::NON_FINITE_AXIS_0 | Status::FALLBACK);
    assert_eq!(u, envelope::MPC.u_trim);
    assert_eq!(
        m.with_law(&law(), &blend)
            .expect("valid")
            .planned_correction(&mut ws, 0),
        None,
        "the plan is dropped"
    );
    // a short blend buffer, a node table too short, a varying table also
    // given in the shared part
    let (r, u) = solve_scheduled(&m, 0.5, &x, &mut ws, &mut blend[..len - 1]);
    assert_eq!((r.status, u), (Status::INVALID_TABLE, envelope::MPC.u_trim));
    let mut short = m;
    short.nodes = &m.nodes[..m.nodes.len() - 1];
    assert!(!short.layout_ok());
    let (r, _) = solve_scheduled(&short, 0.5, &x, &mut ws, &mut blend);
    assert_eq!(r.status, Status::INVALID_TABLE);
    let mut both = m;
    both.shared.kkt_inverse = envelope::MPC.kkt_inverse;
    assert!(both.node_len().is_none());
    let mut empty_axis = m;
    empty_axis.axes = [&[]];
    assert!(!empty_axis.layout_ok());
}

/// Reference: `Schedule::lookup` on the shipped envelope. `interpolate`
/// over the schedule's own tables gives its gain and trims bit for bit
/// (the scheduled MPC's law is the schedule's), with the same flags.
#[test]
fn interpolate_is_the_schedules_lookup() {
    let sch = &envelope::SCHEDULE;
    let k: Vec<f32> = sch.k.iter().flatten().flatten().copied().collect();
    let ut: Vec<f32> = sch.u_trim.iter().flatten().copied().collect();
    let mut rng = Rng(11);
    for i in 0..300 {
        let s = [
            rng.range(-0.7, 0.7) as f32,
            if i % 50 == 7 {
                f32::NAN
            } else {
                rng.range(-0.7, 0.7) as f32
            },
        ];
        let (mut k1, mut x1, mut u1) = ([[0.0f32; NX]; NU], [0.0f32; NX], [0.0f32; NU]);
        let st = sch.lookup(&s, &mut k1, &mut x1, &mut u1);
        let (mut k2, mut u2) = (vec![0.0f32; NU * NX], vec![0.0f32; NU]);
        assert_eq!(interpolate(&sch.axes, &s, &k, &mut k2), st);
        assert_eq!(interpolate(&sch.axes, &s, &ut, &mut u2), st);
        let flat: Vec<u32> = k1.iter().flatten().map(|v| v.to_bits()).collect();
        assert_eq!(flat, k2.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        assert_eq!(
            u1.map(f32::to_bits).to_vec(),
            u2.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }
    let mut out = [1.0f32; 3];
    assert_eq!(
        interpolate(&sch.axes, &[0.0, 0.0], &ut[..ut.len() - 1], &mut out),
        Status::INVALID_TABLE
    );
    assert_eq!(out, [0.0; 3]);
}
