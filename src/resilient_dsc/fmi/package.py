"""Packaging an FMU: sources/, binaries/<platform>/ (when a C compiler is found), the zip.

The FMU is assembled in memory and written with one atomic rename
(:func:`resilient_dsc._atomic.atomic_path`): a reader sees the previous file or the complete
new one. The FMI 2.0 headers in ``sources/`` are the Modelica Association's (2-Clause BSD
licence, text in each header), as shipped by FMPy; they are bundled here under ``c/``.
"""

from __future__ import annotations

import io
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .._atomic import atomic_path

#: FMI 2.0 headers and the API glue bundled in every FMU's sources/
STATIC_SOURCES = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h", "fmi2_glue.c")
COMPILERS = ("cc", "gcc", "clang")
#: strict IEEE arithmetic: no fused multiply-add contraction (same numbers as the Python laws)
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-ffp-contract=off", "-Wall")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed: the same model gives the same bytes


@dataclass(frozen=True)
class BuildResult:
    """What :func:`write_fmu` did."""

    path: Path
    platform: str | None  #: FMI platform folder compiled for (None: source-only FMU)
    note: str | None  #: why there is no binary (None: there is one)


def static_source(name: str) -> str:
    return (resources.files(__package__) / "c" / name).read_text(encoding="utf-8")


def fmi_platform() -> tuple[str, str] | None:
    """``(folder, shared library suffix)`` of this machine in FMI 2.0 terms, or None."""
    bits = "64" if sys.maxsize > 2**32 else "32"
    system = platform.system()
    if system == "Linux":
        return f"linux{bits}", ".so"
    if system == "Darwin":
        return f"darwin{bits}", ".dylib"
    return None


def find_compiler() -> str | None:
    return next((c for c in COMPILERS if shutil.which(c)), None)


def compile_binary(identifier: str, sources: dict[str, str]) -> tuple[bytes | None, str | None]:
    """``(shared library bytes, None)``, or ``(None, note)`` when it cannot be built here."""
    plat = fmi_platform()
    cc = find_compiler()
    if plat is None:
        return None, f"no binary: compiling on {platform.system()} is not supported (source FMU)"
    if cc is None:
        return None, "no binary: no C compiler (cc, gcc, clang) on PATH (source FMU)"
    with tempfile.TemporaryDirectory(prefix="rdsc-fmu-") as tmp:
        folder = Path(tmp)
        for name, text in sources.items():
            (folder / name).write_text(text, encoding="utf-8")
        lib = folder / f"{identifier}{plat[1]}"
        cfiles = sorted(n for n in sources if n.endswith(".c"))
        proc = subprocess.run(
            [cc, *CFLAGS, "-shared", "-o", str(lib), *cfiles, "-lm"],
            cwd=folder,
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            first = (proc.stderr.strip().splitlines() or ["?"])[0]
            return None, f"no binary: {cc} failed ({first}) (source FMU)"
        return lib.read_bytes(), None


def write_fmu(
    path: Path, identifier: str, model_description: str, sources: dict[str, str], *, binary=True
) -> BuildResult:
    """Zip ``modelDescription.xml``, ``sources/`` and (``binary``) ``binaries/<platform>/``."""
    lib, note = compile_binary(identifier, sources) if binary else (None, "no binary requested")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:

        def add(name: str, data: bytes, mode: int = 0o644) -> None:
            info = zipfile.ZipInfo(name, _ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = mode << 16
            zf.writestr(info, data)

        add("modelDescription.xml", model_description.encode("utf-8"))
        for name in sorted(sources):
            add(f"sources/{name}", sources[name].encode("utf-8"))
        plat = None
        if lib is not None:
            folder, suffix = fmi_platform()
            plat = folder
            add(f"binaries/{folder}/{identifier}{suffix}", lib, 0o755)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.getvalue())
    return BuildResult(Path(path), plat, note)
