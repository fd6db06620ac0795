"""Batched inference of the g2pM polyphone model, on plain numpy arrays.

The network is g2pM's (see ``data/g2pm/PROVENANCE.md``): a character embedding, one
bidirectional LSTM layer and two dense layers that classify the reading of a polyphonic
character from the whole run around it. g2pM's own code runs one sentence at a time
and recomputes the input projections at every step; here

- the input projections of every vocabulary entry are computed once at load, so a step
  is one small matrix product for both directions together;
- many runs are stacked into one batch (runs of similar length together), so the
  per-step numpy overhead is shared by the whole batch;
- only the hidden states at the asked positions go through the dense layers.

The result for a run is the same as g2pM's (up to float rounding), but much faster.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources

import numpy as np
from threadpoolctl import ThreadpoolController

__all__ = ["PolyphoneModel", "polyphone_model"]

_BOS, _EOS, _UNK = "시", "끝", "<UNK>"  # g2pM's own sentence markers
_BATCH = 64


@dataclass(frozen=True, eq=False)
class PolyphoneModel:
    """The g2pM network, ready for batched prediction.

    Attributes
    ----------
    index : dict
        Character -> vocabulary row.
    classes : tuple of str
        Reading of each output class, TONE3 with ``v`` for ü (``lv4``).
    polyphones : frozenset of str
        Characters the model was trained to disambiguate.
    """

    index: dict[str, int]
    classes: tuple[str, ...]
    polyphones: frozenset[str]
    unk: int
    bos: int
    eos: int
    forward_gates: np.ndarray  # (vocab, 8H): x W_ih^T + b_ih + b_hh, forward columns only
    backward_gates: np.ndarray  # (vocab, 8H): the same for the backward direction
    recurrent: np.ndarray  # (2H, 8H): both directions' W_hh^T, block-diagonal
    dense0: tuple[np.ndarray, np.ndarray]
    dense1: tuple[np.ndarray, np.ndarray]
    hidden: int

    def predict(self, runs: list[str], positions: list[list[int]], top: int = 3) -> list[list[tuple[str, ...]]]:
        """The most likely readings of the characters at ``positions`` in each run.

        Parameters
        ----------
        runs : list of str
            Han runs (Simplified), each read as one sentence.
        positions : list of list of int
            For each run, the character indices to classify.
        top : int
            How many readings to return per position, best first.

        Returns
        -------
        list of list of tuple of str
            For each run and position, the ``top`` best readings.
        """
        out: list[list[tuple[str, ...]]] = [[] for _ in runs]
        # The matrices are small: BLAS threads only wait on each other (and badly so on a
        # busy machine), so one thread is several times faster.
        with _blas().limit(limits=1, user_api="blas"):
            self._predict_sorted(runs, positions, top, out)
        return out

    def _predict_sorted(self, runs: list[str], positions: list[list[int]], top: int,
                        out: list[list[tuple[str, ...]]]) -> None:
        order = sorted((k for k in range(len(runs)) if positions[k]), key=lambda k: len(runs[k]))
        for start in range(0, len(order), _BATCH):
            batch = order[start : start + _BATCH]
            for k, readings in zip(batch, self._predict_batch([runs[k] for k in batch],
                                                               [positions[k] for k in batch], top), strict=True):
                out[k] = readings

    def _predict_batch(self, runs: list[str], positions: list[list[int]], top: int) -> list[list[tuple[str, ...]]]:
        h_size = self.hidden
        lengths = np.array([len(r) + 2 for r in runs])  # with the sentence markers
        steps = int(lengths.max())
        batch = len(runs)
        ids = np.zeros((batch, steps), dtype=np.int64)
        for b, run in enumerate(runs):
            ids[b, : len(run) + 2] = [self.bos, *(self.index.get(c, self.unk) for c in run), self.eos]
        # The backward direction reads each run reversed; padding stays at the end, where
        # its states are never read.
        rev = np.zeros_like(ids)
        for b, n in enumerate(lengths):
            rev[b, :n] = ids[b, n - 1 :: -1]
        gates_in = self.forward_gates[ids] + self.backward_gates[rev]  # (B, T, 8H)
        h = np.zeros((batch, 2 * h_size), dtype=np.float32)
        c = np.zeros_like(h)
        states = np.empty((steps, batch, 2 * h_size), dtype=np.float32)
        sig_end = 6 * h_size
        for t in range(steps):
            z = gates_in[:, t] + h @ self.recurrent
            sig = 1.0 / (1.0 + np.exp(-z[:, :sig_end]))
            c = sig[:, 2 * h_size : 4 * h_size] * c + sig[:, : 2 * h_size] * np.tanh(z[:, sig_end:])
            h = sig[:, 4 * h_size :] * np.tanh(c)
            states[t] = h
        rows, fw_t, bw_t = [], [], []
        for b, pos in enumerate(positions):
            for p in pos:
                rows.append(b)
                fw_t.append(p + 1)  # after the BOS marker
                bw_t.append(lengths[b] - 2 - p)
        rows_a = np.array(rows)
        feats = np.concatenate([states[fw_t, rows_a, :h_size], states[bw_t, rows_a, h_size:]], axis=1)
        w0, b0 = self.dense0
        w1, b1 = self.dense1
        logits = np.maximum(feats @ w0 + b0, 0.0) @ w1 + b1
        top = min(top, logits.shape[1])
        best = np.argpartition(-logits, top - 1, axis=1)[:, :top]  # the best few, then in order
        best = np.take_along_axis(best, np.argsort(-np.take_along_axis(logits, best, axis=1), axis=1), axis=1)
        out: list[list[tuple[str, ...]]] = [[] for _ in runs]
        for r, b in enumerate(rows):
            out[b].append(tuple(self.classes[j] for j in best[r]))
        return out


@functools.lru_cache(maxsize=1)
def _blas() -> ThreadpoolController:
    """The process's thread pools, found once: finding them scans the loaded libraries (about 1.6 ms)."""
    return ThreadpoolController()


def _gate_order(h: int) -> np.ndarray:
    """Columns of the joint gate vector of both directions, reordered so that one slice
    holds every sigmoid gate: [i | f | o | g], each [forward, backward]."""
    cols = []
    for gate in (0, 1, 3, 2):  # PyTorch's order per direction is i, f, g, o
        for d in (0, 1):
            base = 4 * h * d + gate * h
            cols.extend(range(base, base + h))
    return np.array(cols)


@functools.lru_cache(maxsize=1)
def polyphone_model() -> PolyphoneModel:
    """The packaged g2pM model (loaded once, about 30 ms)."""
    with resources.files("imagetalk.text").joinpath("data/g2pm/g2pm.npz").open("rb") as f:
        z = dict(np.load(f, allow_pickle=False))
    tokens = [str(t) for t in z["tokens"]]
    index = {t: i for i, t in enumerate(tokens)}
    emb = z["embedding_weight"]
    h = z["lstm_weight_hh_l0"].shape[1]
    order = _gate_order(h)
    tables = []
    for d, suffix in enumerate(("", "_reverse")):
        w_ih = z[f"lstm_weight_ih_l0{suffix}"]
        bias = z[f"lstm_bias_ih_l0{suffix}"] + z[f"lstm_bias_hh_l0{suffix}"]
        table = np.zeros((len(tokens), 8 * h), dtype=np.float32)
        table[:, 4 * h * d : 4 * h * (d + 1)] = emb @ w_ih.T + bias
        tables.append(np.ascontiguousarray(table[:, order]))
    recurrent = np.zeros((2 * h, 8 * h), dtype=np.float32)
    recurrent[:h, : 4 * h] = z["lstm_weight_hh_l0"].T
    recurrent[h:, 4 * h :] = z["lstm_weight_hh_l0_reverse"].T
    return PolyphoneModel(
        index=index,
        classes=tuple(str(c).replace("u:", "v").replace("ü", "v") for c in z["classes"]),
        polyphones=frozenset(str(c) for c in z["polyphones"]),
        unk=index[_UNK], bos=index[_BOS], eos=index[_EOS],
        forward_gates=tables[0], backward_gates=tables[1],
        recurrent=np.ascontiguousarray(recurrent[:, order]),
        dense0=(z["logit_layer_0_weight"].T.copy(), z["logit_layer_0_bias"]),
        dense1=(z["logit_layer_2_weight"].T.copy(), z["logit_layer_2_bias"]),
        hidden=h,
    )  # fmt: skip
