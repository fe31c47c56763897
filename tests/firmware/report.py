#!/usr/bin/env python3
"""Footprint and instruction counts of the Cortex-M4F firmware image.

    python3 tests/firmware/report.py ELF RUN_SHIFT0 RUN_SHIFT1

ELF is examples/firmware's image; RUN_SHIFT0 and RUN_SHIFT1 are what it
printed under QEMU with `-icount shift=0` and `shift=1` (tests/firmware/qemu.sh
captures them). Prints the flash/RAM split (from the ELF's sections and symbol
sizes, parsed here with the standard library) and instructions per call, with
the budgets of issue 6.

Fails (exit 1) when the image exceeds 64 KB of flash or 8 KB of RAM (stack
included), when the stack was used to its last word, or when the counting
method does not check out: the calibration loop of known length must count
as such, and every tick count must double from shift=0 to shift=1 (virtual
time driven by executed instructions), and when a call's instruction count
reaches its budget (a scheduled LQR step 1,500, an MPC solve 60,000). The
counts are exact, not timings: the same image executes the same
instructions on every run and every host, so the budget check is
deterministic.
"""

import re
import struct
import sys

FLASH_BUDGET = 64 * 1024
RAM_BUDGET = 8 * 1024
# instructions per call
BUDGETS = {"lqr": 1_500, "mpc": 60_000}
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

    runtime_code = schedule_tables = mpc_tables = 0
    seen = set()
    for name, value, sz, typ, sec in symbols:
        if sz == 0 or (value, sz) in seen:
            continue
        seen.add((value, sz))
        path = path_of(name)
        if sec == ".text" and typ == STT_FUNC and path[:1] == ["gainsched_runtime"]:
            runtime_code += sz
        elif sec == ".rodata" and typ == STT_OBJECT and len(path) >= 3 and path[-2] == "schedule":
            if path[-1].startswith("MPC"):
                mpc_tables += sz
            else:
                schedule_tables += sz
    if schedule_tables == 0 or mpc_tables == 0 or runtime_code == 0:
        fail("could not find the runtime's functions or the table symbols in the ELF")
    return {
        "vector_table": size(".vector_table"),
        "runtime_code": runtime_code,
        "other_code": size(".text") - runtime_code,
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
            run["bench"][line.split()[1]] = {k: int(v) for k, v in fields(line).items()}
        elif word in ("calibration", "stack-need", "stack", "mpc-dims"):
            run[word] = {k: int(v) for k, v in fields(line).items()}
    for key in ("calibration", "stack-need", "stack", "mpc-dims"):
        if key not in run:
            fail(f"{path}: no `{key}` line")
    if not run["bench"]:
        fail(f"{path}: no `bench` lines")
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
    dims = run0["mpc-dims"]
    keys = ("nv", "nz", "nu", "nx", "iterations", "kkt")
    missing = [k for k in keys if k not in dims]
    if missing:
        fail(f"{path0}: the `mpc-dims` line has no {', '.join(missing)}")
    nv, nz, nu, nx, iters, kkt = (dims[k] for k in keys)
    # Douglas-Rachford: M (2z - t^) per iteration over M's diagonal blocks
    # (kkt entries), the two state gains once; the N stage projections per
    # iteration are not multiply-adds
    macs_iter = kkt
    macs = iters * macs_iter + 2 * nv * nx

    kb = lambda b: f"{b / 1024:.1f} KB"
    print("Flash (bytes)")
    rows = [
        ("runtime code (gainsched_runtime functions)", f["runtime_code"]),
        ("schedule tables (axes, K, x_trim, u_trim, SCHEDULE)", f["schedule_tables"]),
        ("MPC tables (M, two gains, MPC)", f["mpc_tables"]),
        ("other code (main, test harness, fmt, semihosting, cortex-m-rt, builtins)", f["other_code"]),
        ("other read-only data (test vectors, strings, fmt tables)", f["other_rodata"]),
        ("vector table (cortex-m-rt default: 16 + 240 entries)", f["vector_table"]),
    ]
    for label, b in rows:
        print(f"  {label:<76} {b:>7}")
    print(f"  {'total flash':<76} {f['flash']:>7}  ({kb(f['flash'])} of {kb(FLASH_BUDGET)})")
    print("RAM (bytes)")
    print(f"  {'.data + .bss + .uninit':<76} {f['statics']:>7}")
    print(f"  {'stack reserved (memory.x)':<76} {f['stack']:>7}")
    print(f"    {'peak use over the whole run (test harness included)':<74} {stack['peak']:>7}")
    print(f"    {'needed by one LQR step / one MPC solve (saturating state)':<74} {need['lqr']:>3} / {need['mpc']}")
    print(f"    {'MPC workspace (the caller keeps it; in the peak above)':<74} {need['mpc-workspace']:>7}")
    print(f"  {'total RAM':<76} {f['ram']:>7}  ({kb(f['ram'])} of {kb(RAM_BUDGET)})")

    print(
        f"Instructions per call (QEMU -icount shift=0, SysTick x {NS_PER_TICK}; "
        f"calibration: {n} instructions counted as {t0 * NS_PER_TICK} at shift=0, {t1 * NS_PER_TICK // 2} at shift=1)"
    )
    over = []
    for name, b in run0["bench"].items():
        kind = "lqr" if name.startswith("lqr") else "mpc"
        ins = instructions(b)
        budget = BUDGETS[kind]
        work = f"{LQR_FLOPS} FLOPs" if kind == "lqr" else f"{macs:,} MACs ({iters} iterations x {macs_iter:,} + {macs - iters * macs_iter}) + {iters + 1} x {nv // nu} stage projections"
        if kind == "lqr" and name != "lqr-inside":
            work = f"{LQR_FLOPS} FLOPs + projection"
        verdict = "ok" if ins < budget else "OVER BUDGET"
        print(f"  {name:<18} {ins:>11,.1f}   budget {budget:>6,}  {verdict:<11}  {work}")
        if ins >= budget:
            over.append(f"{name}: {ins:,.0f} instructions, budget {budget:,}")
    bad = [f"instructions over budget, {o}" for o in over]
    if f["flash"] > FLASH_BUDGET:
        bad.append(f"flash {f['flash']} bytes > {FLASH_BUDGET}")
    if f["ram"] > RAM_BUDGET:
        bad.append(f"RAM {f['ram']} bytes > {RAM_BUDGET}")
    if stack["peak"] >= stack["reserved"]:
        bad.append(f"the stack was used to its last word ({stack['peak']} of {stack['reserved']} bytes): overflow")
    if bad:
        fail("; ".join(bad))
    print(f"within budget: flash {f['flash']} <= {FLASH_BUDGET}, RAM {f['ram']} <= {RAM_BUDGET}, instructions per call as above")


if __name__ == "__main__":
    main()
