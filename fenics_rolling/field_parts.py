"""Field output that a hard kill cannot break: the fields in parts, tied by one XDMF index.

An HDF5 file open for writing is not consistent on disk until it is closed: a SIGKILL (a batch
queue's time limit, the out-of-memory killer) while it is open can leave the whole file
unreadable, every field written before with it. So the fields are written in parts:

- ``fields/part_0000.xdmf`` + ``.h5``, ``part_0001`` ...: one dolfinx XDMF/HDF5 pair per
  checkpoint interval, each with its own copy of the (order-2) mesh, so each part opens alone.
  A part is opened at the first field write after a checkpoint and closed (``seal``) at the
  next checkpoint; a closed part is never opened for writing again.
- ``fields.xdmf``: the index, one temporal collection per field over the closed parts (its
  heavy data ``fields/part_NNNN.h5:/...``), which ParaView opens as one time series. It is
  rewritten (temporary file, then renamed) each time a part is closed, and lists closed parts
  only: the part being written when the run is killed is not in it.

The checkpoint records the closed parts (name and output times); ``run --resume`` keeps those,
deletes every other file under ``fields/`` (the part the kill broke) and rewrites the index.
The index's time grids each name their own part's mesh: a run resumed on another number of
processes writes the mesh nodes in another order.

The index is plain XML: only ``FieldParts`` imports dolfinx (through ``compat``, when it
writes), so ``run_folder``, which imports no dolfinx, may use the rest.
"""

from __future__ import annotations

import copy
import os
import pathlib
import xml.etree.ElementTree as ET

DIRECTORY = "fields"
INDEX = "fields.xdmf"
#: The XInclude element of a part's mesh reference: dolfinx 0.5.2 writes the namespace as
#: http://, 0.9 as https:// (both are replaced by the mesh itself in the index).
_XI = {"{http://www.w3.org/2001/XInclude}include", "{https://www.w3.org/2001/XInclude}include"}
_HEADER = '<?xml version="1.0"?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n'


class PartError(ValueError):
    """A part the checkpoint holds is missing or unreadable."""


def part_name(index: int) -> str:
    return f"part_{index:04d}"


def _part_grids(folder: pathlib.Path, name: str):
    """(mesh grid, {field name: [time grids]}) of one closed part, its heavy-data paths made
    relative to the run folder and its xi:include of the mesh replaced by the mesh itself."""
    path = folder / DIRECTORY / f"{name}.xdmf"
    try:
        domain = ET.parse(path).getroot().find("Domain")
    except (OSError, ET.ParseError) as err:
        raise PartError(f"cannot read {path}: {err}") from None
    grids = list(domain) if domain is not None else []
    meshes = [g for g in grids if g.get("GridType") == "Uniform"]
    if not meshes:
        raise PartError(f"{path} holds no mesh")
    mesh = copy.deepcopy(meshes[0])
    for item in mesh.iter("DataItem"):
        item.text = f"{DIRECTORY}/{item.text.strip()}"
    shape = [child for child in mesh if child.tag in ("Topology", "Geometry")]
    fields = {}
    for collection in grids:
        if collection.get("CollectionType") != "Temporal":
            continue
        steps = fields.setdefault(collection.get("Name"), [])
        for grid in collection.findall("Grid"):
            grid = copy.deepcopy(grid)
            for item in grid.iter("DataItem"):
                item.text = f"{DIRECTORY}/{item.text.strip()}"
            for i, child in enumerate(list(grid)):
                if child.tag in _XI:
                    grid.remove(child)
                    for j, element in enumerate(shape):
                        grid.insert(i + j, copy.deepcopy(element))
            steps.append(grid)
    return mesh, fields


def index_xml(folder: pathlib.Path, parts, cache: dict | None = None) -> str:
    """The text of fields.xdmf over the closed ``parts`` ({"name", "times"} each, in order);
    ``cache``: the parts' grids read before, by name (a closed part does not change)."""
    cache = {} if cache is None else cache
    root = ET.Element("Xdmf", Version="3.0")
    domain = ET.SubElement(root, "Domain")
    collections: dict[str, ET.Element] = {}
    for i, part in enumerate(parts):
        if part["name"] not in cache:
            cache[part["name"]] = _part_grids(folder, part["name"])
        mesh, fields = cache[part["name"]]
        if i == 0:
            domain.append(mesh)
        for name, steps in fields.items():
            if name not in collections:
                collections[name] = ET.SubElement(domain, "Grid", Name=name, GridType="Collection",
                                                  CollectionType="Temporal")
            collections[name].extend(steps)
    ET.indent(root, space="  ")
    return _HEADER + ET.tostring(root, encoding="unicode") + "\n"


def write_index(folder: pathlib.Path, parts, cache: dict | None = None) -> None:
    """Rewrite fields.xdmf (one process): a temporary file renamed; no index without parts.
    An OSError (a full disk) leaves the previous index and no temporary file."""
    target, tmp = folder / INDEX, folder / (INDEX + ".tmp")
    if not parts:
        target.unlink(missing_ok=True)
        return
    try:
        tmp.write_text(index_xml(folder, parts, cache))
        tmp.replace(target)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def check(folder: pathlib.Path, parts) -> None:
    """``PartError`` unless every part of ``parts`` is there and readable."""
    for part in parts:
        _part_grids(folder, part["name"])
        if not (folder / DIRECTORY / f"{part['name']}.h5").is_file():
            raise PartError(f"{folder / DIRECTORY / part['name']}.h5 is missing")


def strays(folder: pathlib.Path, parts) -> list[pathlib.Path]:
    """The files under fields/ that are not of ``parts``, and a left-over index .tmp."""
    kept = {f"{p['name']}{ext}" for p in parts for ext in (".xdmf", ".h5")}
    where = folder / DIRECTORY
    found = sorted(f for f in where.iterdir() if f.name not in kept) if where.is_dir() else []
    return found + [f for f in (folder / (INDEX + ".tmp"),) if f.exists()]


class FieldParts:
    """Writes a run's fields in parts (see the module docstring). ``parts``: the closed parts
    to continue after (a resumed run's, from its checkpoint). Collective, like XDMF writes."""

    def __init__(self, folder: pathlib.Path, comm, msh, parts=()):
        self.folder, self.comm, self.msh = pathlib.Path(folder), comm, msh
        self.parts = [dict(p) for p in parts]
        self._xdmf = None
        self._times: list[float] = []
        self._grids: dict = {}
        if comm.rank == 0:
            (self.folder / DIRECTORY).mkdir(exist_ok=True)
        comm.barrier()

    @property
    def open_part(self) -> str:
        return part_name(len(self.parts))

    def write(self, t: float, functions) -> None:
        """Write the functions at time t into the open part (opened, with the mesh, first)."""
        from fenics_rolling import compat

        if self._xdmf is None:
            path = self.folder / DIRECTORY / f"{self.open_part}.xdmf"
            compat.silence_hdf5_errors()          # a full disk is one line, not a stack
            self._xdmf = compat.open_xdmf(self.comm, str(path), "w")
            self._xdmf.write_mesh(self.msh)
        for f in functions:
            self._xdmf.write_function(f, t)
        self._times.append(float(t))

    def seal(self) -> None:
        """Close the open part, if any, and list it in the index (collective)."""
        if self._xdmf is None:
            return
        self._xdmf.close()          # if this fails (a full disk), ``abandon`` has it still
        self._xdmf = None
        self.parts.append({"name": self.open_part, "times": self._times})
        self._times = []
        if self.comm.rank == 0:
            write_index(self.folder, self.parts, self._grids)

    def abandon(self) -> None:
        """After a failed write (a full disk): close the open part and delete it. Its fields
        are after the last checkpoint (a resume drops them) and its HDF5 write failed; deleted,
        it frees the space for run.json to say what happened."""
        if self._xdmf is None:
            return
        from fenics_rolling import compat

        xdmf, self._xdmf, self._times = self._xdmf, None, []
        h5 = self.folder / DIRECTORY / f"{self.open_part}.h5"
        if not compat.close_or_keep_xdmf(xdmf) and self.comm.rank == 0 and h5.exists():
            os.truncate(h5, 0)        # its blocks go at once, though the file stays open
        if self.comm.rank == 0:
            for ext in (".xdmf", ".h5"):
                (self.folder / DIRECTORY / f"{self.open_part}{ext}").unlink(missing_ok=True)


def field_times(folder: os.PathLike) -> list[float]:
    """The output times of fields.xdmf's first field, in order (for tests and readers)."""
    root = ET.parse(pathlib.Path(folder) / INDEX).getroot()
    for grid in root.find("Domain"):
        if grid.get("CollectionType") == "Temporal":
            return [float(g.find("Time").get("Value")) for g in grid.findall("Grid")]
    return []
