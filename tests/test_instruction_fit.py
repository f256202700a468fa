"""Every study model reads every USIM instruction to its last character.

The tiny recipes tokenize bytes, and each family cuts its prompt at a token limit. A limit below the
longest instruction silently drops what comes last — GotoWaterTower's goal depth, ScanShip's direction —
and makes those tasks unsolvable for that model alone. The instructions come from the task catalogue and
the held-out phrasings (the outside), with every slot filled by its longest value; the check is black-box:
if an instruction's last letter is read, removing it changes the ids.
"""

from __future__ import annotations

import itertools
import re

import pytest
import torch
import yaml

from baselines.openvla.processor_openvla import build_prompts, tokenize_prompts
from u0.testing import policy_config
from u0.tokenizer import WordTokenizer
from u0.training.loop import build_policy
from usim.tasks.base import _TASKS

STUDY_RECIPES = [
    "u0_tiny",
    "u0_tiny_no_cap",
    "groot_n15_tiny",
    "pi05_tiny",
    "openvla_tiny",
    "openvla_oft_tiny",
]
HELD_OUT = "sim_eval/instructions/heldout.yaml"


def _slot_values() -> dict[str, list[str]]:
    # the values each task fills in (usim/tasks: depth in whole metres, direction, hull side)
    return {
        "depth": ["12"],
        "direction": ["counter-clockwise", "clockwise"],
        "hull_side": ["right", "left"],
    }


def _fill(text: str) -> list[str]:
    slots = {k: v for k, v in _slot_values().items() if "{" + k + "}" in text}
    return [text.format(**dict(zip(slots, combo))) for combo in itertools.product(*slots.values())] or [text]


def all_instructions() -> list[str]:
    import usim.tasks  # noqa: F401  (registers the tasks)

    texts = [t for cls in _TASKS.values() for t in cls.instructions]
    with open(HELD_OUT) as f:
        held = yaml.safe_load(f)
    texts += [t for v in held.values() for t in (v if isinstance(v, list) else [v])]
    return sorted({s for t in texts for s in _fill(t)}, key=len)


def _stats() -> dict:
    def feat(n):
        lo, hi = torch.zeros(n), torch.ones(n)
        return {"min": lo, "max": hi, "mean": lo, "std": hi, "q01": lo, "q99": hi}

    return {"observation.state": feat(29), "action": feat(13), "observation.target_pose": feat(6)}


def _ids_fn(recipe: str):
    policy = build_policy(policy_config(recipe), _stats())
    kind = policy_config(recipe)["kind"]
    if kind in ("u0", "groot_n15"):
        return lambda texts: policy.backbone.tokenize(texts)[0]
    if kind == "pi05":
        state = torch.zeros(1, 29)
        return lambda texts: policy.vlm.tokenizer(
            policy.prompts({"task": texts, "observation.state": state.expand(len(texts), -1)}),
            policy.vlm.max_text_tokens,
        )[0]
    if kind in ("openvla", "openvla_oft"):
        return lambda texts: tokenize_prompts(
            policy.vlm.tokenizer, build_prompts(texts, policy.config.prompt), policy.vlm.max_text_tokens
        )[0]
    raise AssertionError(f"no tokenizer path for policy kind {kind!r}")


def test_instruction_catalogue_is_what_the_check_needs():
    texts = all_instructions()
    assert len(texts) > 100 and not any("{" in t for t in texts)
    assert max(len(t.encode()) for t in texts) > 64  # longer than the old byte limits: the check can fail


@pytest.mark.parametrize("recipe", STUDY_RECIPES)
def test_every_instruction_is_read_to_its_last_character(recipe):
    ids = _ids_fn(recipe)
    cut = []
    for text in all_instructions():
        # drop the last letter or digit (prompts may strip a final period, OpenVLA's does)
        i = max(k for k, c in enumerate(text) if c.isalnum())
        a, b = ids([text]), ids([text[:i] + text[i + 1 :]])
        if a.shape == b.shape and torch.equal(a, b):
            cut.append(text)
    longest = cut[-1] if cut else ""
    assert not cut, f"{recipe} cuts {len(cut)} instructions, e.g. {longest!r} ({len(longest.encode())} B)"


def _usim_words() -> list[str]:
    return sorted({w.lower() for t in all_instructions() for w in re.findall("[A-Za-z]+", t)})


def test_every_usim_word_gets_its_own_word_id():
    """u0_tiny's word tokenizer hashes words into buckets; two USIM words in one bucket would be one word
    to the policy (e.g. the direction of a scan). Under another key three pairs collide, so it can fail."""
    words = _usim_words()
    assert len(words) > 100
    ids = [WordTokenizer.word_id(w) for w in words]
    clashes = {i for i in ids if ids.count(i) > 1}
    assert not clashes, [w for w, i in zip(words, ids) if i in clashes]

    class Unkeyed(WordTokenizer):
        key = b""

    unkeyed = [Unkeyed.word_id(w) for w in words]
    assert len(set(unkeyed)) < len(words)


def test_word_tokenizer_ids_are_words_digits_and_punctuation():
    tok = WordTokenizer()
    ids = tok.piece_ids("Hover at 12 m, then go.")
    assert len(ids) == 9  # hover at | 1 2 | m | , | then go | .
    assert ids[2:4] == [ord("1") + tok.offset, ord("2") + tok.offset]
    assert tok.piece_ids("HOVER") == tok.piece_ids("hover") == ids[:1]
    assert all(tok.vocab_size > i >= tok.offset for i in ids)
    accent = [b + tok.offset for b in "ê".encode()]  # a non-ASCII letter keeps its bytes
    assert tok.piece_ids("tête") == [tok.word_id("t"), *accent, tok.word_id("te")]
