"""The progress bar of the long commands: its text, and that it shows only on a terminal."""

import io
import json
import signal
import subprocess

import pytest
from terminal import Terminal, frames, randvib_command

from randvib_ros.commands.progress import WIDTH, ProgressBar, duration_text, is_terminal


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_bar_shows_fraction_count_and_time_left():
    stream, clock = FakeTerminal(), Clock()
    bar = ProgressBar('sweep', stream, clock=clock)
    bar(0, 200)
    clock.now += 2.0
    assert bar(50, 200) is True                       # never cancels a core job
    clock.now += 2.0
    bar.update(100, 200)
    clock.now += 4.0
    bar.update(200, 200)
    assert stream.getvalue().split('\r')[1:] == [
        f'sweep [{"." * WIDTH}]   0.0 % 0/200 ETA -:--',
        f'sweep [{"#" * 7}{"." * 23}]  25.0 % 50/200 ETA 0:06',       # 50 in 2 s: 6 s left
        f'sweep [{"#" * 15}{"." * 15}]  50.0 % 100/200 ETA 0:04',
        f'sweep [{"#" * WIDTH}] 100.0 % 200/200 in 0:08 \n',     # wipes the longer line
    ]
    bar.update(200, 200)                              # nothing after the end
    bar.close()
    assert stream.getvalue().count('\n') == 1


def test_rate_is_taken_from_the_first_update():
    stream, clock = FakeTerminal(), Clock()
    bar = ProgressBar('verify', stream, clock=clock)
    bar(300, 1000)                                    # joined late: 300 done already
    clock.now += 7.0
    bar(1000 - 350, 1000)                             # 350 more in 7 s: 50 a second
    assert stream.getvalue().split('\r')[-1].endswith('650/1000 ETA 0:07')


def test_redraws_are_limited_and_a_shorter_line_wipes_the_longer():
    stream, clock = FakeTerminal(), Clock()
    bar = ProgressBar('x', stream, clock=clock)
    for done in range(10):
        bar(done, 10_000)
        clock.now += 0.01                             # 100 updates a second
    assert stream.getvalue().count('\r') == 1
    clock.now += 3600.0
    bar(5000, 10_000)                                 # 'ETA 1:00:00...' is longer
    clock.now += 0.2
    bar(9999, 10_000)
    last, before = stream.getvalue().split('\r')[-1], stream.getvalue().split('\r')[-2]
    assert 'ETA 1:00:' in before and len(last) == len(before)
    assert last.rstrip().endswith('9999/10000 ETA 0:00')


def test_close_ends_an_interrupted_bar_once():
    stream = FakeTerminal()
    with ProgressBar('sweep', stream) as bar:
        bar(1, 3)
    assert stream.getvalue().endswith('1/3 ETA -:--\n')
    bar.close()
    assert stream.getvalue().count('\n') == 1


@pytest.mark.parametrize('stream, quiet', [(io.StringIO(), False), (FakeTerminal(), True)])
def test_nothing_off_a_terminal_or_when_quiet(stream, quiet):
    with ProgressBar('sweep', stream, quiet=quiet) as bar:
        for done in range(0, 101, 10):
            bar(done, 100)
    assert stream.getvalue() == ''


def test_duration_and_terminal_helpers(tmp_path):
    assert [duration_text(s) for s in (0, 59.4, 61, 3599, 3600, 36000 + 62)] == [
        '0:00', '0:59', '1:01', '59:59', '1:00:00', '10:01:02']
    with open(tmp_path / 'f', 'w') as handle:
        assert not is_terminal(handle)
    assert not is_terminal(object())


# --- the commands, on a pseudo-terminal ------------------------------------------------------

BIG_SWEEP = ('sweep', '--node', '8', '--fc', '20:500:20000', '--mu', '0.001,0.01,0.1,0.3,1',
             '--json')


def _finished_bar(transcript: bytes, label: str) -> list[str]:
    shown = frames(transcript)
    assert shown and all(f.startswith(f'{label} [') for f in shown), transcript
    assert shown[-1].endswith('\n') and ' 100.0 % ' in shown[-1] and ' in 0:' in shown[-1]
    assert transcript.count(b'\n') == 1               # one line, redrawn in place
    return shown


@pytest.mark.parametrize('argv, label, total', [
    (BIG_SWEEP, 'sweep', 100_000),
    (('envelope', '--node', '8', '--mu', '0.001,0.01', '--json'), 'envelope', None),
    (('rank', '--model', 'examples/bracket_fe', '--mu', '0.01', '--json'), 'rank', 10),
])
def test_long_commands_draw_the_bar_on_a_terminal(tmp_path, argv, label, total):
    terminal = Terminal(randvib_command(*argv), tmp_path / 'out',
                        env={'RANDVIB_CACHE_DIR': str(tmp_path / 'cache')})
    status, out = terminal.finish()
    assert status == 0, terminal.transcript
    shown = _finished_bar(terminal.transcript, label)
    if total is not None:
        assert f' {total}/{total} in ' in shown[-1]
    if label == 'sweep':
        assert any(' ETA 0:' in f for f in shown[1:-1]), shown       # the time left, on the way
    assert json.loads(out)                            # stdout holds the answer alone


def test_quiet_draws_nothing_on_a_terminal(tmp_path):
    terminal = Terminal(randvib_command('envelope', '--node', '8', '--mu', '0.01', '--json',
                                        '--quiet'), tmp_path / 'out')
    status, out = terminal.finish()
    assert status == 0 and terminal.transcript == b''
    assert json.loads(out)['envelope_sigma_g'][0] > 0


def test_no_bar_when_stderr_is_not_a_terminal():
    done = subprocess.run(randvib_command('envelope', '--node', '8', '--mu', '0.01'),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stderr == ''


def test_ctrl_c_ends_the_bar_line_and_exits_130_without_a_traceback(tmp_path):
    terminal = Terminal(randvib_command(*BIG_SWEEP[:4], '20:500:200000', *BIG_SWEEP[5:]),
                        tmp_path / 'out')
    assert terminal.wait_for(b'/1000000 ETA 0:'), terminal.transcript    # running, rate known
    terminal.popen.send_signal(signal.SIGINT)
    status, out = terminal.finish()
    assert status == 130 and out == ''
    bar, message = terminal.transcript.decode().rsplit('\n', 2)[-3:-1]
    assert bar.split('\r')[-1].startswith('sweep [') and ' 100.0 % ' not in bar
    assert message == 'randvib: interrupted'
    assert b'Traceback' not in terminal.transcript
