#!/usr/bin/env python3
"""Times gainsched's Riccati solver against SciPy's on the same matrices.

Run from anywhere, after `bash tests/python/venv.sh`:

    target/py-venv/bin/python tests/python/bench_vs_scipy.py

1. Writes four problems as `gainsched lqr` JSON files to a temporary
   directory: the RoboFly hover CARE and its 1000 Hz DARE (from the binary's
   `lqr --model robofly [--rate 1000] --json` output) and seeded random
   n = 30, m = 6 CARE and DARE problems.
2. Runs `cargo bench -p gainsched-codegen --bench riccati` with
   GAINSCHED_BENCH_DIR pointing at that directory, so criterion times
   riccati::solve on exactly those matrices, and reads the medians from
   target/criterion/riccati/<case>/new/estimates.json.
3. Times scipy.linalg.solve_continuous_are / solve_discrete_are on the same
   matrices with timeit (median over many repeats).
4. Computes the relative residual of both solutions in numpy, the same way
   for both (the formula gainsched reports), and prints a table.

Nothing here asserts a timing. The solver side is single-threaded (faer is
built without rayon); SciPy's OpenBLAS is pinned to one thread through
OPENBLAS_NUM_THREADS=1 (set below, before numpy is imported) so that both
sides use one core. OPENBLAS_CORETYPE is left as the environment has it, and
printed.
"""

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import timeit

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy loads OpenBLAS

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg as sla  # noqa: E402

sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from check_scipy import random_problem  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TARGET = os.path.join(REPO, "target")
BINARY = os.path.join(TARGET, "release", "gainsched")
CRITERION = os.path.join(TARGET, "criterion")
GROUP = "riccati"
SCIPY_REPEATS = 60  # timeit repeats; each one runs for about SCIPY_REPEAT_SECONDS
SCIPY_REPEAT_SECONDS = 0.05


def cargo_env():
    """The environment for cargo: the repo's own target/ and criterion dir."""
    env = dict(os.environ)
    env["CARGO_TARGET_DIR"] = TARGET
    env["CRITERION_HOME"] = CRITERION
    return env


def run(cmd, log, env=None):
    """Runs cmd with output appended to log; exits with the log's tail on failure."""
    with open(log, "a") as f:
        f.write("$ " + " ".join(cmd) + "\n")
        f.flush()
        out = subprocess.run(cmd, cwd=REPO, env=env, stdout=f, stderr=subprocess.STDOUT)
    if out.returncode != 0:
        with open(log) as f:
            sys.stderr.write("".join(f.readlines()[-40:]))
        sys.exit(f"bench_vs_scipy.py: `{' '.join(cmd)}` failed (log: {log})")


def gainsched_json(args):
    out = subprocess.run([BINARY] + args, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def write_json(path, kind, a, b, q, r, s=None):
    obj = {"kind": kind, "A": a.tolist(), "B": b.tolist()}
    obj.update({"Q": q.tolist(), "R": r.tolist()})
    if s is not None:
        obj["S"] = s.tolist()
    with open(path, "w") as f:
        json.dump(obj, f)


def problems():
    """The four cases as (name, kind, A, B, Q, R)."""
    cont = gainsched_json(["lqr", "--model", "robofly", "--json"])
    disc = gainsched_json(["lqr", "--model", "robofly", "--rate", "1000", "--json"])

    def mats(d, *keys):
        return [np.array(d[k], dtype=float) for k in keys]

    cases = [
        ("robofly_care", "continuous", *mats(cont, "A", "B", "Q", "R")),
        ("robofly_dare_1000hz", "discrete", *mats(disc, "A_d", "B_d", "Q", "R")),
    ]
    for name, kind, seed in [
        ("random_care_n30_m6", "continuous", 3001),
        ("random_dare_n30_m6", "discrete", 3002),
    ]:
        p = random_problem(kind, 30, 6, cross=False, unstable=True, seed=seed)
        cases.append((name, kind, p["A"], p["B"], p["Q"], p["R"]))
    return cases


def scipy_solve(kind):
    return sla.solve_continuous_are if kind == "continuous" else sla.solve_discrete_are


def relative_residual(kind, a, b, q, r, p):
    """|Res(P)|_F / (sum of the Frobenius norms of its terms), as gainsched reports it."""
    fro = np.linalg.norm
    if kind == "continuous":
        btp = b.T @ p
        k = np.linalg.solve(r, btp)
        atp = a.T @ p
        quad = btp.T @ k
        res = atp + atp.T - quad + q
        denom = 2 * fro(atp) + fro(quad) + fro(q)
    else:
        pb = p @ b
        rhs = pb.T @ a
        k = np.linalg.solve(r + b.T @ pb, rhs)
        atpa = a.T @ p @ a
        quad = rhs.T @ k
        res = atpa - p - quad + q
        denom = fro(atpa) + fro(p) + fro(quad) + fro(q)
    return fro(0.5 * (res + res.T)) / denom


def time_scipy(kind, a, b, q, r):
    """Median seconds per call of SciPy's solver, over SCIPY_REPEATS repeats."""
    solve = scipy_solve(kind)
    timer = timeit.Timer(lambda: solve(a, b, q, r))
    number, taken = timer.autorange()
    per_call = taken / number
    number = max(1, round(SCIPY_REPEAT_SECONDS / per_call))
    times = timer.repeat(repeat=SCIPY_REPEATS, number=number)
    return statistics.median(t / number for t in times)


def machine():
    model = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return model, os.cpu_count()


def blas_info():
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        return f"{blas.get('name', '?')} {blas.get('version', '?')}"
    except Exception:  # the layout of show_config is not a stable API
        return "unknown BLAS"


def fmt_time(ns):
    return f"{ns / 1e3:10.1f} us"


def main():
    log = os.path.join(TARGET, "bench_vs_scipy.log")
    os.makedirs(TARGET, exist_ok=True)
    open(log, "w").close()
    env = cargo_env()
    print("building gainsched (release) ...", flush=True)
    build = ["cargo", "build", "--release", "-p", "gainsched-cli", "--bin", "gainsched"]
    run(build, log, env)
    cases = problems()
    load_start = os.getloadavg()[0]

    with tempfile.TemporaryDirectory(prefix="gainsched-bench-") as tmp:
        for name, kind, a, b, q, r in cases:
            write_json(os.path.join(tmp, f"{name}.json"), kind, a, b, q, r)
        for name, *_ in cases:
            shutil.rmtree(os.path.join(CRITERION, GROUP, name), ignore_errors=True)
        print(f"running cargo bench -p gainsched-codegen --bench riccati on {tmp} "
              f"(output in {log}) ...", flush=True)
        bench_env = dict(env, GAINSCHED_BENCH_DIR=tmp)
        run(["cargo", "bench", "-p", "gainsched-codegen", "--bench", GROUP], log, bench_env)
        ours = {}
        for name, *_ in cases:
            path = os.path.join(CRITERION, GROUP, name, "new", "estimates.json")
            with open(path) as f:
                ours[name] = json.load(f)["median"]["point_estimate"]
        # gainsched's P on the same files, for the residual computed in numpy.
        p_ours = {}
        for name, *_ in cases:
            sol = gainsched_json(["lqr", os.path.join(tmp, f"{name}.json"), "--json"])
            p_ours[name] = np.array(sol["P"])

    print("timing SciPy ...", flush=True)
    rows = []
    for name, kind, a, b, q, r in cases:
        t_scipy = time_scipy(kind, a, b, q, r)
        p_scipy = scipy_solve(kind)(a, b, q, r)
        res_ours = relative_residual(kind, a, b, q, r, p_ours[name])
        res_scipy = relative_residual(kind, a, b, q, r, p_scipy)
        dp = np.linalg.norm(p_ours[name] - p_scipy) / np.linalg.norm(p_scipy)
        n, m = b.shape
        rows.append((name, n, m, ours[name], t_scipy * 1e9, res_ours, res_scipy, dp))

    load_end = os.getloadavg()[0]
    model, cores = machine()
    print()
    print(f"machine: {model}, {cores} cores; "
          f"numpy {np.__version__} ({blas_info()}), scipy {scipy.__version__}")
    print(f"1-minute load average: {load_start:.2f} before cargo bench, "
          f"{load_end:.2f} after the SciPy timing (other work on the machine skews both)")
    print("threads: gainsched single-threaded (faer without rayon); SciPy with "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']} (pinned by this script)")
    coretype = os.environ.get("OPENBLAS_CORETYPE", "(unset)")
    print(f"OPENBLAS_CORETYPE={coretype} (left as the environment has it)")
    print("gainsched: criterion median of riccati::solve (validation, doubling, refinement, "
          "closed-loop certificate); SciPy: timeit median of solve_*_are "
          f"over {SCIPY_REPEATS} repeats")
    print("residual: |Res(P)|_F / (sum of the norms of its terms), computed in numpy for both P")
    print()
    header = (f"{'case':<22} {'n':>3} {'m':>3} {'gainsched':>13} {'SciPy':>13} {'SciPy/gs':>9} "
              f"{'res gainsched':>14} {'res SciPy':>10} {'|dP|/|P|':>9}")
    print(header)
    print("-" * len(header))
    for name, n, m, t_ours, t_scipy, res_ours, res_scipy, dp in rows:
        print(f"{name:<22} {n:>3} {m:>3} {fmt_time(t_ours)} {fmt_time(t_scipy)} "
              f"{t_scipy / t_ours:>9.2f} {res_ours:>14.2e} {res_scipy:>10.2e} {dp:>9.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
