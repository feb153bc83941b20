"""Reading a context out of a VLM: constrained to the answer's template, or free.

Constrained decoding (:func:`constrained_answer`). The answer's text is fixed except for its
four values (:mod:`vlm_case.context.answer`), so decoding is four choices, each over a field's
few labels, and the result is always a valid context:

1. One forward pass over the prompt and the image fills the key-value cache.
2. For each field in turn, every label is written into the answer so far (with the fixed text
   after it) and tokenized; the tokens already in the cache that all candidates share are
   kept, the rest of each candidate is scored in one batched forward pass over copies of the
   cache: a candidate's score is the sum of its tokens' log-probabilities.
3. The best candidate is kept, and the field's confidence per label is the softmax of the
   candidates' scores (the model's probability of each label, given that it is one of them).

Tokenizing each candidate whole, rather than appending label tokens to the cached ones, keeps
the tokens exactly those of the full answer even where a tokenizer merges a closing quote with
the comma after it; where a new candidate's tokens diverge from the cached ones earlier than
the cache ends, the cache is cut back to the divergence.

Free decoding (:func:`free_answer`) is greedy generation; its text goes through the parser.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any

from vlm_case.context.answer import FIELD_NAMES, answer_through, field_labels
from vlm_case.context.backends.vlm_model import VlmProcessor


@dataclass(frozen=True)
class ConstrainedReading:
    """The labels chosen, each field's label probabilities, and the answer text."""

    labels: dict[str, str]
    probabilities: dict[str, dict[str, float]]
    text: str

    @property
    def confidence(self) -> dict[str, float]:
        """Per field, the probability of the chosen label."""
        return {name: self.probabilities[name][self.labels[name]] for name in FIELD_NAMES}


def _cache_keyword(model: Any) -> str:
    """The forward keyword of the key-value cache: ``cache`` in newer transformers 5
    releases (5.27 has it), ``past_key_values`` in older ones (5.23; deprecated since, to be
    removed in 5.40)."""
    base = model.get_base_model() if hasattr(model, "get_base_model") else model
    parameters = inspect.signature(type(base).forward).parameters
    return "cache" if "cache" in parameters else "past_key_values"


def _returned_cache(output: Any) -> Any:
    cache = getattr(output, "cache", None)
    return cache if cache is not None else output.past_key_values


def _common_prefix(first: list[int], second: list[int]) -> int:
    count = 0
    for a, b in zip(first, second, strict=False):
        if a != b:
            break
        count += 1
    return count


class _AnswerCursor:
    """The cache of the prompt plus the answer tokens fed so far, and what came after each."""

    def __init__(self, model: Any, inputs: dict[str, Any]) -> None:
        import torch

        self.model = model
        self.device = next(model.parameters()).device
        moved = {key: value.to(self.device) for key, value in inputs.items()}
        self.keyword = _cache_keyword(model)
        output = model(**moved, use_cache=True, logits_to_keep=1)
        self.cache = _returned_cache(output)
        self.fed: list[int] = []
        # next_logprobs[i]: the log-probabilities of the token after i answer tokens.
        self.next_logprobs = [torch.log_softmax(output.logits[0, -1].float(), dim=-1)]

    def rewind(self, keep: int) -> None:
        """Drop the fed tokens after the first ``keep``."""
        drop = len(self.fed) - keep
        if drop > 0:
            self.cache.crop(-drop)
            del self.fed[keep:]
            del self.next_logprobs[keep + 1 :]

    def choose(self, candidates: list[list[int]], pad_id: int) -> tuple[int, list[float]]:
        """Score the candidates (each the whole answer so far), keep the best, return its
        index and every candidate's log-probability given the shared part."""
        import torch

        self.rewind(min(_common_prefix(self.fed, tokens) for tokens in candidates))
        start = len(self.fed)
        rests = [tokens[start:] for tokens in candidates]
        if any(not rest for rest in rests):
            raise RuntimeError("a candidate answer adds no tokens; the labels are ambiguous")
        width = max(len(rest) for rest in rests)
        batch = torch.tensor(
            [rest + [pad_id] * (width - len(rest)) for rest in rests], device=self.device
        )
        self.cache.batch_repeat_interleave(len(rests))
        # Padding sits after each row's own tokens, so under the causal mask it never
        # affects their logits.
        cached = {self.keyword: self.cache}
        logits = self.model(input_ids=batch, use_cache=True, **cached).logits
        logprobs = torch.log_softmax(logits.float(), dim=-1)
        first = self.next_logprobs[-1]
        scores = []
        for row, rest in enumerate(rests):
            score = first[rest[0]]
            for position in range(1, len(rest)):
                score = score + logprobs[row, position - 1, rest[position]]
            scores.append(float(score))
        best = max(range(len(rests)), key=scores.__getitem__)
        self.cache.batch_select_indices(torch.tensor([best], device=self.device))
        if width > len(rests[best]):
            self.cache.crop(-(width - len(rests[best])))
        self.fed.extend(rests[best])
        self.next_logprobs.extend(logprobs[best, j] for j in range(len(rests[best])))
        return best, scores


def constrained_answer(
    model: Any, processor: VlmProcessor, inputs: dict[str, Any]
) -> ConstrainedReading:
    """The most probable valid answer for ``inputs`` (see the module's steps)."""
    import torch

    pad_id = processor.tokenizer.pad_token_id
    pad_id = processor.end_of_turn_id if pad_id is None else int(pad_id)
    end_of_turn = processor.end_of_turn_id
    chosen: list[str] = []
    probabilities: dict[str, dict[str, float]] = {}
    with torch.inference_mode():
        cursor = _AnswerCursor(model, inputs)
        for index, name in enumerate(FIELD_NAMES):
            labels = field_labels(index)
            last = index == len(FIELD_NAMES) - 1
            candidates = [
                processor.answer_ids(answer_through([*chosen, label]))
                + ([end_of_turn] if last else [])
                for label in labels
            ]
            best, scores = cursor.choose(candidates, pad_id)
            weights = torch.softmax(torch.tensor(scores, dtype=torch.float64), dim=0)
            probabilities[name] = {
                label: float(w) for label, w in zip(labels, weights, strict=True)
            }
            chosen.append(labels[best])
    return ConstrainedReading(
        dict(zip(FIELD_NAMES, chosen, strict=True)), probabilities, answer_through(chosen)
    )


def free_answer(
    model: Any, processor: VlmProcessor, inputs: dict[str, Any], max_new_tokens: int
) -> str:
    """The model's own greedy answer (special tokens removed), unchecked."""
    import torch

    device = next(model.parameters()).device
    moved = {key: value.to(device) for key, value in inputs.items()}
    end_of_turn = processor.end_of_turn_id
    pad_id = processor.tokenizer.pad_token_id
    with torch.inference_mode():
        output = model.generate(
            **moved,
            max_new_tokens=max_new_tokens,
            do_sample=False,
            eos_token_id=end_of_turn,
            pad_token_id=end_of_turn if pad_id is None else pad_id,
        )
    new_tokens = output[0, moved["input_ids"].shape[1] :]
    return str(processor.tokenizer.decode(new_tokens, skip_special_tokens=True))
