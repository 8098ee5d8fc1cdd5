"""Compare two .rrd files row for row: every entity's rows (static and on each timeline),
each cell's values (large ones, image buffers, by SHA-1), read back with `RrdReader`.

Rerun's chunking, row ids and the recording's wall-clock start time aside, two replays
of the same flight must give the same rows. Run:
python bench/rrd_rows.py A.rrd B.rrd   (exit 0 when equal, 1 with the first differences)
"""

from __future__ import annotations

import hashlib
import sys
from collections import Counter

import pyarrow as pa
from rerun.chunk import RrdReader

# differ between any two runs of the same replay
_SKIPPED = ("RowId", "RecordingInfo:start_time")


def _cell(column: pa.Array) -> str:
    """A one-row column slice as text: small values as they read, large ones hashed."""
    if column.nbytes <= 4096:
        return repr(column.to_pylist())
    arr: pa.Array = column
    shape = []
    while (
        pa.types.is_list(arr.type)
        or pa.types.is_large_list(arr.type)
        or pa.types.is_fixed_size_list(arr.type)
    ):
        shape.append(len(arr))
        arr = arr.flatten()
    values = arr.to_numpy(zero_copy_only=False)
    if values.dtype == object:  # no flat buffer: its values as text
        return f"{column.type}{shape}:{hashlib.sha1(repr(arr.to_pylist()).encode()).hexdigest()}"
    digest = hashlib.sha1(values.tobytes()).hexdigest()
    return f"{column.type}{shape}:{digest}"


def rows(path: str) -> Counter[tuple[str, bool, tuple[tuple[str, str], ...]]]:
    """The file's rows: (entity, static, ((column, cell), ...)), counted."""
    out: Counter[tuple[str, bool, tuple[tuple[str, str], ...]]] = Counter()
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if not any(s in n for s in _SKIPPED)]
        columns = [batch.column(n) for n in names]
        for i in range(batch.num_rows):
            row = tuple((n, _cell(c.slice(i, 1))) for n, c in zip(names, columns, strict=True))
            out[(chunk.entity_path, chunk.is_static, row)] += 1
    return out


def main() -> int:
    a, b = sys.argv[1], sys.argv[2]
    ra, rb = rows(a), rows(b)
    only_a, only_b = ra - rb, rb - ra
    n = sum(ra.values())
    if not only_a and not only_b:
        entities = len({k[0] for k in ra})
        print(f"equal: {n} rows of {entities} entities")
        return 0
    print(f"differ: {sum(only_a.values())} rows only in {a}, {sum(only_b.values())} only in {b}")
    for label, extra in ((a, only_a), (b, only_b)):
        for (entity, static, row), k in list(extra.items())[:5]:
            print(f"  {label}: {entity} static={static} x{k}: {str(row)[:300]}")
    return 1


if __name__ == "__main__":
    sys.exit(main())
