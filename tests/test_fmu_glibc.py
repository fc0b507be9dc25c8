"""The shipped Linux FMU binaries load on glibc >= 2.17: the newest GLIBC symbol version any of them needs
(``objdump -T``, undefined symbols) is at most ``cgen_toolchain.MAX_GLIBC``, whatever glibc built them; and the
compatibility header binds every libm function that this machine's glibc exports in a newer version too."""
from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import pytest

from controller import cgen_toolchain as tc

from _fmu_support import FMU_NAMES, VERSIONS, fmu_file

_VERSIONED = re.compile(r"\(?(GLIBC_(\d+)\.(\d+)(?:\.\d+)?)\)?\s+(\S+)\s*$")


def _needed_versions(binary: Path) -> dict[str, tuple[int, int]]:
    """Undefined symbol -> the GLIBC version it binds to (objdump -T)."""
    out = subprocess.run(["objdump", "-T", str(binary)], capture_output=True, text=True, check=True).stdout
    need = {}
    for line in out.splitlines():
        m = _VERSIONED.search(line)
        if m and "*UND*" in line:
            need[m.group(4)] = (int(m.group(2)), int(m.group(3)))
    return need


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", FMU_NAMES)
def test_shipped_linux_binary_needs_at_most_glibc_2_17(name, version, tmp_path):
    folder = "linux64" if version == 2 else "x86_64-linux"
    with zipfile.ZipFile(fmu_file(name, version)) as z:
        z.extract(f"binaries/{folder}/{name}.so", tmp_path)
    need = _needed_versions(tmp_path / "binaries" / folder / f"{name}.so")
    # the binaries do call libm (the glue fmax; the models exp, except the wrench table's lookup, which needs
    # none): the check has something to check
    assert need and "fmax" in need and (name == "WrenchSchedule" or "exp" in need)
    too_new = {s: v for s, v in need.items() if v > tc.MAX_GLIBC}
    assert not too_new, f"{name} FMI {version} needs glibc {max(too_new.values())} for {sorted(too_new)}"
    print(f"{name} FMI {version}: highest GLIBC version needed {'.'.join(map(str, max(need.values())))}")


def test_compat_header_covers_every_reversioned_libm_function():
    """Every libm function this machine's glibc exports both in an old (<= 2.17) and a newer version is bound
    to the old one by the header (a newly used one would otherwise slip through until a binary calls it)."""
    libm = subprocess.run(["gcc", "-print-file-name=libm.so.6"], capture_output=True, text=True).stdout.strip()
    if not Path(libm).is_file():
        pytest.skip("not a glibc system (no libm.so.6)")
    out = subprocess.run(["objdump", "-T", libm], capture_output=True, text=True, check=True).stdout
    versions: dict[str, set[tuple[int, int]]] = {}
    for line in out.splitlines():
        m = _VERSIONED.search(line)
        if m:
            versions.setdefault(m.group(4), set()).add((int(m.group(2)), int(m.group(3))))
    reversioned = {s for s, vs in versions.items() if min(vs) <= tc.MAX_GLIBC < max(vs)}
    bound = set(re.findall(r'\.symver (\w+),\1@GLIBC_2\.2\.5', tc.GLIBC_COMPAT_HEADER.read_text()))
    assert reversioned and reversioned <= bound, sorted(reversioned - bound)
