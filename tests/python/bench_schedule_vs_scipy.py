#!/usr/bin/env python3
"""Times a whole `gainsched generate` run against the same schedule design in NumPy/SciPy.

Run from the repository root, after `bash tests/python/venv.sh`:

    target/py-venv/bin/python tests/python/bench_schedule_vs_scipy.py

1. Writes a 21 x 21 version of schedules/robofly-envelope.toml to a temporary
   directory: the same file with the breakpoints replaced (u from -0.5 to
   0.5 m/s and theta from -30 to 30 deg, 21 evenly spaced each) and the name
   changed to `envelope_21`.
2. Times `target/release/gainsched generate <that spec> --out <tmp> --timings` (under
   $CARGO_TARGET_DIR instead of target/ when that is set, as cargo does) with
   RAYON_NUM_THREADS=1 (one core), wall clock around the subprocess, median of
   GAINSCHED_RUNS runs (each into a fresh output directory, so that every run
   really writes its file), reads the numeric pipeline's own time from the
   `timings:` line on stderr, and runs it once more with --json for the per-node
   gains. The binary is built (cargo build --release -p gainsched-cli) if
   it is missing or older than a source file of the codegen crate.
3. Runs the same loop in NumPy/SciPy: the RoboFly 10-state model as in
   codegen/src/model/robofly.rs (Table-1 parameters, yaw rate 0, no drag,
   yaw-aligned position kinematics); at every node a trim for [A, dA, Vo]
   with Z'' = p' = q' = 0 (world vertical acceleration) by scipy.optimize.root, warm-started along the last
   axis (theta) like gainsched; A, B by central finite differences; zero-order
   hold by scipy.linalg.expm; scipy.linalg.solve_discrete_are with the spec's
   Q, R (converted to SI from the spec's units); K = (R + B'PB)^-1 B'PA; closed-loop spectral radius.
   Then the frozen-parameter check at every cell midpoint (trim, linearize,
   ZOH, loop closed with the average of the 4 corner gains, eigenvalues), as
   gainsched does. Median of SCIPY_RUNS runs.
4. Compares the gains, max over nodes of |K_scipy - K_gs|_F / |K_gs|_F
   (exit 1 if above K_TOLERANCE), and prints the timings, their ratio, the
   machine and the versions.

Two ratios are printed. The like-for-like one divides the SciPy loop by
gainsched's own numeric pipeline (the same trim, linearize, ZOH, DARE,
eigenvalue and midpoint work), which `gainsched generate --timings` measures
in-process and prints to stderr; the issue's 20x target is about this pair.
The conservative one divides it by the whole CLI run (process start, spec
parsing, design, midpoint checks, MPC design, code emission and formatting,
file write). Nothing here asserts a timing.

Single core on both sides: gainsched through RAYON_NUM_THREADS=1; NumPy/SciPy
through OPENBLAS_NUM_THREADS=1 (and the OMP/MKL/BLIS/vecLib equivalents), set
in os.environ below BEFORE numpy is imported.
"""

import os

# One thread for every BLAS/LAPACK backend numpy or scipy might load. This
# must happen before the first `import numpy`.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
             "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import math  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import tomllib  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg as sla  # noqa: E402
import scipy.optimize as sopt  # noqa: E402

sys.dont_write_bytecode = True  # no __pycache__ in the source tree

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# cargo's target directory: $CARGO_TARGET_DIR when set (relative to the repository
# root, where this script runs cargo), else target/
TARGET_DIR = os.path.join(REPO, os.environ.get("CARGO_TARGET_DIR") or "target")
BINARY = os.path.join(TARGET_DIR, "release", "gainsched")
SHIPPED_SPEC = os.path.join(REPO, "schedules", "robofly-envelope.toml")
SPEC_NAME = "envelope_21"
U_BREAKPOINTS = [(i - 10) / 20 for i in range(21)]  # -0.5 .. 0.5 m/s, step 0.05
THETA_BREAKPOINTS_DEG = [3.0 * (i - 10) for i in range(21)]  # -30 .. 30 deg, step 3

GAINSCHED_RUNS = 11  # timed runs of the CLI (after one untimed warm-up)
SCIPY_RUNS = 3  # timed runs of the NumPy/SciPy loop
K_TOLERANCE = 1e-4  # max relative Frobenius difference of K accepted
TRIM_TOLERANCE = 1e-9  # max |w'|, |p'|, |q'| at a trim, as gainsched's default

# ---------------------------------------------------------------------------
# The RoboFly model (codegen/src/model/robofly.rs, paper Table 1, SI units).
# State  x = [dx, dy, dz, u, v, w, phi, theta, p, q]; input  [A, dA, Vo] (V).
# ---------------------------------------------------------------------------
STATES = ["dx", "dy", "dz", "u", "v", "w", "phi", "theta", "p", "q"]
INPUTS = ["A", "dA", "Vo"]
N_X, N_U = len(STATES), len(INPUTS)

MASS = 150e-6  # kg
MARKER_MASS = 36e-6  # kg
M_TOT = MASS + MARKER_MASS
JXX, JYY, JZZ = 3.12e-9, 2.97e-9, 0.55e-9  # kg m^2
G = 9.81  # m/s^2
THRUST_GAIN, THRUST_OFFSET = 3.27e-5, -0.0024  # Gamma = 3.27e-5 A - 0.0024 (N)
ROLL_TORQUE_GAIN = 0.48e-6  # tau_r = 0.48e-6 dA (N m)
PITCH_TORQUE_GAIN = 0.11e-6  # tau_p = 0.11e-6 Vo (N m)
YAW_RATE = 0.0  # r, rad/s (constant parameter)


def robofly(x, u):
    """x' = f(x, u). Works on one point (shapes (10,), (3,)) or on k points at
    once (shapes (10, k), (3, k)), so that the finite differences below can
    evaluate all their perturbed points in one call."""
    dx, dy, _dz, vu, vv, vw, phi, theta, p, q = x
    amp, d_amp, v_off = u
    r = YAW_RATE
    sphi, cphi = np.sin(phi), np.cos(phi)
    sth, cth = np.sin(theta), np.cos(theta)

    # Translational: gravity and thrust per unit mass in the body frame, minus omega x V_b.
    thrust = (THRUST_GAIN * amp + THRUST_OFFSET) / M_TOT
    u_dot = G * sth - (q * vw - r * vv)
    v_dot = -G * cth * sphi - (r * vu - p * vw)
    w_dot = -G * cth * cphi + thrust - (p * vv - q * vu)

    # Rotational (r' is not propagated: r is a parameter).
    p_dot = ROLL_TORQUE_GAIN / JXX * d_amp - (JZZ - JYY) / JXX * q * r
    q_dot = PITCH_TORQUE_GAIN / JYY * v_off - (JXX - JZZ) / JYY * r * p

    # 3-2-1 Euler kinematics.
    phi_dot = p + (q * sphi + r * cphi) * np.tan(theta)
    theta_dot = q * cphi - r * sphi
    psi_dot = (q * sphi + r * cphi) / cth

    # Yaw-aligned position error: d' = Ry(theta) Rx(phi) V_b - psi' e_z x d,
    # with e_z x d = [-dy, dx, 0].
    rx_v = (vu, cphi * vv - sphi * vw, sphi * vv + cphi * vw)  # Rx(phi) V_b
    dx_dot = cth * rx_v[0] + sth * rx_v[2] + psi_dot * dy
    dy_dot = rx_v[1] - psi_dot * dx
    dz_dot = -sth * rx_v[0] + cth * rx_v[2]

    return np.array([dx_dot, dy_dot, dz_dot, u_dot, v_dot, w_dot,
                     phi_dot, theta_dot, p_dot, q_dot])


# ---------------------------------------------------------------------------
# The design loop in NumPy/SciPy.
# ---------------------------------------------------------------------------
I_U, I_THETA = STATES.index("u"), STATES.index("theta")
TARGETS = [STATES.index(s) for s in ("p", "q")]


def vertical_acceleration(x, xdot):
    """World-frame Z'' = d/dt (r3 . V_b), r3 = (-sin th, cos th sin phi, cos th cos phi)."""
    phi, theta = x[6], x[7]
    phid, thetad = xdot[6], xdot[7]
    sphi, cphi, sth, cth = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    r3 = (-sth, cth * sphi, cth * cphi)
    r3d = (-cth * thetad, -sth * thetad * sphi + cth * cphi * phid,
           -sth * thetad * cphi - cth * sphi * phid)
    return sum(r3d[i] * x[3 + i] + r3[i] * xdot[3 + i] for i in range(3))


UNIT_FACTORS = {"si": 1.0, "m": 1.0, "cm": 1e-2, "mm": 1e-3, "m/s": 1.0, "cm/s": 1e-2,
                "mm/s": 1e-3, "rad": 1.0, "deg": math.pi / 180.0, "rad/s": 1.0,
                "deg/s": math.pi / 180.0}


def state_at(u_value, theta_value):
    """The operating point's state: u and theta at the scheduling values, all else 0."""
    x = np.zeros(N_X)
    x[I_U] = u_value
    x[I_THETA] = theta_value
    return x


def trim(x, guess):
    """[A, dA, Vo] with Z'' = p' = q' = 0 at the state x, from `guess`."""
    def residual(z):
        f = robofly(x, z)
        return np.concatenate(([vertical_acceleration(x, f)], f[TARGETS]))

    sol = sopt.root(residual, guess, method="hybr", options={"xtol": 1e-13})
    worst = np.max(np.abs(residual(sol.x)))
    if not worst <= TRIM_TOLERANCE:
        raise RuntimeError(f"trim failed at x = {x}: max |f| = {worst:.3e} ({sol.message})")
    return sol.x


def jacobians(x, u):
    """A = df/dx, B = df/du by central differences, all 2 (n + m) points in one call.
    Step eps^(1/3) max(1, |z_j|) per variable (z = [x, u])."""
    z = np.concatenate([x, u])
    n = z.size
    h = np.cbrt(np.finfo(float).eps) * np.maximum(1.0, np.abs(z))
    steps = np.diag(h)
    points = np.hstack([z[:, None] + steps, z[:, None] - steps])  # (n, 2n)
    f = robofly(points[:N_X], points[N_X:])  # (10, 2n)
    jac = (f[:, :n] - f[:, n:]) / (2.0 * h)
    return jac[:, :N_X], jac[:, N_X:]


def zoh(a, b, rate_hz):
    """Exact zero-order hold: expm([[A, B], [0, 0]] / rate) = [[A_d, B_d], [0, I]]."""
    m = np.zeros((N_X + N_U, N_X + N_U))
    m[:N_X, :N_X] = a
    m[:N_X, N_X:] = b
    e = sla.expm(m / rate_hz)
    return e[:N_X, :N_X], e[:N_X, N_X:]


def dlqr(ad, bd, q, r):
    """Discrete LQR by SciPy's DARE; K = (R + B'PB)^-1 B'PA."""
    p = sla.solve_discrete_are(ad, bd, q, r)
    bt_p = bd.T @ p
    return np.linalg.solve(r + bt_p @ bd, bt_p @ ad)


def spectral_radius(ad, bd, k):
    return np.max(np.abs(np.linalg.eigvals(ad - bd @ k)))


def inside(u, g_mat, h_vec):
    """Trim inputs inside G u <= h (the same tolerance as gainsched)."""
    return bool(np.all(g_mat @ u <= h_vec + 1e-9 * (1.0 + np.abs(h_vec))))


def design_schedule(design, stages):
    """The whole numeric loop; `stages` accumulates seconds per stage."""
    u_bp, th_bp = design["u"], design["theta"]
    rate, q, r = design["rate"], design["Q"], design["R"]
    g_mat, h_vec = design["G"], design["h"]
    nu_, nth = len(u_bp), len(th_bp)
    clock = time.perf_counter

    def timed(stage, fn, *args):
        t0 = clock()
        out = fn(*args)
        stages[stage] = stages.get(stage, 0.0) + clock() - t0
        return out

    # Nodes, table order (theta fastest); each theta line is warm-started in order.
    gains = np.empty((nu_, nth, N_U, N_X))
    trims = np.empty((nu_, nth, N_U))
    radius_nodes = np.empty((nu_, nth))
    for i, u_value in enumerate(u_bp):
        guess = design["initial"]
        for j, th_value in enumerate(th_bp):
            x = state_at(u_value, th_value)
            u_trim = timed("trim", trim, x, guess)
            guess = u_trim
            if not inside(u_trim, g_mat, h_vec):
                raise RuntimeError(f"trim input {u_trim} violates the input constraints")
            a, b = timed("jacobians", jacobians, x, u_trim)
            ad, bd = timed("zoh", zoh, a, b, rate)
            k = timed("dare", dlqr, ad, bd, q, r)
            rho = timed("eigenvalues", spectral_radius, ad, bd, k)
            if not rho < 1.0:
                raise RuntimeError(f"unstable closed loop at node ({i}, {j}): radius {rho}")
            gains[i, j], trims[i, j], radius_nodes[i, j] = k, u_trim, rho

    # Frozen-parameter check at every cell midpoint with the average corner gain.
    radius_mid = np.empty((nu_ - 1, nth - 1))
    for i in range(nu_ - 1):
        for j in range(nth - 1):
            u_mid = 0.5 * (u_bp[i] + u_bp[i + 1])
            th_mid = 0.5 * (th_bp[j] + th_bp[j + 1])
            x = state_at(u_mid, th_mid)
            guess = trims[i:i + 2, j:j + 2].mean(axis=(0, 1))
            u_trim = timed("midpoint trim", trim, x, guess)
            a, b = timed("midpoint jacobians", jacobians, x, u_trim)
            ad, bd = timed("midpoint zoh", zoh, a, b, rate)
            k = gains[i:i + 2, j:j + 2].mean(axis=(0, 1))
            rho = timed("midpoint eigenvalues", spectral_radius, ad, bd, k)
            if not rho < 1.0:
                raise RuntimeError(f"unstable midpoint loop in cell ({i}, {j}): radius {rho}")
            radius_mid[i, j] = rho
    return {"K": gains, "u_trim": trims, "radius_nodes": radius_nodes,
            "radius_mid": radius_mid}


# ---------------------------------------------------------------------------
# Spec, binary, machine.
# ---------------------------------------------------------------------------
def toml_list(values):
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def write_spec(path):
    """The shipped spec with the two axes' breakpoints and the name replaced."""
    with open(SHIPPED_SPEC) as f:
        text = f.read()
    # the SciPy loop designs the schedule only: drop the [mpc] section (last)
    text = re.split(r"(?m)^\[mpc", text)[0]
    text, n_name = re.subn(r'(?m)^name = ".*"$', f'name = "{SPEC_NAME}"', text)
    axes = iter([toml_list(U_BREAKPOINTS), toml_list(THETA_BREAKPOINTS_DEG)])
    text, n_bp = re.subn(r"(?m)^breakpoints = \[.*\]$",
                         lambda _m: f"breakpoints = {next(axes)}", text)
    if (n_name, n_bp) != (1, 2):
        sys.exit(f"bench_schedule_vs_scipy.py: {SHIPPED_SPEC} no longer has one name line and "
                 f"two breakpoints lines (found {n_name} and {n_bp}); update this script")
    with open(path, "w") as f:
        f.write(text)
    return text


def design_inputs(spec_text):
    """Rate, Q, R, initial guess, axes (SI) and input constraints of the spec."""
    spec = tomllib.loads(spec_text)
    if spec["model"] != {"kind": "robofly"}:
        sys.exit("bench_schedule_vs_scipy.py: the spec's model is not the default RoboFly")
    w = spec["weights"]
    if w["input_units"] != "si":
        sys.exit("bench_schedule_vs_scipy.py: this script reads R in SI units only")
    units = w["state_units"]
    units = [units] * N_X if isinstance(units, str) else units
    if not all(un in UNIT_FACTORS for un in units):
        sys.exit(f"bench_schedule_vs_scipy.py: unknown state unit in {units}")
    trim_spec = spec["trim"]
    if (trim_spec["free"], trim_spec["targets"]) != (INPUTS, ["vertical_acceleration", "p", "q"]):
        sys.exit("bench_schedule_vs_scipy.py: the spec's trim is not [A, dA, Vo] -> [vertical_acceleration, p, q]")
    if trim_spec.get("tolerance", TRIM_TOLERANCE) != TRIM_TOLERANCE:
        sys.exit("bench_schedule_vs_scipy.py: the spec sets its own trim tolerance")
    axes = {ax["variable"]: ax for ax in spec["axes"]}
    deg = math.pi / 180.0  # the factor gainsched applies to a "deg" axis
    g_rows, h = [], []
    for name, (lo, hi) in spec["constraints"]["box"].items():
        row = [0.0] * N_U
        row[INPUTS.index(name)] = 1.0
        g_rows += [[-v for v in row], row]
        h += [-lo, hi]
    for lin in spec["constraints"]["linear"]:
        g_rows += lin["G"]
        h += lin["h"]
    return {
        "rate": float(spec["rate"]),
        # a weight per written unit squared, per SI unit squared (gainsched's rule)
        "Q": np.diag([q / UNIT_FACTORS[un] ** 2 for q, un in zip(w["Q"]["diag"], units)]).astype(float),
        "R": np.diag(w["R"]["diag"]).astype(float),
        "initial": np.array([float(trim_spec["initial"].get(n, 0.0)) for n in INPUTS]),
        "u": [float(v) for v in axes["u"]["breakpoints"]],
        "theta": [float(v) * deg for v in axes["theta"]["breakpoints"]],
        "G": np.array(g_rows, dtype=float),
        "h": np.array(h, dtype=float),
    }


def ensure_binary():
    """Builds the release gainsched (in cargo's target directory, see TARGET_DIR) if it is
    missing or older than a codegen source."""
    reason = None
    if not os.path.exists(BINARY):
        reason = "missing"
    else:
        built = os.path.getmtime(BINARY)
        sources = [os.path.join(REPO, "Cargo.lock"), os.path.join(REPO, "codegen", "Cargo.toml")]
        for root, _dirs, files in os.walk(os.path.join(REPO, "codegen", "src")):
            sources += [os.path.join(root, name) for name in files]
        newer = [s for s in sources if os.path.exists(s) and os.path.getmtime(s) > built]
        if newer:
            reason = f"older than {os.path.relpath(newer[0], REPO)}"
    if reason is None:
        return
    print(f"building gainsched ({BINARY} is {reason}): "
          "cargo build --release -p gainsched-cli ...", flush=True)
    subprocess.run(["cargo", "build", "--release", "-p", "gainsched-cli"],
                   cwd=REPO, check=True)


def gainsched_env():
    env = dict(os.environ)
    env["RAYON_NUM_THREADS"] = "1"
    return env


TIMINGS_LINE = re.compile(r"^timings: read [0-9.]+ ms, pipeline ([0-9.]+) ms,", re.M)


def time_gainsched(spec_path, tmp):
    """Wall-clock seconds of each timed `gainsched generate` run, and of the numeric
    pipeline inside each run (from `--timings`)."""
    env = gainsched_env()
    times, pipeline = [], []
    for run in range(GAINSCHED_RUNS + 1):  # run 0 is an untimed warm-up
        out = os.path.join(tmp, f"out-{run}")
        cmd = [BINARY, "generate", spec_path, "--out", out, "--timings"]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        elapsed = time.perf_counter() - t0
        if done.returncode != 0:
            sys.stderr.write(done.stderr.decode())
            sys.exit(f"bench_schedule_vs_scipy.py: `{' '.join(cmd)}` failed")
        found = TIMINGS_LINE.search(done.stderr.decode())
        if found is None:
            sys.stderr.write(done.stderr.decode())
            sys.exit("bench_schedule_vs_scipy.py: no `timings:` line on gainsched's stderr")
        if run > 0:
            times.append(elapsed)
            pipeline.append(float(found.group(1)) * 1e-3)
    return times, pipeline, done.stdout.decode()


def time_process_start():
    """Wall-clock seconds of `gainsched --version` (process start and exit only)."""
    times = []
    for _ in range(GAINSCHED_RUNS):
        t0 = time.perf_counter()
        subprocess.run([BINARY, "--version"], stdout=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - t0)
    return times


def gainsched_json(spec_path, tmp):
    path = os.path.join(tmp, "nodes.json")
    subprocess.run([BINARY, "generate", spec_path, "--out", os.path.join(tmp, "out-json"),
                    "--json", path], env=gainsched_env(), stdout=subprocess.DEVNULL, check=True)
    with open(path) as f:
        return json.load(f)


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def blas_info():
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        return f"{blas.get('name', '?')} {blas.get('version', '?')}"
    except Exception:  # the layout of show_config is not a stable API
        return "unknown BLAS"


def rel_fro(x, ref):
    return np.linalg.norm(x - ref) / np.linalg.norm(ref)


def ms(seconds):
    return f"{seconds * 1e3:9.2f} ms"


# ---------------------------------------------------------------------------
def main():
    ensure_binary()
    version = subprocess.run([BINARY, "--version"], capture_output=True, text=True,
                             check=True).stdout.strip()
    load_before = os.getloadavg()

    with tempfile.TemporaryDirectory(prefix="gainsched-schedule-bench-") as tmp:
        spec_path = os.path.join(tmp, f"{SPEC_NAME}.toml")
        design = design_inputs(write_spec(spec_path))
        n_nodes = len(design["u"]) * len(design["theta"])
        n_cells = (len(design["u"]) - 1) * (len(design["theta"]) - 1)

        print(f"timing `gainsched generate` on a {len(design['u'])} x {len(design['theta'])} "
              f"grid ({GAINSCHED_RUNS} runs + 1 warm-up, RAYON_NUM_THREADS=1) ...", flush=True)
        gs_times, gs_pipeline, gs_report = time_gainsched(spec_path, tmp)
        start_times = time_process_start()
        ours = gainsched_json(spec_path, tmp)

    print(f"timing the NumPy/SciPy loop ({SCIPY_RUNS} runs) ...", flush=True)
    sp_times, sp_stages = [], []
    for _ in range(SCIPY_RUNS):
        stages = {}
        t0 = time.perf_counter()
        result = design_schedule(design, stages)
        sp_times.append(time.perf_counter() - t0)
        sp_stages.append(stages)
    load_after = os.getloadavg()

    # ---- agreement ----
    nth = len(design["theta"])
    nodes = ours["nodes"]
    if len(nodes) != n_nodes:
        sys.exit(f"bench_schedule_vs_scipy.py: gainsched wrote {len(nodes)} nodes, "
                 f"expected {n_nodes}")
    dk = dtrim = dsched = dab = dad = 0.0
    worst_label = ""
    for flat, node in enumerate(nodes):
        i, j = divmod(flat, nth)
        if node["index"] != [i, j]:
            sys.exit(f"bench_schedule_vs_scipy.py: node {flat} has index {node['index']}")
        x = state_at(design["u"][i], design["theta"][j])
        dsched = max(dsched, np.max(np.abs(np.array(node["scheduling_values"])
                                            - [design["u"][i], design["theta"][j]])))
        k_gs = np.array(node["K"])
        e = rel_fro(result["K"][i, j], k_gs)
        if e > dk:
            dk, worst_label = e, node["label"]
        u_gs = np.array(node["u_trim"])
        dtrim = max(dtrim, np.max(np.abs(result["u_trim"][i, j] - u_gs)))
        # Model check (not timed): finite-difference A, B and their ZOH at
        # gainsched's own trim against gainsched's exact Jacobians.
        a, b = jacobians(x, u_gs)
        dab = max(dab, rel_fro(np.hstack([a, b]),
                               np.hstack([np.array(node["A"]), np.array(node["B"])])))
        ad, bd = zoh(np.array(node["A"]), np.array(node["B"]), design["rate"])
        dad = max(dad, rel_fro(np.hstack([ad, bd]),
                               np.hstack([np.array(node["A_design"]),
                                          np.array(node["B_design"])])))
    rho_nodes_gs = max(max(abs(complex(*ev)) for ev in n["closed_loop_eigenvalues"])
                       for n in nodes)
    mid_gs = np.array([m["margin"] for m in ours["midpoints"]])
    mid_sp = result["radius_mid"].ravel()
    dmid = np.max(np.abs(mid_sp - mid_gs)) if mid_gs.size == mid_sp.size else float("nan")

    # ---- report ----
    gs_med, sp_med = statistics.median(gs_times), statistics.median(sp_times)
    start_med = statistics.median(start_times)
    pipe_med = statistics.median(gs_pipeline)
    median_index = sorted(range(SCIPY_RUNS), key=lambda r: sp_times[r])[SCIPY_RUNS // 2]
    median_run, median_time = sp_stages[median_index], sp_times[median_index]
    try:
        cores_usable = len(os.sched_getaffinity(0))
    except AttributeError:
        cores_usable = os.cpu_count()

    print()
    print(f"machine: {cpu_model()}, {os.cpu_count()} logical cores ({cores_usable} usable by "
          f"this process)")
    print("load average (1, 5, 15 min): "
          f"{load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f} before, "
          f"{load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f} after "
          "(other work on the machine skews both sides)")
    print(f"versions: {version}; Python {platform.python_version()}, numpy {np.__version__} "
          f"({blas_info()}), scipy {scipy.__version__}")
    print("threads: gainsched RAYON_NUM_THREADS=1; NumPy/SciPy OPENBLAS_NUM_THREADS="
          f"{os.environ['OPENBLAS_NUM_THREADS']} (also OMP/MKL/BLIS/vecLib), "
          "set by this script before importing numpy")
    print(f"grid: {SPEC_NAME}, u {len(design['u'])} points x theta {nth} points = "
          f"{n_nodes} nodes and {n_cells} cell midpoints, discrete-time at "
          f"{design['rate']:g} Hz")
    print()
    print("NOTE: the SciPy time is the numeric loop only (trim, Jacobians, ZOH, DARE, eigenvalues,")
    print("      midpoint checks); gainsched's numeric pipeline is the same work, timed inside the")
    print("      process (--timings). The whole CLI run adds process start, spec parsing, the MPC")
    print("      design, code emission and formatting, and the file write.")
    print()
    header = f"{'':<44} {'median':>12} {'min':>12} {'runs':>5}"
    print(header)
    print("-" * len(header))
    print(f"{'gainsched generate (whole CLI run)':<44} {ms(gs_med)} {ms(min(gs_times))} "
          f"{len(gs_times):>5}")
    print(f"{'  of which the numeric pipeline (--timings)':<44} {ms(pipe_med)} "
          f"{ms(min(gs_pipeline))} {len(gs_pipeline):>5}")
    print(f"{'  process start alone (gainsched --version)':<44} {ms(start_med)} "
          f"{ms(min(start_times))} {len(start_times):>5}")
    print(f"{'NumPy/SciPy loop (numeric only)':<44} {ms(sp_med)} {ms(min(sp_times))} "
          f"{len(sp_times):>5}")
    print(f"{'  per node (incl. its share of midpoints)':<44} {ms(sp_med / n_nodes)}")
    print("-" * len(header))
    print(f"SciPy loop / gainsched pipeline, like for like (medians): {sp_med / pipe_med:.1f}x")
    print(f"SciPy loop / whole gainsched CLI run (medians):          {sp_med / gs_med:.1f}x")
    print()
    print("SciPy loop by stage (the median run):")
    total = sum(median_run.values())
    for stage, secs in sorted(median_run.items(), key=lambda kv: -kv[1]):
        print(f"  {stage:<22} {ms(secs)}  {100 * secs / median_time:5.1f} %")
    print(f"  {'(rest of the loop)':<22} {ms(median_time - total)}  "
          f"{100 * (median_time - total) / median_time:5.1f} %")
    print()
    print("agreement:")
    print(f"  scheduling values, SI (spec vs gainsched JSON)     max |diff| = {dsched:.1e}")
    print(f"  trim inputs [A, dA, Vo], V                         max |diff| = {dtrim:.1e}")
    print(f"  A, B: central differences vs gainsched's exact     max rel. Frobenius = {dab:.1e}")
    print(f"  A_d, B_d: scipy expm vs gainsched (same A, B)      max rel. Frobenius = {dad:.1e}")
    rho_nodes_sp = np.max(result["radius_nodes"])
    print(f"  closed-loop spectral radius, worst node            SciPy {rho_nodes_sp:.9f}"
          f", gainsched {rho_nodes_gs:.9f}")
    print(f"  midpoint spectral radius, worst cell               SciPy {np.max(mid_sp):.9f}"
          f", gainsched {np.max(mid_gs):.9f} (max |diff| {dmid:.1e})")
    print(f"  K: max over nodes |K_scipy - K_gs|_F / |K_gs|_F     = {dk:.2e} (at {worst_label}; "
          f"limit {K_TOLERANCE:.0e})")
    print()
    print("gainsched's report of the last timed run:")
    for line in gs_report.splitlines():
        print(f"  {line}")
    if not dk <= K_TOLERANCE:
        print(f"FAIL: the gains differ by {dk:.2e} > {K_TOLERANCE:.0e}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
