"""The shape and pose networks of mvc in PyTorch, with the Rust trainer's tensor names.

One file, no dependency beyond torch (and Python's standard library). `MvcNets(config)` holds
`shape` (64x64 RGB -> 32^3 occupancy) and `pose` (64x64 RGB -> K azimuth/elevation
hypotheses with probabilities, and a translation when `predict_translation`); its
`state_dict()` has exactly the names `mvc train` writes to `weights.safetensors`
(`shape.encoder.0.conv.weight`, `pose.azimuth.bias`, ...), plus PyTorch's BatchNorm
`num_batches_tracked` counters, which `mvc import` skips. So:

    nets = MvcNets(SMALL)                       # or PAPER; train it as you like
    save_safetensors("nets.safetensors", nets.state_dict())
    # mvc import --weights nets.safetensors --config small --data DATA --out runs/imported
    # mvc export --run runs/imported --format int8 --out model.mvc   (mvc-infer runs it)

and the other way, `nets.load_state_dict(load_safetensors("runs/car/weights.safetensors"))`.

The layer list mirrors `mvc-infer/src/arch.rs` (the definition the Rust side checks every
file against), the pose decode `mvc-infer/src/pose_head.rs`, the input `pixel / 255`
(`mvc_infer::model::PIXEL_MAX`); `docs/TRAINING.md` ("Training in PyTorch") has the rest.

    python python/mvc_nets.py fixture python/fixture   # the Rust test's fixture (made once)
    python python/mvc_nets.py check WEIGHTS.safetensors [--config small]
"""

import argparse
import json
import math
import struct
import sys
import zlib

import torch
from torch import nn

# The network sizes of `mvc_infer::arch::NetConfig` (PAPER, SMALL, TINY).
PAPER = dict(
    image_size=64,
    encoder_channels=(8, 16, 32, 64, 128),
    feature_sizes=(100, 100),
    decoder_channels=(128, 64, 32, 16, 8),
    hypotheses=8,
    elevation_min=math.radians(-20.0),
    elevation_range=math.radians(60.0),
    predict_translation=False,
)
SMALL = dict(
    PAPER,
    encoder_channels=(4, 8, 8, 16, 16),
    feature_sizes=(32, 32),
    decoder_channels=(16, 8, 8, 4, 4),
    hypotheses=4,
)
TINY = dict(
    PAPER,
    image_size=32,
    encoder_channels=(2, 2, 2, 2, 2),
    feature_sizes=(4, 4),
    decoder_channels=(2, 2, 2, 2, 2),
    hypotheses=2,
)
CONFIGS = {"paper": PAPER, "small": SMALL, "tiny": TINY}

LEAKY_SLOPE = 0.2  # arch::LEAKY_SLOPE
DECODER_START = 2  # arch::DECODER_START: the decoder's first volume is 2^3
TRANSLATION_RANGE = 0.25  # arch::TRANSLATION_RANGE
DEFAULT_DISTANCE = 4.0  # geometry::DEFAULT_DISTANCE
PIXEL_MAX = 255.0  # model::PIXEL_MAX: network inputs are pixel / 255


class Block(nn.Module):
    """One layer with parameters: an operation named `conv`, `fc` or `deconv`, then an optional
    BatchNorm `bn` (PyTorch's defaults: momentum 0.1, eps 1e-5, as the Rust trainer)."""

    def __init__(self, op_name, op, bn):
        super().__init__()
        self.op_name = op_name
        setattr(self, op_name, op)
        self.bn = bn

    def forward(self, x):
        x = getattr(self, self.op_name)(x)
        return x if self.bn is None else self.bn(x)


def conv_block(cin, cout):
    return Block("conv", nn.Conv2d(cin, cout, 3, padding=1), nn.BatchNorm2d(cout))


def fc_block(inputs, outputs, bn=True):
    return Block("fc", nn.Linear(inputs, outputs), nn.BatchNorm1d(outputs) if bn else None)


class Encoder(nn.Module):
    """5 x [conv 3x3 pad 1, BatchNorm, LeakyReLU 0.2, maxpool 2], flatten (C, H, W), 2 x [dense,
    BatchNorm, LeakyReLU 0.2]: `encoder.0` .. `encoder.6`."""

    def __init__(self, c):
        super().__init__()
        blocks, cin = [], 3
        for cout in c["encoder_channels"]:
            blocks.append(conv_block(cin, cout))
            cin = cout
        side = c["image_size"] >> len(c["encoder_channels"])
        inputs = cin * side * side
        for outputs in c["feature_sizes"]:
            blocks.append(fc_block(inputs, outputs))
            inputs = outputs
        self.encoder = nn.ModuleList(blocks)
        self.convs = len(c["encoder_channels"])

    def features(self, x):
        for i, block in enumerate(self.encoder):
            if i == self.convs:
                x = x.flatten(1)
            x = nn.functional.leaky_relu(block(x), LEAKY_SLOPE)
            if i < self.convs:
                x = nn.functional.max_pool2d(x, 2)
        return x


class ShapeNet(Encoder):
    """The shape network: the encoder, a dense layer to a (C, 2, 2, 2) volume (BatchNorm, ReLU),
    4 x [transposed conv3d 4x4x4 stride 2 pad 1, BatchNorm, ReLU], conv3d 3x3x3 pad 1 to one
    channel, (tanh + 1) / 2: `(N, 3, S, S)` in [0, 1] -> `(N, 32, 32, 32)` occupancy indexed
    [z][y][x]."""

    def __init__(self, c):
        super().__init__(c)
        d = c["decoder_channels"]
        blocks = [fc_block(c["feature_sizes"][-1], d[0] * DECODER_START**3)]
        for cin, cout in zip(d[:-1], d[1:]):
            blocks.append(
                Block("deconv", nn.ConvTranspose3d(cin, cout, 4, 2, 1), nn.BatchNorm3d(cout))
            )
        blocks.append(Block("conv", nn.Conv3d(d[-1], 1, 3, padding=1), None))
        self.decoder = nn.ModuleList(blocks)
        self.start = d[0]

    def forward(self, images):
        x = self.features(images)
        x = torch.relu(self.decoder[0](x))
        x = x.view(-1, self.start, DECODER_START, DECODER_START, DECODER_START)
        for block in self.decoder[1:-1]:
            x = torch.relu(block(x))
        x = self.decoder[-1](x)
        return (torch.tanh(x[:, 0]) + 1.0) / 2.0


class PoseNet(Encoder):
    """The pose network: the encoder, then dense heads `azimuth`, `elevation`, `logits` (K each)
    and, with `predict_translation`, `translation` (3)."""

    def __init__(self, c):
        super().__init__(c)
        f, k = c["feature_sizes"][-1], c["hypotheses"]
        self.azimuth = nn.Linear(f, k)
        self.elevation = nn.Linear(f, k)
        self.logits = nn.Linear(f, k)
        self.translation = nn.Linear(f, 3) if c["predict_translation"] else None
        self.c = c

    def forward(self, images):
        """Azimuths and elevations (radians, `(N, K)`), probabilities `(N, K)`, logits and the
        translation `(N, 3)`, decoded as `mvc_infer::pose_head`."""
        feature = self.features(images)
        k = self.c["hypotheses"]
        offsets = 2.0 * math.pi * torch.arange(k, dtype=feature.dtype) / k
        azimuth = 2.0 * math.pi * torch.sigmoid(self.azimuth(feature)) + offsets
        elevation = self.c["elevation_min"] + self.c["elevation_range"] * torch.sigmoid(
            self.elevation(feature)
        )
        logits = self.logits(feature)
        base = torch.tensor([0.0, 0.0, DEFAULT_DISTANCE], dtype=feature.dtype)
        if self.translation is None:
            translation = base.expand(feature.shape[0], 3)
        else:
            translation = base + TRANSLATION_RANGE * torch.tanh(self.translation(feature))
        return dict(
            azimuth=azimuth,
            elevation=elevation,
            probabilities=torch.softmax(logits, dim=1),
            logits=logits,
            translation=translation,
        )


class MvcNets(nn.Module):
    """Both networks under the prefixes `shape.` and `pose.`, as `weights.safetensors`."""

    def __init__(self, config):
        super().__init__()
        self.shape = ShapeNet(config)
        self.pose = PoseNet(config)


def images_to_input(rgb):
    """`(N, H, W, 3)` uint8 RGB to the networks' `(N, 3, H, W)` float input, `pixel / 255`."""
    return rgb.permute(0, 3, 1, 2).float() / PIXEL_MAX


# safetensors, read and written with the standard library: an 8-byte little-endian header
# length, a JSON header (per tensor: dtype, shape, byte offsets; "__metadata__": strings),
# then the tensors' bytes, little-endian, C order.
DTYPES = {
    torch.float32: ("F32", "<f"),
    torch.float64: ("F64", "<d"),
    torch.int64: ("I64", "<q"),
    torch.uint8: ("U8", "<B"),
}


def save_safetensors(path, tensors, metadata=None):
    """Writes a dict of name -> tensor (float32, float64, int64 or uint8) as safetensors."""
    header, blobs, offset = {}, [], 0
    for name in sorted(tensors):
        t = tensors[name].detach().contiguous().cpu()
        code, fmt = DTYPES[t.dtype]
        data = struct.pack("<%d%s" % (t.numel(), fmt[1]), *t.flatten().tolist())
        header[name] = dict(dtype=code, shape=list(t.shape), data_offsets=[offset, offset + len(data)])
        blobs.append(data)
        offset += len(data)
    if metadata:
        header["__metadata__"] = {k: str(v) for k, v in metadata.items()}
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + b"".join(blobs))


def load_safetensors(path):
    """Reads a safetensors file into a dict of name -> tensor."""
    with open(path, "rb") as f:
        raw = f.read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    header.pop("__metadata__", None)
    by_code = {code: (dtype, fmt) for dtype, (code, fmt) in DTYPES.items()}
    out = {}
    for name, info in header.items():
        dtype, fmt = by_code[info["dtype"]]
        lo, hi = info["data_offsets"]
        count = (hi - lo) // struct.calcsize(fmt)
        values = struct.unpack("<%d%s" % (count, fmt[1]), raw[8 + n + lo : 8 + n + hi])
        out[name] = torch.tensor(values, dtype=dtype).reshape(info["shape"])
    return out


def write_png(path, rgb):
    """An `(H, W, 3)` uint8 tensor as an 8-bit RGB PNG."""
    h, w, _ = rgb.shape
    rows = b"".join(b"\x00" + bytes(rgb[y].flatten().tolist()) for y in range(h))

    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(rows, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


# The fixture: a toy supervised task small enough to train in a minute on a CPU. A box of
# random half-sides, turned by a random azimuth about the vertical axis, is drawn as a
# rectangle of its projected width and height whose colour encodes the azimuth; the shape
# network learns the box's voxels (binary cross-entropy), the pose network the azimuth (the
# hypothesis whose range holds it, by cross-entropy, and its angle, by squared error).
GRID = 32


def boxes(n, generator, size=64):
    half = 0.2 + 0.6 * torch.rand(n, 3, generator=generator)
    turn = 2.0 * math.pi * torch.rand(n, generator=generator)
    c = -1.0 + 2.0 * torch.arange(GRID) / (GRID - 1)  # cell centres, align-corners
    z, y, x = torch.meshgrid(c, c, c, indexing="ij")
    inside = lambda v, h: v.abs()[None] < h[:, None, None, None]
    voxels = (inside(x, half[:, 0]) & inside(y, half[:, 1]) & inside(z, half[:, 2])).float()
    width = half[:, 0] * turn.cos().abs() + half[:, 2] * turn.sin().abs()
    p = (torch.arange(size) + 0.5) / size * 2.0 - 1.0
    rect = (p.abs()[None, None, :] < 0.7 * width[:, None, None]) & (
        p.abs()[None, :, None] < 0.7 * half[:, 1, None, None]
    )
    colour = torch.stack([0.5 + 0.5 * turn.cos(), 0.5 + 0.5 * turn.sin(), torch.full_like(turn, 0.6)], 1)
    rgb = (rect[..., None] * colour[:, None, None, :] * 255.0).round().to(torch.uint8)
    return rgb, voxels, turn


def train_fixture(nets, config, steps, generator):
    opt = torch.optim.Adam(nets.parameters(), lr=2e-3)
    k = config["hypotheses"]
    for step in range(steps):
        rgb, voxels, turn = boxes(8, generator)
        x = images_to_input(rgb)
        occ = nets.shape(x).clamp(1e-6, 1 - 1e-6)
        shape_loss = nn.functional.binary_cross_entropy(occ, voxels)
        out = nets.pose(x)
        target = (turn / (2.0 * math.pi) * k).long().clamp(0, k - 1)
        chosen = out["azimuth"].gather(1, target[:, None])[:, 0]
        pose_loss = nn.functional.cross_entropy(out["logits"], target) + (chosen - turn).pow(2).mean()
        pose_loss = pose_loss + (out["elevation"] - 0.1).pow(2).mean()
        opt.zero_grad()
        (shape_loss + pose_loss).backward()
        opt.step()
        if step % 100 == 0 or step == steps - 1:
            print(f"step {step}: shape {shape_loss.item():.4f} pose {pose_loss.item():.4f}")


def make_fixture(out, config_name="small", steps=300, images=20, stride=23):
    import os

    os.makedirs(out, exist_ok=True)
    torch.manual_seed(17)
    generator = torch.Generator().manual_seed(17)
    config = CONFIGS[config_name]
    nets = MvcNets(config)
    train_fixture(nets, config, steps, generator)
    nets.eval()
    rgb, _, _ = boxes(images, torch.Generator().manual_seed(5))
    for i in range(images):
        write_png(f"{out}/image_{i}.png", rgb[i])
    with torch.no_grad():
        x = images_to_input(rgb)
        occ = nets.shape(x).reshape(images, -1)
        pose = nets.pose(x)
    expected = dict(
        occupancy=occ[:, ::stride].contiguous(),
        azimuth=pose["azimuth"],
        elevation=pose["elevation"],
        probabilities=pose["probabilities"],
        translation=pose["translation"],
    )
    made = "python/mvc_nets.py fixture (torch %s)" % torch.__version__
    save_safetensors(
        f"{out}/{config_name}.safetensors",
        nets.state_dict(),
        dict(config=config_name, made_by=made),
    )
    save_safetensors(
        f"{out}/expected.safetensors",
        expected,
        dict(config=config_name, images=images, occupancy_stride=stride, made_by=made),
    )
    print(f"wrote {out}: {config_name}.safetensors, expected.safetensors, {images} images")


def check(path, config_name):
    """Loads a `weights.safetensors` written by `mvc train` or `mvc import` (strictly: every
    name and shape must match) and runs both networks once."""
    nets = MvcNets(CONFIGS[config_name])
    nets.load_state_dict(load_safetensors(path), strict=True)
    nets.eval()
    side = CONFIGS[config_name]["image_size"]
    with torch.no_grad():
        x = torch.full((1, 3, side, side), 0.5)
        occ = nets.shape(x)
        pose = nets.pose(x)
    print(
        f"{path}: {sum(p.numel() for p in nets.parameters())} parameters loaded; "
        f"mean occupancy {occ.mean().item():.4f}, best hypothesis "
        f"{pose['probabilities'].argmax(1).item()}"
    )


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    f = sub.add_parser("fixture", help="train the toy task and write the Rust test's fixture")
    f.add_argument("out")
    f.add_argument("--config", default="small", choices=sorted(CONFIGS))
    f.add_argument("--steps", type=int, default=300)
    c = sub.add_parser("check", help="load a weights.safetensors into the networks")
    c.add_argument("weights")
    c.add_argument("--config", default="small", choices=sorted(CONFIGS))
    a = p.parse_args(argv)
    torch.set_num_threads(2)
    if a.command == "fixture":
        make_fixture(a.out, a.config, a.steps)
    else:
        check(a.weights, a.config)


if __name__ == "__main__":
    main(sys.argv[1:])
