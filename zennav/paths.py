"""Where the shared benchmark data lives: ``../shared`` beside the checkout."""

from __future__ import annotations

from pathlib import Path


def default_movingai_dir() -> Path:
    """``../shared/benchmarks/movingai`` from the working directory, else beside the checkout."""
    rel = Path("..") / "shared" / "benchmarks" / "movingai"
    here = Path.cwd() / rel
    if here.is_dir():
        return here
    return Path(__file__).resolve().parents[1] / rel


def movingai_maps(root: Path) -> list[tuple[str, Path, Path]]:
    """(name, .map, .map.scen) for every map under ``root`` that has its scenario file."""
    out = []
    for m in sorted(root.rglob("*.map")):
        scen = m.with_name(m.name + ".scen")
        if scen.is_file():
            out.append((m.stem, m, scen))
    return out
