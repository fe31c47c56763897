#!/usr/bin/env python3
"""Cross-check of the MPC QP exports of `gainsched mpc --export-qp` against OSQP.

Run from the repository root, after `bash tests/python/venv.sh`, on one or
more export files (for instance the spec's blocks and a longer blocking):

    target/release/gainsched mpc schedules/robofly-envelope.toml \\
        --export-qp target/mpc-qp-spec.json --samples 200
    target/py-venv/bin/python tests/python/check_osqp.py target/mpc-qp-spec.json [FILE ...]

An export (format "gainsched-mpc-qp/3", or /2, read alike) holds the MPC QP of one operating
point in the corrections c (N*nu variables, one correction of nu inputs per
move block) to the loop's LQR u = u_trim + c_j - K dx:

    minimize   1/2 c'Hc + penalty * sum_{r in soft} max(0, A_r c - b_r)
    subject to A_r c <= b_r   for every row r not in `soft`,

with H, A, E, K, `soft`, `state_rows` and `penalty` at the top level and,
for each sampled initial state x0, dx0 = x0 - x_ref, b = bounds - E dx0, the
flag `state_active` (Clarabel has a state row at its bound), Clarabel's
solution (status, c, first input u0, objective, state_violation) and the
runtime ADMM's answer (first input u0 after the runtime's exact projection
onto the input limits G u <= h, its plan of N corrections, iterations,
status). The first input of a plan c is u_trim + c[0:nu] - K dx0.
Format 3 adds `plant`: the control tick's A_d, B_d, the weights Q, R and the
DARE solution P (SI, deviations from x_ref and u_trim) the QP is condensed
from (codegen/src/design/mpc/json.rs); format 2 files, which lack it, are
read as before (the plant checks below are skipped).

Each instance is solved again by OSQP, set up afresh for every instance
(scipy.sparse CSC; OSQP reads only the upper triangle of P), as a QP in
(c, tau) with one slack per soft row:

    minimize   1/2 c'Hc + sum_r tau_r
    subject to (A_r c - tau_r / penalty) / a_r <= b_r / a_r   (r in soft)
               A_r c / a_r <= b_r / a_r                       (the other rows)
               0 <= tau_r                                     (r in soft)

that is the slack s_r = tau_r / penalty >= 0 (rows A_r c - s_r <= b_r, cost
penalty * s_r), measured in cost units (tau_r is the penalty paid on row
r), and every row divided by its largest coefficient a_r = |A_r|_inf, as
Clarabel's host solve scales its rows. Both are exact reformulations; they
keep the penalty (~3e7 per unit of a state row) and the state rows'
coefficients (~1e-3 per V) out of OSQP's data, whose cost and residuals
would otherwise be dominated by them: with the raw slacks s_r and cost
penalty * s_r, OSQP stops at the iteration limit on most instances of the
shipped exports. The settings:

    eps_abs = eps_rel = 1e-10, polishing on (polish_refine_iter 3),
    max_iter 100,000, scaling 0 (the rows and slacks are equilibrated
    above; OSQP's Ruiz scaling on top of that leaves a few instances of the
    shipped exports short of 1e-10 after 100,000 iterations), no time limit
    (OSQP's default time_limit of 1e10 s; 0 is rejected by OSQP),
    warm_starting off, verbose off, the rest OSQP's defaults (rho 0.1,
    sigma 1e-6, alpha 1.6, adaptive rho every 50 iterations, which is
    iteration based, so deterministic).

If OSQP does not report "solved" at 1e-10, the same instance is solved again
at 1e-9 and then 1e-8 (the loosest eps used is printed per file); an instance
that is not "solved" at 1e-8 fails. Checks per instance, with the tolerances
and their origin (u0_osqp = u_trim + c_osqp[0:nu] - K dx0; J(c) the
objective above; tol_c = 1e-9 cond(H) max(1, |c_clarabel|_inf)):

1. OSQP's status is "solved" and Clarabel's exported status is "Solved";
2. |c_osqp - c_clarabel|_inf <= tol_c: both solvers stop at 1e-10 (OSQP's
   eps, Clarabel's gap and feasibility tolerances in the host solve), i.e.
   a KKT residual of about 1e-10 |Hc|; H >= lambda_min(H) I turns it into
   an error in c of at most 1e-10 cond(H) |c|, and 1e-9 leaves a factor 10
   for the two solvers together. The tolerance is relative to the data
   (H and c), not to the penalty: the slacks above take the penalty out of
   OSQP's residuals. cond(H) is printed per file;
3. |u0_osqp - u0_clarabel|_inf <= tol_c + 1e-12 (1 + |u_trim|_inf +
   |K dx0|_inf): the error of c[0:nu] and the rounding of the sum;
4. |u0_admm - u0_osqp|_inf <= admm.tolerance: the tolerance recorded in the
   export, the accuracy on the first input that the generator claims for
   its ADMM settings;
5. G u0_admm - h <= 1e-5 (1 + |h_i| + sum_j |G_ij u0_admm_j|) per row: the
   runtime's f32 feasibility tolerance (runtime/src/constraints.rs);
6. |J(c_osqp) - clarabel.objective| <= 2e-9 cond(H) (1 + |objective|) +
   penalty * sum_{r in soft} 1e-12 (1 + |b_r| + sum_j |A_rj c_j|): J is
   first order in c, so its relative error is about twice that of c (check
   2); the exact penalty multiplies a rounding-level residual of a soft row
   (1e-12 of its terms; Clarabel's recorded state_violation is at most
   ~5e-14 on the shipped exports) by the penalty;
7. A_r c_clarabel <= b_r + 1e-7 (1 + |b_r|) on every hard row: Clarabel's
   solution meets the hard rows (the exporter's own threshold for an active
   row);
8. the export is self-consistent: dx0 = x0 - x_ref to 1e-6 (1 + |x0|_inf +
   |x_ref|_inf); clarabel.u0 = u_trim + clarabel.c[0:nu] - K dx0 to 1e-6
   (1 + |u0|_inf + |K dx0|_inf); clarabel.objective = J(clarabel.c) to
   1e-10 (1 + |objective|) + the penalty term of check 6;
   clarabel.state_violation = max(0, max over state rows of A_r c - b_r)
   to 1e-12 (1 + |b|_inf): one operation each, so rounding level even if
   the exporter did it in f32 (1e-6), or in f64 in the same formula (the
   others); catches a wrong or a missing term;
9. the ADMM's u0 is its plan's first input: |u0_admm - proj(u_trim +
   plan[0] - K dx0)|_inf <= 1e-5 (1 + |u_trim|_inf + |plan[0]|_inf +
   max_i sum_j |K_ij dx0_j|), proj the Euclidean projection onto G u <= h
   (as the runtime's): the runtime computes it in f32, so the f32
   tolerance of check 5 (skipped when the plan is empty, a fallback);
10. `state_active` agrees with OSQP: with g = max over the state rows of
   (A_r c_osqp - b_r) / (1 + |b_r|), an instance flagged active needs
   g >= -1e-6, one flagged inactive g < -1e-8: the exporter's threshold
   1e-7 (host.rs), with a factor 10 either way for the two solvers'
   differences (an instance is counted as "active as OSQP sees it" at
   g >= -1e-7).

Checks per file: at least 200 instances, at least 30 % of them with
`state_active` true (the MPC's state rows must matter in the sample: the
issue's requirement); `soft` a subset of `state_rows` (actuator rows are
always hard); the bounds b + E dx0 the same for every instance to 1e-12
(1 + |b_r| + sum_j |E_rj dx0_j|) (b is bounds - E dx0 with bounds fixed by
the reference); and for each row i of the input limits, a hard row r with
A_r = [G_i, 0, ..., 0], E_r = -G_i K and bound max(0, h_i - G_i u_trim) to
1e-9 (1 + |G_i| + |G_i K|): the first block's actuator rows are G (u_trim +
c[0:nu] - K dx0) <= h, the first input the checks use. With a plant (format
3), W = R + B_d'P B_d: the DARE residual |A_d'P A_d - P - A_d'P B_d W^-1
B_d'P A_d + Q|_F <= 1e-9 (|A_d'P A_d|_F + |P|_F + |Q|_F), K = W^-1 B_d'P
A_d and H = 2 blkdiag(m_j W) to 1e-9 relative to their largest entry: the
plant is the one the QP was condensed from (predict.rs).

Prints one line per failing instance (at most 10 per file; with --verbose a
line for every instance, with its active state rows), one summary line per
file (instances, the worst value of each check, OSQP's eps, polishing and
iterations, ADMM's observed worst and median |u0_admm - u0_osqp| next to the
worst_error and median_error the export records, for information), a line
on the state rows (the file's `state_rows` and `soft` as index ranges, the
share with `state_active` per the file and with an active state row per
OSQP, the largest state-row violation of Clarabel's and OSQP's solutions
and the ADMM plan's, next to the export's worst_state_excess and
state_tolerance, for information), and ends with `N passed, M failed` over
all instances (a failed file check counts as one failure). Exits 1 if any
instance or file check failed, 2 with a one-line message if a file is
malformed (unreadable or not JSON, wrong "format", a missing key, a wrong
dimension, a non-finite number where a finite one is needed, a row index
out of range, no instances, H not symmetric); all files are read and
validated before any is checked. Deterministic: OSQP's iteration depends
only on the data and the settings.
"""

import argparse
import contextlib
import io
import itertools
import json
import os
import sys

import numpy as np
import scipy.sparse as spa

FORMAT = "gainsched-mpc-qp/3"
FORMATS = ("gainsched-mpc-qp/2", FORMAT)  # what load_export reads; 3 adds `plant`
OSQP_EPS_LADDER = (1e-10, 1e-9, 1e-8)  # tried in turn until OSQP reports "solved"
OSQP_MAX_ITER = 100_000
TOL_C_EPS = 1e-9  # tol_c = TOL_C_EPS cond(H) max(1, |c_clarabel|_inf)
TOL_ROUND = 1e-12  # rounding level of a sum of f64 terms, relative to their magnitudes
TOL_FEASIBLE_F32 = 1e-5  # runtime's f32 feasibility tolerance (relative)
TOL_CLARABEL_ROWS = 1e-7  # hard rows of Clarabel's c, relative to 1 + |b_r|
TOL_ACTIVE = 1e-7  # the exporter's: a row is active if A_r c - b_r >= -TOL_ACTIVE (1 + |b_r|)
ACTIVE_MARGIN = 10.0  # state_active vs OSQP: the threshold may be off by this factor
TOL_CONSISTENT = 1e-6  # dx0 = x0 - x_ref, clarabel.u0 = u_trim + c[0:nu] - K dx0 (f32 level)
TOL_CONSISTENT_J = 1e-10  # clarabel.objective = J(clarabel.c), same formula in f64
TOL_SYMMETRIC = 1e-9  # |H - H'|_max <= TOL_SYMMETRIC |H|_max
TOL_INPUT_ROWS = 1e-9  # the first block's actuator rows vs G, h, K, u_trim
TOL_PLANT = 1e-9  # format 3: DARE residual, K and H from the plant (relative)
MIN_INSTANCES = 200
MIN_STATE_ACTIVE_SHARE = 0.30
MAX_PRINTED_FAILURES = 10  # per file
MAX_PROJECTION_SETS = 100_000  # active sets the exact input projection may enumerate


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


def _integer(value, where, minimum=1):
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        kind = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise Malformed(f"{where}: expected {kind}, got {json.dumps(value)[:40]}")
    return value


def _string(value, where):
    if not isinstance(value, str):
        raise Malformed(f"{where}: expected a string")
    return value


def _vector(value, n, where, what):
    """A list of n finite numbers."""
    if not isinstance(value, list):
        raise Malformed(f"{where}: expected a list of {n} numbers")
    if len(value) != n:
        raise Malformed(f"{where}: {len(value)} entries, expected {n} ({what})")
    return np.array([_number(x, f"{where}[{i}]") for i, x in enumerate(value)], dtype=float)


def _matrix(value, rows, cols, where, what):
    if not isinstance(value, list):
        raise Malformed(f"{where}: expected a list of {rows} rows")
    if len(value) != rows:
        raise Malformed(f"{where}: {len(value)} rows, expected {rows} ({what})")
    if rows == 0:
        return np.zeros((0, cols))
    return np.array([_vector(r, cols, f"{where}[{i}]", what) for i, r in enumerate(value)])


def _rows(value, nr, where):
    """A list of distinct row indices in [0, nr), as a sorted int array."""
    if not isinstance(value, list):
        raise Malformed(f"{where}: expected a list of row indices")
    out = []
    for i, r in enumerate(value):
        if not isinstance(r, int) or isinstance(r, bool) or not 0 <= r < nr:
            raise Malformed(f"{where}[{i}]: expected a row index in 0..{nr - 1}, "
                            f"got {json.dumps(r)[:40]}")
        out.append(r)
    if len(set(out)) != len(out):
        raise Malformed(f"{where}: repeated row index")
    return np.array(sorted(out), dtype=int)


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
    if fmt not in FORMATS:
        raise Malformed(f"format is {json.dumps(fmt)[:60]}, expected one of "
                        + ", ".join(f'"{f}"' for f in FORMATS))
    spec = _string(_key(doc, "spec", ""), "spec")
    point = _string(_key(doc, "point", ""), "point")
    blocks = _key(doc, "blocks", "")
    if not isinstance(blocks, list) or not blocks:
        raise Malformed("blocks: expected a non-empty list of block lengths")
    blocks = [_integer(b, f"blocks[{j}]") for j, b in enumerate(blocks)]
    n = len(blocks)
    every = _integer(_key(doc, "every", ""), "every")
    nx, nu = (_integer(_key(doc, k, ""), k) for k in ("nx", "nu"))
    nv = n * nu
    e = {"path": path, "format": fmt, "spec": spec, "point": point, "blocks": blocks,
         "horizon": n, "every": every, "nx": nx, "nu": nu, "nv": nv, "plant": None}
    if fmt == FORMAT:
        pl = _key(doc, "plant", "")
        e["plant"] = {k: _matrix(_key(pl, k, "plant"), r, c, f"plant.{k}", w)
                      for k, r, c, w in (("A_d", nx, nx, "nx x nx"), ("B_d", nx, nu, "nx x nu"),
                                         ("Q", nx, nx, "nx x nx"), ("R", nu, nu, "nu x nu"),
                                         ("P", nx, nx, "nx x nx"))}
    for k, m in (("states", nx), ("inputs", nu)):
        names = _key(doc, k, "")
        if not isinstance(names, list) or len(names) != m:
            raise Malformed(f"{k}: expected a list of {m} names")
        e[k] = [_string(s, f"{k}[{i}]") for i, s in enumerate(names)]
    e["H"] = _matrix(_key(doc, "H", ""), nv, nv, "H", "blocks*nu")
    a = _key(doc, "A", "")
    if not isinstance(a, list) or not a:
        raise Malformed("A: expected a non-empty list of rows")
    nr = len(a)
    e["nr"] = nr
    e["A"] = _matrix(a, nr, nv, "A", "rows x blocks*nu")
    e["E"] = _matrix(_key(doc, "E", ""), nr, nx, "E", "rows of A x nx")
    e["K"] = _matrix(_key(doc, "K", ""), nu, nx, "K", "nu x nx")
    h = e["H"]
    asym = np.abs(h - h.T).max()
    if not asym <= TOL_SYMMETRIC * np.abs(h).max():
        raise Malformed(f"H is not symmetric (|H - H'|_max = {asym:.3e})")
    e["soft"] = _rows(_key(doc, "soft", ""), nr, "soft")
    e["state_rows"] = _rows(_key(doc, "state_rows", ""), nr, "state_rows")
    e["penalty"] = _number(_key(doc, "penalty", ""), "penalty", positive=len(e["soft"]) > 0)
    e["x_ref"] = _vector(_key(doc, "x_ref", ""), nx, "x_ref", "nx")
    e["u_trim"] = _vector(_key(doc, "u_trim", ""), nu, "u_trim", "nu")
    ic = _key(doc, "input_constraints", "")
    hv = _key(ic, "h", "input_constraints")
    if not isinstance(hv, list) or not hv:
        raise Malformed("input_constraints.h: expected a non-empty list of numbers")
    nc = len(hv)
    e["nc"] = nc
    e["G"] = _matrix(_key(ic, "G", "input_constraints"), nc, nu, "input_constraints.G", "nc x nu")
    e["h"] = _vector(hv, nc, "input_constraints.h", "nc")
    admm = _key(doc, "admm", "")
    e["admm"] = {k: _number(_key(admm, k, "admm"), f"admm.{k}")
                 for k in ("rho", "sigma", "alpha", "state_tolerance", "worst_error",
                           "median_error", "worst_state_excess", "hard_share")}
    e["admm"]["iterations"] = _integer(_key(admm, "iterations", "admm"), "admm.iterations")
    e["admm"]["tolerance"] = _number(_key(admm, "tolerance", "admm"), "admm.tolerance",
                                     positive=True)
    e["admm"]["precision"] = _string(_key(admm, "precision", "admm"), "admm.precision")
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
        active = _key(ins, "state_active", w)
        if not isinstance(active, bool):
            raise Malformed(f"{w}.state_active: expected true or false")
        plan = _key(ad, "plan", f"{w}.admm")
        if not isinstance(plan, list) or len(plan) not in (0, n):
            raise Malformed(f"{w}.admm.plan: expected {n} corrections of {nu} (or none)")
        e["instances"].append({
            "x0": _vector(_key(ins, "x0", w), nx, f"{w}.x0", "nx"),
            "dx0": _vector(_key(ins, "dx0", w), nx, f"{w}.dx0", "nx"),
            "b": _vector(_key(ins, "b", w), nr, f"{w}.b", "rows of A"),
            "state_active": active,
            "clarabel_status": _string(_key(cl, "status", f"{w}.clarabel"),
                                       f"{w}.clarabel.status"),
            "clarabel_c": _vector(_key(cl, "c", f"{w}.clarabel"), nv, f"{w}.clarabel.c",
                                  "blocks*nu"),
            "clarabel_u0": _vector(_key(cl, "u0", f"{w}.clarabel"), nu, f"{w}.clarabel.u0", "nu"),
            "clarabel_objective": _number(_key(cl, "objective", f"{w}.clarabel"),
                                          f"{w}.clarabel.objective"),
            "clarabel_state_violation": _number(_key(cl, "state_violation", f"{w}.clarabel"),
                                                f"{w}.clarabel.state_violation"),
            "admm_u0": _vector(_key(ad, "u0", f"{w}.admm"), nu, f"{w}.admm.u0", "nu"),
            "admm_plan": _matrix(plan, len(plan), nu, f"{w}.admm.plan", "blocks x nu"),
            "admm_iterations": _integer(_key(ad, "iterations", f"{w}.admm"),
                                        f"{w}.admm.iterations", minimum=0),
            "admm_status": _string(_key(ad, "status", f"{w}.admm"), f"{w}.admm.status"),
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


class OsqpQp:
    """OSQP's data for an export (see the module docs): variables (c, tau),
    rows [A / a; tau >= 0]; only the upper bounds depend on the instance."""

    def __init__(self, e):
        nv, nr = e["nv"], e["nr"]
        soft = e["soft"]
        ns = len(soft)
        a = e["A"]
        scale = np.abs(a).max(axis=1)
        scale[~(scale > 0)] = 1.0
        self.nv, self.nr, self.ns = nv, nr, ns
        self.row_scale = scale
        p = np.zeros((nv + ns, nv + ns))
        p[:nv, :nv] = e["H"]
        big = np.zeros((nr + ns, nv + ns))
        big[:nr, :nv] = a / scale[:, None]
        if ns:
            big[soft, nv + np.arange(ns)] = -1.0 / (e["penalty"] * scale[soft])
            big[nr:, nv:] = np.eye(ns)
        self.P = spa.csc_matrix(np.triu(p))
        self.A = spa.csc_matrix(big)
        self.q = np.concatenate([np.zeros(nv), np.ones(ns)])
        self.l = np.concatenate([np.full(nr, -np.inf), np.zeros(ns)])

    def upper(self, b):
        return np.concatenate([b / self.row_scale, np.full(self.ns, np.inf)])


def osqp_solve_tight(osqp, qp, b):
    """Solves one instance afresh at the tightest eps of the ladder that OSQP
    reports "solved"; returns (result, eps) with the last try if none did."""
    for eps in OSQP_EPS_LADDER:
        solver = osqp.OSQP()
        # OSQP prints some polishing notes through sys.stdout even with verbose off.
        with contextlib.redirect_stdout(io.StringIO()):
            solver.setup(qp.P, qp.q, qp.A, qp.l, qp.upper(b), eps_abs=eps, eps_rel=eps,
                         polishing=True, polish_refine_iter=3, max_iter=OSQP_MAX_ITER,
                         scaling=0, warm_starting=False, verbose=False)
            res = solver.solve(raise_error=False)
        if res.info.status_val == osqp.SolverStatus.OSQP_SOLVED:
            break
    return res, eps


def project_inputs(g, h, v):
    """The Euclidean projection of v onto {u : G u <= h}, exact: the KKT
    point of the active set (at most nu linearly independent rows, tried by
    size) whose multipliers are >= 0 and that meets every row. Returns None
    if no active set qualifies (infeasible limits)."""
    nc, nu = g.shape
    tol = 1e-12 * (1 + np.abs(h) + np.abs(g) @ np.abs(v))
    if np.all(g @ v - h <= tol):
        return v.copy()
    sets = sum(len(list(itertools.combinations(range(nc), k))) for k in range(1, nu + 1)) \
        if nc <= 24 else MAX_PROJECTION_SETS + 1
    if sets > MAX_PROJECTION_SETS:
        raise ValueError(f"input limits too large for the exact projection ({nc} rows)")
    for k in range(1, min(nu, nc) + 1):
        for w in itertools.combinations(range(nc), k):
            gw = g[list(w)]
            gram = gw @ gw.T
            if np.linalg.matrix_rank(gram) < k:
                continue
            lam = np.linalg.solve(gram, gw @ v - h[list(w)])
            u = v - gw.T @ lam
            if np.all(lam >= -1e-12 * (1 + np.abs(lam).max())) and \
                    np.all(g @ u - h <= 1e-12 * (1 + np.abs(h) + np.abs(g) @ np.abs(u))):
                return u
    return None


def feasibility_f32(g, h, u0):
    """Max over rows of (G u0 - h)_i / (1 + |h_i| + sum_j |G_ij u0_j|)."""
    return float(np.max((g @ u0 - h) / (1 + np.abs(h) + np.abs(g) @ np.abs(u0))))


def objective(e, c, b):
    """J(c) = 1/2 c'Hc + penalty * sum over soft rows of max(0, A_r c - b_r)."""
    soft = e["soft"]
    viol = np.maximum(0.0, (e["A"][soft] @ c - b[soft])) if len(soft) else np.zeros(0)
    return float(0.5 * c @ e["H"] @ c + e["penalty"] * viol.sum())


def penalty_rounding(e, c, b):
    """penalty * sum over soft rows of TOL_ROUND (1 + |b_r| + sum_j |A_rj c_j|)."""
    soft = e["soft"]
    if not len(soft):
        return 0.0
    mag = 1 + np.abs(b[soft]) + np.abs(e["A"][soft]) @ np.abs(c)
    return float(e["penalty"] * TOL_ROUND * mag.sum())


def state_gap(e, c, b):
    """Max over the state rows of (A_r c - b_r) / (1 + |b_r|), and the rows
    within TOL_ACTIVE of their bound (-inf and none without state rows)."""
    sr = e["state_rows"]
    if not len(sr):
        return -np.inf, []
    g = (e["A"][sr] @ c - b[sr]) / (1 + np.abs(b[sr]))
    return float(g.max()), [int(r) for r, x in zip(sr, g) if x >= -TOL_ACTIVE]


def state_excess(e, c, b):
    """Largest violation of a state row, in the row's units (0 if none)."""
    sr = e["state_rows"]
    if not len(sr):
        return 0.0
    return float(max(0.0, (e["A"][sr] @ c - b[sr]).max()))


def check_instance(osqp, e, qp, ins):
    """Checks one instance; returns (values, problems)."""
    nu = e["nu"]
    tol_admm = e["admm"]["tolerance"]
    b, dx0 = ins["b"], ins["dx0"]
    kdx = e["K"] @ dx0
    res, eps = osqp_solve_tight(osqp, qp, b)
    v = {"eps": eps, "polished": res.info.status_polish == 1, "iter": res.info.iter}
    problems = []
    if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
        problems.append(f"OSQP status \"{res.info.status}\" after {res.info.iter} iterations "
                        f"at eps {eps:.0e}")
    if ins["clarabel_status"] != "Solved":
        problems.append(f"Clarabel status \"{ins['clarabel_status']}\"")
    c_ref = ins["clarabel_c"]
    c = np.asarray(res.x, dtype=float)[:e["nv"]]
    if not np.all(np.isfinite(c)):
        c = np.full_like(c_ref, np.nan)
    tol_c = e["tol_c_rel"] * max(1.0, np.abs(c_ref).max())
    dc = np.abs(c - c_ref).max()
    v["c"] = dc / tol_c
    v["c_rel"] = dc / max(1.0, np.abs(c_ref).max())
    if not dc <= tol_c:
        problems.append(f"|c_osqp - c_clarabel| = {dc:.3e} > {tol_c:.3e}")
    u0_osqp = e["u_trim"] + c[:nu] - kdx
    du0 = np.abs(u0_osqp - ins["clarabel_u0"]).max()
    tol_u0 = tol_c + TOL_ROUND * (1 + np.abs(e["u_trim"]).max() + np.abs(kdx).max())
    v["u0_cl"] = du0 / tol_u0
    v["u0_cl_abs"] = du0
    if not du0 <= tol_u0:
        problems.append(f"|u0_osqp - u0_clarabel| = {du0:.3e} > {tol_u0:.3e}")
    v["u0"] = np.abs(ins["admm_u0"] - u0_osqp).max()
    if not v["u0"] <= tol_admm:
        problems.append(f"|u0_admm - u0_osqp| = {v['u0']:.3e} > tolerance {tol_admm:.3e}")
    v["G"] = feasibility_f32(e["G"], e["h"], ins["admm_u0"])
    if not v["G"] <= TOL_FEASIBLE_F32:
        problems.append(f"ADMM u0 violates G u <= h by {v['G']:.3e} (relative) "
                        f"> {TOL_FEASIBLE_F32:.0e}")
    j_ref = ins["clarabel_objective"]
    j_osqp = objective(e, c, b)
    pen_round = penalty_rounding(e, c_ref, b)
    tol_j = 2 * e["tol_c_rel"] * (1 + abs(j_ref)) + pen_round
    dj = abs(j_osqp - j_ref)
    v["J"] = dj / tol_j
    v["J_rel"] = dj / (1 + abs(j_ref))
    if not dj <= tol_j:
        problems.append(f"|J(c_osqp) - clarabel.objective| = {dj:.3e} > {tol_j:.3e} "
                        f"(J(c_osqp) {j_osqp:.10g}, objective {j_ref:.10g})")
    hard = np.setdiff1d(np.arange(e["nr"]), e["soft"])
    if len(hard):
        rows = (e["A"][hard] @ c_ref - b[hard]) / (1 + np.abs(b[hard]))
        v["hard"] = float(rows.max())
    else:
        v["hard"] = -np.inf
    if not v["hard"] <= TOL_CLARABEL_ROWS:
        r = int(hard[np.argmax(rows)])
        problems.append(f"Clarabel c violates hard row {r} by {v['hard']:.3e} (relative) "
                        f"> {TOL_CLARABEL_ROWS:.0e}")
    # self-consistency of the export
    dx = np.abs(dx0 - (ins["x0"] - e["x_ref"])).max(initial=0.0)
    dx_scale = 1 + np.abs(ins["x0"]).max() + np.abs(e["x_ref"]).max()
    if not dx <= TOL_CONSISTENT * dx_scale:
        problems.append(f"dx0 differs from x0 - x_ref by {dx:.3e}")
    du = np.abs(ins["clarabel_u0"] - (e["u_trim"] + c_ref[:nu] - kdx)).max()
    if not du <= TOL_CONSISTENT * (1 + np.abs(ins["clarabel_u0"]).max() + np.abs(kdx).max()):
        problems.append(f"clarabel.u0 differs from u_trim + clarabel.c[0:nu] - K dx0 by {du:.3e}")
    j_cl = objective(e, c_ref, b)
    if not abs(j_cl - j_ref) <= TOL_CONSISTENT_J * (1 + abs(j_ref)) + pen_round:
        problems.append(f"clarabel.objective {j_ref:.10g} differs from J(clarabel.c) {j_cl:.10g}")
    sv = state_excess(e, c_ref, b)
    v["sv_cl"] = sv
    if not abs(sv - ins["clarabel_state_violation"]) <= TOL_ROUND * (1 + np.abs(b).max()):
        problems.append(f"clarabel.state_violation {ins['clarabel_state_violation']:.3e} differs "
                        f"from the state rows' largest violation {sv:.3e}")
    v["sv_osqp"] = state_excess(e, c, b)
    plan = ins["admm_plan"]
    v["plan"] = 0.0
    v["sv_admm"] = 0.0
    if len(plan):
        cand = e["u_trim"] + plan[0] - kdx
        proj = project_inputs(e["G"], e["h"], cand)
        scale = (1 + np.abs(e["u_trim"]).max() + np.abs(plan[0]).max()
                 + (np.abs(e["K"]) @ np.abs(dx0)).max())
        if proj is None:
            v["plan"] = np.inf
            problems.append("the input limits G u <= h are infeasible (no projection)")
        else:
            v["plan"] = np.abs(ins["admm_u0"] - proj).max() / scale
            if not v["plan"] <= TOL_FEASIBLE_F32:
                problems.append(f"admm.u0 differs from the projected first input of admm.plan "
                                f"by {v['plan']:.3e} (relative) > {TOL_FEASIBLE_F32:.0e}")
        v["sv_admm"] = state_excess(e, plan.reshape(-1), b)
    gap, rows = state_gap(e, c, b)
    v["gap"] = gap
    v["active_rows"] = rows
    v["active_osqp"] = gap >= -TOL_ACTIVE
    if ins["state_active"] and not gap >= -TOL_ACTIVE * ACTIVE_MARGIN:
        problems.append(f"state_active is true, but OSQP's closest state row is {gap:.3e} "
                        f"(relative) from its bound")
    if not ins["state_active"] and not gap < -TOL_ACTIVE / ACTIVE_MARGIN:
        problems.append(f"state_active is false, but a state row of OSQP's solution is at "
                        f"{gap:.3e} (relative) of its bound")
    return v, problems


def check_file_data(e):
    """The per-file checks of the data; returns a list of problems."""
    problems = []
    count = len(e["instances"])
    if count < MIN_INSTANCES:
        problems.append(f"{count} instances, at least {MIN_INSTANCES} needed")
    active = sum(ins["state_active"] for ins in e["instances"])
    if active < MIN_STATE_ACTIVE_SHARE * count:
        problems.append(f"state_active in {active}/{count} instances "
                        f"({100 * active / count:.1f} %), at least "
                        f"{100 * MIN_STATE_ACTIVE_SHARE:.0f} % needed")
    extra = np.setdiff1d(e["soft"], e["state_rows"])
    if len(extra):
        problems.append(f"soft rows that are not state rows: {ranges(extra)}")
    # b = bounds - E dx0 with the same bounds for every instance
    bounds = np.array([ins["b"] + e["E"] @ ins["dx0"] for ins in e["instances"]])
    mag = np.array([1 + np.abs(ins["b"]) + np.abs(e["E"]) @ np.abs(ins["dx0"])
                    for ins in e["instances"]])
    spread = np.abs(bounds - bounds[0]) / np.maximum(mag, mag[0])
    if not spread.max() <= TOL_ROUND:
        i, r = np.unravel_index(np.argmax(spread), spread.shape)
        problems.append(f"b + E dx0 differs between instances 0 and {i} in row {r} by "
                        f"{spread.max():.3e} (relative): b is not bounds - E dx0")
    # the first block's actuator rows: G (u_trim + c[0:nu] - K dx0) <= h
    nu = e["nu"]
    hard = np.setdiff1d(np.arange(e["nr"]), e["soft"])
    want_a = np.zeros((e["nc"], e["nv"]))
    want_a[:, :nu] = e["G"]
    want_e = -e["G"] @ e["K"]
    want_b = np.maximum(0.0, e["h"] - e["G"] @ e["u_trim"])
    for i in range(e["nc"]):
        tol = TOL_INPUT_ROWS * (1 + np.abs(e["G"][i]).max() + np.abs(want_e[i]).max()
                                + abs(want_b[i]))
        found = [r for r in hard
                 if np.abs(e["A"][r] - want_a[i]).max() <= tol
                 and np.abs(e["E"][r] - want_e[i]).max() <= tol
                 and abs(bounds[0][r] - want_b[i]) <= tol]
        if not found:
            problems.append(f"no hard row is the first block's actuator row {i} "
                            f"(A_r = [G_{i}, 0], E_r = -G_{i} K, bound h_{i} - G_{i} u_trim)")
    if e["plant"] is not None:
        problems += check_plant(e)
    return problems


def check_plant(e):
    """Format 3: the plant is the one H and K were made from (see the module docs)."""
    pl = e["plant"]
    a, b, q, r, p = (pl[k] for k in ("A_d", "B_d", "Q", "R", "P"))
    w = r + b.T @ p @ b
    bpa = b.T @ p @ a
    res = a.T @ p @ a - p - bpa.T @ np.linalg.solve(w, bpa) + q
    scale = np.linalg.norm(a.T @ p @ a) + np.linalg.norm(p) + np.linalg.norm(q)
    want_h = np.kron(np.diag(2.0 * np.array(e["blocks"], dtype=float)), w)
    out = []
    for what, err, tol in (
            ("DARE residual of plant", np.linalg.norm(res), TOL_PLANT * scale),
            ("K - W^-1 B_d'P A_d", np.abs(e["K"] - np.linalg.solve(w, bpa)).max(),
             TOL_PLANT * np.abs(e["K"]).max()),
            ("H - 2 blkdiag(m_j W)", np.abs(e["H"] - want_h).max(),
             TOL_PLANT * np.abs(e["H"]).max())):
        if not err <= tol:
            out.append(f"{what}: {err:.3e} > {tol:.3e}")
    return out


def ranges(rows):
    """[0, 1, 2, 5, 7, 8] -> '0-2, 5, 7-8'."""
    rows = [int(r) for r in rows]
    if not rows:
        return "none"
    out, start, prev = [], rows[0], rows[0]
    for r in rows[1:] + [None]:
        if r is not None and r == prev + 1:
            prev = r
            continue
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
        if r is not None:
            start = prev = r
    return ", ".join(out)


def worst(values, key):
    xs = [v[key] for v in values]
    return float(np.max(xs)) if not any(np.isnan(xs)) else float("nan")


def check_file(osqp, e, verbose=False):
    """Checks one export; prints failures and the summary lines.
    Returns (passed, failed)."""
    name = os.path.basename(e["path"])
    e["cond_H"] = float(np.linalg.cond(e["H"]))
    e["tol_c_rel"] = TOL_C_EPS * e["cond_H"]
    file_problems = check_file_data(e)
    for p in file_problems:
        print(f"FAIL {name}: {p}", flush=True)
    qp = OsqpQp(e)
    values, failed = [], 0
    for i, ins in enumerate(e["instances"]):
        v, problems = check_instance(osqp, e, qp, ins)
        values.append(v)
        if problems:
            failed += 1
            if failed <= MAX_PRINTED_FAILURES:
                print(f"FAIL {name}[{i}] (admm status \"{ins['admm_status']}\", "
                      f"{ins['admm_iterations']} iterations): " + "; ".join(problems), flush=True)
        if verbose:
            print(f"  {name}[{i}]: state_active {str(ins['state_active']).lower()}, OSQP's "
                  f"active state rows [{ranges(v['active_rows'])}] (closest {v['gap']:.1e}); "
                  f"|u0_admm - u0_osqp| {v['u0']:.2e}, c vs Clarabel {v['c_rel']:.1e}; "
                  f"OSQP eps {v['eps']:.0e}, {v['iter']} iterations"
                  + ("" if v["polished"] else ", not polished")
                  + (" FAIL" if problems else ""), flush=True)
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
    status = "FAIL" if failed or file_problems else "ok  "
    print(f"{status} {name}: {e['horizon']} blocks {e['blocks']}, nx={e['nx']} nu={e['nu']} "
          f"rows={e['nr']} (soft {len(e['soft'])}), penalty {e['penalty']:.3e}, cond(H) "
          f"{e['cond_H']:.1f}; {count} instances ({failed} failed"
          + (f", {len(file_problems)} file checks failed" if file_problems else "") + "); "
          f"c vs Clarabel {worst(values, 'c_rel'):.2e} (tol {e['tol_c_rel']:.2e}, relative); "
          f"u0 vs Clarabel {worst(values, 'u0_cl_abs'):.2e} (worst/tol {worst(values, 'u0_cl'):.2f}); "
          f"J vs Clarabel {worst(values, 'J_rel'):.2e} relative (worst/tol "
          f"{worst(values, 'J'):.2f}); "
          f"ADMM u0 vs OSQP worst {np.max(errs):.2e} median {np.median(errs):.2e} "
          f"(tol {tol:.2e}; recorded worst {e['admm']['worst_error']:.2e} "
          f"median {e['admm']['median_error']:.2e}); "
          f"ADMM G u0 - h {max(0.0, worst(values, 'G')):.2e} (tol {TOL_FEASIBLE_F32:.0e}); "
          f"ADMM u0 vs its plan {worst(values, 'plan'):.2e} (tol {TOL_FEASIBLE_F32:.0e}); "
          f"Clarabel hard rows {max(0.0, worst(values, 'hard')):.2e} "
          f"(tol {TOL_CLARABEL_ROWS:.0e}); "
          f"OSQP eps {eps_note}, polished {sum(v['polished'] for v in values)}/{count}, "
          f"iterations <= {max(v['iter'] for v in values)}", flush=True)
    flagged = sum(ins["state_active"] for ins in e["instances"])
    seen = sum(v["active_osqp"] for v in values)
    differ = [i for i, (ins, v) in enumerate(zip(e["instances"], values))
              if ins["state_active"] != v["active_osqp"]]
    soft_note = "the same rows" if np.array_equal(e["soft"], e["state_rows"]) \
        else f"[{ranges(e['soft'])}]"
    print(f"     {name}: state rows [{ranges(e['state_rows'])}] ({len(e['state_rows'])} of "
          f"{e['nr']}), soft: {soft_note}; state_active {flagged}/{count} "
          f"({100 * flagged / count:.1f} %, need >= {100 * MIN_STATE_ACTIVE_SHARE:.0f} %), "
          f"active state row per OSQP {seen}/{count} ({100 * seen / count:.1f} %"
          + (f"; differs in {differ[:10]}" + ("..." if len(differ) > 10 else "") if differ
             else "") + "); "
          f"largest state-row violation: Clarabel {worst(values, 'sv_cl'):.2e}, OSQP "
          f"{worst(values, 'sv_osqp'):.2e}, ADMM plan {worst(values, 'sv_admm'):.2e} "
          f"(recorded worst_state_excess {e['admm']['worst_state_excess']:.2e}, "
          f"state_tolerance {e['admm']['state_tolerance']:.2e})", flush=True)
    return count - failed, failed + len(file_problems)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+", metavar="FILE", help="a `gainsched mpc --export-qp` file")
    ap.add_argument("--verbose", action="store_true",
                    help="one line per instance (its active state rows, errors)")
    args = ap.parse_args()
    exports = load_all(args.files, "check_osqp.py")
    import osqp
    import scipy

    print(f"OSQP {osqp.__version__} (numpy {np.__version__}, scipy {scipy.__version__}), "
          f"eps {OSQP_EPS_LADDER[0]:.0e} with polishing; tolerances: c {TOL_C_EPS:.0e} cond(H) "
          f"relative, ADMM u0 the recorded admm.tolerance, G u0 <= h {TOL_FEASIBLE_F32:.0e} "
          f"relative, J 2 x the c tolerance + penalty x {TOL_ROUND:.0e} rounding per soft row; "
          f"per file >= {MIN_INSTANCES} instances, >= {100 * MIN_STATE_ACTIVE_SHARE:.0f} % "
          f"state_active", flush=True)
    passed = failed = 0
    for e in exports:
        p, f = check_file(osqp, e, args.verbose)
        passed += p
        failed += f
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
