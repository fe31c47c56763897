#!/usr/bin/env python3
"""Times the runtime's fixed-iteration ADMM MPC (and Clarabel) against OSQP on
the same exported MPC QP instances.

Run from the repository root, after `bash tests/python/venv.sh`,
`cargo build --release --example mpc_timing` and one export per blocking
(`gainsched mpc SPEC --export-qp FILE --samples K [--blocks ...]`):

    target/py-venv/bin/python tests/python/bench_mpc_vs_osqp.py \\
        --timing-bin target/release/examples/mpc_timing FILE [FILE ...] [--json] \\
        [--rounds R] [--repeats K]

For each export file (format "gainsched-mpc-qp/3" or /2, read and validated by
check_osqp.load_export; a malformed file exits 2):

1. runs `TIMING_BIN FILE`, which prints one JSON object with the per-solve
   times in nanoseconds (median, min, p95 over the file's instances, cold
   start) of the runtime's ADMM and of Clarabel (the generator's host
   solve), the instance count, the ADMM iteration count and its
   multiply-adds per iteration and per solve. A missing timing binary exits
   2; one that fails or prints no such object exits 1.
2. sets OSQP up once on check_osqp's formulation of the QP (check_osqp.OsqpQp:
   variables c and one slack per soft row in cost units, rows divided by
   their largest coefficient; upper bounds b / a_r of the first instance,
   replaced per instance) with polishing off, warm_starting off and
   otherwise OSQP's defaults (rho 0.1, sigma 1e-6, alpha 1.6, scaling 10,
   max_iter 4000, adaptive rho every 50 iterations), and picks the loosest
   eps_abs = eps_rel of the ladder 1e-1, 1e-2, ..., 1e-8 at which every
   instance is "solved" and the worst |u0_osqp - u0_clarabel|_inf over the
   instances is <= the export's admm.tolerance (the accuracy the ADMM is
   held to). u0_osqp is u_trim + c_osqp[0:nu] - K dx0 as OSQP returns it,
   with no projection onto the input limits (the ADMM's u0 is projected;
   OSQP's is not). If no eps qualifies, 1e-8 is timed and marked with `*`.
3. times OSQP at that eps: per instance `update(u=...)` then `solve()`,
   from a cold start (warm_starting off, and rho put back to its initial
   value with update_settings(rho=...) before every solve, outside the timed
   region, so that the adaptive rho of one solve does not carry over to the
   next; this also makes every solve of an instance take the same path).
   The time is OSQP's own `info.solve_time` (measured by the C solver around
   its iteration, excluding the Python binding's overhead); the wall-clock
   time around `solve()` (perf_counter_ns, including the binding) is shown
   for reference. Each instance is solved REPEATS times (default 5, in
   rounds over all instances, garbage collector off); the minimum per
   instance is kept and the median over instances is reported.
4. repeats 1 and 3 in ROUNDS alternating rounds (default 5: the timing
   program, then OSQP): the times of a shared machine drift over minutes,
   and alternating exposes both solvers to the same drift. Each figure is
   taken from its round with the smallest median (the least disturbed one),
   the ratio OSQP/ADMM from those two, and the per-round ratios are printed
   too (`--rounds 1` is the single measurement).

Accuracy, per file (from the export, no timing): the ADMM's recorded
first inputs against Clarabel's (worst, median, and how many exceed
admm.tolerance: OSQP is held to the tolerance on every instance, the ADMM's
fixed iteration count may miss it on some), and the hard states: the
instances whose projected LQR input (u_trim - K dx0 projected onto
G u <= h, exactly: check_osqp.project_inputs) is farther than admm.tolerance
from Clarabel's first input, i.e. those on which the MPC is not just the
saturated LQR; their share is printed next to the export's `hard_share` (the
tuning sample's) and the share flagged `state_active`, with the ADMM's and
OSQP's worst first-input errors on them.

TinyMPC (bench_tinympc.py, which documents how its QP differs from ours):
where `import tinympc` works (tinympc is pinned in bench-requirements.txt,
in a venv of its own: `python3 -m venv target/bench-venv &&
target/bench-venv/bin/pip install -r tests/python/bench-requirements.txt`,
then run this script with target/bench-venv/bin/python) and the export is
box-only with one-tick blocks and carries the plant (format 3; for instance
`gainsched mpc tests/specs/robofly-mpc-boxes.toml --export-qp FILE`),
TinyMPC is set up on the exported plant with the boxes and solves every
instance cold; printed per rho: the gap between its QP and ours, its
fewest fixed iterations and loosest tolerance at which every first input is
within admm.tolerance of Clarabel's, its iterations and median time per
solve, and the best rho's ratios to the ADMM and OSQP above. Elsewhere one
line per file says why it is not run (tinympc not importable, or which of
the export's limits are not boxes, the blocks, no plant).

Prints a table per file: blocks N, instances, ADMM iterations, ADMM and
Clarabel median ns (from the timing program), OSQP's eps, OSQP's median
solve_time and wall ns, the ratios OSQP/ADMM and Clarabel/ADMM, and the
multiply-adds per ADMM iteration and solve, then the accuracy and hard-state
lines; `--json` prints the same (and more: min and p95, the eps ladder) as
one JSON object instead.

It is a benchmark, not a test: it asserts no timing and no accuracy (that is
check_osqp.py's job) and exits 0 unless something broke. The eps choice is
deterministic (OSQP's iteration depends only on the data and the settings);
the times are not. OSQP's builtin algebra (QDLDL) is single-threaded, as is
the runtime.
"""

import argparse
import contextlib
import gc
import io
import json
import os
import subprocess
import sys
import time

import numpy as np

sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_tinympc  # noqa: E402
from check_osqp import OsqpQp, load_all, project_inputs  # noqa: E402

EPS_LADDER = tuple(10.0 ** -k for k in range(1, 9))  # 1e-1 ... 1e-8, loosest first
DEFAULT_REPEATS = 5
DEFAULT_ROUNDS = 5
TIMING_KEYS = ("admm_ns", "clarabel_ns", "instances", "iterations", "macs_per_iteration",
               "macs_per_solve")
STAT_KEYS = ("median", "min", "p95")
PROG = "bench_mpc_vs_osqp.py"


def fail(msg, code=1):
    print(f"{PROG}: {msg}", file=sys.stderr)
    sys.exit(code)


def run_timing(binary, path):
    """Runs `binary path` and returns its validated JSON object (exits 1 if not)."""
    out = subprocess.run([binary, path], capture_output=True, text=True)
    if out.returncode != 0:
        tail = "\n".join(out.stderr.strip().splitlines()[-20:])
        fail(f"`{binary} {path}` exited with {out.returncode}:\n{tail}")
    try:
        t = json.loads(out.stdout)
    except ValueError as e:
        fail(f"`{binary} {path}` printed no JSON object: {e}")
    problems = []
    if not isinstance(t, dict):
        problems.append("not an object")
    else:
        for k in TIMING_KEYS:
            if k not in t:
                problems.append(f"missing \"{k}\"")
        for k in ("admm_ns", "clarabel_ns"):
            v = t.get(k)
            if k in t and not (isinstance(v, dict)
                               and all(isinstance(v.get(s), (int, float)) for s in STAT_KEYS)):
                problems.append(f"\"{k}\" needs numbers median, min, p95")
    if problems:
        fail(f"`{binary} {path}` printed an unexpected object: " + "; ".join(problems))
    return t


def stats(xs):
    xs = np.asarray(xs, dtype=float)
    return {"median": float(np.median(xs)), "min": float(xs.min()),
            "p95": float(np.percentile(xs, 95))}


class OsqpBench:
    """One OSQP solver per export, set up once; every solve starts cold."""

    def __init__(self, osqp, e):
        self.osqp = osqp
        self.e = e
        self.qp = OsqpQp(e)
        self.uppers = [self.qp.upper(ins["b"]) for ins in e["instances"]]
        self.solver = osqp.OSQP()
        with contextlib.redirect_stdout(io.StringIO()):  # OSQP may print via sys.stdout
            self.solver.setup(self.qp.P, self.qp.q, self.qp.A, self.qp.l, self.uppers[0],
                              polishing=False, warm_starting=False, verbose=False)
        self.rho0 = self.solver.settings.rho

    def solve(self, upper):
        """Cold solve of one instance: (result, wall ns around solve())."""
        self.solver.update_settings(rho=self.rho0)
        self.solver.update(u=upper)
        t0 = time.perf_counter_ns()
        res = self.solver.solve(raise_error=False)
        t1 = time.perf_counter_ns()
        return res, t1 - t0

    def set_eps(self, eps):
        self.solver.update_settings(eps_abs=eps, eps_rel=eps)

    def accuracy(self, eps):
        """Worst |u0_osqp - u0_clarabel|_inf, statuses and iterations at eps
        (u0_osqp = u_trim + c[0:nu] - K dx0, not projected)."""
        self.set_eps(eps)
        nu, ut, k = self.e["nu"], self.e["u_trim"], self.e["K"]
        errs, iters, unsolved = [], [], 0
        for ins, upper in zip(self.e["instances"], self.uppers):
            res, _ = self.solve(upper)
            if res.info.status_val != self.osqp.SolverStatus.OSQP_SOLVED:
                unsolved += 1
            x = np.asarray(res.x, dtype=float)
            err = np.abs(ut + x[:nu] - k @ ins["dx0"] - ins["clarabel_u0"]).max()
            errs.append(err if np.isfinite(err) else np.inf)
            iters.append(res.info.iter)
        return {"eps": eps, "worst_u0_error": float(max(errs)), "unsolved": unsolved,
                "iterations_median": float(np.median(iters)), "iterations_max": int(max(iters)),
                "errors": errs}

    def choose_eps(self):
        tol = self.e["admm"]["tolerance"]
        ladder = []
        for eps in EPS_LADDER:
            a = self.accuracy(eps)
            a["ok"] = a["unsolved"] == 0 and a["worst_u0_error"] <= tol
            ladder.append(a)
            if a["ok"]:
                return a, ladder
        return ladder[-1], ladder

    def time(self, eps, repeats):
        """Min over repeats per instance of solve_time and wall ns."""
        self.set_eps(eps)
        uppers = self.uppers
        solve_ns = np.full((repeats, len(uppers)), np.inf)
        wall_ns = np.full((repeats, len(uppers)), np.inf)
        gc_was = gc.isenabled()
        gc.disable()
        try:
            for r in range(repeats):
                for i, upper in enumerate(uppers):
                    res, wall = self.solve(upper)
                    solve_ns[r, i] = res.info.solve_time * 1e9
                    wall_ns[r, i] = wall
        finally:
            if gc_was:
                gc.enable()
        return stats(solve_ns.min(axis=0)), stats(wall_ns.min(axis=0))


def accuracy_and_hard_states(e, osqp_errors):
    """The ADMM's recorded first-input errors against Clarabel's, and the hard
    states: the instances whose projected LQR input is farther than
    admm.tolerance from Clarabel's first input (see the module docs)."""
    tol = e["admm"]["tolerance"]
    g, h, k, ut = e["G"], e["h"], e["K"], e["u_trim"]
    admm_err, lqr_dist = [], []
    for ins in e["instances"]:
        admm_err.append(float(np.abs(ins["admm_u0"] - ins["clarabel_u0"]).max()))
        lqr = project_inputs(g, h, ut - k @ ins["dx0"])
        lqr_dist.append(float(np.abs(lqr - ins["clarabel_u0"]).max()) if lqr is not None
                        else np.inf)
    admm_err, lqr_dist = np.array(admm_err), np.array(lqr_dist)
    osqp_err = np.array(osqp_errors, dtype=float)
    hard = lqr_dist > tol
    count = len(admm_err)

    def worst(x):
        return float(x.max()) if len(x) else None

    return {
        "admm_worst_u0_error": float(admm_err.max()),
        "admm_median_u0_error": float(np.median(admm_err)),
        "admm_over_tolerance": [int(i) for i in np.flatnonzero(admm_err > tol)],
        "recorded_worst_error": e["admm"]["worst_error"],
        "recorded_median_error": e["admm"]["median_error"],
        "hard": int(hard.sum()),
        "hard_share": float(hard.sum() / count),
        "recorded_hard_share": e["admm"]["hard_share"],
        "state_active": int(sum(ins["state_active"] for ins in e["instances"])),
        "hard_admm_worst_u0_error": worst(admm_err[hard]),
        "hard_osqp_worst_u0_error": worst(osqp_err[hard]),
        "easy_admm_worst_u0_error": worst(admm_err[~hard]),
        "lqr_median_distance_hard": float(np.median(lqr_dist[hard])) if hard.any() else None,
    }


def tinympc_status():
    """(importable, note) for tinympc in this interpreter."""
    try:
        import tinympc  # noqa: F401
    except ImportError:
        return False, ("tinympc is not importable in this venv (it is pinned in "
                       "tests/python/bench-requirements.txt, for a venv of its own: tinympc "
                       "0.0.8 pins scipy < 1.12 for CPython < 3.13, against the test venv's "
                       f"scipy {__import__('scipy').__version__})")
    version = bench_tinympc.tinympc_version()
    return True, f"tinympc {version} is importable"


def bench_file(osqp, e, binary, repeats, rounds, log):
    name = os.path.basename(e["path"])
    log(f"{name}: running {binary} ...")
    t = run_timing(binary, e["path"])
    if t["instances"] != len(e["instances"]):
        log(f"{name}: note: the timing program reports {t['instances']} instances, "
            f"the file has {len(e['instances'])}")
    if t["iterations"] != e["admm"]["iterations"]:
        log(f"{name}: note: the timing program reports {t['iterations']} ADMM iterations, "
            f"the file records {e['admm']['iterations']}")
    b = OsqpBench(osqp, e)
    log(f"{name}: choosing OSQP's eps ...")
    chosen, ladder = b.choose_eps()
    acc = accuracy_and_hard_states(e, chosen["errors"])
    per_round = []
    for k in range(rounds):
        log(f"{name}: round {k + 1}/{rounds}: {os.path.basename(binary)}, then OSQP at eps "
            f"{chosen['eps']:.0e} ({repeats} repeats) ...")
        tk = run_timing(binary, e["path"])
        solve_k, wall_k = b.time(chosen["eps"], repeats)
        per_round.append((tk, solve_k, wall_k))
    # every figure from its least disturbed round (smallest median)
    t = dict(t)
    t["admm_ns"] = min((r[0]["admm_ns"] for r in per_round), key=lambda x: x["median"])
    t["clarabel_ns"] = min((r[0]["clarabel_ns"] for r in per_round), key=lambda x: x["median"])
    solve_ns = min((r[1] for r in per_round), key=lambda x: x["median"])
    wall_ns = min((r[2] for r in per_round), key=lambda x: x["median"])
    admm_med = float(t["admm_ns"]["median"])
    ratio = (lambda x: x / admm_med if admm_med > 0 else None)
    round_ratios = [r[1]["median"] / r[0]["admm_ns"]["median"]
                    if r[0]["admm_ns"]["median"] > 0 else None for r in per_round]
    return {
        "file": e["path"],
        "spec": e["spec"],
        "horizon": e["horizon"],
        "blocks": e["blocks"],
        "nx": e["nx"], "nu": e["nu"], "nc": e["nc"],
        "instances": len(e["instances"]),
        "admm": {"ns": t["admm_ns"], "iterations": t["iterations"],
                 "tolerance": e["admm"]["tolerance"],
                 "macs_per_iteration": t["macs_per_iteration"],
                 "macs_per_solve": t["macs_per_solve"]},
        "clarabel": {"ns": t["clarabel_ns"]},
        "osqp": {"eps": chosen["eps"], "tolerance_met": chosen["ok"],
                 "worst_u0_error": chosen["worst_u0_error"],
                 "iterations_median": chosen["iterations_median"],
                 "iterations_max": chosen["iterations_max"],
                 "solve_time_ns": solve_ns, "wall_ns": wall_ns, "repeats": repeats,
                 "ladder": [{k: a[k] for k in ("eps", "worst_u0_error", "unsolved", "ok",
                                                "iterations_median")} for a in ladder]},
        "ratio_osqp_admm": ratio(solve_ns["median"]),
        "rounds": rounds,
        "round_ratios_osqp_admm": round_ratios,
        "ratio_osqp_wall_admm": ratio(wall_ns["median"]),
        "ratio_clarabel_admm": ratio(float(t["clarabel_ns"]["median"])),
        "accuracy": acc,
    }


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


def fmt_ratio(x):
    return "-" if x is None else f"{x:.2f}"


def finite_or_none(x):
    """The JSON output: non-finite floats (an OSQP failure) become null."""
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: finite_or_none(v) for k, v in x.items()}
    if isinstance(x, list):
        return [finite_or_none(v) for v in x]
    return x


def print_table(rows, meta):
    print(f"machine: {meta['cpu']}, {meta['cores']} cores; OSQP {meta['osqp']} "
          f"(builtin algebra, single-threaded), numpy {meta['numpy']}, scipy {meta['scipy']}")
    print(f"1-minute load average: {meta['load_start']:.2f} before, {meta['load_end']:.2f} after "
          "(other work on the machine skews the times)")
    print("ADMM, Clarabel: the timing program's median per-solve time over the instances "
          "(cold start); N = blocks")
    print("OSQP: check_osqp.py's formulation (one slack per soft row in cost units, rows "
          "scaled to a largest coefficient of 1), polishing off, warm start off, rho reset "
          "before each solve, otherwise OSQP's defaults; loosest eps with every instance "
          "solved and worst |u0_osqp - u0_clarabel|_inf <= admm.tolerance (u0_osqp = u_trim + "
          "c[0:nu] - K dx0, not projected); ns = info.solve_time (C solver, no Python "
          "overhead), wall = perf_counter around solve(); min of "
          f"{meta['repeats']} repeats per instance, median over instances")
    print(f"{meta['rounds']} alternating rounds (timing program, then OSQP); every time below is "
          "from its round with the smallest median (the least disturbed by other work), and "
          "the ratio is theirs; the per-round ratios follow the table")
    print()
    head = (f"{'N':>3} {'inst':>5} {'ADMM it':>7} {'ADMM ns':>9} {'Clarabel ns':>11} "
            f"{'OSQP eps':>8} {'OSQP it':>7} {'OSQP ns':>9} {'wall ns':>9} {'OSQP/ADMM':>9} "
            f"{'Clar/ADMM':>9} {'MAC/it':>7} {'MAC/solve':>9}  file")
    print(head)
    print("-" * len(head))
    for r in rows:
        o = r["osqp"]
        eps = f"{o['eps']:.0e}" + ("" if o["tolerance_met"] else "*")
        print(f"{r['horizon']:>3} {r['instances']:>5} {r['admm']['iterations']:>7} "
              f"{r['admm']['ns']['median']:>9.0f} {r['clarabel']['ns']['median']:>11.0f} "
              f"{eps:>8} {o['iterations_median']:>7.0f} {o['solve_time_ns']['median']:>9.0f} "
              f"{o['wall_ns']['median']:>9.0f} {fmt_ratio(r['ratio_osqp_admm']):>9} "
              f"{fmt_ratio(r['ratio_clarabel_admm']):>9} {r['admm']['macs_per_iteration']:>7} "
              f"{r['admm']['macs_per_solve']:>9}  {os.path.basename(r['file'])}")
    print()
    for r in rows:
        o = r["osqp"]
        ladder = ", ".join(f"{a['eps']:.0e}: {a['worst_u0_error']:.1e}"
                           + (f" ({a['unsolved']} unsolved)" if a["unsolved"] else "")
                           for a in o["ladder"])
        print(f"N={r['horizon']} blocks {r['blocks']} {os.path.basename(r['file'])}: "
              f"admm.tolerance "
              f"{r['admm']['tolerance']:.2e}; OSQP worst |u0 - u0_clarabel| by eps: {ladder}")
        print(f"  OSQP/ADMM per round: "
              + ", ".join(fmt_ratio(x) for x in r["round_ratios_osqp_admm"]))
        if not o["tolerance_met"]:
            print(f"  * no eps down to {EPS_LADDER[-1]:.0e} met the tolerance; timed at "
                  f"{o['eps']:.0e}")
        a = r["accuracy"]
        over = a["admm_over_tolerance"]
        print(f"  ADMM |u0_admm - u0_clarabel| (from the export): worst "
              f"{a['admm_worst_u0_error']:.2e}, median {a['admm_median_u0_error']:.2e} "
              f"(recorded by the tuning: worst {a['recorded_worst_error']:.2e}, median "
              f"{a['recorded_median_error']:.2e}); above admm.tolerance on {len(over)}/"
              f"{r['instances']}" + (f" (instances {over[:10]}"
                                     + ("..." if len(over) > 10 else "") + ")" if over else "")
              + ("; so the ratio compares OSQP meeting the tolerance everywhere with an ADMM "
                 "that misses it there" if over else ""))
        n = r["instances"]

        def e2(x):
            return "-" if x is None else f"{x:.2e}"

        print(f"  hard states (projected LQR input farther than admm.tolerance from Clarabel's "
              f"u0): {a['hard']}/{n} ({100 * a['hard_share']:.1f} %; the tuning sample's "
              f"hard_share {100 * a['recorded_hard_share']:.1f} %; state_active "
              f"{a['state_active']}/{n}); worst |u0 - u0_clarabel| on them: ADMM "
              f"{e2(a['hard_admm_worst_u0_error'])}, OSQP at eps {o['eps']:.0e} "
              f"{e2(a['hard_osqp_worst_u0_error'])}; ADMM on the others "
              f"{e2(a['easy_admm_worst_u0_error'])}")
    for r in rows:
        t = r["tinympc"]
        if isinstance(t, str):
            print(t)
            continue
        for line in bench_tinympc.lines(t, r["admm"]["ns"]["median"], r["admm"]["iterations"],
                                        r["osqp"]["solve_time_ns"]["median"],
                                        os.path.basename(r["file"])):
            print(line)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timing-bin", required=True, metavar="TIMING_BIN",
                    help="the timing program, e.g. target/release/examples/mpc_timing")
    ap.add_argument("--json", action="store_true", help="print one JSON object, not a table")
    ap.add_argument("--repeats", type=int, default=DEFAULT_REPEATS,
                    help=f"solves per instance, the minimum is kept (default {DEFAULT_REPEATS})")
    ap.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS,
                    help="alternating rounds of the timing program and OSQP; each figure is "
                         f"taken from its round with the smallest median (default {DEFAULT_ROUNDS})")
    ap.add_argument("files", nargs="+", metavar="FILE", help="a `gainsched mpc --export-qp` file")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")
    binary = os.path.abspath(args.timing_bin)
    if not (os.path.isfile(binary) and os.access(binary, os.X_OK)):
        fail(f"timing program {binary} not found or not executable; build it with "
             "`cargo build --release --example mpc_timing`", code=2)
    exports = load_all(args.files, PROG)

    import osqp
    import scipy

    def log(msg):
        print(msg, file=sys.stderr if args.json else sys.stdout, flush=True)

    load_start = os.getloadavg()[0]
    rows = [bench_file(osqp, e, binary, args.repeats, args.rounds, log) for e in exports]
    importable, why = tinympc_status()
    for e, r in zip(exports, rows):
        r["tinympc"] = bench_tinympc.note(e, importable, why)
        if r["tinympc"] is None:
            import tinympc
            r["tinympc"] = bench_tinympc.bench(tinympc, osqp, e, args.repeats, log)
    cpu, cores = machine()
    meta = {"cpu": cpu, "cores": cores, "osqp": osqp.__version__, "numpy": np.__version__,
            "scipy": scipy.__version__, "repeats": args.repeats, "rounds": args.rounds,
            "load_start": load_start,
            "load_end": os.getloadavg()[0], "timing_bin": binary}
    if args.json:
        json.dump(finite_or_none({"meta": meta, "files": rows}), sys.stdout, indent=1,
                  allow_nan=False)
        print()
    else:
        print()
        print_table(rows, meta)
    return 0


if __name__ == "__main__":
    sys.exit(main())
