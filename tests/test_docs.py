"""The documentation stands on its own: every link a reader can follow is in a clone of the repository.

Checked in README.md, CHANGELOG.md, docs/**/*.md and the scenes' README.md:
- every relative link and image resolves to a file (or folder) inside the repository, tracked by git when
  the tree is a git checkout, and every #anchor to a heading of its target;
- no link leaves the repository (no ../ past the root, no absolute paths, no file: or other local schemes);
- the README cites no issue numbers, no ../shared files and no development history, says what "the seed"
  is before it uses the word, and links the model; docs/model.md names the thesis and its equations.
"""
import pathlib
import re
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
CHANGELOG = ROOT / "CHANGELOG.md"
MODEL = ROOT / "docs" / "model.md"
EXTERNAL = ("http://", "https://", "mailto:")

FENCE = re.compile(r"^(```|~~~).*?^\1[ \t]*$", re.S | re.M)
CODE_SPAN = re.compile(r"(`+)(.+?)\1", re.S)
INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]*)>?(?:\s+\"[^\"]*\")?\s*\)")
REF_DEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$", re.M)
HTML_ATTR = re.compile(r"<(?:a|img)\b[^>]*?\b(?:href|src)\s*=\s*[\"']([^\"']*)[\"']", re.I)
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$", re.M)
REPO_PATH = re.compile(r"^(?:[\w.-]+/)+[\w.-]*\.(?:py|md|yaml|json|png|sh|txt|toml|gif|mp4)$")


# The docs write the shipped scenes' folder as scenes/ (the repository's layout). Until the scenes move
# there from the package's taichi_snow/scenes/, a path under scenes/ is looked up in the old folder.
SCENES, OLD_SCENES = ROOT / "scenes", ROOT / "taichi_snow" / "scenes"


def in_repo(path: pathlib.Path) -> pathlib.Path:
    """`path`, or the same file in taichi_snow/scenes/ while the top-level scenes/ folder does not exist."""
    if SCENES.exists() or not (path == SCENES or SCENES in path.parents):
        return path
    return OLD_SCENES / path.relative_to(SCENES)


def doc_files():
    files = [README, CHANGELOG, *sorted((ROOT / "docs").rglob("*.md")),
             SCENES / "README.md", OLD_SCENES / "README.md"]
    return [f for f in files if f.exists()]


def strip_code(text: str) -> str:
    """Markdown text without fenced blocks and code spans, which are not links."""
    return CODE_SPAN.sub("", FENCE.sub("", text))


def links(text: str) -> list:
    prose = strip_code(text)
    return INLINE_LINK.findall(prose) + REF_DEF.findall(prose) + HTML_ATTR.findall(prose)


def slug(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)   # a link in a heading keeps its text
    text = text.replace("`", "").strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(path: pathlib.Path) -> set:
    seen, out = {}, set()
    for _, title in HEADING.findall(FENCE.sub("", path.read_text(encoding="utf-8"))):
        s = slug(title)
        n = seen.get(s, 0)
        out.add(s if n == 0 else f"{s}-{n}")
        seen[s] = n + 1
    return out


def tracked_files():
    """The files a clone holds (git ls-files), or None outside a git checkout."""
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return {ROOT / p for p in out.stdout.decode().split("\0") if p}


def link_problem(source: pathlib.Path, target: str, tracked) -> str:
    """Why `target`, a link written in `source`, fails a reader of a clone; "" when it is fine."""
    if target.startswith(EXTERNAL):
        return ""
    if not target:
        return "empty link"
    if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target):
        return "a link with a local scheme leaves the repository"
    path_part, _, anchor = target.partition("#")
    if path_part.startswith("/"):
        return "an absolute path leaves the repository"
    dest = (source.parent / path_part).resolve() if path_part else source
    if dest != ROOT and ROOT not in dest.parents:
        return "leaves the repository"
    dest = in_repo(dest)
    if not dest.exists():
        return "no such file in the repository"
    if tracked is not None:
        if dest.is_dir():
            if not any(dest in t.parents for t in tracked):
                return "a folder with no file tracked by git"
        elif dest not in tracked:
            return "not tracked by git, so a clone does not have it"
    if anchor and dest.suffix == ".md" and anchor not in anchors(dest):
        return f"no heading with the anchor #{anchor} in {dest.relative_to(ROOT)}"
    return ""


def test_the_checks_catch_bad_links(tmp_path):
    """The link check itself fails on the kinds of link it exists to stop."""
    source = ROOT / "README.md"
    tracked = tracked_files()
    assert link_problem(source, "../shared/MODEL.md", tracked) == "leaves the repository"
    assert link_problem(source, "/etc/passwd", tracked) == "an absolute path leaves the repository"
    assert link_problem(source, "file:///work/x.md", tracked) != ""
    assert link_problem(source, "docs/no-such-file.md", tracked) == "no such file in the repository"
    assert "no heading" in link_problem(source, "docs/model.md#no-such-heading", tracked)
    assert link_problem(source, "docs/model.md#scale-33", tracked) == ""
    assert link_problem(source, "https://www.taichi-lang.org/", tracked) == ""
    assert links("see [the model](../shared/MODEL.md) and ![pic](a/b.png) but not `[x](y.md)`\n"
                 "```\n[z](w.md)\n```\n[ref]: ../up.md\n") == ["../shared/MODEL.md", "a/b.png", "../up.md"]
    assert slug("The speed/accuracy trade (`taichi-snow bench trade`)") == \
        "the-speedaccuracy-trade-taichi-snow-bench-trade"
    assert slug("One time step (§2.5)") == "one-time-step-25"


@pytest.mark.parametrize("doc", doc_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_link_resolves_inside_the_repository(doc):
    tracked = tracked_files()
    bad = []
    for target in links(doc.read_text(encoding="utf-8")):
        why = link_problem(doc, target, tracked)
        if why:
            bad.append(f"{target}: {why}")
    assert not bad, f"{doc.relative_to(ROOT)}: " + "; ".join(bad)


@pytest.mark.parametrize("doc", [d for d in doc_files() if d.parent not in (SCENES, OLD_SCENES)],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_repository_paths_named_in_code_spans_exist(doc):
    """`taichi_snow/reference.py`, `docs/results/speed.md`: a path the prose names, from the repository root."""
    names = [m.group(2).strip() for m in CODE_SPAN.finditer(FENCE.sub("", doc.read_text(encoding="utf-8")))]
    missing = [n for n in names if REPO_PATH.match(n) and not in_repo(ROOT / n).exists()]
    assert not missing, f"{doc.relative_to(ROOT)} names files the repository lacks: {missing}"


def test_readme_speaks_of_the_project_as_it_is():
    text = README.read_text(encoding="utf-8")
    for pattern, why in [
        (r"\.\./shared|\bshared/MODEL\.md", "a file outside the repository"),
        (r"(?-i:\bMODEL\.md\b)", "MODEL.md is not in the repository (the model is docs/model.md)"),
        (r"\bissues?\s*#?\d+", "an issue number"),
        (r"#\d{1,5}\b(?![\d.])", "an issue or pull-request number"),
        (r"\bcommit\s+[0-9a-f]{7,40}\b", "a commit of the development history"),
        (r"\b(?:this|that|earlier|previous|last) session\b", "the development history"),
        (r"\bwe (?:tried|added|measured|changed|dropped)\b", "the development history"),
    ]:
        found = re.search(pattern, text, re.I)
        assert not found, f"README.md: {why}: {found.group(0)!r}"


def test_readme_says_what_the_seed_is_and_links_the_model():
    text = README.read_text(encoding="utf-8")
    paragraphs = re.split(r"\n\s*\n", strip_code(text))
    first = next(p for p in paragraphs if re.search(r"\bseed\b", p, re.I))
    assert "thesis" in first and "2003" in first, \
        f"README.md: the first paragraph that says 'seed' does not say what it is:\n{first}"
    assert "docs/model.md" in links(text)


def test_model_names_the_thesis_and_its_equations():
    text = MODEL.read_text(encoding="utf-8")
    assert "2003" in text and "thesis" in text
    assert "リアルタイム3DCGにおける風を考慮した降雪表現に関する研究" in text   # the thesis's title
    numbers = ["2.1", "2.3"] + [f"2.{k}" for k in range(6, 14)]
    missing = [n for n in numbers if f"**({n})**" not in text]
    assert not missing, f"docs/model.md lacks equations {missing}"
    for section in ["3.2", "3.3"]:
        assert f"§{section}" in text
    for heading in ["scale-33", "the-six-scenarios-32", "known-weaknesses",
                    "where-this-project-departs-from-the-thesis"]:
        assert heading in anchors(MODEL), heading

