"""Plant FMUs built once per test session: example2's plant by ``export-fmu --plant`` and
``oscillators.fmu`` from the hand-written C model in ``data/`` with FMPy's build tooling."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def ex2_dir(tmp_path_factory) -> Path:
    """A folder with example2_plant.fmu and example2_fmu.toml (its [plant] scenario)."""
    from resilient_dsc.fmi import export_fmu
    from resilient_dsc.fmi.package import find_compiler

    if find_compiler() is None:
        pytest.skip("no C compiler")
    folder = tmp_path_factory.mktemp("ex2plant")
    export_fmu("example2", folder, plant=True)
    shutil.copy(DATA / "example2_fmu.toml", folder)
    return folder


@pytest.fixture(scope="session")
def osc_dir(tmp_path_factory) -> Path:
    """A folder with oscillators.fmu (FMPy's build_platform_binary, cmake) and its scenarios."""
    if shutil.which("cmake") is None or shutil.which("cc") is None:
        pytest.skip("cmake and a C compiler are needed to build the test FMU")
    import fmpy
    from fmpy.build import build_platform_binary
    from fmpy.util import create_zip_archive

    folder = tmp_path_factory.mktemp("oscplant")
    unzip = folder / "unzipped"
    (unzip / "sources").mkdir(parents=True)
    shutil.copy(DATA / "oscillators.xml", unzip / "modelDescription.xml")
    shutil.copy(DATA / "oscillators.c", unzip / "sources")
    for h in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
        shutil.copy(Path(fmpy.__file__).parent / "c-code" / h, unzip / "sources")
    (folder / "build").mkdir()
    build_platform_binary(unzip, build_dir=folder / "build")
    create_zip_archive(folder / "oscillators.fmu", unzip)
    for name in ("oscillators.toml", "oscillators_fmu.toml"):
        shutil.copy(DATA / name, folder)
    return folder
