"""The documentation stands on its own: every link a reader can follow is in a clone of the repository.

Checked in README.md, CHANGELOG.md, docs/**/*.md and the scenes' README.md:
- every relative link and image resolves to a file (or folder) inside the repository, tracked by git when
  the tree is a git checkout, and every #anchor to a heading of its target;
- no link leaves the repository (no ../ past the root, no absolute paths, no file: or other local schemes);
- the README is a guide of at most README_MAX_LINES lines: it cites no issue numbers, no ../shared files
  and no development history (that is CHANGELOG.md's), says what "the seed" is before it uses the word,
  and links the model; docs/model.md names the thesis and its equations;
- the README's scene table names exactly the shipped scenes, and the defaults it states are the schema's;
- CHANGELOG.md keeps the Keep a Changelog shape; the benchmark results live in docs/results/ only.
"""
import pathlib
import re
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
CHANGELOG = ROOT / "CHANGELOG.md"
MODEL = ROOT / "docs" / "model.md"
RESULTS = ROOT / "docs" / "results"
README_MAX_LINES = 350
EXTERNAL = ("http://", "https://", "mailto:")

FENCE = re.compile(r"^(```|~~~).*?^\1[ \t]*$", re.S | re.M)
CODE_SPAN = re.compile(r"(`+)(.+?)\1", re.S)
INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]*)>?(?:\s+\"[^\"]*\")?\s*\)")
REF_DEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$", re.M)
HTML_ATTR = re.compile(r"<(?:a|img)\b[^>]*?\b(?:href|src)\s*=\s*[\"']([^\"']*)[\"']", re.I)
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$", re.M)
REPO_PATH = re.compile(r"^(?:[\w.-]+/)+[\w.-]*\.(?:py|md|yaml|json|png|sh|txt|toml|gif|mp4)$")


SCENES = ROOT / "scenes"      # the shipped scenes, at the repository's top


def doc_files():
    files = [README, CHANGELOG, *sorted((ROOT / "docs").rglob("*.md")),
             SCENES / "README.md"]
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


@pytest.mark.parametrize("doc", [d for d in doc_files() if d.parent != SCENES],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_repository_paths_named_in_code_spans_exist(doc):
    """`taichi_snow/reference.py`, `docs/results/speed.md`: a path the prose names, from the repository root."""
    names = [m.group(2).strip() for m in CODE_SPAN.finditer(FENCE.sub("", doc.read_text(encoding="utf-8")))]
    missing = [n for n in names if REPO_PATH.match(n) and not (ROOT / n).exists()]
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
        (r"\bused to\b", "the development history (CHANGELOG.md's)"),
        (r"\bwhat changed\b", "the development history (CHANGELOG.md's)"),
        (r"\bin this release\b", "the development history (CHANGELOG.md's)"),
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


# -- the README as a guide --------------------------------------------------------------------------
def section(text: str, title: str) -> str:
    """The body of the `## title` section of a Markdown text (to the next ## heading)."""
    m = re.search(rf"^## {re.escape(title)}[ \t]*\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    assert m, f"no '## {title}' section"
    return m.group(1)


def tables(text: str) -> list:
    """Every pipe table of a Markdown text, as lists of rows, each a list of stripped cells (header and
    separator rows dropped)."""
    out, rows = [], []
    for line in FENCE.sub("", text).split("\n") + [""]:
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif rows:
            out.append([r for r in rows[2:]])
            rows = []
    return out


def test_readme_is_a_guide_of_at_most_350_lines():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES}: the rest goes to docs/)"


def test_readme_sections_come_in_the_guides_order():
    headings = [t for level, t in HEADING.findall(FENCE.sub("", README.read_text(encoding="utf-8"))) if level == "##"]
    order = ["Two commands", "What to try first", "Use", "The scenes", "Layout", "Documentation"]
    assert [h for h in headings if h in order] == order, headings


def test_readme_scene_table_names_exactly_the_shipped_scenes():
    from taichi_snow import data
    first = tables(section(README.read_text(encoding="utf-8"), "The scenes"))[0]
    named = [re.fullmatch(r"`([\w-]+)`", row[0]) for row in first]
    assert all(named), f"README.md: a scene row that is not a `name`: {[r[0] for r, m in zip(first, named) if not m]}"
    names = [m.group(1) for m in named]
    assert len(names) == len(set(names)), f"README.md names a scene twice: {names}"
    assert sorted(names) == data.scene_names(), \
        f"README.md's scene table {sorted(names)} is not the shipped scenes {data.scene_names()}"
    assert all(len(row) >= 2 and row[1] for row in first), "README.md: a scene without its line"


def readme_value(cell: str):
    """A default as the README writes it: `word`, `other.key`, 1/24 s, 13 × 8 × 13, 4 m, 2 cm per hour."""
    if re.fullmatch(r"`[^`]+`", cell):
        return cell.strip("`"), ""
    m = re.fullmatch(r"([\d.]+(?:\s*[×x]\s*[\d.]+)+)", cell)
    if m:
        return tuple(float(v) for v in re.split(r"\s*[×x]\s*", cell)), ""
    m = re.fullmatch(r"(\d+(?:\.\d+)?)(?:/(\d+(?:\.\d+)?))?(?:\s+(.+))?", cell)
    assert m, f"README.md: cannot read the default {cell!r}"
    value = float(m.group(1)) / (float(m.group(2)) if m.group(2) else 1.0)
    return value, m.group(3) or ""


def test_readme_defaults_are_the_schemas():
    """The defaults the README's scene section states are those of taichi_snow/scene/schema.py, units too."""
    from taichi_snow.scene import schema
    rows = {}
    for table in tables(section(README.read_text(encoding="utf-8"), "The scenes")):
        for row in table:
            m = re.fullmatch(r"`(\w+)\.(\w+)`", row[0])
            if m and len(row) >= 2:
                rows[(m.group(1), m.group(2))] = row[1]
    stated = {f"{s}.{k}" for s, k in rows}
    assert {"time.dt", "domain.spacing", "air.cell", "cover.rate"} <= stated, stated
    bad = []
    for (sec, name), cell in rows.items():
        key = schema.keys(sec)[name]
        value, unit = readme_value(cell)
        default = schema.default(f"{sec}.{name}")
        if default is None:                         # derived from another key: the schema's shown text
            ok = key.shown is not None and f"`{value}`" == key.shown
        elif isinstance(default, str):
            ok = value == default
        elif isinstance(default, (tuple, list)):
            ok = isinstance(value, tuple) and value == pytest.approx(tuple(float(d) for d in default))
        else:
            ok = not isinstance(value, (str, tuple)) and value == pytest.approx(float(default), rel=1e-9)
            ok = ok and (not unit or key.unit.replace("°", "degrees").startswith(unit))
        if not ok:
            bad.append(f"{sec}.{name}: README {cell!r}, schema {default!r} {key.unit}".rstrip())
    assert not bad, "README.md's defaults differ from the schema's: " + "; ".join(bad)


def test_the_defaults_check_fails_on_a_drifted_number():
    assert readme_value("1/24 s") == (pytest.approx(1 / 24), "s")
    assert readme_value("13 × 8 × 13") == ((13.0, 8.0, 13.0), "")
    assert readme_value("2 cm per hour") == (2.0, "cm per hour")
    assert readme_value("`domain.spacing`") == ("domain.spacing", "")
    from taichi_snow.scene import schema
    assert readme_value("5 m")[0] != schema.default("domain.spacing")


# -- the history and the results ----------------------------------------------------------------------
def test_changelog_keeps_a_changelog():
    text = CHANGELOG.read_text(encoding="utf-8")
    assert text.startswith("# Changelog")
    releases = re.findall(r"^## (.+)$", text, re.M)
    assert releases and releases[0] == "[Unreleased]", releases[:1]
    dated = [r for r in releases[1:] if re.search(r"\b\d{4}-\d{2}-\d{2}\b", r)]
    assert dated == releases[1:], f"CHANGELOG.md: a section without its date: {set(releases[1:]) - set(dated)}"
    kinds = set(re.findall(r"^### (\w+)$", text, re.M))
    assert kinds and kinds <= {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}, kinds


def test_one_bench_folder_the_results_in_docs():
    """The benches' code is taichi_snow/bench/; their committed results are docs/results/ only, and the
    regeneration script writes there."""
    tracked = tracked_files()
    in_bench = [f for f in (tracked if tracked is not None else (ROOT / "bench").rglob("*"))
                if ROOT / "bench" in f.parents]
    assert not in_bench, f"files in a top-level bench/ folder (the results belong in docs/results/): {in_bench}"
    script = (RESULTS / "run_all.sh").read_text()
    outputs = re.findall(r"--(?:json|md|plot)\s+(\S+)", script)
    assert outputs and all(o.startswith(("docs/results/", "taichi_snow/data/")) for o in outputs), outputs
    assert all((ROOT / o).exists() for o in outputs), [o for o in outputs if not (ROOT / o).exists()]


def test_the_validate_bench_writes_into_docs_results_by_default():
    from taichi_snow.bench import validation
    source = pathlib.Path(validation.__file__).read_text()
    defaults = re.findall(r'add_argument\("--(?:json|md|plot)", default="([^"]+)"', source)
    assert defaults and all(d.startswith("docs/results/") and (ROOT / d).exists() for d in defaults), defaults
