"""docs/layout.md names only paths that exist, and its tree names every package's modules."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = (ROOT / "docs" / "layout.md").read_text()


def test_every_path_layout_md_names_exists():
    paths = {m for m in re.findall(r"`([\w./-]+)`", LAYOUT)
             if "/" in m and not m.startswith(("http", "-"))}
    assert len(paths) > 20, paths
    missing = sorted(p for p in paths if not (ROOT / p.rstrip("/")).exists())
    assert not missing, f"docs/layout.md names paths that do not exist: {missing}"


def test_the_tree_names_every_module_of_the_packages():
    """Each module of quad_env, baselines, agents and experiments is named in the tree."""
    tree = LAYOUT.split("```")[1]
    words = set(re.findall(r"[\w]+", tree))
    missing = sorted(str(p.relative_to(ROOT)) for pkg in ("quad_env", "baselines", "agents",
                                                           "experiments")
                     for p in (ROOT / pkg).rglob("*.py")
                     if p.stem not in words and p.stem not in ("__init__", "__main__"))
    assert not missing, f"docs/layout.md's tree does not name: {missing}"


def test_the_table_says_where_each_plugin_goes():
    for thing in ("a disturbance", "a contender", "a scenario", "a sensor", "a metric"):
        assert f"| {thing} |" in LAYOUT, thing
