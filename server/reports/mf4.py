"""ASAM MDF 4 export of a run (asammdf): every column a channel, ``t_s`` the time master.

The measurement tools engineers already use (CANape, asammdfgui, MATLAB's ``mdf``) open the
file directly. Layout:

* one channel group; master channel ``t_s`` (s); one float64 channel per other column of
  ``record.columns`` with the column's name and the unit of its suffix
  (:func:`server.reports.columns.unit_of`), so values read back bit for bit;
* the header comment holds the run's meta: a readable line plus the JSON in ``TX``, and each
  key as a common property (``<e name="run_id">...</e>``); the header start time is the
  run's ``started_at``;
* attachments ``profile.json``, ``bench.json`` and ``summary.json`` (embedded, compressed):
  what reproduces the run travels with its data.

Memory stays bounded for any run length: asammdf's ``append`` creates the group from the
first chunk and ``extend`` appends each further chunk to its temporary file (placed beside
the output, not in ``/tmp``, which may be RAM), and ``save`` compresses block by block
(transposed deflate: float columns compress far better column-wise).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
from asammdf import MDF, Signal
from asammdf.blocks import v4_constants as v4c

from server.reports.columns import unit_of
from server.reports.record import RunRecord

MASTER = "t_s"
MDF_VERSION = "4.10"


def write_run_mf4(record: RunRecord, path: Path) -> None:
    """Write ``record``'s samples, units and meta to ``path`` (MDF 4.10, compressed).

    Raises ValueError when ``record.columns`` has no ``t_s`` (no time master). A run without
    samples gives a valid file whose channels are empty.
    """
    columns = list(record.columns)
    if MASTER not in columns:
        raise ValueError(f"the run's data has no {MASTER} column for the time master")
    i_master = columns.index(MASTER)
    channels = [(i, name) for i, name in enumerate(columns) if i != i_master]
    path.parent.mkdir(parents=True, exist_ok=True)
    mdf = MDF(version=MDF_VERSION, temporary_folder=str(path.parent))
    try:
        group = None
        for block in record.chunks():
            if block.shape[0] == 0:
                continue
            t = np.ascontiguousarray(block[:, i_master], dtype=np.float64)
            values = [np.ascontiguousarray(block[:, i], dtype=np.float64) for i, _ in channels]
            if group is None:
                group = _append_group(mdf, t, values, [name for _, name in channels])
            else:
                mdf.extend(group, [(t, None), *((v, None) for v in values)])
        if group is None:
            empty = np.zeros(0)
            _append_group(mdf, empty, [empty for _ in channels], [name for _, name in channels])
        _describe(mdf, record)
        mdf.save(path, overwrite=True, compression=v4c.CompressionAlgorithm.TRANSPOSED_DEFLATE)
    finally:
        mdf.close()


def _append_group(mdf: MDF, t: Any, values: list[Any], names: list[str]) -> int:
    signals = []
    for name, samples in zip(names, values, strict=True):
        sig = Signal(samples=samples, timestamps=t, name=name, unit=unit_of(name))
        # names the master channel "t_s" (asammdf's default is "time"); 1 = time sync
        sig.master_metadata = (MASTER, v4c.SYNC_TYPE_TIME)
        signals.append(sig)
    group = mdf.append(signals, comment="DDTV Bench run data", common_timebase=True)
    return int(group)


def _describe(mdf: MDF, record: RunRecord) -> None:
    meta = record.meta
    mdf.header.comment = header_comment(meta)
    started = _parse_time(meta.get("started_at"))
    if started is not None:
        mdf.header.start_time = started
    for name, doc in (
        ("profile.json", record.profile),
        ("bench.json", record.bench),
        ("summary.json", record.summary),
    ):
        data = json.dumps(doc, indent=1, sort_keys=True, allow_nan=True).encode("utf-8")
        mdf.attach(data, file_name=name, comment=name[:-5], mime="application/json")


def header_comment(meta: dict[str, Any]) -> str:
    """The MDF header comment (``HDcomment`` XML) for the run's meta."""
    root = ET.Element("HDcomment")
    title = f"DDTV Bench run {meta.get('run_id', '')}: {meta.get('state', '')}"
    ET.SubElement(root, "TX").text = f"{title}\n{json.dumps(meta, sort_keys=True, default=str)}"
    common = ET.SubElement(root, "common_properties")
    for key, value in meta.items():
        text = value if isinstance(value, str) else json.dumps(value, default=str)
        ET.SubElement(common, "e", name=str(key)).text = text
    return ET.tostring(root, encoding="unicode")


def _parse_time(value: Any) -> datetime | None:
    if not isinstance(value, str) or not value:
        return None
    try:
        return datetime.fromisoformat(value)
    except ValueError:
        return None
