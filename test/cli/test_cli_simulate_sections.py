"""``simulate --sections``: the Poincare sections of a run as a picture."""

from __future__ import annotations

from pathlib import Path
import subprocess

from helpers.files import CONFIG
from helpers.installed import program
from pendimpact_ros.cli.simulate import main as simulate_main
import pytest


def test_sections_are_drawn_and_an_existing_file_is_kept(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    picture = tmp_path / 'sections.png'
    done = subprocess.run([str(program('simulate')), str(CONFIG / 'paper_double.yaml'),
                           '--duration', '200', '--sections', str(picture), '--json'],
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert picture.read_bytes()[:4] == b'\x89PNG'
    before = picture.read_bytes()
    assert simulate_main([str(CONFIG / 'paper_double.yaml'), '--duration', '10',
                          '--sections', str(picture)]) == 2
    assert 'the file exists' in capsys.readouterr().err
    assert picture.read_bytes() == before
    assert simulate_main(['--duration', '10', '--sections',
                          str(tmp_path / 'no' / 'x.png')]) == 2
    assert 'no folder' in capsys.readouterr().err
