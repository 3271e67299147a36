"""The documents say what the code does: the truss's reconstruction, the FE-folder example."""

from pathlib import Path
import re
import shlex

import numpy as np
import pytest
import scipy.io

from randvib_ros.commands.main import main
from randvib_ros.core.truss import Truss, assemble_truss, paper_truss
from randvib_ros.io.fe_files import read_fe_model

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / 'docs'
BRACKET = ROOT / 'examples' / 'bracket_fe'


def _table_rows(text: str, header: str) -> list[list[str]]:
    """The rows of the markdown table whose header line starts with `header`."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith('|'):
            break
        rows.append([cell.strip() for cell in line.strip('|').split('|')])
    return rows


def test_reference_truss_document_matches_the_built_in_model(truss):
    text = (DOCS / 'reference-truss.md').read_text()
    rows = _table_rows(text, '| mode | f [Hz]')
    assert len(rows) == 9
    percent = 100 * truss.effective_mass / truss.total_mass
    for mode, freq, x, y in rows:
        k = int(mode) - 1
        assert truss.frequencies_hz[k] == pytest.approx(float(freq), rel=5e-4)
        assert percent[k, 0] == pytest.approx(float(x), abs=0.015)
        assert percent[k, 1] == pytest.approx(float(y), abs=0.015)
    geometry = paper_truss()
    where = dict(zip(geometry.node_ids.tolist(), geometry.coordinates.tolist()))
    assert where[8] == [6.0, 1.0] and where[11] == [3.0, 1.0] and where[1] == [0.0, 0.0]
    assert sorted(geometry.node_ids[geometry.fixed.all(axis=1)].tolist()) == [1, 14]
    ends = [{int(geometry.node_ids[a]), int(geometry.node_ids[b])} for a, b in geometry.members]
    assert len(ends) == 24 and {1, 14} not in ends        # no member between the supports
    assert f'{truss.total_mass:.2f} kg' in text                     # 71.51 kg


def test_fe_folder_document_commands_print_what_it_shows(capsys, private_model_cache):
    text = (DOCS / 'fe-folder.md').read_text()
    blocks = re.findall(r'```\n\$ (randvib [^\n]+)\n(.*?)```', text, re.S)
    assert len(blocks) == 2
    for command, shown in blocks:
        assert main(shlex.split(command)[1:]) == 0
        captured = capsys.readouterr()
        assert captured.out == shown and captured.err == ''


def bracket_fe():
    """The bracket of docs/fe-folder.md, from its node, bar and mass tables, in SI."""
    text = (DOCS / 'fe-folder.md').read_text()
    nodes = _table_rows(text, '| node | x [mm]')
    ids = [int(row[0]) for row in nodes]
    members = [(101, 103), (103, 105), (102, 104), (104, 106), (103, 104), (105, 106),
               (101, 104), (103, 106), (105, 107), (106, 107)]
    for a, b in members:
        assert f'{a}-{b}' in text
    index = {node: k for k, node in enumerate(ids)}
    truss = Truss(np.array(ids), np.array([[float(r[1]), float(r[2])] for r in nodes]) * 1e-3,
                  np.array([(index[a], index[b]) for a, b in members]), np.full(10, 10e-6),
                  np.full(10, 7e10), np.full(10, 2700.0),
                  np.array([[r[4].endswith('grounded')] * 2 for r in nodes]), 'bracket')
    fe = assemble_truss(truss)
    mass = fe.mass.toarray() + np.diag(np.repeat([float(r[3]) for r in nodes], 2))
    return fe, mass


def test_example_folder_is_the_documented_bracket():
    fe, mass = bracket_fe()
    loaded = read_fe_model(BRACKET)                 # N-MM files, read into SI
    np.testing.assert_array_equal(loaded.dof_node_ids, fe.dof_node_ids)
    np.testing.assert_array_equal(loaded.grounded, fe.grounded)
    np.testing.assert_allclose(loaded.stiffness.toarray(), fe.stiffness.toarray(), rtol=1e-12,
                               atol=1e-9 * abs(fe.stiffness).max())
    np.testing.assert_allclose(loaded.mass.toarray(), mass, rtol=1e-12, atol=0)
    on_ground = mass.diagonal()[0::2][fe.grounded[0::2]].sum()
    assert f'{mass.diagonal()[0::2].sum():.3f} kg, {on_ground:.3f} kg sits' in ' '.join(
        (DOCS / 'fe-folder.md').read_text().split())
    header = scipy.io.mminfo(BRACKET / 'M.mtx')
    assert header[:2] == (14, 14) and header[-1] == 'symmetric'


def test_every_path_the_documents_name_exists():
    texts = [ROOT / 'README.md', *DOCS.glob('*.md'), ROOT / 'launch' / 'truss_and_bracket.yaml']
    named = set()
    for path in texts:
        named |= set(re.findall(r'\b((?:docs|examples|launch|config)/[\w./-]+\w)',
                                path.read_text()))
    assert 'docs/reference-truss.md' in named and 'examples/bracket_fe' in named
    missing = sorted(p for p in named if not (ROOT / p).exists())
    assert not missing
