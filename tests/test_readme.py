"""The README stays a guide whose numbers are true: at most 250 lines, and every row of its headline table equals
the value in the committed file the row names (a percentage to 0.1, newtons to 0.01, a p-value to 4 decimals); and
results/README.md stays an index of questions (at most 500 lines) whose links, and its history files', resolve."""

import json
import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
ROW = re.compile(r"^\| (?P<what>[^|]+) \| (?P<value>[0-9.]+)(?P<unit> %| N)? \| [^|]* \| "
                 r"\[[^]]+\]\((?P<file>[^)]+)\) `(?P<key>[^`]+)` \|$")


def _headline_rows() -> list[re.Match]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Headline numbers", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and not line.startswith("| result")]
    matches = [ROW.match(line) for line in rows if not line.startswith("| ---")]
    assert all(matches), [line for line, m in zip(rows, matches, strict=False) if m is None]
    return matches


def _lookup(value, key: str):
    for part in key.split("."):
        value = value[int(part)] if isinstance(value, list) else value[part]
    return value


def test_the_readme_is_a_guide_not_a_notebook():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250


def test_every_headline_number_is_the_one_in_its_file():
    rows = _headline_rows()
    assert len(rows) >= 10
    for row in rows:
        actual = _lookup(json.loads((ROOT / row["file"]).read_text()), row["key"])
        shown = {" %": f"{100 * actual:.1f}", " N": f"{actual:.2f}", None: f"{actual:.4f}"}[row["unit"]]
        assert shown == row["value"], f"{row['what']}: README {row['value']}, {row['file']} {row['key']} = {actual}"


def test_the_results_readme_is_an_index_of_questions():
    readme = ROOT / "results" / "README.md"
    assert len(readme.read_text().splitlines()) <= 500
    link = re.compile(r"\]\(([^)\s]+)\)")
    for page in [readme, *sorted((ROOT / "results" / "history").glob("*.md"))]:
        targets = [t for t in link.findall(page.read_text()) if not t.startswith(("http", "#", "mailto"))]
        missing = [t for t in targets if not (page.parent / t.split("#", 1)[0]).exists()]
        assert not missing, f"{page.relative_to(ROOT)}: {missing}"
