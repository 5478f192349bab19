"""The ``[security]`` section: MAVLink 2 signing of the swarm link (and optionally the autopilot link)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class SecuritySection:
    key_file: str = ""  # 32 raw bytes or 64 hex digits; relative paths are relative to the working directory
    passphrase: str = ""  # or derive the key from a passphrase, as MAVProxy's `signing setup` does
    accept_unsigned: bool = False  # take unsigned frames even though a key is set (an explicit choice)
    sign_autopilot_link: bool = False  # also sign (and verify) the agent ⇄ autopilot link

    def _check(self):
        if self.key_file and self.passphrase:
            yield "key_file", "give key_file or passphrase, not both"
        if self.key_file and not Path(self.key_file).is_file():
            yield "key_file", f"no such file: {self.key_file}"
        if self.sign_autopilot_link and not self.enabled:
            yield "sign_autopilot_link", "needs a key (key_file or passphrase)"

    @property
    def enabled(self) -> bool:
        return bool(self.key_file or self.passphrase)

    def key(self) -> bytes | None:
        """The 32-byte secret key, or None when signing is off."""
        from swarm_mission.protocol.signing import key_from_passphrase, load_key

        if self.key_file:
            return load_key(self.key_file)
        if self.passphrase:
            return key_from_passphrase(self.passphrase)
        return None
