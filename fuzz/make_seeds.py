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

# The file readers of mvc-train (seeds/<target>/): small valid files and hostile headers.
import json
import os


def write_seeds(target, seeds):
    os.makedirs('seeds/%s' % target, exist_ok=True)
    for kind, data in seeds.items():
        if isinstance(data, str):
            data = data.encode()
        open('seeds/%s/%s' % (target, kind), 'wb').write(data)


TETRA = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
FACES = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
vs = ''.join('%g %g %g\n' % v for v in TETRA)
write_seeds('off', {
    'tetra': 'OFF\n4 4 6\n' + vs + ''.join('3 %d %d %d\n' % f for f in FACES),
    'quad-colour': 'COFF\n# comment\n4 1 0\n' + vs.replace('\n', ' 255 0 0 255\n') + '4 0 1 2 3\n',
    'huge-count': 'OFF\n3000000000 1 0\n0 0 0\n',
})
ply_head = 'ply\nformat %s 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n'
write_seeds('ply', {
    'ascii': ply_head % 'ascii' + vs + ''.join('3 %d %d %d\n' % f for f in FACES),
    'binary-le': (ply_head % 'binary_little_endian').encode() + b''.join(struct.pack('<3f', *v) for v in TETRA) + b''.join(struct.pack('<B3i', 3, *f) for f in FACES),
    'binary-be': (ply_head % 'binary_big_endian').encode() + b''.join(struct.pack('>3f', *v) for v in TETRA) + b''.join(struct.pack('>B3i', 3, *f) for f in FACES),
    'huge-count': (ply_head % 'ascii').replace('vertex 4', 'vertex 3000000000'),
})
def facet(f):
    return 'facet normal 0 0 1\n outer loop\n' + ''.join('  vertex %g %g %g\n' % TETRA[i] for i in f) + ' endloop\nendfacet\n'
write_seeds('stl', {
    'ascii': 'solid t\n' + ''.join(facet(f) for f in FACES) + 'endsolid t\n',
    'binary': b'\0' * 80 + struct.pack('<I', 4) + b''.join(struct.pack('<12fH', 0, 0, 1, *[c for i in f for c in TETRA[i]], 0) for f in FACES),
    'huge-count': b'\0' * 80 + struct.pack('<I', 0xFFFFFFFF) + b'\0' * 50,
})
write_seeds('obj', {
    'tetra': 'o t\n' + ''.join('v %g %g %g\n' % v for v in TETRA) + ''.join('f %d %d %d\n' % tuple(i + 1 for i in f) for f in FACES),
    'full': 'mtllib t.mtl\ng a\n' + ''.join('v %g %g %g\n' % v for v in TETRA) + 'vt 0 0\nvt 1 0\nvn 0 0 1\nusemtl m\nf 1/1/1 2/2/1 3/1/1\ng b\nf -4/-2/-1 -3/-1/-1 -1/-2/-1 -2/-1/-1\nl 1 2\np 3\n',
    'overflow-normal': ''.join('v %g %g %g\n' % v for v in TETRA) + 'vn 0 0 1\nf 1//7000000000000000000 2//1 3//1\n',
    'overflow-relative': ''.join('v %g %g %g\n' % v for v in TETRA) + 'vt 0 0\nf 1/-5 2/1 3/1\n',
})


def npy(descr, shape, payload, fortran=False):
    h = "{'descr': '%s', 'fortran_order': %s, 'shape': (%s), }" % (descr, 'True' if fortran else 'False', ''.join('%d,' % d for d in shape))
    h += ' ' * (63 - (len(h) + 10) % 64) + '\n'
    return b'\x93NUMPY\x01\x00' + struct.pack('<H', len(h)) + h.encode() + payload


write_seeds('npy', {
    'f4': npy('<f4', (2, 3), struct.pack('<6f', *range(6))),
    'f8': npy('<f8', (2, 2, 2), struct.pack('<8d', *range(8))),
    'u1': npy('|u1', (4,), bytes([0, 1, 2, 255])),
    'b1': npy('|b1', (2, 2), bytes([0, 1, 1, 0])),
    'i8': npy('<i8', (2,), struct.pack('<2q', -1, 2 ** 40)),
    'u2-be': npy('>u2', (3,), struct.pack('>3H', 1, 2, 3)),
    'fortran': npy('<f4', (2, 2), struct.pack('<4f', 1, 2, 3, 4), fortran=True),
    'huge-shape': npy('<f4', (4294967296, 4294967296), b'\0' * 16),
    'scalar': npy('<f4', (), struct.pack('<f', 1.5)),
})

K = {'fu': 4.0, 'fv': 4.0, 'u0': 2.0, 'v0': 2.0, 'width': 4, 'height': 4}
write_seeds('camera', {
    'azimuth': json.dumps({'intrinsics': K, 'pose': {'azimuth_deg': 30.0, 'elevation_deg': 10.0, 'translation': [0, 0, 4]}}),
    'quaternion': json.dumps({'intrinsics': K, 'pose': {'quaternion': [0.9, 0.1, 0.2, 0.3]}}),
    'intrinsics-only': json.dumps({'intrinsics': K}),
    'poses': json.dumps({'poses': [{'azimuth_deg': 1.0, 'elevation_deg': 2.0}, {'quaternion': [1, 0, 0, 0], 'translation': [0, 0, 3]}]}),
    'negative-focal': json.dumps({'intrinsics': dict(K, fu=-4.0)}),
})


def png(width, height, colour, bits, pixels):
    """A PNG of `pixels` (a flat list of samples), colour type 0 (grey) or 2 (RGB)."""
    channels = {0: 1, 2: 3}[colour]
    fmt = '>%dH' if bits == 16 else '%dB'
    row = width * channels
    raw = b''.join(b'\0' + struct.pack(fmt % row, *pixels[y * row:(y + 1) * row]) for y in range(height))

    def chunk(kind, body):
        return struct.pack('>I', len(body)) + kind + body + struct.pack('>I', zlib.crc32(kind + body) & 0xFFFFFFFF)
    return (b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', width, height, bits, colour, 0, 0, 0))
            + chunk(b'IDAT', zlib.compress(raw)) + chunk(b'IEND', b''))


def pack(files):
    """The dataset target's input: each of its ten files as a u16 length and the bytes."""
    order = ['dataset.json', 'a/truth/poses.json', 'a/rgb_0.png', 'a/camera_0.json', 'a/mask_0.png',
             'a/depth_0.png', 'a/depth_0.npy', 'a/voxels.npy', 'a/rgb_1.png', 'a/mask_1.npy']
    out = b''
    for name in order:
        body = files.get(name, b'')
        body = body.encode() if isinstance(body, str) else body
        out += struct.pack('<H', len(body)) + body
    return out


meta = {'format': 'mvc-dataset', 'version': 1, 'source': 'synth', 'category': 'car', 'rgb_size': 4,
        'intrinsics': K, 'grid_size': 2, 'depth_png_scale': 1000.0, 'background_depth': 20.0,
        'splits': {'train': ['a'], 'val': [], 'test': []}}
one_view = {
    'dataset.json': json.dumps(meta),
    'a/truth/poses.json': json.dumps({'poses': [{'azimuth_deg': 30.0, 'elevation_deg': 10.0}]}),
    'a/rgb_0.png': png(4, 4, 2, 8, [(i * 37) % 256 for i in range(48)]),
    'a/camera_0.json': json.dumps({'intrinsics': K}),
    'a/mask_0.png': png(4, 4, 0, 8, [0, 255] * 8),
    'a/depth_0.png': png(4, 4, 0, 16, [20000, 3500] * 8),
    'a/voxels.npy': npy('<f4', (2, 2, 2), struct.pack('<8f', 1, 0, 0, 1, 0, 1, 1, 0)),
}
two_views = dict(one_view)
del two_views['a/depth_0.png']
two_views.update({
    'a/depth_0.npy': npy('<f4', (4, 4), struct.pack('<16f', *[3.5] * 16)),
    'a/rgb_1.png': png(4, 4, 2, 8, [200] * 48),
    'a/mask_1.npy': npy('<f4', (4, 4), struct.pack('<16f', *[1.0] * 16)),
    'a/truth/poses.json': json.dumps({'poses': [{'azimuth_deg': 30.0, 'elevation_deg': 10.0}, {'quaternion': [1, 0, 0, 0]}]}),
})
photos = {k: v for k, v in one_view.items() if k in ('a/rgb_0.png', 'a/mask_0.png')}
photos['dataset.json'] = json.dumps(dict(meta, source='photos', depth_png_scale=500.0))
write_seeds('dataset', {
    'one-view': pack(one_view),
    'two-views-npy': pack(two_views),
    'photos': pack(photos),
    'bad-name': pack(dict(one_view, **{'dataset.json': json.dumps(dict(meta, splits={'train': ['../a'], 'val': [], 'test': []}))})),
})

# The consistency target: header (g, w, h, samples, mode, 3 spare), camera, depth range,
# background, refine step, pose, then occupancy and observation (see its docs).
random.seed(7)
cons = {}
for mode in range(8):
    g, w, h, n = 4, 4, 4, 8
    head = bytes([g, w, h, n, mode * 2 + (mode & 1), 0, 0, 0])
    head += struct.pack('<9f', 4.0, 4.0, 2.0, 2.0, 2.0, 6.0, 20.0, 0.2, 0.05)
    head += struct.pack('<7f', 0.96, 0.1, 0.2, 0.1, 0.0, 0.0, 4.0)
    occ = bytes(random.getrandbits(8) for _ in range(g ** 3))
    obs = b''.join(struct.pack('<H', random.choice([3500, 4200, 20000])) for _ in range(w * h))
    cons['mode-%d' % mode] = head + occ + obs
write_seeds('consistency', cons)
