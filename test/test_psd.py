"""PSD specifications: log-log interpolation, exact RMS, presets, files and bad input."""

import numpy as np
import pytest

from randvib_ros.core.errors import InputError
from randvib_ros.core.psd import PsdSpec, parse_breakpoints, preset_psd, psd_from_g2
from randvib_ros.core.spectral import integrate_adaptive
from randvib_ros.core.units import STANDARD_GRAVITY, accel_psd_to_g2, accel_to_g
from randvib_ros.io.psd_files import read_psd_csv, resolve_psd


@pytest.mark.parametrize('name, grms', [('gevs-qual', 14.1), ('gevs-acceptance', 10.0)])
def test_gevs_grms(name, grms):
    assert accel_to_g(preset_psd(name).rms()) == pytest.approx(grms, abs=0.05)


def test_paper_preset_is_flat_over_1_500_hz():
    psd = preset_psd('paper')
    assert psd.band_hz == (1.0, 500.0)
    assert accel_psd_to_g2(psd([1.0, 77.0, 500.0])) == pytest.approx([0.02] * 3)
    assert psd([0.5, 501.0]).tolist() == [0.0, 0.0]
    assert accel_to_g(psd.rms()) == pytest.approx(np.sqrt(0.02 * 499))


def test_log_log_segments_have_constant_db_per_octave():
    psd = psd_from_g2([20, 80], [0.01, 0.16])         # x4 per octave twice: +6.02 dB/oct
    assert psd.slopes_db_per_octave[0] == pytest.approx(6.0206, abs=1e-4)
    assert accel_psd_to_g2(psd(40.0)) == pytest.approx(0.04)


def test_exact_rms_against_quadrature():
    psd = psd_from_g2([10, 30, 200, 700, 2000], [0.001, 0.05, 0.05, 0.2, 0.002])
    numeric = integrate_adaptive(psd, psd.freq_hz, rtol=1e-12)
    assert psd.mean_square() == pytest.approx(numeric, rel=1e-10)


def test_minus_3db_per_octave_segment_uses_the_log_form():
    psd = psd_from_g2([100, 400], [0.04, 0.01])       # S ~ 1/f: exponent -1 exactly
    expected = 0.04 * 100 * np.log(4) * STANDARD_GRAVITY**2
    assert psd.mean_square() == pytest.approx(expected, rel=1e-12)


def test_units_si_and_g2_agree():
    a = parse_breakpoints('20:0.01,2000:0.01')
    b = parse_breakpoints(f'20:{0.01 * STANDARD_GRAVITY**2},2000:{0.01 * STANDARD_GRAVITY**2}',
                          unit='si')
    assert a.rms() == pytest.approx(b.rms())


@pytest.mark.parametrize('freq, level, message', [
    ([], [], 'at least two breakpoints'),
    ([10.0], [0.1], 'at least two breakpoints'),
    ([10.0, 5.0], [0.1, 0.1], r'increase strictly, got 10.0 then 5.0 Hz'),
    ([10.0, 10.0], [0.1, 0.1], 'increase strictly'),
    ([-1.0, 5.0], [0.1, 0.1], r'psd frequency must be finite and positive \[Hz\], got -1.0'),
    ([1.0, np.nan], [0.1, 0.1], 'psd frequency must be finite and positive'),
    ([1.0, 5.0], [0.1, 0.0], r'positive on a log-log segment, got 0.0 g\^2/Hz at 5.0 Hz'),
    ([1.0, 5.0], [-0.1, 0.1], 'positive on a log-log segment, got -0.1'),
    ([1.0, 5.0], [0.1, np.inf], 'positive on a log-log segment'),
])
def test_bad_psd(freq, level, message):
    with pytest.raises(InputError, match=message):
        psd_from_g2(freq, level)


def test_unknown_preset_and_garbage():
    with pytest.raises(InputError, match=r"psd preset must be one of paper, gevs-qual, "
                                         r"gevs-acceptance, got 'white'"):
        preset_psd('white')
    with pytest.raises(InputError, match="psd must be a preset .* got 'white'"):
        resolve_psd('white')
    with pytest.raises(InputError, match="psd breakpoints must read 'F:S,F:S,...'"):
        resolve_psd('20:0.1,abc')
    with pytest.raises(InputError, match="psd unit must be 'g2' or 'si', got 'dB'"):
        parse_breakpoints('20:0.1,30:0.1', unit='dB')


def test_csv_file(tmp_path):
    path = tmp_path / 'spec.csv'
    path.write_text('# qualification\nfrequency_hz,level_g2_per_hz\n20,0.026\n50,0.16\n'
                    '800,0.16\n2000,0.026\n')
    psd = resolve_psd(str(path))
    assert psd.rms() == pytest.approx(preset_psd('gevs-qual').rms())
    assert psd.name == 'spec.csv'


@pytest.mark.parametrize('text', [
    '20 0.026\n50 0.16\n800 0.16\n2000 0.026\n',                  # spaces: no row lost
    'frequency level\n20\t0.026\n50\t0.16\n800  0.16\n2000 ; 0.026\n',
    '20;0.026\n50;0.16\n800;0.16\n2000;0.026\n',
])
def test_tables_separated_by_spaces_tabs_or_semicolons(tmp_path, text):
    path = tmp_path / 'spec.txt'
    path.write_text(text)
    psd = read_psd_csv(str(path))
    assert psd.freq_hz.tolist() == [20.0, 50.0, 800.0, 2000.0]
    assert psd.rms() == pytest.approx(preset_psd('gevs-qual').rms())


def test_a_numeric_first_row_is_never_taken_for_a_header(tmp_path):
    path = tmp_path / 'spec.csv'
    path.write_text('20\n50,0.16\n2000,0.026\n')
    with pytest.raises(InputError, match='got a non-numeric row 1 '):
        read_psd_csv(str(path))


@pytest.mark.parametrize('value', ['nofile.csv', 'specs/qual.txt', './x'])
def test_a_missing_file_is_said_so(tmp_path, monkeypatch, value):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError, match=f"^psd file must exist, got no file '{value}'$"):
        resolve_psd(value)


def test_bad_csv_files(tmp_path):
    bad = tmp_path / 'bad.csv'
    bad.write_text('20,0.1\n50,oops\n')
    with pytest.raises(InputError, match=r'psd file rows must hold two numbers \(Hz, level\), '
                                         r'got a non-numeric row 2 '):
        read_psd_csv(str(bad))
    with pytest.raises(InputError, match="^psd file must exist, got no file '.*missing.csv'$"):
        read_psd_csv(str(tmp_path / 'missing.csv'))
    empty = tmp_path / 'empty.csv'
    empty.write_text('')
    with pytest.raises(InputError, match='at least two breakpoints'):
        read_psd_csv(str(empty))


def test_spec_is_immutable():
    psd = preset_psd('paper')
    with pytest.raises(AttributeError):
        psd.name = 'other'
    assert isinstance(psd, PsdSpec)
