"""A PyTorch re-implementation of xflowmp's temporal U-Net (crates/xflowmp-nets/src/unet.rs).

It loads the project's safetensors weights files unchanged: the architecture comes from the
`xflowmp.arch` metadata key, and every tensor `<prefix><name>` is read under the name the Rust
code gives it. Only the layout differs and is converted at load time:

* convolution weights are stored `(K*C_in, C_out)` with row `k*C_in + ci`: PyTorch's
  `conv1d` wants `(C_out, C_in, K)`, so `w.reshape(K, C_in, C_out).permute(2, 1, 0)`;
* linear weights are stored `(I, O)` (`y = x W + b`): `F.linear` wants `(O, I)`, so `W.T`.

Activations inside the network are PyTorch's natural `(B, C, L)`; the public `forward` takes
and returns the project's flat channels-last rows `(B, L*C)`, like `FastNet::forward`.

The layer definitions mirror unet.rs one for one:

* conditioning `c = silu(MLP_t(sinusoidal(s)) + MLP_task([q_start, q_goal]) (+ T[class]))`,
  `MLP_t = time.mlp2(silu(time.mlp1(.)))`, `MLP_task = task.mlp2(silu(task.mlp1(.) + T[id]))`;
* residual block `C_in -> C_out`:
  `y = act(GN2(conv2(act(FiLM(GN1(conv1 x)))))) + R x`, FiLM `z = GN(x) (1 + a) + h` with
  `(a, h) = film(c)`, `R` a pointwise convolution when `C_in != C_out`;
* down: a strided convolution (kernel 3, stride 2, pad 1) after every level but the last, the
  pre-down activation kept as the skip; up: nearest x2, concat `[h, skip]` along channels, blocks;
* head: `final.out(act(final.norm(final.conv(h))))`.
"""

import json
import math

import torch
import torch.nn.functional as F
from safetensors import safe_open

GN_EPS = 1e-5  # kernels/norm.rs GN_EPS


def activation(name):
    """The activation after every group norm (config `activation`)."""
    if name == "mish":
        return F.mish
    if name == "silu":
        return F.silu
    raise ValueError(f"unknown activation {name!r}")


def sinusoidal(s, dim):
    """kernels/elementwise.rs `sinusoidal`: tau = 1000 s, f_k = 10000^(-k/(h-1)),
    emb = [sin(tau f), cos(tau f)], computed in float64 and rounded to float32 like the Rust."""
    h = dim // 2
    k = torch.arange(h, dtype=torch.float64)
    f = torch.exp(-math.log(10000.0) * k / (h - 1)) if h > 1 else torch.ones(1, dtype=torch.float64)
    tau = 1000.0 * s.to(torch.float64)[:, None] * f[None, :]
    return torch.cat([torch.sin(tau), torch.cos(tau)], dim=1).to(torch.float32)


class Linear(torch.nn.Module):
    """unet.rs `Lin`: stored `(I, O)`, used as `F.linear(x, W^T, b)`."""

    def __init__(self, tensors, name, i, o):
        super().__init__()
        w = tensors(f"{name}.weight", (i, o))
        self.weight = torch.nn.Parameter(w.t().contiguous())
        self.bias = torch.nn.Parameter(tensors(f"{name}.bias", (o,)))

    def forward(self, x):
        return F.linear(x, self.weight, self.bias)


class Conv(torch.nn.Module):
    """unet.rs `Conv` (kernels/conv.rs): zero padding `(K-1)/2` for the block convolutions, pad 1
    for the stride-2 kernel-3 down-sampling; stored `(K*C_in, C_out)`."""

    def __init__(self, tensors, name, cin, cout, k, stride, pad):
        super().__init__()
        w = tensors(f"{name}.weight", (k * cin, cout))
        # row k*C_in + ci, column co  ->  [co, ci, k]
        self.weight = torch.nn.Parameter(w.reshape(k, cin, cout).permute(2, 1, 0).contiguous())
        self.bias = torch.nn.Parameter(tensors(f"{name}.bias", (cout,)))
        self.stride, self.pad = stride, pad

    def forward(self, x):
        return F.conv1d(x, self.weight, self.bias, stride=self.stride, padding=self.pad)


class Norm(torch.nn.Module):
    """unet.rs `Norm` (kernels/norm.rs): group norm, optional FiLM `z = y (1 + a) + h`,
    then the activation."""

    def __init__(self, tensors, name, c, groups, act):
        super().__init__()
        self.gamma = torch.nn.Parameter(tensors(f"{name}.gamma", (c,)))
        self.beta = torch.nn.Parameter(tensors(f"{name}.beta", (c,)))
        self.groups, self.act, self.c = groups, act, c

    def forward(self, x, film=None):
        y = F.group_norm(x, self.groups, self.gamma, self.beta, GN_EPS)
        if film is not None:
            scale, shift = film[:, : self.c, None], film[:, self.c :, None]
            y = y * (1.0 + scale) + shift
        return self.act(y)


class ResBlock(torch.nn.Module):
    """unet.rs `ResBlock` / `UNet::block`."""

    def __init__(self, tensors, name, cin, cout, cfg, act):
        super().__init__()
        k = cfg["kernel"]
        g = cfg["groups"]
        self.conv1 = Conv(tensors, f"{name}.conv1", cin, cout, k, 1, (k - 1) // 2)
        self.norm1 = Norm(tensors, f"{name}.norm1", cout, g, act)
        self.film = Linear(tensors, f"{name}.film", cfg["emb_dim"], 2 * cout)
        self.conv2 = Conv(tensors, f"{name}.conv2", cout, cout, k, 1, (k - 1) // 2)
        self.norm2 = Norm(tensors, f"{name}.norm2", cout, g, act)
        self.skip = Conv(tensors, f"{name}.skip", cin, cout, 1, 1, 0) if cin != cout else None

    def forward(self, x, c):
        film = self.film(c)
        res = self.skip(x) if self.skip is not None else x
        h = self.norm1(self.conv1(x), film)
        h = self.norm2(self.conv2(h))
        return h + res


class UNet(torch.nn.Module):
    """unet.rs `UNet`: built from the `xflowmp.arch` config; `tensors(name, shape)` returns the
    float32 tensor stored under `name` (without the `field.`/`score.` prefix)."""

    def __init__(self, cfg, tensors):
        super().__init__()
        self.cfg = cfg
        e = cfg["emb_dim"]
        act = activation(cfg["activation"])
        self.time1 = Linear(tensors, "time.mlp1", e, e)
        self.time2 = Linear(tensors, "time.mlp2", e, e)
        self.task1 = Linear(tensors, "task.mlp1", cfg["task_dim"], e)
        self.class_table = (
            torch.nn.Parameter(tensors("task.class_table", (cfg["num_classes"], e)))
            if cfg["num_classes"] > 0
            else None
        )
        self.task2 = Linear(tensors, "task.mlp2", e, e)
        widths = [m * cfg["base_width"] for m in cfg["mults"]]
        n = len(widths)
        self.levels = torch.nn.ModuleList()
        self.downs = torch.nn.ModuleList()
        cprev = cfg["in_channels"]
        for i, w in enumerate(widths):
            blocks = torch.nn.ModuleList()
            for j in range(cfg["blocks_per_level"]):
                blocks.append(ResBlock(tensors, f"down.{i}.block.{j}", cprev, w, cfg, act))
                cprev = w
            self.levels.append(blocks)
            if i + 1 < n:
                self.downs.append(Conv(tensors, f"down.{i}.downsample", w, w, 3, 2, 1))
        self.ups = torch.nn.ModuleList()
        for i in reversed(range(n - 1)):
            blocks = torch.nn.ModuleList()
            cin = widths[i + 1] + widths[i]
            for j in range(cfg["blocks_per_level"]):
                blocks.append(ResBlock(tensors, f"up.{i}.block.{j}", cin, widths[i], cfg, act))
                cin = widths[i]
            self.ups.append(blocks)
        w0 = widths[0]
        k = cfg["kernel"]
        self.final_conv = Conv(tensors, "final.conv", w0, w0, k, 1, (k - 1) // 2)
        self.final_norm = Norm(tensors, "final.norm", w0, cfg["groups"], act)
        self.out_conv = Conv(tensors, "final.out", w0, cfg["out_channels"], 1, 1, 0)

    def conditioning(self, s, task, ids=None):
        """`c = silu(MLP_t(emb(s)) + MLP_task(task))` (unet.rs `forward`, first lines)."""
        t = self.time2(F.silu(self.time1(sinusoidal(s, self.cfg["emb_dim"]))))
        k = self.task1(task)
        if self.class_table is not None and ids is not None:
            k = k + self.class_table[ids]
        k = self.task2(F.silu(k))
        return F.silu(t + k)

    def forward_bcl(self, x, s, task, ids=None):
        """`x (B, C_in, L) -> (B, C_out, L)`."""
        c = self.conditioning(s, task, ids)
        h = x
        skips = []
        for i, blocks in enumerate(self.levels):
            for r in blocks:
                h = r(h, c)
            if i < len(self.downs):
                skips.append(h)
                h = self.downs[i](h)
        for blocks in self.ups:
            skip = skips.pop()
            # nearest x2, y[i] = x[i // 2], cut to the skip's length (odd levels: 2l - 1)
            h = torch.repeat_interleave(h, 2, dim=2)[:, :, : skip.shape[2]]
            h = torch.cat([h, skip], dim=1)
            for r in blocks:
                h = r(h, c)
        h = self.final_norm(self.final_conv(h))
        return self.out_conv(h)

    def forward(self, x_rows, s, task, ids=None):
        """Like `FastNet::forward`: flat channels-last rows `(B, L*C_in) -> (B, L*C_out)`."""
        b = x_rows.shape[0]
        cin = self.cfg["in_channels"]
        x = x_rows.reshape(b, -1, cin).transpose(1, 2)
        y = self.forward_bcl(x, s, task, ids)
        return y.transpose(1, 2).reshape(b, -1)


def load(path, prefix="field."):
    """The network stored under `prefix` in an xflowmp weights file, and the file's metadata."""
    with safe_open(path, framework="pt") as f:
        meta = f.metadata() or {}
        if meta.get("xflowmp.format") != "xflowmp-nets/1":
            raise ValueError(f"{path}: not an xflowmp-nets/1 weights file")
        cfg = json.loads(meta["xflowmp.arch"])

        def tensors(name, shape):
            t = f.get_tensor(prefix + name)
            if tuple(t.shape) != tuple(shape):
                raise ValueError(f"{prefix}{name}: shape {tuple(t.shape)}, expected {shape}")
            return t.to(torch.float32)

        net = UNet(cfg, tensors)
    return net, meta
