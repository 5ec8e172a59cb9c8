"""benchmarks/DECISIONS.md: the code links its measured decisions there by anchor, and every link resolves.

Docstrings say what and why; the numbers behind a choice live in one DECISIONS.md entry per decision
(issue 40).  A link to a missing anchor, or a docstring that cites the dated log RESULTS.md instead,
fails here."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DECISIONS = ROOT / "benchmarks" / "DECISIONS.md"


def _sources():
    return sorted((ROOT / "jaxcable").rglob("*.py"))


def test_every_decision_the_code_links_to_exists_once():
    anchors = re.findall(r'<a id="([a-z0-9-]+)"></a>', DECISIONS.read_text())
    assert len(anchors) == len(set(anchors)), "an anchor is defined twice"
    cited = {(path.relative_to(ROOT).as_posix(), anchor) for path in _sources()
             for anchor in re.findall(r"DECISIONS\.md#([a-z0-9-]+)", path.read_text())}
    assert cited, "no module links a decision: the pattern no longer matches"
    missing = sorted((path, anchor) for path, anchor in cited if anchor not in anchors)
    assert not missing, missing


def test_no_module_cites_the_dated_log():
    citing = [path.relative_to(ROOT).as_posix() for path in _sources() if "RESULTS.md" in path.read_text()]
    assert not citing, citing
