"""A small builder for ONNX graphs with numpy initialisers, shared by make_clip_onnx.py and
make_minilm_onnx.py: unique names, constants, nodes, erf GELU and multi-head attention."""
import numpy as np
from onnx import helper, numpy_helper


class Graph:
    def __init__(self):
        self.nodes = []
        self.inits = []
        self.n = 0

    def name(self, base):
        self.n += 1
        return f"{base}_{self.n}"

    def const(self, base, array):
        name = self.name(base)
        self.inits.append(numpy_helper.from_array(np.asarray(array), name))
        return name

    def op(self, kind, inputs, **attrs):
        out = self.name(kind.lower())
        self.nodes.append(helper.make_node(kind, inputs, [out], **attrs))
        return out

    def gelu(self, x):
        # 0.5 x (1 + erf(x / sqrt 2)): nn.GELU (OpenCLIP's non-OpenAI models, BERT).
        e = self.op("Erf", [self.op("Mul", [x, self.const("c", np.array(2 ** -0.5, np.float32))])])
        one = self.op("Add", [e, self.const("c", np.array(1.0, np.float32))])
        return self.op("Mul", [self.op("Mul", [x, one]), self.const("c", np.array(0.5, np.float32))])

    def heads(self, x, split):
        """[N, T, width] -> [N, heads, T, hd]; `split` is the constant shape [0, 0, heads, hd]."""
        return self.op("Transpose", [self.op("Reshape", [x, split])], perm=[0, 2, 1, 3])

    def attend(self, q, k, v, width, hd, bias=None):
        """Scaled dot-product attention of split heads, an optional additive bias, merged back to
        [N, T, width] (before the output projection)."""
        s = self.op("Mul", [self.op("MatMul", [q, self.op("Transpose", [k], perm=[0, 1, 3, 2])]), self.const("c", np.array(hd ** -0.5, np.float32))])
        if bias is not None:
            s = self.op("Add", [s, bias])
        a = self.op("MatMul", [self.op("Softmax", [s], axis=-1), v])
        return self.op("Reshape", [self.op("Transpose", [a], perm=[0, 2, 1, 3]), self.const("shape", np.array([0, 0, width], np.int64))])
