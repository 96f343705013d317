"""Writing a new bag (rosbags' Writer, MCAP storage, the metadata of rosbag2 Jazzy) and closing it:
complete with chunk checksums, or moved aside, never a half-written bag under the name asked for.
No ROS import: the recorder (stewart_ros.ros.bag_recorder) gives it the messages.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from stewart_ros.bags.checksums import write_chunk_crcs
from stewart_ros.bags.store import BagError, BagFailure

BAG_VERSION = 9  # rosbag2 Jazzy's metadata version
ROS_DISTRO = "jazzy"  # the message set of the bags (the PyPI wheels are Jazzy's)


def open_bag(out: Path, custom_data: dict[str, str]):
    """A rosbags Writer of a new bag directory ``out`` (MCAP, version BAG_VERSION), open, with
    ``custom_data`` in its metadata; BagError when it cannot be created."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    writer = Writer(out, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    for key, value in custom_data.items():
        writer.set_custom_data(key, value)
    try:
        writer.open()
    except Exception as error:
        raise BagError(f"{out}: cannot create the bag: {error}") from None
    return writer


def close_bag(out: Path, writer, total: int, failure) -> bool:
    """Close the bag ``writer`` writes at ``out`` after ``total`` messages, ``failure`` being what
    stopped the recording (None after a clean stop); True when it is complete and readable at
    ``out``. A failure before the first message leaves no bag; a bag that cannot be closed is moved
    to ``OUT.incomplete`` (BagFailure says so)."""
    if writer is None:
        if out.exists() and failure is not None:
            shutil.rmtree(out, ignore_errors=True)
        return False
    if failure is not None and not isinstance(failure, KeyboardInterrupt) and total == 0:
        writer.abort()
        shutil.rmtree(out, ignore_errors=True)  # a failure before the first message: no bag at all
        return False
    try:
        writer.close()
        for mcap in out.glob("*.mcap"):
            write_chunk_crcs(mcap)
        _name_the_distro(out / "metadata.yaml")
        return True
    except Exception as error:
        writer.abort()
        incomplete = out.with_name(out.name + ".incomplete")
        try:
            os.replace(out, incomplete)
            where = f"the partial data is in {incomplete}"
        except OSError:
            where = f"the partial data is in {out}, which is not a complete bag"
        raise BagFailure(f"{out}: the bag could not be closed ({error}); {where}") from None


def _name_the_distro(metadata: Path) -> None:
    """metadata.yaml's ros_distro as rosbag2 writes it, the distribution of the messages: rosbags
    writes its own name there (ros2 bag info and stewart-ros bag info print it)."""
    text = metadata.read_text()
    named = text.replace("\n  ros_distro: rosbags\n", f"\n  ros_distro: {ROS_DISTRO}\n", 1)
    if named != text:
        temporary = metadata.with_name(metadata.name + ".tmp")
        temporary.write_text(named)
        os.replace(temporary, metadata)
