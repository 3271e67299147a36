"""The repository stands alone: no test or benchmark names a path outside it."""

import ast
import os
from pathlib import Path
import re

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ('test', 'bench')
TEXT_SUFFIXES = ('.py', '.sh', '.yaml', '.yml', '.json', '.csv', '.md', '.txt')

OUTSIDE_PATTERNS = (
    re.compile(r'/work/'),                           # the layout of one machine
    re.compile(r'\.\.[\'"]?\s*[,/]\s*[\'"]?shared\b|\bshared[\'"]?\s*[,/]\s*[\'"]?models\b'),
)
"""Text naming a place outside a clone, whatever the code around it."""


def _scanned_files() -> list[Path]:
    files = [p for folder in SCANNED for p in (ROOT / folder).rglob('*')
             if p.suffix in TEXT_SUFFIXES and '__pycache__' not in p.parts]
    return [p for p in files if p.resolve() != Path(__file__).resolve()]


def _is_file_folder(node: ast.AST) -> bool:
    """`os.path.dirname(__file__)` (of `os.path.abspath(__file__)` or not)."""
    return (isinstance(node, ast.Call) and ast.unparse(node.func) == 'os.path.dirname'
            and len(node.args) == 1 and '__file__' in ast.unparse(node.args[0]))


def _file_relative_paths(path: Path, source: str) -> list[tuple[int, Path]]:
    """Paths the Python `source` of `path` builds from its own location (the literal parts)."""
    found = []
    for node in ast.walk(ast.parse(source, str(path))):
        if (isinstance(node, ast.Call) and ast.unparse(node.func) == 'os.path.join'
                and node.args and _is_file_folder(node.args[0])):
            parts = []
            for arg in node.args[1:]:
                if not (isinstance(arg, ast.Constant) and isinstance(arg.value, str)):
                    break
                parts.append(arg.value)
            found.append((node.lineno, Path(os.path.normpath(path.parent.joinpath(*parts)))))
        elif (isinstance(node, ast.Subscript) and isinstance(node.value, ast.Attribute)
              and node.value.attr == 'parents' and '__file__' in ast.unparse(node.value)
              and isinstance(node.slice, ast.Constant) and isinstance(node.slice.value, int)):
            found.append((node.lineno, path.parents[node.slice.value]))
    return found


def _inside(path: Path) -> bool:
    return path == ROOT or ROOT in path.parents


def test_no_test_or_benchmark_names_a_path_outside_the_repository():
    files = _scanned_files()
    assert any(p.name == 'conftest.py' for p in files) and any(
        p.parent.name == 'bench' for p in files)
    offenders = []
    for path in files:
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            if any(pattern.search(line) for pattern in OUTSIDE_PATTERNS):
                offenders.append(f'{path.relative_to(ROOT)}:{number}: {line.strip()}')
        if path.suffix == '.py':
            offenders += [f'{path.relative_to(ROOT)}:{number}: builds {target}'
                          for number, target in _file_relative_paths(path, path.read_text())
                          if not _inside(target)]
    assert not offenders, '\n'.join(offenders)


def test_the_scan_sees_paths_that_leave_the_repository():
    source = ("A = os.path.join(os.path.dirname(__file__), '..', '..', 'elsewhere')\n"
              "B = os.path.join(os.path.dirname(__file__), 'data', 'x.op2')\n"
              'C = Path(__file__).resolve().parents[2]\n'
              'D = Path(__file__).resolve().parents[1]\n')
    built = _file_relative_paths(ROOT / 'test' / 'probe.py', source)
    assert sorted(number for number, target in built if not _inside(target)) == [1, 3]
    assert sorted(number for number, target in built if _inside(target)) == [2, 4]
    folder = 'sha' + 'red'          # spelled apart, so that this file names no such path
    assert all(any(p.search(line) for p in OUTSIDE_PATTERNS) for line in (
        f"os.path.join(HERE, '..', '..', '{folder}', 'models')", f'/work/{folder}/models/x.op2',
        f'ROOT / ".." / "{folder}"'))
    assert not any(p.search("os.path.join(ROOT, 'test', 'data')") for p in OUTSIDE_PATTERNS)
