"""The paper-size policy step in ONNX Runtime, side by side with vxs-runtime's.

Run through `scripts/runtime-vs-ort` (which builds the Rust side and a venv with `onnx`,
`onnxruntime` and `numpy`). Steps:

1. `step_timing dump DIR` writes the f32 weights (PyTorch layout), the bench's 16 scans
   and the runtime's own actions and states for them (`runtime/examples/step_timing.rs`).
2. The same step is built as an ONNX graph with the `onnx` helper API: observation
   `clamp(r, 0, 5) / 5`, three circular 1D convs with ELU, `enc.fc` + ELU, the posterior
   (mean and std), the actor head and `tanh`, the GRU cell (PyTorch gate order) as plain
   MatMul/Add/Sigmoid/Tanh nodes. Inputs `scan [1, 360]` and `h [1, 256]`; outputs the
   normalised action `[1, 2]`, the next `h` and the posterior std.
3. `onnxruntime.quantization.quantize_dynamic` makes the int8 graph (after ORT's
   `quant_pre_process`; int8 weights per output channel, uint8 activations quantised per
   call).
4. ONNX Runtime on one thread (intra- and inter-op threads 1, sequential execution, batch
   1) steps the 16 scans twice from `h = 0` and the f32 actions are compared with the
   runtime's (max abs difference printed).
5. Rounds alternate `step_timing time N` (vxs-runtime f32, int8, int4) with N timed ORT
   steps per graph (also, for information, an int8 graph with only the MatMuls quantised
   and an identity graph for the cost of one `run` call); each prints medians, and the
   last line is the median of the rounds' medians.
"""

import argparse
import os
import statistics
import subprocess
import sys
import time

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, helper, numpy_helper
from onnxruntime.quantization import QuantType, quant_pre_process, quantize_dynamic

BEAMS = 360
DETER = 256
STOCH = 32
MAX_RANGE = 5.0
LATENT_MIN_STD = 0.1
ENC_KERNELS = [5, 5, 3]
ENC_STRIDES = [2, 2, 1]
STEPS = 32  # the dump's steps per precision: 2 x 16 scans


def load_weights(d):
    flat = np.fromfile(os.path.join(d, "weights.bin"), dtype="<f4")
    out = {}
    with open(os.path.join(d, "weights.txt")) as f:
        for line in f:
            name, off, *shape = line.split()
            shape = [int(s) for s in shape]
            n = int(np.prod(shape))
            out[name] = flat[int(off) : int(off) + n].reshape(shape)
    return out


class Graph:
    def __init__(self):
        self.nodes = []
        self.inits = []
        self.n = 0

    def name(self, base):
        self.n += 1
        return f"{base}_{self.n}"

    def const(self, base, arr):
        nm = self.name(base)
        self.inits.append(numpy_helper.from_array(np.asarray(arr), nm))
        return nm

    def op(self, kind, inputs, base=None, **attrs):
        out = self.name(base or kind.lower())
        self.nodes.append(helper.make_node(kind, inputs, [out], **attrs))
        return out

    def linear(self, x, w, b, name):
        """`x W^T + b` as MatMul + Add (what `quantize_dynamic` quantises)."""
        wt = self.const(name + ".wT", np.ascontiguousarray(w.T).astype(np.float32))
        y = self.op("MatMul", [x, wt], name + ".matmul")
        return self.op("Add", [y, self.const(name + ".b", b.astype(np.float32))], name)

    def slice(self, x, start, end, axis):
        return self.op(
            "Slice",
            [
                x,
                self.const("s", np.array([start], np.int64)),
                self.const("e", np.array([end], np.int64)),
                self.const("a", np.array([axis], np.int64)),
            ],
        )

    def circular_pad(self, x, length, pad):
        """`[x[-pad:], x, x[:pad]]` along the length axis of `[1, C, L]`."""
        head = self.slice(x, length - pad, length, 2)
        tail = self.slice(x, 0, pad, 2)
        return self.op("Concat", [head, x, tail], axis=2)


def build(w):
    g = Graph()
    scan = helper.make_tensor_value_info("scan", TensorProto.FLOAT, [1, BEAMS])
    h_in = helper.make_tensor_value_info("h", TensorProto.FLOAT, [1, DETER])
    # Observation: clamp(r, 0, max_range) / max_range (the bench's scans are finite).
    o = g.op(
        "Clip",
        ["scan", g.const("lo", np.float32(0.0)), g.const("hi", np.float32(MAX_RANGE))],
    )
    o = g.op("Div", [o, g.const("max_range", np.float32(MAX_RANGE))])
    x = g.op("Reshape", [o, g.const("shape", np.array([1, 1, BEAMS], np.int64))])
    length = BEAMS
    for i, (k, s) in enumerate(zip(ENC_KERNELS, ENC_STRIDES)):
        x = g.circular_pad(x, length, k // 2)
        x = g.op(
            "Conv",
            [
                x,
                g.const(f"conv{i}.w", w[f"enc.conv{i}.weight"]),
                g.const(f"conv{i}.b", w[f"enc.conv{i}.bias"]),
            ],
            f"conv{i}",
            kernel_shape=[k],
            strides=[s],
        )
        x = g.op("Elu", [x], alpha=1.0)
        length = (length + s - 1) // s
    # Channel-major flatten [C, L], as docs/tensor-names.md.
    flat = g.op("Flatten", [x], axis=1)
    e = g.op("Elu", [g.linear(flat, w["enc.fc.weight"], w["enc.fc.bias"], "enc.fc")])
    he = g.op("Concat", ["h", e], axis=1)
    p = g.op("Elu", [g.linear(he, w["post.fc0.weight"], w["post.fc0.bias"], "post.fc0")])
    post = g.linear(p, w["post.out.weight"], w["post.out.bias"], "post.out")
    z = g.slice(post, 0, STOCH, 1)
    std = g.op("Softplus", [g.slice(post, STOCH, 2 * STOCH, 1)])
    std = g.op("Add", [std, g.const("min_std", np.float32(LATENT_MIN_STD))], "post_std")
    s_ = g.op("Concat", ["h", z], axis=1)
    a = s_
    for i in range(2):
        a = g.op(
            "Elu",
            [g.linear(a, w[f"actor.fc{i}.weight"], w[f"actor.fc{i}.bias"], f"actor.fc{i}")],
        )
    a = g.linear(a, w["actor.out.weight"], w["actor.out.bias"], "actor.out")
    act = g.op("Tanh", [g.slice(a, 0, 2, 1)], "action")
    # GRU, PyTorch gate order (r, u, n): n = tanh(gi_n + r * gh_n), h' = (1 - u) n + u h.
    xg = g.op("Concat", [z, act], axis=1)
    gi = g.linear(xg, w["gru.weight_ih"], w["gru.bias_ih"], "gru.ih")
    gh = g.linear("h", w["gru.weight_hh"], w["gru.bias_hh"], "gru.hh")
    gi_r, gi_u, gi_n = (g.slice(gi, j * DETER, (j + 1) * DETER, 1) for j in range(3))
    gh_r, gh_u, gh_n = (g.slice(gh, j * DETER, (j + 1) * DETER, 1) for j in range(3))
    r = g.op("Sigmoid", [g.op("Add", [gi_r, gh_r])])
    u = g.op("Sigmoid", [g.op("Add", [gi_u, gh_u])])
    n = g.op("Tanh", [g.op("Add", [gi_n, g.op("Mul", [r, gh_n])])])
    one_minus_u = g.op("Sub", [g.const("one", np.float32(1.0)), u])
    h_next = g.op("Add", [g.op("Mul", [one_minus_u, n]), g.op("Mul", [u, "h"])], "h_next")
    outs = [
        helper.make_tensor_value_info(act, TensorProto.FLOAT, [1, 2]),
        helper.make_tensor_value_info(h_next, TensorProto.FLOAT, [1, DETER]),
        helper.make_tensor_value_info(std, TensorProto.FLOAT, [1, STOCH]),
    ]
    graph = helper.make_graph(g.nodes, "vxs_policy_step", [scan, h_in], outs, g.inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


def session(path):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def run_steps(sess, scans, steps):
    h = np.zeros((1, DETER), np.float32)
    acts, hs = [], []
    for k in range(steps):
        a, h, _ = sess.run(None, {"scan": scans[k % len(scans)], "h": h})
        acts.append(a[0])
        hs.append(h[0])
    return np.array(acts), np.array(hs)


def time_ort(sess, scans, n):
    h = np.zeros((1, DETER), np.float32)
    feeds = [{"scan": s} for s in scans]
    for k in range(n // 4):
        f = feeds[k % len(scans)]
        f["h"] = h
        _, h, _ = sess.run(None, f)
    us = []
    for k in range(n):
        f = feeds[k % len(scans)]
        f["h"] = h
        t = time.perf_counter_ns()
        _, h, _ = sess.run(None, f)
        us.append((time.perf_counter_ns() - t) / 1e3)
    return statistics.median(us)


def null_session(path):
    """Identity graph with the step's inputs and outputs: the per-call cost of `run` itself."""
    scan = helper.make_tensor_value_info("scan", TensorProto.FLOAT, [1, BEAMS])
    h_in = helper.make_tensor_value_info("h", TensorProto.FLOAT, [1, DETER])
    nodes = [
        helper.make_node("Slice", ["scan", "z0", "two", "one"], ["a"]),
        helper.make_node("Identity", ["h"], ["h_next"]),
        helper.make_node("Slice", ["h", "z0", "s32", "one"], ["std"]),
    ]
    inits = [
        numpy_helper.from_array(np.array([0], np.int64), "z0"),
        numpy_helper.from_array(np.array([2], np.int64), "two"),
        numpy_helper.from_array(np.array([32], np.int64), "s32"),
        numpy_helper.from_array(np.array([1], np.int64), "one"),
    ]
    outs = [
        helper.make_tensor_value_info("a", TensorProto.FLOAT, [1, 2]),
        helper.make_tensor_value_info("h_next", TensorProto.FLOAT, [1, DETER]),
        helper.make_tensor_value_info("std", TensorProto.FLOAT, [1, STOCH]),
    ]
    g = helper.make_graph(nodes, "null", [scan, h_in], outs, inits)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    m.ir_version = 8
    onnx.save(m, path)
    return session(path)


def rust_times(step_timing, n):
    out = subprocess.run([step_timing, "time", str(n)], check=True, capture_output=True, text=True)
    times = {}
    for line in out.stdout.splitlines():
        prec, med, *_ = line.split()
        times[prec] = float(med.split("=")[1])
    return times, out.stdout.strip()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--step-timing", required=True, help="the step_timing example binary")
    ap.add_argument("--dir", required=True, help="working directory (weights, graphs)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=400, help="timed steps per round and graph")
    args = ap.parse_args()

    subprocess.run([args.step_timing, "dump", args.dir], check=True)
    w = load_weights(args.dir)
    scans = np.fromfile(os.path.join(args.dir, "scans.bin"), dtype="<f4").reshape(-1, 1, BEAMS)
    ours = np.fromfile(os.path.join(args.dir, "steps.bin"), dtype="<f4").reshape(
        4, STEPS, 2 + DETER
    )

    f32_path = os.path.join(args.dir, "policy_f32.onnx")
    int8_path = os.path.join(args.dir, "policy_int8.onnx")
    onnx.save(build(w), f32_path)
    # ORT's recommended pre-processing (shape inference, graph optimisation), then int8.
    pre_path = os.path.join(args.dir, "policy_f32_pre.onnx")
    quant_pre_process(f32_path, pre_path, skip_symbolic_shape=True)  # shapes are static
    quantize_dynamic(pre_path, int8_path, weight_type=QuantType.QInt8, per_channel=True)
    # A variant for information: only the MatMuls in int8, the convs left in f32.
    mm_path = os.path.join(args.dir, "policy_int8_matmul_only.onnx")
    quantize_dynamic(
        pre_path,
        mm_path,
        weight_type=QuantType.QInt8,
        per_channel=True,
        op_types_to_quantize=["MatMul"],
    )
    print(f"onnxruntime {ort.__version__}, onnx {onnx.__version__}, numpy {np.__version__}")
    sess_f32 = session(f32_path)
    sess_int8 = session(int8_path)
    sess_mm = session(mm_path)
    ops = sorted({n.op_type for n in onnx.load(int8_path).graph.node})
    print("int8 graph ops:", " ".join(ops))

    # Correctness: ORT f32 against vxs-runtime f32 on the same scans from h = 0.
    a_ort, h_ort = run_steps(sess_f32, scans, STEPS)
    da = float(np.max(np.abs(a_ort - ours[0, :, :2])))
    dh = float(np.max(np.abs(h_ort - ours[0, :, 2:])))
    print(f"check f32: {STEPS} steps, max_abs_diff action={da:.3g} h={dh:.3g}")
    if not da < 1e-4:
        sys.exit(f"ORT f32 and vxs-runtime f32 disagree: max abs diff on actions {da}")
    a8, _ = run_steps(sess_int8, scans, STEPS)
    print(
        "int8 vs f32 (each engine its own quantisation), max abs diff on actions: "
        f"ort={float(np.max(np.abs(a8 - a_ort))):.3g} "
        f"vxs={float(np.max(np.abs(ours[1, :, :2] - ours[0, :, :2]))):.3g}"
    )
    null = null_session(os.path.join(args.dir, "null.onnx"))

    keys = ["f32", "ort_f32", "int8", "ort_int8", "int4"]
    rounds = {k: [] for k in keys}
    overhead, matmul_only = [], []
    for i in range(args.rounds):
        ours_t, raw = rust_times(args.step_timing, args.steps)
        rounds["f32"].append(ours_t["f32"])
        rounds["int8"].append(ours_t["int8"])
        rounds["int4"].append(ours_t["int4"])
        rounds["ort_f32"].append(time_ort(sess_f32, scans, args.steps))
        rounds["ort_int8"].append(time_ort(sess_int8, scans, args.steps))
        matmul_only.append(time_ort(sess_mm, scans, args.steps))
        overhead.append(time_ort(null, scans, args.steps))
        print(
            f"round {i + 1}: "
            + " ".join(f"{k}_us={rounds[k][-1]:.1f}" for k in keys)
            + f" ort_int8_matmul_only_us={matmul_only[-1]:.1f}"
            + f" ort_call_overhead_us={overhead[-1]:.1f}"
        )
    med = {k: statistics.median(v) for k, v in rounds.items()}
    print(
        "ORT int8 with only the MatMuls quantised (convs in f32): "
        f"{statistics.median(matmul_only):.1f} us"
    )
    print(
        "ORT per-call overhead (identity graph, same inputs): "
        f"{statistics.median(overhead):.1f} us"
    )
    print(
        "runtime-vs-ort: "
        + " ".join(f"{k}_us={med[k]:.1f}" for k in keys)
    )


if __name__ == "__main__":
    main()
