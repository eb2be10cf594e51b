"""``make gpu-bundle``: the wheels a GPU machine without internet lacks, for one Python version.

The machine the bundle is for has Python 3.12 with torch 2.11 (CUDA), numpy, scipy, pandas,
matplotlib, tqdm, imageio and pytest, and nothing else of lrprl's dependencies. The bundle is
the closure of lrprl's runtime requirements as this environment resolved them (the exact
versions of constraints.txt), minus :data:`PRESENT` and :data:`LEFT_OUT`, each downloaded as a
binary wheel for ``--python-version`` and manylinux x86-64 (a source-only package, antlr4's
runtime, is built into a pure-Python wheel here). Installed there with
``pip install --no-index --no-deps --target <dir> <bundle>/*.whl`` (bench/gpu_check.sh does).

    python bench/gpu_bundle.py [--out gpu-bundle] [--python-version 3.12] [--limit-mib 60]

The same command with ``--python-version 3.11`` makes the bundle's twin for this machine, with
which the check is tested here on the CPU.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

PRESENT = {  # on the GPU machine: torch and its own dependencies, the scientific stack, pytest
    "torch", "filelock", "fsspec", "jinja2", "markupsafe", "mpmath", "networkx", "sympy",
    "typing-extensions", "setuptools", "numpy", "scipy", "pandas", "python-dateutil", "tzdata",
    "six", "matplotlib", "contourpy", "cycler", "fonttools", "kiwisolver", "packaging", "pillow",
    "pyparsing", "tqdm", "imageio", "pytest", "iniconfig", "pluggy",
}  # fmt: skip
LEFT_OUT = {"lrprl", "imageio-ffmpeg"}  # lrprl travels as source; ffmpeg (~30 MB) only writes videos
# gymnasium-robotics ships every robot's meshes (25 MB); lrprl needs the Fetch model alone: its
# wheel is rewritten without the other robots' assets (the same version, its code untouched)
SLIM = {
    "gymnasium-robotics": (
        "gymnasium_robotics/envs/assets/",
        ("gymnasium_robotics/envs/assets/fetch/", "gymnasium_robotics/envs/assets/stls/fetch/",
         "gymnasium_robotics/envs/assets/textures/"),
    ),
}  # fmt: skip
PLATFORMS = ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64")


def closure(root: str = "lrprl") -> dict[str, str]:
    """Every installed distribution ``root`` needs at run time (no extras): name → version."""
    seen: dict[str, str] = {}

    def walk(name: str) -> None:
        key = canonicalize_name(name)
        if key in seen:
            return
        try:
            dist = distribution(key)
        except PackageNotFoundError:
            return
        seen[key] = dist.version.split("+")[0]
        for text in dist.requires or []:
            req = Requirement(text)
            if req.marker is None or req.marker.evaluate({"extra": ""}):
                walk(req.name)

    walk(root)
    return seen


def download(name: str, version: str, out: Path, python: str) -> None:
    pip = [sys.executable, "-m", "pip", "download", "-q", "--no-deps", "-d", str(out)]
    binary = [
        *pip,
        "--only-binary=:all:",
        "--python-version",
        python,
        *(f"--platform={p}" for p in PLATFORMS),
    ]
    if subprocess.run([*binary, f"{name}=={version}"], capture_output=True, text=True).returncode == 0:
        return
    # source only (antlr4-python3-runtime): a wheel built here, pure Python by construction
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), f"{name}=={version}"],
        capture_output=True, text=True,
    )  # fmt: skip
    if build.returncode != 0:
        raise SystemExit(
            f"{name}=={version}: no wheel for Python {python} and no build ({build.stderr[-500:]})"
        )
    built = sorted(out.glob(f"{name.replace('-', '_')}-{version}-*.whl"))
    if not built or not built[-1].name.endswith("-py3-none-any.whl"):
        raise SystemExit(f"{name}=={version}: the wheel built here is not pure Python ({built})")


def slim(wheel: Path, drop_under: str, keep: tuple[str, ...]) -> None:
    """Rewrite ``wheel`` without the files under ``drop_under`` except those under ``keep``; its
    RECORD lists what is left, with fresh hashes (pip checks them)."""
    import base64
    import hashlib
    import zipfile

    tmp = wheel.with_suffix(".slim")
    with zipfile.ZipFile(wheel) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        record = next(n for n in src.namelist() if n.endswith(".dist-info/RECORD"))
        rows = []
        for info in src.infolist():
            name = info.filename
            if name == record or (name.startswith(drop_under) and not name.startswith(keep)):
                continue
            data = src.read(name)
            dst.writestr(info, data)
            digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
            rows.append(f"{name},sha256={digest},{len(data)}")
        dst.writestr(record, "\n".join([*rows, f"{record},,"]) + "\n")
    tmp.replace(wheel)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="gpu-bundle")
    ap.add_argument("--python-version", default="3.12")
    ap.add_argument("--limit-mib", type=float, default=60.0)
    args = ap.parse_args()
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    wanted = {n: v for n, v in sorted(closure().items()) if n not in PRESENT | LEFT_OUT}
    for name, version in wanted.items():
        download(name, version, out, args.python_version)
        if name in SLIM:
            (wheel,) = out.glob(f"{name.replace('-', '_')}-{version}-*.whl")
            slim(wheel, *SLIM[name])
    wheels = sorted(out.glob("*.whl"))
    size = sum(w.stat().st_size for w in wheels) / 2**20
    (out / "requirements.txt").write_text("".join(f"{n}=={v}\n" for n, v in wanted.items()))
    for w in wheels:
        print(f"{w.stat().st_size / 2**20:7.2f} MiB {w.name}")
    print(f"{len(wheels)} wheels for Python {args.python_version}, {size:.1f} MiB in {out}/")
    if size > args.limit_mib:
        raise SystemExit(
            f"gpu-bundle: {size:.1f} MiB exceeds the {args.limit_mib:.0f} MiB limit (the working tree that travels "
            "holds 64 MiB in all); the largest wheels are listed above"
        )


if __name__ == "__main__":
    main()
