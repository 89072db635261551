"""
The parameters of a run: one frozen, typed, validated object, and the files it comes from.

Every program (the node, ``simulate``, ``sweep``, ``review``) reads the same names, the
ones of docs/parameters.md, from the same ROS 2 parameter file format::

    pendimpact_sim:
      ros__parameters:
        structure:
          natural_frequency: 1.5   # rad/s
        absorber:
          type: single

The parameters themselves are declared in :mod:`pendimpact_ros.core.param_specs`
(:data:`~pendimpact_ros.core.param_specs.SPECS`); :class:`Params` validates against
that table, and :func:`load` reads a parameter file with ``--set`` overrides.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
import types
from typing import Any, Iterable, Mapping

from pendimpact_ros.core import yaml_files
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.param_files import read_sections, ROS_NODE_PARAMETERS
from pendimpact_ros.core.param_specs import spec, SPEC_BY_NAME, SPECS, unknown_name_message
from pendimpact_ros.core.yaml_files import LIMITS_PAGE, MAX_LIST_LENGTH, quote
import yaml

#: The node name under which parameter files keep their values.
NODE_NAME = 'pendimpact_sim'

#: Most runs one sweep file may ask for (the product of its ``vary`` lists and ranges
#: and its ``sets``): at a second a run, a day and more on two cores.
MAX_RUNS = 100_000


@dataclasses.dataclass(frozen=True)
class Params:
    """
    A complete, validated parameter set.

    Build it with :meth:`from_mapping`, :meth:`from_yaml` or :meth:`with_overrides`;
    the constructor alone takes already-flat ``values`` and validates them too.
    Attribute access uses the dotted names: ``params['absorber.mass_ratio']``, or the
    typed shortcuts below for the physical ones.
    """

    values: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        checked: dict[str, Any] = {}
        for name, value in self.values.items():
            checked[name] = spec(name).check(value)
        complete = {s.name: checked.get(s.name, s.default) for s in SPECS}
        _check_consistency(complete)
        object.__setattr__(self, 'values', types.MappingProxyType(complete))

    def __hash__(self) -> int:
        return hash(tuple(sorted(self.values.items())))

    # -- construction -------------------------------------------------------------

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], *, where: str = '') -> Params:
        """Build from a plain mapping, nested (``{'absorber': {'type': ...}}``) or dotted."""
        return cls(flatten(mapping, where=where))

    @classmethod
    def from_yaml(cls, path: str | Path, *, node_name: str = NODE_NAME) -> Params:
        """Build from a ROS 2 parameter file (``NODE: ros__parameters: {...}``)."""
        return cls(read_param_file(path, node_name=node_name))

    def with_overrides(self, overrides: Mapping[str, Any]) -> Params:
        """Return a copy with the given dotted names changed (validated)."""
        merged = dict(self.values)
        merged.update(flatten(overrides))
        return Params(merged)

    # -- access -------------------------------------------------------------------

    def __getitem__(self, name: str) -> Any:
        try:
            return self.values[name]
        except KeyError:
            raise ConfigError(unknown_name_message(name)) from None

    def to_flat(self) -> dict[str, Any]:
        """Return every parameter as ``{dotted name: value}`` (lists for arrays)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.values.items()}

    def to_nested(self) -> dict[str, Any]:
        """Return the parameters as nested mappings, the layout of a parameter file."""
        nested: dict[str, Any] = {}
        for name, value in self.to_flat().items():
            node = nested
            *sections, leaf = name.split('.')
            for section in sections:
                node = node.setdefault(section, {})
            node[leaf] = value
        return nested

    def to_yaml(self, node_name: str = NODE_NAME) -> str:
        """Return a ROS 2 parameter file holding every parameter."""
        return str(yaml.safe_dump({node_name: {'ros__parameters': self.to_nested()}},
                                  sort_keys=False))

    @property
    def absorber_type(self) -> str:
        """One of ``ABSORBER_TYPES``."""
        return str(self.values['absorber.type'])

    @property
    def pendulum_length(self) -> float:
        """Pendulum length l = g / omega^2 [m]."""
        omega = float(self.values['absorber.pendulum_frequency'])
        return float(self.values['model.gravity']) / (omega * omega)

    @property
    def excitation_period(self) -> float:
        """Period 2 pi / Omega of the excitation [s]."""
        return 2.0 * math.pi / float(self.values['excitation.frequency'])


def _check_consistency(v: Mapping[str, Any]) -> None:
    """Check what no single parameter can check alone."""
    kind = v['absorber.type']
    _, _, s0, sd0 = v['initial.state']       # finite: the array's own check saw to it
    state = f'initial.state = {quote(list(v["initial.state"]))} is invalid: '
    if kind == 'single' and not 0.0 <= s0 <= 2.0 * math.pi:
        raise ConfigError(
            f'{state}the single stop needs the pendulum angle 0 <= s <= 2 pi (the stop is '
            f'at the vertical), got {s0:g}')
    # |s| <= alpha < pi/2 keeps the double stop's pendulum below the horizontal too.
    if kind == 'double' and abs(s0) > v['absorber.clearance_angle']:
        raise ConfigError(
            f'{state}the double stop needs |s| <= absorber.clearance_angle = '
            f'{v["absorber.clearance_angle"]:g} rad, got {s0:g}')
    if kind == 'classical' and abs(s0) > v['absorber.gap']:
        raise ConfigError(
            f'{state}the classical absorber needs |y| <= absorber.gap = '
            f'{v["absorber.gap"]:g} m, got {s0:g}')
    if kind == 'none' and (s0 != 0.0 or sd0 != 0.0):
        raise ConfigError(
            f'{state}absorber.type none has no absorber coordinate, so s and ds/dt must be 0')
    _check_contact(v)
    prefix = v['tf.frame_prefix']
    if prefix.startswith('/') or any(c.isspace() for c in prefix):
        # tf2 refuses frame names that start with a slash; a space would split them.
        raise ConfigError(f'tf.frame_prefix = {quote(prefix)} is invalid: allowed is a '
                          'prefix without spaces that does not start with /, such as rig1/')
    if (v['model.formulation'] == 'paper' and kind in ('single', 'double')
            and v['absorber.mass_ratio'] >= 1.0):
        # The paper's mass matrix [[1, mu l cos], [mu l cos, mu l^2]] is singular at
        # mu cos^2(phi) = 1: its equations only make sense for a light pendulum.
        raise ConfigError(
            f'absorber.mass_ratio = {v["absorber.mass_ratio"]!r} is invalid with '
            "model.formulation 'paper': allowed is a number in (0, 1) (the paper's mass "
            'matrix is singular at mu >= 1)')


def _check_contact(v: Mapping[str, Any]) -> None:
    contact = v['model.contact']
    if contact == 'rigid':
        return
    if v['model.integrator'] == 'euler':
        raise ConfigError(
            f"model.contact = {contact!r} is invalid with model.integrator 'euler': allowed "
            "is 'rigid' (the paper's Euler scheme has rigid impacts only)")
    r = v['absorber.restitution']
    diverges = contact == 'kelvin_voigt' or v['contact.damping_model'] != 'lankarani_nikravesh'
    if r == 0.0 and diverges:
        what = ('kelvin_voigt' if contact == 'kelvin_voigt'
                else f'hunt_crossley with contact.damping_model {v["contact.damping_model"]!r}')
        raise ConfigError(
            f'absorber.restitution = 0 is invalid with {what}: allowed is a number in (0, 1] '
            '(its damping grows without bound as r goes to 0)')


# -- files and overrides ------------------------------------------------------------


def yaml_load(text: str) -> Any:
    """
    Parse YAML as the programs read parameter and sweep files (yaml_files.parse).

    Raises ConfigError for a key given twice or a limit passed, yaml.YAMLError for
    invalid YAML.
    """
    return yaml_files.parse(text)


def flatten(mapping: Mapping[str, Any], *, where: str = '',
            unknown: list[str] | None = None) -> dict[str, Any]:
    """
    Turn nested and dotted keys into ``{dotted name: value}``.

    An unknown name raises ConfigError (with the nearest valid one), or, when an
    ``unknown`` list is given, is appended to it and left out.
    """
    if not isinstance(mapping, Mapping):
        raise ConfigError(f'{where}expected a mapping of parameters, got {quote(mapping)}')
    flat: dict[str, Any] = {}

    def walk(prefix: str, node: Mapping[str, Any]) -> None:
        for key, value in node.items():
            name = f'{prefix}{key}'
            if name in SPEC_BY_NAME:
                flat[name] = value
            elif isinstance(value, Mapping) and any(
                    n.startswith(name + '.') for n in SPEC_BY_NAME):
                walk(name + '.', value)
            elif unknown is not None:
                unknown.append(name)
            else:
                raise ConfigError(unknown_name_message(name, where))

    walk('', mapping)
    return flat


def read_yaml_file(path: Path, what: str) -> Any:
    """
    Read a YAML file within the limits of yaml_files; errors are ConfigError naming it.

    ``what`` says what the file is, for the message ('parameter file', 'sweep file').
    A sweep file's ``vary`` ranges and run count are bounded here too (see
    :func:`_check_sweep_size`).
    """
    document = yaml_files.read(path, what)
    _check_sweep_size(document, f'{path}: ')
    return document


def _check_sweep_size(document: Any, where: str) -> None:
    """
    Refuse ``vary`` ranges beyond MAX_LIST_LENGTH values and sweeps beyond MAX_RUNS runs.

    A range ``{start, stop, num}`` is a few bytes that expand to ``num`` values, and
    ``vary`` multiplies its entries: the bound on lists has to apply before anything
    expands them, which is why it is checked as the file is read.
    """
    if not isinstance(document, Mapping):
        return
    sets = document.get('sets')
    runs = len(sets) if isinstance(sets, list) and sets else 1
    vary = document.get('vary')
    for name, entry in (vary.items() if isinstance(vary, Mapping) else ()):
        count = len(entry) if isinstance(entry, list) else 1
        if isinstance(entry, Mapping):
            num = entry.get('num')
            if isinstance(num, int) and not isinstance(num, bool) and num > MAX_LIST_LENGTH:
                raise ConfigError(
                    f'{where}vary.{str(name)[:yaml_files.QUOTE_CHARS]}: num: {num:,} values '
                    f'are beyond the limit of {MAX_LIST_LENGTH:,} per range ({LIMITS_PAGE})')
            count = num if isinstance(num, int) and num > 0 else 1
        runs *= max(count, 1)
        if runs > MAX_RUNS:
            raise ConfigError(f'{where}vary and sets ask for more than {MAX_RUNS:,} runs, '
                              f'the limit of a sweep ({LIMITS_PAGE})')
    if runs > MAX_RUNS:
        raise ConfigError(f'{where}sets ask for more than {MAX_RUNS:,} runs, the limit of '
                          f'a sweep ({LIMITS_PAGE})')


def read_param_file(path: str | Path, *, node_name: str = NODE_NAME, wildcard: bool = True,
                    unknown: list[str] | None = None) -> dict[str, Any]:
    """
    Read a ROS 2 parameter file and return its parameters flat, unvalidated types.

    The file is read as :func:`pendimpact_ros.core.param_files.read_sections` reads it:
    within the limits, under the rules of ROS's own parser, and an empty file is
    refused. The parameters rclpy declares on every node (ROS_NODE_PARAMETERS, which
    ``ros2 param dump`` writes) are left out: offline, they mean nothing.

    Parameters
    ----------
    path
        The file.
    node_name
        The section to read (``NODE:`` or ``/NODE:``).
    wildcard
        Read the ``/**:`` sections too; and if the file has no section for the node by
        its bare name, the one for it in a namespace (``/rig1/NODE:``, as ``ros2 param
        dump`` writes it for a node in a namespace).
    unknown
        If given, the file is read as ROS would read it for a node that has more
        parameters than ours: unknown names are appended here instead of refused, and a
        file without a matching section gives no parameters instead of an error.

    """
    path = Path(path)
    where = f'{path}: '
    sections = read_sections(path)
    names = (node_name, '**') if wildcard else (node_name,)
    chosen = [(name, section) for name, section in sections if name.lstrip('/') in names]
    if not chosen and wildcard:
        chosen = [(name, section) for name, section in sections
                  if name.rsplit('/', 1)[-1] == node_name]
        if len(chosen) > 1:
            raise ConfigError(
                f'{where}{node_name} has sections in several namespaces ('
                + ', '.join(quote(name) for name, _ in chosen[:4])
                + '): keep the one to run')
    # ROS merges the sections that apply in file order, and so does this.
    flat: dict[str, Any] = {}
    for _, section in chosen:
        ours = {k: v for k, v in section.items() if k not in ROS_NODE_PARAMETERS}
        flat.update(flatten(ours, where=where, unknown=unknown))
    if not chosen and unknown is None:
        found = ', '.join(quote(name) for name, _ in sections[:4])
        raise ConfigError(f'{where}no `{node_name}:` (or `/**:`) section with '
                          f'ros__parameters; found {found or "none"}')
    return flat


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``NAME=VALUE`` (VALUE in YAML syntax: 0.5, true, [0, 0, 0.1, 0], single)."""
    name, sep, raw = text.partition('=')
    name = name.strip()
    if not sep or not name:
        raise ConfigError(f'--set {quote(text)}: expected NAME=VALUE, e.g. '
                          'absorber.restitution=0.6')
    spec(name)
    try:
        value = yaml_load(raw) if raw.strip() else ''
    except yaml.YAMLError:
        value = raw
    if spec(name).kind == 'str' and not isinstance(value, str):
        value = raw.strip()
    return name, value


def parse_overrides(texts: Iterable[str]) -> dict[str, Any]:
    """Parse several ``NAME=VALUE`` strings; later ones win."""
    return dict(parse_override(t) for t in texts)


def load(path: str | Path | None = None, overrides: Iterable[str] = ()) -> Params:
    """Read a parameter file (or the defaults) and apply ``--set`` overrides."""
    base = read_param_file(path) if path is not None else {}
    for name, value in base.items():
        try:
            spec(name).check(value)
        except ConfigError as exc:
            raise ConfigError(f'{path}: {exc}') from None
    base.update(parse_overrides(overrides))
    return Params(base)
