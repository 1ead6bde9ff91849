"""The documentation stays true to the code and to itself: the config reference is generated from the
config dataclasses, README.md stays a short first page, the pages describe the software (not how it was
made), and every relative link and image points to a file that exists."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
# every other text a reader meets: result notes, experiment and dataset cards, model cards, configs
TEXTS = sorted(
    p
    for pattern in (
        "benchmarks/results/**/*.md",
        "experiments/*.md",
        "models/*/README.md",
        "encoders/*/README.md",
        "configs/**/*.json",
    )
    for p in ROOT.glob(pattern)
)
REGENERATE = ".venv/bin/python -m lerobot_o2o.utils.config_docs > docs/configs.md"

FORBIDDEN = [re.compile(r"(?i)\b(session|sessions)\b"), re.compile(r"(?i)\bissue #?\d+")]
FENCED = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HTML_SRC = re.compile(r"""<img[^>]*\ssrc=["']([^"']+)["']""", re.I)


def _ids(paths):
    return [str(p.relative_to(ROOT)) for p in paths]


def test_config_reference_is_current():
    from lerobot_o2o.utils.config_docs import config_reference

    page = ROOT / "docs" / "configs.md"
    assert page.is_file(), f"docs/configs.md is missing: generate it with `{REGENERATE}`"
    assert page.read_text() == config_reference() + "\n", (
        f"docs/configs.md is out of date with the config dataclasses: regenerate it with `{REGENERATE}`"
    )


def test_readme_is_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 250, (
        f"README.md has {len(lines)} lines (at most 250): move detail into docs/ and link to it"
    )


@pytest.mark.parametrize("page", PAGES + TEXTS, ids=_ids(PAGES + TEXTS))
def test_pages_describe_the_software(page):
    for number, line in enumerate(page.read_text().splitlines(), 1):
        for pattern in FORBIDDEN:
            match = pattern.search(line)
            assert match is None, (
                f"{page.relative_to(ROOT)}:{number} says {match.group(0)!r}: the documents describe the "
                f"software and its results, not how the work was organised"
            )


def _targets(text: str) -> list[str]:
    """Relative link and image targets of a markdown text, code blocks and code spans left out."""
    text = INLINE_CODE.sub("", FENCED.sub("", text))
    targets = LINK.findall(text) + HTML_SRC.findall(text)
    return [t for t in targets if not re.match(r"(?i)^([a-z][a-z0-9+.-]*:|#|//)", t)]


@pytest.mark.parametrize("page", PAGES, ids=_ids(PAGES))
def test_relative_links_exist(page):
    missing = []
    for target in _targets(page.read_text()):
        path = target.split("#", 1)[0].split("?", 1)[0]
        if path and not (page.parent / path).exists():
            missing.append(target)
    assert not missing, f"{page.relative_to(ROOT)} links to files that do not exist: {missing}"


def test_link_finder():
    text = (
        "[a](docs/x.md) ![b](img.png#x) [c](https://h.org) [d](#anchor) `[e](no.md)`\n```\n[f](no.md)\n```\n"
    )
    assert _targets(text) == ["docs/x.md", "img.png#x"]
