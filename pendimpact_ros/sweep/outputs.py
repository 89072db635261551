"""
Per-run output files of a sweep: an MCAP log or a Rerun recording of each run.

They go through the writers of ``simulate --record/--rerun``, written apart from the
sweep: ``record`` gives each run's output (sampled at ``sim.publish_rate``) to a
``pendimpact_ros.recording.recorder.Recorder``, ``rerun`` to a
``pendimpact_ros.viz.visualiser.Visualiser`` saving an .rrd file. :data:`OUTPUT_WRITERS`
names them; they are imported only when a sweep file asks for them, and one that this
installation cannot import is refused, naming the extra to install.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path
from typing import Any

from pendimpact_ros.cli.extras import require_output
from pendimpact_ros.core.errors import ConfigError
from pendimpact_ros.core.params import Params
from pendimpact_ros.core.records import Output

#: Per-run output kinds: sweep-file key -> (module, writer class, file suffix, the
#: package extra its imports need).
OUTPUT_WRITERS = {
    'record': ('pendimpact_ros.recording.recorder', 'Recorder', '.mcap', 'record'),
    'rerun': ('pendimpact_ros.viz.visualiser', 'Visualiser', '.rrd', 'viz'),
}


def output_writer(key: str) -> Any:
    """
    Return the class that writes the per-run output ``key`` ('record' or 'rerun').

    Raises
    ------
    ConfigError
        If the module that writes it is not installed (yet), cannot be imported (its
        extra is missing), or lacks the class.

    """
    module_name, class_name, suffix, extra = OUTPUT_WRITERS[key]
    # The writers import their libraries only when they open a file: look them up now.
    require_output(key, f'writing a {suffix} file per run')
    if importlib.util.find_spec(module_name) is None:
        raise ConfigError(f'per-run {suffix} files are not available: this '
                          f'installation has no {module_name}')
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f'per-run {suffix} files need {module_name}, which cannot be '
                          f"imported here ({exc}): install the package's {extra!r} extra, "
                          f"e.g. pip install 'pendimpact_ros[{extra}]'") from None
    writer = getattr(module, class_name, None)
    if writer is None:
        raise ConfigError(f'per-run {suffix} files are not available: '
                          f'{module_name} has no {class_name}')
    return writer


def write_output(key: str, path: Path, params: Params, output: Output) -> None:
    """
    Write one run's output (its samples and impacts) to ``path``.

    The file is the sweep's own, inside its output folder: one left by an interrupted
    run is replaced.
    """
    writer_class = output_writer(key)
    path.parent.mkdir(parents=True, exist_ok=True)
    if key == 'record':
        # Split as the node would, if the run's parameters say so (record.max_*).
        split = {name: value for name, value in (
            ('max_size', int(params['record.max_size'])),
            ('max_duration', float(params['record.max_duration']))) if value}
        writer = writer_class(path, params, overwrite=True,
                              sample_rate=float(params['sim.publish_rate']), **split)
        try:
            writer.record_output(output)
        finally:
            writer.close()
    else:
        writer = writer_class(params, mode='save', path=str(path), overwrite=True)
        try:
            writer.log_output(output)
        finally:
            writer.close()
