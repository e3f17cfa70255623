"""The package's shape (docs/architecture.md): layers enforced by import-linter (`make test` runs
`lint-imports`), and the habits that keep it livable, checked on the source itself."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "echinus"
MODULES = sorted(p for p in SRC.rglob("*.py"))
# One concept per module, named after it (docs/architecture.md): a ceiling far above any module's size,
# where a module certainly holds more than one concept, and no cut by size ("split from" another).
MAX_LINES = 1000


def _rel(p: Path) -> str:
    return p.relative_to(SRC.parent).as_posix()


@pytest.mark.parametrize("path", MODULES, ids=_rel)
def test_module_is_one_concept_and_imports_only_the_core_from_the_package_root(path: Path) -> None:
    text = path.read_text()
    assert len(text.splitlines()) <= MAX_LINES, (f"{_rel(path)} has {len(text.splitlines())} lines: more than one "
                                                 "concept; split it by concept (docs/architecture.md)")
    doc = ast.get_docstring(ast.parse(text)) or ""
    assert "split from" not in doc.lower(), f"{_rel(path)} was cut by size ('split from'): merge it or name its concept"
    if path == SRC / "__init__.py":
        return
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module == "echinus":
            # The import-linter contract ignores `-> echinus` for the extension module only.
            assert [a.name for a in node.names] == ["_core"], f"{_rel(path)}:{node.lineno} imports from the root"
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{_rel(path)}:{node.lineno}: use absolute imports (layers read clearly)"


def test_no_module_shadows_the_standard_library_and_no_class_is_called_path() -> None:
    for p in MODULES:
        assert p.stem not in sys.stdlib_module_names, f"{_rel(p)} shadows the standard library"
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ClassDef):
                assert node.name != "Path", f"{_rel(p)}: a class named Path clashes with pathlib.Path"
    names = {p.stem for p in MODULES}
    assert "protocol" not in names  # the serial link is echinus.hw.wire; experiments have protocols too


def test_subpackages_are_the_layers_of_the_contract() -> None:
    import tomllib

    cfg = tomllib.loads((SRC.parents[1] / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = [name for layer in cfg["contracts"][0]["layers"] for name in layer.split(" | ")]
    subpackages = {f"echinus.{p.parent.name}" for p in SRC.glob("*/__init__.py")}
    assert subpackages | {"echinus.cli"} == set(layers)


def test_no_stray_files_are_tracked() -> None:
    # A scratch output once landed as `sys.argv[3]`: tracked names are plain, and the top level holds
    # only the project's own entries.
    import shutil
    import subprocess

    root = SRC.parents[1]
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("not a git checkout")
    names = subprocess.run(["git", "ls-files"], cwd=root, capture_output=True, text=True, check=True).stdout.split("\n")
    import re

    odd = [n for n in names if n and not re.fullmatch(r"[A-Za-z0-9_.+/-]+", n)]
    assert not odd, f"tracked files with odd names: {odd[:5]}"
    top = {n.split("/")[0] for n in names if n}
    allowed = {".ci", ".gitignore", "BENCHMARKS.md", "CHANGELOG.md", "CITATION.cff", "CMakeLists.txt", "LICENSE",
               "Makefile", "README.md", "benchmarks", "cpp", "docs", "examples", "firmware", "pyproject.toml", "src",
               "studies", "tests", "tools"}
    assert top <= allowed, f"unexpected top-level entries: {sorted(top - allowed)}"


def test_docs_and_comments_name_modules_that_exist() -> None:
    # Paths like src/echinus/x/y.py and dotted names like echinus.x.y in docs, comments and docstrings
    # must point at real modules: a move that forgets them leaves a newcomer reading a map of the old house.
    import re

    root = SRC.parents[1]
    files_ = [root / "README.md", root / "BENCHMARKS.md", *(root / "docs").rglob("*.md"), *SRC.rglob("*.py"),
              *(root / "tests").rglob("*.py"), *(root / "benchmarks").rglob("*.py"), *(root / "studies").rglob("*.py"),
              *(root / "tools").rglob("*.py"),
              *(root / "cpp").rglob("*.hpp"), *(root / "cpp").rglob("*.cpp"), *(root / "firmware").rglob("*.[ch]"),
              *(root / "firmware").rglob("*.cpp"), *SRC.rglob("*.toml")]
    stale = []
    files_suffixes = {"xml", "elf", "hex", "toml", "json", "csv", "md", "txt", "html", "png", "bin", "so"}
    for f in files_:
        if f == Path(__file__):
            continue
        text = f.read_text(errors="replace")
        for m in re.finditer(r"src/echinus/[A-Za-z0-9_/]+\.py", text):
            if not (root / m.group(0)).is_file():
                stale.append(f"{f.relative_to(root)}: {m.group(0)}")
        for m in re.finditer(r"(?<![\w.])echinus(?:\.[a-z_][a-z0-9_]*)+", text):
            parts = m.group(0).split(".")[1:]
            if parts[-1] in files_suffixes:  # a file name such as echinus.xml
                continue
            # the longest prefix that is a package or module; the rest may be attributes
            p, ok = SRC, False
            for i, part in enumerate(parts):
                if (p / part).is_dir() and (p / part / "__init__.py").is_file():
                    p, ok = p / part, True
                elif (p / f"{part}.py").is_file() or part in ("_core",):
                    ok = True
                    break
                else:
                    # echinus.pkg.attr: an attribute the package's __init__ defines or imports (a module
                    # moved away from an existing package is not one)
                    init = (p / "__init__.py").read_text() if i > 0 else ""
                    ok = i > 0 and re.search(rf"\b{re.escape(part)}\b", init) is not None
                    break
            if not ok:
                stale.append(f"{f.relative_to(root)}: {m.group(0)}")
    assert not stale, "stale module names:\n" + "\n".join(sorted(set(stale))[:40])


def test_every_file_that_cites_the_papers_equations_names_the_paper() -> None:
    # Drake's headers cite their papers so: a reader of "Eq. 11" in any file learns which paper it is.
    import re

    root = SRC.parents[1]
    title = "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for Radial-skeleton Robots"
    found, missing = 0, []
    for f in [*SRC.rglob("*.py"), *(root / "cpp" / "include").rglob("*.hpp"), *(root / "cpp" / "src").glob("*.cpp"),
              *(root / "firmware" / "src").glob("*.[ch]*")]:
        text = f.read_text()
        if not re.search(r"\bEqs?\. ?\(?[0-9]", text):
            continue
        found += 1
        flat = " ".join(re.sub(r"^\s*(//+|#+|\*+)?\s*", "", line) for line in text.splitlines())
        if "Yang et al." not in flat or title not in flat:
            missing.append(str(f.relative_to(root)))
    assert found >= 10 and not missing, missing


def test_each_header_names_its_python_twin_and_the_twin_names_it_back() -> None:
    # A C++ part and its Python twin say so in one line each (docs/architecture.md, "The C++ core"): the
    # header's first line "// Python twin: echinus.x.y (...)" (or "none"), the module's docstring
    # "C++ twin: cpp/include/echinus/h.hpp". policy.hpp and policy_drive.hpp are the learned policy's
    # (its twin is echinus.control.policy); defaults.hpp is generated from defaults.toml (its first line says so).
    import re

    root = SRC.parents[1]
    exempt = {"policy.hpp", "policy_drive.hpp", "defaults.hpp"}
    twins: dict[str, str] = {}
    for h in sorted((root / "cpp" / "include" / "echinus").glob("*.hpp")):
        if h.name in exempt:
            continue
        first = h.read_text().split("\n", 1)[0]
        m = re.fullmatch(r"// Python twin: (none|echinus(?:\.[a-z_]+)+)\b.*", first)
        assert m, f"{h.name}: its first line names no Python twin: {first!r}"
        if m.group(1) != "none":
            twins[h.name] = m.group(1)
    for name, mod in twins.items():
        path = SRC.joinpath(*mod.split(".")[1:]).with_suffix(".py")
        assert path.is_file(), f"{name}: no module {mod}"
        doc = ast.get_docstring(ast.parse(path.read_text())) or ""
        assert f"C++ twin: cpp/include/echinus/{name}" in doc, f"{mod}'s docstring does not name {name} back"
    for p in MODULES:
        doc = ast.get_docstring(ast.parse(p.read_text())) or ""
        for m in re.finditer(r"C\+\+ twin: cpp/include/echinus/([a-z_]+\.hpp)", doc):
            assert twins.get(m.group(1)) == ".".join(["echinus", *p.relative_to(SRC).with_suffix("").parts]), (
                f"{_rel(p)} names {m.group(1)} as its twin, which does not name it back")
    assert len(twins) >= 11
