"""Exact reuse of the discriminator step's generator outputs in the generator step.

An iteration of :class:`liet.train.GANTrainer` runs the generator side twice on the same
inputs with the same weights. The D step makes the fakes under ``torch.no_grad()``
(e.g. ``c_I, p_I = E_I(x_I)``, ``x_RI = G_R(c_I, f_I(p_I)["R"])``), updates the
discriminators only, and the G step computes the same encodings and decodings again, now
with a graph. Between the two the generator-side weights do not change (only the
discriminators' optimiser has stepped), the inputs are the same batch, and every kernel
is deterministic on the CPU, so the G step's recomputation gives the same values bit for
bit. :class:`GeneratorReuse` computes them once:

- **record** (the D step): a generator-side network called under ``no_grad`` runs with a
  graph instead; the caller gets the detached output (what ``no_grad`` would have given:
  the same values, no graph), and the graph-carrying output is kept for the G step;
- **replay** (the G step): a call of the same network on the same inputs returns the kept
  output, graph included, instead of computing it again. Any other call runs as usual.

"The same inputs" is decided per argument: a tensor that an earlier recorded call returned
(detached or not) is that output; any other tensor is compared by value (``torch.equal``,
same shape, dtype and strides) with the recorded calls' inputs, e.g. ``to_network(image)``,
which the D and the G step each compute anew. Non-tensor arguments compare by value.

Which networks: the generator-side parts of an :class:`~liet.models.IntrinsicModel` --
each domain's ``content_encoder``, ``style_encoder`` and ``generator``, the style
mappings, the merger and the densifier. Discriminators change between the two steps and
are never reused. The objective's own code is not touched, so this holds for any set of
terms: a G-step call that the D step did not make (a random style, a re-encoding, a new
term) simply runs. Calls outside :meth:`GeneratorReuse.record` / :meth:`~GeneratorReuse.replay`
(inference, visuals, evaluation) run unchanged.

What it changes: the D step builds a graph for its fakes (the memory the G step would
have used anyway, held a little earlier) and the G step skips that work. Losses,
gradients and updates are unchanged (``tests/perf/test_reuse.py`` trains with and without
it and compares every parameter bit for bit).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import torch
from torch import Tensor, nn
from torch.utils._pytree import tree_flatten, tree_map

__all__ = ["GeneratorReuse", "generator_parts"]


def generator_parts(model: nn.Module) -> dict[str, nn.Module]:
    """The generator-side networks of ``model`` whose calls can be reused, by name
    (``I.content_encoder``, ``R.generator``, ``f_I``, ``merger``, ...); ``{}`` for a model
    that is not built from domains (nothing is then reused)."""
    parts: dict[str, nn.Module] = {}
    domains = getattr(model, "domains", None)
    if not isinstance(domains, nn.ModuleDict):
        return parts
    for d, dom in domains.items():
        for k in ("content_encoder", "style_encoder", "generator"):
            m = getattr(dom, k, None)
            if isinstance(m, nn.Module):
                parts[f"{d}.{k}"] = m
    for d, m in getattr(model, "mappings", {}).items():
        parts[f"f_{d}"] = m
    for k in ("merger", "densifier"):
        m = getattr(model, k, None)
        if isinstance(m, nn.Module):
            parts[k] = m
    return parts


class _Entry:
    __slots__ = ("index", "output")

    def __init__(self, index: int, output: Any) -> None:
        self.index, self.output = index, output


class GeneratorReuse:
    """Record the D step's generator-side calls, replay them in the G step.

    Args:
        model: the model being trained (its generator-side parts are wrapped inside
            :meth:`step` only, so the model is unchanged between iterations).

    Example (what ``GANTrainer.train_step`` does)::

        reuse = GeneratorReuse(model)
        with reuse.step():
            with reuse.record():
                d_total, _ = objective.discriminator_loss(model, batch)   # fakes: no_grad
            ...  # D backward and step
            with reuse.replay():
                g_total, _ = objective.generator_loss(model, batch)       # reuses them
    """

    def __init__(self, model: nn.Module) -> None:
        self.model = model
        self.mode: str | None = None
        self.hits = 0  #: replayed calls so far (a statistic for tests and benchmarks)
        self._installed: dict[nn.Module, Callable | None] = {}
        # which D-step calls (by their order in the step) to record: those the previous
        # G step replayed (None: all, the first time)
        self._plan: set[int] | None = None
        self._replayed: set[int] = set()
        self._reset()

    # ----------------------------------------------------------------- state
    def _reset(self) -> None:
        self._entries: dict[tuple, _Entry] = {}
        self._calls = 0
        self._leaves: list[tuple[Tensor, int]] = []   # (recorded input tensor, token)
        self._produced: dict[int, tuple[Tensor, int]] = {}  # id(output) -> (output, token)
        self._graph_of: dict[int, Tensor] = {}  # id(detached output) -> its graph-carrying twin
        self._next = 0

    def _install(self) -> None:
        if self._installed:
            return
        for name, module in generator_parts(self.model).items():
            original = module.forward
            # an instance-level forward already there (e.g. liet.train.compile's) is kept
            self._installed[module] = vars(module).get("forward")
            module.forward = self._wrap(name, original)  # type: ignore[method-assign]

    def remove(self) -> None:
        """Unwrap the model's networks (back to the forward each had before)."""
        for module, previous in self._installed.items():
            if previous is not None:
                module.forward = previous  # type: ignore[method-assign]
            elif "forward" in vars(module):
                del module.forward
        self._installed.clear()
        self._reset()

    @contextlib.contextmanager
    def step(self) -> Iterator[None]:
        """One iteration: the networks are wrapped for its duration only, and whatever was
        recorded is dropped at its end (also on errors)."""
        self._install()
        self._replayed = set()
        try:
            yield
            self._plan = set(self._replayed)
        finally:
            self.mode = None
            self.remove()

    @contextlib.contextmanager
    def _mode(self, mode: str) -> Iterator[None]:
        if not self._installed:
            raise RuntimeError("GeneratorReuse.record() / replay() belong inside step()")
        previous, self.mode = self.mode, mode
        try:
            yield
        finally:
            self.mode = previous

    def record(self) -> contextlib.AbstractContextManager:
        """The D step: no-grad generator-side calls run with a graph, kept for the G step."""
        return self._mode("record")

    def replay(self) -> contextlib.AbstractContextManager:
        """The G step: calls identical to a recorded one return its kept output."""
        return self._mode("replay")

    # ----------------------------------------------------------------- keys
    def _new_token(self) -> int:
        self._next += 1
        return self._next

    def _token(self, value: Any, create: bool) -> Any:
        """Identity of one argument: a recorded output's token, a recorded input's token
        (equal values), a new token (record) or ``None`` (no match, replay)."""
        if not isinstance(value, Tensor):
            try:
                hash(value)
            except TypeError:
                return ("id", id(value))
            return ("value", value)
        known = self._produced.get(id(value))
        if known is not None and known[0] is value:
            return known[1]
        if not value.requires_grad:
            for t, tok in self._leaves:
                if (t.shape == value.shape and t.dtype == value.dtype
                        and t.device == value.device and t.stride() == value.stride()
                        and (t is value or torch.equal(t, value))):
                    return tok
        if not create:
            return None
        tok = self._new_token()
        self._leaves.append((value, tok))
        return tok

    def _key(self, name: str, args: tuple, kwargs: dict, create: bool) -> tuple | None:
        leaves, spec = tree_flatten((args, kwargs))
        tokens = []
        for v in leaves:
            tok = self._token(v, create)
            if tok is None:
                return None
            tokens.append(tok)
        return (name, str(spec), tuple(tokens), torch.is_autocast_enabled("cpu"),
                torch.is_autocast_enabled("cuda") if torch.cuda.is_available() else False)

    def _register(self, output: Any) -> None:
        for t in tree_flatten(output)[0]:
            if isinstance(t, Tensor):
                self._produced[id(t)] = (t, self._new_token())

    def _with_graph(self, value: Any) -> Any:
        if isinstance(value, Tensor):
            twin = self._graph_of.get(id(value))
            known = self._produced.get(id(value))
            if twin is not None and known is not None and known[0] is value:
                return twin
        return value

    # ----------------------------------------------------------------- the wrapper
    def _wrap(self, name: str, forward: Callable) -> Callable:
        def reusing_forward(*args: Any, **kwargs: Any) -> Any:
            mode = self.mode
            if mode == "record" and not torch.is_grad_enabled():
                index = self._calls
                self._calls += 1
                if self._plan is not None and index not in self._plan:
                    return forward(*args, **kwargs)  # not replayed last time: plain no_grad
                key = self._key(name, args, kwargs, create=True)
                assert key is not None
                # an input that a recorded call returned (detached, as the caller got it) is
                # replaced by its graph-carrying twin, so the kept graph reaches every
                # network upstream, as the G step's own computation would. (Any other
                # input, e.g. the output of a call that was not recorded, is keyed by its
                # value and without a graph: it can only match a G-step input that has no
                # graph either, so a replayed output never lacks a path it should have.)
                args, kwargs = tree_map(self._with_graph, (args, kwargs))
                with torch.enable_grad():
                    out = forward(*args, **kwargs)
                detached = tree_map(lambda t: t.detach() if isinstance(t, Tensor) else t, out)
                self._register(out)
                # the detached copy is the same output: it shares the graph output's token
                for a, b in zip(tree_flatten(out)[0], tree_flatten(detached)[0]):
                    if isinstance(a, Tensor):
                        self._produced[id(b)] = (b, self._produced[id(a)][1])
                        self._graph_of[id(b)] = a
                self._entries.setdefault(key, _Entry(index, out))
                return detached
            if mode == "replay":
                key = self._key(name, args, kwargs, create=False)
                found = self._entries.get(key) if key is not None else None
                if found is not None:
                    self.hits += 1
                    self._replayed.add(found.index)
                    out = found.output
                    if not torch.is_grad_enabled():
                        return tree_map(lambda t: t.detach() if isinstance(t, Tensor) else t, out)
                    return out
            return forward(*args, **kwargs)

        reusing_forward.__wrapped__ = forward  # type: ignore[attr-defined]
        return reusing_forward
