"""Build of the controller's bare-metal target program ``r3pc_target.elf`` (Cortex-M4F, Arm MPS2 AN386 as
emulated by qemu-system-arm): the single-precision library ``m4/libr3pc_m4.a`` linked with the startup code,
semihosting I/O and the request loop of ``controller/c/target/`` against the linker script ``an386.ld``
(its MEMORY regions FLASH and RAM are the project's memory budget, read here as FLASH_BUDGET and RAM_BUDGET).
Called by :func:`controller.codegen.build_libraries` after the M4 library; writes ``target/r3pc_target.elf``,
its map, disassembly and ``target/size.json``.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

from controller import cgen_toolchain as tc
from controller import cgen_layout as layout

TARGET_C_DIR = layout.C_DIR / "target"
LINKER_SCRIPT = TARGET_C_DIR / "an386.ld"
SOURCES = tuple(TARGET_C_DIR / n for n in ("startup.c", "semihost.c", "main.c"))
ELF_NAME = "r3pc_target.elf"

_REGION_RE = re.compile(r"^\s*(\w+)\s*(?:\([^)]*\))?\s*:\s*ORIGIN\s*=\s*\w+\s*,\s*LENGTH\s*=\s*(\d+)\s*([KM]?)\s*$",
                        re.M)


def memory_regions(script: Path = LINKER_SCRIPT) -> dict[str, int]:
    """LENGTH (bytes) of every region of the linker script's MEMORY block."""
    block = re.search(r"^MEMORY\s*\{(.*?)\}", script.read_text(), re.M | re.S)
    if block is None:
        raise tc.ToolchainError(f"{script} has no MEMORY block")
    scale = {"": 1, "K": 1024, "M": 1024 * 1024}
    return {m.group(1): int(m.group(2)) * scale[m.group(3)] for m in _REGION_RE.finditer(block.group(1))}


_REGIONS = memory_regions()
#: the project's memory budget of the Cortex-M4F (bytes): the linker script's FLASH and RAM regions
FLASH_BUDGET = _REGIONS["FLASH"]
RAM_BUDGET = _REGIONS["RAM"]


def sections(elf: Path) -> dict[str, int]:
    """Loaded and reserved section sizes (bytes) of an ELF from ``arm-none-eabi-size -A``."""
    out = tc.run([tc.ARM_SIZE, "-A", elf])
    sizes = {}
    for ln in out.splitlines():
        parts = ln.split()
        if (len(parts) == 3 and parts[0].startswith(".") and parts[1].isdigit()
                and not parts[0].startswith((".debug", ".comment", ".ARM.attributes"))):
            sizes[parts[0]] = int(parts[1])
    return sizes


def build(build_dir: Path) -> dict:
    """Compile and link the target program into build_dir/target/ from build_dir/m4/libr3pc_m4.a (which must
    exist); returns and writes its sizes (target/size.json)."""
    lib = build_dir / "m4" / "libr3pc_m4.a"
    if not lib.exists():
        raise tc.ToolchainError(f"{lib} is missing: build the Cortex-M4F library first (controller.codegen)")
    out = build_dir / "target"
    out.mkdir(parents=True, exist_ok=True)
    incs = [f"-I{d}" for d in (*layout.sources(build_dir, "float").include_dirs, TARGET_C_DIR)]
    elf = out / ELF_NAME
    tc.run([tc.ARM_CC, *tc.M4_COMPILE, *incs, *SOURCES, "-o", elf, f"-L{lib.parent}", "-l:libr3pc_m4.a", *tc.M4_LINK,
            *tc.M4_BARE_METAL_LINK, "-T", LINKER_SCRIPT, "-Wl,-Map=" + str(out / "r3pc_target.map"), *tc.LIBM], cwd=out)
    (out / "r3pc_target.dis").write_text(tc.run([tc.ARM_OBJDUMP, "-d", elf]))
    sec = sections(elf)
    sizes = {"sections": sec, "flash": sec.get(".text", 0) + sec.get(".ARM.exidx", 0) + sec.get(".data", 0),
             "ram_static": sec.get(".data", 0) + sec.get(".bss", 0), "stack_reserved": sec.get(".stack", 0),
             "io_buffers": sec.get(".iobuf", 0)}
    (out / "size.json").write_text(json.dumps(sizes, indent=1))
    return sizes
