#!/usr/bin/env python3
"""roadfuse checkpoints in PyTorch: the same networks as torch.nn.Modules, with the same names.

    import roadfuse_torch as rt
    model = rt.load("runs/a/best.safetensors")        # torch.nn.Module, weights loaded strictly
    prob = torch.sigmoid(model(x))                      # x: [N, C, H, W], data.inputs in order
    rt.save(model, rt.config_of(model), "runs/b/last.safetensors", optimizer=opt, epoch=3, step=120)

`build(config)` makes the network of a resolved run config (what a checkpoint stores in its
`config` metadata) exactly as fusion/model.cpp does: the same module tree, so `state_dict()` keys
are roadfuse's ("streams.rgb.enc.0.conv1.weight"), and the same forward (bottom/right input pad
with model.padding, 3x3 convs with zero padding 1, conv -> [BN] -> ReLU, 2x2 max-pools, 2x2
stride-2 transposed convs, decoder concat [upsampled, skip], cross routing, late concat of the
last decoder maps in stream order, a 1x1 head giving logits, crop back). The forward returns
logits; probabilities are sigmoid(logits), as in roadfuse. With model.share_weights (Siamese
streams) every stream runs the convs of the one module `shared` ("shared.enc.1.conv1.weight"),
streams whose inputs differ in channels their own first conv, "streams.<name>.stem.weight", and
with batch norm every stream its own batch norm layers, "streams.<name>.enc.0.bn1.weight" (the
names of an unshared stream's); autograd sums a shared weight's gradient over the streams, as
roadfuse does. Siamese checkpoints whose streams shared one batch norm per layer
("shared.enc.0.bn1.weight") are refused, as roadfuse refuses them.

Files are read (scripts/check_safetensors.py's reader) and written with json + struct + numpy;
no safetensors package is needed.
Parameters are float32; `num_batches_tracked` is int64 in PyTorch and written as I64 (roadfuse
reads it). `save` writes the model file and, given an optimizer (torch.optim.Adam, AdamW or SGD
over `model.parameters()`), the optimizer file roadfuse's --resume reads (nn/checkpoint.h).

Run as a script it checks a file: `python3 scripts/roadfuse_torch.py CHECKPOINT` prints the
model and its parameter count after a strict load.
"""
import json
import os
import struct
import sys
import tempfile

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from check_safetensors import DTYPES, load_plain  # noqa: E402  (json + numpy, no torch)

FORMAT = "roadfuse-1"
CHANNELS = {"rgb": 3, "alt": 1, "adi": 1, "depth": 1, "intensity": 1}  # data/modality.cpp
MULTI_STREAM = ("late", "cross", "cross_add", "attention")
PADDING = {"zeros": "constant", "replicate": "replicate", "reflect": "reflect"}


class CheckpointError(RuntimeError):
    """A file or config that cannot become a model; the message names the file and tensor/field."""


# --- safetensors ---

def read_safetensors(path):
    """({name: numpy array}, metadata) of a safetensors file, validated by
    check_safetensors.load_plain (sizes, offsets without holes or overlaps, no trailing bytes)."""
    try:
        tensors, metadata = load_plain(path)
    except (ValueError, UnicodeDecodeError) as e:  # json.JSONDecodeError is a ValueError
        raise CheckpointError(f"{path}: not a readable safetensors file ({e})") from None
    except KeyError as e:
        raise CheckpointError(f"{path}: unsupported dtype or missing header field {e}") from None
    return ({name: a.copy() for name, a in tensors.items()},
            {str(k): str(v) for k, v in (metadata or {}).items()})


def _dtype_name(array):
    for name, dtype in DTYPES.items():
        if array.dtype == np.dtype(dtype):
            return name
    raise CheckpointError(f"cannot write dtype {array.dtype}")


def write_safetensors(path, tensors, metadata=None):
    """Writes {name: array or tensor} as safetensors, atomically (temp file, then rename)."""
    arrays = {}
    for name, t in tensors.items():
        a = t.detach().cpu().numpy() if isinstance(t, torch.Tensor) else np.asarray(t)
        # (not np.ascontiguousarray: it turns a 0-d array, num_batches_tracked, into shape [1])
        arrays[name] = np.array(a, dtype=a.dtype.newbyteorder("<"), order="C", copy=True)
    header, offset = {}, 0
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    for name in sorted(arrays):
        a = arrays[name]
        header[name] = {"dtype": _dtype_name(a), "shape": list(a.shape),
                        "data_offsets": [offset, offset + a.nbytes]}
        offset += a.nbytes
    text = json.dumps(header, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 8)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)  # as an ordinary open() would (mkstemp makes it 0600)
        with os.fdopen(fd, "wb") as f:
            f.write(struct.pack("<Q", len(text)))
            f.write(text)
            for name in sorted(arrays):
                f.write(arrays[name].tobytes())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# --- the networks (fusion/unet.h, fusion/model.h, fusion/attention.h) ---

def _bn(channels):
    return nn.BatchNorm2d(channels, eps=1e-5, momentum=0.1)


class BlockNorms(nn.Module):
    """bn1 and bn2 of one block, kept by one of several weight-shared streams (fusion/unet.h)."""

    def __init__(self, channels):
        super().__init__()
        self.bn1 = _bn(channels)
        self.bn2 = _bn(channels)


class ConvBlock(nn.Module):
    """conv1 -> [bn1] -> relu -> conv2 -> [bn2] -> relu; decoder blocks first have `up`.
    Without `first_conv` the block has no conv1; forward is given it (a stem of shared streams).
    Without `own_norms` (with batch norm) it has no BN layers; forward is given a stream's."""

    def __init__(self, cin, cout, batch_norm, upsample_from=0, first_conv=True, own_norms=True):
        super().__init__()
        # Registration order = state_dict order, as in fusion/unet.cpp: up, conv1, bn1, conv2, bn2.
        if upsample_from:
            self.up = nn.ConvTranspose2d(upsample_from, cout, 2, stride=2)
        if first_conv:
            self.conv1 = nn.Conv2d(cin, cout, 3, padding=1, bias=not batch_norm)
        if batch_norm and own_norms:
            self.bn1 = _bn(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1, bias=not batch_norm)
        if batch_norm and own_norms:
            self.bn2 = _bn(cout)
        self.batch_norm = batch_norm

    def forward(self, x, conv1=None, norms=None):
        norms = self if norms is None else norms
        x = (conv1 if conv1 is not None else self.conv1)(x)
        x = F.relu(norms.bn1(x) if self.batch_norm else x)
        x = self.conv2(x)
        return F.relu(norms.bn2(x) if self.batch_norm else x)


def make_decoder(depth, base, batch_norm, skip_widths=None, own_norms=True):
    dec = nn.ModuleList()
    below = base << depth
    for block in range(depth):
        level = depth - 1 - block
        skip = base << level if skip_widths is None else skip_widths[block]
        dec.append(ConvBlock((base << level) + skip, base << level, batch_norm, upsample_from=below,
                             own_norms=own_norms))
        below = base << level
    return dec


class UNetStream(nn.Module):
    def __init__(self, cin, depth, base, batch_norm, dropout, decoder=True, first_conv=True,
                 own_norms=True):
        super().__init__()
        self.enc = nn.ModuleList()
        for level in range(depth):
            self.enc.append(ConvBlock(cin, base << level, batch_norm,
                                      first_conv=level > 0 or first_conv, own_norms=own_norms))
            cin = base << level
        self.bottleneck = ConvBlock(cin, base << depth, batch_norm, own_norms=own_norms)
        if decoder:
            self.dec = make_decoder(depth, base, batch_norm, own_norms=own_norms)
        self.dropout = dropout

    def encode(self, x, own=None):
        """`own`: the running stream's StreamOwnLayers (weight-shared streams), or None."""
        stem = own.stem if own is not None and hasattr(own, "stem") else None
        norms = own if own is not None and hasattr(own, "bottleneck") else None
        skips = []
        for level, block in enumerate(self.enc):
            x = block(x, stem if level == 0 else None, norms.enc[level] if norms else None)
            skips.append(x)
            x = F.max_pool2d(x, 2)
        x = self.bottleneck(x, None, norms.bottleneck if norms else None)
        if self.dropout > 0:
            x = F.dropout(x, self.dropout, self.training)
        return skips, x


class StreamOwnLayers(nn.Module):
    """What one weight-shared stream keeps for itself, streams.<name> (fusion/unet.h): its first
    conv `stem` when `stem_in` > 0, and with batch norm bn1/bn2 of every block of the shared
    stream under the block's path (enc.<i>, bottleneck, dec.<i>)."""

    def __init__(self, stem_in, depth, base, batch_norm, decoder=True):
        super().__init__()
        if stem_in:
            self.stem = nn.Conv2d(stem_in, base, 3, padding=1, bias=not batch_norm)
        if batch_norm:
            self.enc = nn.ModuleList([BlockNorms(base << level) for level in range(depth)])
            self.bottleneck = BlockNorms(base << depth)
            if decoder:
                self.dec = nn.ModuleList([BlockNorms(base << (depth - 1 - block))
                                          for block in range(depth)])


class ChannelAttention(nn.Module):
    def __init__(self, channels, reduction):
        super().__init__()
        hidden = max(1, channels // max(1, reduction))
        self.fc1 = nn.Conv2d(channels, hidden, 1)
        self.fc2 = nn.Conv2d(hidden, channels, 1)

    def forward(self, x):
        w = torch.sigmoid(self.fc2(F.relu(self.fc1(F.adaptive_avg_pool2d(x, 1)))))
        return x * w


class StreamGate(nn.Module):
    def __init__(self, channels, options):
        super().__init__()
        if options.get("channel", True):
            self.channel = ChannelAttention(channels, int(options.get("reduction", 4)))
        if options.get("spatial", True):
            self.spatial = nn.Conv2d(channels, 1, 1)


class AttentionFusion(nn.ModuleDict):
    """The gates of every stream at one level, keyed by stream name (attention.enc.<i>.<stream>)."""

    def __init__(self, names, channels, options):
        super().__init__({name: StreamGate(channels, options) for name in names})
        self.names = list(names)

    def fuse(self, maps):
        attended, logits = [], []
        for name, x in zip(self.names, maps):
            gate = self[name]
            a = gate.channel(x) if hasattr(gate, "channel") else x
            if hasattr(gate, "spatial"):
                logits.append(gate.spatial(a))
            attended.append(a)
        if not logits:
            return sum(attended[1:], attended[0]), None
        weights = torch.softmax(torch.cat(logits, 1), dim=1)
        out = attended[0] * weights[:, 0:1]
        for s in range(1, len(attended)):
            out = out + attended[s] * weights[:, s:s + 1]
        return out, weights


class AttentionGates(nn.Module):
    def __init__(self, names, widths, options):
        super().__init__()
        self.enc = nn.ModuleList([AttentionFusion(names, w, options) for w in widths[:-1]])
        self.bottleneck = AttentionFusion(names, widths[-1], options)


def _field(config, *keys):
    node = config
    for k in keys:
        if not isinstance(node, dict) or k not in node:
            raise CheckpointError(f"config field {'.'.join(keys)} is missing")
        node = node[k]
    return node


def plan(config):
    """[(stream name, channel begin, channel end, skip source)] and the topology, as
    fusion::plan_from_options makes them."""
    model = _field(config, "model")
    inputs = list(_field(config, "data", "inputs"))
    topology = _field(config, "model", "topology")
    for m in inputs:
        if m not in CHANNELS:
            raise CheckpointError(f"config field data.inputs: unknown modality '{m}'")
    begins, c = [], 0
    for m in inputs:
        begins.append(c)
        c += CHANNELS[m]
    if topology in ("single", "early"):
        return topology, [("_".join(inputs), 0, c, 0)], c
    if topology not in MULTI_STREAM:
        raise CheckpointError(f"config field model.topology: unknown topology '{topology}'")
    routing = list(model.get("skip_routing", []) or [])
    n = len(inputs)
    streams = []
    for s, m in enumerate(inputs):
        if topology in ("cross", "cross_add"):
            src = routing[s] if routing else (s + 1) % n
        else:
            src = s
        streams.append((m, begins[s], begins[s] + CHANNELS[m], src))
    return topology, streams, c


class RoadfuseNet(nn.Module):
    """fusion::FusionModel in PyTorch: forward(x [N, C, H, W]) -> logits [N, 1, H, W]."""

    def __init__(self, config):
        super().__init__()
        self.config = config
        self.topology, self.plan, self.in_channels = plan(config)
        m = _field(config, "model")
        self.depth = int(m.get("depth", 4))
        base = int(m.get("base", 16))
        bn = bool(m.get("batch_norm", False))
        padding = m.get("padding", "replicate")
        if padding not in PADDING:
            raise CheckpointError(f"config field model.padding: unknown mode '{padding}'")
        self.pad_mode = PADDING[padding]
        attention = self.topology == "attention"
        dropout = float(m.get("dropout", 0.0))
        # model.share_weights (absent in checkpoints from before it: false): Siamese streams, one
        # UNetStream "shared" run by every stream; per-stream stems when the inputs' channels differ,
        # per-stream batch norm with batch norm.
        self.shared_weights = bool(m.get("share_weights", False))
        if self.shared_weights and self.topology not in MULTI_STREAM:
            raise CheckpointError(f"config field model.share_weights: '{self.topology}' has one "
                                  "stream, nothing to share")
        widths = {end - begin for _, begin, end, _ in self.plan}
        self.stems = self.shared_weights and len(widths) > 1
        self.stream_norms = self.shared_weights and bn
        self.streams = nn.ModuleDict()
        if not self.shared_weights:
            for name, begin, end, _ in self.plan:
                self.streams[name] = UNetStream(end - begin, self.depth, base, bn, dropout,
                                                decoder=not attention)
        else:
            if self.stems or self.stream_norms:
                for name, begin, end, _ in self.plan:
                    self.streams[name] = StreamOwnLayers(end - begin if self.stems else 0,
                                                         self.depth, base, bn, not attention)
            _, begin, end, _ = self.plan[0]
            self.shared = UNetStream(end - begin, self.depth, base, bn, dropout,
                                     decoder=not attention, first_conv=not self.stems,
                                     own_norms=not self.stream_norms)
        head_in = len(self.plan) * base
        if attention:
            names = [p[0] for p in self.plan]
            widths = [base << level for level in range(self.depth + 1)]
            self.attention = AttentionGates(names, widths, m.get("attention", {}) or {})
            self.dec = make_decoder(self.depth, base, bn)
            head_in = base
        self.head = nn.Conv2d(head_in, 1, 1)

    def stream(self, name):
        """The UNetStream stream `name` runs: its own, or with shared weights the shared one."""
        return self.shared if self.shared_weights else self.streams[name]

    def own(self, name):
        """Stream `name`'s own layers (StreamOwnLayers) with shared weights, or None."""
        return self.streams[name] if self.shared_weights and name in self.streams else None

    def forward(self, x):
        if x.dim() != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"expected input [N, {self.in_channels}, H, W], got {list(x.shape)}")
        h, w = x.shape[2], x.shape[3]
        multiple = 1 << self.depth
        ph, pw = -h % multiple, -w % multiple
        if ph or pw:
            x = F.pad(x, (0, pw, 0, ph), mode=self.pad_mode)
        encoded = []
        for name, begin, end, _ in self.plan:
            sx = x if (begin == 0 and end == self.in_channels) else x[:, begin:end]
            encoded.append(self.stream(name).encode(sx, self.own(name)))
        last = []
        if self.topology == "attention":
            skips = [self.attention.enc[level].fuse([e[0][level] for e in encoded])[0]
                     for level in range(self.depth)]
            y = self.attention.bottleneck.fuse([e[1] for e in encoded])[0]
            for block in range(self.depth):
                b = self.dec[block]
                y = b(torch.cat([b.up(y), skips[self.depth - 1 - block]], 1))
            last.append(y)
        else:
            for s, (name, _, _, src) in enumerate(self.plan):
                stream = self.stream(name)
                norms = self.own(name) if self.stream_norms else None
                own, routed = encoded[s][0], encoded[src][0]
                y = encoded[s][1]
                for block in range(self.depth):
                    level = self.depth - 1 - block
                    b = stream.dec[block]
                    skip = routed[level]
                    if self.topology == "cross_add":
                        skip = own[level] + routed[level]
                    y = b(torch.cat([b.up(y), skip], 1), None,
                          norms.dec[block] if norms is not None else None)
                last.append(y)
        fused = last[0] if len(last) == 1 else torch.cat(last, 1)
        logits = self.head(fused)
        return logits[:, :, :h, :w]


def build(config):
    """The network of a resolved run config (a dict, or its JSON text)."""
    if isinstance(config, str):
        config = json.loads(config)
    return RoadfuseNet(config)


def config_of(module):
    return module.config


# --- checkpoints (nn/checkpoint.h) ---

def _state_from_arrays(module, arrays, path):
    """A strict state_dict from file arrays: every tensor present, none extra, shapes equal;
    dtypes as PyTorch has them. Raises CheckpointError naming the tensor."""
    expected = module.state_dict()
    if getattr(module, "stream_norms", False):
        for name in sorted(arrays):
            if name.startswith("shared.") and (".bn1." in name or ".bn2." in name):
                raise CheckpointError(
                    f"{path}: a Siamese checkpoint (model.share_weights with model.batch_norm) "
                    f"whose streams share one batch norm per layer ({name}); Siamese streams keep "
                    "their batch norm per stream (streams.<name>.enc.0.bn1 and so on), and the "
                    "shared running statistics, updated by every stream, fit none of them. It "
                    "cannot be loaded: train the config again (roadfuse train, or roadfuse cv), or "
                    "train it without model.share_weights")
    missing = [k for k in expected if k not in arrays]
    extra = [k for k in arrays if k not in expected]
    if missing:
        raise CheckpointError(f"{path}: missing tensor '{missing[0]}'"
                              + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
    if extra:
        raise CheckpointError(f"{path}: unexpected tensor '{extra[0]}' (not in the "
                              f"{module.topology} model of the stored config)")
    state = {}
    for name, ref in expected.items():
        a = arrays[name]
        if tuple(a.shape) != tuple(ref.shape):
            raise CheckpointError(f"{path}: tensor '{name}' has shape {list(a.shape)}, the model "
                                  f"expects {list(ref.shape)}")
        if not np.all(np.isfinite(a.astype(np.float64))):
            raise CheckpointError(f"{path}: tensor '{name}' holds NaN or infinite values")
        state[name] = torch.from_numpy(np.array(a)).to(ref.dtype)
    return state


def load(path, map_location="cpu"):
    """The model of a roadfuse checkpoint, its weights loaded with strict=True. The module's
    `.metadata` is the file's metadata (epoch, step, trainer_state)."""
    arrays, metadata = read_safetensors(path)
    if metadata.get("format") != FORMAT:
        raise CheckpointError(f"{path}: __metadata__ 'format' is {metadata.get('format')!r}, "
                              f"expected '{FORMAT}'")
    if "config" not in metadata:
        raise CheckpointError(f"{path}: __metadata__ has no 'config' (the resolved run config)")
    try:
        config = json.loads(metadata["config"])
    except json.JSONDecodeError as e:
        raise CheckpointError(f"{path}: __metadata__ 'config' is not JSON ({e})") from None
    try:
        module = build(config)
    except CheckpointError as e:
        raise CheckpointError(f"{path}: {e}") from None
    module.load_state_dict(_state_from_arrays(module, arrays, path), strict=True)
    module.metadata = metadata
    return module.to(map_location)


def optimizer_path(path, metadata):
    """The optimizer file a model file names (its "optimizer_file"), or the legacy companion."""
    folder = os.path.dirname(path)
    if "optimizer_file" in metadata:
        return os.path.join(folder, metadata["optimizer_file"])
    stem = path[:-len(".safetensors")] if path.endswith(".safetensors") else path
    return f"{stem}.optim.safetensors"


def load_optimizer(path, module):
    """The torch optimizer (Adam, AdamW or SGD over module.parameters()) with the state roadfuse
    saved beside the model file `path`, to continue a roadfuse training in PyTorch. Errors name
    the file and the tensor."""
    _, metadata = read_safetensors(path)
    optim = optimizer_path(path, metadata)
    if not os.path.exists(optim):
        raise CheckpointError(f"{path}: names the optimizer file {optim}, which does not exist")
    arrays, meta = read_safetensors(optim)
    for key in ("epoch", "step"):
        if meta.get(key) != metadata.get(key):
            raise CheckpointError(f"{optim}: from {key} {meta.get(key)}, but {path} is from "
                                  f"{key} {metadata.get(key)} (an interrupted save?)")
    kind = meta.get("optimizer")
    try:
        hyper = json.loads(meta["hyperparameters"])
        lr = float(json.loads(meta["lr"]))
    except (KeyError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{optim}: __metadata__ lacks a readable {e}") from None
    params = dict(module.named_parameters())
    if kind in ("adam", "adamw"):
        cls = torch.optim.Adam if kind == "adam" else torch.optim.AdamW
        opt = cls(module.parameters(), lr=lr, betas=tuple(hyper["betas"]), eps=hyper["eps"],
                  weight_decay=hyper["weight_decay"], foreach=False)
        fields = ("exp_avg", "exp_avg_sq", "step")
    elif kind == "sgd":
        opt = torch.optim.SGD(module.parameters(), lr=lr, momentum=hyper["momentum"],
                              dampening=hyper["dampening"], weight_decay=hyper["weight_decay"],
                              nesterov=hyper["nesterov"], foreach=False)
        fields = ("momentum_buffer",)
    else:
        raise CheckpointError(f"{optim}: __metadata__ 'optimizer' is {kind!r}, not adam, adamw or sgd")
    state = {}
    for key, a in arrays.items():
        name, _, field = key.rpartition(".")
        if name not in params or field not in fields:
            raise CheckpointError(f"{optim}: unexpected tensor '{key}' (not <parameter>.<"
                                  f"{'|'.join(fields)}> of the stored model)")
        want = [] if field == "step" else list(params[name].shape)
        if list(a.shape) != want:
            raise CheckpointError(f"{optim}: tensor '{key}' has shape {list(a.shape)}, expected {want}")
        state.setdefault(name, {})[field] = torch.from_numpy(np.array(a, dtype=np.float32))
    for name, fs in state.items():
        missing = [f for f in fields if f not in fs]
        if missing:
            raise CheckpointError(f"{optim}: parameter '{name}' lacks '{name}.{missing[0]}'")
        opt.state[params[name]] = fs
    return opt


def _optimizer_file(path, step):
    stem = path[:-len(".safetensors")] if path.endswith(".safetensors") else path
    return f"{stem}.optim.step{step}.safetensors"


def _optimizer_state(module, optimizer):
    """roadfuse's names for a torch optimizer's state: <param>.momentum_buffer (SGD),
    <param>.exp_avg, .exp_avg_sq, .step (Adam/AdamW; step a float32 scalar), and its metadata."""
    names = {id(p): n for n, p in module.named_parameters()}
    if len(optimizer.param_groups) != 1:
        raise CheckpointError("save: roadfuse optimizers have one parameter group")
    group = optimizer.param_groups[0]
    if isinstance(optimizer, torch.optim.AdamW):
        kind = "adamw"
    elif isinstance(optimizer, torch.optim.Adam):
        kind = "adam"
    elif isinstance(optimizer, torch.optim.SGD):
        kind = "sgd"
    else:
        raise CheckpointError(f"save: optimizer {type(optimizer).__name__} is not Adam, AdamW or SGD")
    if kind in ("adam", "adamw"):
        if group.get("amsgrad"):
            raise CheckpointError("save: amsgrad has no roadfuse equivalent")
        hyper = {"lr": group["lr"], "betas": [group["betas"][0], group["betas"][1]],
                 "eps": group["eps"], "weight_decay": group["weight_decay"]}
        fields = ("exp_avg", "exp_avg_sq", "step")
    else:
        hyper = {"lr": group["lr"], "momentum": group["momentum"],
                 "dampening": group["dampening"], "weight_decay": group["weight_decay"],
                 "nesterov": bool(group["nesterov"])}
        fields = ("momentum_buffer",)
    tensors = {}
    for p in group["params"]:
        if id(p) not in names:
            raise CheckpointError("save: the optimizer holds a tensor that is not a model parameter")
        st = optimizer.state.get(p, {})
        for field in fields:
            if field not in st or st[field] is None:
                continue
            v = st[field]
            v = torch.tensor(float(v)) if not isinstance(v, torch.Tensor) else v
            tensors[f"{names[id(p)]}.{field}"] = v.detach().to(torch.float32).reshape(
                [] if field == "step" else v.shape)
    return kind, hyper, group["lr"], tensors


def save(module, config, path, optimizer=None, epoch=0, step=0, trainer_state=None):
    """Writes a checkpoint roadfuse can `eval`, `predict` and (with an optimizer) `--resume`
    from: the model file `path`, and the optimizer file it names, both atomically, the
    optimizer file first. `config` is the resolved run config (dict); it must rebuild `module`."""
    if isinstance(config, str):
        config = json.loads(config)
    built = build(config)
    _state_from_arrays(built, {k: v.detach().cpu().numpy() for k, v in module.state_dict().items()},
                       "save")
    weights = {}
    for name, t in module.state_dict().items():
        weights[name] = t.detach().cpu().to(torch.int64 if name.endswith("num_batches_tracked")
                                            else torch.float32)
        if not torch.isfinite(weights[name].to(torch.float64)).all():
            raise CheckpointError(f"{path}: refusing to write tensor '{name}': NaN or infinite")
    meta = {"format": FORMAT, "epoch": str(int(epoch)), "step": str(int(step))}
    if trainer_state is not None:
        meta["trainer_state"] = json.dumps(trainer_state)
    if optimizer is not None:
        kind, hyper, lr, state = _optimizer_state(module, optimizer)
        optim_path = _optimizer_file(path, int(step))
        steps = max([int(v) for k, v in state.items() if k.endswith(".step")] or [int(step)])
        optim_meta = dict(meta, optimizer=kind, hyperparameters=json.dumps(hyper),
                          lr=json.dumps(float(lr)), optimizer_steps=str(steps))
        write_safetensors(optim_path, state, optim_meta)
        meta["optimizer_file"] = os.path.basename(optim_path)
    meta["config"] = json.dumps(config, separators=(",", ":"))
    write_safetensors(path, weights, meta)


def main(argv):
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        print("usage: roadfuse_torch.py CHECKPOINT", file=sys.stderr)
        return 2
    try:
        model = load(argv[1])
    except (CheckpointError, OSError) as e:
        print(f"roadfuse_torch: error: {e}", file=sys.stderr)
        return 1
    count = sum(p.numel() for p in model.parameters())
    print(f"{argv[1]}: {model.topology} model, {len(model.plan)} stream(s), "
          f"{count} parameters, loaded strictly")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
