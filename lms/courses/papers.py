"""Drawing a quiz paper from a pool of questions: pure, no database writes.

A paper takes ``count`` questions spread evenly over the pool's topics (so that every topic is
asked before any is asked twice), in a random order, each with its options in a random order.
Its stored shape is ``[{"question": id, "options": [option id, ...]}, ...]``
(``QuizAttempt.paper``).
"""

from __future__ import annotations

import random
from collections.abc import Sequence

from lms.courses.models import Question

Paper = list[dict[str, object]]

# Draws are not to be foreseen from earlier papers, so the system's source, not a seeded one.
_SYSTEM_RANDOM = random.SystemRandom()


def paper_draw(questions: Sequence[Question], count: int | None, rng: random.Random | None = None) -> Paper:
    """A paper of ``count`` of ``questions`` (all of them when None or more than there are).

    questions : the pool, with their options prefetched
    rng : the source of the draw; the system's by default (tests pass a seeded one)
    """
    rng = rng or _SYSTEM_RANDOM
    by_topic: dict[str, list[Question]] = {}
    for question in questions:
        by_topic.setdefault(question.topic, []).append(question)
    groups = list(by_topic.values())
    rng.shuffle(groups)
    for group in groups:
        rng.shuffle(group)
    wanted = len(questions) if count is None else min(count, len(questions))
    chosen: list[Question] = []
    while len(chosen) < wanted:
        for group in groups:
            if group and len(chosen) < wanted:
                chosen.append(group.pop())
    rng.shuffle(chosen)
    paper: Paper = []
    for question in chosen:
        options = [option.pk for option in question.options.all()]
        rng.shuffle(options)
        paper.append({"question": question.pk, "options": options})
    return paper
