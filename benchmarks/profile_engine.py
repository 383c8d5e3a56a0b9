"""Where a whole call's time goes: Linux ``perf`` samples, named by engine function.

Run: ``python benchmarks/profile_engine.py [SCENARIO] [METHOD] [--seconds S] [--top K]``
(default: example2 RK45, 6 s, 25 rows). The script compiles the engine into a temporary,
empty cache (a few minutes once: only a fresh compile keeps the machine code's symbol
names; functions loaded from the disk cache have none), lists the address of every engine
function in this process, then samples itself with ``perf record`` while it calls
``simulate(SCENARIO, backend="compiled", method=METHOD, rtol=1e-6, atol=1e-9)`` in a loop,
and prints the share of samples of each function: engine functions as ``entry:function``
(the entry point whose machine code holds the copy), the maths library (``__sin_fma``,
``__expm1_fma`` for ``tanh`` ...), Python's interpreter, and Numba's runtime
(``NRT_incref``/``NRT_decref``: reference counting, see docs/performance.md). A share is
*self* time (perf's call chains do not pass through the engine's machine code). A sample
is named by the nearest engine function below its address: code the dispatchers do not
list (the parallel loops' gufuncs of the twins) takes a neighbour's name, so read a
large share under an unexpected name (``new_record:cfunc...``) as unnamed code.

Needs ``perf`` (Debian: ``linux-perf``) and permission to sample this process.
"""

from __future__ import annotations

import argparse
import bisect
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time


def _demangle(name: str) -> str:
    """``_ZN<len><module><len><function>...`` -> ``function`` (Numba's Itanium-style names)."""
    s, parts = name[3:], []
    while s and s[0].isdigit():
        n = int(re.match(r"\d+", s).group())
        d = len(str(n))
        parts.append(s[d : d + n])
        s = s[d + n :]
    return ".".join(parts[1:]) or name[:40]


def engine_symbols(module) -> list[tuple[int, str]]:
    """``(address, "entry:function")`` of every function compiled in this process, sorted."""
    from numba.core.registry import CPUDispatcher

    out, seen = [], set()
    for entry in dir(module):
        disp = getattr(module, entry)
        if not isinstance(disp, CPUDispatcher):
            continue
        for cres in disp.overloads.values():
            lib = cres.library
            if id(lib) in seen or lib._final_module is None:
                continue
            seen.add(id(lib))
            for fn in lib._final_module.functions:
                if fn.is_declaration:
                    continue
                try:
                    address = lib.get_pointer_to_function(fn.name)
                except Exception:  # noqa: BLE001 - a function without machine code
                    continue
                if address:
                    out.append((address, f"{entry}:{_demangle(fn.name)}"))
    return sorted(out)


def shares(script: str, symbols: list[tuple[int, str]]) -> tuple[int, collections.Counter]:
    """Samples per function from ``perf script -F ip,sym`` text."""
    addresses = [a for a, _ in symbols]
    counts: collections.Counter = collections.Counter()
    total = 0
    for line in script.splitlines():
        fields = line.split(None, 1)
        if not fields:
            continue
        total += 1
        if len(fields) == 1 or "[unknown]" in fields[1]:
            k = bisect.bisect_right(addresses, int(fields[0], 16)) - 1
            name = symbols[k][1] if k >= 0 else "(unknown)"
            if ":NRT_" in name:  # the runtime's own functions, wherever they were linked
                name = name.split(":", 1)[1]
            counts[name] += 1
        else:
            counts[fields[1].split("(")[0].strip()] += 1
    return total, counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="example2")
    ap.add_argument("method", nargs="?", default="RK45")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--top", type=int, default=25)
    args = ap.parse_args(argv)
    perf = shutil.which("perf")
    if perf is None:
        print("profile_engine: needs Linux perf on PATH (Debian: linux-perf)", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="rdsc-profile-") as tmp:
        os.environ["RESILIENT_DSC_CACHE"] = tmp  # before the package reads it
        from resilient_dsc import simulate
        from resilient_dsc.errors import InputError
        from resilient_dsc.sim._fast.modules import engine_module

        kw = dict(backend="compiled", method=args.method, rtol=1e-6, atol=1e-9)
        print(f"compiling the engine for {args.scenario} {args.method} (empty cache) ...")
        start = time.perf_counter()
        try:
            simulate(args.scenario, **kw)
        except (InputError, ValueError) as exc:  # an unknown scenario or method: one line
            print(f"profile_engine: {exc}", file=sys.stderr)
            return 2
        print(f"compiled in {time.perf_counter() - start:.0f} s")
        symbols = engine_symbols(engine_module())
        data = os.path.join(tmp, "perf.data")
        rec = subprocess.Popen(
            [perf, "record", "-q", "-F", "4000", "-p", str(os.getpid()), "-o", data, "--"]
            + ["sleep", str(args.seconds)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        time.sleep(0.3)  # perf attaches
        calls = 0
        while rec.poll() is None:
            simulate(args.scenario, **kw)
            calls += 1
        if rec.returncode != 0:
            print(f"profile_engine: perf record failed: {rec.stderr.read().decode()}")
            return 1
        script = subprocess.run(
            [perf, "script", "-i", data, "-F", "ip,sym"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    total, counts = shares(script, symbols)
    load = " ".join(open("/proc/loadavg").read().split()[:3])
    print(f"{args.scenario} {args.method}: {calls} whole calls, {total} samples, load {load}")
    for name, n in counts.most_common(args.top):
        print(f"{100.0 * n / max(total, 1):6.1f}%  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
