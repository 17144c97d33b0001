"""The report of `make run` says what is true today (issue 19): a sentence of its assumptions
(or of a figure's notes) that names a feature as missing fails this test when the config
accepts that feature."""

from __future__ import annotations

import ast
import re

import pytest

from conftest import PAPER_TOML, ROOT
from gearpi.config import ConfigError, load_config
from gearpi.paper.report import ASSUMPTIONS

#: a sentence claiming that something does not exist (yet)
MISSING = re.compile(r"\b(?:no|not|without|lacks?|cannot|unsupported)\b[^.;]*\byet\b|"
                     r"\bnot (?:yet )?(?:supported|available|implemented|offered)\b", re.I)
#: features the report might name: the words that name one, and a config that uses it
FEATURES = {
    "stationarity criterion": (r"stationar", ['time.end="stationary"']),
    "adaptive stepping": (r"adaptive step|stepping", ['pi.stepping="adaptive"']),
    "event stepping": (r"event", ['pi.stepping="event"']),
    "adaptive box": (r"\bbox\b", ["pi.adapt_box=true"]),
    "4D problem": (r"\b4D\b|second.order", ['noise.preset="F_alpha1"']),
    "white noise": (r"white", ['noise.kind="white"']),
    "excitation conventions": (r"excitation|Omega_h\^2", ['model.excitation="transmission_error"']),
    "linear model": (r"linear|backlash", ["model.backlash.enabled=false"]),
    "loading cases": (r"\bcase [BCD]\b|cases", ['model.case="D"']),
}


def _sentences() -> list[str]:
    """The assumptions' texts and the string literals of the figure notes."""
    texts = [text for _, text in ASSUMPTIONS]
    tree = ast.parse((ROOT / "src" / "gearpi" / "paper" / "figures.py").read_text())
    texts += [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
              and isinstance(n.value, str)]
    texts += [" ".join(n.values[i].value for i in range(len(n.values))
                       if isinstance(n.values[i], ast.Constant))
              for n in ast.walk(tree) if isinstance(n, ast.JoinedStr)]
    return [s for t in texts for s in re.split(r"(?<=[.;])\s+", t)]


def _accepted(overrides) -> bool:
    try:
        load_config(PAPER_TOML, overrides)
    except ConfigError:
        return False
    return True


def test_every_feature_of_the_table_is_accepted_by_the_config():
    for name, (_, overrides) in FEATURES.items():
        assert _accepted(overrides), name


@pytest.mark.parametrize("sentence", [s for s in _sentences() if MISSING.search(s)] or
                         ["(none)"])
def test_report_names_no_accepted_feature_as_missing(sentence):
    if sentence == "(none)":
        return
    named = [n for n, (words, _) in FEATURES.items() if re.search(words, sentence, re.I)]
    assert named, f"a missing-feature claim this test does not know: {sentence!r}"
    wrong = [n for n in named if _accepted(FEATURES[n][1])]
    assert wrong == [], f"the report says {wrong} is missing, but the config accepts it: " \
                        f"{sentence!r}"
