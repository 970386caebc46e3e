"""A run's separation measured from its ``flight.tlog`` alone: an outsider's measure, from what
the vehicles said (GLOBAL_POSITION_INT), not from the mission's own observations.

Every vehicle's GLOBAL_POSITION_INT (lat, lon, alt MSL, relative_alt) is put on the local
tangent plane at the first position heard (NED metres; 3-D distances do not depend on the
choice at these scales) and sampled on a common grid (``sample_hz``, on the tlog's clock): at
each instant a vehicle is where its last report put it, if that report is at most ``stale_s``
old. Vehicles count while more than ``AIRBORNE_ALT_M`` above their home (``relative_alt``).
The figures are then ``formation.separation``'s: the minimum pairwise 3-D distance, the
closest pair, the time each pair spent inside the radius.

    python -m gcs.shell.tlog_separation logs/line100/flight.tlog --radius 2.0
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import sys

import numpy as np

from formation.geodesy import LocalTangentPlane
from formation.separation import AIRBORNE_ALT_M, SeparationMonitor, SeparationReport
from gcs.shell.tlog import read_tlog
from mavwire.header import HEADER_LEN_V1, HEADER_LEN_V2, MAGIC_V2, message_id, source_system

GLOBAL_POSITION_INT_ID = 33
GCS_SYSID = 255
_GPI = struct.Struct("<Iiiii")  # time_boot_ms, lat, lon (1e-7 deg), alt, relative_alt (mm)

__all__ = ["positions_from_tlog", "separation_from_tlog"]


def positions_from_tlog(path: str | os.PathLike[str]) -> dict[int, np.ndarray]:
    """Per vehicle sysid: rows (tlog time s, n m, e m, d m, relative_alt m), in file order."""
    raw: dict[int, list[tuple[float, int, int, int, int]]] = {}
    for t, frame in read_tlog(path):
        if message_id(frame) != GLOBAL_POSITION_INT_ID:
            continue
        sysid = source_system(frame)
        if sysid == GCS_SYSID:
            continue
        start = HEADER_LEN_V2 if frame[0] == MAGIC_V2 else HEADER_LEN_V1
        payload = frame[start:start + frame[1]].ljust(_GPI.size, b"\0")  # MAVLink 2 trims trailing zeros
        _, lat, lon, alt, rel = _GPI.unpack_from(payload)
        if lat or lon:  # 0, 0: ArduCopter's "no position yet" (gcs.mavlink.fleet.has_position), not a place
            raw.setdefault(sysid, []).append((t, lat, lon, alt, rel))
    if not raw:
        return {}
    _, lat0, lon0, alt0, _ = next(iter(raw.values()))[0]
    plane = LocalTangentPlane(lat0 * 1e-7, lon0 * 1e-7, alt0 * 1e-3)
    out = {}
    for sysid, rows in raw.items():
        out[sysid] = np.array([(t, *plane.to_ned(lat * 1e-7, lon * 1e-7, alt * 1e-3), rel * 1e-3)
                               for t, lat, lon, alt, rel in rows], dtype=float).reshape(-1, 5)
    return out


def separation_from_tlog(path: str | os.PathLike[str], radius_m: float, *, sample_hz: float = 20.0,
                         stale_s: float = 0.5) -> SeparationReport:
    """The separation figures of the run in ``path`` (times on the tlog's clock)."""
    tracks = positions_from_tlog(path)
    mon = SeparationMonitor(radius_m, max_gap_s=max(stale_s, 1.0 / sample_hz))
    if not tracks:
        return mon.report()
    t0 = min(float(a[0, 0]) for a in tracks.values())
    t1 = max(float(a[-1, 0]) for a in tracks.values())
    grid = np.arange(t0, t1 + 1e-9, 1.0 / sample_hz)
    ids = sorted(tracks)
    idx = {s: np.searchsorted(tracks[s][:, 0], grid, side="right") - 1 for s in ids}
    for k, t in enumerate(grid):
        here, pos = [], []
        for s in ids:
            i = idx[s][k]
            if i < 0:
                continue
            row = tracks[s][i]
            if t - row[0] <= stale_s and row[4] > AIRBORNE_ALT_M:
                here.append(s)
                pos.append(row[1:4])
        mon.update(float(t), here, pos)
    return mon.report()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gcs.shell.tlog_separation",
                                description="A run's separation from its flight.tlog (GLOBAL_POSITION_INT).")
    p.add_argument("tlog")
    p.add_argument("--radius", type=float, default=2.0, help="the safety radius (m, 3-D) to count time inside")
    args = p.parse_args(argv)
    try:
        rep = separation_from_tlog(args.tlog, args.radius)
    except OSError as exc:
        print(f"{p.prog}: error: {args.tlog}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(json.dumps(rep.to_json(), indent=2))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
