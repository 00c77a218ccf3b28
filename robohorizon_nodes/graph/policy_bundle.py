"""Policy weights between the learner and the actors (CONTRACT.md, PolicyWeights): the bundle as message fields,
and the actor's check before it loads one.

    fields = bundle_fields(learner.export_policy(), version=v, cfg=agent_cfg)   # -> PolicyWeights fields
    check = WeightsCheck(agent_cfg)
    reason = check.reason(version, blob, sha256, config_yaml)   # None = load it; else why it is ignored
    if reason and check.first_time(reason): log(reason)         # each kind of problem logged once

``config_yaml`` is the AgentConfig as YAML (sorted keys); an actor loads only weights whose config equals its own
(field by field after a YAML round trip, so tuple/list and key order do not matter), whose sha256 is the blob's,
and whose version is newer than what it runs.
"""

from __future__ import annotations

import dataclasses
import hashlib

import yaml

WEIGHTS_FORMAT = "torch.save"


def agent_config_yaml(cfg) -> str:
    return yaml.safe_dump(dataclasses.asdict(cfg), sort_keys=True)


def bundle_fields(bundle: dict, version: int, cfg) -> dict:
    """``Learner.export_policy()`` -> PolicyWeights fields (``version`` the learner's durable publish counter)."""
    return {"version": int(version), "format": WEIGHTS_FORMAT, "config_yaml": agent_config_yaml(cfg),
            "blob": bytes(bundle["weights"]), "sha256": bundle["sha256"]}


def policy_bundle(version: int, blob: bytes, sha256: str) -> dict:
    """PolicyWeights fields -> what ``Policy.load_weights`` takes."""
    return {"version": int(version), "weights": bytes(blob), "sha256": sha256}


class WeightsCheck:
    def __init__(self, cfg):
        self._config = yaml.safe_load(agent_config_yaml(cfg))
        self.version = 0              # the version now loaded (0 = none)
        self._logged: set[str] = set()
        self.ignored = 0

    def reason(self, version: int, blob: bytes, sha256: str, config_yaml: str) -> str | None:
        """Why these weights must not be loaded, or None. The kind of problem is the text before the colon."""
        why = None
        if version <= self.version:
            return "not newer: version {} <= loaded {}".format(version, self.version)
        digest = hashlib.sha256(bytes(blob)).hexdigest()
        if digest != sha256:
            why = f"sha256 mismatch: blob hashes to {digest[:12]}, message says {sha256[:12]} (version {version})"
        else:
            try:
                theirs = yaml.safe_load(config_yaml)
            except yaml.YAMLError:
                theirs = None
            if theirs != self._config:
                diff = sorted(k for k in set(self._config) | set(theirs or {})
                              if (theirs or {}).get(k) != self._config.get(k))
                why = f"config mismatch: fields {diff[:6]} differ from this actor's agent config (version {version})"
        if why:
            self.ignored += 1
        return why

    def first_time(self, reason: str) -> bool:
        """True once per kind of problem (so a learner with another config is logged once, not every publish)."""
        kind = reason.split(":", 1)[0]
        if kind in self._logged:
            return False
        self._logged.add(kind)
        return True
