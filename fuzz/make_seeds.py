#!/usr/bin/env python3
"""Derives the parser's broken seed blobs (seeds/parse/) from the two valid tiny blobs in
seeds/ (made by `mvc export`, see docs/INFERENCE.md), and writes the inference seeds
(seeds/infer/). Run from fuzz/ after regenerating the valid blobs."""
import random
import struct
import zlib

TABLE = 168  # model::format::TABLE_OFFSET


def fix_crc(b):
    b = bytearray(b)
    b[-4:] = struct.pack('<I', zlib.crc32(bytes(b[:-4])) & 0xFFFFFFFF)
    return bytes(b)


def patched(b, at, data, crc=True):
    b = bytearray(b)
    b[at:at + len(data)] = data
    return fix_crc(b) if crc else bytes(b)


for name in ['tiny-int8', 'tiny-f32']:
    b = open('seeds/%s.mvc' % name, 'rb').read()
    flip = bytearray(b)
    flip[1000] ^= 0x10
    huge = struct.pack('<I', 0xFFFFFFF0)
    out = {
        'valid': b,
        'truncated': b[:len(b) // 2],
        'header-only': b[:TABLE],
        'bad-magic': patched(b, 0, b'X', crc=False),
        'bad-version': patched(b, 4, bytes([9])),
        'bit-flip-no-crc': bytes(flip),
        'huge-count': patched(b, 8, huge),
        'huge-payload': patched(b, 16, huge),
        'huge-dims': patched(b, TABLE + 4, struct.pack('<I', 0x40000000)),
        'huge-offset': patched(b, TABLE + 12, struct.pack('<I', 0xFFFFFF00)),
        'bad-role': patched(b, TABLE + 2, bytes([200])),
        'bad-config': patched(b, 32, struct.pack('<I', 0xFFFFFFFF)),
    }
    for kind, data in out.items():
        open('seeds/parse/%s-%s' % (name, kind), 'wb').write(data)

# Inference inputs: mode byte, 32x32 RGB image, pose (quaternion, translation), depth u16.
random.seed(5)
n = 1 + 32 * 32 * 3 + 28 + 2048
for i in range(4):
    open('seeds/infer/random-%d' % i, 'wb').write(bytes(random.getrandbits(8) for _ in range(n)))
image = bytes([255] * (32 * 32 * 3))
pose = struct.pack('<7f', 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 4.0)
depth = struct.pack('<1024H', *([20000] * 1024))
open('seeds/infer/white-image-background-depth', 'wb').write(bytes([4]) + image + pose + depth)
