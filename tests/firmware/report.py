#!/usr/bin/env python3
"""Footprint and instruction counts of the Cortex-M4F firmware image.

    python3 tests/firmware/report.py ELF RUN_SHIFT0 RUN_SHIFT1

ELF is examples/firmware's image; RUN_SHIFT0 and RUN_SHIFT1 are what it
printed under QEMU with `-icount shift=0` and `shift=1` (tests/firmware/qemu.sh
captures them). Prints the flash/RAM split (from the ELF's sections and symbol
sizes, parsed here with the standard library), the instructions per call, and
the MPC's instructions per second of flight against the issue's budget.

Fails (exit 1) when the image exceeds 64 KB of flash or 8 KB of RAM (stack
included), when the stack was used to its last word, when the counting method
does not check out (the calibration loop of known length must count as such,
and every tick count must double from shift=0 to shift=1: virtual time driven
by executed instructions), and when a scheduled LQR step reaches its budget of
1,500 instructions.

The MPC's budget is per second of flight: (solves per second) x (instructions
of a cold solve with limits active) <= 100 million, with solves per second =
rate / MPC_EVERY (125 for the envelope: 1 kHz, a solve every 8 ticks). The
worst measured cold solve whose status has LIMITED or STATE_LIMITED (and not
FALLBACK) counts; an MPC over that budget fails the run.

The counts are exact, not timings: the same image executes the same
instructions on every run and every host, so the budget checks are
deterministic.
"""

import re
import struct
import sys

FLASH_BUDGET = 64 * 1024
RAM_BUDGET = 8 * 1024
# instructions per scheduled LQR step
LQR_BUDGET = 1_500
# MPC instructions per second of flight: solves per second x a cold solve
# with limits active
MPC_RATE_BUDGET = 100_000_000
# SysTick runs on the 25 MHz core clock of mps2-an386: 40 ns per tick, and
# shift=0 makes one instruction 1 ns of virtual time.
NS_PER_TICK = 40
# FLOPs of a scheduled LQR step with the limits inactive, as counted in
# runtime/benches/step.rs (interpolation 309, law 73, feasibility test 42)
LQR_FLOPS = 420

SHN_ABS = 0xFFF1
SHF_ALLOC = 0x2
STT_OBJECT, STT_FUNC = 1, 2


def fail(msg):
    print(f"report.py: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


# ---------------------------------------------------------------- ELF ----


def read_elf(path):
    """Sections {name: (addr, size, type, flags)} and symbols
    [(name, value, size, type, section name)] of a 32-bit little-endian ELF."""
    data = open(path, "rb").read()
    if data[:4] != b"\x7fELF" or data[4] != 1 or data[5] != 1:
        fail(f"{path}: not a 32-bit little-endian ELF")
    (_, _, _, _, _, _, shoff, _, _, _, _, shentsize, shnum, shstrndx) = struct.unpack_from(
        "<16sHHIIIIIHHHHHH", data, 0
    )
    raw = [struct.unpack_from("<IIIIIIIIII", data, shoff + i * shentsize) for i in range(shnum)]
    strtab_of = lambda sh: data[sh[4] : sh[4] + sh[5]]
    shstr = strtab_of(raw[shstrndx])
    cstr = lambda tab, off: tab[off : tab.index(b"\0", off)].decode()
    names = [cstr(shstr, sh[0]) for sh in raw]
    sections = {n: (sh[3], sh[5], sh[1], sh[2]) for n, sh in zip(names, raw)}
    symbols = []
    for sh in raw:
        if sh[1] != 2:  # SHT_SYMTAB
            continue
        strtab = strtab_of(raw[sh[6]])
        for off in range(sh[4], sh[4] + sh[5], 16):
            st_name, value, size, info, _, shndx = struct.unpack_from("<IIIBBH", data, off)
            if 0 < shndx < len(names) or shndx == SHN_ABS:
                sec = names[shndx] if shndx < len(names) else "*ABS*"
                symbols.append((cstr(strtab, st_name), value, size, info & 0xF, sec))
    return sections, symbols


def path_of(symbol):
    """The path components of a Rust symbol (legacy `_ZN...E` or v0 `_R`
    mangling), without the hash: `_ZN17gainsched_runtime3mpc...` ->
    ['gainsched_runtime', 'mpc', ...]."""
    if symbol.startswith("_ZN"):
        parts, i = [], 3
        while i < len(symbol) and symbol[i].isdigit():
            j = i
            while symbol[j].isdigit():
                j += 1
            n = int(symbol[i:j])
            parts.append(symbol[j : j + n])
            i = j + n
        if parts and re.fullmatch(r"h[0-9a-f]{16}", parts[-1]):
            parts.pop()
        return parts
    if symbol.startswith("_R"):
        return re.findall(r"\d+_?([A-Za-z_][A-Za-z0-9_]*)", symbol)
    return [symbol]


def footprint(elf):
    sections, symbols = read_elf(elf)

    def size(name):
        return sections.get(name, (0, 0, 0, 0))[1]

    flash_sections = [".vector_table", ".text", ".rodata", ".data", ".gnu.sgstubs"]
    flash = sum(size(s) for s in flash_sections)
    statics = size(".data") + size(".bss") + size(".uninit")
    other_alloc = [
        n
        for n, (addr, sz, _, flags) in sections.items()
        if flags & SHF_ALLOC and sz and n not in flash_sections + [".bss", ".uninit"]
    ]
    if other_alloc:
        fail(f"unexpected allocated sections {other_alloc}: update report.py")

    by_name = {}
    for name, value, sz, _, _ in symbols:
        by_name.setdefault(name, value)
    if "_stack_start" not in by_name or "_stack_end" not in by_name:
        fail("no _stack_start/_stack_end symbols (memory.x)")
    stack = by_name["_stack_start"] - by_name["_stack_end"]

    # code: the controller crates' entry points (with the runtime code they
    # inline), the runtime's functions that stay out of line (the projection
    # and feasibility tests appear once per controller crate that
    # instantiates them)
    code = {"lqr": 0, "mpc": 0, "runtime_mpc": 0, "runtime_other": 0}
    schedule_tables = mpc_tables = 0
    seen = set()
    for name, value, sz, typ, sec in symbols:
        if sz == 0 or (value, sz) in seen:
            continue
        seen.add((value, sz))
        path = path_of(name)
        if sec == ".text" and typ == STT_FUNC:
            if path[:1] == ["gainsched_firmware_lqr"]:
                code["lqr"] += sz
            elif path[:1] == ["gainsched_firmware_mpc"]:
                code["mpc"] += sz
            elif path[:2] == ["gainsched_runtime", "mpc"]:
                code["runtime_mpc"] += sz
            elif path[:1] == ["gainsched_runtime"]:
                code["runtime_other"] += sz
        elif sec == ".rodata" and typ == STT_OBJECT and len(path) >= 3 and path[-2] == "schedule":
            if path[-1].startswith("MPC"):
                mpc_tables += sz
            else:
                schedule_tables += sz
    if schedule_tables == 0 or mpc_tables == 0 or code["lqr"] == 0 or code["mpc"] == 0:
        fail("could not find the controller crates' functions or the table symbols in the ELF")
    controller = sum(code.values())
    return {
        "vector_table": size(".vector_table"),
        "code": code,
        "other_code": size(".text") - controller,
        "schedule_tables": schedule_tables,
        "mpc_tables": mpc_tables,
        "other_rodata": size(".rodata") - schedule_tables - mpc_tables + size(".data") + size(".gnu.sgstubs"),
        "flash": flash,
        "statics": statics,
        "stack": stack,
        "ram": statics + stack,
    }


# ---------------------------------------------------------- QEMU runs ----


def parse_run(path):
    text = open(path).read()
    if "\nend\n" not in "\n" + text:
        fail(f"{path}: the firmware did not print its last line (`end`)")
    fields = lambda line: dict(kv.split("=", 1) for kv in line.split()[1:] if "=" in kv)
    run = {"bench": {}}
    for line in text.splitlines():
        word = line.split(" ", 1)[0]
        if word == "bench":
            # status: the Status bits in hex; the counts in decimal
            run["bench"][line.split()[1]] = {
                k: int(v, 16) if k == "status" else int(v) for k, v in fields(line).items()
            }
        elif word in ("calibration", "stack-need", "stack", "mpc-dims"):
            run[word] = {k: int(v) for k, v in fields(line).items()}
    for key in ("calibration", "stack-need", "stack", "mpc-dims"):
        if key not in run:
            fail(f"{path}: no `{key}` line")
    if not run["bench"]:
        fail(f"{path}: no `bench` lines")
    want = {
        "stack-need": ("lqr", "mpc", "apply", "mpc-workspace"),
        "mpc-dims": (
            "nv", "nr", "ns", "ny", "rs", "rpb", "nu", "nx", "horizon", "iterations",
            "kkt", "signal-gain", "signal-state", "state-rows", "input-rows", "every", "rate",
        ),
    }
    for key, names in want.items():
        missing = [k for k in names if k not in run[key]]
        if missing:
            fail(f"{path}: the `{key}` line has no {', '.join(missing)}")
    return run


def check_method(run0, run1):
    """The factor NS_PER_TICK and instruction-driven time, checked."""
    cal0, cal1 = run0["calibration"], run1["calibration"]
    n = cal0["instructions"]
    # two timer reads, one tick of resolution each
    slack = 2 * NS_PER_TICK
    if abs(cal0["ticks"] * NS_PER_TICK - n) > slack:
        fail(f"calibration: {n} instructions counted as {cal0['ticks']} ticks x {NS_PER_TICK} at shift=0")
    if abs(cal1["ticks"] * NS_PER_TICK // 2 - n) > slack:
        fail(f"calibration: {n} instructions counted as {cal1['ticks']} ticks x {NS_PER_TICK}/2 at shift=1")
    for name, b0 in run0["bench"].items():
        b1 = run1["bench"].get(name)
        if b1 is None:
            fail(f"bench {name}: missing from the shift=1 run")
        for key in ("ticks", "baseline"):
            if abs(b1[key] - 2 * b0[key]) > 4:
                fail(f"bench {name}: {key} {b0[key]} at shift=0 but {b1[key]} at shift=1 (expected double)")
    return n, cal0["ticks"], cal1["ticks"]


def instructions(b):
    return (b["ticks"] - b["baseline"]) * NS_PER_TICK / b["calls"]


STATUS_BITS = [
    (1 << 0, "CLAMPED_AXIS_0"), (1 << 1, "CLAMPED_AXIS_1"), (1 << 2, "CLAMPED_AXIS_2"),
    (1 << 3, "CLAMPED_AXIS_3"), (1 << 4, "NON_FINITE_AXIS_0"), (1 << 5, "NON_FINITE_AXIS_1"),
    (1 << 6, "NON_FINITE_AXIS_2"), (1 << 7, "NON_FINITE_AXIS_3"), (1 << 8, "NON_FINITE_STATE"),
    (1 << 9, "LIMITED"), (1 << 10, "INEXACT"), (1 << 11, "FALLBACK"), (1 << 12, "INVALID_TABLE"),
    (1 << 13, "STATE_LIMITED"), (1 << 14, "INFEASIBLE"),
]
LIMITED, FALLBACK, STATE_LIMITED = 1 << 9, 1 << 11, 1 << 13


def status_names(bits):
    names = [n for b, n in STATUS_BITS if bits & b]
    return "|".join(names) if names else "EMPTY"


def kind_of(name):
    for kind in ("lqr", "mpc-cold", "mpc-warm", "mpc-apply"):
        if name.startswith(kind + "-"):
            return kind
    fail(f"bench {name}: unknown kind (update report.py)")


def mpc_work(d):
    """Multiply-adds of one solve (see runtime/src/mpc.rs, "Cost and
    determinism"): per iteration K (NV^2), the block-causal S~ and its
    transpose (2 x its entries) and the stage rows and their transpose
    (2 x N (rs ns + nc NU)); once, T dx, K dx and the bounds."""
    stage = d["horizon"] * (d["state-rows"] + d["input-rows"] * d["nu"])
    per_iter = d["kkt"] + 2 * d["signal-gain"] + 2 * stage
    once = d["signal-state"] + d["nu"] * d["nx"] + stage
    return per_iter, once


def main():
    if len(sys.argv) != 4:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    elf, path0, path1 = sys.argv[1:]
    f = footprint(elf)
    run0, run1 = parse_run(path0), parse_run(path1)
    n, t0, t1 = check_method(run0, run1)
    stack = run0["stack"]
    need = run0["stack-need"]
    d = run0["mpc-dims"]
    per_iter, once = mpc_work(d)
    iters = d["iterations"]
    macs = iters * per_iter + once
    solves_per_s = d["rate"] / d["every"]

    kb = lambda b: f"{b / 1024:.1f} KB"
    c = f["code"]
    print("Flash (bytes)")
    rows = [
        ("LQR step, gainsched_firmware_lqr (opt-level 3; with the runtime code it inlines)", c["lqr"]),
        ("MPC solve/apply/plan, gainsched_firmware_mpc (opt-level s; with what it inlines)", c["mpc"]),
        ("  gainsched_runtime::mpc functions out of line", c["runtime_mpc"]),
        ("  other gainsched_runtime functions (projections, tests; one copy per crate)", c["runtime_other"]),
        ("schedule tables (axes, K, x_trim, u_trim, the projection's pieces, SCHEDULE)", f["schedule_tables"]),
        ("MPC tables (MPC_* statics and MPC)", f["mpc_tables"]),
        ("other code (main, test harness, fmt, semihosting, cortex-m-rt, builtins)", f["other_code"]),
        ("other read-only data (test vectors, strings, fmt tables)", f["other_rodata"]),
        ("vector table (16 exceptions + the board's 32 interrupts)", f["vector_table"]),
    ]
    for label, b in rows:
        print(f"  {label:<84} {b:>7}")
    print(f"  {'total flash':<84} {f['flash']:>7}  ({kb(f['flash'])} of {kb(FLASH_BUDGET)})")
    print("RAM (bytes)")
    print(f"  {'.data + .bss + .uninit':<84} {f['statics']:>7}")
    print(f"  {'stack reserved (memory.x)':<84} {f['stack']:>7}")
    print(f"    {'peak use over the whole run (test harness included)':<82} {stack['peak']:>7}")
    print(
        f"    {'needed by one LQR step / MPC solve / MPC apply (beyond the caller; limits active)':<82} "
        f"{need['lqr']} / {need['mpc']} / {need['apply']}"
    )
    print(
        f"    {'MPC workspace (a static: in .bss above)':<82} {need['mpc-workspace']:>7}"
    )
    print(f"  {'total RAM':<84} {f['ram']:>7}  ({kb(f['ram'])} of {kb(RAM_BUDGET)})")

    print(
        f"Instructions per call (QEMU -icount shift=0, SysTick x {NS_PER_TICK}; "
        f"calibration: {n} instructions counted as {t0 * NS_PER_TICK} at shift=0, {t1 * NS_PER_TICK // 2} at shift=1)"
    )
    print(
        f"  MPC: {d['horizon']} blocks, NV = {d['nv']}, NR = {d['nr']} rows, {d['ns']} signals, "
        f"{iters} ADMM iterations: {macs:,} multiply-adds ({iters} x {per_iter:,} + {once:,}) "
        f"and {iters} x {d['nr']} row proximal maps, then the runtime's final steps"
    )
    lqr_over = []
    counts = {}
    per_solve_budget = MPC_RATE_BUDGET / solves_per_s
    for name, b in run0["bench"].items():
        kind = kind_of(name)
        ins = instructions(b)
        st = b.get("status", 0)
        counts[name] = (kind, ins, st)
        flags = status_names(st)
        if kind == "lqr":
            verdict = "ok" if ins < LQR_BUDGET else "OVER BUDGET"
            work = f"{LQR_FLOPS} FLOPs" + (" + projection" if st & LIMITED else "")
            print(f"  {name:<28} {ins:>11,.1f}   budget {LQR_BUDGET:>9,}  {verdict:<11}  {work}; {flags}")
            if ins >= LQR_BUDGET:
                lqr_over.append(f"{name}: {ins:,.0f} instructions, budget {LQR_BUDGET:,}")
        elif kind == "mpc-apply":
            print(f"  {name:<28} {ins:>11,.1f}   {'':<29}  the LQR + the plan's first correction; {flags}")
        else:
            verdict = "ok" if ins <= per_solve_budget else "OVER BUDGET"
            print(f"  {name:<28} {ins:>11,.1f}   budget {per_solve_budget:>9,.0f}  {verdict:<11}  {flags}")

    # the budget: solves per second x the worst cold solve with a
    # limit active (the worst of all cold solves is printed beside)
    cold = {k: (v, st) for k, (kind, v, st) in counts.items() if kind == "mpc-cold"}
    limited = {k: v for k, (v, st) in cold.items() if st & (LIMITED | STATE_LIMITED) and not st & FALLBACK}
    apply = {k: v for k, (kind, v, st) in counts.items() if kind == "mpc-apply"}
    if not limited or not apply:
        fail("no cold MPC solve with a limit active, or no mpc-apply bench line")
    worst_name = max(limited, key=limited.get)
    worst = limited[worst_name]
    any_name = max(cold, key=lambda k: cold[k][0])
    mpc_rate = solves_per_s * worst
    applies_per_s = d["rate"] - solves_per_s
    loop_rate = solves_per_s * max(worst, cold[any_name][0]) + applies_per_s * max(apply.values())
    mpc_ok = mpc_rate <= MPC_RATE_BUDGET
    print(f"MPC instructions per second of flight ({d['rate']} Hz, a solve every {d['every']} ticks)")
    print(
        f"  {solves_per_s:g} solves/s x {worst:,.0f} ({worst_name}, the worst cold solve with a limit active) = "
        f"{mpc_rate / 1e6:,.1f} M/s   budget {MPC_RATE_BUDGET / 1e6:,.0f} M/s   "
        f"{'ok' if mpc_ok else 'OVER BUDGET by x%.2f' % (mpc_rate / MPC_RATE_BUDGET)}"
    )
    print(f"  the worst cold solve of all: {cold[any_name][0]:,.0f} ({any_name})")
    print(
        f"  with the {applies_per_s:g} apply calls/s between solves (worst of each): {loop_rate / 1e6:,.1f} M/s "
        f"(the single-issue Cortex-M4 retires at most one instruction per cycle: "
        f"a core clock of at least {loop_rate / 1e6:,.0f} MHz for the MPC alone)"
    )

    bad = [f"instructions over budget, {o}" for o in lqr_over]
    if f["flash"] > FLASH_BUDGET:
        bad.append(f"flash {f['flash']} bytes > {FLASH_BUDGET}")
    if f["ram"] > RAM_BUDGET:
        bad.append(f"RAM {f['ram']} bytes > {RAM_BUDGET}")
    if stack["peak"] >= stack["reserved"]:
        bad.append(f"the stack was used to its last word ({stack['peak']} of {stack['reserved']} bytes): overflow")
    mpc_msg = (
        f"the MPC executes {mpc_rate / 1e6:,.1f} M instructions per second of flight "
        f"({solves_per_s:g} x {worst:,.0f}), over the budget of {MPC_RATE_BUDGET / 1e6:,.0f} M "
        f"(x{mpc_rate / MPC_RATE_BUDGET:.2f}; a cold solve would need <= {MPC_RATE_BUDGET / solves_per_s:,.0f})"
    )
    if not mpc_ok:
        bad.append(mpc_msg)
    if bad:
        fail("; ".join(bad))
    print(
        f"within budget: flash {f['flash']} <= {FLASH_BUDGET}, RAM {f['ram']} <= {RAM_BUDGET}, "
        f"LQR steps < {LQR_BUDGET:,} instructions"
    )
    print(f"MPC within budget: {mpc_rate / 1e6:,.1f} M <= {MPC_RATE_BUDGET / 1e6:,.0f} M instructions per second")


if __name__ == "__main__":
    main()
