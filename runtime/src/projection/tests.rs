//! The dual method alone (no primal fallback) against an independent
//! f64 enumeration of every active set of at most `NU` rows.
extern crate std;
use super::*;
use std::vec::Vec;

/// SplitMix64.
struct Rng(u64);
impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// The RoboFly rows in the order the generator emits them (volts).
fn robofly<T: Scalar>() -> InputConstraints<T, 3, 6> {
    let g = [
        [-1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 1.0],
        [1.0, 1.0, -1.0],
        [1.0, -1.0, 1.0],
        [1.0, -1.0, -1.0],
    ];
    InputConstraints {
        g: g.map(|r| r.map(T::from_f32)),
        h: [0.0, 250.0, 250.0, 250.0, 250.0, 250.0].map(T::from_f32),
    }
}

/// Every subset of at most 3 rows: the equality-constrained projection
/// (Cramer's rule on the Gram system, in f64), kept if its multipliers
/// are >= 0 and it is feasible; the closest such point.
fn brute_force(c: &InputConstraints<f64, 3, 6>, v: &[f64; 3]) -> [f64; 3] {
    let res: Vec<f64> = (0..6).map(|i| dot(&c.g[i], v) - c.h[i]).collect();
    let mut best: Option<(f64, [f64; 3])> = None;
    for mask in 0u32..64 {
        let s: Vec<usize> = (0..6).filter(|i| mask >> i & 1 == 1).collect();
        if s.len() > 3 {
            continue;
        }
        let m = s.len();
        let mut a = [[0.0f64; 4]; 3];
        for k in 0..m {
            for l in 0..m {
                a[k][l] = dot(&c.g[s[k]], &c.g[s[l]]);
            }
            a[k][3] = res[s[k]];
        }
        // Gauss-Jordan with partial pivoting on the m x m block
        let mut ok = true;
        for col in 0..m {
            let p = (col..m)
                .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
                .unwrap_or(col);
            if a[p][col].abs() < 1e-9 {
                ok = false;
                break;
            }
            a.swap(col, p);
            for r in 0..m {
                if r != col {
                    let f = a[r][col] / a[col][col];
                    let pivot = a[col];
                    for (x, y) in a[r].iter_mut().zip(pivot) {
                        *x -= f * y;
                    }
                }
            }
        }
        if !ok {
            continue;
        }
        let lam: Vec<f64> = (0..m).map(|k| a[k][3] / a[k][k]).collect();
        if lam.iter().any(|l| *l < -1e-9) {
            continue;
        }
        let mut u = *v;
        for (k, &i) in s.iter().enumerate() {
            for (uj, gij) in u.iter_mut().zip(c.g[i]) {
                *uj -= lam[k] * gij;
            }
        }
        if (0..6).any(|i| dot(&c.g[i], &u) - c.h[i] > 1e-9 * (1.0 + c.h[i].abs())) {
            continue;
        }
        let d: f64 = (0..3).map(|j| (u[j] - v[j]).powi(2)).sum();
        if best.is_none_or(|(b, _)| d < b) {
            best = Some((d, u));
        }
    }
    best.map_or([f64::NAN; 3], |(_, u)| u)
}

/// Random points, a third near the apex (250, 0, 0) where five rows
/// meet, and points exactly on vertices, edges and faces.
fn points(rng: &mut Rng, n: usize) -> Vec<[f64; 3]> {
    let mut p: Vec<[f64; 3]> = (0..n)
        .map(|k| match k % 3 {
            0 => [
                rng.range(200.0, 600.0),
                rng.range(-20.0, 20.0),
                rng.range(-20.0, 20.0),
            ],
            _ => [0, 1, 2].map(|_| rng.range(-600.0, 600.0)),
        })
        .collect();
    p.extend([
        [250.0, 0.0, 0.0],
        [400.0, 0.0, 0.0],
        [0.0, 250.0, 0.0],
        [0.0, 0.0, -250.0],
        [0.0, 0.0, 0.0],
        [-50.0, 400.0, 400.0],
        [125.0, 125.0, 0.0],
        [300.0, 150.0, 0.0],
        [267.8404, -7.645567, 0.0],
        [1e12, -1e12, 3e11],
    ]);
    p
}

#[test]
fn dual_method_matches_brute_force_on_the_robofly_polytope() {
    let c64 = robofly::<f64>();
    let c32 = robofly::<f32>();
    let mut rng = Rng(61);
    let (mut worst32, mut max_it) = (0.0f64, 0);
    for v in points(&mut rng, 3000) {
        let want = brute_force(&c64, &v);
        let scale = 1.0 + v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let mut u = [0.0; 3];
        let out = c64.project_dual(&v, &mut u);
        match out {
            Dual::Projected(it) => max_it = max_it.max(it),
            Dual::Inside => {}
            Dual::Failed(_) => panic!("{out:?} for {v:?}"),
        }
        assert!(c64.is_feasible(&u));
        let err = (0..3).fold(0.0f64, |m, j| m.max((u[j] - want[j]).abs()));
        assert!(err <= 1e-9 * scale, "{v:?}: {u:?} vs {want:?}");
        // f32: the same certificate, to f32 rounding. Far outside (here
        // 1e12 V) `u = v - G_W^T lambda` cancels in f32 beyond what the
        // final check accepts; `project` then falls back to the primal
        // method (tested in tests/runtime/project.rs).
        if scale > 1e6 {
            continue;
        }
        let v32 = v.map(|x| x as f32);
        let mut u32 = [0.0f32; 3];
        let out = c32.project_dual(&v32, &mut u32);
        assert!(
            matches!(out, Dual::Projected(_) | Dual::Inside),
            "f32 {out:?} for {v32:?}"
        );
        assert!(c32.is_feasible(&u32));
        let want32 = brute_force(&c64, &v32.map(f64::from));
        let err = (0..3).fold(0.0f64, |m, j| m.max((f64::from(u32[j]) - want32[j]).abs()));
        worst32 = worst32.max(err / scale);
        assert!(err <= 2e-6 * scale, "f32 {v32:?}: {u32:?} vs {want32:?}");
    }
    // 3 inputs: a few steps, far from the limit
    assert!(max_it <= 6, "max steps {max_it}");
    std::eprintln!("dual f32: worst relative distance to the f64 projection {worst32:e}");
}

#[test]
fn dual_method_reports_infeasible_and_non_finite_data() {
    let mut u = [7.0f64; 2];
    // u_0 <= 0 and u_0 >= 1: no common point
    let c = InputConstraints {
        g: [[1.0, 0.0], [-1.0, 0.0]],
        h: [0.0, -1.0],
    };
    assert!(matches!(
        c.project_dual(&[3.0, 0.0], &mut u),
        Dual::Failed(_)
    ));
    // 0 u <= -1
    let c = InputConstraints {
        g: [[0.0, 0.0], [1.0, 0.0]],
        h: [-1.0, 5.0],
    };
    assert!(matches!(
        c.project_dual(&[3.0, 0.0], &mut u),
        Dual::Failed(_)
    ));
    // duplicate rows: one of them active
    let c = InputConstraints {
        g: [[1.0, 1.0], [1.0, 1.0], [2.0, 2.0]],
        h: [1.0, 1.0, 2.0],
    };
    assert_eq!(c.project_dual(&[3.0, 2.0], &mut u), Dual::Projected(1));
    assert_eq!(u, [1.0, 0.0]);
    let r = robofly::<f32>();
    let mut u = [0.0f32; 3];
    for v in [
        [f32::NAN, 0.0, 0.0],
        [0.0, f32::INFINITY, 0.0],
        [f32::NEG_INFINITY, 0.0, 0.0],
    ] {
        assert!(
            matches!(r.project_dual(&v, &mut u), Dual::Failed(_)),
            "{v:?}"
        );
    }
    // near the largest f32: certified or failed, never a wrong answer
    for v in [
        [3e38f32, -3e38, 3e38],
        [f32::MAX, 0.0, 0.0],
        [-1e30, 1e30, 0.0],
    ] {
        if let Dual::Projected(_) = r.project_dual(&v, &mut u) {
            assert!(r.is_feasible(&u), "{v:?} -> {u:?}");
        }
    }
}
