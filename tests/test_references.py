"""The repository cites only itself: no reference notes outside it, and every citation of
``docs/…`` (in code, tests, data and documents) names a document and section that exist."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEXT = {".py", ".md", ".toml", ".csv", ".txt", ".cfg", ".yml", ".yaml", ".json"}
SKIP_DIRS = {"__pycache__", "build", "dist", "ersa-out", "node_modules"}


def repository_files() -> list[Path]:
    files = []
    for path in ROOT.rglob("*"):
        parts = path.relative_to(ROOT).parts
        if any(p.startswith(".") or p in SKIP_DIRS or p.endswith(".egg-info") for p in parts):
            continue
        if path.is_file() and not path.is_symlink() and path.suffix in TEXT:
            files.append(path)
    return files


def test_no_file_cites_a_document_outside_the_repository():
    outside = [re.compile(re.escape("NOTES" + ".md"), re.I),   # the phase-one notes
               re.compile("shared" + "/reference"),              # where they were kept
               re.compile(r"(?<![\w.])/(work|home|Users)/\w")]  # any local absolute path
    hits = [f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
            for path in repository_files()
            for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1)
            if any(p.search(line) for p in outside)]
    assert not hits, "citations of documents outside the repository:\n" + "\n".join(hits)


def sections(document: Path) -> set[str]:
    """Numbers of the headings "## 3. …" and "### 10.2 …" of a document."""
    return set(re.findall(r"^#{2,4} (\d+(?:\.\d+)*)\.? ", document.read_text(), re.M))


CITATION = re.compile(r"docs/(\w+\.md)((?: ?(?:§|, §)\d+(?:\.\d+)*(?:[–-]\d+)?)*)")


def test_every_citation_of_the_docs_exists():
    problems, checked = [], 0
    for path in repository_files():
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for name, refs in CITATION.findall(line):
                document = ROOT / "docs" / name
                if not document.exists():
                    problems.append(f"{path.relative_to(ROOT)}:{n}: no docs/{name}")
                    continue
                have = sections(document)
                for ref in re.findall(r"\d+(?:\.\d+)*", refs):
                    checked += 1
                    if ref not in have:
                        problems.append(f"{path.relative_to(ROOT)}:{n}: docs/{name} has no §{ref}")
    assert not problems, "\n".join(problems)
    assert checked >= 20  # the code cites the theory manual by section


LINK = re.compile(r"\]\(([^)\s#]*)(?:#([^)\s]*))?\)")


def anchors(document: Path) -> set[str]:
    """GitHub's anchors of a document's headings."""
    out = set()
    for heading in re.findall(r"^#+ (.+)$", document.read_text(), re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        out.add(slug)
    return out


def test_links_between_the_documents_resolve():
    documents = [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]
    problems, anchored = [], 0
    for document in documents:
        for target, anchor in LINK.findall(document.read_text()):
            if re.match(r"\w+://", target):
                continue
            resolved = (document.parent / target).resolve() if target else document
            name = resolved.relative_to(ROOT).as_posix() if resolved.is_relative_to(ROOT) \
                else str(resolved)
            if not resolved.exists():
                problems.append(f"{document.name}: link to missing {name}")
                continue
            anchored += bool(anchor)
            if anchor and resolved.suffix == ".md" and anchor not in anchors(resolved):
                problems.append(f"{document.name}: {target} has no heading #{anchor}")
    assert not problems, "\n".join(problems)
    assert anchored >= 10


def _resolves(dotted: str) -> bool:
    """Whether ``ersa.a.b.c`` names a module, or an attribute of one."""
    import importlib

    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            target = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            if not hasattr(target, name):
                return False
            target = getattr(target, name)
        return True
    return False


def test_the_documents_name_modules_and_files_that_exist():
    """The package map and every `ersa.x.y` or path a document names is the real layout."""
    documents = [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]
    problems, names = [], 0
    for document in documents:
        text = document.read_text()
        for dotted in set(re.findall(r"`(ersa(?:\.\w+)+)", text)):
            names += 1
            if not _resolves(dotted):
                problems.append(f"{document.name}: no {dotted}")
        for path in set(re.findall(r"`((?:ersa|tests|examples|benchmarks)/[\w/.-]*\w)", text)):
            names += 1
            if not (ROOT / path.split("::")[0]).exists():
                problems.append(f"{document.name}: no {path}")
        # a module listed in the package map as `ersa.pkg` (`a`, `b`) names ersa.pkg.a, ersa.pkg.b
        for package, members in re.findall(r"`(ersa\.\w+)` \(((?:`\w+`(?:, )?)+)\)", text):
            for member in re.findall(r"`(\w+)`", members):
                names += 1
                if not _resolves(f"{package}.{member}"):
                    problems.append(f"{document.name}: no {package}.{member}")
    assert not problems, "\n".join(problems)
    assert names >= 30


def test_the_cli_guide_documents_every_command_and_option():
    """docs/cli.md has a section per command naming each of its options."""
    import argparse

    from ersa.cli import build_parser

    guide = (ROOT / "docs" / "cli.md").read_text()
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing, checked = [], 0
    for name, sub in commands.choices.items():
        match = re.search(rf"^## {re.escape(name)}\n(.*?)(?=^## |\Z)", guide, re.M | re.S)
        if match is None:
            missing.append(f"## {name}")
            continue
        section = match.group(1)
        for action in sub._actions:
            for option in action.option_strings:
                if option.startswith("--") and option != "--help":
                    checked += 1
                    if not re.search(rf"`{re.escape(option)}[` ]", section):
                        missing.append(f"{name} {option}")
    assert not missing, "not in docs/cli.md: " + ", ".join(missing)
    assert checked >= 80
