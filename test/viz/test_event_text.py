"""The event log's text: what a command, a parameter change and an impact read as."""

from __future__ import annotations

import math
from types import SimpleNamespace

from pendimpact_ros.core.params import Params
from pendimpact_ros.viz.event_text import changed_parameters, describe, impact_line


def test_a_joint_command_reads_as_the_efforts_it_drives_with() -> None:
    command = SimpleNamespace(name=['main_mass_joint'], effort=[0.75], position=[],
                              velocity=[])
    assert describe(command) == 'main_mass_joint effort 0.75 N'
    refused = SimpleNamespace(name=['main_mass_joint'], effort=[], position=[0.1],
                              velocity=[])
    assert describe(refused) == 'position [0.1]'
    assert describe(SimpleNamespace(name=[], effort=[], position=[],
                                    velocity=[])) == 'no joint driven'


def test_a_parameter_change_reads_as_old_and_new_values_the_sinks_own_left_out() -> None:
    old = Params({'absorber.type': 'single', 'contact.stiffness': 1e5})
    new = Params({'absorber.type': 'single', 'contact.stiffness': 2e5, 'rerun.mode': 'save'})
    assert changed_parameters(old, new) == ['contact.stiffness 100000.0 → 200000.0']
    assert changed_parameters(old, old) == []


def test_a_compliant_contact_adds_its_duration_peak_and_depth_with_si_prefixes() -> None:
    rigid = impact_line(-1, -0.5, 0.4, 0.02)
    assert rigid == 'lower stop: v -0.5 → +0.4 m/s, 0.02 J'
    contact = impact_line(1, 0.5, -0.4, 0.02, 1.5e-3, 2.76e4, 4.5e-4)
    assert contact == rigid.replace('lower', 'upper').replace('-0.5 → +0.4', '+0.5 → -0.4') \
        + '; 1.5 ms, peak 27.6 kN, 450 µm deep'
    assert 'peak' not in impact_line(0, 0.1, -0.1, 0.0, math.nan)
