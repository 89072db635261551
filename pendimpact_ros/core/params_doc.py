"""
Print docs/parameters.md: the parameter table of :data:`~pendimpact_ros.core.param_specs.SPECS`.

The parameters are declared once, in ``params.SPECS``; their page in docs/ is printed
from there, so that it cannot drift from what the programs accept::

    .venv/bin/python -m pendimpact_ros.core.params_doc > docs/parameters.md

(from the repository root, so that the sources are imported). test/docs/ fails when
docs/parameters.md differs from what this prints.
"""

from __future__ import annotations

import sys
from typing import Any, Iterable

from pendimpact_ros.core.param_specs import ParamSpec, SPECS
from pendimpact_ros.core.params import yaml_load

#: The type a ROS 2 tool (``ros2 param describe``) shows for each kind of parameter.
ROS_TYPES = {
    'float': 'double',
    'int': 'integer',
    'bool': 'bool',
    'str': 'string',
    'float[]': 'double[]',
}

INTRO = """\
# Parameters

<!-- Printed by `python -m pendimpact_ros.core.params_doc` from the declarations in
pendimpact_ros/core/param_specs.py (SPECS): edit those, not this file, then print it again
(see the module's docstring). test/docs/test_parameters_doc.py fails when they differ. -->

Every program reads the same names from the same ROS 2 parameter files (`config/*.yaml`,
under `pendimpact_sim: ros__parameters:`, nested or dotted) and from `--set NAME=VALUE`
overrides (`simulate`, and `set:` in a sweep file); the node also takes them with
`-p NAME:=VALUE` and `ros2 param set`. Values are SI; the equations are written per unit
main mass, so with `structure.mass: 1` the numbers are the paper's (see
[physics.md](physics.md)). `simulate` and `sweep` refuse an unknown name in a file or in
`--set` with the nearest valid one suggested (the node warns about one in its file's
section), and every program refuses a value out of range, saying what is allowed. Quote a
string that YAML would read as something else: in a file, `rerun.mode: off` is the boolean
false (YAML 1.1) and is refused, `rerun.mode: 'off'` is the mode.

The column *while running* tells which parameters the node lets change while it runs:
*read-only* ones are its structure (the model, the integrator, the publish rate, the
outputs) and are fixed when it starts; the others can be set at any time and take effect
at the next tick ([node.md](node.md) says how a set is checked).
"""

COLUMNS = ('parameter', 'type', 'unit', 'default', 'allowed', 'while running', 'meaning')


def default_text(value: Any) -> str:
    """Return a default as a parameter file writes it."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, tuple):
        return '[' + ', '.join(default_text(v) for v in value) + ']'
    if isinstance(value, str) and yaml_load(value) != value:
        # '' and the words YAML 1.1 reads as booleans ('off') are quoted in a file.
        return f"'{value}'"
    return str(value)


def allowed_text(spec: ParamSpec) -> str:
    """Return the allowed values in the words of the error messages, less their preamble."""
    words = spec.allowed()
    for preamble in ('a finite number in ', 'an integer in ', 'one of '):
        if words.startswith(preamble):
            return words[len(preamble):]
    return words


def type_text(spec: ParamSpec) -> str:
    """Return the ROS 2 type of a parameter (with the length of an array)."""
    ros_type = ROS_TYPES[spec.kind]
    if spec.length is not None:
        return f'{ros_type[:-2]}[{spec.length}]'
    return ros_type


def row(spec: ParamSpec) -> str:
    """Return the table row of one parameter."""
    cells = (f'`{spec.name}`', type_text(spec), spec.unit, default_text(spec.default),
             allowed_text(spec), 'read-only' if spec.read_only else 'can change',
             spec.description)
    return '| ' + ' | '.join(cell.replace('|', '\\|') for cell in cells) + ' |'


def page(specs: Iterable[ParamSpec] = SPECS) -> str:
    """Return the whole of docs/parameters.md."""
    lines = [INTRO, '| ' + ' | '.join(COLUMNS) + ' |', '|' + '---|' * len(COLUMNS)]
    lines += [row(spec) for spec in specs]
    return '\n'.join(lines) + '\n'


def main() -> int:
    """Print the page on standard output."""
    sys.stdout.write(page())
    return 0


if __name__ == '__main__':
    sys.exit(main())
