"""
Reading YAML within limits: the one way every program of the package parses a file.

Parameter files and sweep files are a few kilobytes of hand-written YAML. A file that is
not, by mistake or by design (an alias "bomb" of a few hundred bytes that expands to
gigabytes, a list of millions of values, a 10 MB string), is refused while it is read,
before it costs memory or time, with one line that says which limit it passes. The limits
(docs/parameter-files.md says what a user sees):

- :data:`MAX_FILE_BYTES`: the size of the file;
- :data:`MAX_NODES`: YAML nodes (scalars, lists, mappings) in the document, an alias
  counted as every node it stands for, and :data:`MAX_TEXT_CHARS`: characters of its
  scalars, aliases expanded likewise; so aliases cannot make a document bigger than a
  file without them could be;
- :data:`MAX_LIST_LENGTH`: entries of one list (far beyond what a run can use: a
  parameter file's longest list has 4 numbers, a sweep of that many runs takes hours);
- :data:`MAX_DEPTH`: nesting of lists and mappings;
- :data:`QUOTE_CHARS`: what an error message quotes of a value (:func:`quote`).

The counting happens in PyYAML's own composer (:class:`_BoundedComposer`), node by node
as the parser produces them, so a refusal comes as soon as a limit is passed, and the
parser is libyaml's, the one ROS 2's parameter parser uses, where PyYAML has it.
Scalars are read as ROS 2 reads them where YAML 1.1 differs: ``1e-4`` is a number and
``y``/``n`` are booleans (as ``yes``/``no``/``on``/``off`` are in both).
"""

from __future__ import annotations

import re
import reprlib
from typing import Any

from pendimpact_ros.core.errors import ConfigError
import yaml
from yaml.composer import Composer
from yaml.constructor import ConstructorError, SafeConstructor
from yaml.events import AliasEvent
from yaml.nodes import MappingNode, ScalarNode, SequenceNode
from yaml.resolver import Resolver

#: Largest file any reader takes [bytes].
MAX_FILE_BYTES = 1_000_000
#: Most YAML nodes in one document, aliases expanded.
MAX_NODES = 20_000
#: Most characters of all scalars of one document, aliases expanded.
MAX_TEXT_CHARS = MAX_FILE_BYTES
#: Most entries of one list.
MAX_LIST_LENGTH = 10_000
#: Deepest nesting of lists and mappings.
MAX_DEPTH = 32
#: Most characters of a value that an error message quotes.
QUOTE_CHARS = 80

#: Where the limits are explained, for the messages.
LIMITS_PAGE = 'docs/parameter-files.md'

_REPR = reprlib.Repr()
_REPR.maxstring = QUOTE_CHARS
_REPR.maxother = QUOTE_CHARS
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 8
_REPR.maxlevel = 3


def quote(value: Any) -> str:
    """Return ``repr(value)`` cut to about QUOTE_CHARS characters, cheaply for any size."""
    text = _REPR.repr(value)
    return text if len(text) <= QUOTE_CHARS else text[:QUOTE_CHARS - 3] + '...'


def where(mark: Any) -> str:
    """Return 'line L, column C: ' for a PyYAML mark (1-based), or '' without one."""
    if mark is None:
        return ''
    return f'line {mark.line + 1}, column {mark.column + 1}: '


class _BoundedComposer(Composer):  # type: ignore[misc]  # yaml has no type information
    """PyYAML's composer, counting what it builds and refusing beyond the limits."""

    #: Whether aliases (``*name``) are allowed at all. ROS 2 refuses them in parameter
    #: files ("Will not support aliasing"); in other files they count as they expand.
    allow_aliases = True

    def __init__(self) -> None:
        super().__init__()
        self._nodes = 0
        self._chars = 0
        self._depth = 0
        # (nodes, characters) of each anchored node, for the aliases that repeat it.
        self._anchored: dict[int, tuple[int, int]] = {}

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(parent, SequenceNode) and index >= MAX_LIST_LENGTH:
            self._refuse(event, f'a list of more than {MAX_LIST_LENGTH:,} entries')
        if isinstance(event, AliasEvent):
            alias = f'the alias *{event.anchor[:QUOTE_CHARS]}'
            if not self.allow_aliases:
                raise ConfigError(f'{where(event.start_mark)}{alias}: aliases are not '
                                  'supported in a parameter file (ROS 2 refuses them)')
            node = super().compose_node(parent, index)
            if id(node) not in self._anchored:
                raise ConfigError(f'{where(event.start_mark)}{alias} is inside its own '
                                  'anchor: it would repeat for ever')
            nodes, chars = self._anchored[id(node)]
            self._count(event, nodes, chars)
            return node
        self._depth += 1
        if self._depth > MAX_DEPTH:
            self._refuse(event, f'lists and mappings nested more than {MAX_DEPTH} deep')
        self._count(event, 1, 0)
        before = self._nodes, self._chars
        node = super().compose_node(parent, index)
        self._depth -= 1
        if event.anchor is not None:
            self._anchored[id(node)] = (self._nodes - before[0] + 1, self._chars - before[1])
        return node

    def compose_scalar_node(self, anchor: Any) -> Any:
        node = super().compose_scalar_node(anchor)
        self._count(node, 0, len(node.value))
        return node

    def _count(self, at: Any, nodes: int, chars: int) -> None:
        self._nodes += nodes
        self._chars += chars
        if self._nodes > MAX_NODES:
            self._refuse(at, f'more than {MAX_NODES:,} values (aliases counted as they '
                             'expand)')
        if self._chars > MAX_TEXT_CHARS:
            self._refuse(at, f'more than {MAX_TEXT_CHARS:,} characters of values (aliases '
                             'counted as they expand)')

    @staticmethod
    def _refuse(at: Any, what: str) -> None:
        raise ConfigError(f'{where(at.start_mark)}{what}: beyond the limits of a file '
                          f'({LIMITS_PAGE})')


if getattr(yaml, '__with_libyaml__', False):
    from yaml._yaml import CParser as _Parser
else:  # pragma: no cover - PyYAML without libyaml: its pure-Python parser
    from yaml.parser import Parser
    from yaml.reader import Reader
    from yaml.scanner import Scanner

    class _Parser(Reader, Scanner, Parser):  # type: ignore[no-redef, misc]
        def __init__(self, stream: Any) -> None:
            Reader.__init__(self, stream)
            Scanner.__init__(self)
            Parser.__init__(self)


class _Loader(_BoundedComposer, _Parser, SafeConstructor, Resolver):  # type: ignore[misc]
    """Safe YAML as ROS 2 reads its scalars, within the limits; a key given once."""

    def __init__(self, stream: Any) -> None:
        _Parser.__init__(self, stream)
        _BoundedComposer.__init__(self)
        SafeConstructor.__init__(self)
        Resolver.__init__(self)


class _RosLoader(_Loader):
    """:class:`_Loader` without aliases, as ROS 2 reads a parameter file."""

    allow_aliases = False


# YAML 1.1 (PyYAML) wants a decimal point in a float, so 1e-4 would be the string
# '1e-4'; ROS 2 reads it as a double, and so must every program here. Quoted, it stays
# a string. ROS 2 also reads y/Y/n/N as booleans, which YAML 1.1 lists but PyYAML leaves
# out. (The resolvers are looked up by first character; these add to PyYAML's.)
_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r"""^(?:[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+
                 |[-+]?[0-9][0-9_]*\.[0-9_]*
                 |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                 |[-+]?\.(?:inf|Inf|INF)
                 |\.(?:nan|NaN|NAN))$""", re.X),
    list('-+0123456789.'))
_Loader.add_implicit_resolver('tag:yaml.org,2002:bool',
                              re.compile(r'^(?:y|Y|n|N)$'), list('yYnN'))

_BOOLEANS: dict[str, bool] = {**SafeConstructor.bool_values, 'y': True, 'n': False}


def _construct_bool(loader: _Loader, node: ScalarNode) -> bool:
    return _BOOLEANS[loader.construct_scalar(node).lower()]


def _construct_int(loader: _Loader, node: ScalarNode) -> int:
    try:
        return int(SafeConstructor.construct_yaml_int(loader, node))
    except ValueError:
        # Python refuses to convert more than 4300 digits (a guard of its own).
        raise ConstructorError(None, None, f'the integer {quote(node.value)} has too many '
                               'digits', node.start_mark) from None


def _construct_mapping(loader: _Loader, node: MappingNode) -> dict[Any, Any]:
    # PyYAML would silently keep the last of two equal keys: a typo'd file would lose a
    # value without a word. A merge key (<<) is refused: ROS 2 does not know it.
    mapping: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        at = where(key_node.start_mark)
        if key_node.tag == 'tag:yaml.org,2002:merge':
            raise ConfigError(f'{at}merge keys (<<) are not supported (ROS 2 refuses them)')
        if not isinstance(key_node, ScalarNode):
            raise ConfigError(f'{at}a key must be a plain name, not a list or mapping')
        key = loader.construct_object(key_node)
        if key in mapping:
            raise ConfigError(f'{quote(key)} is given twice (line {key_node.start_mark.line + 1})')
        mapping[key] = loader.construct_object(value_node, deep=True)
    return mapping


_Loader.add_constructor('tag:yaml.org,2002:bool', _construct_bool)
_Loader.add_constructor('tag:yaml.org,2002:int', _construct_int)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def parse(data: str | bytes, *, aliases: bool = True) -> Any:
    """
    Parse one YAML document within the limits; None for an empty one.

    ``data`` as bytes may be UTF-8 or UTF-16 with a byte-order mark, as ROS 2 reads it.
    ``aliases=False`` refuses aliases, as ROS 2 does in parameter files.

    Raises ConfigError for a limit passed, a key given twice, a merge key or an alias
    where none is allowed, yaml.YAMLError for text that is not YAML (invalid UTF-8 and
    control characters included).
    """
    loader = (_Loader if aliases else _RosLoader)(data)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def describe(exc: yaml.YAMLError) -> str:
    """Return a YAML error as one line: 'line L, column C: problem (context)'."""
    problem = getattr(exc, 'problem', None)
    if problem is None:
        # A ReaderError (bad UTF-8, a control character) or something unmarked.
        reason = getattr(exc, 'reason', None)
        if reason is not None:
            position = getattr(exc, 'position', None)
            at = f'byte {position + 1}: ' if isinstance(position, int) else ''
            return f'{at}{reason}'
        return ' '.join(str(exc).split())[:200]
    context = getattr(exc, 'context', None)
    return (f'{where(getattr(exc, "problem_mark", None))}'
            f'{context + ", " if context else ""}{problem}')


def read(path: Any, what: str, *, aliases: bool = True) -> Any:
    """
    Read a YAML file within the limits; errors are one-line ConfigErrors naming the file.

    ``what`` says what the file is, for the messages ('parameter file', 'sweep file').
    """
    try:
        with open(path, 'rb') as stream:
            data = stream.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read the {what}: {exc.strerror or exc}') from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(f'{path}: the {what} is larger than {MAX_FILE_BYTES:,} bytes, the '
                          f'limit of a file ({LIMITS_PAGE})')
    try:
        return parse(data, aliases=aliases)
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML: {describe(exc)}') from None
