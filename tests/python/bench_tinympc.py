#!/usr/bin/env python3
"""TinyMPC on the box-only, one-tick MPC QP exports, for bench_mpc_vs_osqp.py.

Not run by itself: bench_mpc_vs_osqp.py calls `note` (why TinyMPC is not
run on a file) or `bench` (run it) per export file, when `import tinympc`
works. tinympc is pinned in tests/python/bench-requirements.txt (its own
venv, target/bench-venv; see there for the one-line install), not in the
test venv.

Which files: format "gainsched-mpc-qp/3" (it carries the plant: A_d, B_d,
Q, R, P), every block one tick, the input limits a box (every row of G has
one nonzero) and the state rows a box: the first block's state row r limits
x_1 = (A_d - B_d K) dx0 + B_d c_0, so its direction over the states is g =
(A_d - B_d K)'^-1 E_r', and a box row has one nonzero g_s (to 1e-9 of the
largest). For instance tests/specs/robofly-mpc-boxes.toml.

TinyMPC's problem (tinympc 0.0.8, the C++ core it builds; read in
tinympc/codegen/codegen_src/tinympc/{tiny_api,admm}.cpp): knots x_0 .. x_N-1
and inputs u_0 .. u_N-2 (so N = ticks + 1), dynamics x+ = A_d x + B_d u,
boxes on every knot (x_0 too: we give x_0 the bounds -+1e17, TinyMPC's
infinity, since x_0 is fixed and its residual x_0 - clip(x_0) would keep the
tolerance test from ever passing on a state outside the box) and every
input, in deviations from the trim (bounds minus x_ref, u_trim; reference
zero). Its ADMM splits x = v, u = z with one rho, and its x/u-update is a
backward-forward pass with the constant gain of a cached infinite-horizon
Riccati solution (Kinf, Pinf, Quu_inv, AmBKt). What QP that solves depends
on the cache:

- "shipped" cache (tiny_setup): tiny_setup stores Q + rho I and R + rho I
  and tiny_precompute_and_set_cache adds rho I again, iterating the Riccati
  recursion from rho I for at most 1000 steps or until the gain changes by
  less than 1e-5; the ADMM's fixed point is then (verified on a small
  system) the QP with stage weights Q + rho I, R + rho I and terminal weight
  P(Q + 2 rho I, R + 2 rho I) - rho I, not the given Q, R: TinyMPC solves a
  different QP for every rho;
- "exact" cache (ours, through the binding's set_cache_terms): Kinf, Pinf
  from scipy's DARE of (A_d, B_d, Q + rho I, R + rho I), so that the
  x/u-update is the exact minimizer of the augmented Lagrangian; the QP is
  then the stage weights Q, R (ours) with terminal weight P(Q + rho I, R +
  rho I) - rho I instead of ours, the DARE's P(Q, R). Constant-gain passes
  cannot hold any other terminal weight, so no rho > 0 makes TinyMPC's QP
  ours; the difference shrinks with rho (and convergence slows).

Also unlike ours: the state boxes are hard (ours are soft with the exact
penalty: the same solution wherever the hard problem is feasible with
multipliers below the penalty; instances whose Clarabel solution violates a
state row are counted and left out of the accuracy requirement), and the
returned input is the slack z_0 (inside the input box), float64.

Per file and rho (TinyMPC's default 1, the export's admm.rho, which is in
our scaled coordinates, and 0.1 and 10), with the exact cache:

1. the QP gap: the exact solution of TinyMPC's QP (the standard sparse
   MPC QP in (x, u) with the terminal weight above, by OSQP at eps 1e-8,
   polished, "solved inaccurate" accepted after 20000 iterations) against Clarabel's first input; the same QP with our terminal
   P checks the exported plant (it must reproduce Clarabel's u0, printed);
2. the fixed budget: the fewest iterations k (max_iter = k, tolerances 0,
   check_termination > k: no residuals computed, as our fixed-iteration
   ADMM) at which every instance's first input is within admm.tolerance of
   Clarabel's, found by doubling from 1 and bisecting (the error need not
   fall monotonically in k; the k found is checked); if the QP gap exceeds
   the tolerance no k qualifies against Clarabel, and the budget against
   the exact solution of TinyMPC's own QP is found instead and marked `*`;
3. the tolerance: the loosest abs_pri_tol = abs_dua_tol of 1e-1 .. 1e-8
   (check_termination 1, max_iter 20000) meeting the same requirement; its
   iterations (median, max);
4. the time of one solve at the budget of 2 (and of 3), cold: TinyMPC
   keeps its iterates between solves (no reset in the binding), so every
   solve gets a solver set up afresh (outside the timed region); the time is
   perf_counter_ns around the binding's solve() (C++ ADMM plus the pybind
   call; with a tolerance it also prints one line to stdout, sent to
   /dev/null), min over REPEATS per instance, median over instances.

The "shipped" cache's QP gap is printed too (the rho that gives the
smallest). Nothing is asserted: a benchmark.
"""

import contextlib
import os
import sys
import time

import numpy as np

TINY_INFTY = 1e17  # tinympc.TinyMPC()._infty
RHOS = (1.0, 0.1, 10.0)  # with the export's admm.rho
TOL_LADDER = tuple(10.0 ** -k for k in range(1, 9))
TOL_MAX_ITER = 20_000
BUDGET_CAP = 1 << 15
REF_EPS = 1e-8  # with polishing; the plant check prints how close that gets
REF_MAX_ITER = 20_000
TOL_DIRECTION = 1e-9  # a box row's other entries, relative to its largest
TOL_VIOLATION = 1e-9  # Clarabel's state_violation above which the hard boxes cannot match


def tinympc_version():
    """The installed tinympc's version (the package has no __version__)."""
    from importlib import metadata
    try:
        return metadata.version("tinympc")
    except metadata.PackageNotFoundError:
        return "of unknown version"


def plant(e):
    return e.get("plant")


def box_limits(e):
    """(boxes, reasons): boxes = (u_lo, u_hi, x_lo, x_hi) in deviations from
    the trim (infinite where unlimited), or None with the reasons why not."""
    reasons = []
    nx, nu = e["nx"], e["nu"]
    if any(m != 1 for m in e["blocks"]):
        reasons.append(f"the QP is move-blocked ({e['blocks']}), TinyMPC plans every tick")
    u_lo, u_hi = np.full(nu, -np.inf), np.full(nu, np.inf)
    multi = 0
    for g, h in zip(e["G"], e["h"]):
        nz = np.flatnonzero(g)
        if len(nz) != 1:
            multi += 1
            continue
        j = nz[0]
        bound = h / g[j] - e["u_trim"][j]
        if g[j] > 0:
            u_hi[j] = min(u_hi[j], bound)
        else:
            u_lo[j] = max(u_lo[j], bound)
    if multi:
        reasons.append(f"the input limits are not a box ({multi} of {e['nc']} rows of G "
                       "involve several inputs)")
    p = plant(e)
    if p is None:
        reasons.append(f"format {e['format'].rsplit('/', 1)[-1]} carries no plant (A_d, B_d, "
                       "Q, R, P; format 3 does)")
        return None, reasons
    x_lo, x_hi = np.full(nx, -np.inf), np.full(nx, np.inf)
    rpb = e["nr"] // e["horizon"]
    first = [r for r in e["state_rows"] if r < rpb]
    a_k = p["A_d"] - p["B_d"] @ e["K"]
    bound0 = e["instances"][0]["b"] + e["E"] @ e["instances"][0]["dx0"]
    coupled = 0
    for r in first:
        g = np.linalg.solve(a_k.T, e["E"][r])
        s = int(np.argmax(np.abs(g)))
        if np.abs(np.delete(g, s)).max(initial=0.0) > TOL_DIRECTION * abs(g[s]):
            coupled += 1
            continue
        if g[s] > 0:
            x_hi[s] = min(x_hi[s], bound0[r] / g[s])
        else:
            x_lo[s] = max(x_lo[s], bound0[r] / g[s])
    if coupled:
        reasons.append(f"the state rows are not a box ({coupled} of {len(first)} rows per "
                       "block involve several states)")
    if reasons:
        return None, reasons
    return (u_lo, u_hi, x_lo, x_hi), []


def note(e, importable, why_module):
    """One line: why TinyMPC is not run on this export (None if it can be)."""
    _, reasons = box_limits(e)
    if importable and not reasons:
        return None
    head = f"TinyMPC: not run on {os.path.basename(e['path'])}: "
    if reasons:
        head += "it has no box-only one-tick instances (" + "; ".join(reasons) + "); "
    return head + why_module


def dare(a, b, q, r):
    import scipy.linalg
    p = scipy.linalg.solve_discrete_are(a, b, q, r)
    return 0.5 * (p + p.T)


class StandardQp:
    """The standard MPC QP in (x_1 .. x_T, u_0 .. u_T-1) with hard boxes and
    terminal weight pt, solved by OSQP (set up once per file and weight)."""

    def __init__(self, osqp, e, boxes, pt):
        import scipy.sparse as spa
        p = plant(e)
        a, b, q, r = p["A_d"], p["B_d"], p["Q"], p["R"]
        nx, nu, t = e["nx"], e["nu"], e["horizon"]
        u_lo, u_hi, x_lo, x_hi = boxes
        nz = t * nx + t * nu
        self.osqp, self.nx, self.nu, self.t, self.a = osqp, nx, nu, t, a
        hess = spa.block_diag([spa.kron(spa.eye(t - 1), q), pt, spa.kron(spa.eye(t), r)])
        # x_(k+1) - A x_k - B u_k = 0 (x_0 = dx0 moves A x_0 to the bound)
        ax = spa.kron(spa.eye(t), -spa.eye(nx)) + spa.kron(spa.eye(t, k=-1), a)
        bu = spa.kron(spa.eye(t), b)
        eq = spa.hstack([ax, bu])
        self.A = spa.vstack([eq, spa.eye(nz)]).tocsc()
        self.lo_box = np.concatenate([np.tile(x_lo, t), np.tile(u_lo, t)])
        self.hi_box = np.concatenate([np.tile(x_hi, t), np.tile(u_hi, t)])
        self.solver = osqp.OSQP()
        with contextlib.redirect_stdout(open(os.devnull, "w")):
            self.solver.setup(spa.triu(2.0 * hess).tocsc(), np.zeros(nz), self.A,
                              *self.bounds(np.zeros(nx)), eps_abs=REF_EPS, eps_rel=REF_EPS,
                              polishing=True, max_iter=REF_MAX_ITER, verbose=False,
                              warm_starting=False)

    def bounds(self, dx0):
        beq = np.zeros(self.t * self.nx)
        beq[:self.nx] = -self.a @ dx0
        return (np.concatenate([beq, np.maximum(self.lo_box, -1e30)]),
                np.concatenate([beq, np.minimum(self.hi_box, 1e30)]))

    def u0(self, dx0):
        """First input (deviation) or None if OSQP does not solve it."""
        lo, hi = self.bounds(dx0)
        self.solver.update(l=lo, u=hi)
        res = self.solver.solve(raise_error=False)
        ok = (self.osqp.SolverStatus.OSQP_SOLVED, self.osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        if res.info.status_val not in ok:
            return None
        return np.asarray(res.x[self.t * self.nx:self.t * self.nx + self.nu], dtype=float)


@contextlib.contextmanager
def quiet_fd1():
    """Sends the C++ core's std::cout (file descriptor 1) to /dev/null."""
    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


class Tiny:
    """TinyMPC on one export, one rho, one cache ("exact" or "shipped")."""

    def __init__(self, tinympc, e, boxes, rho, cache="exact"):
        p = plant(e)
        self.tinympc, self.e, self.rho, self.cache = tinympc, e, rho, cache
        self.a, self.b, self.q, self.r = p["A_d"], p["B_d"], p["Q"], p["R"]
        nx, nu, t = e["nx"], e["nu"], e["horizon"]
        self.n = t + 1
        u_lo, u_hi, x_lo, x_hi = boxes
        clip = (lambda v: np.clip(v, -TINY_INFTY, TINY_INFTY))
        self.x_min = np.tile(clip(x_lo)[:, None], (1, self.n))
        self.x_max = np.tile(clip(x_hi)[:, None], (1, self.n))
        self.x_min[:, 0], self.x_max[:, 0] = -TINY_INFTY, TINY_INFTY
        self.u_min = np.tile(clip(u_lo)[:, None], (1, t))
        self.u_max = np.tile(clip(u_hi)[:, None], (1, t))
        if cache == "exact":
            q1, r1 = self.q + rho * np.eye(nx), self.r + rho * np.eye(nu)
            pinf = dare(self.a, self.b, q1, r1)
            quu = r1 + self.b.T @ pinf @ self.b
            kinf = np.linalg.solve(quu, self.b.T @ pinf @ self.a)
            self.terms = [np.asfortranarray(m) for m in
                          (kinf, pinf, np.linalg.inv(quu), (self.a - self.b @ kinf).T)]
            self.terminal = pinf - rho * np.eye(nx)
        else:
            self.terms = None
            q2, r2 = self.q + 2 * rho * np.eye(nx), self.r + 2 * rho * np.eye(nu)
            self.terminal = dare(self.a, self.b, q2, r2) - rho * np.eye(nx)

    def fresh(self, max_iter, tol, check):
        m = self.tinympc.TinyMPC()
        with quiet_fd1():
            m.setup(self.a, self.b, self.q, self.r, self.n, rho=self.rho, max_iter=max_iter,
                    abs_pri_tol=tol, abs_dua_tol=tol, check_termination=check)
            m.set_bound_constraints(self.x_min, self.x_max, self.u_min, self.u_max)
            if self.terms is not None:
                m._solver.set_cache_terms(*self.terms, False)
        return m

    def solve(self, dx0, max_iter, tol=0.0):
        """Cold solve: (u0 absolute, iterations, solved, ns)."""
        check = 1 if tol > 0 else max_iter + 1
        m = self.fresh(max_iter, tol, check)
        m.set_x0(np.asarray(dx0, dtype=float))
        with quiet_fd1():
            t0 = time.perf_counter_ns()
            m._solver.solve()
            t1 = time.perf_counter_ns()
        sol = m._solver.solution
        u0 = np.asarray(sol.u, dtype=float)[:, 0] + self.e["u_trim"]
        return u0, int(sol.iter), bool(sol.solved), t1 - t0


def worst_error(tiny, e, keep, target, max_iter, tol=0.0):
    errs, iters = [], []
    for i in keep:
        u0, it, _, _ = tiny.solve(e["instances"][i]["dx0"], max_iter, tol)
        errs.append(float(np.abs(u0 - target[i]).max()))
        iters.append(it)
    return max(errs), np.array(iters), np.array(errs)


def smallest_budget(tiny, e, keep, target, tol):
    """Fewest fixed iterations with every kept instance within tol of target."""
    ok = (lambda k: worst_error(tiny, e, keep, target, k)[0] <= tol)
    hi = 1
    while not ok(hi):
        if hi >= BUDGET_CAP:
            return None
        hi *= 2
    lo = hi // 2  # fails (or 0)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi


def time_budget(tiny, e, max_iter, tol, repeats):
    ns = np.full((repeats, len(e["instances"])), np.inf)
    for r in range(repeats):
        for i, ins in enumerate(e["instances"]):
            ns[r, i] = tiny.solve(ins["dx0"], max_iter, tol)[3]
    return float(np.median(ns.min(axis=0)))


def bench(tinympc, osqp, e, repeats, log):
    """Runs TinyMPC on a box-only one-tick export; returns a dict (see the module docs)."""
    boxes, _ = box_limits(e)
    name = os.path.basename(e["path"])
    tol = e["admm"]["tolerance"]
    count = len(e["instances"])
    clarabel = [ins["clarabel_u0"] for ins in e["instances"]]
    viol = [i for i, ins in enumerate(e["instances"])
            if ins["clarabel_state_violation"] > TOL_VIOLATION]
    keep = [i for i in range(count) if i not in viol]
    p = plant(e)
    ours = StandardQp(osqp, e, boxes, p["P"])
    plant_err, plant_unsolved = [], 0
    for i in keep:
        u = ours.u0(e["instances"][i]["dx0"])
        if u is None:
            plant_unsolved += 1
        else:
            plant_err.append(float(np.abs(u + e["u_trim"] - clarabel[i]).max()))
    rhos = sorted(set(RHOS) | {float(e["admm"]["rho"])})
    runs, shipped_gap = [], []
    for rho in rhos:
        for cache in ("exact", "shipped"):
            tiny = Tiny(tinympc, e, boxes, rho, cache)
            ref_qp = StandardQp(osqp, e, boxes, tiny.terminal)
            ref = {}
            for i in keep:
                u = ref_qp.u0(e["instances"][i]["dx0"])
                ref[i] = None if u is None else u + e["u_trim"]
            solved = [i for i in keep if ref[i] is not None]
            gap = [float(np.abs(ref[i] - clarabel[i]).max()) for i in solved] or [np.inf]
            if cache == "shipped":
                shipped_gap.append((rho, max(gap)))
                continue
            log(f"{name}: TinyMPC rho {rho:g}: QP gap {max(gap):.2e}; searching the budget ...")
            run = {"rho": rho, "qp_gap_worst": max(gap), "qp_gap_median": float(np.median(gap)),
                   "against": "clarabel", "ref_unsolved": len(keep) - len(solved)}
            target, sel = clarabel, keep
            if max(gap) > tol:
                # held to its own QP's exact solution, where OSQP found it
                run["against"] = "own QP"
                target, sel = {i: ref[i] for i in solved}, solved
            k = smallest_budget(tiny, e, sel, target, tol)
            run["budget"] = k
            if k is not None:
                worst, _, errs = worst_error(tiny, e, keep, clarabel, k)
                run["budget_worst_vs_clarabel"] = worst
                run["budget_ns"] = time_budget(tiny, e, k, 0.0, repeats)
            run["tol"] = None
            for eps in TOL_LADDER:
                worst, iters, _ = worst_error(tiny, e, sel, target, TOL_MAX_ITER, eps)
                if worst <= tol:
                    run.update(tol=eps, tol_iterations_median=float(np.median(iters)),
                               tol_iterations_max=int(iters.max()),
                               tol_ns=time_budget(tiny, e, TOL_MAX_ITER, eps, repeats))
                    break
            runs.append(run)
    best = [r for r in runs if r.get("budget") is not None]
    best = min(best, key=lambda r: (r["against"] != "clarabel", r["budget_ns"])) if best \
        else None
    return {"runs": runs, "best": best, "excluded_violating": viol, "kept": len(keep),
            "plant_check_worst": max(plant_err) if plant_err else None,
            "plant_check_unsolved": plant_unsolved,
            "shipped_gap": shipped_gap, "tolerance": tol,
            "version": tinympc_version()}


def lines(r, admm_ns, admm_iterations, osqp_ns, name):
    """The printed lines of a `bench` result."""
    t = r
    out = [f"TinyMPC on {name} ({t['kept']} instances; "
           f"{len(t['excluded_violating'])} left out where Clarabel violates a soft state row); "
           f"plant check: the standard QP with our P by OSQP vs Clarabel's u0, worst "
           f"{t['plant_check_worst']:.1e} (OSQP unsolved on {t['plant_check_unsolved']}); "
           f"admm.tolerance {t['tolerance']:.2e}"]
    for run in t["runs"]:
        star = "" if run["against"] == "clarabel" else "*"
        s = (f"  rho {run['rho']:<8g} QP gap (its exact u0 vs Clarabel's) worst "
             f"{run['qp_gap_worst']:.2e} median {run['qp_gap_median']:.2e}"
             + (f" (OSQP did not solve its QP on {run['ref_unsolved']})"
                if run["ref_unsolved"] else "") + "; ")
        if run.get("budget") is None:
            out.append(s + "no fixed budget up to "
                       f"{BUDGET_CAP} iterations meets the tolerance")
            continue
        s += (f"fixed budget {run['budget']}{star} iterations, {run['budget_ns']:.0f} ns "
              f"(vs Clarabel worst {run['budget_worst_vs_clarabel']:.2e})")
        if run["tol"] is not None:
            s += (f"; tolerance {run['tol']:.0e}{star}: iterations median "
                  f"{run['tol_iterations_median']:.0f} max {run['tol_iterations_max']}, "
                  f"{run['tol_ns']:.0f} ns")
        else:
            s += "; no tolerance down to 1e-8 meets it"
        out.append(s)
    b = t["best"]
    if b is not None:
        star = "" if b["against"] == "clarabel" else "*"
        out.append(f"  best: rho {b['rho']:g}, {b['budget']}{star} iterations, "
                   f"{b['budget_ns']:.0f} ns; ADMM {admm_iterations} iterations "
                   f"{admm_ns:.0f} ns, OSQP {osqp_ns:.0f} ns; TinyMPC/ADMM "
                   f"{b['budget_ns'] / admm_ns:.2f}, TinyMPC/OSQP {b['budget_ns'] / osqp_ns:.2f}")
    if any(r["against"] != "clarabel" for r in t["runs"]):
        out.append("  * TinyMPC's QP differs from ours by more than the tolerance (the QP "
                   "gap): held to its own QP's exact solution instead of Clarabel's")
    out.append("  TinyMPC's shipped cache (stage Q + rho, R + rho): QP gap worst "
               + ", ".join(f"{g:.2e} at rho {rho:g}" for rho, g in t["shipped_gap"]))
    return out
