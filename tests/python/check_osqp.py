#!/usr/bin/env python3
"""Cross-check of the MPC QP exports of `gainsched mpc --export-qp` against OSQP.

Run from the repository root, after `bash tests/python/venv.sh`, on one or
more export files (for instance one with horizon N = 10 and one with N = 20):

    target/release/gainsched mpc schedules/robofly-envelope.toml \\
        --export-qp /tmp/mpc-n10.json --samples 200
    target/py-venv/bin/python tests/python/check_osqp.py /tmp/mpc-n10.json [FILE ...]

An export (format "gainsched-mpc-qp/1") holds the condensed MPC QP of one
operating point,

    minimize 1/2 dU' H dU + q' dU   subject to   l <= C dU <= u,

(`l` null = -infinity) and, for each sampled initial state, its linear term q,
the interior-point (Clarabel) solution dU and the first input
u0 = u_trim + dU[0:nu], and the runtime ADMM's returned first input u0 (after
the runtime's exact projection onto the input limits G u <= h).

Each instance is solved again by OSQP, set up afresh for every instance
(scipy.sparse CSC; OSQP reads only the upper triangle of H, as Clarabel does)
with the settings

    eps_abs = eps_rel = 1e-10, polishing on (polish_refine_iter 3),
    max_iter 100,000, no time limit (OSQP's default time_limit of 1e10 s;
    0 is rejected by OSQP), warm_starting off, verbose off, the rest OSQP's
    defaults (rho 0.1, sigma 1e-6, alpha 1.6, scaling 10, adaptive rho
    every 50 iterations, which is iteration based, so deterministic).

If OSQP does not report "solved" at 1e-10, the same instance is solved again
at 1e-9 and then 1e-8 (the loosest eps used is printed per file); an instance
that is not "solved" at 1e-8 fails. Checks per instance, with the tolerances
and their origin:

1. OSQP's status is "solved" and Clarabel's exported status is "Solved";
2. |dU_osqp - dU_clarabel|_inf <= 1e-6 max(1, |dU_clarabel|_inf): two
   independent solvers at tight tolerances agree far below the accuracy
   asked of the ADMM (Clarabel's default tolerances are 1e-8);
3. |u0_admm - u0_osqp|_inf <= admm.tolerance, with
   u0_osqp = u_trim + dU_osqp[0:nu] (no projection; the QP solution already
   meets the limits): the tolerance recorded in the export, the accuracy on
   the first input that the generator claims for its ADMM settings;
4. G u0_admm - h <= 1e-5 (1 + |h_i| + sum_j |G_ij u0_admm_j|) per row: the
   runtime's f32 feasibility tolerance (runtime/src/constraints.rs);
5. C dU_clarabel <= u + 1e-7 (1 + |u_i|) per row, and l - 1e-7 (1 + |l_i|)
   <= C dU_clarabel where l_i is finite: rounding level of Clarabel's
   solution at its 1e-8 tolerances;
6. the export is self-consistent: dx0 = x0 - x_ref to 1e-6 (1 + |x0|_inf +
   |x_ref|_inf) and clarabel.u0 = u_trim + clarabel.dU[0:nu] to
   1e-6 (1 + |u0|_inf): one operation each, so rounding level even if the
   exporter did it in f32; catches a wrong or a missing term.

Prints one line per failing instance (at most 10 per file) and one summary
line per file (instances, the worst value of each check, how many instances
have an active constraint, i.e. some row with u_i - (C dU_clarabel)_i <=
1e-6 (1 + |u_i|), and ADMM's observed worst and median |u0_admm - u0_osqp|
next to the worst_error and median_error the export records, for
information), and ends with `N passed, M failed` over all instances. Exits 1
if any instance failed, 2 with a one-line message if a file is malformed
(unreadable or not JSON, wrong "format", a missing key, a wrong dimension, a
non-finite number where a finite one is needed, no instances, H not
symmetric); all files are read and validated before any is checked.
Deterministic: OSQP's iteration depends only on the data and the settings.
"""

import argparse
import contextlib
import io
import json
import os
import sys

import numpy as np
import scipy.sparse as spa

FORMAT = "gainsched-mpc-qp/1"
OSQP_EPS_LADDER = (1e-10, 1e-9, 1e-8)  # tried in turn until OSQP reports "solved"
OSQP_MAX_ITER = 100_000
TOL_DU = 1e-6  # relative to max(1, |dU_clarabel|_inf), infinity norm
TOL_FEASIBLE_F32 = 1e-5  # runtime's f32 feasibility tolerance (relative)
TOL_CLARABEL_ROWS = 1e-7  # relative to 1 + |bound_i|
TOL_ACTIVE = 1e-6  # a row is active if u_i - (C dU)_i <= TOL_ACTIVE (1 + |u_i|)
TOL_CONSISTENT = 1e-6  # dx0 = x0 - x_ref, clarabel.u0 = u_trim + dU[0:nu] (f32 level)
TOL_SYMMETRIC = 1e-9  # |H - H'|_max <= TOL_SYMMETRIC |H|_max
MAX_PRINTED_FAILURES = 10  # per file


class Malformed(Exception):
    """A file that does not follow the export format."""


def _key(obj, key, where):
    if not isinstance(obj, dict):
        raise Malformed(f"{where or 'top level'}: expected an object")
    if key not in obj:
        raise Malformed(f"{where + ': ' if where else ''}missing key \"{key}\"")
    return obj[key]


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _number(value, where, finite=True, positive=False):
    if not _is_number(value):
        raise Malformed(f"{where}: expected a number, got {json.dumps(value)[:40]}")
    x = float(value)
    if finite and not np.isfinite(x):
        raise Malformed(f"{where}: expected a finite number, got {value}")
    if positive and not x > 0:
        raise Malformed(f"{where}: expected a positive number, got {value}")
    return x


def _integer(value, where):
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise Malformed(f"{where}: expected a positive integer, got {json.dumps(value)[:40]}")
    return value


def _vector(value, n, where, what, null_as=None):
    """A list of n finite numbers (null allowed, and replaced, if null_as is set)."""
    if not isinstance(value, list):
        raise Malformed(f"{where}: expected a list of {n} numbers")
    if len(value) != n:
        raise Malformed(f"{where}: {len(value)} entries, expected {n} ({what})")
    out = np.empty(n)
    for i, x in enumerate(value):
        if x is None and null_as is not None:
            out[i] = null_as
        else:
            out[i] = _number(x, f"{where}[{i}]")
    return out


def _matrix(value, rows, cols, where, what):
    if not isinstance(value, list):
        raise Malformed(f"{where}: expected a list of {rows} rows")
    if len(value) != rows:
        raise Malformed(f"{where}: {len(value)} rows, expected {rows} ({what})")
    return np.array([_vector(r, cols, f"{where}[{i}]", what) for i, r in enumerate(value)])


def load_export(path):
    """Reads and validates one export; returns a dict of numpy arrays and the
    instances (a list of dicts of numpy arrays). Raises Malformed."""
    try:
        with open(path) as f:
            doc = json.load(f)
    except OSError as e:
        raise Malformed(f"cannot read: {e.strerror}")
    except ValueError as e:
        raise Malformed(f"not JSON: {e}")
    fmt = _key(doc, "format", "")
    if fmt != FORMAT:
        raise Malformed(f"format is {json.dumps(fmt)[:60]}, expected \"{FORMAT}\"")
    spec = _key(doc, "spec", "")
    if not isinstance(spec, str):
        raise Malformed("spec: expected a string")
    n, nx, nu, nc = (_integer(_key(doc, k, ""), k) for k in ("horizon", "nx", "nu", "nc"))
    nv, nz = n * nu, n * nc
    e = {"path": path, "spec": spec, "horizon": n, "nx": nx, "nu": nu, "nc": nc}
    e["H"] = _matrix(_key(doc, "H", ""), nv, nv, "H", "horizon*nu")
    e["C"] = _matrix(_key(doc, "C", ""), nz, nv, "C", "horizon*nc x horizon*nu")
    e["l"] = _vector(_key(doc, "l", ""), nz, "l", "horizon*nc", null_as=-np.inf)
    e["u"] = _vector(_key(doc, "u", ""), nz, "u", "horizon*nc")
    if np.any(e["l"] > e["u"]):
        i = int(np.argmax(e["l"] > e["u"]))
        raise Malformed(f"l[{i}] = {e['l'][i]} > u[{i}] = {e['u'][i]}")
    h = e["H"]
    asym = np.abs(h - h.T).max()
    if not asym <= TOL_SYMMETRIC * np.abs(h).max():
        raise Malformed(f"H is not symmetric (|H - H'|_max = {asym:.3e})")
    e["x_ref"] = _vector(_key(doc, "x_ref", ""), nx, "x_ref", "nx")
    e["u_trim"] = _vector(_key(doc, "u_trim", ""), nu, "u_trim", "nu")
    ic = _key(doc, "input_constraints", "")
    e["G"] = _matrix(_key(ic, "G", "input_constraints"), nc, nu, "input_constraints.G", "nc x nu")
    e["h"] = _vector(_key(ic, "h", "input_constraints"), nc, "input_constraints.h", "nc")
    admm = _key(doc, "admm", "")
    e["admm"] = {k: _number(_key(admm, k, "admm"), f"admm.{k}")
                 for k in ("rho", "alpha", "momentum", "start", "worst_error", "median_error")}
    e["admm"]["iterations"] = _integer(_key(admm, "iterations", "admm"), "admm.iterations")
    e["admm"]["tolerance"] = _number(_key(admm, "tolerance", "admm"), "admm.tolerance",
                                     positive=True)
    instances = _key(doc, "instances", "")
    if not isinstance(instances, list):
        raise Malformed("instances: expected a list")
    if not instances:
        raise Malformed("instances: empty, nothing to check")
    e["instances"] = []
    for i, ins in enumerate(instances):
        w = f"instances[{i}]"
        cl = _key(ins, "clarabel", w)
        ad = _key(ins, "admm", w)
        status = _key(cl, "status", f"{w}.clarabel")
        if not isinstance(status, str):
            raise Malformed(f"{w}.clarabel.status: expected a string")
        adstatus = _key(ad, "status", f"{w}.admm")
        if not isinstance(adstatus, str):
            raise Malformed(f"{w}.admm.status: expected a string")
        e["instances"].append({
            "x0": _vector(_key(ins, "x0", w), nx, f"{w}.x0", "nx"),
            "dx0": _vector(_key(ins, "dx0", w), nx, f"{w}.dx0", "nx"),
            "q": _vector(_key(ins, "q", w), nv, f"{w}.q", "horizon*nu"),
            "clarabel_status": status,
            "clarabel_dU": _vector(_key(cl, "dU", f"{w}.clarabel"), nv, f"{w}.clarabel.dU",
                                   "horizon*nu"),
            "clarabel_u0": _vector(_key(cl, "u0", f"{w}.clarabel"), nu, f"{w}.clarabel.u0", "nu"),
            "admm_dU": _vector(_key(ad, "dU", f"{w}.admm"), nv, f"{w}.admm.dU", "horizon*nu"),
            "admm_u0": _vector(_key(ad, "u0", f"{w}.admm"), nu, f"{w}.admm.u0", "nu"),
            "admm_iterations": _integer(_key(ad, "iterations", f"{w}.admm"),
                                        f"{w}.admm.iterations"),
            "admm_status": adstatus,
        })
    return e


def load_all(paths, prog):
    """Loads every file, or exits 2 with a one-line message on the first malformed one."""
    exports = []
    for p in paths:
        try:
            exports.append(load_export(p))
        except Malformed as err:
            print(f"{prog}: {p}: malformed export: {err}", file=sys.stderr)
            sys.exit(2)
    return exports


def osqp_data(e):
    """OSQP's (P, A, l, u): the upper triangle of H and C as CSC, l with -inf."""
    p = spa.csc_matrix(np.triu(e["H"]))
    a = spa.csc_matrix(e["C"])
    return p, a, e["l"].copy(), e["u"].copy()


def osqp_solve_tight(osqp, data, q):
    """Solves one instance afresh at the tightest eps of the ladder that OSQP
    reports "solved"; returns (result, eps) with the last try if none did."""
    p, a, l, u = data
    for eps in OSQP_EPS_LADDER:
        solver = osqp.OSQP()
        # OSQP prints some polishing notes through sys.stdout even with verbose off.
        with contextlib.redirect_stdout(io.StringIO()):
            solver.setup(p, q, a, l, u, eps_abs=eps, eps_rel=eps, polishing=True,
                         polish_refine_iter=3, max_iter=OSQP_MAX_ITER, warm_starting=False,
                         verbose=False)
            res = solver.solve(raise_error=False)
        if res.info.status_val == osqp.SolverStatus.OSQP_SOLVED:
            break
    return res, eps


def feasibility_f32(g, h, u0):
    """Max over rows of (G u0 - h)_i / (1 + |h_i| + sum_j |G_ij u0_j|)."""
    return float(np.max((g @ u0 - h) / (1 + np.abs(h) + np.abs(g) @ np.abs(u0))))


def clarabel_rows(c, l, u, du):
    """Max over rows of the violation of l <= C dU <= u, each relative to 1 + |bound|."""
    cu = c @ du
    worst = np.max((cu - u) / (1 + np.abs(u)))
    fin = np.isfinite(l)
    if fin.any():
        worst = max(worst, np.max((l[fin] - cu[fin]) / (1 + np.abs(l[fin]))))
    return float(worst)


def check_instance(osqp, e, data, ins):
    """Checks one instance; returns (values, problems)."""
    nu = e["nu"]
    tol_admm = e["admm"]["tolerance"]
    res, eps = osqp_solve_tight(osqp, data, ins["q"])
    v = {"eps": eps, "polished": res.info.status_polish == 1, "iter": res.info.iter}
    problems = []
    if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
        problems.append(f"OSQP status \"{res.info.status}\" after {res.info.iter} iterations "
                        f"at eps {eps:.0e}")
    if ins["clarabel_status"] != "Solved":
        problems.append(f"Clarabel status \"{ins['clarabel_status']}\"")
    du_ref = ins["clarabel_dU"]
    du = np.asarray(res.x, dtype=float)
    if not np.all(np.isfinite(du)):
        du = np.full_like(du_ref, np.nan)
    v["dU"] = np.abs(du - du_ref).max() / max(1.0, np.abs(du_ref).max())
    if not v["dU"] <= TOL_DU:
        problems.append(f"|dU_osqp - dU_clarabel| = {v['dU']:.3e} > {TOL_DU:.0e} (relative)")
    u0_osqp = e["u_trim"] + du[:nu]
    v["u0"] = np.abs(ins["admm_u0"] - u0_osqp).max()
    if not v["u0"] <= tol_admm:
        problems.append(f"|u0_admm - u0_osqp| = {v['u0']:.3e} > tolerance {tol_admm:.3e}")
    v["G"] = feasibility_f32(e["G"], e["h"], ins["admm_u0"])
    if not v["G"] <= TOL_FEASIBLE_F32:
        problems.append(f"ADMM u0 violates G u <= h by {v['G']:.3e} (relative) "
                        f"> {TOL_FEASIBLE_F32:.0e}")
    v["C"] = clarabel_rows(e["C"], e["l"], e["u"], du_ref)
    if not v["C"] <= TOL_CLARABEL_ROWS:
        problems.append(f"Clarabel dU violates l <= C dU <= u by {v['C']:.3e} (relative) "
                        f"> {TOL_CLARABEL_ROWS:.0e}")
    slack = e["u"] - e["C"] @ du_ref
    v["active"] = bool(np.any(slack <= TOL_ACTIVE * (1 + np.abs(e["u"]))))
    dx = np.abs(ins["dx0"] - (ins["x0"] - e["x_ref"])).max(initial=0.0)
    dx_scale = 1 + np.abs(ins["x0"]).max() + np.abs(e["x_ref"]).max()
    if not dx <= TOL_CONSISTENT * dx_scale:
        problems.append(f"dx0 differs from x0 - x_ref by {dx:.3e}")
    du0 = np.abs(ins["clarabel_u0"] - (e["u_trim"] + du_ref[:nu])).max()
    if not du0 <= TOL_CONSISTENT * (1 + np.abs(ins["clarabel_u0"]).max()):
        problems.append(f"clarabel.u0 differs from u_trim + clarabel.dU[0:nu] by {du0:.3e}")
    return v, problems


def worst(values, key):
    xs = [v[key] for v in values]
    return float(np.max(xs)) if not any(np.isnan(xs)) else float("nan")


def check_file(osqp, e):
    """Checks every instance of one export; prints failures and the summary line.
    Returns (passed, failed)."""
    name = os.path.basename(e["path"])
    data = osqp_data(e)
    values, failed = [], 0
    for i, ins in enumerate(e["instances"]):
        v, problems = check_instance(osqp, e, data, ins)
        values.append(v)
        if problems:
            failed += 1
            if failed <= MAX_PRINTED_FAILURES:
                print(f"FAIL {name}[{i}] (admm status \"{ins['admm_status']}\", "
                      f"{ins['admm_iterations']} iterations): " + "; ".join(problems), flush=True)
    if failed > MAX_PRINTED_FAILURES:
        print(f"FAIL {name}: {failed - MAX_PRINTED_FAILURES} more failing instances not shown")
    count = len(values)
    errs = np.array([v["u0"] for v in values])
    tol = e["admm"]["tolerance"]
    eps_used = max(v["eps"] for v in values)
    loose = sum(v["eps"] > OSQP_EPS_LADDER[0] for v in values)
    eps_note = f"{OSQP_EPS_LADDER[0]:.0e}"
    if loose:
        eps_note += f" ({loose} at up to {eps_used:.0e})"
    status = "FAIL" if failed else "ok  "
    print(f"{status} {name}: N={e['horizon']} nx={e['nx']} nu={e['nu']} nc={e['nc']}, "
          f"{count} instances ({failed} failed); "
          f"dU vs Clarabel {worst(values, 'dU'):.2e} (tol {TOL_DU:.0e}); "
          f"ADMM u0 vs OSQP worst {np.max(errs):.2e} median {np.median(errs):.2e} "
          f"(tol {tol:.2e}; recorded worst {e['admm']['worst_error']:.2e} "
          f"median {e['admm']['median_error']:.2e}); "
          f"ADMM G u0 - h {max(0.0, worst(values, 'G')):.2e} (tol {TOL_FEASIBLE_F32:.0e}); "
          f"Clarabel l <= C dU <= u {max(0.0, worst(values, 'C')):.2e} "
          f"(tol {TOL_CLARABEL_ROWS:.0e}); "
          f"active constraint in {sum(v['active'] for v in values)}/{count}; "
          f"OSQP eps {eps_note}, polished {sum(v['polished'] for v in values)}/{count}, "
          f"iterations <= {max(v['iter'] for v in values)}", flush=True)
    return count - failed, failed


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+", metavar="FILE", help="a `gainsched mpc --export-qp` file")
    args = ap.parse_args()
    exports = load_all(args.files, "check_osqp.py")
    import osqp
    import scipy

    print(f"OSQP {osqp.__version__} (numpy {np.__version__}, scipy {scipy.__version__}), "
          f"eps {OSQP_EPS_LADDER[0]:.0e} with polishing; tolerances: dU {TOL_DU:.0e} relative, "
          f"ADMM u0 the recorded admm.tolerance, G u0 <= h {TOL_FEASIBLE_F32:.0e} relative, "
          f"l <= C dU <= u {TOL_CLARABEL_ROWS:.0e} relative", flush=True)
    passed = failed = 0
    for e in exports:
        p, f = check_file(osqp, e)
        passed += p
        failed += f
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
