"""Flight logs out to other tools' formats: `airobots export LOG -o OUT --format F`.

`FORMATS` maps a format name to its module's export function; each reads the
log through `log_source` (the one read boundary) and guards its output with
`airobots.outputs.check_output_tree` (the output policy of every command).
"""

from __future__ import annotations

from typing import Any

FORMATS = ("ros2",)


def export_log(fmt: str, log_path: Any, out: Any, **options: Any) -> Any:
    """Export `log_path` (a file, or the files, folder or glob of one split flight:
    `airobots.log.pieces`) to `out` in format `fmt`; `options` go to the format's exporter."""
    if fmt == "ros2":
        from airobots.recorder.exporters.ros2 import export_ros2

        return export_ros2(log_path, out, **options)
    from airobots.errors import LogError

    raise LogError(f"unknown export format {fmt!r}; known: {', '.join(FORMATS)}")
