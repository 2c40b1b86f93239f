"""What an ``rr.<Archetype>(...)`` logs, built directly: the same components, a fraction of the CPU.

Logging a frame is some fifty ``rec.log`` calls on the writer thread, and most of their cost
was Rerun's Python around them, not the data: each archetype runs a converter per field and
then describes every field again (``as_component_batches``) on every call. That Python holds
the GIL, so the pipeline waits for it. Here each field's descriptor and batch class are looked
up once (``Archetype.descriptor_<field>()``, Rerun's public descriptors), a field's data goes
straight into its batch, and what never changes between frames (a colour, a radius,
``show_labels``) is built once and reused (``fixed``). ``rec.log(path, parts(...))`` writes
exactly the components ``rec.log(path, rr.Archetype(...))`` would (``tests/test_components.py``
checks each archetype used here), so readers and the viewer see no difference.
"""

from __future__ import annotations

import functools
from typing import Any


@functools.cache
def _kind(archetype: type, field: str) -> tuple[Any, type]:
    """The field's descriptor and its component's batch class (``rerun.components.<Type>Batch``)."""
    import rerun.components as rc

    descriptor = getattr(archetype, f"descriptor_{field}")()
    return descriptor, getattr(rc, descriptor.component_type.rsplit(".", 1)[-1] + "Batch")


def part(archetype: type, field: str, data: Any) -> Any:
    """One field of ``archetype`` as the described batch its constructor would make of ``data``."""
    import rerun as rr

    descriptor, batch = _kind(archetype, field)
    return rr.DescribedComponentBatch(batch(data), descriptor)


def parts(archetype: type, **fields: Any) -> list[Any]:
    """The fields given (by the archetype's own field names; None leaves one out), for ``rec.log``."""
    return [part(archetype, k, v) for k, v in fields.items() if v is not None]


@functools.lru_cache(maxsize=256)
def fixed(archetype: type, **fields: Any) -> tuple[Any, ...]:
    """``parts`` of values that do not change (hashable: tuples, numbers, strings), built once."""
    return tuple(parts(archetype, **fields))


@functools.lru_cache(maxsize=2)
def clear(recursive: bool) -> tuple[Any, ...]:
    """What ``rr.Clear(recursive=...)`` logs."""
    import rerun as rr

    return tuple(rr.Clear(recursive=recursive).as_component_batches())
