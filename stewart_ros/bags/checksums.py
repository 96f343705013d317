"""Chunk checksums for the MCAP files rosbags writes (see write_chunk_crcs). No ROS import.

Why a patch after writing rather than another writer: the ``mcap`` library's Writer (mcap 1.6.0)
does write chunk CRCs, but it writes an MCAP file, not a rosbag2 bag: the ``metadata.yaml``, the
``rosbag2`` metadata record and the channels' ``offered_qos_profiles`` (as rosbag2 serialises
them) would have to be written here instead of by rosbags, the file would differ from what rosbags
writes (its own header library, chunking and indexes), and ``mcap`` would become a run dependency
(it is a test dependency: the tests read every bag through it as an independent reader). rosbags'
writer leaves a chunk's ``uncompressed_crc`` 0 and has no option to fill it; filling it in place
afterwards changes four bytes per chunk and nothing else, and both rosbags and mcap check it.
"""

from __future__ import annotations

import zlib
from pathlib import Path

MCAP_MAGIC = b"\x89MCAP0\r\n"
MCAP_CHUNK, MCAP_DATA_END = 0x06, 0x0F


def write_chunk_crcs(path: Path) -> int:
    """Fill in the CRC-32 of each uncompressed chunk of an MCAP file, in place; the number filled.

    rosbags writes 0 ("no checksum") in each chunk's uncompressed_crc. rosbag2's own writer (the
    mcap C++ library) writes the checksum, and readers (rosbags, mcap) check it when it is there:
    without it, bytes damaged inside a chunk can read back as plausible messages. Layout of a chunk
    record (MCAP spec): opcode u8, length u64, then start u64, end u64, uncompressed_size u64,
    uncompressed_crc u32, compression (u32 length + bytes), records (u64 length + bytes)."""
    filled = 0
    with open(path, "r+b") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise ValueError(f"{path}: not an MCAP file")
        while True:
            start = f.tell()
            header = f.read(9)
            if len(header) < 9:
                break
            opcode, length = header[0], int.from_bytes(header[1:], "little")
            if opcode == MCAP_DATA_END:
                break
            if opcode == MCAP_CHUNK:
                body = f.read(length)
                crc = int.from_bytes(body[24:28], "little")
                compression_length = int.from_bytes(body[28:32], "little")
                compression = body[32 : 32 + compression_length]
                at = 32 + compression_length
                records_length = int.from_bytes(body[at : at + 8], "little")
                if crc == 0 and compression == b"":
                    f.seek(start + 9 + 24)
                    f.write(zlib.crc32(body[at + 8 : at + 8 + records_length]).to_bytes(4, "little"))
                    filled += 1
            f.seek(start + 9 + length)
    return filled
