"""A samples-per-insert rate limiter with Reverb's ``SampleToInsertRatio`` semantics, without blocking.

Reverb (google-deepmind/reverb, ``rate_limiters.py`` / ``cc/rate_limiter.cc``) keeps the learner from sampling a
stale replay too often (overfitting) and, optionally, the actors from inserting faster than the learner trains:

- stage 1, ``size < min_size_to_sample``: every sample is refused, every insert allowed;
- stage 2: ``diff = inserts * samples_per_insert - samples``; a sample of n is allowed while
  ``diff - n >= min_diff``, an insert of n while ``(inserts + n) * samples_per_insert - samples <= max_diff``, with
  ``min_diff, max_diff = samples_per_insert * min_size_to_sample -/+ error_buffer`` (the offset makes the error
  count only what happens after stage 1), and ``max_diff - min_diff >= 2 * max(1, samples_per_insert)`` (smaller
  buffers can deadlock; Reverb raises the same error). ``insert_error_buffer`` (when given) sets the insert side
  alone: ``max_diff = offset + insert_error_buffer`` -- Reverb's ``error_buffer`` accepts a (min, max) pair for
  the same reason: a wide band below (the learner may run ahead through pretraining) and a narrow one above (the
  actors may lead the learner's update ratio by only so many steps).

Where Reverb blocks the caller until the call is allowed, :meth:`check_sample` / :meth:`check_insert` answer at once
with the reason (or None), so a ROS service can reply ``ok=false`` and the client retries -- an executor is never
blocked. Units are the caller's: the replay counts inserts in env steps and samples in sequences.
"""

from __future__ import annotations


class SampleToInsertRatio:
    def __init__(self, samples_per_insert: float, min_size_to_sample: int, error_buffer: float,
                 inserts: int = 0, samples: float = 0.0, insert_error_buffer: float | None = None):
        if not samples_per_insert > 0:
            raise ValueError(f"samples_per_insert must be > 0, got {samples_per_insert}")
        if min_size_to_sample < 1:
            raise ValueError(f"min_size_to_sample must be >= 1, got {min_size_to_sample}")
        if 2 * error_buffer < 2 * max(1.0, samples_per_insert):
            raise ValueError(f"error_buffer must be >= max(1, samples_per_insert) = {max(1.0, samples_per_insert)} "
                             f"(a smaller buffer can block both samples and inserts), got {error_buffer}")
        if insert_error_buffer is not None and insert_error_buffer < max(1.0, samples_per_insert):
            raise ValueError(f"insert_error_buffer must be >= max(1, samples_per_insert) = "
                             f"{max(1.0, samples_per_insert)}, got {insert_error_buffer}")
        self.samples_per_insert = float(samples_per_insert)
        self.min_size_to_sample = int(min_size_to_sample)
        offset = self.samples_per_insert * self.min_size_to_sample
        above = error_buffer if insert_error_buffer is None else insert_error_buffer
        self.min_diff, self.max_diff = offset - error_buffer, offset + above
        self.inserts, self.samples = int(inserts), float(samples)

    @classmethod
    def resumed(cls, samples_per_insert: float, min_size_to_sample: int, error_buffer: float,
                stored: int, insert_error_buffer: float | None = None) -> "SampleToInsertRatio":
        """A limiter for a replay reopened with ``stored`` items: the counters are not persisted, so it starts at
        the centre of the allowed band (as if the learner had kept exactly to the ratio) -- our choice: a restart
        neither grants a burst of samples nor stalls the learner for a whole error buffer."""
        samples = max(0.0, (stored - min_size_to_sample) * float(samples_per_insert))
        return cls(samples_per_insert, min_size_to_sample, error_buffer, inserts=stored, samples=samples,
                   insert_error_buffer=insert_error_buffer)

    @property
    def diff(self) -> float:
        return self.inserts * self.samples_per_insert - self.samples

    def check_sample(self, n: float, size: int) -> str | None:
        """None if ``n`` samples may be drawn now from a replay of ``size`` items, else the reason."""
        if size < self.min_size_to_sample:
            return f"rate limited: replay holds {size} of min_size_to_sample {self.min_size_to_sample}"
        if self.diff - n < self.min_diff:
            return (f"rate limited: {self.samples:.0f} samples for {self.inserts} inserts; {n:g} more would exceed "
                    f"samples_per_insert {self.samples_per_insert:g} by more than the error buffer "
                    f"(diff {self.diff - n:.0f} < {self.min_diff:.0f}): wait for inserts")
        return None

    def check_insert(self, n: int, size: int) -> str | None:
        """None if ``n`` items may be inserted into a replay of ``size`` items, else the reason."""
        if size + n <= self.min_size_to_sample:
            return None
        diff = (self.inserts + n) * self.samples_per_insert - self.samples
        if diff > self.max_diff:
            return (f"rate limited: {self.inserts} inserts for {self.samples:.0f} samples; {n} more would exceed "
                    f"the error buffer (diff {diff:.0f} > {self.max_diff:.0f}): wait for the learner to sample")
        return None

    def record_sample(self, n: float) -> None:
        self.samples += n

    def record_insert(self, n: int) -> None:
        self.inserts += int(n)
