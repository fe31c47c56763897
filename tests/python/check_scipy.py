#!/usr/bin/env python3
"""Cross-check of `gainsched lqr` against SciPy's Riccati solvers.

Run from the repository root, after `bash tests/python/venv.sh` and
`cargo build --release -p gainsched-cli`:

    target/py-venv/bin/python tests/python/check_scipy.py --bin target/release/gainsched

Three parts:

(a) seeded random, well-conditioned, stabilizable problems (continuous and
    discrete; n from 2 to 30; some with a cross weight S such that
    [Q S; S' R] >= 0; some with open-loop unstable A) are written as JSON (a
    few as TOML) problem files and solved by `gainsched lqr FILE --json`;
    K and P must match scipy.linalg.solve_continuous_are /
    solve_discrete_are (with s=S) to 1e-8 relative (Frobenius) and the
    reported relative residual must be <= 1e-10;
(b) `gainsched lqr --model robofly --json`: hover trim u_trim[0] = 129.19 V
    (to 0.01), and K, P against SciPy's CARE on the printed A, B, Q, R;
(c) `gainsched lqr --model robofly --rate 1000 --json`: A_d, B_d against
    scipy.linalg.expm([[A, B], [0, 0]] / 1000) to 1e-12 relative, and K, P
    against SciPy's DARE on the printed A_d, B_d.

Prints one line per case and ends with `N passed, M failed`; exits 1 if
anything failed. Deterministic: every random case has its own fixed seed.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import scipy.linalg as sla

TOL_KP = 1e-8  # relative Frobenius difference of K and P to SciPy
TOL_RESIDUAL = 1e-10  # relative residual reported by gainsched
TOL_ZOH = 1e-12  # relative difference of A_d, B_d to SciPy's expm
ROBOFLY_HOVER_AMPLITUDE = 129.19  # V, to 0.01

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# name, kind, n, m, cross weight S, open-loop unstable A, file format, seed
RANDOM_CASES = [
    ("care_n2_m1", "continuous", 2, 1, False, False, "json", 101),
    ("dare_n2_m1", "discrete", 2, 1, False, False, "toml", 102),
    ("care_n4_m2_cross_unstable", "continuous", 4, 2, True, True, "json", 103),
    ("dare_n4_m2_cross_unstable", "discrete", 4, 2, True, True, "json", 104),
    ("care_n10_m3", "continuous", 10, 3, False, False, "toml", 105),
    ("care_n10_m3_unstable", "continuous", 10, 3, False, True, "json", 106),
    ("care_n10_m3_cross", "continuous", 10, 3, True, False, "json", 107),
    ("dare_n10_m3", "discrete", 10, 3, False, False, "json", 108),
    ("dare_n10_m3_unstable", "discrete", 10, 3, False, True, "json", 109),
    ("dare_n10_m3_cross_unstable", "discrete", 10, 3, True, True, "toml", 110),
    ("care_n16_m4_cross_unstable", "continuous", 16, 4, True, True, "json", 111),
    ("dare_n16_m4_unstable", "discrete", 16, 4, False, True, "json", 112),
    ("care_n20_m5_cross", "continuous", 20, 5, True, False, "json", 113),
    ("dare_n20_m5_cross_unstable", "discrete", 20, 5, True, True, "json", 114),
    ("care_n30_m6", "continuous", 30, 6, False, False, "json", 115),
    ("care_n30_m6_cross_unstable", "continuous", 30, 6, True, True, "toml", 116),
    ("dare_n30_m6", "discrete", 30, 6, False, False, "json", 117),
    ("dare_n30_m6_cross_unstable", "discrete", 30, 6, True, True, "json", 118),
]


def rel(x, ref):
    """Relative Frobenius difference |x - ref| / |ref|."""
    return np.linalg.norm(np.asarray(x) - ref) / np.linalg.norm(ref)


def symmetric(m):
    return 0.5 * (m + m.T)


def random_problem(kind, n, m, cross, unstable, seed):
    """A seeded random stabilizable LQR problem as a dict of numpy arrays.

    A is a standard normal matrix shifted (continuous) or scaled (discrete)
    so that its spectral abscissa is exactly -0.5 (stable) or +0.5
    (unstable), or its spectral radius exactly 0.9 or 1.2. B is a dense
    normal matrix, so (A, B) is controllable. The weights are Gram matrices
    plus a multiple of I; with a cross term,
    [Q S; S' R] = L L' / (n + m) + diag(0, I/2) >= 0 and R > 0.
    """
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((n, n)) / np.sqrt(n)
    eig = np.linalg.eigvals(g)
    if kind == "continuous":
        target = 0.5 if unstable else -0.5
        a = g + (target - eig.real.max()) * np.eye(n)
    else:
        target = 1.2 if unstable else 0.9
        a = g * (target / abs(eig).max())
    b = rng.standard_normal((n, m))
    if cross:
        l = rng.standard_normal((n + m, n + m))
        w = symmetric(l @ l.T / (n + m))
        q, s, r = w[:n, :n], w[:n, n:], w[n:, n:] + 0.5 * np.eye(m)
    else:
        c = rng.standard_normal((n, n))
        d = rng.standard_normal((m, m))
        q = symmetric(c @ c.T / n) + 0.1 * np.eye(n)
        r = symmetric(d @ d.T / m) + 0.5 * np.eye(m)
        s = None
    return {"kind": kind, "A": a, "B": b, "Q": q, "R": r, "S": s}


def toml_matrix(m):
    rows = ("[" + ", ".join(repr(float(x)) for x in row) + "]" for row in m)
    return "[" + ", ".join(rows) + "]"


def write_problem(path, prob):
    """Writes a problem file; floats keep all digits (repr round-trips)."""
    names = ["A", "B", "Q", "R"] + (["S"] if prob["S"] is not None else [])
    if path.endswith(".toml"):
        lines = [f'kind = "{prob["kind"]}"']
        lines += [f"{k} = {toml_matrix(prob[k])}" for k in names]
        text = "\n".join(lines) + "\n"
    else:
        obj = {"kind": prob["kind"]}
        obj.update({k: prob[k].tolist() for k in names})
        text = json.dumps(obj)
    with open(path, "w") as f:
        f.write(text)


def run_gainsched(binary, args):
    """Runs `gainsched ARGS`; returns the parsed JSON, or raises RuntimeError."""
    out = subprocess.run([binary] + args, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"gainsched {' '.join(args)} failed: {out.stderr.strip()}")
    try:
        return json.loads(out.stdout)
    except ValueError as e:
        raise RuntimeError(f"gainsched {' '.join(args)} printed no JSON object: {e}")


def scipy_solution(kind, a, b, q, r, s=None):
    """SciPy's stabilizing P and the gain K in gainsched's convention."""
    st = np.zeros_like(b).T if s is None else s.T
    if kind == "continuous":
        p = sla.solve_continuous_are(a, b, q, r, s=s)
        k = np.linalg.solve(r, b.T @ p + st)
    else:
        p = sla.solve_discrete_are(a, b, q, r, s=s)
        k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a + st)
    return k, p


class Report:
    def __init__(self):
        self.passed = 0
        self.failed = 0

    def case(self, name, kind, n, m, values, problems):
        status = "FAIL" if problems else "ok  "
        shown = " ".join(
            f"{k}={v:.4f}" if k == "u_trim[0]" else f"{k}={v:.2e}"
            for k, v in values.items()
        )
        line = f"{status} {name:<32} {kind:<10} n={n:<2} m={m} {shown}"
        if problems:
            line += "  <- " + "; ".join(problems)
            self.failed += 1
        else:
            self.passed += 1
        print(line, flush=True)


def compare_kp(got, k_ref, p_ref, values, problems):
    """Adds the K and P differences and the residual check of one solution."""
    dk = rel(got["K"], k_ref)
    dp = rel(got["P"], p_ref)
    values["dK"], values["dP"], values["residual"] = dk, dp, got["residual"]
    if not dk <= TOL_KP:
        problems.append(f"K differs by {dk:.3e} > {TOL_KP:.0e}")
    if not dp <= TOL_KP:
        problems.append(f"P differs by {dp:.3e} > {TOL_KP:.0e}")
    if not got["residual"] <= TOL_RESIDUAL:
        problems.append(f"residual {got['residual']:.3e} > {TOL_RESIDUAL:.0e}")


def check_random(binary, tmp, report):
    for name, kind, n, m, cross, unstable, fmt, seed in RANDOM_CASES:
        prob = random_problem(kind, n, m, cross, unstable, seed)
        path = os.path.join(tmp, f"{name}.{fmt}")
        write_problem(path, prob)
        values, problems = {}, []
        try:
            got = run_gainsched(binary, ["lqr", path, "--json"])
            k_ref, p_ref = scipy_solution(
                kind, prob["A"], prob["B"], prob["Q"], prob["R"], prob["S"]
            )
            compare_kp(got, k_ref, p_ref, values, problems)
        except (RuntimeError, ValueError, KeyError, np.linalg.LinAlgError) as e:
            problems.append(str(e))
        report.case(f"{name}.{fmt}", kind, n, m, values, problems)


def check_robofly(binary, report):
    values, problems = {}, []
    n = m = 0
    try:
        got = run_gainsched(binary, ["lqr", "--model", "robofly", "--json"])
        a, b, q, r = (np.array(got[k]) for k in ("A", "B", "Q", "R"))
        n, m = b.shape
        amp = got["u_trim"][0]
        values["u_trim[0]"] = amp
        if not abs(amp - ROBOFLY_HOVER_AMPLITUDE) <= 0.01:
            problems.append(f"u_trim[0] = {amp} V, expected {ROBOFLY_HOVER_AMPLITUDE} V")
        k_ref, p_ref = scipy_solution("continuous", a, b, q, r)
        compare_kp(got, k_ref, p_ref, values, problems)
    except (RuntimeError, ValueError, KeyError, np.linalg.LinAlgError) as e:
        problems.append(str(e))
    report.case("robofly_care", "continuous", n, m, values, problems)


def check_robofly_discrete(binary, report):
    rate = 1000.0
    values, problems = {}, []
    n = m = 0
    try:
        got = run_gainsched(
            binary, ["lqr", "--model", "robofly", "--rate", "1000", "--json"]
        )
        a, b, q, r, ad, bd = (
            np.array(got[k]) for k in ("A", "B", "Q", "R", "A_d", "B_d")
        )
        n, m = b.shape
        aug = np.zeros((n + m, n + m))
        aug[:n, :n], aug[:n, n:] = a, b
        e = sla.expm(aug / rate)
        dad, dbd = rel(ad, e[:n, :n]), rel(bd, e[:n, n:])
        values["dA_d"], values["dB_d"] = dad, dbd
        if not dad <= TOL_ZOH:
            problems.append(f"A_d differs from expm by {dad:.3e} > {TOL_ZOH:.0e}")
        if not dbd <= TOL_ZOH:
            problems.append(f"B_d differs from expm by {dbd:.3e} > {TOL_ZOH:.0e}")
        k_ref, p_ref = scipy_solution("discrete", ad, bd, q, r)
        compare_kp(got, k_ref, p_ref, values, problems)
    except (RuntimeError, ValueError, KeyError, np.linalg.LinAlgError) as e:
        problems.append(str(e))
    report.case("robofly_dare_1000hz", "discrete", n, m, values, problems)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--bin",
        default=os.path.join(REPO, "target", "release", "gainsched"),
        help="the gainsched binary (default: target/release/gainsched)",
    )
    args = ap.parse_args()
    binary = os.path.abspath(args.bin)
    if not os.access(binary, os.X_OK):
        print(f"check_scipy.py: {binary} is not an executable; build it with "
              "`cargo build --release -p gainsched-cli`", file=sys.stderr)
        print("0 passed, 1 failed")
        return 1
    import scipy

    print(f"gainsched {binary} vs numpy {np.__version__}, scipy {scipy.__version__}; "
          f"tolerances: K, P {TOL_KP:.0e} relative (Frobenius), residual {TOL_RESIDUAL:.0e}, "
          f"ZOH {TOL_ZOH:.0e}")
    report = Report()
    with tempfile.TemporaryDirectory(prefix="gainsched-scipy-") as tmp:
        check_random(binary, tmp, report)
    check_robofly(binary, report)
    check_robofly_discrete(binary, report)
    print(f"{report.passed} passed, {report.failed} failed")
    return 1 if report.failed else 0


if __name__ == "__main__":
    sys.exit(main())
