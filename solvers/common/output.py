"""HDF5 output with XDMF sidecars (the run-folder layout of README.md), reusable by every solver.

particles.h5: one group per snapshot, `snap_<step>`, with datasets id [n], x [n,3], v [n,3]
(more if given) and attributes step, time; particles.xdmf lists them as a temporal collection
of point sets for ParaView/VisIt.
fields.h5: named groups of 1D profiles (a coordinate dataset plus one dataset per field);
fields.xdmf describes each group as a rectilinear line of points.
Checkpoints are plain HDF5 files of named arrays and a JSON attribute of scalars.
"""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np


class SnapshotWriter:
    """Appends particle snapshots to particles.h5 and rewrites particles.xdmf after each one."""

    def __init__(self, folder: Path, name: str = "particles"):
        self.h5 = Path(folder) / f"{name}.h5"
        self.xdmf = Path(folder) / f"{name}.xdmf"
        self.entries = []
        with h5py.File(self.h5, "w"):
            pass

    def write(self, step: int, time: float, ids, x, v, **extra) -> None:
        group = f"snap_{int(step):09d}"
        with h5py.File(self.h5, "a") as f:
            if group in f:
                del f[group]
            g = f.create_group(group)
            g.attrs["step"] = int(step)
            g.attrs["time"] = float(time)
            g.create_dataset("id", data=np.asarray(ids, np.int64))
            g.create_dataset("x", data=np.asarray(x, np.float64))
            g.create_dataset("v", data=np.asarray(v, np.float64))
            for key, arr in extra.items():
                g.create_dataset(key, data=np.asarray(arr))
        self.entries = [e for e in self.entries if e[0] != group] + [(group, float(time), len(ids), list(extra))]
        self._write_xdmf()

    def _write_xdmf(self) -> None:
        name = self.h5.name
        grids = []
        for group, time, n, extra in self.entries:
            attrs = [_attr("v", "Vector", f"{name}:/{group}/v", (n, 3)),
                     _attr("id", "Scalar", f"{name}:/{group}/id", (n,), "Int", 8)]
            grids.append(
                f'      <Grid Name="{group}" GridType="Uniform">\n'
                f'        <Time Value="{time!r}"/>\n'
                f'        <Topology TopologyType="Polyvertex" NumberOfElements="{n}"/>\n'
                f'        <Geometry GeometryType="XYZ">\n'
                f'          <DataItem Dimensions="{n} 3" NumberType="Float" Precision="8" Format="HDF">'
                f'{name}:/{group}/x</DataItem>\n        </Geometry>\n' + "".join(attrs) + "      </Grid>\n")
        self.xdmf.write_text(
            '<?xml version="1.0" ?>\n<Xdmf Version="3.0">\n  <Domain>\n'
            '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
            + "".join(grids) + "    </Grid>\n  </Domain>\n</Xdmf>\n")


def _attr(name, kind, path, shape, number="Float", precision=8):
    dims = " ".join(str(s) for s in shape)
    return (f'        <Attribute Name="{name}" AttributeType="{kind}" Center="Node">\n'
            f'          <DataItem Dimensions="{dims}" NumberType="{number}" Precision="{precision}" '
            f'Format="HDF">{path}</DataItem>\n        </Attribute>\n')


def write_fields(folder: Path, groups: dict, attrs: dict | None = None, name: str = "fields") -> Path:
    """fields.h5 + fields.xdmf from {group: (axis_name, coords [m], {field: [m]})}."""
    h5 = Path(folder) / f"{name}.h5"
    with h5py.File(h5, "w") as f:
        for key, value in (attrs or {}).items():
            f.attrs[key] = value
        for group, (axis, coords, fields) in groups.items():
            g = f.create_group(group)
            g.create_dataset(axis, data=np.asarray(coords, float))
            g.attrs["axis"] = axis
            for field, arr in fields.items():
                g.create_dataset(field, data=np.asarray(arr, float))
    blocks = []
    for group, (axis, coords, fields) in groups.items():
        m = len(coords)
        geo = (f'        <Geometry GeometryType="X_Y_Z">\n'
               f'          <DataItem Dimensions="{m}" NumberType="Float" Precision="8" Format="HDF">{h5.name}:/{group}/{axis}</DataItem>\n'
               f'          <DataItem Dimensions="{m}" NumberType="Float" Precision="8" Format="XML">{" ".join(["0"] * m)}</DataItem>\n'
               f'          <DataItem Dimensions="{m}" NumberType="Float" Precision="8" Format="XML">{" ".join(["0"] * m)}</DataItem>\n'
               f'        </Geometry>\n')
        attrs_xml = "".join(_attr(field, "Scalar", f"{h5.name}:/{group}/{field}", (m,)) for field in fields)
        blocks.append(f'      <Grid Name="{group}" GridType="Uniform">\n'
                      f'        <Topology TopologyType="Polyvertex" NumberOfElements="{m}"/>\n'
                      + geo + attrs_xml + "      </Grid>\n")
    (Path(folder) / f"{name}.xdmf").write_text(
        '<?xml version="1.0" ?>\n<Xdmf Version="3.0">\n  <Domain>\n'
        '    <Grid Name="fields" GridType="Collection">\n' + "".join(blocks)
        + "    </Grid>\n  </Domain>\n</Xdmf>\n")
    return h5


def write_group(group, values: dict) -> None:
    """A dict into an HDF5 group: scalars as attributes, arrays as datasets."""
    for key, val in values.items():
        if np.ndim(val) == 0:
            group.attrs[key] = val
        else:
            group.create_dataset(key, data=np.asarray(val))


def save_checkpoint(path: Path, arrays: dict, scalars: dict) -> None:
    """Arrays and JSON-able scalars into one HDF5 file (written to a temporary, then renamed)."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with h5py.File(tmp, "w") as f:
        for key, arr in arrays.items():
            f.create_dataset(key, data=np.asarray(arr))
        f.attrs["scalars"] = json.dumps(scalars)
    tmp.replace(path)


def load_checkpoint(path: Path):
    with h5py.File(path, "r") as f:
        arrays = {key: f[key][()] for key in f.keys()}
        scalars = json.loads(f.attrs["scalars"])
    return arrays, scalars
