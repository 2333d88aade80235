"""Checks the release artefacts that .ci/wheel left in dist/, before anything installs them.

The wheel must be what its name promises: abi3 for CPython 3.11 or newer, manylinux2014 (glibc
2.17 or newer) by its name, by its WHEEL file and by auditwheel's own reading of the extension,
no versioned glibc symbol newer than 2.17, the extension stripped, only the stable ABI used
(abi3audit), and the LICENSE inside. The sdist must hold what a build from it needs. Prints one
line per fact; exits 1 naming every check that failed.

Usage: python3 .ci/check_wheel.py [DIST]   (DIST defaults to dist/)
"""

import re
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

from elftools.elf.elffile import ELFFile
from elftools.elf.gnuversions import GNUVerNeedSection
from packaging.utils import parse_sdist_filename, parse_wheel_filename

# manylinux2014 is PEP 600's manylinux_2_17: the oldest glibc the wheel may ask for.
GLIBC_MAX = (2, 17)
PYTHON = "cp311"  # pyo3's abi3-py311 feature (Cargo.toml)
SDIST_NEEDS = ["pyproject.toml", "Cargo.toml", "Cargo.lock", "LICENSE", "rust/lib.rs"]

failures: list[str] = []


def check(ok: bool, what: str) -> None:
    print(("ok    " if ok else "FAIL  ") + what)
    if not ok:
        failures.append(what)


def one(dist: Path, pattern: str) -> Path:
    found = sorted(dist.glob(pattern))
    if len(found) != 1:
        sys.exit(f"check_wheel: expected one {pattern} in {dist}, found {len(found)}: {found}")
    return found[0]


def glibc_versions(elf: ELFFile) -> list[tuple[int, ...]]:
    """Every GLIBC_x.y version the shared object needs (its .gnu.version_r section)."""
    versions = []
    for section in elf.iter_sections():
        if isinstance(section, GNUVerNeedSection):
            for _, auxiliaries in section.iter_versions():
                for aux in auxiliaries:
                    m = re.fullmatch(r"GLIBC_(\d+(?:\.\d+)*)", aux.name)
                    if m:
                        versions.append(tuple(int(p) for p in m.group(1).split(".")))
    return versions


def check_wheel(wheel: Path, repo: Path) -> None:
    name, version, _, tags = parse_wheel_filename(wheel.name)
    print(f"wheel {wheel.name}: {wheel.stat().st_size} bytes")
    check({t.interpreter for t in tags} == {PYTHON}, f"interpreter tag is {PYTHON}")
    check({t.abi for t in tags} == {"abi3"}, "abi tag is abi3")
    platforms = {t.platform for t in tags}
    check(
        platforms == {"manylinux2014_x86_64", "manylinux_2_17_x86_64"},
        f"platform tags are manylinux2014 / manylinux_2_17 (got {sorted(platforms)})",
    )

    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        info = f"{name.replace('-', '_')}-{version}.dist-info"
        wheel_file = z.read(f"{info}/WHEEL").decode()
        inner = {ln.split(": ", 1)[1] for ln in wheel_file.splitlines() if ln.startswith("Tag:")}
        check(inner == {str(t) for t in tags}, "the WHEEL file's tags are the file name's")
        metadata = z.read(f"{info}/METADATA").decode()
        licence = f"{info}/licenses/LICENSE"
        check(
            licence in names and z.read(licence) == (repo / "LICENSE").read_bytes(),
            f"{licence} is the repository's LICENSE",
        )
        check("License-File: LICENSE" in metadata.splitlines(), "METADATA names License-File")
        extensions = [n for n in names if n.endswith(".so")]
        check(
            extensions == ["fractalcrush/_core.abi3.so"],
            f"one extension, fractalcrush/_core.abi3.so (got {extensions})",
        )
        for ext in extensions:
            data = z.read(ext)
            out = wheel.parent / Path(ext).name
            out.write_bytes(data)
            try:
                with out.open("rb") as f:
                    elf = ELFFile(f)
                    sections = [s.name for s in elf.iter_sections()]
                    versions = glibc_versions(elf)
            finally:
                out.unlink()
            print(f"extension {ext}: {len(data)} bytes")
            check(
                ".symtab" not in sections and not any(s.startswith(".debug") for s in sections),
                "the extension is stripped (no .symtab, no .debug_* sections)",
            )
            newest = max(versions)
            newest_text = "GLIBC_" + ".".join(map(str, newest))
            check(newest <= GLIBC_MAX, f"newest versioned glibc symbol {newest_text} <= 2.17")

    # auditwheel reads the extension itself: its verdict, not the file name, decides the tag.
    shown = subprocess.run(
        [sys.executable, "-m", "auditwheel", "show", str(wheel)],
        capture_output=True,
        text=True,
        check=False,
    )
    text = " ".join(shown.stdout.split())
    print("auditwheel show: " + text)
    m = re.search(r'consistent with the following platform tag: "manylinux_2_(\d+)_x86_64"', text)
    check(
        shown.returncode == 0 and m is not None and int(m.group(1)) <= GLIBC_MAX[1],
        "auditwheel finds the wheel manylinux_2_17 (manylinux2014) compatible",
    )
    audit = subprocess.run(
        [sys.executable, "-m", "abi3audit", "--strict", "--summary", str(wheel)],
        capture_output=True,
        text=True,
        check=False,
    )
    print("abi3audit: " + " ".join((audit.stdout + audit.stderr).split()))
    check(audit.returncode == 0, "abi3audit: the extension uses only the stable ABI of 3.11")


def check_sdist(sdist: Path) -> None:
    name, version = parse_sdist_filename(sdist.name)
    print(f"sdist {sdist.name}: {sdist.stat().st_size} bytes")
    with tarfile.open(sdist) as t:
        members = set(t.getnames())
    root = f"{name}-{version}"
    for needed in SDIST_NEEDS:
        check(f"{root}/{needed}" in members, f"the sdist holds {needed}")


def main() -> None:
    repo = Path(__file__).resolve().parent.parent
    dist = Path(sys.argv[1]) if len(sys.argv) > 1 else repo / "dist"
    check_wheel(one(dist, "*.whl"), repo)
    check_sdist(one(dist, "*.tar.gz"))
    if failures:
        sys.exit("check_wheel: failed: " + "; ".join(failures))


if __name__ == "__main__":
    main()
