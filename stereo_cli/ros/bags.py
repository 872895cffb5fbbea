"""Bags opened and written through `rosbags` (the optional extra `.[ros]`), which reads and
writes ROS 1 `.bag` files and ROS 2 bags (a folder, or a lone `.db3` / `.mcap` file) without
a ROS install.  Every call into it is here, each failure of a bag turned into one BagError
line, and the output written beside its place and moved there only when it is closed."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from stereo_cli.errors import InputError
from stereo_cli.io.atomic import current_umask

INSTALL_LINE = "reading and writing bags needs the ROS extra: pip install 'stereo-disp[ros]'"
ROS2_SUFFIXES = (".db3", ".mcap")
STORAGES = ("sqlite3", "mcap")


class BagError(InputError):
    """A file that is not a bag, a damaged bag, or a bag that cannot be written."""


def rosbags_module(name: str):
    """The rosbags module `name` (rosbags.highlevel, ...); InputError with the line that
    installs it where the extra is missing."""
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError:
        raise InputError(INSTALL_LINE) from None


def bag_kind(path: Path) -> str:
    """'ros1' for a .bag file, 'ros2' for a bag folder (metadata.yaml) or a .db3 / .mcap
    file; BagError for anything else."""
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "ros2"
        raise BagError(f"{path}: a folder without metadata.yaml is not a ROS 2 bag")
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.suffix == ".bag":
        return "ros1"
    if path.suffix in ROS2_SUFFIXES:
        return "ros2"
    raise BagError(f"{path}: not a bag (a ROS 1 .bag, or a ROS 2 bag folder, .db3 or .mcap)")


def input_storage(path: Path) -> str | None:
    """The ROS 2 storage ('sqlite3' or 'mcap') a bag is in; None for a ROS 1 bag."""
    if path.is_dir():
        files = {p.suffix for p in path.iterdir()}
        return "mcap" if ".mcap" in files else "sqlite3"
    return {".mcap": "mcap", ".db3": "sqlite3"}.get(path.suffix)


def damaged(path: Path, error: Exception) -> BagError:
    """The one line of a bag rosbags could not read."""
    detail = str(error).splitlines()[0] if str(error) else type(error).__name__
    return BagError(f"{path}: not a readable bag ({detail})")


def open_reader(path: Path):
    """An open rosbags AnyReader of the bag at `path` (its own message definitions, else
    ROS 2 Humble's); BagError for one that is not a bag or is damaged."""
    bag_kind(path)
    highlevel = rosbags_module("rosbags.highlevel")
    typesys = rosbags_module("rosbags.typesys")
    try:
        reader = highlevel.AnyReader(
            [path], default_typestore=typesys.get_typestore(typesys.Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as error:  # rosbags' own, sqlite3's, struct's: any damage to the file
        raise damaged(path, error) from None
    return reader


def read_messages(reader, path: Path, connections, start_ns=None, stop_ns=None):
    """(connection, bag time ns, raw bytes) of `connections` in bag time order; BagError
    where the bag is damaged part-way."""
    messages = reader.messages(connections=connections, start=start_ns, stop=stop_ns)
    while True:
        try:
            item = next(messages)
        except StopIteration:
            return
        except Exception as error:  # a damaged chunk, cut file or bad index
            raise damaged(path, error) from None
        yield item


def decoded(reader, path: Path, raw: bytes, msgtype: str):
    """A message of the bag, deserialised; BagError for bytes that do not decode."""
    try:
        return reader.deserialize(raw, msgtype)
    except Exception as error:
        raise damaged(path, error) from None


def check_output(output: Path, overwrite: bool, storage: str | None) -> None:
    """BagError now, before anything runs, for an output that exists (without `overwrite`),
    a storage for a ROS 1 bag, or a folder to write in that is missing."""
    if output.exists() and not overwrite:
        raise BagError(f"{output} exists: give --overwrite to replace it")
    if output.suffix == ".bag" and storage:
        raise BagError("--storage chooses a ROS 2 bag's storage: a .bag output is ROS 1")
    if not output.parent.is_dir():
        raise BagError(f"{output.parent}: no such folder to write {output.name} in")


class BagWriter:
    """Messages into a new bag at `output`: ROS 1 where it ends in .bag, else a ROS 2 bag
    folder in `storage`.  It is written in a temporary folder beside `output` and moved there
    by finish(); abandon() leaves nothing."""

    def __init__(self, output, storage: str = "sqlite3", overwrite: bool = False):
        output = Path(output)
        self.output, self.overwrite = output, overwrite
        self.ros1 = output.suffix == ".bag"
        self.typesys = rosbags_module("rosbags.typesys")
        self.typestore = self.typesys.get_typestore(
            self.typesys.Stores.ROS1_NOETIC if self.ros1 else self.typesys.Stores.ROS2_HUMBLE)
        self.staging = Path(tempfile.mkdtemp(prefix=f".{output.name}.", dir=output.parent))
        self.path = self.staging / output.name
        try:
            if self.ros1:
                self.writer = rosbags_module("rosbags.rosbag1").Writer(self.path)
            else:
                rosbag2 = rosbags_module("rosbags.rosbag2")
                plugin = rosbag2.StoragePlugin.MCAP if storage == "mcap" else \
                    rosbag2.StoragePlugin.SQLITE3
                self.writer = rosbag2.Writer(self.path, version=8, storage_plugin=plugin)
            self.writer.open()
        except BaseException:
            shutil.rmtree(self.staging, ignore_errors=True)
            raise
        self.connections: dict[str, object] = {}

    def connection(self, topic: str, msgtype: str, msgdef=None, digest=None):
        """The connection of `topic` (added on first use): our messages' definitions from
        the output's type store, a copied topic's from its bag (`msgdef`, `digest`)."""
        if topic not in self.connections:
            if msgdef is None:
                self.connections[topic] = self.writer.add_connection(
                    topic, msgtype, typestore=self.typestore)
            elif self.ros1:
                self.connections[topic] = self.writer.add_connection(
                    topic, msgtype, msgdef=msgdef, md5sum=digest)
            else:
                self.connections[topic] = self.writer.add_connection(
                    topic, msgtype, msgdef=msgdef, rihs01=digest)
        return self.connections[topic]

    def write(self, topic: str, time_ns: int, message) -> None:
        """One of our messages (made from the output type store's classes) on `topic`."""
        msgtype = message.__msgtype__
        connection = self.connection(topic, msgtype)
        data = self.typestore.serialize_ros1(message, msgtype) if self.ros1 else \
            self.typestore.serialize_cdr(message, msgtype)
        self.writer.write(connection, time_ns, data)

    def write_raw(self, topic: str, msgtype: str, time_ns: int, data, msgdef: str,
                  digest: str) -> None:
        """A message copied as it was serialised, under its own definition."""
        self.writer.write(self.connection(topic, msgtype, msgdef, digest), time_ns, data)

    def finish(self) -> None:
        """Close the bag (valid, with every message written) and move it to `output`."""
        self.writer.close()
        mode = 0o666 if self.ros1 else 0o777
        os.chmod(self.path, mode & ~current_umask())
        if self.output.exists() and self.overwrite:
            remove(self.output)
        os.replace(self.path, self.output)
        shutil.rmtree(self.staging, ignore_errors=True)

    def abandon(self) -> None:
        """Leave no bag: the temporary one removed."""
        try:
            self.writer.close()
        except Exception:  # the error that abandons it may have left it unclosable
            pass
        shutil.rmtree(self.staging, ignore_errors=True)


def remove(path: Path) -> None:
    """A file or a folder, gone."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()
