"""docs/benchmarks.md: every benchmark's last results in one page, made from docs/benchmarks-*.md.

Each benchmark script keeps its own file (docs/benchmarks-paper.md, -drivers, -magnetic, -load, -soak, -soak-server, -outliers, -throughput,
-motion-design)
and calls rebuild() after writing it, so docs/benchmarks.md always holds the latest of each, in the
order below, with links to the scripts that made them.

    .venv/bin/python benchmarks/benchmarks_index.py     # rebuild the page from the files as they are
"""

from __future__ import annotations

from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: (file stem, the script that writes it, what it shows)
SECTIONS = [
    ("benchmarks-paper", "benchmarks/paper_fig3_fig4.py", "the paper's Fig. 3 and Fig. 4 in simulation; solver and correction speed"),
    ("benchmarks-drivers", "benchmarks/drivers.py", "driver request latency and move-and-wait overhead"),
    ("benchmarks-magnetic", "benchmarks/magnetic_temperature.py", "azimuth, field and dip; temperature compensation"),
    ("benchmarks-load", "benchmarks/line_load.py", "one rig serve driving 1 to 32 stands under API load"),
    ("benchmarks-soak", "benchmarks/soak.py", "200 consecutive runs: memory, files, threads"),
    ("benchmarks-soak-server", "benchmarks/soak_server.py",
     "200 consecutive runs through rig serve: both processes' memory, files, threads"),
    ("benchmarks-outliers", "benchmarks/outliers.py", "outlier flags on clean runs and on a slipped probe"),
    ("benchmarks-throughput", "benchmarks/throughput.py",
     "stand time per certificate: designed poses, travel order, adaptive sampling; time left"),
    ("benchmarks-motion-design", "benchmarks/motion_design.py",
     "exploration: a motion-aware design for yan2017-fast's tail (not shipped)"),
]


def _demoted(markdown: str) -> str:
    """Headings one level down, so each file becomes a section of the page."""
    return "\n".join("#" + line if line.startswith("#") else line for line in markdown.splitlines())


def rebuild() -> Path:
    parts = ["# Benchmarks", "",
             "The last results of every benchmark script, each also kept in its own file. Run a script to refresh "
             "its section (it rebuilds this page).", ""]
    parts += [f"- [{stem}.md]({stem}.md), `{script}`: {what}" for stem, script, what in SECTIONS]
    for stem, _, _ in SECTIONS:
        path = DOCS / f"{stem}.md"
        if path.exists():
            parts += ["", _demoted(path.read_text(encoding="utf-8")).rstrip(), ""]
    index = DOCS / "benchmarks.md"
    index.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return index


if __name__ == "__main__":
    print(f"wrote {rebuild()}")
